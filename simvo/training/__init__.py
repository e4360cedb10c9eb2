"""Training: the paper's procedure (:mod:`.trainer`), checkpoints (:mod:`.checkpoints`), DDP (:mod:`.distributed`).

``load_model(path) -> (model, meta)`` is what evaluation and streaming use to run a trained model.

Layer 2 of the package (README "Layout"): imports only its own layer and layers 0-1;
`tests/test_layers.py` checks it.
"""

from simvo.training.checkpoints import CheckpointMeta, load_model, read_checkpoint, save_checkpoint
from simvo.training.trainer import TrainConfig, TrainResult, train

__all__ = ["CheckpointMeta", "TrainConfig", "TrainResult", "load_model", "read_checkpoint", "save_checkpoint", "train"]
