"""The paired closed-loop benefit: every hazard event lived once per assist, from one state.

`shared/spec/metrics.md` (Closed-loop benefit) asks that the same hazards meet every assist.
A `PairedRun` is a hazard run without an assist acting (the original run). At the step an
event is triggered (its hazard vehicle chosen, before its onset, so before any assist could
act on it) the run's process is forked once per assist: each child holds the whole state as
it was, SUMO's (libsumo runs in the process) and the Python side's (the hazard, the drivers,
the random generator, the warning's history), lives the event to the end of its window with
its assist braking the event's target, sends back what happened (`Outcome`) and exits; the
original run then goes on as if nothing had happened.

Why a fork and not SUMO's `simulation.saveState`/`loadState`: a saved state leaves out what
this project depends on step by step. SUMO's issues list acceleration (eclipse-sumo/sumo
#7701), lane-changing state (#2380), a type changed over TraCI (#16185) and car-following
models' internal variables (#18055) as not restored; nor are the speed and lane-change modes
and `setSpeed` commands the hazards and drivers hold over TraCI, nor the random generators'
states unless saved with `--save-state.rng`. A replay from a loaded state would differ from
the original run from its first step, and the pairing would only be approximate. A fork
copies the process: the child with no assist reproduces the original run's tracks exactly
(`Outcome.pairing_deviation` is 0.0 m on every event, checked each time; `PairedRun` raises
otherwise). It needs the libsumo backend (a TraCI server is another process, not copied) and
a POSIX `fork`.

Outside events each assist's warning runs in shadow on every idle target (its brakings are
counted, not applied, so every hazard meets the same traffic): those are its brakings outside
any event, per hour of free driving (`FreeDriving`). Inside an event's replay it watches only
the event's target, with the history and warning state the shadow had at the trigger.
"""

from __future__ import annotations

import json
import math
import os
import signal
import traceback
from collections.abc import Collection, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

import risk
from cosim.nets import NetSpec
from cosim.runner.config import HazardRunConfig
from cosim.runner.hazard_run import HazardRun
from cosim.runner.hazard_state import ActiveEvent
from cosim.runner.observer import RunObserver, RunView
from cosim.simulation import Frame, Simulation
from predictor.contract.window import STEP_LENGTH, WINDOW_BEFORE

if TYPE_CHECKING:  # imports torch: only a run with a learned assist needs it
    from cosim.assist import AssistChoice, EmergencyBrake

NO_ASSIST = "none"
"""The name of the replay without an assist: the original run itself, lived again."""
TRACK_COLUMNS = ("x", "y", "heading", "speed", "accel")
"""The tracks' columns the pairing check compares, no assist against the original run."""
REPLAY_STEP_LIMIT = 2000
"""Steps (100 s) a replay may live before it is called stuck: an event's life is a window
(10 s) after an onset that comes within the hazard's timeout."""


@dataclass(frozen=True)
class Outcome:
    """One event lived with one assist.

    Attributes:
        event_id, net, seed: which event (its run's net and seed).
        assist: the assist's name (`none` for none).
        conflict_type: the event's conflict.
        recorded: the event's window was recorded (False: it was dropped in this replay, a
            vehicle having left or the onset not come).
        collision: the target made contact within 5 s of the onset.
        collision_time: seconds from the onset to the contact (None without).
        rel_speed: |relative velocity| (m/s) at contact (None without).
        cost: risk.md's collision cost of the contact (None without): the partner's mass, its
            speed, the closing speed along the line between the two.
        warning_time, brake_time: seconds from the onset to the assist's first warning and
            first braking in the window (None: it did not; always None without an assist).
        braking_seconds: seconds the assist braked in the replay.
        seconds: simulated seconds the replay lived (trigger to the window's end): the
            event's share of the hours the assist watched.
        pairing_deviation: for `none`, the largest difference (m, m/s, rad, m/s^2) over the
            window's tracks between this replay and the original run (0.0: identical); NaN
            for the assists and where the original run did not record the event.
    """

    event_id: int
    net: str
    seed: int
    assist: str
    conflict_type: str
    recorded: bool
    collision: bool
    collision_time: float | None
    rel_speed: float | None
    cost: float | None
    warning_time: float | None
    brake_time: float | None
    braking_seconds: float
    seconds: float
    pairing_deviation: float = math.nan


@dataclass
class FreeDriving:
    """An assist's shadow outside events: its brakings and the hours it watched.

    Attributes:
        brakings: brake applications it would have made on idle targets.
        warnings: warnings it raised on them.
        target_hours: hours of idle target driving it watched (summed over targets).
    """

    brakings: int = 0
    warnings: int = 0
    target_hours: float = 0.0


