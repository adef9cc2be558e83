"""Baselines of the paper's Table III: constant velocity and acceleration, LSTM and GRU.

All share the `Predictor` interface (`predict(batch) -> Prediction`, agent frame).
- `PhysicsPredictor("cv" | "ca")`: the target's state at t0 extrapolated over the future
  times of the task; one mode, probability 1. CA is the plain kinematic formula (it may
  reverse a braking vehicle, as the paper's CA does).
- `RecurrentPredictor("lstm" | "gru")`: a recurrent encoder over the target's history, the
  same kind of encoder over every neighbour's history (max-pooled), and an MLP decoding
  `n_modes` trajectories (residuals on the constant-velocity path) with their logits;
  trained with a winner-takes-all loss.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from predictor.config import ModelConfig, TaskConfig
from predictor.features import AGENT_LAYOUT
from predictor.layers import mlp
from predictor.losses import LossTerms, winner_takes_all_loss
from predictor.prediction import Prediction, inference, smooth_paths
from predictor.samples import Batch

PHYSICS_MODELS = ("cv", "ca")
RECURRENT_MODELS = ("lstm", "gru")


class PhysicsPredictor:
    """Constant velocity (`cv`) or constant acceleration (`ca`) from the target's t0 state."""

    def __init__(self, kind: str, task: TaskConfig) -> None:
        if kind not in PHYSICS_MODELS:
            raise ValueError(f"unknown physics model {kind!r}; known: {', '.join(PHYSICS_MODELS)}")
        self.kind = kind
        self.task = task

    def predict(self, batch: Batch) -> Prediction:
        """One mode per target: `(B, 1, Tf, 2)`, probability 1."""
        now = batch.agents[:, 0, -1]
        pos = now[:, AGENT_LAYOUT.indices("x", "y")]
        vel = now[:, AGENT_LAYOUT.indices("vx", "vy")]
        t = torch.as_tensor(self.task.future_times, dtype=now.dtype, device=now.device)
        traj = pos[:, None] + vel[:, None] * t[None, :, None]
        if self.kind == "ca":
            acc = now[:, AGENT_LAYOUT.indices("ax", "ay")]
            traj = traj + 0.5 * acc[:, None] * (t**2)[None, :, None]
        b = now.shape[0]
        return Prediction(traj[:, None], torch.ones(b, 1, dtype=now.dtype, device=now.device))


@dataclass(frozen=True)
class RecurrentOutput:
    """`trajectories` `(B, K, Tf, 2)` (agent frame) and `logits` `(B, K)`."""

    trajectories: torch.Tensor
    logits: torch.Tensor


class RecurrentPredictor(nn.Module):
    """LSTM or GRU encoder-decoder with neighbour pooling."""

    input_scale: torch.Tensor

    def __init__(self, kind: str, config: ModelConfig) -> None:
        super().__init__()
        if kind not in RECURRENT_MODELS:
            raise ValueError(f"unknown recurrent model {kind!r}; known: {RECURRENT_MODELS}")
        self.kind = kind
        self.config = config
        h, d_in = config.rnn_hidden, len(AGENT_LAYOUT) + 1
        cell: type[nn.LSTM] | type[nn.GRU] = nn.LSTM if kind == "lstm" else nn.GRU
        self.target_rnn = cell(d_in, h, batch_first=True)
        self.neighbour_rnn = cell(d_in, h, batch_first=True)
        self.n_modes, self.tf = config.n_modes, config.task.future_steps
        self.decoder = mlp([2 * h, 2 * h, h, self.n_modes * (self.tf * 2 + 1)])
        # The modes are residuals on the constant-velocity path (as the risk-aware model's
        # heads are on their anchors): from a zero start they would crawl towards 100+ m.
        self.prior = PhysicsPredictor("cv", config.task)
        scale = torch.cat([torch.from_numpy(AGENT_LAYOUT.inverse_scales()), torch.ones(1)])
        self.register_buffer("input_scale", scale, persistent=False)

    def _encode(self, rnn: nn.LSTM | nn.GRU, x: torch.Tensor) -> torch.Tensor:
        _, state = rnn(x)
        hidden = state[0] if isinstance(state, tuple) else state
        last: torch.Tensor = hidden[-1]
        return last

    def forward(self, batch: Batch) -> RecurrentOutput:
        """Trajectories and logits of every mode."""
        valid = batch.agents_valid
        x = torch.cat([batch.agents, valid[..., None].to(batch.agents.dtype)], dim=-1)
        x = x * self.input_scale
        b, n, th, f = x.shape
        target = self._encode(self.target_rnn, x[:, 0])
        neighbours = self._encode(self.neighbour_rnn, x[:, 1:].reshape(b * (n - 1), th, f))
        neighbours = neighbours.view(b, n - 1, -1)
        seen = valid[:, 1:].any(dim=-1)
        neg = torch.finfo(neighbours.dtype).min
        pooled = neighbours.masked_fill(~seen[..., None], neg).max(dim=1).values
        pooled = torch.where(seen.any(dim=1, keepdim=True), pooled, torch.zeros_like(pooled))
        out = self.decoder(torch.cat([target, pooled], dim=-1)).view(b, self.n_modes, -1)
        residual = out[..., : self.tf * 2].reshape(b, self.n_modes, self.tf, 2)
        return RecurrentOutput(residual + self.prior.predict(batch).trajectories, out[..., -1])

    def loss_from(self, output: RecurrentOutput, batch: Batch) -> LossTerms:
        """Winner-takes-all loss (`predictor.losses.winner_takes_all_loss`)."""
        return winner_takes_all_loss(output.trajectories, output.logits, batch)

    def loss(self, batch: Batch) -> LossTerms:
        """Forward and loss in one call."""
        return self.loss_from(self(batch), batch)

    def prediction_from(self, output: RecurrentOutput) -> Prediction:
        """The modes by decreasing probability."""
        probs = output.logits.softmax(dim=-1)
        order = probs.argsort(dim=1, descending=True)
        rows = torch.arange(order.shape[0], device=order.device)[:, None]
        paths = smooth_paths(output.trajectories[rows, order], self.config.path_smoothing)
        return Prediction(paths, probs[rows, order])

    def predict(self, batch: Batch) -> Prediction:
        """Predict every target of the batch (eval mode, no gradients)."""
        with inference(self):
            return self.prediction_from(self(batch))
