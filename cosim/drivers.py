"""Synthetic drivers: who reacts how to a hazard, and the vehicle model that executes it.

When a hazard starts, the target's driver reacts after its reaction time with one of the
paper's four manoeuvres (Table II). The manoeuvre is executed by a continuous kinematic bicycle
model whose state is pushed to SUMO every step (`moveToXY`), so braking and steering are smooth
and bounded: friction-limited acceleration, lateral acceleration and steering rate. Whether the
target collides follows from this physics and the hazard's, never from a coin toss.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import ClassVar

import numpy as np

from cosim.roads import Path2D, clip

G = 9.81
"""Gravity (m/s^2)."""
SWERVE_ROOM = 3.0
"""Seconds of the current speed a lane must go on for to swerve into it (`swerve_needs_road`):
a swerve and settling in the new lane take about that long."""

MANEUVERS = ("braking_only", "steering_only", "braking_then_steering", "steering_then_braking")
"""The paper's manoeuvre types (Table II), in the order of `DriverProfile.maneuver_mix`."""


@dataclass(frozen=True)
class DriverProfile:
    """How one kind of driver reacts to a hazard.

    Attributes:
        name: profile name, recorded with each event.
        reaction_median: median reaction time (s); reaction times are log-normal.
        reaction_log_sd: standard deviation of log reaction time.
        brake_decel: mean peak braking deceleration the driver asks for (m/s^2).
        brake_sd: its standard deviation per event (m/s^2).
        brake_jerk: how fast braking builds up (m/s^3).
        lat_accel: lateral acceleration the driver accepts when swerving (m/s^2).
        steer_rate: maximum steering-angle rate (rad/s).
        switch_delay: seconds between the first and the second action of a combined manoeuvre.
        maneuver_mix: probabilities of `MANEUVERS`, summing to 1.
        grip_to_steer: while steering, ease off the brake so that the swerve keeps the
            lateral acceleration it wants (the friction circle shared in favour of the swerve,
            as a driver who decides to steer round does); False: braking keeps whatever
            friction it uses and steering gets the rest.
        follow_curve: `lat_accel` is what the driver accepts on top of what the road's bend
            needs (up to the friction limit); False: it caps the whole lateral acceleration,
            so at speed on a bend tighter than v^2 / lat_accel the car runs wide, off the
            road if the bend is long enough.
        swerve_needs_road: swerves only into a lane that goes on for `SWERVE_ROOM` s at the
            current speed, not into an acceleration lane about to end; False: into any lane
            beside it.
        closed_loop: after its reaction the driver keeps looking: it brakes as the vehicle
            ahead on its path needs, releases the brake once the threat is resolved and hands
            back to SUMO (`cosim.closed_loop.ClosedLoopDriver`); False: it executes its plan
            open loop to the end of the window.
        time_gap: with `closed_loop`, the time gap (s) at its own speed it keeps to the
            vehicle ahead, on top of a standstill gap.
        swerve_room: with `swerve_needs_road`, seconds of its speed the lane it swerves into
            must go on for.
        reaction_from_stimulus: its reaction time runs from the hazard's first visible action
            (the leader's brake lights coming on, the intruder starting to move over), as
            the brake-reaction studies measure it (docs/realism.md), not from the onset, the
            later moment that action crosses its threshold; False: from the onset.
    """

    name: str
    reaction_median: float
    reaction_log_sd: float
    brake_decel: float
    brake_sd: float
    brake_jerk: float
    lat_accel: float
    steer_rate: float
    switch_delay: float
    maneuver_mix: tuple[float, float, float, float]
    grip_to_steer: bool = False
    follow_curve: bool = False
    swerve_needs_road: bool = False
    closed_loop: bool = False
    time_gap: float = 1.0
    swerve_room: float = SWERVE_ROOM
    reaction_from_stimulus: bool = False

    def __post_init__(self) -> None:
        if abs(sum(self.maneuver_mix) - 1.0) > 1e-9 or min(self.maneuver_mix) < 0:
            raise ValueError(f"profile {self.name}: maneuver_mix must be probabilities")
        if self.time_gap < 0:
            raise ValueError(f"profile {self.name}: time_gap must not be negative")


