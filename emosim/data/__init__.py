"""Motion data: the Clip type, skeleton helpers, loaders, synthetic data, datasets, metrics."""

from emosim.data import bandai  # noqa: F401 (registers the Bandai takes' labeller with the loaders)
from emosim.data.bvh import read_bvh, write_bvh, write_clip_bvh
from emosim.data.clip import Clip
from emosim.data.dataset import Dataset
from emosim.data.kinect import load_kinect_csv, write_kinect_csv
from emosim.data.loaders import RIGS, load_clip
from emosim.data.metrics import emotion_features, foot_skate_mps, inspect, mean_speed_mps
from emosim.data.mvnx import load_mvnx, write_mvnx
from emosim.data.riginfer import infer_rig
from emosim.data.rigmap import load_rig, save_rig_file
from emosim.data.rigresolve import resolve_rig
from emosim.data.skeleton import bone_length_cv, bone_lengths, from_flat, to_flat, upper_body
from emosim.data.synth import SUBJECTS, SynthConfig, synth_clip, synth_dataset, synth_kinect_clip

__all__ = [
    "Clip",
    "Dataset",
    "RIGS",
    "SUBJECTS",
    "SynthConfig",
    "bone_length_cv",
    "bone_lengths",
    "emotion_features",
    "foot_skate_mps",
    "from_flat",
    "infer_rig",
    "inspect",
    "load_clip",
    "load_kinect_csv",
    "load_mvnx",
    "load_rig",
    "mean_speed_mps",
    "read_bvh",
    "resolve_rig",
    "save_rig_file",
    "synth_clip",
    "synth_dataset",
    "synth_kinect_clip",
    "to_flat",
    "upper_body",
    "write_bvh",
    "write_clip_bvh",
    "write_kinect_csv",
    "write_mvnx",
]
