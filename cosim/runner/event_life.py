"""An event's life: from its onset (the driver takes the target) to the end of its window.

Each step an active event waits for its hazard's onset, then hands the target to its evasive
driver, watches for contact, and at the end of the window writes the window's tracks and the
event's row; an event whose vehicle left, or whose hazard never reached its onset, is dropped.
Either way its vehicles go back to SUMO (crashed ones are removed) and its target waits for
the next hazard.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

import risk
from cosim.closed_loop import ClosedLoopDriver, hand_back
from cosim.drivers import BicycleState, EvasiveDriver, draw_plan
from cosim.events import event_surrogates, maneuver_label, window_rows
from cosim.frame_risk import frame_boxes
from cosim.hazards import brake_to_stop, move_to, remaining_route, restore_route
from cosim.runner.clearing import Clearing
from cosim.runner.hazard_state import ActiveEvent
from cosim.runner.part import HazardContext, Part
from cosim.runner.targets import Targets
from cosim.signals import signal_columns
from cosim.simulation import Frame
from predictor.contract import files
from predictor.contract.tables import (
    EVENTS,
    SIGNALS,
    SIGNALS_FILE,
    TRACKS,
    AtomicParquetWriter,
    write_table,
)
from predictor.contract.window import (
    STEP_LENGTH,
    WINDOW,
    WINDOW_AFTER,
    WINDOW_BEFORE,
    collision_group_name,
)

if TYPE_CHECKING:  # imports torch: only a run with an assist has one
    from cosim.assist import EmergencyBrake


class EventLife(Part):
    """Lives the active events, and writes `tracks.parquet` and `events.parquet`.

    On a network with traffic lights, `signals.parquet` too: their states over each window.

    Args:
        ctx: the run's shared things (a driver's reaction is drawn from `rng` at the onset).
        out: the run folder.
        targets: the run's targets (a crashed target is replaced).
        clearing: the run's road clearing (what still overlaps after an event is a wreck).
    """

    def __init__(self, ctx: HazardContext, out: Path, targets: Targets, clearing: Clearing) -> None:
        super().__init__(ctx)
        self.out = out
        self.targets = targets
        self.clearing = clearing
        self.tracks = AtomicParquetWriter(out / "tracks.parquet", TRACKS)
        self.signals: AtomicParquetWriter | None = None  # opened once SUMO runs, if it has any
        self.event_rows: list[dict[str, Any]] = []
        self.to_remove: set[str] = set()
        self.assist: EmergencyBrake | None = None
        """The run's emergency brake, whose warnings and brakings an event's row records."""

    def close(self) -> None:
        """Publish `tracks.parquet`, `signals.parquet` and write `events.parquet`.

        They hold the events finished so far; a network with traffic lights gets its
        `signals.parquet` even if none was.
        """
        self.tracks.close()
        if self.sim.signal_links and self.signals is None:
            self.signals = AtomicParquetWriter(self.out / SIGNALS_FILE, SIGNALS)
        if self.signals is not None:
            self.signals.close()
        write_table(
            self.out / "events.parquet",
            pa.Table.from_pylist(
                sorted(self.event_rows, key=lambda r: int(r["event_id"])), schema=EVENTS
            ),
        )

    def update_event(self, ev: ActiveEvent, frame: Frame, index: dict[str, int]) -> None:
        """One step of an event: its onset, its driver, contact, the end of its window."""
        if ev.target_id not in index or ev.hazard.vehicle_id not in index:
            self._abort(ev)
            return
        ti = index[ev.target_id]
        if ev.onset_step is None:
            if ev.hazard.onset:
                ev.onset_step = frame.step
                ev.onset_lane = frame.lane_id[ti]
                route = list(self.api.vehicle.getRoute(ev.target_id))
                ev.path = self.road.path_ahead(ev.onset_lane, route)
                side = self._steer_side(ev, frame, ti)
                lead = (frame.step - ev.trigger_step) * STEP_LENGTH
                ev.plan = draw_plan(ev.profile, self.rng, side, stimulus_lead=lead)
                self.notify("onset", ev, frame)
            elif (frame.step - ev.trigger_step) * STEP_LENGTH > self.p.onset_timeout:
                self._abort(ev)
                return
            else:
                return
        assert ev.plan is not None
        t = (frame.step - ev.onset_step) * STEP_LENGTH
        if ev.driver is None:
            # From the onset on the target is the driver's: it keeps its speed and lane until
            # its reaction time has passed, then acts.
            ev.driver = self._driver(ev, frame, ti, t)
            ev.target_route = remaining_route(self.api, ev.target_id)
        if t < 5.0:
            if not ev.sumo_contact:
                ev.sumo_contact = any(
                    ev.target_id in (c.collider, c.victim) for c in self.sim.collisions
                )
            if ev.collision_time is None:
                self._check_contact(ev, frame, index, t)
        driver = ev.driver
        if isinstance(driver, ClosedLoopDriver) and ev.recovered_time is None:
            driver.observe(frame, ti, STEP_LENGTH)
            # What SUMO would drive, for the resolved driver to adapt to before the hand-back.
            driver.sumo_speed = (
                float(self.api.vehicle.getSpeedWithoutTraCI(ev.target_id))
                if driver.resolved
                else math.inf
            )
            ready = driver.ready_to_hand_back and ev.collision_time is None
            args = (ev.target_id, frame.lane_id[ti], ev.target_route, driver.state.speed)
            if ready and hand_back(self.api, *args, driver.sumo_speed):
                ev.recovered_time = round(t, 10)
        if frame.step - ev.onset_step == WINDOW_AFTER - 1:
            self.notify("finish", ev, frame)
            self._finish(ev)

    def _steer_side(self, ev: ActiveEvent, frame: Frame, ti: int) -> int:
        """Where the target's driver can swerve (+1 left, -1 right, 0 nowhere).

        Away from an intruder if there is a lane there, else the other side; for a rear-end
        the left (overtaking) side first. With the profile's `swerve_needs_road`, a side where
        the road ends within the profile's `swerve_room` s at the target's speed is no room.
        """
        prefer = [-ev.side, ev.side] if ev.side else [1, -1]
        lane_id = frame.lane_id[ti]
        for side in prefer:
            if self.road.neighbour(lane_id, side) is None:
                continue
            if ev.profile.swerve_needs_road and not self._road_beside(ev, frame, ti, side):
                continue
            return side
        return 0

    def _road_beside(self, ev: ActiveEvent, frame: Frame, ti: int, side: int) -> bool:
        """Whether the road goes on one lane to `side` of the target's path for a while.

        The path is the one its driver steers by; the road must go on for `swerve_room` s at
        the target's speed: not where an acceleration lane ends, nor into the gore where a
        deceleration lane leaves.
        """
        path = ev.path
        assert path is not None
        s0, _, _ = path.project(float(frame.x[ti]), float(frame.y[ti]))
        offset = side * self.road.lanes[frame.lane_id[ti]].width
        reach = max(ev.profile.swerve_room * float(frame.speed[ti]), 10.0)
        points = np.array([path.point_at(s0 + d, offset) for d in np.linspace(0.0, reach, 12)])
        return bool(self.road.on_road(points).all())

    def _driver(self, ev: ActiveEvent, frame: Frame, ti: int, t: float) -> EvasiveDriver:
        lane = frame.lane_id[ti]
        assert ev.path is not None
        path = ev.path
        width = self.road.lanes[lane].width if lane in self.road.lanes else 3.2
        state = BicycleState(
            x=float(frame.x[ti]), y=float(frame.y[ti]), heading=float(frame.heading[ti]),
            speed=float(frame.speed[ti]), accel=min(float(frame.accel[ti]), 0.0),
        )  # fmt: skip
        assert ev.plan is not None
        kind = ClosedLoopDriver if ev.profile.closed_loop else EvasiveDriver
        driver = kind(
            profile=ev.profile, plan=ev.plan, state=state, path=path, lane_width=width,
            wheelbase=0.6 * float(frame.length[ti]), onset_in=-t,
        )  # fmt: skip
        driver.stopped = ev.collision_time is not None
        if isinstance(driver, ClosedLoopDriver):
            driver.intruder_side = ev.side
            driver.width = float(frame.width[ti])
        return driver

    def _check_contact(
        self, ev: ActiveEvent, frame: Frame, index: dict[str, int], t: float
    ) -> None:
        ti = index[ev.target_id]
        near = np.flatnonzero(
            np.hypot(frame.x - frame.x[ti], frame.y - frame.y[ti])
            <= 0.5 * (frame.length + frame.length[ti]) + 1.0
        )
        near = near[near != ti]
        if near.size == 0:
            return
        hit = risk.boxes_overlap(frame_boxes(frame, ti)[None, :], frame_boxes(frame, near))
        if not hit.any():
            return
        rows = near[hit]
        j = int(rows[np.argmin(np.hypot(frame.x[rows] - frame.x[ti], frame.y[rows] - frame.y[ti]))])
        vt = frame.speed[ti] * np.array([math.cos(frame.heading[ti]), math.sin(frame.heading[ti])])
        vp = frame.speed[j] * np.array([math.cos(frame.heading[j]), math.sin(frame.heading[j])])
        ev.collision_time = round(t, 10)
        ev.collision_partner = frame.vehicle_id[j]
        ev.collision_rel_speed = float(np.hypot(*(vt - vp)))
        # Vehicles in a collision brake to a stop and are removed after the window.
        partner = frame.vehicle_id[j]
        ev.crashed.update((ev.target_id, partner))
        self.state.busy.update(ev.crashed)
        if ev.driver is not None:
            ev.driver.stopped = True
        self._stop_vehicle(partner)
        self.notify("contact", ev, frame)

    def _stop_vehicle(self, vid: str) -> None:
        """Make a vehicle in a collision brake to a stop, whoever drives it."""
        for ev in self.state.active:
            if ev.target_id == vid and ev.driver is not None:
                ev.driver.stopped = True
                return
            if ev.hazard.vehicle_id == vid:
                ev.hazard.stop()
                return
        brake_to_stop(self.api, vid)

    def command(self, ev: ActiveEvent) -> None:
        """Push this step's commands of an event (its hazard vehicle, its driver) to SUMO."""
        kin = ev.hazard.step(STEP_LENGTH)
        if kin is not None:
            self.sim.kinematics[ev.hazard.vehicle_id] = kin
        if ev.driver is not None and ev.recovered_time is not None:
            if ev.driver.stopped or ev.collision_time is not None:
                brake_to_stop(self.api, ev.target_id)  # a contact after the hand-back
        elif ev.driver is not None:
            if ev.collision_time is not None:
                ev.driver.stopped = True
            s = ev.driver.step(STEP_LENGTH)
            length = 2.0 * ev.driver.wheelbase / 1.2
            move_to(self.api, ev.target_id, s.x, s.y, s.heading, length, s.speed)
            self.sim.kinematics[ev.target_id] = (s.speed, s.accel, s.yaw_rate)
        elif ev.collision_time is not None:
            self.api.vehicle.setSpeedMode(ev.target_id, 0)
            self.api.vehicle.setSpeed(ev.target_id, 0.0)

    def _finish(self, ev: ActiveEvent) -> None:
        frames = list(self.state.buffer)
        assert frames[WINDOW_BEFORE].step == ev.onset_step and len(frames) == WINDOW
        rows = window_rows(ev.event_id, frames, ev.target_id, ev.hazard.vehicle_id)
        label = self._label(frames, ev)
        assert ev.plan is not None
        row = {
            "event_id": ev.event_id, "net": self.net.name, "seed": self.config.seed,
            "target_id": ev.target_id, "hazard_id": ev.hazard.vehicle_id,
            "conflict_type": ev.conflict_type,
            "onset_time": frames[WINDOW_BEFORE].time,
            "collision": ev.collision_time is not None,
            "collision_time": ev.collision_time,
            "collision_partner": ev.collision_partner,
            "collision_rel_speed": ev.collision_rel_speed,
            "maneuver": label, "driver_profile": ev.profile.name,
            "reaction_time": ev.driver.first_action if ev.driver is not None else None,
        }  # fmt: skip
        assert ev.path is not None
        row |= asdict(event_surrogates(
            frames, ev.target_id, ev.hazard.vehicle_id, ev.path, ev.conflict_type,
            ev.collision_time,
        ))  # fmt: skip
        row["recovered_time"] = ev.recovered_time
        row["assist_warning_time"] = row["assist_brake_time"] = None
        if self.assist is not None:
            onset = frames[WINDOW_BEFORE].time
            times = self.assist.first_times(ev.target_id, frames[0].time, frames[-1].time)
            row["assist_warning_time"], row["assist_brake_time"] = (
                None if t is None else round(t - onset, 10) for t in times
            )
        # The event's tracks and its row together or neither: a stop signal waits till both.
        links = self.sim.signal_links
        if links and self.signals is None:
            self.signals = AtomicParquetWriter(self.out / SIGNALS_FILE, SIGNALS)
        with files.held():
            self.tracks.write(rows.columns, sort_by=("frame", "vehicle_id"))
            if self.signals is not None:
                self.signals.write(signal_columns(links, frames, ev.event_id))
            self.event_rows.append(row)
            s = self.state.summary
            s.events += 1
            _count(s.by_conflict, ev.conflict_type)
            _count(s.by_collision, collision_group_name(ev.collision_time))
            _count(s.by_maneuver, label)
            if (ev.collision_time is not None) == ev.sumo_contact:
                s.sumo_agrees += 1
            else:
                s.sumo_disagrees += 1
        self._close(ev)

    def _label(self, frames: list[Frame], ev: ActiveEvent) -> str:
        """The manoeuvre from the target's motion between onset and contact (or window end).

        What a vehicle does after a contact (braking to a stop) is no evasive manoeuvre.
        """
        end = WINDOW
        if ev.collision_time is not None:
            end = WINDOW_BEFORE + round(ev.collision_time / STEP_LENGTH)
        after = frames[WINDOW_BEFORE:end]
        accel, xy = [], []
        for f in after:
            if ev.target_id in f.vehicle_id:
                i = f.vehicle_id.index(ev.target_id)
                accel.append(f.accel[i])
                xy.append((f.x[i], f.y[i]))
        if not xy or ev.driver is None:
            return "none"
        path = ev.driver.path  # the target's lane at onset, along its route
        lateral = np.array([path.project(x, y)[1] for x, y in xy])
        return maneuver_label(np.array(accel), lateral)

    def _abort(self, ev: ActiveEvent) -> None:
        self.state.summary.aborted_hazards += 1
        self.notify("abort", ev, self.state.buffer[-1])
        self._close(ev)

    def _close(self, ev: ActiveEvent) -> None:
        """Hand the event's vehicles back to SUMO, remove crashed ones, free the target.

        A vehicle another active event still drives (its target or hazard, or one it crashed
        into) is left to that event; crashed vehicles are removed once no event uses them.
        """
        self.state.active.remove(ev)
        self.clearing.remove_overlaps(ev)
        in_use = self.state.in_use()
        alive = set(self.api.vehicle.getIDList())
        hazard = ev.hazard.vehicle_id
        if hazard not in ev.crashed and hazard not in in_use:
            ev.hazard.release()
        target = ev.target_id
        if target in alive and target not in ev.crashed and target not in in_use:
            self.api.vehicle.setSpeed(target, -1)
            if ev.target_route:
                restore_route(self.api, target, ev.target_route)
        self.to_remove.update(ev.crashed)
        for vid in sorted(self.to_remove - in_use):
            if vid in alive:
                self.sim.remove_vehicle(vid)
        self.to_remove &= in_use
        self.state.busy = in_use | self.to_remove
        slot = self.state.slots[ev.slot]
        slot.ready_at = self.sim.time + self.p.cooldown
        if target in ev.crashed:
            self.targets.release_keep_right(slot)
            slot.vehicle_id = None
            slot.seen_since = None


def _count(d: dict[str, int], key: str) -> None:
    d[key] = d.get(key, 0) + 1