PROFILES_FILE = Path(__file__).with_name("driver_profiles.csv")
"""The v1 and v2 profiles, one row each (package data): its population, `DriverProfile`'s
fields from `name` to `switch_delay`, then its `maneuver_mix`, a column for each of `MANEUVERS`.
A data file, not code: the two tables' rows have the same shape and are numbers only."""


def _profiles_from_file(population: str) -> tuple[DriverProfile, ...]:
    """The profiles of `population` in `PROFILES_FILE`, in the file's order."""
    with PROFILES_FILE.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["population"] == population]
    out = []
    for r in rows:
        x = {k: float(v) for k, v in r.items() if k not in ("population", "name")}
        mix = (x[MANEUVERS[0]], x[MANEUVERS[1]], x[MANEUVERS[2]], x[MANEUVERS[3]])
        profile = DriverProfile(
            r["name"], reaction_median=x["reaction_median"],
            reaction_log_sd=x["reaction_log_sd"], brake_decel=x["brake_decel"],
            brake_sd=x["brake_sd"], brake_jerk=x["brake_jerk"], lat_accel=x["lat_accel"],
            steer_rate=x["steer_rate"], switch_delay=x["switch_delay"], maneuver_mix=mix,
        )  # fmt: skip
        out.append(profile)
    return tuple(out)


# Manoeuvre mixes are (braking only, steering only, braking then steering, steering then
# braking); the v1 population averages near the paper's Table II (5 / 34 / 41 / 20 %).
PROFILES_V1: tuple[DriverProfile, ...] = _profiles_from_file("v1")
"""The first synthetic driver population (`--drivers v1`), which made the shipped 5,000-event
dataset and checkpoints: its realised mix is far from the paper's (docs/events.md, The mix)."""


PROFILES_V2: tuple[DriverProfile, ...] = tuple(
    replace(p, grip_to_steer=True, follow_curve=True, swerve_needs_road=True)
    for p in _profiles_from_file("v2")
)
"""The tuned population (`--drivers v2`, the default before v3). Against v1 (docs/events.md,
Drivers): reaction medians 0.55 to 1.3 s (v1: up to 2.6 s; no driver slower than a primed volunteer
reacting to an unexpected event); emergency swerves at 3.5 to 7 m/s^2 of lateral acceleration
(v1: 2 to 6), quicker steering and a shorter switch between the two actions; braking only
planned in 2 to 5 % of events (slow targets end up braking only anyway); and
`grip_to_steer`: a driver who steers while braking eases off the brake; and `follow_curve`: the
accepted lateral acceleration is the swerve's, on top of the bend's; and `swerve_needs_road`: no
swerve into a lane that ends just ahead (v1's targets left the road while driving in 22 of
the shipped 5,000 events and 13 of 400 on rural_merge, mostly swerving without braking;
`python -m tools.offroad`, docs/events.md)."""

V3_TIME_GAPS = {
    # The time gap each v3 profile keeps (s): around SUMO's car-following tau of 1 s, shorter
    # for the aggressive and the swerver, longer for the cautious, elderly, weak and novice.
    "attentive": 1.0, "average": 1.0, "cautious": 1.4, "swerver": 0.8, "late": 1.0,
    "distracted": 1.0, "weak_braker": 1.3, "professional": 0.9, "elderly": 1.5,
    "aggressive": 0.6, "novice": 1.2, "tired": 1.1,
}  # fmt: skip

V3_MIX_WEIGHTS = (1.0, 0.85, 1.2, 1.3)
"""How v3 reweights each v2 profile's manoeuvre mix (then renormalised): a closed-loop
driver brakes only as hard as the vehicle ahead needs, so a planned brake after a swerve (or
before it) registers as braking less often than v2's full brake did, and a steering-then-
braking plan often records as steering only; more braking-then-steering plans keep the
recorded mix near the paper's Table II (docs/realism.md). Steering only was 0.6 and steering
then braking 1.6 while slow swerves were dropped (braking only instead)."""


