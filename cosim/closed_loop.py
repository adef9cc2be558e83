"""Closed-loop evasive driving (`--drivers v3`): braking follows the threat, then hand-back.

v1 and v2 drivers execute a plan drawn at the onset: braking ramps to its planned
deceleration and holds it until the car stands, a swerve holds its offset for ever. A
`ClosedLoopDriver` draws the same kind of plan (which manoeuvre, when each action starts,
how hard it may brake at most) but keeps looking at the scene once it has reacted:

- **Braking follows the threat.** At every step it finds the vehicle ahead on its path
  (`nearest_ahead`: ahead along the path, its footprint overlapping the target's now or in
  `CORRIDOR_LOOKAHEAD` s at their lateral speeds) and brakes with the larger of two
  decelerations, within its plan's maximum and friction: the one that stops it closing in
  before `STANDSTILL_GAP` is left (`cosim.ssm.required_deceleration`, the lead's braking
  included once it brakes harder than `LEAD_BRAKING`), and the one that brings it to the
  lead's speed, slower by what reopens its `profile.time_gap` over `OPEN_GAP_TIME`.
- **Off the throttle.** Once it has reacted, and while the threat lasts, the car coasts
  (`COAST_DECEL`) when it does not brake harder: a swerve without braking slows a little.
- **The brake comes off when the threat is resolved**: nothing ahead on its path, or a
  time-to-collision above `RELEASE_TTC`, an emergency deceleration below `RELEASE_DECEL` and a
  time headway of at least `MIN_HEADWAY` (SUMO's ssm device's default conflict thresholds).
  It brakes again if the threat comes back; slower than before the onset, it pulls away
  (`PULL_AWAY_ACCEL`) unless the vehicle ahead is slower still and moving; up to one that
  stands far ahead at a speed it can ease down from at `APPROACH_DECEL`.
- **The swerve.** A swerve due when the car is slower than `MIN_SWERVE_SPEED` is no lane change: a
  driver whose first action it is dodges within its own lane, away from an intruder
  (`DODGE_OVER`); otherwise the swerve is dropped and the driver brakes (a steering-only
  plan too).
- **Hand-back.** A driver whose threat has been resolved, with the brake off, settled in
  its lane (the swerve's lane centre, or its place in its own lane: within `SETTLE_OFFSET`
  and `SETTLE_HEADING`) for `SETTLE_TIME` is `ready_to_hand_back`; `hand_back` then gives
  the car to SUMO's car-following and lane changing, from the model's position and speed,
  where SUMO can take it.

After a contact nothing of this applies: the car brakes at the friction limit with the wheel
straight until it stands, as v1 and v2 do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from cosim.drivers import EvasiveDriver, G
from cosim.hazards import restore_route
from cosim.roads import Path2D, clip
from cosim.simulation import Frame
from cosim.ssm import required_deceleration
from predictor.contract.window import STEP_LENGTH

STANDSTILL_GAP = 2.5
"""Gap (m) a driver keeps to the vehicle ahead at a standstill (SUMO's `minGap` of a car)."""
RELEASE_TTC = 3.0
"""Time-to-collision (s) above which a vehicle ahead that is closing in is no threat
(SUMO's ssm device logs a conflict below 3 s by default)."""
RELEASE_DECEL = 3.0
"""Deceleration (m/s^2) to keep `STANDSTILL_GAP` to it (the lead's braking included) below
which it is no threat (SUMO's ssm device logs a DRAC above 3 m/s^2 by default)."""
MIN_HEADWAY = 0.5
"""Time headway (s) below which the vehicle ahead is a threat whether or not it closes in
(SUMO's ssm device logs a time gap below 0.5 s by default)."""
BRAKE_FLOOR = 0.5
"""Braking (m/s^2) below which the brake counts as off (for the hand-back) and a resolved
driver may pull away."""
OPEN_GAP_TIME = 2.0
"""Seconds over which a driver restores a safe gap it has lost without closing in."""
MAX_OPENING_SPEED = 6.0
"""At most this much slower (m/s) than the vehicle ahead to open the gap."""
OPEN_GAP_RESPONSE = 1.0
"""Seconds in which a driver who opens a gap reaches the speed difference it wants."""
LEAD_BRAKING = 1.5
"""A vehicle ahead decelerating harder than this (m/s^2) is seen braking (brake lights):
the driver then expects it to go on braking to a stop."""
RELEASE_JERK = 10.0
"""How fast (m/s^3) the brake comes off (and the throttle goes on)."""
COAST_DECEL = 0.6
"""Deceleration (m/s^2) of a car whose driver is off the throttle and not braking (engine
braking and drag at road speeds): a driver who has reacted takes the foot off the throttle
while the threat lasts, a swerve too (v1's and v2's held their speed to the hundredth)."""
PULL_AWAY_ACCEL = 1.5
"""Acceleration (m/s^2) with which a driver whose threat is resolved regains its speed."""
PULL_AWAY_RESPONSE = 2.0
"""Seconds over which it closes the last of the difference to its speed before the onset."""
STANDING_LEAD = 0.5
"""A vehicle ahead slower than this (m/s) stands, for the approach (`APPROACH_DECEL`)."""
APPROACH_DECEL = 1.0
"""Deceleration (m/s^2) at which a driver plans to ease down to a stand behind a vehicle that
stands ahead beyond its safe gap (a gentle brake, below `RELEASE_DECEL`): how fast it may
drive up to it (`ClosedLoopDriver._threat`). With a time gap of 1 s its time-to-collision
stays above `RELEASE_TTC` on the way, so the approach itself is no threat."""
CORRIDOR_LOOKAHEAD = 1.0
"""Seconds of lateral motion (the target's and the others') the path corridor looks ahead:
an intruder about to enter the lane is already ahead on the path."""
SETTLE_OFFSET = 0.3
"""Lateral distance (m) from where the driver steers to (a lane centre after a swerve) that
counts as settled in the lane."""
SETTLE_HEADING = 0.01
"""Heading error (rad) to the path that counts as settled: SUMO sets the lane's heading from
the hand-back on, and the difference is a one-step turn in the recorded heading. Slower than
`SETTLE_HEADING_SPEED` the tolerance grows as 1 / speed: the one-step turn then moves the car
sideways as little (a car standing askew behind a stopped lead can turn no more)."""
SETTLE_HEADING_SPEED = 10.0
SETTLE_HEADING_MAX = 0.04
"""At most this (rad): SUMO's footprint centre is computed from the front bumper with the new
heading, and half a car length x 0.04 rad is a 0.09 m step sideways."""
SETTLE_TIME = 0.3
"""Seconds the threat must stay resolved and the car settled before the hand-back."""
MIN_SWERVE_SPEED = 7.0
"""A driver slower than this (m/s, 25 km/h) when its plan's swerve is due does not change
lanes: at that speed a lane change takes seconds and some 15 m, and a car that brakes to a
stand on the way (in a queue, at a junction) stands across two lanes. Braking stops it within
a few metres; from an intruder it dodges within its own lane instead (`DODGE_OVER`)."""
MIN_DODGE_SPEED = 3.0
"""Slower than this (m/s) it does not dodge either: the car would barely move sideways."""
STOP_DODGE_SPEED = 1.0
"""A dodge that has slowed below this (m/s) stops where it got to (to be settled there)."""
DODGE_LOOK_AHEAD = 4.0
"""Metres ahead a dodge aims at (a lane change: at least 6): a quick move of a metre."""
DODGE_OVER = 0.2
"""A dodge takes the car's side this far (m) over its lane's marking, away from the
intruder: wheels on the line, the car still on its own lane."""
MIN_REACH = 40.0
"""The driver looks at least this far ahead (m), else `REACH_TIME` s at its speed."""
REACH_TIME = 4.0
ADAPT_DECEL = 2.0
"""At most this deceleration (m/s^2) a resolved driver slows with to what SUMO would drive."""
ADAPT_RESPONSE = 0.5
"""Seconds in which it closes the difference to that speed."""
HANDBACK_DECEL = 3.0
"""SUMO takes a car over only if its own model would brake no harder than this (m/s^2) at
once: with SUMO's `decel` (4.5) there, 38 of 287 hand-backs braked at 4.5 m/s^2 from the
first step, from a car that was coasting or pulling away the step before."""
LEADER_LOOKAHEAD = 150.0
"""Metres ahead within which SUMO's leader of a car handed back is asked for (`hand_back`)."""


@dataclass(frozen=True)
class Ahead:
    """The vehicle ahead on the target's path, as its driver sees it.

    Attributes:
        vehicle_id: its SUMO id.
        gap: bumper-to-bumper distance along the path (m; negative if they overlap).
        speed: its speed along the path (m/s).
        accel: its longitudinal acceleration (m/s^2).
    """

    vehicle_id: str
    gap: float
    speed: float
    accel: float


def nearest_ahead(
    frame: Frame,
    row: int,
    path: Path2D,
    s_own: float,
    lateral: tuple[float, float],
    reach: float,
) -> Ahead | None:
    """The nearest vehicle ahead of the one at `row` on `path` within `reach` m, if any.

    Ahead: its footprint centre further along `path` than `s_own` (m), and its footprint
    overlapping the lateral band `lateral` (lo, hi), m from the path, now or in
    `CORRIDOR_LOOKAHEAD` s at its lateral speed.
    """
    x0, y0 = float(frame.x[row]), float(frame.y[row])
    dx, dy = frame.x - x0, frame.y - y0
    near = np.flatnonzero(np.hypot(dx, dy) <= reach + 0.5 * frame.length + 10.0)
    near = near[near != row]
    if near.size == 0:
        return None
    s, d, path_heading = path.project_many(
        np.stack([frame.x[near], frame.y[near]], axis=1), (s_own - 10.0, s_own + reach + 20.0)
    )
    rel = frame.heading[near] - path_heading
    d_later = d + frame.speed[near] * np.sin(rel) * CORRIDOR_LOOKAHEAD
    half = 0.5 * frame.width[near]
    lo, hi = lateral
    overlap = (np.maximum(d, d_later) + half > lo) & (np.minimum(d, d_later) - half < hi)
    gap = s - s_own - 0.5 * (frame.length[near] + frame.length[row])
    mask = overlap & (s > s_own) & (gap <= reach)
    if not mask.any():
        return None
    k = int(np.flatnonzero(mask)[np.argmin(s[mask])])
    i = int(near[k])
    return Ahead(
        vehicle_id=frame.vehicle_id[i],
        gap=float(gap[k]),
        speed=float(frame.speed[i] * math.cos(rel[k])),
        accel=float(frame.accel[i]),
    )


class ClosedLoopDriver(EvasiveDriver):
    """An `EvasiveDriver` whose braking follows the threat and who hands back (module doc).

    Call `observe` with each frame before `step`. The plan's `brake_decel` is the most it
    brakes; `brake_start` is when it starts looking at the vehicle ahead to brake for it.

    Attributes:
        ahead: the vehicle ahead on its path at the last `observe` (None: nothing).
        need: the deceleration (m/s^2) that keeps a safe gap to it (0: none needed).
        resolved: whether the threat was resolved at the last `observe`.
        ready_to_hand_back: the hand-back conditions have held for `SETTLE_TIME`.
        intruder_side: the side an intruder comes from (+1 left, -1 right, 0 none: a
            rear-end), set by the runner.
        width: the car's width (m), set by the runner.
        swerve_offset: the lateral offset (m) from `path` a swerve steers to: a lane over
            (`plan.steer_side`), or a dodge within its own lane (`MIN_SWERVE_SPEED`).
    """

    ahead: Ahead | None
    need: float
    resolved: bool
    ready_to_hand_back: bool
    look_ahead_time: ClassVar[float] = 0.6
    """Shorter than v1's and v2's 0.9 s: the swerve settles in the new lane within the window."""

    def __post_init__(self) -> None:
        super().__post_init__()
        self.ahead = None
        self.need = 0.0
        self.wanted_speed = math.inf
        """The speed (m/s) the vehicle ahead allows (`_threat`; inf: nothing ahead)."""
        self.resolved = False
        self.ready_to_hand_back = False
        self.intruder_side = 0
        self.width = 1.8
        self.swerve_offset = self.plan.steer_side * self.lane_width
        self._calm_for = 0.0
        self._swerve_decided = False
        self._dodging = False
        self.sumo_speed = math.inf
        """What SUMO's own model would drive (m/s), set by the runner once the threat is
        resolved: the resolved driver adapts to it (`ADAPT_DECEL`) to be handed back."""
        self.cruise_speed = self.state.speed
        """Its speed when it took over at the onset: what it pulls away to."""
        self.reaction_start = min(self.plan.brake_start, self.plan.steer_start)
        """Seconds after onset from which it looks (a swerve it drops does not undo that)."""

    def _since_onset(self) -> float:
        return -self.onset_in

    def _goal_offset(self, t: float) -> float:
        return self.swerve_offset if t >= self.plan.steer_start else self.hold_offset

    def observe(self, frame: Frame, row: int, dt: float) -> None:
        """Look at the scene in `frame` (the target at `row`): the threat and the hand-back."""
        t = self._since_onset()
        s = self.state
        if self.stopped or t < self.reaction_start:
            return  # not reacting yet (or after a contact): nothing changes
        s_own, d_own, path_heading = self._project(s.x, s.y)
        if not self._swerve_decided and t >= self.plan.steer_start:
            self._decide_swerve()
        if self._dodging and s.speed < STOP_DODGE_SPEED:
            # Too slow to move over any further: it stays where it is in its lane.
            self._dodging = False
            self.swerve_offset = d_own
        goal = self._goal_offset(t)
        lateral_speed = s.speed * math.sin(s.heading - path_heading)
        d_later = d_own + lateral_speed * CORRIDOR_LOOKAHEAD
        d_later = clip(d_later, min(d_own, goal), max(d_own, goal))
        half = 0.5 * float(frame.width[row])
        band = (min(d_own, d_later) - half, max(d_own, d_later) + half)
        reach = max(MIN_REACH, REACH_TIME * s.speed)
        self.ahead = nearest_ahead(frame, row, self.path, s_own, band, reach)
        self.need, self.resolved = self._threat(self.ahead)
        heading_tolerance = min(
            SETTLE_HEADING * max(SETTLE_HEADING_SPEED / max(s.speed, 0.1), 1.0),
            SETTLE_HEADING_MAX,
        )
        # The lane's heading as SUMO gives it to a car on it: from its rear to its front
        # bumper (a polyline's segments alone would jump at every vertex).
        half_length = 0.5 * self.wheelbase / 0.6  # the runner's wheelbase is 0.6 x the length
        bx, by = self.path.point_at(s_own - half_length, d_own)
        fx, fy = self.path.point_at(s_own + half_length, d_own)
        lane_heading = math.atan2(fy - by, fx - bx)
        settled = (
            abs(d_own - goal) < SETTLE_OFFSET
            and abs(math.remainder(s.heading - lane_heading, 2 * math.pi)) < heading_tolerance
        )
        acted = t >= max(
            x for x in (self.plan.brake_start, self.plan.steer_start, 0.0) if math.isfinite(x)
        )
        calm = self.resolved and settled and acted and s.accel > -BRAKE_FLOOR
        self._calm_for = self._calm_for + dt if calm else 0.0
        self.ready_to_hand_back = self._calm_for >= SETTLE_TIME - 1e-9

    def _look_ahead(self, speed: float) -> float:
        if self._dodging:
            return max(DODGE_LOOK_AHEAD, self.look_ahead_time * speed)
        return super()._look_ahead(speed)

    def _decide_swerve(self) -> None:
        """Decide the planned swerve, now due (a lane change, a dodge or none).

        A lane change with speed enough to get across; slower, a dodge within its lane away
        from an intruder if the swerve is its first action (one that braked first is slow
        by now, and about to stand); else none: it brakes from then on (a steering-only plan
        too, which had no braking planned).
        """
        self._swerve_decided = True
        v = self.state.speed
        if v >= MIN_SWERVE_SPEED:
            return
        steering_first = self.plan.steer_start <= self.plan.brake_start
        if steering_first and self.intruder_side != 0 and v >= MIN_DODGE_SPEED:
            # Its side on the marking plus `DODGE_OVER`, at least the place it holds.
            edge = 0.5 * (self.lane_width - self.width) + DODGE_OVER
            self.swerve_offset = -self.intruder_side * max(edge, abs(self.hold_offset))
            self._dodging = True
            return
        self.plan.brake_start = min(self.plan.brake_start, self.plan.steer_start)
        self.plan.steer_start = math.inf

    def _threat(self, ahead: Ahead | None) -> tuple[float, bool]:
        """(deceleration wanted for a safe gap, whether the threat is resolved)."""
        self.wanted_speed = math.inf
        if ahead is None:
            return 0.0, True
        v = self.state.speed
        closing = v - ahead.speed
        lead_decel = -ahead.accel if -ahead.accel >= LEAD_BRAKING else 0.0
        room = ahead.gap - STANDSTILL_GAP
        avoid = required_deceleration(v, ahead.speed, lead_decel, room)
        # Towards the lead's speed, slower while the gap is short of the safe one, over
        # OPEN_GAP_TIME (an adaptive-cruise law; the kinematic `avoid` covers emergencies);
        # behind a lead that (nearly) stands, with room beyond the safe gap, up to as fast
        # as still lets it ease down at `APPROACH_DECEL` to a stand behind it (a car seen
        # standing far ahead is driven up to, not crept towards at walking pace).
        safe_room = room - self.profile.time_gap * v
        wanted_speed = ahead.speed + clip(safe_room / OPEN_GAP_TIME, -MAX_OPENING_SPEED, 0.0)
        if safe_room > 0.0 and ahead.speed < STANDING_LEAD:
            if lead_decel > 0.0:
                approach = 2.0 * APPROACH_DECEL * (safe_room + ahead.speed**2 / (2.0 * lead_decel))
            else:
                approach = ahead.speed**2 + 2.0 * APPROACH_DECEL * safe_room
            wanted_speed = max(wanted_speed, math.sqrt(approach))
        self.wanted_speed = wanted_speed
        keep = max((v - wanted_speed) / OPEN_GAP_RESPONSE, 0.0)
        ttc = max(ahead.gap, 0.0) / closing if closing > 0.0 else math.inf
        headway = ahead.gap / v if v > 0.1 else math.inf
        resolved = ttc > RELEASE_TTC and avoid < RELEASE_DECEL and headway >= MIN_HEADWAY
        return max(avoid, keep), resolved

    def _acts(self, braking: bool, steering: bool) -> bool:
        return steering or (braking and self.need > 0.0 and not self.resolved)

    def _brake(self, braking: bool) -> tuple[float, float, float]:
        """What the threat needs (`observe`), at most the plan's deceleration within friction.

        Once it is resolved the brake is off; a driver slower than it drove before the onset
        pulls away again (`PULL_AWAY_ACCEL`), up to that speed, unless the vehicle ahead is
        slower still and moving: a car stopped behind a queue that moves on drives on, and
        finishes its swerve; one stopped well behind a car that stands drives up to it, no
        faster than `wanted_speed`.
        """
        # Once it has reacted, off the throttle while the threat lasts (`COAST_DECEL`).
        coasting = not self.resolved and self._since_onset() >= self.reaction_start
        coast = COAST_DECEL if coasting and self.state.speed > 0.0 else 0.0
        if braking and not self.resolved:
            return (
                -max(min(self.need, self.plan.brake_decel, self.limits.mu * G), coast),
                (self.profile.brake_jerk),
                RELEASE_JERK,
            )
        want = -coast
        v = self.state.speed
        goal = min(self.cruise_speed, self.wanted_speed, self.sumo_speed)
        if self.resolved and v > self.sumo_speed:
            # Slower for what SUMO's driving wants (a lower speed limit, a lane change its
            # route needs): gently, as normal driving does, not at SUMO's `decel` after it.
            want = -min(ADAPT_DECEL, (v - self.sumo_speed) / ADAPT_RESPONSE)
            return want, self.profile.brake_jerk, RELEASE_JERK
        # A moving vehicle ahead slower than itself it keeps behind at the gap it has.
        ahead_slower = self.ahead is not None and STANDING_LEAD <= self.ahead.speed <= v
        if self.resolved and self.need < BRAKE_FLOOR and v < goal and not ahead_slower:
            want = min(PULL_AWAY_ACCEL, (goal - v) / PULL_AWAY_RESPONSE)
        return want, self.profile.brake_jerk, RELEASE_JERK


def hand_back(
    api: Any, vehicle_id: str, lane_id: str, route: list[str], speed: float, sumo_speed: float
) -> bool:
    """Give a target back to SUMO's car-following and lane changing, if SUMO can take it.

    SUMO goes on from where `moveToXY` put it, at the `speed` (m/s) `move_to` set: nothing
    jumps. The route it had at the onset is put back from the edge it is on
    (`restore_route`); on a junction's internal lane SUMO has kept it. Not yet (False) off
    the road, on an edge off that route or an internal lane that does not lead along it (SUMO
    would drive it to the end of the one edge `moveToXY` mapped it to), nor
    while SUMO's own model would brake harder than `HANDBACK_DECEL` at once (its gaps, to the
    leader and sideways in the sublane model, are not the driver's: it would make up the
    difference with a hard brake), its leader's gap as it is now included. `sumo_speed` is
    SUMO's speed without TraCI (m/s) as the runner read it this step
    (`ClosedLoopDriver.sumo_speed`).
    """
    edge = lane_id.rsplit("_", 1)[0] if lane_id else ""
    if not edge:
        return False  # off the road
    if edge.startswith(":"):
        # On a junction SUMO keeps the route it has: fine if the lane leads on along it.
        ahead = list(api.vehicle.getRoute(vehicle_id))[api.vehicle.getRouteIndex(vehicle_id) :]
        leads_to = {link[0].rsplit("_", 1)[0] for link in api.lane.getLinks(lane_id)}
        if not leads_to & set(ahead) & set(route):
            return False
    elif edge not in route:
        return False
    # What SUMO's own model would drive next: its speed without TraCI (its leaders, sublane
    # neighbours, lane changes) is the last step's, from before `moveToXY` put the car where
    # it is, so the car-following speed to its leader is asked for as things stand now; a
    # hand-back that passed the first alone was an emergency brake of up to 9.4 m/s^2 in 23
    # of 307 hand-backs.
    slowest = speed - HANDBACK_DECEL * STEP_LENGTH - 1e-6
    if sumo_speed < slowest:
        return False
    leader = api.vehicle.getLeader(vehicle_id, LEADER_LOOKAHEAD)
    if leader and leader[0]:
        lid, gap = leader
        follow = api.vehicle.getFollowSpeed(
            vehicle_id, speed, gap, api.vehicle.getSpeed(lid), api.vehicle.getDecel(lid), lid
        )
        if follow < slowest:
            return False
    if not edge.startswith(":"):
        restore_route(api, vehicle_id, route)
    api.vehicle.setSpeed(vehicle_id, -1)
    # Under `moveToXY` SUMO's speed is the distance moved along the lane it mapped the car
    # to (1 % off on the ring's bend): SUMO goes on from the model's (`EndingHazard` too).
    api.vehicle.setPreviousSpeed(vehicle_id, speed)
    return True
