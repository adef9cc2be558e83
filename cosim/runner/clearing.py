"""Clearing the road of what SUMO without teleports would leave there for ever: wrecks, jams."""

from __future__ import annotations

import contextlib

import numpy as np

import risk
from cosim.frame_risk import frame_boxes
from cosim.hazards import brake_to_stop
from cosim.runner.hazard_state import ActiveEvent
from cosim.runner.part import HazardContext, Part
from cosim.simulation import TRACI_ERRORS, Frame

WRECK_CLEARANCE = 3.0
"""Seconds a crashed background vehicle stays before it is removed."""
HALTING_SPEED = 0.1
"""Below this speed (m/s) a vehicle is halting: SUMO's threshold for its waiting time."""
JAM_TIMEOUT = 60.0
"""Seconds a vehicle may halt at the head of its queue, held by no traffic light and no planned
stop, before it is removed as stuck: what SUMO's `--time-to-teleport` does to a jam, which
these runs turn off."""
JAM_LOOKAHEAD = 50.0
"""A halting vehicle with a leader or a traffic light within this distance (m) is held by it."""
GREEN_GRACE = 10.0
"""Seconds after which a vehicle overdue at a light is looked at again, and that one found
at a green light gets to move off: one that halts through a green light again that much later
is not held by it (a car waiting for a lane change it could not make, at the end of a lane
before a junction, waited there some 13,000 s: each look, a minute apart, found a red light)."""


class Clearing(Part):
    """Removes wrecks and stuck vehicles that no active event uses.

    Args:
        ctx: the run's shared things (its active events, last frames and counts).
    """

    def __init__(self, ctx: HazardContext) -> None:
        super().__init__(ctx)
        self.wrecks: dict[str, float] = {}  # background vehicle -> when to remove it
        self.halting_since: dict[str, float] = {}  # halting vehicle -> when it last moved
        self.seen_at_green: set[str] = set()  # overdue vehicles last found halting at a green

    def clear_wrecks(self, frame: Frame) -> None:
        """Remove crashed background vehicles before they block a lane.

        Vehicles SUMO reports in a collision brake to a stop and are removed `WRECK_CLEARANCE`
        s later, unless an event still uses them. SUMO's `warn` action leaves colliding
        vehicles overlapping, and with teleports off an overlapping pair in a queue blocks
        its lane for ever.
        """
        in_use = self.state.in_use()
        for c in self.sim.collisions:
            for vid in (c.collider, c.victim):
                if vid not in in_use and vid not in self.wrecks:
                    self.wrecks[vid] = frame.time + WRECK_CLEARANCE
                    with contextlib.suppress(*TRACI_ERRORS):
                        brake_to_stop(self.api, vid)
        due = sorted(v for v, t in self.wrecks.items() if t <= frame.time and v not in in_use)
        if due:
            alive = set(frame.vehicle_id)
            for vid in due:
                del self.wrecks[vid]
                if vid in alive:
                    self.sim.remove_vehicle(vid)
                    self.state.summary.wrecks_removed += 1

    def clear_jams(self, frame: Frame) -> None:
        """Remove vehicles that have halted at the head of their queue for `JAM_TIMEOUT` s.

        With teleports off, SUMO leaves a deadlock for ever: on `ring_merge` two vehicles for
        the off-ramp, one at the end of the lane beside the exit lane and waiting to change
        into it, one in the exit lane beside it and kept back by its lateral gap, stood for
        good; the queue behind them spread round the ring, every target stood in it, and the
        run gave up. A vehicle an event uses or a wreck is left alone; one held by a traffic
        light, a planned stop or a leader ahead (queued, not stuck) gets another
        `JAM_TIMEOUT`, one at a light is looked at again after `GREEN_GRACE` s, and one that
        halts through a green light for that long is not held by it. SUMO is asked nothing
        until some vehicle has halted that long.
        """
        since = self.halting_since
        self.halting_since = {
            frame.vehicle_id[i]: since.get(frame.vehicle_id[i], frame.time)
            for i in np.flatnonzero(frame.speed < HALTING_SPEED).tolist()
        }
        halting = self.halting_since
        self.seen_at_green &= halting.keys()  # one that moved off starts afresh
        overdue = [v for v, t in halting.items() if frame.time - t >= JAM_TIMEOUT]
        if not overdue:
            return
        in_use = self.state.in_use()
        stuck = []
        for vid in sorted(overdue):
            if vid in in_use or vid in self.wrecks or vid in self.sim.removed:
                continue
            held = self._held(vid)
            if held in ("stop", "leader"):
                halting[vid] = frame.time  # its wait starts again
            elif held == "light" or (held == "green" and vid not in self.seen_at_green):
                # Looked at again soon: a light's cycle (120 s on urban_intersection) would
                # otherwise keep every look at a red phase. At green it may have waited for
                # this green: it gets `GREEN_GRACE` s to move off.
                if held == "green":
                    self.seen_at_green.add(vid)
                else:
                    self.seen_at_green.discard(vid)
                halting[vid] = frame.time - JAM_TIMEOUT + GREEN_GRACE
            else:
                stuck.append(vid)
        for vid in stuck:  # decided before any removal: the next in the queue is not stuck
            self.sim.remove_vehicle(vid)
            self.state.summary.jam_removed += 1
        if stuck:
            # Everyone halting gets its time again to move off, so the queue behind a removed
            # vehicle, which has halted about as long, is not removed with it.
            self.halting_since = dict.fromkeys(halting, frame.time)

    def _held(self, vid: str) -> str:
        """What holds a halting vehicle: a planned stop, a leader, a light; "" if nothing.

        `stop`, `leader`, `light` (one that is not green) or `green` (a green light ahead,
        which may just have turned green).

        A leader comes before a light: a queue at a light is the signal's business, and a car
        queued behind one that cannot move off at green is held by that one.
        """
        api = self.api
        if api.vehicle.isStopped(vid):
            return "stop"
        leader = api.vehicle.getLeader(vid, JAM_LOOKAHEAD)
        if leader and leader[0]:
            return "leader"
        tls = api.vehicle.getNextTLS(vid)  # (id, link index, distance, state) of each signal ahead
        if tls and tls[0][2] <= JAM_LOOKAHEAD:
            return "green" if str(tls[0][3]) in "Gg" else "light"
        return ""

    def remove_overlaps(self, ev: ActiveEvent) -> None:
        """At the end of an event, footprints still overlapping near it are wrecks too."""
        frame = self.state.buffer[-1]
        if ev.target_id not in frame.vehicle_id:
            return
        i = frame.vehicle_id.index(ev.target_id)
        near = np.flatnonzero(np.hypot(frame.x - frame.x[i], frame.y - frame.y[i]) < 80.0)
        if near.size < 2:
            return
        boxes = frame_boxes(frame, near)
        hit = risk.boxes_overlap(boxes[:, None, :], boxes[None, :, :])
        np.fill_diagonal(hit, False)
        for k in np.flatnonzero(hit.any(axis=1)).tolist():
            vid = frame.vehicle_id[int(near[k])]
            self.wrecks.setdefault(vid, frame.time)