def _v3_mix(mix: tuple[float, float, float, float]) -> tuple[float, float, float, float]:
    w = [m * k for m, k in zip(mix, V3_MIX_WEIGHTS, strict=True)]
    total = sum(w)
    return (w[0] / total, w[1] / total, w[2] / total, w[3] / total)


V3_REACTION_FACTOR = 1.2
"""v3's reaction-time medians are v2's x this (0.66 to 1.56 s): within the 0.7 s (expected) to
1.5 s (surprise) of the brake reaction studies (docs/realism.md); v2's were tuned with drivers
who never let go of the brake, whose stops also made the later collisions."""

V3_SWERVE_ROOM = 6.0
"""Seconds of road a v3 driver needs in the lane it swerves into (v2: `SWERVE_ROOM`): it
drives on in that lane until it hands back, up to the window's end, and a v2 margin let
targets swerve into an acceleration lane that ended before then."""

PROFILES_V3: tuple[DriverProfile, ...] = tuple(
    replace(
        p,
        closed_loop=True,
        time_gap=V3_TIME_GAPS[p.name],
        maneuver_mix=_v3_mix(p.maneuver_mix),
        reaction_median=round(p.reaction_median * V3_REACTION_FACTOR, 3),
        swerve_room=V3_SWERVE_ROOM,
        reaction_from_stimulus=True,
    )
    for p in PROFILES_V2
)
"""The closed-loop population (`--drivers v3`, the default): v2's profiles (reaction times,
braking limits, swerves; the manoeuvre mix reweighted by `V3_MIX_WEIGHTS`) with
`closed_loop`: braking follows the threat, the brake comes off once it is resolved and the
driver hands back to SUMO; and its hazards end (`HAZARDS_END`). docs/realism.md compares it
with v2."""

POPULATIONS: dict[str, tuple[DriverProfile, ...]] = {
    "v1": PROFILES_V1,
    "v2": PROFILES_V2,
    "v3": PROFILES_V3,
}
"""The driver populations by the name `--drivers` takes."""
DEFAULT_DRIVERS = "v3"
"""The population of a run unless told otherwise."""
HAZARDS_END = frozenset({"v3"})
"""Populations whose runs bound the hazard vehicle's abnormal action (`cosim.hazards`,
`HazardParams.ends`): an emergency brake to a lower speed, a lane change that completes,
then it drives on with SUMO; v1 and v2 keep the hazards they were made with."""


def population_names() -> str:
    """The populations as a sentence lists them: `v1, v2 or v3`."""
    names = list(POPULATIONS)
    return ", ".join(names[:-1]) + f" or {names[-1]}" if len(names) > 1 else names[0]


def population(name: str) -> tuple[DriverProfile, ...]:
    """The profiles of the driver population `name` (`POPULATIONS`).

    Raises:
        ValueError: no population has that name.
    """
    if name not in POPULATIONS:
        raise ValueError(f"unknown driver population {name!r}: use {population_names()}")
    return POPULATIONS[name]


@dataclass(frozen=True)
class VehicleLimits:
    """Physical bounds of the bicycle model (SI)."""

    mu: float = 0.9  # tyre-road friction coefficient
    max_accel: float = 2.5  # m/s^2, engine limit
    max_steer: float = 0.5  # rad


@dataclass
class ReactionPlan:
    """One driver's response to one hazard, drawn when the hazard starts.

    Attributes:
        maneuver: one of `MANEUVERS` (what the driver intends; the label comes from motion).
        reaction_time: seconds from onset to the first action.
        brake_decel: braking deceleration asked for (m/s^2).
        brake_start, steer_start: seconds after onset each action starts (inf = never).
        steer_side: +1 swerve left, -1 right, 0 none.
    """

    maneuver: str
    reaction_time: float
    brake_decel: float
    brake_start: float
    steer_start: float
    steer_side: int


