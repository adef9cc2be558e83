"""An automatic emergency brake on the targets, driven by a collision warning (`cosim.warning`).

`shared/spec/metrics.md` (Closed-loop benefit): a raised warning commands the target to brake
at up to `AEB_DECEL` (0.8 g), after `ACTUATION_DELAY` (0.3 s), built up and taken off at
`AEB_JERK` (10 m/s^3), until the warning has been clear for `RELEASE_AFTER` (1 s). The driver's
own reaction still happens on top: where the target's evasive driver drives it (from the onset
until it hands back) the brake is the harder of the driver's and the assist's
(`EvasiveDriver.assist_decel`); where SUMO drives it, the assist sets its speed step by step.

The assist sees what the warning sees: the frames, and the target's route. It decides on the
frame of a step, and its brake acts on SUMO's next step, as the drivers' commands do.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from cosim.drivers import G
from cosim.simulation import Frame
from cosim.warning import (
    WARNING_DT,
    WARNING_STRIDE,
    PredictedCollision,
    TimeToCollision,
    WarningRule,
    WarningSource,
    WarningState,
)
from predictor.contract.window import STEP_LENGTH

if TYPE_CHECKING:
    import pyarrow as pa

    from cosim.roads import RoadMap
    from predictor.config import TaskConfig
    from predictor.prediction import Predictor

AEB_DECEL = 0.8 * G
"""The assist's full braking (m/s^2)."""
ACTUATION_DELAY = 0.3
"""Seconds from a warning (or its release) to the brake acting on it."""
AEB_JERK = 10.0
"""How fast (m/s^3) the assist's brake builds up and comes off."""
RELEASE_AFTER = 1.0
"""Seconds the warning must have been clear before the brake is released."""
ASSISTS = ("none", "ttc", "cv", "risk_aware")
"""`--assist` names; anything else is a checkpoint path. `risk_aware` is the shipped
risk-aware checkpoint (`predictor.checkpoint.DEFAULT_CHECKPOINT`)."""
DEFAULT_RULES = {
    "ttc": WarningRule(1.0 / 1.0, 2),
    "cv": WarningRule(0.05, 15),
    "risk_aware": WarningRule(1.0, 8),
}
"""Each assist's warning rule: the operating point `tools.warning` chose on the val split of a
400-event v3 dataset (docs/warning.md): TTC < 1 s for 2 steps; CV's P for 15 steps; the
shipped risk-aware model's P >= 1 for 8 steps (its P is high in so many events without a
collision that this quiet rule warned none of the val collisions). A checkpoint given as a
path takes `risk_aware`'s (or its own, `PATH@THRESHOLD/N`). For TTC the threshold is
1 / tau_ttc. Rechosen for the retrained risk-aware checkpoint on events alone: the same rule;
with free driving counted val picks n = 15, which warns no collision (docs/warning.md)."""


@dataclass(frozen=True)
class AssistChoice:
    """The assist a run uses, resolved before anything is simulated.

    Attributes:
        name: `ttc`, `cv`, `risk_aware` or the checkpoint's JSON path.
        rule: its warning rule.
        model: the predictor (None for TTC).
        task: its sample definition (None for TTC).
    """

    name: str
    rule: WarningRule
    model: Predictor | None = None
    task: TaskConfig | None = None

    def describe(self) -> dict[str, Any]:
        """What `run.json` records of it."""
        return {
            "assist": self.name,
            "threshold": self.rule.threshold,
            "consecutive": self.rule.consecutive,
            "max_decel": AEB_DECEL,
            "actuation_delay": ACTUATION_DELAY,
            "jerk": AEB_JERK,
            "release_after": RELEASE_AFTER,
        }

    def build(self, road: RoadMap, lanes: pa.Table) -> EmergencyBrake:
        """The run's assist on the network of `road` and `lanes`."""
        source: WarningSource
        if self.model is None:
            source = TimeToCollision(road)
        else:
            assert self.task is not None
            source = PredictedCollision(self.name, self.model, self.task, lanes)
        return EmergencyBrake(self.name, source, self.rule, keep=10.0)


