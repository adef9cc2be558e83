"""Training losses: eq. 2 (trajectory), eq. 10 (risk), the dense future loss, the baselines'.

Conventions (MTR's, `shared/notes/mtr.md`): the positive query is chosen by hard assignment,
never by the predicted trajectories; losses are summed over future time steps (so large
early values are normal) and averaged over the batch; the Gaussian NLL drops log 2 pi (so
negative values are normal); the decoder losses are averaged over the decoder layers.

Hard assignment (the paper's coupled selection, Section III.C): endpoint i = the intention
point nearest the ground-truth endpoint; risk level j = the risk intention nearest the
maximum of the ground-truth future R_0 (raw 0..999 scale); the (i, j) cell of the N_end x
N_risk matrix is the positive for the regression, the classification and the risk losses.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch.nn import functional

from predictor.config import ModelConfig
from predictor.decoder import LayerPrediction
from predictor.features import FUTURE_LAYOUT, RISK_CHANNELS, TRAJECTORY_LAYOUT
from predictor.samples import Batch

LOG_STD_RANGE = (-1.609, 5.0)
"""Clamp of the predicted log-std (std 0.2 m to about 148 m), as MTR."""
RHO_LIMIT = 0.5
"""Clamp of the predicted correlation to [-0.5, 0.5], as MTR."""
RISK_SCALE = 999.0
"""The raw risk scale of the risk intentions (`shared/spec/risk.md`)."""

_MEAN = TRAJECTORY_LAYOUT.indices("mu_x", "mu_y")
_LOG_STD = TRAJECTORY_LAYOUT.indices("log_std_x", "log_std_y")
_RHO = TRAJECTORY_LAYOUT.index("rho")
_VEL = TRAJECTORY_LAYOUT.indices("vx", "vy")
_GT_XY = FUTURE_LAYOUT.indices("x", "y")
_GT_VEL = FUTURE_LAYOUT.indices("vx", "vy")
_R0 = RISK_CHANNELS.index("risk")


@dataclass(frozen=True)
class LossTerms:
    """The loss terms of one batch (scalars); `total` is what is minimised.

    Attributes:
        total: the weighted sum.
        reg: Gaussian NLL of the positive mode (+ the weighted velocity L1), layer mean.
        cls: cross-entropy of the mode logits against the positive, layer mean.
        risk: L1 of the positive mode's risk sequence (0 without APR), layer mean, unweighted.
        dense: the dense future loss (0 for models without one), unweighted.
    """

    total: torch.Tensor
    reg: torch.Tensor
    cls: torch.Tensor
    risk: torch.Tensor
    dense: torch.Tensor

    def as_floats(self) -> dict[str, float]:
        """The terms as Python floats."""
        return {
            "total": float(self.total.detach()),
            "reg": float(self.reg.detach()),
            "cls": float(self.cls.detach()),
            "risk": float(self.risk.detach()),
            "dense": float(self.dense.detach()),
        }


def gaussian_nll(pred: torch.Tensor, gt: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Bivariate Gaussian NLL without log 2 pi, summed over valid steps (MTR's GMM loss).

    Args:
        pred: `(..., Tf, len(TRAJECTORY_LAYOUT))` predicted steps.
        gt: `(..., Tf, 2)` ground-truth positions (m).
        valid: `(..., Tf)` bool.

    Returns:
        `(...)`: sum over valid steps of log s_x + log s_y + log(1 - rho^2) / 2
        + (dx^2 / s_x^2 + dy^2 / s_y^2 - 2 rho dx dy / (s_x s_y)) / (2 (1 - rho^2)),
        with log s clamped to `LOG_STD_RANGE` and rho to +-`RHO_LIMIT`.
    """
    log_std = pred[..., _LOG_STD].clamp(*LOG_STD_RANGE)
    rho = pred[..., _RHO].clamp(-RHO_LIMIT, RHO_LIMIT)
    std = log_std.exp()
    d = (gt - pred[..., _MEAN]) / std
    one_minus = 1.0 - rho**2
    coeff = log_std.sum(dim=-1) + 0.5 * torch.log(one_minus)
    expo = 0.5 / one_minus * (d[..., 0] ** 2 + d[..., 1] ** 2 - 2.0 * rho * d[..., 0] * d[..., 1])
    return ((coeff + expo) * valid).sum(dim=-1)


