"""The RNNPB (recurrent network with parametric bias): learning, recognition and generation modes.

Data flow: clips -> `Encoder` (normalised root-relative features) -> `train`
-> `TrainedRNNPB` (weights + PB table) -> `recognize` / `StreamingRecognizer`
(PB -> emotion) and `generate` (PB -> clip); `save_checkpoint` /
`load_checkpoint` persist it; `case_studies` reproduces the paper's two cases.
"""

from emosim.model.checkpoint import load_checkpoint, save_checkpoint
from emosim.model.config import ModelConfig, Preset, RecognitionConfig, TrainConfig, fast, get_preset, paper
from emosim.model.encoding import Encoder
from emosim.model.generate import generate, generate_features, pb_targets, start_features
from emosim.model.recognize import Recognition, StreamingRecognizer, StreamStep, distance_table, recognize
from emosim.model.rnnpb import RNNPB, SinglePBGradient, pb_from_rho
from emosim.model.train import TrainResult, TrainState, train
from emosim.model.trained import TrainedRNNPB

__all__ = [
    "Encoder",
    "ModelConfig",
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
    "distance_table",
    "fast",
    "generate",
    "generate_features",
    "get_preset",
    "load_checkpoint",
    "paper",
    "pb_from_rho",
    "pb_targets",
    "recognize",
    "save_checkpoint",
    "start_features",
    "train",
]