def choose_assist(spec: str) -> AssistChoice | None:
    """Resolve `--assist`: `none` (None), `ttc`, `cv`, `risk_aware` or a checkpoint path.

    Any but `none` may end in `@THRESHOLD/N`, a rule of its own instead of `DEFAULT_RULES`
    (`risk_aware@1/5`: P >= 1 for 5 steps; `ttc@0.5/2`: 1 / TTC >= 0.5 1/s, TTC < 2 s); the
    assist is then named by the whole spec.

    Raises:
        ValueError: an unknown name, a rule that is not one, or a checkpoint that cannot be
            loaded (why, in one line).
    """
    if "@" in spec and spec.rsplit("@", 1)[0] != "none":
        base, rule_text = spec.rsplit("@", 1)
        try:
            threshold, steps = rule_text.split("/")
            rule = WarningRule(float(threshold), int(steps))
        except ValueError:
            raise ValueError(
                f"assist {spec!r}: a rule is @THRESHOLD/N (a number, an integer >= 1)"
            ) from None
        choice = choose_assist(base)
        assert choice is not None
        return replace(choice, name=spec, rule=rule)
    if spec == "none":
        return None
    if spec == "ttc":
        return AssistChoice("ttc", DEFAULT_RULES["ttc"])
    from predictor.baselines import PhysicsPredictor
    from predictor.config import TaskConfig

    if spec == "cv":
        task = TaskConfig()
        return AssistChoice("cv", DEFAULT_RULES["cv"], PhysicsPredictor("cv", task), task)
    from predictor.checkpoint import DEFAULT_CHECKPOINT, load_checkpoint

    path = DEFAULT_CHECKPOINT if spec == "risk_aware" else Path(spec)
    if spec != "risk_aware" and path.suffix != ".json" and not path.exists():
        raise ValueError(
            f"unknown assist {spec!r}: use {', '.join(ASSISTS)} or a checkpoint (.json)"
        )
    import torch

    torch.set_num_threads(1)  # a few targets a step: more threads only spin against SUMO
    model, info = load_checkpoint(path)
    name = "risk_aware" if spec == "risk_aware" else str(path)
    predictor: Predictor = model  # type: ignore[assignment]
    return AssistChoice(name, DEFAULT_RULES["risk_aware"], predictor, info.config.task)


@dataclass
class BrakeTrack:
    """One target's assist: its request (delayed), its brake, when it warned and braked.

    Attributes:
        requests: the last `ACTUATION_DELAY` s of requests, oldest first.
        clear_for: seconds the warning has been clear (inf: never raised).
        decel: the brake acting now (m/s^2, >= 0).
        warned_at, braked_at: simulation times (s) of every warning step raised and every
            step braked, the latest `window` s of them (what an event window asks about).
    """

    requests: deque[bool]
    clear_for: float = math.inf
    decel: float = 0.0
    warned_at: deque[float] = field(default_factory=deque)
    braked_at: deque[float] = field(default_factory=deque)


@dataclass
class AssistCounts:
    """What the assist did over a run (in `run.json`'s `summary.assist`, beside its settings).

    Attributes:
        warnings: warnings raised (rising edges), over all targets.
        brakings: brake applications (the brake going on from off).
        braking_seconds: seconds of target driving with the assist's brake on.
    """

    warnings: int = 0
    brakings: int = 0
    braking_seconds: float = 0.0