def velocity_l1(pred: torch.Tensor, gt_vel: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """L1 of predicted velocities `(..., Tf, 7)` against `(..., Tf, 2)`, summed over valid steps."""
    return ((pred[..., _VEL] - gt_vel).abs().sum(dim=-1) * valid).sum(dim=-1)


def last_valid(values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """`values` `(B, T, C)` at each row's last valid step `(B, C)` (step 0 if none is)."""
    steps = torch.arange(valid.shape[1], device=valid.device)
    last = torch.where(valid, steps, -1).max(dim=1).values.clamp_min(0)
    return values[torch.arange(values.shape[0], device=values.device), last]


def max_future_risk(batch: Batch) -> torch.Tensor:
    """The maximum ground-truth future R_0 of each target `(B,)` on the raw 0..999 scale."""
    r0 = batch.future_risk[..., _R0] * batch.target_future_valid
    return r0.max(dim=1).values * RISK_SCALE


def assign_queries(
    endpoint: torch.Tensor,
    intention_points: torch.Tensor,
    max_risk: torch.Tensor | None,
    risk_levels: torch.Tensor | None,
) -> torch.Tensor:
    """The positive query per sample: q = i * N_risk + j (see the module docstring).

    Args:
        endpoint: `(B, 2)` ground-truth endpoints (m, agent frame).
        intention_points: `(N_end, 2)`.
        max_risk: `(B,)` max future R_0 (raw scale), or None without risk queries.
        risk_levels: `(N_risk,)` raw risk intentions, or None without risk queries.

    Returns:
        `(B,)` int64.
    """
    i: torch.Tensor = (endpoint[:, None] - intention_points[None]).norm(dim=-1).argmin(dim=1)
    if max_risk is None or risk_levels is None:
        return i
    j: torch.Tensor = (max_risk[:, None] - risk_levels[None]).abs().argmin(dim=1)
    return i * risk_levels.shape[0] + j


def dense_future_loss(dense: torch.Tensor, batch: Batch) -> torch.Tensor:
    """MTR's dense future loss over every agent.

    Per agent the NLL + velocity L1 over its valid future steps, averaged over the agents
    with a future, then over the batch.

    Args:
        dense: `(B, N, Tf, len(TRAJECTORY_LAYOUT))`.
        batch: supplies `future` `(B, N, Tf, 4)` and `future_valid` `(B, N, Tf)`.
    """
    valid = batch.future_valid
    gt = batch.future
    per_agent = gaussian_nll(dense, gt[..., _GT_XY], valid) + velocity_l1(
        dense, gt[..., _GT_VEL], valid
    )
    has = valid.any(dim=-1)
    per_scene = (per_agent * has).sum(dim=1) / has.sum(dim=1).clamp_min(1)
    return per_scene.mean()


def risk_aware_loss(
    layers: list[LayerPrediction],
    dense: torch.Tensor,
    batch: Batch,
    config: ModelConfig,
    intention_points: torch.Tensor,
    risk_levels: torch.Tensor,
) -> LossTerms:
    """L = L_traj + w_risk L_risk + w_dense L_dense (eqs. 2 and 10).

    For MTR and the risk-aware model alike: the switches in `config` decide which terms exist.

    Args:
        layers: every decoder layer's predictions, Q = N_end x N_risk queries.
        dense: the dense future `(B, N, Tf, 7)`.
        batch: the ground truth.
        config: weights and switches.
        intention_points: `(N_end, 2)`.
        risk_levels: `(N_risk,)` raw risk intentions (ignored without ERQ).
    """
    gt = batch.target_future
    gt_vel = batch.future[:, 0][..., _GT_VEL]
    valid = batch.target_future_valid
    has_future = valid.any(dim=1).to(gt.dtype)
    n_ok = has_future.sum().clamp_min(1.0)
    positive = assign_queries(
        last_valid(gt, valid),
        intention_points,
        max_future_risk(batch) if config.erq else None,
        risk_levels if config.erq else None,
    )
    rows = torch.arange(gt.shape[0], device=gt.device)
    zero = gt.new_zeros(())
    reg_sum, cls_sum, risk_sum = zero, zero, zero
    for layer in layers:
        best = layer.trajectories[rows, positive]
        reg = gaussian_nll(best, gt, valid) + config.velocity_loss_weight * velocity_l1(
            best, gt_vel, valid
        )
        cls = functional.cross_entropy(layer.logits, positive, reduction="none")
        reg_sum = reg_sum + (reg * has_future).sum() / n_ok
        cls_sum = cls_sum + (cls * has_future).sum() / n_ok
        if config.apr and layer.risk is not None:
            err = (layer.risk[rows, positive] - batch.future_risk).abs().sum(dim=-1)
            risk_sum = risk_sum + ((err * valid).sum(dim=-1) * has_future).sum() / n_ok
    n_layers = len(layers)
    reg_mean, cls_mean, risk_mean = reg_sum / n_layers, cls_sum / n_layers, risk_sum / n_layers
    dense_term = dense_future_loss(dense, batch)
    total = (
        reg_mean
        + cls_mean
        + config.risk_loss_weight * risk_mean
        + config.dense_loss_weight * dense_term
    )
    return LossTerms(total, reg_mean, cls_mean, risk_mean, dense_term)


def winner_takes_all_loss(
    trajectories: torch.Tensor, logits: torch.Tensor, batch: Batch
) -> LossTerms:
    """The recurrent baselines' winner-takes-all loss.

    The mode of smallest ADE is the positive; its summed displacement error is the
    regression, the cross-entropy of the logits the classification.

    Args:
        trajectories: `(B, K, Tf, 2)` predicted positions (m, agent frame).
        logits: `(B, K)`.
        batch: the ground truth.
    """
    gt = batch.target_future
    valid = batch.target_future_valid
    has_future = valid.any(dim=1).to(gt.dtype)
    n_ok = has_future.sum().clamp_min(1.0)
    dist = ((trajectories - gt[:, None]).norm(dim=-1) * valid[:, None]).sum(dim=-1)  # (B, K)
    positive = dist.detach().argmin(dim=1)
    rows = torch.arange(gt.shape[0], device=gt.device)
    reg = (dist[rows, positive] * has_future).sum() / n_ok
    cls = (functional.cross_entropy(logits, positive, reduction="none") * has_future).sum() / n_ok
    zero = gt.new_zeros(())
    return LossTerms(reg + cls, reg, cls, zero, zero)
