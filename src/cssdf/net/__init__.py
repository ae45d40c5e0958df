"""CSSDF-Net: model, losses, metrics, checkpoints and training (paper §III-B)."""

from .checkpoint import load_checkpoint as load_checkpoint
from .checkpoint import save_checkpoint as save_checkpoint
from .loss import LossWeights as LossWeights
from .metrics import Metrics as Metrics
from .metrics import evaluate as evaluate
from .model import CSSDFNet as CSSDFNet
from .model import NetConfig as NetConfig
from .train import TrainConfig as TrainConfig
from .train import TrainResult as TrainResult
from .train import train as train

__all__ = [
    "CSSDFNet",
    "LossWeights",
    "Metrics",
    "NetConfig",
    "TrainConfig",
    "TrainResult",
    "evaluate",
    "load_checkpoint",
    "save_checkpoint",
    "train",
]
