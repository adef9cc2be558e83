"""Build any model of `MODEL_NAMES` from its name, config and intention points."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import torch
from torch import nn

from predictor._types import AnyArray
from predictor.baselines import (
    PHYSICS_MODELS,
    RECURRENT_MODELS,
    PhysicsPredictor,
    RecurrentPredictor,
)
from predictor.config import MODEL_NAMES, ModelConfig
from predictor.losses import LossTerms
from predictor.model import RiskAwarePredictor
from predictor.prediction import Prediction
from predictor.samples import Batch

INTENTION_MODELS = ("risk_aware", "risk_aware_4rq", "mtr")
"""Models with intention queries (they need k-means endpoints)."""


class TrainableModel(Protocol):
    """What `predictor.train` needs of a model: a loss and a batched prediction."""

    def loss(self, batch: Batch) -> LossTerms:
        """Forward and loss."""
        ...

    def predict(self, batch: Batch) -> Prediction:
        """Top modes of every target."""
        ...


def build_model(
    model_name: str, config: ModelConfig, intention_points: AnyArray | torch.Tensor | None
) -> nn.Module:
    """A fresh, randomly initialised learned model (`RiskAwarePredictor` or `RecurrentPredictor`).

    Args:
        model_name: one of `INTENTION_MODELS` or `RECURRENT_MODELS`.
        config: its config.
        intention_points: `(config.n_end, 2)` for the intention models, else ignored.

    Raises:
        ValueError: an unknown or physics model name (those have nothing to train), or
            missing intention points.
    """
    if model_name in INTENTION_MODELS:
        if intention_points is None:
            raise ValueError(f"model {model_name!r} needs intention points")
        points = torch.as_tensor(np.asarray(intention_points), dtype=torch.float32)
        return RiskAwarePredictor(config, points)
    if model_name in RECURRENT_MODELS:
        return RecurrentPredictor(model_name, config)
    if model_name in PHYSICS_MODELS:
        raise ValueError(f"model {model_name!r} is a physics model: use PhysicsPredictor")
    raise ValueError(f"unknown model {model_name!r}; known: {', '.join(MODEL_NAMES)}")


def physics_model(model_name: str, config: ModelConfig) -> PhysicsPredictor:
    """The `cv` or `ca` predictor for `config.task`."""
    return PhysicsPredictor(model_name, config.task)
