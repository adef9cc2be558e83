"""The tailored safety-critical metrics of `shared/spec/metrics.md`.

Every model alike: the target's footprint (its true length and width, heading from the
tangent of the predicted path, speed from its steps) moves along each predicted mode while
every other vehicle follows its ground-truth future (`Samples.others_future`); `risk`
computes R_0 per future step (`risk.pairwise_risk`) and the first contact with any vehicle
(`risk.first_contact`). Shapes: E samples, K modes, Tf future steps, V other vehicles.

Conventions of the spec: the risk of a mode r_m = max over steps of R_0 / 999; a mode that
makes no contact has contact time 5 s and relative speed 0; k = 1 is the most probable mode,
k = 6 the best of the top 6 (probabilities renormalised over them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

import risk
from predictor._types import AnyArray, BoolArray, FloatArray, IntArray
from predictor.config import TaskConfig
from predictor.contract.window import COLLISION_GROUPS
from predictor.features import OTHERS_LAYOUT, RISK_CHANNELS
from predictor.metrics import top_k, top_k_order
from predictor.samples import Samples

HORIZON = 5.0
"""Contact time (s) given to a mode that makes no contact."""
RISK_MISS = 0.15
"""|r_m - r_gt| above this (normalised risk) is a risk miss."""
VELOCITY_MISS = 2.5
"""Collision velocity error (m/s) above this is a miss."""
TIME_MISS = 0.25
"""Collision time error (s) above this is a miss."""
_FAR = 1.0e6
"""Where absent vehicles are parked for the contact test (m): they never touch anything."""
_STILL = 1.0e-3
"""A tangent shorter than this (m) keeps the previous heading."""
LATERAL_ACCEL_MAX = 8.0
"""The largest |yaw rate x speed| (m/s^2, about 0.8 g) read from a predicted path."""
FRICTION_ACCEL = 8.8
"""mu g (m/s^2) of a dry road, mu = 0.9: the drivability bound of a predicted path, the
friction limit of the simulated drivers (`cosim.drivers.VehicleLimits.mu`)."""


@dataclass(frozen=True)
class ModeOutcomes:
    """What each predicted mode leads to.

    Attributes:
        risk_steps: `(E, K, Tf)` R_0 / 999 at each future step (the risk curve of Fig. 7).
        risk: r_m `(E, K)`, max over steps of R_0 / 999.
        contact: `(E, K)` the mode touches another vehicle's footprint.
        contact_time: `(E, K)` s after onset of the first contact (`HORIZON` if none).
        contact_speed: `(E, K)` relative speed (m/s) at the first contact (0 if none).
    """

    risk_steps: FloatArray
    risk: FloatArray
    contact: BoolArray
    contact_time: FloatArray
    contact_speed: FloatArray

    def subset(self, index: IntArray | BoolArray) -> ModeOutcomes:
        """The outcomes of the samples at `index` (positions or a boolean mask over E)."""
        idx = np.asarray(index)
        return ModeOutcomes(
            risk_steps=self.risk_steps[idx],
            risk=self.risk[idx],
            contact=self.contact[idx],
            contact_time=self.contact_time[idx],
            contact_speed=self.contact_speed[idx],
        )

    @staticmethod
    def concat(parts: list[ModeOutcomes]) -> ModeOutcomes:
        """The outcomes of every part, samples in order (at least one part)."""
        return ModeOutcomes(
            risk_steps=np.concatenate([p.risk_steps for p in parts]),
            risk=np.concatenate([p.risk for p in parts]),
            contact=np.concatenate([p.contact for p in parts]),
            contact_time=np.concatenate([p.contact_time for p in parts]),
            contact_speed=np.concatenate([p.contact_speed for p in parts]),
        )


def _carried_heading(raw: FloatArray, moving: BoolArray) -> FloatArray:
    """`raw` headings `(..., T)` where `moving`, else the last moving one (0 before any)."""
    index = np.where(moving, np.arange(raw.shape[-1]), -1)
    index = np.maximum.accumulate(index, axis=-1)
    out: FloatArray = np.where(
        index >= 0, np.take_along_axis(raw, np.maximum(index, 0), axis=-1), 0.0
    )
    return out


def path_states(
    trajectories: ArrayLike, times: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Heading, speed and yaw rate along predicted paths that start at the origin, heading +x.

    The tangent at each position is the central difference of its neighbours (the origin at
    t = 0 before the first; the last step at the end), so a path that zigzags by a few
    centimetres from step to step does not swing its heading; a tangent shorter than 1 mm
    keeps the previous heading (0, the t0 heading, before any). Yaw rate: the heading change
    from the previous step over its time, within what `LATERAL_ACCEL_MAX` allows at that
    speed (a finite difference of a jittery path would otherwise read tens of rad/s, and the
    DRF would bend round the target).

    Args:
        trajectories: `(..., Tf, 2)` positions (m) at `times`, agent frame.
        times: `(Tf,)` seconds after t0 (> 0, increasing).

    Returns:
        heading (rad), speed (m/s, the central difference's length over its time) and yaw
        rate (rad/s), each `(..., Tf)`.
    """
    xy = np.asarray(trajectories, dtype=np.float64)
    t = np.concatenate([[0.0], np.asarray(times, dtype=np.float64)])
    start = np.zeros((*xy.shape[:-2], 1, 2))
    pts = np.concatenate([start, xy], axis=-2)  # (..., Tf + 1, 2), the origin first
    ahead = np.concatenate([pts[..., 2:, :], pts[..., -1:, :]], axis=-2)
    tangent = ahead - pts[..., :-1, :]  # position i + 1 minus i - 1 (i - 1 at the end)
    span = np.concatenate([t[2:], t[-1:]]) - t[:-1]
    length = np.hypot(tangent[..., 0], tangent[..., 1])
    moving = length > _STILL
    raw = np.arctan2(tangent[..., 1], tangent[..., 0])
    # Carry the last moving tangent's heading forward (0, the t0 heading, before any).
    heading = _carried_heading(raw, moving)
    speed = length / span
    previous = np.concatenate([np.zeros((*heading.shape[:-1], 1)), heading[..., :-1]], axis=-1)
    turn = (heading - previous + np.pi) % (2.0 * np.pi) - np.pi
    bound = LATERAL_ACCEL_MAX / np.maximum(speed, 1.0)
    return heading, speed, np.clip(turn / np.diff(t), -bound, bound)


