"""The RNNPB (recurrent network with parametric bias): learning, recognition and generation modes.

Data flow: clips -> `Encoder` (normalised root-relative features) -> `train`
-> `TrainedRNNPB` (weights + PB table + the noise model of its likelihood)
-> `recognize` / `StreamingRecognizer` (PB -> emotion) and `generate`
(PB -> clip); `save_checkpoint` / `load_checkpoint` persist it;
`case_studies` reproduces the paper's two cases.

The paper's two Bayesian equations: `emotion_posterior` (Eq. 1, P(S|A,E) ∝
P(S) P(A|S), calibrated by `calibrate`) and `BayesFilter` (the same per
frame of a stream); `mixture_pb` / `respond` (Eq. 2: a state distribution,
from a `ContextTable` or another's perceived posterior, -> PB -> motion).
"""

from emosim.model.bayes_filter import BayesFilter, FilterConfig, calibrate_stream
from emosim.model.checkpoint import load_checkpoint, save_checkpoint
from emosim.model.config import ModelConfig, Preset, RecognitionConfig, TrainConfig, fast, get_preset, paper
from emosim.model.context import ContextTable, as_distribution, default_context_table, load_context_table
from emosim.model.encoding import Encoder
from emosim.model.generate import PBTarget, generate, generate_features, pb_points, pb_targets, start_features
from emosim.model.likelihood import LikelihoodModel
from emosim.model.mixture import combine, mixture_pb, respond
from emosim.model.posterior import EmotionPosterior, calibrate, emotion_posterior
from emosim.model.recognize import Recognition, StreamingRecognizer, StreamStep, distance_table, recognize
from emosim.model.rnnpb import RNNPB, SinglePBGradient, pb_from_rho
from emosim.model.train import TrainResult, TrainState, train
from emosim.model.trained import TrainedRNNPB

__all__ = [
    "BayesFilter",
    "ContextTable",
    "EmotionPosterior",
    "Encoder",
    "FilterConfig",
    "LikelihoodModel",
    "ModelConfig",
    "PBTarget",
    "Preset",
    "RNNPB",
    "Recognition",
    "RecognitionConfig",
    "SinglePBGradient",
    "StreamStep",
    "StreamingRecognizer",
    "TrainConfig",
    "TrainResult",
    "TrainState",
    "TrainedRNNPB",
    "as_distribution",
    "calibrate",
    "calibrate_stream",
    "combine",
    "default_context_table",
    "distance_table",
    "emotion_posterior",
    "fast",
    "generate",
    "generate_features",
    "get_preset",
    "load_checkpoint",
    "load_context_table",
    "mixture_pb",
    "paper",
    "pb_from_rho",
    "pb_points",
    "pb_targets",
    "recognize",
    "respond",
    "save_checkpoint",
    "start_features",
    "train",
]
