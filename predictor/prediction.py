"""What every predictor returns, non-maximum suppression, and the way back to the world frame."""

from __future__ import annotations

import functools
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import nn

from predictor._types import FloatArray
from predictor.samples import Batch, to_world_frame


@dataclass(frozen=True)
class Prediction:
    """Predictions for B targets, K modes, Tf future steps, in each target's agent frame.

    Attributes:
        trajectories: `(B, K, Tf, 2)` positions (m), modes by decreasing probability.
        probabilities: `(B, K)`, summing to 1 over the K modes (renormalised over the kept
            modes after NMS).
        risk: `(B, Tf, 3)` the predicted future risk channels (`RISK_CHANNELS`) of the most
            probable mode, or None for a model without a risk head.
        mode_risk: `(B, K, Tf, 3)` the risk channels of every kept mode, or None.
        risk_query: `(B, K)` int64, the risk intention query (index into the config's
            `risk_levels`) that produced each mode, or None for a model without ERQ.
    """

    trajectories: torch.Tensor
    probabilities: torch.Tensor
    risk: torch.Tensor | None = None
    mode_risk: torch.Tensor | None = None
    risk_query: torch.Tensor | None = None

    def world_trajectories(self, origin: torch.Tensor | FloatArray) -> FloatArray:
        """The trajectories in the world frame `(B, K, Tf, 2)` (float64, m).

        Args:
            origin: `(B, 3)` each target's world x, y (m) and heading (rad) at t0, as
                `Batch.origin`.
        """
        org = origin.detach().cpu().numpy() if isinstance(origin, torch.Tensor) else origin
        return to_world_frame(self.trajectories.detach().cpu().numpy(), np.asarray(org))


class Predictor(Protocol):
    """Anything that predicts a batch: the learned models and the physics baselines."""

    def predict(self, batch: Batch) -> Prediction:
        """Top modes of every target of the batch."""
        ...


@contextmanager
def inference(module: nn.Module) -> Iterator[None]:
    """Run the block in eval mode without autograd; the module's mode is restored after.

    `Module.train(mode)` walks every submodule (about 3 ms for the small model, each way):
    a model already in eval mode, as in the live loop, is left alone.
    """
    was_training = module.training
    if was_training:
        module.eval()
    try:
        with torch.inference_mode():
            yield
    finally:
        if was_training:
            module.train()


@functools.lru_cache(maxsize=8)
def path_smoother(steps: int, lam: float) -> torch.Tensor:
    """`(steps, steps)` float32 S = (I + lam D3^T D3)^-1, D3 the third differences.

    Whittaker's smoother of a sequence x: S x minimises |z - x|^2 + lam |D3 z|^2. It leaves
    quadratics (constant acceleration) unchanged and damps a component of angular frequency
    w per step by 1 / (1 + lam (2 - 2 cos w)^3): a zigzag of period two by 1 / (1 + 64 lam).
    """
    d3 = np.diff(np.eye(steps), 3, axis=0)
    smoother = np.linalg.inv(np.eye(steps) + lam * d3.T @ d3)
    return torch.from_numpy(smoother.astype(np.float32))


def smooth_paths(trajectories: torch.Tensor, lam: float) -> torch.Tensor:
    """Positions `(..., Tf, 2)` through `path_smoother(Tf, lam)` (unchanged if lam is 0).

    The learned decoders regress each future position on its own; what they put out zigzags
    from step to step by more than a car could steer (`predictor.config.PATH_SMOOTHING`).
    """
    steps = trajectories.shape[-2]
    if lam == 0 or steps < 4:
        return trajectories
    s = path_smoother(steps, float(lam)).to(trajectories.device, trajectories.dtype)
    return torch.einsum("ij,...jc->...ic", s, trajectories)


def batch_nms(
    trajectories: torch.Tensor,
    scores: torch.Tensor,
    n_modes: int,
    distance: float,
    classes: torch.Tensor | None = None,
) -> torch.Tensor:
    """Indices of the kept modes per scene, by decreasing score (MTR's `batch_nms`).

    Greedy: the best-scoring mode is kept; a mode whose endpoint lies within `distance` of a
    kept one's is suppressed; when fewer than `n_modes` survive, the best suppressed ones
    fill the rest. With `classes`, two modes of different classes are never duplicates of
    each other (NMS within each class: the risk levels of an ERQ model,
    `shared/spec/metrics.md`).

    Args:
        trajectories: `(B, Q, Tf, >=2)` (x, y first).
        scores: `(B, Q)`.
        n_modes: modes to keep, <= Q.
        distance: endpoint distance threshold (m).
        classes: `(Q,)` int, the class of each query, or None (one class).

    Returns:
        `(B, n_modes)` int64 indices into Q.
    """
    b, q = scores.shape
    if n_modes > q:
        raise ValueError(f"batch_nms: cannot keep {n_modes} of {q} modes")
    if classes is not None and classes.shape != (q,):
        raise ValueError(f"batch_nms: classes must be ({q},), got {tuple(classes.shape)}")
    order = scores.argsort(dim=1, descending=True)
    ends = torch.gather(trajectories[:, :, -1, :2], 1, order[..., None].expand(-1, -1, 2))
    near = torch.cdist(ends, ends) < distance  # (B, Q, Q), in score order
    if classes is not None:
        ranked = classes.to(scores.device)[order]  # (B, Q), in score order
        near &= ranked[:, :, None] == ranked[:, None, :]
    # The greedy pass in numpy: up to Q steps of a few operations on (B,) arrays, each
    # several times cheaper than a torch call (a whole pass was 1 ms of a 4-target step).
    near_np = near.cpu().numpy()
    kept = np.zeros((b, q), np.bool_)
    count = np.zeros(b, np.int64)
    for i in range(q):
        take = ~(near_np[:, i] & kept).any(axis=1) & (count < n_modes)
        kept[:, i] = take
        count += take
        if i + 1 >= n_modes and bool((count >= n_modes).all()):
            break  # every scene is full: the rest would not be taken
    # Fill up with the best suppressed modes: rank kept first, then by score order.
    not_kept = torch.from_numpy(~kept).to(scores.device)
    rank = torch.arange(q, device=scores.device)[None].expand(b, -1) + q * not_kept.long()
    picked = rank.argsort(dim=1)[:, :n_modes]
    return torch.gather(order, 1, picked)