class EmergencyBrake:
    """The assist of a run: one `BrakeTrack` per target.

    Args:
        name: the assist's name (`ttc`, `cv`, `risk_aware` or the checkpoint).
        source: the warning source.
        rule: its threshold and steps in a row.
        keep: seconds of warning and braking times kept per target (one event window).
    """

    def __init__(self, name: str, source: WarningSource, rule: WarningRule, keep: float) -> None:
        self.name = name
        self.source = source
        self.rule = rule
        self.keep = keep
        self.warning = WarningState(rule)
        self.tracks: dict[str, BrakeTrack] = {}
        self.counts = AssistCounts()
        self.watch: set[str] | None = None
        """Only these targets, if set (a paired replay's event target, `cosim.benefit`)."""
        self._delay_steps = round(ACTUATION_DELAY / STEP_LENGTH)

    @staticmethod
    def due(step: int) -> bool:
        """Whether the warning is scored at `step` (the routes are needed then)."""
        return step % WARNING_STRIDE == 0

    def step(
        self, frame: Frame, targets: Sequence[str], routes: Sequence[Sequence[str]]
    ) -> dict[str, float]:
        """See `frame`; the brake (m/s^2, >= 0) of each target in it for SUMO's next step.

        Args:
            frame: this step.
            targets: the targets to watch, on the road in `frame`.
            routes: each target's route edges.
        """
        self.source.push(frame)
        if self.watch is not None:
            kept = [(t, r) for t, r in zip(targets, routes, strict=True) if t in self.watch]
            targets, routes = [t for t, _ in kept], [r for _, r in kept]
        raised: dict[str, bool] | None = None
        if self.due(frame.step) and targets:
            scores = self.source.scores(frame, targets, routes)
            raised = {
                t: self.warning.update(t, float(s)) for t, s in zip(targets, scores, strict=True)
            }
        out: dict[str, float] = {}
        for t in targets:
            track = self.tracks.get(t)
            if track is None:
                track = self.tracks[t] = BrakeTrack(deque([False] * self._delay_steps))
            if raised is not None:
                if raised[t]:
                    if track.clear_for > 0.0:
                        self.counts.warnings += 1
                    track.clear_for = 0.0
                    track.warned_at.append(frame.time)
                elif math.isfinite(track.clear_for):
                    track.clear_for += WARNING_DT
            request = track.clear_for < RELEASE_AFTER - 1e-9
            track.requests.append(request)
            acting = track.requests.popleft()
            goal = AEB_DECEL if acting else 0.0
            step = AEB_JERK * STEP_LENGTH
            was = track.decel
            track.decel = min(goal, was + step) if goal > was else max(goal, was - step)
            if track.decel > 0.0:
                if was == 0.0:
                    self.counts.brakings += 1
                self.counts.braking_seconds += STEP_LENGTH
                track.braked_at.append(frame.time)
            for times in (track.warned_at, track.braked_at):
                while times and times[0] < frame.time - self.keep:
                    times.popleft()
            out[t] = track.decel
        # A target left out this step (after a contact) keeps its record for its event's row.
        on_road = set(frame.vehicle_id)
        for t in [t for t in self.tracks if t not in on_road]:
            del self.tracks[t]
        self.warning.forget(on_road)
        return out

    def forget(self, target: str) -> None:
        """Drop a target's warning and brake: it starts again as if never watched."""
        self.tracks.pop(target, None)
        self.warning.drop(target)

    def status(self) -> dict[str, tuple[bool, float]]:
        """Per target watched: its warning raised (at the last warning step), its brake share.

        The share is of `AEB_DECEL`, 0..1.
        """
        return {t: (k.clear_for == 0.0, k.decel / AEB_DECEL) for t, k in self.tracks.items()}

    def first_times(
        self, target: str, start: float, end: float
    ) -> tuple[float | None, float | None]:
        """Simulation times (s) of the target's first warning and braking in [start, end].

        Each None if there was none.
        """
        track = self.tracks.get(target)
        if track is None:
            return None, None
        warned = next((t for t in track.warned_at if start - 1e-9 <= t <= end + 1e-9), None)
        braked = next((t for t in track.braked_at if start - 1e-9 <= t <= end + 1e-9), None)
        return warned, braked
