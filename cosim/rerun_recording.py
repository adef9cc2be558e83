"""The Rerun recording of a run (`cosim record`): the scene, the predictions, the risk, the events.

Entity paths mirror the scene (SUMO ids escaped, `rr.escape_entity_path_part`):

| path | what |
|---|---|
| `world` | static annotation context: the roles' classes and colours |
| `world/lanes` | static: every lane as a strip as wide as the lane |
| `world/vehicles` | every vehicle's footprint, a closed 5-point strip, class = role, label = id |
| `world/trails` | every vehicle's last 2 s (one strip each) |
| `world/follow` | a translation to the first target: the origin of the view that follows it |
| `world/targets/{id}/modes` | the target's predicted modes, opacity by probability |
| `world/targets/{id}/neighbours` | the comprehensive risk R_i (DRF-based) of each neighbour |
| `risk/{id}/gt`, `risk/{id}/predicted` | R_0 / 999 now; the predicted max over 5 s |
| `risk/{id}/p_collision` | P(collision) of each prediction, logged when its event ends |
| `events` | a text log: triggers, onsets, contacts, ends |
| `states/{id}` | each target's state: hazard, onset, collision, clear |

Timelines `step` (20 Hz steps) and `sim_time`. 2D views are y-down, so y is negated here.
The file is written atomically: to a hidden temporary beside it, renamed into place by
`publish` once it reads back complete (`cosim.rrd.check_recording`), so a killed or failed run
never leaves a truncated recording under the name asked for, nor replaces an earlier one.
Temporal data is buffered per entity and sent as columns (`send_columns`) every
`flush_every` steps: one call per entity instead of one per entity and step.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

import risk
from cosim.frame_risk import frame_states
from cosim.history import HistoryBuffer
from cosim.rrd import RecordingError, check_recording
from cosim.simulation import Frame
from predictor.contract.files import replace_durably
from predictor.contract.window import STEP_LENGTH

if TYPE_CHECKING:
    from cosim.online_prediction import StepPredictions

ROLES = ("background", "target", "hazard")
"""Class id = index; colours as in the paper's figures (and the SUMO colours of the run)."""
ROLE_COLORS = {"background": (150, 70, 200), "target": (220, 30, 30), "hazard": (40, 80, 230)}
TRAIL_FRAMES = 40
"""A trail: the last 2 s, every `TRAIL_STRIDE`-th frame."""
TRAIL_STRIDE = 4
NEIGHBOUR_RADIUS = 50.0
"""Neighbours within this distance (m) of a target get their risk drawn."""
FOLLOW_HALF_SIZE = (60.0, 35.0)
"""Half width and height (m) of the view that follows a target."""
SERIES = {
    "gt": (220, 30, 30),
    "predicted": (250, 150, 30),
    "p_collision": (40, 160, 60),
    "assist_brake": (30, 120, 220),
}
"""A target's time series and their colours (`assist_brake`: the assist's brake / 0.8 g)."""


def entity(*parts: str) -> str:
    """An entity path from parts, each escaped (SUMO ids may hold `/`, `#`, `:`)."""
    return "/".join(rr.escape_entity_path_part(p) for p in parts)


def footprints(
    x: Any, y: Any, heading: Any, length: Any, width: Any
) -> np.ndarray[Any, np.dtype[np.float32]]:
    """Closed footprint outlines `(N, 5, 2)` (y negated for the y-down view) from `(N,)` each."""
    outline = risk.footprint_outline(x, y, heading, length, width)
    outline[..., 1] *= -1.0
    return outline.astype(np.float32)


def blueprint() -> rrb.Blueprint:
    """The default layout: a view following a target, the map, risk, target states, events."""
    hx, hy = FOLLOW_HALF_SIZE
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial2DView(
                    name="following a target",
                    origin="world/follow",
                    contents="/world/**",
                    visual_bounds=rrb.VisualBounds2D(x_range=[-hx, hx], y_range=[-hy, hy]),
                ),
                rrb.Spatial2DView(name="map", origin="world"),
                row_shares=[3, 2],
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(name="risk (R_0 / 999) and P(collision)", origin="risk"),
                rrb.StateTimelineView(name="targets", origin="states"),
                rrb.TextLogView(name="events", origin="events"),
                row_shares=[3, 1, 2],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


@dataclass
class _Rows:
    """Buffered rows of one entity: per row a step, a time and each field's instances."""

    archetype: Any
    steps: list[int] = field(default_factory=list)
    fields: dict[str, list[Any]] = field(default_factory=dict)
    lengths: list[int] = field(default_factory=list)


