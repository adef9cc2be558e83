"""The classical metrics of `shared/spec/metrics.md`: minADE, minFDE, MR, brier-minFDE.

Pure, vectorised numpy functions. Shapes: N samples, K modes, T future steps; positions in
metres in any common frame. Every metric takes the top k modes by probability, renormalised
over those k (`top_k`); k = 1 is the single most probable mode. Per-sample functions return
`(N,)`; `classical_metrics` averages them, `metrics_by_group` per collision group.

Horizon (`shared/spec/metrics.md`, Groups and horizon): a non-collision sample is scored over
the whole future, a collision sample over the future steps up to its first ground-truth contact
(`scored_steps`), so that a row does not measure the scripted stop after a crash. The same
metrics over the whole future for every sample are the "full 5 s" table beside it.

The tailored safety-critical metrics (risk, collision velocity and time, collision miss rate,
collision probability) are in `predictor.safety`.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from predictor._types import BoolArray, FloatArray, IntArray
from predictor.contract.window import COLLISION_GROUPS

MISS_THRESHOLD = 2.0
"""minFDE above this (m) is a miss (the Argoverse 2 convention)."""
CONTACT_TOLERANCE = 1e-6
"""Slack (s) when a future step's time is compared with a recorded contact time: both are
multiples of the 0.05 s recording step, read back as floats."""
HORIZONS = ("contact", "full")
"""The horizons the classical metrics are scored over: up to the contact for collision samples
(the spec's main table), or the full future for every sample."""


def scored_steps(
    valid: ArrayLike,
    group: ArrayLike,
    collision_time: ArrayLike,
    times: ArrayLike,
    horizon: str = "contact",
) -> BoolArray:
    """`(N, T)` the future steps each sample is scored over.

    Non-collision samples (group 0 of `COLLISION_GROUPS`): every valid step. Collision
    samples with `horizon="contact"`: the valid steps at or before the first ground-truth
    contact (the contact step itself when it lies on the future grid; on the 10 Hz grid of a
    20 Hz recording otherwise the step 0.05 s before it). `horizon="full"`: every valid step.

    Args:
        valid: `(N, T)` bool, the target is recorded at that step.
        group: `(N,)` int, index into `COLLISION_GROUPS`.
        collision_time: `(N,)` s after the prediction time of the first contact (NaN: none).
        times: `(T,)` s after the prediction time of each future step.
        horizon: one of `HORIZONS`.

    Raises:
        ValueError: an unknown horizon or shapes that disagree.
    """
    mask = np.asarray(valid)
    groups = np.asarray(group)
    tc = np.asarray(collision_time, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if horizon not in HORIZONS:
        raise ValueError(f"unknown horizon {horizon!r}; known: {', '.join(HORIZONS)}")
    if mask.ndim != 2 or groups.shape != mask.shape[:1] or tc.shape != mask.shape[:1]:
        raise ValueError(
            f"valid (N, T), group (N,) and collision_time (N,) disagree: {mask.shape}, "
            f"{groups.shape}, {tc.shape}"
        )
    if t.shape != mask.shape[1:]:
        raise ValueError(f"times must be (T,) = ({mask.shape[1]},), got {t.shape}")
    if horizon == "full":
        return mask.astype(np.bool_)
    collided = groups != COLLISION_GROUPS.index("non_collision")
    before = t[None, :] <= np.where(collided, tc, np.inf)[:, None] + CONTACT_TOLERANCE
    scored: BoolArray = mask.astype(np.bool_) & before
    return scored


def _check(
    trajectories: ArrayLike, ground_truth: ArrayLike, valid: ArrayLike | None
) -> tuple[FloatArray, FloatArray, BoolArray]:
    pred = np.asarray(trajectories, dtype=np.float64)
    gt = np.asarray(ground_truth, dtype=np.float64)
    if pred.ndim != 4 or pred.shape[-1] != 2:
        raise ValueError(f"trajectories must be (N, K, T, 2), got {pred.shape}")
    if gt.shape != (pred.shape[0], pred.shape[2], 2):
        raise ValueError(
            f"ground truth must be (N, T, 2) = {(pred.shape[0], pred.shape[2], 2)}, got {gt.shape}"
        )
    if valid is None:
        mask = np.ones(gt.shape[:2], dtype=np.bool_)
    else:
        mask = np.asarray(valid)
        if mask.dtype != np.bool_ or mask.shape != gt.shape[:2]:
            raise ValueError(f"valid must be a boolean (N, T) array, got {mask.dtype} {mask.shape}")
    if not mask.any(axis=1).all():
        raise ValueError("every sample needs at least one valid ground-truth step")
    if not (np.isfinite(pred).all() and np.isfinite(gt[mask]).all()):
        raise ValueError("trajectories and valid ground truth must be finite")
    return pred, gt, mask


def top_k_order(probabilities: ArrayLike, k: int) -> IntArray:
    """`(N, k')` the modes of the k most probable, by decreasing probability `(N, K)`.

    k' = min(k, K); ties keep the input order.
    """
    prob = np.asarray(probabilities, dtype=np.float64)
    order: IntArray = np.argsort(-prob, axis=1, kind="stable")[:, :k]
    return order


def top_k(
    trajectories: ArrayLike, probabilities: ArrayLike, k: int
) -> tuple[FloatArray, FloatArray]:
    """The k most probable modes, probabilities renormalised over them.

    Args:
        trajectories: `(N, K, T, 2)`.
        probabilities: `(N, K)`, non-negative (they need not sum to 1).
        k: modes to keep; all K if K < k.

    Returns:
        `(N, k', T, 2)` and `(N, k')` with k' = min(k, K), by decreasing probability (ties
        keep the input order); each row of probabilities sums to 1 (uniform if all are 0).

    Raises:
        ValueError: shapes disagree, no mode, k < 1, or a probability is negative or not
            finite.
    """
    pred = np.asarray(trajectories, dtype=np.float64)
    prob = np.asarray(probabilities, dtype=np.float64)
    if pred.ndim != 4 or prob.shape != pred.shape[:2]:
        raise ValueError(
            f"probabilities must be (N, K) = {pred.shape[:2]} for trajectories (N, K, T, 2), "
            f"got {prob.shape}"
        )
    if k < 1:
        raise ValueError(f"k must be >= 1, got {k}")
    if pred.shape[1] == 0:
        raise ValueError(f"trajectories need at least one mode, got {pred.shape}")
    if not np.isfinite(prob).all() or (prob < 0).any():
        raise ValueError("probabilities must be finite and >= 0")
    order = top_k_order(prob, k)
    kept = np.take_along_axis(prob, order, axis=1)
    # Scaled by the row's largest first: a sum of probabilities near 1.8e308 would overflow.
    kept = kept / np.where(kept[:, :1] > 0, kept[:, :1], 1.0)
    total = kept.sum(axis=1, keepdims=True)
    kept = np.where(total > 0, kept / np.where(total > 0, total, 1.0), 1.0 / kept.shape[1])
    return np.take_along_axis(pred, order[:, :, None, None], axis=1), kept


def displacement(
    trajectories: ArrayLike, ground_truth: ArrayLike, valid: ArrayLike | None = None
) -> tuple[FloatArray, FloatArray]:
    """Per mode: the mean L2 error over valid steps and the L2 error at the last valid step.

    Args:
        trajectories: `(N, K, T, 2)`.
        ground_truth: `(N, T, 2)`.
        valid: `(N, T)` bool, the ground truth exists (default: all).

    Returns:
        ADE `(N, K)` and FDE `(N, K)` in metres.
    """
    pred, gt, mask = _check(trajectories, ground_truth, valid)
    err = np.linalg.norm(pred - gt[:, None], axis=-1)  # (N, K, T)
    # np.where, not a product: an invalid step may hold anything (NaN marks it missing).
    ade = np.where(mask[:, None], err, 0.0).sum(axis=-1) / mask.sum(axis=1)[:, None]
    last = mask.shape[1] - 1 - np.argmax(mask[:, ::-1], axis=1)
    fde = np.take_along_axis(err, last[:, None, None], axis=2)[..., 0]
    return ade, fde


def min_ade(
    trajectories: ArrayLike, ground_truth: ArrayLike, valid: ArrayLike | None = None
) -> FloatArray:
    """MinADE per sample `(N,)` (m): the smallest mean L2 error over the modes given."""
    ade: FloatArray = displacement(trajectories, ground_truth, valid)[0].min(axis=1)
    return ade


def min_fde(
    trajectories: ArrayLike, ground_truth: ArrayLike, valid: ArrayLike | None = None
) -> FloatArray:
    """MinFDE per sample `(N,)` (m): the smallest final L2 error over the modes given."""
    fde: FloatArray = displacement(trajectories, ground_truth, valid)[1].min(axis=1)
    return fde


def miss(min_fde_values: ArrayLike, threshold: float = MISS_THRESHOLD) -> BoolArray:
    """Whether each sample is a miss `(N,)`: minFDE > `threshold` (m)."""
    return np.asarray(min_fde_values, dtype=np.float64) > threshold


def brier_min_fde(
    trajectories: ArrayLike,
    probabilities: ArrayLike,
    ground_truth: ArrayLike,
    valid: ArrayLike | None = None,
) -> FloatArray:
    """Per-sample brier-minFDE `(N,)`: minFDE + (1 - p)^2.

    p is the probability of the mode that attains minFDE (the first such mode on ties).
    Give probabilities renormalised over the modes given (`top_k`).
    """
    prob = np.asarray(probabilities, dtype=np.float64)
    _, fde = displacement(trajectories, ground_truth, valid)
    if prob.shape != fde.shape:
        raise ValueError(f"probabilities must be (N, K) = {fde.shape}, got {prob.shape}")
    best = fde.argmin(axis=1)
    rows = np.arange(len(best))
    brier: FloatArray = fde[rows, best] + (1.0 - prob[rows, best]) ** 2
    return brier


def classical_metrics(
    trajectories: ArrayLike,
    probabilities: ArrayLike,
    ground_truth: ArrayLike,
    valid: ArrayLike | None = None,
    k: int = 6,
    miss_threshold: float = MISS_THRESHOLD,
) -> dict[str, float]:
    """minADE, minFDE, MR and brier-minFDE of the top k modes, averaged over the samples.

    Args:
        trajectories: `(N, K, T, 2)`.
        probabilities: `(N, K)`.
        ground_truth: `(N, T, 2)`.
        valid: `(N, T)` bool (default: all).
        k: modes by probability (renormalised over them).
        miss_threshold: the MR threshold (m).

    Returns:
        `{"minADE", "minFDE", "MR", "brier_minFDE", "count"}`; NaN metrics for N = 0.
    """
    pred = np.asarray(trajectories, dtype=np.float64)
    if pred.shape[0] == 0:
        nan = float("nan")
        return {"minADE": nan, "minFDE": nan, "MR": nan, "brier_minFDE": nan, "count": 0.0}
    top, prob = top_k(pred, probabilities, k)
    ade, fde = displacement(top, ground_truth, valid)
    best = fde.argmin(axis=1)
    rows = np.arange(len(best))
    min_f = fde[rows, best]
    return {
        "minADE": float(ade.min(axis=1).mean()),
        "minFDE": float(min_f.mean()),
        "MR": float(miss(min_f, miss_threshold).mean()),
        "brier_minFDE": float((min_f + (1.0 - prob[rows, best]) ** 2).mean()),
        "count": float(len(best)),
    }


def metrics_by_group(
    trajectories: ArrayLike,
    probabilities: ArrayLike,
    ground_truth: ArrayLike,
    group: ArrayLike,
    valid: ArrayLike | None = None,
    k: int = 6,
) -> Mapping[str, dict[str, float]]:
    """`classical_metrics` per collision group (`COLLISION_GROUPS`) and over `all`.

    Args:
        trajectories: `(N, K, T, 2)`.
        probabilities: `(N, K)`.
        ground_truth: `(N, T, 2)`.
        group: `(N,)` int, index into `COLLISION_GROUPS` (as `Samples.group`).
        valid: `(N, T)` bool (default: all).
        k: modes by probability (renormalised over them).
    """
    pred = np.asarray(trajectories, dtype=np.float64)
    prob = np.asarray(probabilities, dtype=np.float64)
    gt = np.asarray(ground_truth, dtype=np.float64)
    groups: IntArray = np.asarray(group, dtype=np.int64)
    mask = None if valid is None else np.asarray(valid)
    if groups.shape != (pred.shape[0],):
        raise ValueError(f"group must be (N,) = ({pred.shape[0]},), got {groups.shape}")
    out: dict[str, dict[str, float]] = {}
    for g, name in enumerate(COLLISION_GROUPS):
        sel = groups == g
        out[name] = classical_metrics(
            pred[sel], prob[sel], gt[sel], None if mask is None else mask[sel], k
        )
    out["all"] = classical_metrics(pred, prob, gt, mask, k)
    return out


DISTINCT_DISTANCE = 1.0
"""Endpoints closer than this (m) count as one in `mode_spread`."""


def mode_spread(trajectories: ArrayLike, distance: float = DISTINCT_DISTANCE) -> dict[str, float]:
    """How many different futures the kept modes are: their endpoints, per sample.

    Args:
        trajectories: `(E, K, Tf, 2)` the kept modes, most probable first (m).
        distance: endpoints closer than this are one (m).

    Returns:
        `distinct_endpoints`: the mean number of endpoints left when each mode, in
        probability order, is dropped if it ends within `distance` of one kept before it
        (K where all differ); `nearest_pair_median`: the median over samples of the smallest
        distance between two of a sample's endpoints (m).
    """
    ends = np.asarray(trajectories, dtype=np.float64)[:, :, -1, :2]  # (E, K, 2)
    e, k = ends.shape[:2]
    if e == 0 or k < 2:
        distinct = float(k) if e else float("nan")
        return {"distinct_endpoints": distinct, "nearest_pair_median": float("nan")}
    gap = np.linalg.norm(ends[:, :, None] - ends[:, None], axis=-1)  # (E, K, K)
    # Mode j is a duplicate if it ends near some earlier mode i < j that is itself kept.
    kept = np.ones((e, k), np.bool_)
    for j in range(1, k):
        kept[:, j] = ~((gap[:, j, :j] < distance) & kept[:, :j]).any(axis=1)
    upper = np.triu_indices(k, 1)
    return {
        "distinct_endpoints": float(kept.sum(axis=1).mean()),
        "nearest_pair_median": float(np.median(gap[:, upper[0], upper[1]].min(axis=1))),
    }