@dataclass
class PairedSummary:
    """What a paired run gives: every event's outcomes and each assist's free driving.

    Attributes:
        outcomes: one per event (recorded by the original run) and assist.
        free: per assist (not `none`), its shadow's figures.
        replay_seconds: wall seconds spent in each assist's replays.
        dropped_in_replay: per assist, events the original run recorded that its replay
            dropped.
    """

    outcomes: list[Outcome] = field(default_factory=list)
    free: dict[str, FreeDriving] = field(default_factory=dict)
    replay_seconds: dict[str, float] = field(default_factory=dict)
    dropped_in_replay: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """As `paired.json` holds it."""
        return {
            "outcomes": [asdict(o) for o in self.outcomes],
            "free": {k: asdict(v) for k, v in self.free.items()},
            "replay_seconds": self.replay_seconds,
            "dropped_in_replay": self.dropped_in_replay,
        }


class ReplayError(RuntimeError):
    """A replay failed in its child process (the message holds its traceback)."""


class _Discard:
    """Stands for a table writer in a replay: keeps the columns written, writes nothing.

    A replay's child holds the original run's open files: writing to them would corrupt them.
    """

    def __init__(self) -> None:
        self.written: list[Mapping[str, Any]] = []

    def write(self, columns: Mapping[str, Any], sort_by: Sequence[str] = ()) -> None:
        self.written.append(columns)

    def close(self) -> None:
        pass


class _Tee:
    """The original run's tracks writer, keeping each event's columns for the pairing check."""

    def __init__(self, inner: Any, on_event: Any) -> None:
        self.inner = inner
        self.on_event = on_event

    def write(self, columns: Mapping[str, Any], sort_by: Sequence[str] = ()) -> None:
        self.inner.write(columns, sort_by=sort_by)
        self.on_event(columns)

    def close(self) -> None:
        self.inner.close()


def _track_deviation(a: Mapping[str, Any], b: Mapping[str, Any]) -> float:
    """The largest difference over `TRACK_COLUMNS` of two windows' tracks (inf: other rows)."""
    if len(a["frame"]) != len(b["frame"]):
        return math.inf
    if not (
        np.array_equal(a["frame"], b["frame"]) and list(a["vehicle_id"]) == list(b["vehicle_id"])
    ):
        return math.inf
    worst = 0.0
    for c in TRACK_COLUMNS:
        x, y = np.asarray(a[c], np.float64), np.asarray(b[c], np.float64)
        if x.size:
            worst = max(worst, float(np.max(np.abs(x - y))))
    return worst


def table_bytes(table: pa.Table) -> bytes:
    """`table` as an Arrow IPC stream: what a forked child sends its parent (no pickle)."""
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as writer:
        writer.write_table(table)
    return bytes(sink.getvalue().to_pybytes())


def table_from_bytes(data: bytes) -> pa.Table:
    """`table_bytes`' table back."""
    return pa.ipc.open_stream(pa.py_buffer(data)).read_all()


def _replay_message(
    outcome: Outcome | None = None,
    tracks: Mapping[str, Any] | None = None,
    error: str | None = None,
) -> bytes:
    """What a replay's child sends back: a JSON line, then its tracks as an Arrow IPC stream.

    No pickle: nothing this project reads may run code on loading (test_bad_files), and a
    plain format keeps the pipe's contents readable.
    """
    head = {"outcome": asdict(outcome) if outcome is not None else None, "error": error}
    body = b""
    if tracks is not None:
        body = table_bytes(pa.table({k: np.asarray(v) for k, v in tracks.items()}))
    # numpy scalars (a table row's values) as their Python numbers
    return json.dumps(head, default=lambda v: v.item()).encode() + b"\n" + body


def _read_replay_message(
    data: bytes,
) -> tuple[Outcome | None, Mapping[str, Any] | None, str | None]:
    """`_replay_message`'s (outcome, tracks columns as arrays, error) back from its bytes."""
    line, _, body = data.partition(b"\n")
    head = json.loads(line)
    outcome = Outcome(**head["outcome"]) if head["outcome"] is not None else None
    tracks = None
    if body:
        table = table_from_bytes(body)
        tracks = {c: table[c].to_numpy(zero_copy_only=False) for c in table.column_names}
    return outcome, tracks, head["error"]


def contact_cost(
    frames: Sequence[Frame], target: str, partner: str, collision_time: float
) -> float:
    """risk.md's collision cost of the target's contact with `partner`.

    Args:
        frames: the event's window (`WINDOW` frames, the onset at `WINDOW_BEFORE`).
        target: the target's id.
        partner: the id of the vehicle it touched.
        collision_time: seconds from the onset to the contact frame.
    """
    f = frames[WINDOW_BEFORE + round(collision_time / STEP_LENGTH)]
    i, j = f.vehicle_id.index(target), f.vehicle_id.index(partner)
    vt = f.speed[i] * np.array([math.cos(f.heading[i]), math.sin(f.heading[i])])
    vp = f.speed[j] * np.array([math.cos(f.heading[j]), math.sin(f.heading[j])])
    towards = np.array([f.x[j] - f.x[i], f.y[j] - f.y[i]])
    unit = towards / max(float(np.hypot(*towards)), 1e-9)
    closing = max(0.0, -float(np.dot(vp - vt, unit)))
    mass = risk.mass_of_vclass(f.vclass[j])
    return float(risk.collision_cost(mass, float(f.speed[j]), closing))


