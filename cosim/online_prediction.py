"""The predictor in the loop: history buffers, one batched prediction per step, online metrics.

Each step the loop appends the frame to every vehicle's history (ring arrays, O(vehicles) per
step), and every `predict_every`-th step (and at every hazard onset) predicts all targets in
one batched call (`predictor.samples.samples_from_history`, the conversion training uses).
When an event's window ends, its predictions are scored against what happened: minADE/minFDE
of the prediction made at the onset, and the estimated collision probability P
(`shared/spec/metrics.md`: the top-6 modes of the target against every other vehicle's
ground-truth future) of every prediction made during the event, which gives the collision
warning of `shared/spec/metrics.md` (P >= tau for n consecutive 0.1 s steps, the rule
`cosim.assist.DEFAULT_RULES` holds for the predictor): its lead time (first raised warning
from 2 s before the onset to the contact) and its false alarms (a warning raised from 2 s
before to 5 s after the onset of an event without collision).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from cosim.history import HistoryBuffer
from cosim.simulation import Frame
from cosim.warning import WARNING_STRIDE, WarningRule
from predictor.baselines import PHYSICS_MODELS, PhysicsPredictor
from predictor.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint
from predictor.config import DEFAULT_RUNTIME, TaskConfig
from predictor.contract.window import STEP_LENGTH, WINDOW, WINDOW_AFTER, WINDOW_BEFORE
from predictor.metrics import min_ade, min_fde, top_k
from predictor.prediction import Predictor
from predictor.safety import collision_probability
from predictor.samples import (
    STATE_COLUMNS,
    EventWindow,
    LanePoints,
    event_window,
    others_future,
    resample_lanes,
    samples_from_history,
    to_agent_frame,
)

EARLIEST_WARNING = -2.0
"""Seconds before the onset from which a raised warning counts for its event (the spec's)."""


def warning_rule(predictor: str) -> WarningRule:
    """The warning rule of a run's predictor: the one `--assist` uses for it.

    A physics model takes constant velocity's (`cv`), a checkpoint the shipped risk-aware
    model's, as `cosim.assist.choose_assist` does for a checkpoint path.
    """
    from cosim.assist import DEFAULT_RULES

    return DEFAULT_RULES["cv" if predictor in PHYSICS_MODELS else "risk_aware"]


# ---------------------------------------------------------------- the predictor


@dataclass(frozen=True)
class PredictorChoice:
    """The predictor a run uses.

    Attributes:
        name: `none`, a physics model (`cv`, `ca`) or the checkpoint's JSON path.
        model: None for `none`.
        task: the model's sample definition.
        warning: why the run does not use what it was meant to (the shipped checkpoint is
            missing), or None.
    """

    name: str
    model: Predictor | None
    task: TaskConfig
    warning: str | None = None


def choose_predictor(
    spec: str | None,
    default: Path = DEFAULT_CHECKPOINT,
    runtime: str = DEFAULT_RUNTIME,
    on_export: Callable[[Path], None] | None = None,
) -> PredictorChoice:
    """Resolve `--predictor`: None (the shipped checkpoint), `none`, `cv`, `ca` or a path.

    Only a missing shipped checkpoint falls back (to constant velocity, with a warning); a
    checkpoint named by the user that cannot be loaded is an error. A checkpoint predicts in
    `runtime` (`predictor.config.RUNTIMES`; `predictor.runtime.runtime_predictor`), its
    exported graph made first if it has none that matches (`on_export(path)` is told).

    Raises:
        ValueError: a named checkpoint is missing, malformed or does not fit its model (the
            message of `predictor.checkpoint.load_checkpoint`), or its exported graph is
            refused (`predictor.runtime.onnx_predictor`).
    """
    if spec == "none":
        return PredictorChoice("none", None, TaskConfig())
    if spec in PHYSICS_MODELS:
        return PredictorChoice(spec, PhysicsPredictor(spec, TaskConfig()), TaskConfig())
    path = default if spec is None else Path(spec)
    if spec is None and not path.is_file():
        task = TaskConfig()
        return PredictorChoice(
            "cv",
            PhysicsPredictor("cv", task),
            task,
            f"the shipped checkpoint {path} is missing: predicting with constant velocity (cv)",
        )
    import torch

    # A batch of a few targets: more intra-op threads only spin against SUMO and each other.
    torch.set_num_threads(1)
    from predictor.runtime import runtime_predictor

    model, info = load_checkpoint(path)
    predictor = runtime_predictor(model, path.stem, runtime, on_export=on_export)
    return PredictorChoice(str(path), predictor, info.config.task)


# ---------------------------------------------------------------- predictions


@dataclass(frozen=True)
class StepPredictions:
    """The predictions of one step for E targets (K modes, Tf future steps).

    Attributes:
        step: the step predicted from.
        target_id: `(E,)` SUMO ids.
        trajectories: `(E, K, Tf, 2)` agent frame (m), modes by decreasing probability.
        world: `(E, K, Tf, 2)` the same in the world frame (m).
        probabilities: `(E, K)`.
        origin: `(E, 3)` each target's world x, y (m), heading (rad) now.
        risk: `(E, Tf)` the predicted risk R_0 / 999 of the most probable mode (a model with
            a risk head), or None.
    """

    step: int
    target_id: list[str]
    trajectories: Any
    world: Any
    probabilities: Any
    origin: Any
    risk: Any | None


@dataclass(frozen=True)
class EventScore:
    """How the predictor did on one finished event.

    Attributes:
        event_id: the event.
        collision: the target collided within the window.
        min_ade, min_fde: of the top-6 modes predicted at the onset (m); NaN when the onset
            was not predicted.
        steps: `(S,)` the steps predicted during the event (trigger to contact or window end).
        p_collision: `(S,)` the estimated collision probability of each.
        lead_time: seconds from the first raised warning (the run's `WarningRule`, from 2 s
            before the onset) to the contact (collision events warned in time), else None.
        false_alarm: an event without collision with a warning raised from 2 s before to
            5 s after its onset.
    """

    event_id: int
    collision: bool
    min_ade: float
    min_fde: float
    steps: Any
    p_collision: Any
    lead_time: float | None
    false_alarm: bool


@dataclass
class OnlineMetrics:
    """The predictor's online figures over a run (printed by `cosim run`, in `run.json`)."""

    predictor: str = "none"
    warning: str | None = None
    warning_rule: str = ""
    predicted_steps: int = 0
    predictions: int = 0
    predict_seconds: float = 0.0
    events: int = 0
    onset_min_ade: float = math.nan
    onset_min_fde: float = math.nan
    collisions: int = 0
    collisions_warned: int = 0
    mean_lead_time: float = math.nan
    non_collisions: int = 0
    false_alarms: int = 0
    false_alarm_rate: float = math.nan
    scores: list[EventScore] = field(default_factory=list, repr=False)

    def add(self, score: EventScore) -> None:
        """Count one finished event."""
        self.scores.append(score)
        s = self.scores
        self.events = len(s)
        ade = [x.min_ade for x in s if math.isfinite(x.min_ade)]
        fde = [x.min_fde for x in s if math.isfinite(x.min_fde)]
        self.onset_min_ade = float(np.mean(ade)) if ade else math.nan
        self.onset_min_fde = float(np.mean(fde)) if fde else math.nan
        hits = [x for x in s if x.collision]
        leads = [x.lead_time for x in hits if x.lead_time is not None]
        self.collisions, self.collisions_warned = len(hits), len(leads)
        self.mean_lead_time = float(np.mean(leads)) if leads else math.nan
        safe = [x for x in s if not x.collision]
        self.non_collisions = len(safe)
        self.false_alarms = sum(x.false_alarm for x in safe)
        self.false_alarm_rate = self.false_alarms / len(safe) if safe else math.nan

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN as None), without the per-event scores."""
        out: dict[str, Any] = {}
        for k, v in vars(self).items():
            if k != "scores":
                out[k] = None if isinstance(v, float) and not math.isfinite(v) else v
        return out

    def summary(self) -> str:
        """Two lines for the terminal."""
        if self.predictor == "none":
            return "predictor: none"
        ms = 1e3 * self.predict_seconds / max(self.predicted_steps, 1)
        return (
            f"predictor {self.predictor}: {self.predicted_steps} steps predicted "
            f"({ms:.1f} ms per batched call); at the onsets of {self.events} events minADE "
            f"{self.onset_min_ade:.2f} m, minFDE {self.onset_min_fde:.2f} m\n"
            f"collision warning ({self.warning_rule}): {self.collisions_warned} of "
            f"{self.collisions} collisions warned, mean lead time {self.mean_lead_time:.2f} s; "
            f"false alarms {self.false_alarms} of {self.non_collisions} events without "
            f"collision ({100 * self.false_alarm_rate:.0f}%)"
        )


class PredictionLoop:
    """Predicts the targets in the loop and scores the predictions of finished events.

    Args:
        choice: the predictor.
        lanes: `lanes.parquet` of the network.
        predict_every: predict every k-th step (hazard onsets are always predicted).
    """

    def __init__(self, choice: PredictorChoice, lanes: pa.Table, predict_every: int = 1) -> None:
        self.choice = choice
        self.task = choice.task
        self.predict_every = predict_every
        self.lanes: LanePoints = resample_lanes(lanes, self.task.polyline_spacing)
        span = int(self.task.stride * (self.task.history_steps - 1) + 1)
        self.history = HistoryBuffer(span)
        self.rule = warning_rule(choice.name)
        self.metrics = OnlineMetrics(
            predictor=choice.name,
            warning=choice.warning,
            warning_rule=(
                f"P >= {self.rule.threshold:g} for {self.rule.consecutive} steps of 0.1 s"
            ),
        )
        # Per target, its recent predictions (one event window's worth), for scoring.
        self._recent: dict[str, deque[tuple[int, Any, Any, Any]]] = {}

    def push(self, frame: Frame) -> None:
        """Append a frame to the histories (every step, before `predict`)."""
        self.history.push(frame)

    def due(self, step: int, onset: bool) -> bool:
        """Whether `step` is predicted."""
        return self.choice.model is not None and (onset or step % self.predict_every == 0)

    def predict(self, step: int, targets: Sequence[str]) -> StepPredictions | None:
        """Predict `targets` (on the road now) from the current histories, one batched call.

        Only what the targets could observe goes in: not which vehicle is a hazard.

        Args:
            step: the current step.
            targets: SUMO ids.
        """
        import time

        if self.choice.model is None or not targets:
            return None
        t0 = time.perf_counter()
        ids, states, valid, vclass = self.history.history(self.task.stride, self.task.history_steps)
        row = {v: i for i, v in enumerate(ids)}
        samples = samples_from_history(
            ids,
            states,
            valid,
            vclass,
            [row[t] for t in targets],
            self.lanes,
            self.task,
        )
        pred = self.choice.model.predict(samples.batch(np.arange(len(samples))))
        traj = pred.trajectories.detach().cpu().numpy().astype(np.float64)
        prob = pred.probabilities.detach().cpu().numpy().astype(np.float64)
        head = None
        if pred.risk is not None:
            head = pred.risk.detach().cpu().numpy()[..., -1].astype(np.float64)
        out = StepPredictions(
            step=step,
            target_id=list(targets),
            trajectories=traj,
            world=pred.world_trajectories(samples.origin),
            probabilities=prob,
            origin=samples.origin,
            risk=head,
        )
        for e, t in enumerate(targets):
            keep = self._recent.setdefault(t, deque(maxlen=WINDOW))
            keep.append((step, traj[e], prob[e], samples.origin[e]))
        self.metrics.predicted_steps += 1
        self.metrics.predictions += len(targets)
        self.metrics.predict_seconds += time.perf_counter() - t0
        return out

    def forget(self, alive: set[str]) -> None:
        """Drop the stored predictions of vehicles no longer on the road."""
        for vid in [v for v in self._recent if v not in alive]:
            del self._recent[vid]

    def score(
        self,
        event_id: int,
        frames: Sequence[Frame],
        target_id: str,
        trigger_step: int,
        onset_step: int,
        collision_time: float | None,
    ) -> EventScore | None:
        """Score the predictions of a finished event against its window.

        Args:
            event_id: the event.
            frames: its `WINDOW` frames, the onset at `WINDOW_BEFORE`.
            target_id: its target.
            trigger_step: the step its hazard was triggered.
            onset_step: the step of the onset.
            collision_time: seconds after the onset of the target's contact, None if none.

        Returns:
            The score (also counted in `metrics`), or None without a predictor.
        """
        if self.choice.model is None:
            return None
        first = frames[0].step
        end = onset_step + WINDOW - WINDOW_BEFORE  # first step after the window
        if collision_time is not None:
            end = onset_step + round(collision_time / STEP_LENGTH)
        recent = [r for r in self._recent.get(target_id, ()) if max(trigger_step, first) <= r[0]]
        made = [r for r in recent if r[0] < end]
        window = window_of_frames(event_id, frames, target_id)
        ade = fde = math.nan
        at_onset = [r for r in recent if r[0] == onset_step]
        if at_onset:
            ade, fde = self._onset_errors(window, at_onset[0], onset_step - first)
        steps = np.array([r[0] for r in made], np.int64)
        p = np.zeros(len(made))
        if made:
            p = self._collision_probability(window, made, first)
        raised = self._raised(steps, p, onset_step)
        t = (raised - onset_step) * STEP_LENGTH  # (W,) s after the onset
        lead = None
        if collision_time is not None:
            warned = raised[(t >= EARLIEST_WARNING - 1e-9) & (raised < end)]
            if warned.size:
                lead = round((end - int(warned[0])) * STEP_LENGTH, 10)
        alarmed = (t >= EARLIEST_WARNING - 1e-9) & (t <= WINDOW_AFTER * STEP_LENGTH + 1e-9)
        score = EventScore(
            event_id=event_id,
            collision=collision_time is not None,
            min_ade=ade,
            min_fde=fde,
            steps=steps,
            p_collision=p,
            lead_time=lead,
            false_alarm=collision_time is None and bool(alarmed.any()),
        )
        self.metrics.add(score)
        return score

    def _raised(self, steps: Any, p: Any, onset_step: int) -> Any:
        """The steps `(W,)` at which the run's warning rule is raised.

        The rule counts 0.1 s warning steps (`cosim.warning.WARNING_STRIDE` loop steps, on
        the onset's grid); a grid step without a prediction breaks a run of them.
        """
        on_grid = (steps - onset_step) % WARNING_STRIDE == 0
        gs, gp = steps[on_grid], p[on_grid]
        if not gs.size:
            return np.zeros(0, np.int64)
        grid = np.arange(gs[0], gs[-1] + 1, WARNING_STRIDE)
        scores = np.full(grid.size, np.nan)
        scores[(gs - gs[0]) // WARNING_STRIDE] = gp
        return grid[self.rule.active(scores)]

    def _future_index(self, at: int) -> Any:
        """Window frame indices of the future steps of a prediction made at index `at`."""
        return at + self.task.future_offset + self.task.stride * np.arange(self.task.future_steps)

    def _onset_errors(
        self, w: EventWindow, made: tuple[int, Any, Any, Any], at: int
    ) -> tuple[float, float]:
        _, traj, prob, origin = made
        idx = self._future_index(at)
        inside = idx < WINDOW
        idx = np.minimum(idx, WINDOW - 1)
        ok = w.valid[0, idx] & inside
        if not ok.any():
            return math.nan, math.nan
        gt = to_agent_frame(np.stack([w.x[0, idx], w.y[0, idx]], axis=-1), origin)
        top, _ = top_k(traj[None], prob[None], 6)
        return (
            float(min_ade(top, gt[None], ok[None])[0]),
            float(min_fde(top, gt[None], ok[None])[0]),
        )

    def _collision_probability(
        self, w: EventWindow, made: list[tuple[int, Any, Any, Any]], first: int
    ) -> Any:
        task = self.task
        at = np.array([r[0] - first for r in made], np.int64)
        masses = w.masses()
        # Each prediction against the others' true futures, as its sample would hold them.
        futures = [
            others_future(w, masses, a + self._future_index(0), r[3], task.max_others)
            for a, r in zip(at.tolist(), made, strict=True)
        ]
        return collision_probability(
            np.stack([r[1] for r in made]),
            np.stack([r[2] for r in made]),
            np.stack([f[0] for f in futures]),
            np.stack([f[1] for f in futures]),
            np.stack([w.length[0, at], w.width[0, at]], axis=-1),
            np.full(len(made), masses[0]),
            task,
        )


def window_of_frames(event_id: int, frames: Sequence[Frame], target_id: str) -> EventWindow:
    """An event's frames as the window the offline conversion builds from its tracks."""
    ids = np.array([v for f in frames for v in f.vehicle_id], dtype=object)
    columns = {name: np.concatenate([getattr(f, name) for f in frames]) for name in STATE_COLUMNS}
    columns["frame"] = np.repeat(np.arange(len(frames)), [len(f) for f in frames])
    columns["vclass"] = np.array([c for f in frames for c in f.vclass], dtype=object)
    columns["role"] = np.where(ids == target_id, "target", "background")
    return event_window(event_id, target_id, columns, ids, len(frames))