class RerunRecording:
    """Write a run as a Rerun recording (`.rrd`) with its default blueprint embedded.

    The file is `.NAME.PID.tmp` beside `path` until `publish` renames it (see the module
    docstring); `discard` removes it instead.

    Args:
        path: the `.rrd` file.
        name: recording name (application id `cosim`).
        lanes: `lanes.parquet` of the network.
        flush_every: steps between two sends of the buffered columns.
    """

    def __init__(self, path: Path, name: str, lanes: pa.Table, flush_every: int = 200) -> None:
        self.path = path
        self._tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        self.rec = rr.RecordingStream("cosim", recording_id=name)
        try:
            self.rec.save(self._tmp, default_blueprint=blueprint())
        except RuntimeError as err:  # Rerun's own error: a full disk, a folder not writable
            self._tmp.unlink(missing_ok=True)
            raise self._unwritable(err) from None
        self._open = True
        self.flush_every = flush_every
        self.trails = HistoryBuffer(TRAIL_FRAMES)
        self._rows: dict[str, _Rows] = {}
        self._targets: set[str] = set()
        self._seen: set[str] = set()
        self._steps = 0
        self._step = 0
        self._assist_before: dict[str, tuple[bool, float]] = {}
        self._log_static(lanes)

    # -- static ----------------------------------------------------------------------------
    def _log_static(self, lanes: pa.Table) -> None:
        infos = [
            rr.AnnotationInfo(id=i, label=role, color=ROLE_COLORS[role])
            for i, role in enumerate(ROLES)
        ]
        self.rec.log("world", rr.AnnotationContext(infos), static=True)
        cols = lanes.select(["centerline", "width", "internal"]).to_pydict()
        strips = [np.array([[p["x"], -p["y"]] for p in line]) for line in cols["centerline"]]
        colors = [(70, 70, 70) if internal else (90, 90, 90) for internal in cols["internal"]]
        self.rec.log(
            "world/lanes",
            rr.LineStrips2D(
                strips, radii=0.5 * np.asarray(cols["width"]), colors=colors, draw_order=0.0
            ),
            static=True,
        )

    def _new_target(self, target: str) -> None:
        """Name and colour a target's risk series (static, once per target)."""
        for name, color in SERIES.items():
            self.rec.log(
                entity("risk", target, name),
                rr.SeriesLines(colors=[color], names=[f"{target} {name}"]),
                static=True,
            )
        self._seen.add(target)

    # -- buffered columns ------------------------------------------------------------------
    def _add(self, path: str, archetype: Any, n: int, **values: Any) -> None:
        rows = self._rows.get(path)
        if rows is None:
            rows = self._rows[path] = _Rows(archetype)
        rows.steps.append(self._step)
        rows.lengths.append(n)
        for k, v in values.items():
            rows.fields.setdefault(k, []).append(v)

    def flush(self) -> None:
        """Send every buffered entity as columns."""
        for path, rows in self._rows.items():
            if not rows.steps:
                continue
            steps = np.asarray(rows.steps, np.int64)
            values: dict[str, Any] = {}
            for k, parts in rows.fields.items():
                if isinstance(parts[0], list):
                    values[k] = [x for part in parts for x in part]
                else:
                    values[k] = np.concatenate(parts)
            self.rec.send_columns(
                path,
                indexes=[
                    rr.TimeColumn("step", sequence=steps),
                    rr.TimeColumn("sim_time", duration=steps * STEP_LENGTH),
                ],
                columns=rows.archetype.columns(**values).partition(rows.lengths),
            )
            self._rows[path] = _Rows(rows.archetype)

    def _now(self, step: int) -> None:
        self.rec.set_time("step", sequence=step)
        self.rec.set_time("sim_time", duration=step * STEP_LENGTH)

    # -- per step ---------------------------------------------------------------------------
    def step(
        self,
        frame: Frame,
        roles: dict[str, str],
        targets: Sequence[str],
        predictions: StepPredictions | None = None,
    ) -> None:
        """Log one step: vehicles, trails, the followed target, each target's modes and risk.

        Args:
            frame: every vehicle now.
            roles: `target` or `hazard` by id (everyone else is background).
            targets: the targets on the road now (the first is followed).
            predictions: this step's predictions, if it was predicted.
        """
        self._step = frame.step
        n = len(frame)
        self.trails.push(frame)
        class_ids = np.array([ROLES.index(roles.get(v, "background")) for v in frame.vehicle_id])
        self._add(
            "world/vehicles",
            rr.LineStrips2D,
            n,
            strips=footprints(frame.x, frame.y, frame.heading, frame.length, frame.width),
            class_ids=class_ids.astype(np.uint16),
            labels=list(frame.vehicle_id),
        )
        self._log_trails()
        index = {v: i for i, v in enumerate(frame.vehicle_id)}
        if targets:
            i = index[targets[0]]
            self._add(
                "world/follow",
                rr.Transform3D,
                1,
                translation=np.array([[frame.x[i], -frame.y[i], 0.0]]),
            )
        gone = self._targets - set(targets)
        if gone:
            self._now(frame.step)
            for vid in sorted(gone):
                self.rec.log(entity("world", "targets", vid), rr.Clear(recursive=True))
        self._targets = set(targets)
        for t in targets:
            if t not in self._seen:
                self._new_target(t)
        if targets:
            self._log_targets_risk(frame, index, targets)
        if predictions is not None:
            self._log_predictions(frame, index, predictions)
        self._steps += 1
        if self._steps % self.flush_every == 0:
            self.flush()

    def _log_trails(self) -> None:
        ids, states, valid, _ = self.trails.history(TRAIL_STRIDE, TRAIL_FRAMES // TRAIL_STRIDE)
        if not ids:
            return
        x, y = states["x"], -states["y"]
        # Fixed-length strips (a ragged batch costs 10x more to log): the points a vehicle
        # lacks repeat its oldest one.
        oldest = np.argmax(valid, axis=1)
        fill = np.where(valid, np.arange(valid.shape[1])[None, :], oldest[:, None])
        rows = np.arange(len(ids))[:, None]
        strips = np.stack([x[rows, fill], y[rows, fill]], axis=-1).astype(np.float32)
        colors = np.tile(np.array([[200, 200, 200, 110]], np.uint8), (len(ids), 1))
        self._add("world/trails", rr.LineStrips2D, len(ids), strips=strips, colors=colors)

    def _log_targets_risk(
        self, frame: Frame, index: dict[str, int], targets: Sequence[str]
    ) -> None:
        """R_0 / 999 of every target now, and the R_i of its neighbours: one batched call."""
        rows = np.array([index[t] for t in targets])
        gap = np.hypot(
            frame.x[None, :] - frame.x[rows, None], frame.y[None, :] - frame.y[rows, None]
        )
        near = gap <= NEIGHBOUR_RADIUS
        near[np.arange(len(rows)), rows] = False
        width = max(1, int(near.sum(axis=1).max()))
        obstacle = np.repeat(rows[:, None], width, axis=1)  # padding: masked out below
        valid = np.zeros((len(rows), width), np.bool_)
        for e in range(len(rows)):
            mine = np.flatnonzero(near[e])
            obstacle[e, : len(mine)] = mine
            valid[e, : len(mine)] = True
        pr = risk.pairwise_risk(
            frame_states(frame, rows[:, None]),
            frame_states(frame, obstacle[..., None]),
            valid=valid[..., None],
        )
        cap = risk.DEFAULT_RISK_PARAMS.risk_cap
        for e, t in enumerate(targets):
            self._add(entity("risk", t, "gt"), rr.Scalars, 1, scalars=pr.R_0[e] / cap)
            r = pr.R[e, :, 0]
            shown = valid[e] & (r > 1.0)
            rs, at = r[shown], obstacle[e, shown]
            self._add(
                entity("world", "targets", t, "neighbours"),
                rr.Points2D,
                len(rs),
                positions=np.stack([frame.x[at], -frame.y[at]], axis=-1),
                radii=(0.3 + 1.7 * rs / cap).astype(np.float32),
                colors=np.tile(np.array([[250, 150, 30, 220]], np.uint8), (len(rs), 1)),
                labels=[f"R={v:.0f}" for v in rs],
            )

    def _log_predictions(self, frame: Frame, index: dict[str, int], p: StepPredictions) -> None:
        for e, t in enumerate(p.target_id):
            i = index[t]
            modes = p.world[e]  # (K, Tf, 2)
            k = modes.shape[0]
            start = np.broadcast_to([frame.x[i], frame.y[i]], (k, 1, 2))
            strips = np.concatenate([start, modes], axis=1)
            strips[..., 1] *= -1.0
            prob = p.probabilities[e]
            alpha = (40 + 215 * prob / max(float(prob.max()), 1e-9)).astype(np.uint8)
            colors = np.zeros((k, 4), np.uint8)
            colors[:] = (*ROLE_COLORS["target"], 0)
            colors[:, 3] = alpha
            self._add(
                entity("world", "targets", t, "modes"),
                rr.LineStrips2D,
                k,
                strips=strips.astype(np.float32),
                colors=colors,
                labels=[f"{v:.2f}" for v in prob],
                radii=np.full(k, 0.25, np.float32),
            )
            if p.risk is not None:
                self._add(
                    entity("risk", t, "predicted"),
                    rr.Scalars,
                    1,
                    scalars=np.array([float(p.risk[e].max())]),
                )

    def assist(self, step: int, now: dict[str, tuple[bool, float]]) -> None:
        """The assist (`cosim.assist`) of each target at `step`.

        Its brake (a share of the assist's full braking, 0..1) in the risk view, and a text
        entry where its warning or its brake turns on or off.

        Args:
            step: the step.
            now: per target, whether its warning is raised and its brake share.
        """
        self._step = step
        before = self._assist_before
        for t, (warned, decel) in now.items():
            if t not in self._seen:
                self._new_target(t)
            self._add(entity("risk", t, "assist_brake"), rr.Scalars, 1, scalars=np.array([decel]))
            was_warned, was_decel = before.get(t, (False, 0.0))
            if warned and not was_warned:
                self.text(step, f"target {t}: assist warning raised", level="WARN")
            if decel > 0.0 and was_decel == 0.0:
                self.text(step, f"target {t}: assist brake on", level="WARN")
            if decel == 0.0 and was_decel > 0.0:
                self.text(step, f"target {t}: assist brake released", level="INFO")
        self._assist_before = dict(now)

    # -- events -----------------------------------------------------------------------------
    def text(self, step: int, text: str, level: str = "INFO") -> None:
        """A text log entry in `events`."""
        self._now(step)
        self.rec.log("events", rr.TextLog(text, level=level))

    def state(self, step: int, target: str, state: str) -> None:
        """A target's state change (`states/{id}`)."""
        self._now(step)
        self.rec.log(entity("states", target), rr.StateChange(state=state))  # type: ignore[attr-defined]

    def p_collision(self, target: str, steps: Any, p: Any) -> None:
        """The collision probability of the predictions an event made, at their steps."""
        if len(steps) == 0:
            return
        steps = np.asarray(steps, np.int64)
        self.rec.send_columns(
            entity("risk", target, "p_collision"),
            indexes=[
                rr.TimeColumn("step", sequence=steps),
                rr.TimeColumn("sim_time", duration=steps * STEP_LENGTH),
            ],
            columns=rr.Scalars.columns(scalars=np.asarray(p, np.float64)),
        )

    def close(self) -> None:
        """Send what is buffered and finish the file (its footer written); idempotent.

        The file stays the hidden temporary until `publish`.
        """
        if self._open:
            self._open = False
            try:
                self.flush()
                self.rec.flush()
            except RuntimeError as err:  # its file writer stopped: "shut down prematurely"
                raise self._unwritable(err) from None
            finally:
                self.rec.disconnect()

    def _unwritable(self, err: RuntimeError) -> OSError:
        """Rerun's failure to write the file as an `OSError` naming it and the space left.

        Rerun raises `RuntimeError` for a write that failed, and on a full disk the cause
        (`No space left on device`) is only in its own log: the bytes free say it.
        """
        try:
            stat = os.statvfs(self._tmp.parent)
            free = f"; {stat.f_bavail * stat.f_frsize:,} bytes free there"
        except OSError:
            free = ""
        return OSError(f"{self.path}: could not write the recording (Rerun: {err}{free})")

    def publish(self) -> None:
        """Finish the file if need be and rename it to `path`, once it reads back complete.

        Raises:
            OSError: it does not read back complete (a full disk: Rerun's writer reports
                write errors only in its log); it is removed, and `path` left as it was.
        """
        self.close()
        try:
            check_recording(self._tmp)
        except (RecordingError, OSError) as err:
            self._tmp.unlink(missing_ok=True)
            raise OSError(f"{self.path}: the recording did not read back ({err})") from None
        replace_durably(self._tmp, self.path)

    def discard(self) -> None:
        """Stop writing and remove the unpublished file (a run that failed or was cut off)."""
        if self._open:
            self._open = False
            self.rec.disconnect()
        self._tmp.unlink(missing_ok=True)