def chord_kinematics(trajectories: ArrayLike, times: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Speed and yaw rate a car needs to drive paths as drawn, step by step.

    Each step's chord (from the previous position; the origin at t = 0 before the first) has
    a heading; a chord shorter than 1 mm keeps the previous one (0, the t0 heading, before
    any). Speed: the chord's length over its time; yaw rate: the turn from the previous
    chord over that time. Unlike `path_states`, nothing is smoothed or bounded: a path that
    zigzags by centimetres from step to step needs that zigzag steered.

    Args:
        trajectories: `(..., Tf, 2)` positions (m) at `times`, agent frame (origin at t0,
            heading +x).
        times: `(Tf,)` seconds after t0 (> 0, increasing).

    Returns:
        speed (m/s) and |yaw rate| (rad/s), each `(..., Tf)`.
    """
    xy = np.asarray(trajectories, dtype=np.float64)
    t = np.concatenate([[0.0], np.asarray(times, dtype=np.float64)])
    pts = np.concatenate([np.zeros((*xy.shape[:-2], 1, 2)), xy], axis=-2)
    chord = np.diff(pts, axis=-2)  # (..., Tf, 2)
    length = np.hypot(chord[..., 0], chord[..., 1])
    raw = np.arctan2(chord[..., 1], chord[..., 0])
    heading = _carried_heading(raw, length > _STILL)
    previous = np.concatenate([np.zeros((*heading.shape[:-1], 1)), heading[..., :-1]], axis=-1)
    turn = np.abs((heading - previous + np.pi) % (2.0 * np.pi) - np.pi)
    dt = np.diff(t)
    return length / dt, turn / dt


def lateral_acceleration(trajectories: ArrayLike, times: ArrayLike) -> FloatArray:
    """`(..., Tf)` |speed x yaw rate| (m/s^2) of `chord_kinematics`: what each step needs."""
    speed, yaw_rate = chord_kinematics(trajectories, times)
    out: FloatArray = speed * yaw_rate
    return out


def drivability(
    trajectories: ArrayLike, times: ArrayLike, valid: ArrayLike | None = None
) -> dict[str, float]:
    """How drivable paths are: the lateral acceleration they need against friction.

    Read by `chord_kinematics`: the path as drawn, step by step.

    Args:
        trajectories: `(E, K, Tf, 2)` modes (or `(E, Tf, 2)` recorded paths), agent frame.
        times: `(Tf,)` seconds after t0.
        valid: `(E, Tf)` steps to count (recorded paths end where the target left); None:
            all.

    Returns:
        `within_friction`: the share of counted steps needing at most `FRICTION_ACCEL`;
        `lat_accel_median`, `lat_accel_p95` (m/s^2) and `yaw_rate_median` (rad/s) over them;
        `steps`: how many.
    """
    speed, yaw = chord_kinematics(trajectories, times)
    accel = speed * yaw
    mask = np.ones(accel.shape, np.bool_)
    if valid is not None:
        v = np.asarray(valid, np.bool_)
        mask = np.broadcast_to(v if accel.ndim == 2 else v[:, None, :], accel.shape)
    a, w = accel[mask], yaw[mask]
    if a.size == 0:
        nan = float("nan")
        return dict(within_friction=nan, lat_accel_median=nan, lat_accel_p95=nan,
                    yaw_rate_median=nan, steps=0.0)  # fmt: skip
    return {
        "within_friction": float(np.mean(a <= FRICTION_ACCEL)),
        "lat_accel_median": float(np.median(a)),
        "lat_accel_p95": float(np.percentile(a, 95)),
        "yaw_rate_median": float(np.median(w)),
        "steps": float(a.size),
    }


def _mode_states(
    xy: FloatArray,
    others_future: AnyArray,
    others_valid: BoolArray,
    target_size: FloatArray,
    target_mass: FloatArray,
    task: TaskConfig,
) -> tuple[risk.VehicleStates, risk.VehicleStates]:
    """The target along every mode `(E, K, Tf)` and the other vehicles `(E, 1, V, Tf)`."""
    heading, speed, yaw_rate = path_states(xy, task.future_times)
    size = target_size[:, None, None, :]
    target = risk.VehicleStates(
        x=xy[..., 0],
        y=xy[..., 1],
        heading=heading,
        speed=speed,
        yaw_rate=yaw_rate,
        length=size[..., 0],
        width=size[..., 1],
        mass=target_mass[:, None, None],
    )
    o = others_future.astype(np.float64)
    f = OTHERS_LAYOUT.index

    def field(name: str, absent: float) -> FloatArray:
        value: FloatArray = np.where(others_valid, o[..., f(name)], absent)[:, None]
        return value

    others = risk.VehicleStates(
        x=field("x", _FAR),
        y=field("y", _FAR),
        heading=field("heading", 0.0),
        speed=np.maximum(field("speed", 0.0), 0.0),
        yaw_rate=field("yaw_rate", 0.0),
        length=field("length", 4.5),
        width=field("width", 1.8),
        mass=field("mass", 1500.0),
    )
    return target, others


def _first_contacts(
    target: risk.VehicleStates, others: risk.VehicleStates, tf: int
) -> tuple[IntArray, FloatArray]:
    """Per mode `(E, K)`: the future step of the first contact (`tf` if none), its speed."""
    e, k = target.x.shape[:2]
    boxes_t = target.boxes()[:, :, None]  # (E, K, 1, Tf, 5)
    boxes_o = others.boxes()  # (E, 1, V, Tf, 5)
    contact = risk.first_contact(
        boxes_t, boxes_o, target.velocity()[:, :, None], others.velocity()
    )  # (E, K, V)
    frame = np.where(contact.frame >= 0, contact.frame, tf)
    if not frame.shape[-1]:
        return np.full((e, k), tf), np.zeros((e, k))
    partner = frame.argmin(axis=-1)
    speed = np.take_along_axis(contact.relative_speed, partner[..., None], axis=-1)[..., 0]
    first: IntArray = frame.min(axis=-1)
    return first, speed


def mode_outcomes(trajectories: ArrayLike, samples: Samples, task: TaskConfig) -> ModeOutcomes:
    """Risk and first contact of every mode against the other vehicles' true futures.

    Args:
        trajectories: `(E, K, Tf, 2)` predicted positions (m), agent frame.
        samples: the E samples (their `others_future`, `target_size`, `target_mass`).
        task: supplies the future times.
    """
    xy = np.asarray(trajectories, dtype=np.float64)
    e, _, tf = xy.shape[:3]
    if len(samples) != e:
        raise ValueError(f"{e} predictions for {len(samples)} samples")
    valid = samples.others_valid
    target, others = _mode_states(
        xy, samples.others_future, valid, samples.target_size, samples.target_mass, task
    )
    pair = risk.pairwise_risk(target, others, valid=valid[:, None])
    steps = pair.R_0 / risk.DEFAULT_RISK_PARAMS.risk_cap  # (E, K, Tf)
    first, speed_at = _first_contacts(target, others, tf)
    touches = first < tf
    times = np.asarray(task.future_times)
    return ModeOutcomes(
        risk_steps=steps,
        risk=steps.max(axis=-1),
        contact=touches,
        contact_time=np.where(touches, times[np.minimum(first, tf - 1)], HORIZON),
        contact_speed=np.where(touches, speed_at, 0.0),
    )


def contact_probability(probabilities: ArrayLike, contact: BoolArray) -> FloatArray:
    """P `(E,)`, the estimated collision probability of Section VI.B.

    The sum of the probabilities `(E, k)` (renormalised over the k modes given) of the modes
    that make contact (`contact` `(E, k)`).
    """
    p: FloatArray = (np.asarray(probabilities, dtype=np.float64) * contact).sum(axis=1)
    return p


def collision_probability(
    trajectories: ArrayLike,
    probabilities: ArrayLike,
    others_future: AnyArray,
    others_valid: BoolArray,
    target_size: FloatArray,
    target_mass: FloatArray,
    task: TaskConfig,
    k: int = 6,
) -> FloatArray:
    """The estimated collision probability P of `shared/spec/metrics.md` per sample `(E,)`.

    P = the sum of the renormalised probabilities of the top `k` modes that make contact
    with another vehicle following its ground-truth future: `contact_probability` of the
    contact test of `mode_outcomes`, without the risk. For the loop, where there is no
    `Samples`: the arrays a sample would hold (`predictor.samples.others_future`).

    Args:
        trajectories: `(E, K, Tf, 2)` predicted positions (m), agent frame.
        probabilities: `(E, K)`.
        others_future: `(E, V, Tf, len(OTHERS_LAYOUT))` the other vehicles, agent frame.
        others_valid: `(E, V, Tf)`.
        target_size: `(E, 2)` the target's length and width (m).
        target_mass: `(E,)` (kg).
        task: supplies the future times.
        k: modes.
    """
    top, p = top_k(trajectories, probabilities, k)
    target, others = _mode_states(top, others_future, others_valid, target_size, target_mass, task)
    first, _ = _first_contacts(target, others, top.shape[2])
    return contact_probability(p, first < top.shape[2])


def top_modes(
    trajectories: ArrayLike,
    probabilities: ArrayLike,
    k: int,
    *,
    risk_query: ArrayLike | None = None,
    mode_risk: ArrayLike | None = None,
) -> tuple[FloatArray, FloatArray, AnyArray | None, FloatArray | None]:
    """The k most probable modes (`top_k`) with their risk intentions and APR risk.

    Args:
        trajectories: `(E, K, Tf, 2)`.
        probabilities: `(E, K)`.
        k: modes kept.
        risk_query: `(E, K)` the risk intention of each mode, or None.
        mode_risk: `(E, K, Tf, 3)` the APR head's risk channels of each mode, or None.

    Returns:
        The trajectories `(E, k, Tf, 2)`, their renormalised probabilities `(E, k)` and,
        for the same modes, `risk_query` `(E, k)` and `mode_risk` `(E, k, Tf, 3)` (float64)
        or None where none was given.
    """
    top, p = top_k(trajectories, probabilities, k)
    order = top_k_order(probabilities, k)
    query = None if risk_query is None else np.take_along_axis(np.asarray(risk_query), order, 1)
    head = (
        None
        if mode_risk is None
        else np.take_along_axis(
            np.asarray(mode_risk, dtype=np.float64), order[..., None, None], axis=1
        )
    )
    return top, p, query, head


def roc_auc(scores: ArrayLike, positive: ArrayLike) -> float:
    """Area under the ROC curve of `scores` `(N,)` as a detector of `positive` `(N,)` bool.

    The Mann-Whitney statistic, ties counted half; NaN without both classes.
    """
    s = np.asarray(scores, dtype=np.float64)
    pos = np.asarray(positive, dtype=np.bool_)
    n_pos, n_neg = int(pos.sum()), int((~pos).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(s, kind="stable")
    ranks = np.empty(len(s))
    sorted_s = s[order]
    # Average ranks over ties.
    _, first, counts = np.unique(sorted_s, return_index=True, return_counts=True)
    avg = first + (counts - 1) / 2.0 + 1.0
    ranks[order] = np.repeat(avg, counts)
    return float((ranks[pos].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def ground_truth_risk(samples: Samples) -> FloatArray:
    """r_gt `(E,)`: max over the valid future steps of the true R_0 / 999 (`future_risk`)."""
    r_channel = RISK_CHANNELS.index("risk")
    future_r = samples.future_risk[..., r_channel] * samples.future_valid[:, 0]
    r_gt: FloatArray = future_r.max(axis=1).astype(np.float64)
    return r_gt


def _pick(errors: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per sample `(N, K)` the top-1 error (mode 0) and the smallest error over the modes."""
    return errors[:, 0], errors.min(axis=1)


def _mean(x: AnyArray) -> float:
    return float(np.mean(x)) if x.size else float("nan")


def tailored_metrics(
    outcomes: ModeOutcomes,
    probabilities: ArrayLike,
    samples: Samples,
    risk_query: ArrayLike | None = None,
    risk_levels: tuple[float, ...] = (),
    mode_risk: ArrayLike | None = None,
) -> dict[str, float]:
    """The tailored metrics from the outcomes of the top modes (see `safety_metrics`).

    Args:
        outcomes: `mode_outcomes` of the top k modes `(E, k)`, most probable first.
        probabilities: `(E, k)` renormalised over those k modes (`top_k`).
        samples: the E samples (ground truth).
        risk_query: `(E, k)` int, the risk intention of each of those modes; None to skip.
        risk_levels: the raw levels `risk_query` indexes.
        mode_risk: `(E, k, Tf, 3)` the APR head's risk channels of those modes; None to skip.
    """
    p = np.asarray(probabilities, dtype=np.float64)
    if p.shape != outcomes.contact.shape or len(samples) != p.shape[0]:
        raise ValueError(
            f"probabilities {p.shape}, outcomes {outcomes.contact.shape} and "
            f"{len(samples)} samples disagree"
        )
    r_gt = ground_truth_risk(samples)
    collided = samples.group != COLLISION_GROUPS.index("non_collision")
    safe = ~collided

    risk_err = np.abs(outcomes.risk - r_gt[:, None])[safe]
    velo_err = np.abs(outcomes.contact_speed - samples.collision_rel_speed[:, None])[collided]
    time_err = np.abs(outcomes.contact_time - samples.collision_time[:, None])[collided]
    r1, r6 = _pick(risk_err)
    v1, v6 = _pick(velo_err)
    t1, t6 = _pick(time_err)
    p_coll = contact_probability(p, outcomes.contact)
    metrics: dict[str, float] = {
        "MSE_risk_k1": _mean((100.0 * r1) ** 2),
        "MSE_risk_k6": _mean((100.0 * r6) ** 2),
        "MR_risk_k6": _mean(r6 > RISK_MISS),
        "MSE_velo_k1": _mean(v1**2),
        "MSE_velo_k6": _mean(v6**2),
        "MR_velo_k6": _mean(v6 > VELOCITY_MISS),
        "MSE_time_k1": _mean(t1**2),
        "MSE_time_k6": _mean(t6**2),
        "MR_time_k6": _mean(t6 > TIME_MISS),
        "MR_coll_k1": _mean(~outcomes.contact[collided, 0]),
        "MR_coll_k6": _mean(~outcomes.contact[collided].any(axis=1)),
        "P_coll_collision": _mean(p_coll[collided]),
        "P_coll_non_collision": _mean(p_coll[safe]),
        "P_coll_all": _mean(p_coll),
        "AUC_P_coll": roc_auc(p_coll, collided),
        "n_collision": float(collided.sum()),
        "n_non_collision": float(safe.sum()),
    }
    if risk_query is not None:
        query = np.asarray(risk_query)
        for j, level in enumerate(risk_levels):
            mine = query == j
            metrics[f"crash_rate_q{level:g}"] = _mean(outcomes.contact[mine])
            metrics[f"mean_R0_q{level:g}"] = _mean(
                outcomes.risk[mine] * risk.DEFAULT_RISK_PARAMS.risk_cap
            )
            metrics[f"modes_q{level:g}"] = float(mine.sum())
    if mode_risk is not None:
        r_channel = RISK_CHANNELS.index("risk")
        r_head = np.asarray(mode_risk, dtype=np.float64)[..., r_channel].max(axis=-1)  # (E, k)
        head_err = np.abs(r_head - r_gt[:, None])
        h1, h6 = _pick(head_err[safe])
        metrics["APR_MSE_risk"] = _mean((100.0 * h1) ** 2)
        metrics["APR_MSE_risk_k6"] = _mean((100.0 * h6) ** 2)
        metrics["APR_MAE_risk"] = _mean(head_err[:, 0])
    return metrics


def safety_metrics(
    trajectories: ArrayLike,
    probabilities: ArrayLike,
    samples: Samples,
    task: TaskConfig,
    risk_query: ArrayLike | None = None,
    risk_levels: tuple[float, ...] = (),
    mode_risk: ArrayLike | None = None,
    k: int = 6,
) -> dict[str, float]:
    """The tailored metrics over the samples (see the module docstring).

    Args:
        trajectories: `(E, K, Tf, 2)` predicted modes, agent frame.
        probabilities: `(E, K)`.
        samples: the ground truth.
        task: the time grid.
        risk_query: `(E, K)` the risk intention that produced each mode (ERQ models), for the
            per-level crash rate and risk (Table VIII); None to skip.
        risk_levels: the raw levels `risk_query` indexes.
        mode_risk: `(E, K, Tf, 3)` the APR head's predicted risk channels per mode, for the
            head's own error against r_gt; None to skip.
        k: modes (6 in the paper).

    Returns:
        `MSE_risk_k1`, `MSE_risk_k6`, `MR_risk_k6` (non-collision samples); `MSE_velo_k1`,
        `MSE_velo_k6`, `MR_velo_k6`, `MSE_time_k1`, `MSE_time_k6`, `MR_time_k6`,
        `MR_coll_k1`, `MR_coll_k6` (collision samples); `P_coll_collision`,
        `P_coll_non_collision`, `P_coll_all`, `AUC_P_coll` (P over the top k, renormalised);
        with `risk_query` `crash_rate_q{level}`, `mean_R0_q{level}` (mean over the top k
        modes of that level of their max R_0, raw 0..999) and `modes_q{level}` per level;
        with `mode_risk` `APR_MSE_risk` (the most probable mode's head risk, max over steps,
        against r_gt, non-collision samples, x 100 squared as MSE_risk), `APR_MSE_risk_k6`
        (the best of the top k) and `APR_MAE_risk` (most probable mode, all samples); the
        sample counts `n_collision`, `n_non_collision`. NaN where a population is empty.
        Units: MSE_risk in (100 r)^2, MSE_velo in (m/s)^2, MSE_time in s^2.
    """
    top, p, query, head = top_modes(
        trajectories, probabilities, k, risk_query=risk_query, mode_risk=mode_risk
    )
    return tailored_metrics(mode_outcomes(top, samples, task), p, samples, query, risk_levels, head)
