"""Hazard-triggering vehicles (the paper's Section V.A): choose one, make it misbehave.

For a target with no active event and past its cooldown, every nearby background vehicle's
risk toward the target is computed with `risk.pairwise_risk`; among the vehicles placed for the
conflict type drawn for this attempt, the one with the highest risk becomes the hazard:

- `rear_end`: the leader in the target's lane brakes hard (jerk-limited ramp to a deceleration
  drawn from a Gaussian);
- `cut_in`: a vehicle ahead in an adjacent lane moves into the target's lane with a small gap;
- `merge`: a vehicle on an acceleration lane forces its way in front of the target.

The hazard vehicle's SUMO safety checks (speed mode, lane-change mode) are off for the
manoeuvre and restored afterwards. Hazard onset is the step at which its behaviour crosses a
threshold drawn per event: deceleration for `rear_end`, lateral offset from its lane centre for
`cut_in` and `merge`.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cosim.drivers import G, VehicleLimits
from cosim.roads import Path2D, RoadMap, clip
from cosim.simulation import TRACI_ERRORS

CONFLICT_TYPES = ("rear_end", "cut_in", "merge")


POST_CONTACT_DECEL = VehicleLimits().mu * G
"""After a collision every vehicle involved brakes at the friction limit (m/s^2)."""
SPEED_MODE_PHYSICAL_BRAKE = 30  # no safe-speed check, but deceleration bounded by decel

SPEED_MODE_DEFAULT = 31
SPEED_MODE_UNSAFE = 0  # no safe-speed, acceleration, deceleration or right-of-way checks
LANE_CHANGE_MODE_NONE = 0  # no lane changes of its own; TraCI changes ignore others


@dataclass(frozen=True)
class Gauss:
    """A Gaussian clipped to [lo, hi]: how per-event thresholds and strengths are drawn."""

    mean: float
    sd: float
    lo: float
    hi: float

    def draw(self, rng: np.random.Generator) -> float:
        """One clipped sample."""
        return float(np.clip(rng.normal(self.mean, self.sd), self.lo, self.hi))


@dataclass(frozen=True)
class HazardParams:
    """Every knob of the hazard triggering, with the defaults the bundled nets are tuned for.

    Attributes:
        cooldown: seconds after a target's event before it can get the next (paper: 30 s).
        search_radius: background vehicles within this distance (m) are scored.
        search_every: steps between two hazard searches for an idle target.
        conflict_weights: how often each conflict type is attempted (paper's Table II shares);
            renormalised over the types the network offers.
        rear_end_gap: (min, max) bumper gap (m) to the leader for a rear-end.
        cut_in_gap: (min, max) longitudinal gap (m) from the target's front to the intruder's
            rear for a cut-in or a merge.
        cut_in_min_speed_ratio: an intruder slower than this fraction of the target's speed
            is not a cut-in but an obstacle; it is not chosen.
        merge_gap: (min, max) gap (m) for a merge: ramp vehicles are found further ahead.
        merge_min_speed_ratio: as `cut_in_min_speed_ratio` for a merge, lower because a
            vehicle on an acceleration lane is still accelerating.
        rear_end_decel: the leader's braking (m/s^2).
        rear_end_jerk: how fast that braking builds up (m/s^3).
        rear_end_brake_time: how long the leader brakes (s), then holds its speed.
        cut_in_lat_speed: mean lateral speed of the lane change (m/s).
        cut_in_decel: braking of the intruder once in the lane (m/s^2).
        decel_threshold: deceleration (m/s^2) that marks a rear-end onset.
        lateral_threshold: offset (m) from its lane centre that marks a cut-in/merge onset.
        rear_end_stop_share: with hazards that end (`cosim.drivers.HAZARDS_END`), the share
            of rear-end leaders that brake to a standstill; the others brake to
            `rear_end_end_speed` x their speed at the trigger. Half: the one rear-end the
            paper describes brakes to a stop (its Scenario I); with 0.3, 23 % of v3's
            rear-end events collided against v2's 33 % (docs/events.md).
        rear_end_end_speed: the lower speed a leader that does not stop brakes to, as a
            fraction of its speed.
        rear_end_hold: seconds it keeps that speed before SUMO drives it on.
        rear_end_stop_time: seconds a leader that stopped stands before SUMO drives it on.
        cut_in_brake_time: with hazards that end, how long the intruder brakes (s), from
            half-way through its lane change; once in the lane and the brake released, SUMO
            drives it on.
        ending_cut_in_decel: with hazards that end, the intruder's braking once in the lane
            (m/s^2), in place of `cut_in_decel`: harder, for it lasts `cut_in_brake_time` s
            only; with `cut_in_decel`, v3's cut-ins collided in 17 % of events against the
            paper's 38 % for all its events (docs/realism.md).
        onset_timeout: seconds a triggered hazard may take to reach its onset, else it is
            dropped (e.g. SUMO could not let it move).
        no_hazard_timeout: simulated seconds without any new hazard before a run gives up.
        warmup: simulated seconds of background traffic before targets are chosen.
    """

    cooldown: float = 30.0
    search_radius: float = 100.0
    search_every: int = 5
    conflict_weights: dict[str, float] = field(
        # Attempts, not outcomes: a merge needs the target beside the acceleration lane and
        # fails more often, so it is attempted more often than the 18 % it should end up as.
        default_factory=lambda: {"cut_in": 0.50, "merge": 0.30, "rear_end": 0.20}
    )
    rear_end_gap: tuple[float, float] = (3.0, 30.0)
    cut_in_gap: tuple[float, float] = (-3.0, 15.0)
    cut_in_min_speed_ratio: float = 0.7
    merge_gap: tuple[float, float] = (1.0, 35.0)
    merge_min_speed_ratio: float = 0.5
    rear_end_decel: Gauss = Gauss(6.5, 1.5, 3.5, 9.5)
    rear_end_jerk: float = 20.0
    rear_end_brake_time: Gauss = Gauss(2.5, 0.8, 1.0, 5.0)
    cut_in_lat_speed: Gauss = Gauss(1.8, 0.5, 0.8, 3.0)
    cut_in_decel: Gauss = Gauss(2.0, 1.2, 0.0, 5.0)
    decel_threshold: Gauss = Gauss(4.0, 1.0, 2.0, 6.5)
    lateral_threshold: Gauss = Gauss(0.9, 0.35, 0.3, 1.6)
    rear_end_stop_share: float = 0.5
    rear_end_end_speed: Gauss = Gauss(0.3, 0.15, 0.1, 0.7)
    rear_end_hold: Gauss = Gauss(1.0, 0.5, 0.3, 2.5)
    rear_end_stop_time: Gauss = Gauss(3.0, 1.0, 1.5, 6.0)
    cut_in_brake_time: Gauss = Gauss(3.0, 1.0, 1.0, 5.0)
    ending_cut_in_decel: Gauss = Gauss(5.0, 1.5, 1.0, 8.0)
    onset_timeout: float = 4.0
    no_hazard_timeout: float = 600.0
    warmup: float = 60.0


@dataclass
class Candidate:
    """A background vehicle placed for a conflict with the target."""

    vehicle_id: str
    conflict_type: str
    gap: float  # m, bumper to bumper along the road
    side: int  # +1 left of the target, -1 right, 0 same lane


def merge_lanes(
    road: RoadMap, on_ramp_edges: tuple[str, ...], main_edges: tuple[str, ...]
) -> set[str]:
    """Lanes from which a vehicle merges into the main road.

    Lane 0 of a main edge that is also an on-ramp edge: the acceleration lane beside the main
    lanes.
    """
    lanes = set()
    for edge in on_ramp_edges:
        if edge in main_edges:
            lane = f"{edge}_0"
            if lane in road.lanes:
                lanes.add(lane)
    return lanes


def find_candidates(
    api: Any, target: str, merge_from: set[str], p: HazardParams
) -> list[Candidate]:
    """Background vehicles placed for each conflict type, from SUMO's leader/neighbour queries."""
    out: list[Candidate] = []
    leader = api.vehicle.getLeader(target, p.rear_end_gap[1])
    if leader and leader[0] and p.rear_end_gap[0] <= leader[1] <= p.rear_end_gap[1]:
        out.append(Candidate(leader[0], "rear_end", float(leader[1]), 0))
    # getNeighbors mode bits: 1 = right (else left), 2 = leaders (else followers); checked
    # against SUMO 1.28 (mode 2 lists leaders in the lane of higher index, the left one).
    target_speed = float(api.vehicle.getSpeed(target))
    for mode, side in ((2, 1), (3, -1)):
        for vid, dist in api.vehicle.getNeighbors(target, mode):
            merging = api.vehicle.getLaneID(vid) in merge_from
            gap = p.merge_gap if merging else p.cut_in_gap
            ratio = p.merge_min_speed_ratio if merging else p.cut_in_min_speed_ratio
            if not gap[0] <= dist <= gap[1]:
                continue
            if float(api.vehicle.getSpeed(vid)) < ratio * target_speed:
                continue
            out.append(Candidate(vid, "merge" if merging else "cut_in", float(dist), side))
    return out


class Hazard:
    """A background vehicle executing its hazard; call `step` once per simulation step.

    Attributes:
        onset: True from the step its behaviour crossed the threshold.
        stopped: True after a collision: it brakes at the friction limit until it stands.
    """

    conflict_type: str

    def __init__(self, api: Any, vehicle_id: str, rng: np.random.Generator) -> None:
        self.api = api
        self.vehicle_id = vehicle_id
        self.rng = rng
        self.onset = False
        self.released = False
        self.stopped = False
        self._speed_mode = int(api.vehicle.getSpeedMode(vehicle_id))
        self._lc_mode = int(api.vehicle.getLaneChangeMode(vehicle_id))
        self._route = remaining_route(api, vehicle_id)
        api.vehicle.setSpeedMode(vehicle_id, SPEED_MODE_UNSAFE)
        api.vehicle.setLaneChangeMode(vehicle_id, LANE_CHANGE_MODE_NONE)

    def step(self, dt: float) -> tuple[float, float, float] | None:
        """Command the next step; return (speed, accel, yaw_rate) if it drives it itself."""
        raise NotImplementedError

    def stop(self) -> None:
        """After a collision: brake at the friction limit until it stands, then stay."""
        self.stopped = True

    def release(self) -> None:
        """Give the vehicle back to SUMO with its safety checks restored."""
        if self.released:
            return
        self.released = True
        if self.vehicle_id in self.api.vehicle.getIDList():
            self.api.vehicle.setSpeed(self.vehicle_id, -1)
            self.api.vehicle.setSpeedMode(self.vehicle_id, self._speed_mode)
            self.api.vehicle.setLaneChangeMode(self.vehicle_id, self._lc_mode)
            restore_route(self.api, self.vehicle_id, self._route)


class RearEndHazard(Hazard):
    """The leader brakes hard: a jerk-limited ramp to the drawn deceleration, held for a while."""

    conflict_type = "rear_end"

    def __init__(
        self, api: Any, vehicle_id: str, rng: np.random.Generator, p: HazardParams
    ) -> None:
        super().__init__(api, vehicle_id, rng)
        self.decel = p.rear_end_decel.draw(rng)
        self.jerk = p.rear_end_jerk
        self.brake_time = p.rear_end_brake_time.draw(rng)
        self.threshold = p.decel_threshold.draw(rng)
        self.speed = float(api.vehicle.getSpeed(vehicle_id))
        self.accel = 0.0
        self.t = 0.0

    def step(self, dt: float) -> tuple[float, float, float] | None:
        """Brake (ramp), then hold speed; the onset is when deceleration passes the threshold."""
        if self.stopped:
            want, jerk = -POST_CONTACT_DECEL, 200.0
        else:
            want, jerk = self._want(), self.jerk
        self.accel = clip(want, self.accel - jerk * dt, self.accel + jerk * dt)
        self.speed = max(0.0, self.speed + self.accel * dt)
        if -self.accel >= self.threshold and self.speed > 0:
            self.onset = True
        self.t += dt
        self.api.vehicle.setSpeed(self.vehicle_id, self.speed)
        return None

    def _want(self) -> float:
        """The acceleration (m/s^2) it brakes towards: its deceleration for its brake time."""
        return -self.decel if self.t < self.brake_time else 0.0


class LaneIntrusion(Hazard):
    """Cut-in or merge: move into the target's lane in front of it, then brake a little.

    The lateral motion is a minimum-jerk profile along the target's lane, driven with
    `moveToXY`, so it is smooth and its onset is well defined.
    """

    def __init__(
        self,
        api: Any,
        vehicle_id: str,
        rng: np.random.Generator,
        p: HazardParams,
        conflict_type: str,
        lane_path: Path2D,
        state: tuple[float, float, float, float, float],
    ) -> None:
        super().__init__(api, vehicle_id, rng)
        self.conflict_type = conflict_type
        x, y, heading, speed, self.length = state
        self.path = lane_path
        self.s, self.d0, _ = lane_path.project(x, y)
        self.speed = speed
        lat_speed = p.cut_in_lat_speed.draw(rng)
        # A minimum-jerk profile peaks at 1.875 times its mean lateral speed.
        self.duration = max(abs(self.d0) / lat_speed, 1.0)
        self.decel = self._decel(p).draw(rng)
        self.threshold = p.lateral_threshold.draw(rng)
        self.t = 0.0
        self.accel = 0.0
        self.heading = heading
        self.x, self.y = x, y
        self._start(p, rng)

    def _start(self, p: HazardParams, rng: np.random.Generator) -> None:
        """Draw what a subclass adds to the manoeuvre (after the lane change's own draws)."""

    def _decel(self, p: HazardParams) -> Gauss:
        """The distribution of its braking once in the lane (m/s^2)."""
        return p.cut_in_decel

    def step(self, dt: float) -> tuple[float, float, float] | None:
        """Advance along the target's lane, closing the lateral offset to 0."""
        if self.stopped:
            # Straight on along its heading, braking at the friction limit until it stands.
            new_speed = max(0.0, self.speed - POST_CONTACT_DECEL * dt)
            self.accel = (new_speed - self.speed) / dt
            step = 0.5 * (self.speed + new_speed) * dt
            self.speed = new_speed
            self.x += step * math.cos(self.heading)
            self.y += step * math.sin(self.heading)
            move_to(
                self.api, self.vehicle_id, self.x, self.y, self.heading, self.length, self.speed
            )
            return self.speed, self.accel, 0.0
        self.t += dt
        tau = min(self.t / self.duration, 1.0)
        d = self.d0 * (1.0 - (10 * tau**3 - 15 * tau**4 + 6 * tau**5))
        d_dot = (
            -self.d0 * (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / self.duration if tau < 1 else 0.0
        )
        if abs(d - self.d0) >= self.threshold:
            self.onset = True
        want = self._want(tau, dt)
        self.accel = clip(want, self.accel - 10.0 * dt, self.accel + 10.0 * dt)
        new_speed = max(0.0, self.speed + self.accel * dt)
        self.s += 0.5 * (self.speed + new_speed) * dt
        self.speed = new_speed
        x, y = self.path.point_at(self.s, d)
        _, _, road_heading = self.path.project(x, y)
        heading = road_heading + math.atan2(d_dot, max(self.speed, 0.5))
        yaw_rate = math.remainder(heading - self.heading, 2 * math.pi) / dt
        self.heading = heading
        self.x, self.y = x, y
        move_to(self.api, self.vehicle_id, x, y, heading, self.length, self.speed)
        return self.speed, self.accel, yaw_rate

    def _want(self, tau: float, dt: float) -> float:
        """The acceleration (m/s^2) it brakes towards at lane-change progress `tau` (0..1)."""
        return -self.decel if tau > 0.5 else 0.0


class EndingHazard(Hazard):
    """What the hazards that end (`cosim.drivers.HAZARDS_END`) share: how SUMO gets them back.

    At the release SUMO goes on from the hazard's own speed, the one its tracks recorded:
    under `moveToXY` SUMO's idea of the vehicle's speed is the distance it was moved along
    the lane SUMO mapped it to, which differs from the model's on a bend (the ring: 1 %) or
    where it was mapped onto another lane (a junction: down to nothing), and the recorded
    speed would step to SUMO's at the release. From there SUMO brakes within its own limits.
    """

    speed: float

    def release(self) -> None:
        """Give the vehicle back to SUMO at its speed, with its safety checks restored."""
        if not self.released and self.vehicle_id in self.api.vehicle.getIDList():
            self.api.vehicle.setPreviousSpeed(self.vehicle_id, self.speed)
        super().release()

    def stop(self) -> None:
        """After a collision: brake at the friction limit, SUMO's brake if SUMO drives it."""
        super().stop()
        if self.released and self.vehicle_id in self.api.vehicle.getIDList():
            brake_to_stop(self.api, self.vehicle_id)


class BoundedRearEnd(EndingHazard, RearEndHazard):
    """A rear-end leader whose emergency brake ends (`cosim.drivers.HAZARDS_END`).

    It brakes as `RearEndHazard` does, but to a lower speed drawn per event, or to a
    standstill in `rear_end_stop_share` of the events, easing off the brake with its jerk so
    that it arrives there; it keeps that speed for `rear_end_hold` s (stands for
    `rear_end_stop_time` s), then SUMO drives it on (`EndingHazard`).
    """

    def __init__(
        self, api: Any, vehicle_id: str, rng: np.random.Generator, p: HazardParams
    ) -> None:
        super().__init__(api, vehicle_id, rng, p)
        self.stops = bool(rng.random() < p.rear_end_stop_share)
        self.end_speed = 0.0 if self.stops else self.speed * p.rear_end_end_speed.draw(rng)
        self.hold = (p.rear_end_stop_time if self.stops else p.rear_end_hold).draw(rng)
        self.easing = False
        self.held = 0.0

    def _want(self) -> float:
        # Ease off once the brake, ramped off at the jerk, ends at the speed it brakes to; not
        # before the onset (the deceleration must cross its threshold).
        if not self.easing and self.onset:
            self.easing = self.speed <= self.end_speed + self.accel**2 / (2.0 * self.jerk)
        return 0.0 if self.easing else -self.decel

    def step(self, dt: float) -> tuple[float, float, float] | None:
        """Brake, ease off, hold; then hand it to SUMO (nothing more to command)."""
        if self.released:
            return None
        if self.easing and not self.stopped and self.accel == 0.0:
            self.held += dt
            if self.held >= self.hold:
                self.release()
                return None
        return super().step(dt)


class BoundedIntrusion(EndingHazard, LaneIntrusion):
    """A cut-in or merge that completes (`cosim.drivers.HAZARDS_END`).

    The lane change is `LaneIntrusion`'s; the brake after it lasts `cut_in_brake_time` s.
    Once the intruder is in the lane's centre and its brake is off, SUMO drives it on
    (`EndingHazard`).
    """

    def _decel(self, p: HazardParams) -> Gauss:
        return p.ending_cut_in_decel

    def _start(self, p: HazardParams, rng: np.random.Generator) -> None:
        self.brake_time = p.cut_in_brake_time.draw(rng)
        self.braked = 0.0

    def _want(self, tau: float, dt: float) -> float:
        if tau > 0.5 and self.braked < self.brake_time:
            self.braked += dt
            return -self.decel
        return 0.0

    def step(self, dt: float) -> tuple[float, float, float] | None:
        """The lane change; once in the lane with the brake off, hand it to SUMO."""
        if self.released:
            return None
        in_lane = self.t >= self.duration and self.braked >= self.brake_time
        if in_lane and not self.stopped and self.accel == 0.0:
            self.release()
            return None
        return super().step(dt)


def brake_to_stop(api: Any, vid: str) -> None:
    """A SUMO-driven vehicle in a collision brakes at the friction limit until it stands."""
    api.vehicle.setSpeedMode(vid, SPEED_MODE_PHYSICAL_BRAKE)
    api.vehicle.setDecel(vid, POST_CONTACT_DECEL)
    api.vehicle.setEmergencyDecel(vid, POST_CONTACT_DECEL)
    api.vehicle.setSpeed(vid, 0.0)


def move_to(
    api: Any, vid: str, x: float, y: float, heading: float, length: float, speed: float
) -> None:
    """Place a vehicle's footprint centre at (x, y) with `heading` (rad) for the next step.

    `moveToXY` takes the front bumper and navigational degrees. keepRoute=2 places it at the
    exact position, off the lane centre if need be, mapped to the nearest lane: keepRoute=1
    (route edges only) costs ~10 ms a call on a ring whose routes repeat hundreds of edges,
    against ~1 ms. The route this may cut is restored by `restore_route`. Its previous speed is
    set so SUMO's followers and the hand-back see the model's speed.
    """
    fx = x + 0.5 * length * math.cos(heading)
    fy = y + 0.5 * length * math.sin(heading)
    angle = (90.0 - math.degrees(heading)) % 360.0
    api.vehicle.moveToXY(vid, "", -1, fx, fy, angle, 2)
    api.vehicle.setPreviousSpeed(vid, speed)


def route_left(api: Any, vid: str) -> float:
    """Metres a vehicle can still drive along its route (to the end of its last edge)."""
    last = api.vehicle.getRoute(vid)[-1]
    length = float(api.lane.getLength(f"{last}_0"))
    d = float(api.vehicle.getDrivingDistance(vid, last, length))
    return d if d >= 0 else 0.0


def remaining_route(api: Any, vid: str) -> list[str]:
    """The edges a vehicle still has to drive, its current one first."""
    route = list(api.vehicle.getRoute(vid))
    return route[int(api.vehicle.getRouteIndex(vid)) :]


def restore_route(api: Any, vid: str, remaining: list[str]) -> None:
    """After `moveToXY` control: put back the rest of the route the vehicle had.

    If it now stands on an edge of that route, the route continues from there; if it was
    mapped elsewhere (a junction, a ramp), SUMO keeps the route it has.
    """
    edge = api.vehicle.getRoadID(vid)
    if edge not in remaining:
        return
    rest = remaining[remaining.index(edge) :]
    route = [e for i, e in enumerate(rest) if i == 0 or e != rest[i - 1]]
    # SUMO may refuse (no connection from where it stands): it then keeps the route it has.
    with contextlib.suppress(*TRACI_ERRORS):
        api.vehicle.setRoute(vid, route)