def draw_plan(
    profile: DriverProfile, rng: np.random.Generator, steer_side: int, stimulus_lead: float = 0.0
) -> ReactionPlan:
    """Draw a reaction to a hazard at its onset; `steer_side` is where there is room (0: none).

    `stimulus_lead` (s) is how long before the onset the hazard's action became visible; a
    profile with `reaction_from_stimulus` counts its reaction time from then, so its plan's
    times (from the onset) are that much earlier, but no earlier than the onset itself (the
    driver takes the car over there; before, SUMO's model drives it and sees the hazard too).
    """
    mix = np.asarray(profile.maneuver_mix)
    if steer_side == 0:  # no room to swerve: the driver can only brake
        mix = np.array([1.0, 0.0, 0.0, 0.0])
    maneuver = MANEUVERS[int(rng.choice(4, p=mix / mix.sum()))]
    reaction = float(profile.reaction_median * math.exp(rng.normal(0.0, profile.reaction_log_sd)))
    decel = float(np.clip(rng.normal(profile.brake_decel, profile.brake_sd), 1.5, 10.0))
    second = reaction + profile.switch_delay * float(rng.uniform(0.6, 1.4))
    if profile.reaction_from_stimulus:
        reaction, second = max(reaction - stimulus_lead, 0.0), max(second - stimulus_lead, 0.0)
    brake_start, steer_start = {
        "braking_only": (reaction, math.inf),
        "steering_only": (math.inf, reaction),
        "braking_then_steering": (reaction, second),
        "steering_then_braking": (second, reaction),
    }[maneuver]
    return ReactionPlan(maneuver, reaction, decel, brake_start, steer_start, steer_side)


@dataclass
class BicycleState:
    """Kinematic bicycle state: centre (m), heading (rad), speed (m/s), steering (rad)."""

    x: float
    y: float
    heading: float
    speed: float
    steer: float = 0.0
    accel: float = 0.0
    yaw_rate: float = 0.0