class PairedRun(HazardRun):
    """A hazard run whose every event is replayed once per assist (module doc).

    Args:
        net: the network and its traffic.
        config: the run (libsumo backend).
        assists: the assists' choices by name; `none` (None) is the replay without one.
        free_driving: the assists whose warning runs in shadow on the idle targets (their
            brakings outside events; None: all). For the others a replay's warning starts at
            the trigger from the frames of the last window (its history), its steps in a row
            from 0: a learned assist's shadow costs a prediction per idle target every
            warning step, several times its replays.
    """

    def __init__(
        self,
        net: NetSpec,
        config: HazardRunConfig,
        assists: Mapping[str, AssistChoice | None],
        free_driving: Collection[str] | None = None,
    ) -> None:
        if config.backend != "libsumo":
            raise ValueError("a paired run forks SUMO with the process: it needs libsumo")
        if not hasattr(os, "fork"):
            raise ValueError("a paired run forks its process: this platform has no fork")
        super().__init__(net, config, None)
        self.choices = dict(assists)
        self.free_driving = {
            k for k, c in self.choices.items()
            if c is not None and (free_driving is None or k in free_driving)
        }  # fmt: skip
        """The assists shadowed outside events."""
        self.paired = PairedSummary(
            free={k: FreeDriving() for k in self.free_driving},
            replay_seconds={k: 0.0 for k in self.choices},
            dropped_in_replay={k: 0 for k in self.choices},
        )
        self.shadows: dict[str, EmergencyBrake] = {}
        self._pending: dict[int, list[Outcome]] = {}
        """Outcomes of events the original run has not finished yet, by event id."""
        self._none_tracks: dict[int, Mapping[str, Any]] = {}
        self._in_replay = False

    def start(self, sim: Simulation, out: Path, observer: RunObserver | None) -> RunView:
        """Wire the parts; build each assist's shadow; keep the original's tracks to compare."""
        view = super().start(sim, out, observer)
        from cosim.lanes import lanes_table

        lanes = lanes_table(self.net.net_file, self.net.name)
        self.shadows = {
            k: c.build(self.road, lanes) for k, c in self.choices.items() if c is not None
        }
        self.life.tracks = _Tee(self.life.tracks, self._original_finished)  # type: ignore[assignment]
        return view

    def step(self, frame: Frame) -> bool:
        """The original run's step: the shadows watch, new events are replayed per assist."""
        if frame.time >= self.p.warmup:
            self._shadow(frame)
        before = {id(ev) for ev in self.state.active}
        stop = super().step(frame)
        for ev in [ev for ev in self.state.active if id(ev) not in before]:
            self._pending[ev.event_id] = [self._replay(ev, name) for name in self.choices]
        return stop

    def close(self, online: dict[str, Any]) -> None:
        """Write the events; their outcomes are in `paired` (events never finished are not)."""
        super().close(online)
        for brake in self.shadows.values():
            brake.source.reset()

    # -- the shadows -------------------------------------------------------------------------
    def _shadow(self, frame: Frame) -> None:
        """Each assist's warning on the idle targets, its brakings counted, none applied."""
        index = {vid: i for i, vid in enumerate(frame.vehicle_id)}
        idle = [
            s.vehicle_id for s in self.state.slots
            if s.vehicle_id is not None and s.vehicle_id in index
            and s.vehicle_id not in self.state.busy and s.vehicle_id not in self.sim.removed
        ]  # fmt: skip
        routes: list[list[str]] = [[] for _ in idle]
        for name, brake in self.shadows.items():
            if name not in self.free_driving:
                continue
            if brake.due(frame.step) and idle and not any(routes):
                api = self.sim.api
                routes = [
                    list(api.vehicle.getRoute(t))[api.vehicle.getRouteIndex(t) :] for t in idle
                ]
            free = self.paired.free[name]
            was = (brake.counts.brakings, brake.counts.warnings)
            brake.step(frame, idle, routes)
            free.brakings += brake.counts.brakings - was[0]
            free.warnings += brake.counts.warnings - was[1]
            free.target_hours += len(idle) * STEP_LENGTH / 3600.0

    # -- the replays -------------------------------------------------------------------------
    def _replay(self, ev: ActiveEvent, name: str) -> Outcome:
        """Live `ev` with assist `name` in a forked child; its outcome."""
        import time

        t0 = time.perf_counter()
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: never returns
            os.close(read)
            try:
                payload = _replay_message(*self._live(ev, name))
            except BaseException:
                payload = _replay_message(error=traceback.format_exc())
            with os.fdopen(write, "wb") as pipe:
                pipe.write(payload)
            os._exit(0)
        os.close(write)
        with os.fdopen(read, "rb") as pipe:
            data = pipe.read()
        _, status = os.waitpid(pid, 0)
        self.paired.replay_seconds[name] += time.perf_counter() - t0
        if not data:
            raise ReplayError(f"the replay of event {ev.event_id} with {name} died ({status})")
        outcome, tracks, error = _read_replay_message(data)
        if error is not None or outcome is None:
            raise ReplayError(f"the replay of event {ev.event_id} with {name} failed:\n{error}")
        if name == NO_ASSIST and tracks is not None:
            self._none_tracks[ev.event_id] = tracks
        return outcome

    def _live(self, ev: ActiveEvent, name: str) -> tuple[Outcome, Mapping[str, Any] | None]:
        """In the child: live `ev` to its window's end with assist `name` (None: none).

        Returns:
            the outcome, and for the replay without an assist the window's tracks.
        """
        signal.signal(signal.SIGINT, signal.SIG_DFL)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        self._in_replay = True
        self.observer = None
        capture = _Discard()
        self.life.tracks = capture  # type: ignore[assignment]
        self.life.signals = _Discard()  # type: ignore[assignment]
        brake = self.shadows.get(name)
        braked0 = 0.0
        if brake is not None:
            brake.watch = {ev.target_id}
            track = brake.tracks.get(ev.target_id)
            if track is not None:
                # What the shadow raised before the trigger did not act, and is counted as
                # outside the event: the replay's record starts now (its state goes on).
                track.warned_at.clear()
                track.braked_at.clear()
            if name not in self.free_driving:
                for past in self.state.buffer:  # up to this step's: the history a car has
                    brake.source.push(past)
            braked0 = brake.counts.braking_seconds
            self.assist = self.life.assist = brake
        rows0 = len(self.life.event_rows)
        lived = 0
        while any(e is ev for e in self.state.active):
            if lived == REPLAY_STEP_LIMIT:
                raise ReplayError(f"event {ev.event_id} still going after {lived} steps")
            frame = self.sim.step()
            self.summary.steps += 1
            lived += 1
            if HazardRun.step(self, frame):
                break
        row = next((r for r in self.life.event_rows[rows0:] if r["event_id"] == ev.event_id), None)
        braked = (brake.counts.braking_seconds - braked0) if brake is not None else 0.0
        seconds = round(lived * STEP_LENGTH, 10)
        if row is None:
            outcome = Outcome(
                ev.event_id, self.net.name, self.config.seed, name, ev.conflict_type, False,
                False, None, None, None, None, None, braked, seconds,
            )  # fmt: skip
            return outcome, None
        cost = None
        if row["collision"]:
            frames = list(self.state.buffer)
            cost = contact_cost(
                frames, ev.target_id, row["collision_partner"], row["collision_time"]
            )
        outcome = Outcome(
            ev.event_id, self.net.name, self.config.seed, name, ev.conflict_type, True,
            bool(row["collision"]), row["collision_time"], row["collision_rel_speed"], cost,
            row["assist_warning_time"], row["assist_brake_time"], braked, seconds,
        )  # fmt: skip
        tracks = None
        if brake is None:
            mine = [c for c in capture.written if int(c["event_id"][0]) == ev.event_id]
            tracks = mine[-1] if mine else None
        return outcome, tracks

    def _original_finished(self, columns: Mapping[str, Any]) -> None:
        """The original run wrote an event's tracks: check the pairing, keep its outcomes."""
        if self._in_replay:
            return
        event_id = int(columns["event_id"][0])
        outcomes = self._pending.pop(event_id, None)
        if outcomes is None:
            return
        theirs = self._none_tracks.pop(event_id, None)
        for o in outcomes:
            if o.assist == NO_ASSIST:
                dev = math.inf if theirs is None else _track_deviation(columns, theirs)
                if dev != 0.0:
                    raise ReplayError(
                        f"event {event_id}: the replay without an assist differs from the "
                        f"original run by {dev:g} (tracks' {', '.join(TRACK_COLUMNS)})"
                    )
                o = Outcome(**{**asdict(o), "pairing_deviation": dev})
            if not o.recorded:
                self.paired.dropped_in_replay[o.assist] += 1
            self.paired.outcomes.append(o)
        # The target was not watched through its event: its warning starts again after it.
        roles = zip(columns["vehicle_id"], columns["role"], strict=True)
        for target in {str(v) for v, role in roles if role == "target"}:
            for brake in self.shadows.values():
                brake.forget(target)