@dataclass
class EvasiveDriver:
    """Executes a `ReactionPlan` with a kinematic bicycle model, one 0.05 s step at a time.

    Until an action starts the vehicle keeps its speed and its lateral place on `path` (its
    lane at the hazard onset); braking ramps up with the profile's jerk to the planned
    deceleration, capped by friction; steering tracks `path` shifted by one lane width to
    `steer_side` with pure pursuit, its curvature capped by the accepted lateral acceleration
    (on top of the bend's with `follow_curve`) and the remaining friction, the steering angle
    by its rate limit. After a contact (`stopped`) it brakes at the friction limit with the
    wheel straightened until it stands.

    Attributes:
        first_action: seconds after onset at which the driver first braked or steered (None
            until then, and forever if a contact came first).
        assist_decel: the braking (m/s^2, >= 0) an assist (`cosim.assist`) commands on top of
            the driver: the car brakes with the harder of the two, within friction.
    """

    profile: DriverProfile
    plan: ReactionPlan
    state: BicycleState
    path: Path2D
    lane_width: float
    wheelbase: float
    onset_in: float  # seconds from now to the hazard onset (negative once past)
    limits: VehicleLimits = field(default_factory=VehicleLimits)
    stopped: bool = False
    first_action: float | None = None
    assist_decel: float = 0.0
    look_ahead_time: ClassVar[float] = 0.9
    """Seconds of its speed ahead (at least 6 m) at which pure pursuit aims."""

    def __post_init__(self) -> None:
        self._projected: tuple[float, float, tuple[float, float, float]] | None = None
        # Where in its lane it was when the driver took over: kept until it steers.
        self.hold_offset = self._project(self.state.x, self.state.y)[1]

    def _project(self, x: float, y: float) -> tuple[float, float, float]:
        """`path.project(x, y)`: (s, d, heading) in m, m, rad, remembered for the last point.

        The closed-loop driver projects its position to look (`observe`) and again to steer
        (`step`), and on a route's long path a projection is the costliest thing it does.
        """
        last = self._projected
        if last is not None and last[0] == x and last[1] == y:
            return last[2]
        sdh = self.path.project(x, y)
        self._projected = (x, y, sdh)
        return sdh

    def _goal_offset(self, t: float) -> float:
        """The lateral offset (m) from `path` it steers to at `t` s after the onset."""
        steering = t >= self.plan.steer_start
        return self.plan.steer_side * self.lane_width if steering else self.hold_offset

    def _look_ahead(self, speed: float) -> float:
        """How far ahead (m) pure pursuit aims at `speed` (m/s)."""
        return max(6.0, self.look_ahead_time * speed)

    def _acts(self, braking: bool, steering: bool) -> bool:
        """Whether the driver acts at this step (its first action dates the reaction)."""
        return braking or steering

    def _brake(self, braking: bool) -> tuple[float, float, float]:
        """(acceleration wanted, jerk braking builds up with, jerk it comes off with), SI.

        The plan's deceleration from its start on, built up with the profile's jerk.
        """
        jerk = self.profile.brake_jerk
        return (-self.plan.brake_decel if braking else 0.0), jerk, jerk

    def step(self, dt: float) -> BicycleState:
        """Advance the model by `dt` seconds and return its new state."""
        s = self.state
        t = -self.onset_in  # seconds since onset
        self.onset_in -= dt
        friction = self.limits.mu * G
        braking = t >= self.plan.brake_start
        steering = t >= self.plan.steer_start
        if not self.stopped and self.first_action is None and self._acts(braking, steering):
            self.first_action = round(t, 10)
        v = max(s.speed, 0.1)
        kappa = kappa_road = 0.0
        if not self.stopped:
            # Lateral: pure pursuit on the lane path, at the held offset, then shifted.
            offset = self._goal_offset(t)
            s_now, _, _ = self._project(s.x, s.y)
            look = self._look_ahead(s.speed)
            gx, gy = self.path.point_at(s_now + look, offset)
            alpha = math.atan2(gy - s.y, gx - s.x) - s.heading
            alpha = math.atan2(math.sin(alpha), math.cos(alpha))
            kappa = 2.0 * math.sin(alpha) / look
            if self.profile.follow_curve:  # the mean curvature of the road over the look-ahead
                turn = self.path.heading_at(s_now + look) - self.path.heading_at(s_now)
                kappa_road = math.remainder(turn, 2 * math.pi) / look
        if self.stopped:
            want, jerk, release = -friction, 200.0, 200.0
        else:
            want, jerk, release = self._brake(braking)
            if steering and self.profile.grip_to_steer:
                # The swerve's lateral acceleration first; the brake gets what friction is left.
                lat_want = min(abs(kappa) * v**2, abs(kappa_road) * v**2 + self.profile.lat_accel)
                want = max(want, -math.sqrt(max(friction**2 - lat_want**2, 0.0)))
        accel = clip(want, s.accel - jerk * dt, s.accel + release * dt)
        # The assist's brake has its own ramp (`cosim.assist`): not the driver's jerk.
        if self.assist_decel > 0.0:
            accel = min(accel, -self.assist_decel)
        accel = max(accel, -friction)
        if self.stopped:
            steer_want = 0.0
        else:
            grip = math.sqrt(max(friction**2 - accel**2, 0.0))
            if self.profile.follow_curve:
                swerve = self.profile.lat_accel / v**2
                kappa = clip(kappa, kappa_road - swerve, kappa_road + swerve)
                kappa = clip(kappa, -grip / v**2, grip / v**2)
            else:
                lat_cap = min(self.profile.lat_accel, grip)
                kappa = clip(kappa, -lat_cap / v**2, lat_cap / v**2)
            steer_want = clip(math.atan(kappa * self.wheelbase), -0.5, 0.5)
        step_d = self.profile.steer_rate * dt
        s.steer = clip(steer_want, s.steer - step_d, s.steer + step_d)
        # Integrate (speed never negative: a braking car stops, it does not reverse).
        new_speed = max(0.0, s.speed + accel * dt)
        s.accel = (new_speed - s.speed) / dt
        mean_v = 0.5 * (s.speed + new_speed)
        s.yaw_rate = mean_v * math.tan(s.steer) / self.wheelbase
        mid = s.heading + 0.5 * s.yaw_rate * dt
        s.x += mean_v * math.cos(mid) * dt
        s.y += mean_v * math.sin(mid) * dt
        s.heading = math.atan2(
            math.sin(s.heading + s.yaw_rate * dt), math.cos(s.heading + s.yaw_rate * dt)
        )
        s.speed = new_speed
        return s
