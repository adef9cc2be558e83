"""What `tools.realism` measures of each event's target, from a run's recorded tables."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from cosim.events import HOLD_FRAMES, STEER_START_SPEED, first_sustained
from cosim.nets import bundled
from cosim.roads import Path2D, RoadMap, route_edges
from predictor.contract.window import STEP_LENGTH, WINDOW_BEFORE

DT = STEP_LENGTH
LAST = 199
"""The window's last frame (+4.95 s): what the report calls +5 s."""
BRAKE_ON = 1.0
"""A deceleration (m/s^2) above this is braking (brake reaction and braking duration)."""
STANDING = 0.5
"""Below this speed (m/s) a vehicle stands."""
NEARLY_STANDING = 2.0
"""A vehicle ahead below this speed (m/s) nearly stands."""
START_UP = 2.0
"""Seconds before +5 s in which the vehicle ahead counts as standing if it stood (or nearly):
a queue that has just set off. Drivers in a queue start some 2 s after the one ahead
(`REFERENCES["start_up"]`), and the car behind waits for its gap to open."""
FAST_AHEAD = 10.0
"""The issue's first target looks at events whose vehicle ahead at +5 s drives this fast."""
STOP_LINE = 15.0
"""A target standing within this distance (m) of its lane's end waits at a junction (a red
light, a right of way): the tracks hold no signal states, so this is how the report tells."""
AHEAD_RANGE = 100.0
"""The vehicle ahead of the target at +5 s is looked for this far (m) along its path."""
STIMULUS_DECEL = 0.5
"""A rear-end leader decelerating harder than this (m/s^2) shows its brake lights: the
stimulus of a rear-end, some 0.2 s before its deceleration crosses the onset's threshold."""


@dataclass
class EventMeasures:
    """What one event's target did after the onset (SI units; None where undefined)."""

    event_id: int
    net: str
    conflict_type: str
    collision: bool
    maneuver: str
    onset_speed: float
    speed_5s: float
    speed_drop: float
    peak_decel: float
    brake_duration: float
    brake_reaction: float | None
    """Seconds from the stimulus (`stimulus_lead` before the onset) to the target's braking,
    as the brake-reaction studies time it."""
    stimulus_lead: float
    """Seconds before the onset at which the hazard's action became visible: the leader's
    braking above `STIMULUS_DECEL`, or the intruder moving sideways towards the target's lane
    faster than `cosim.events.STEER_START_SPEED`, without a pause up to the onset."""
    braking_at_onset: bool
    reaction_time: float | None
    peak_lat_accel: float
    lateral_displacement: float
    min_ttc: float | None
    recovered_time: float | None
    ahead_speed_5s: float | None
    ahead_gap_5s: float | None
    ahead_slowest_recent: float | None
    """The lowest speed (m/s) of the vehicle ahead at +5 s over the last `START_UP` s."""
    lane_left_5s: float | None
    """Metres to the end of its lane at +5 s (a stop line, a junction); None on a junction."""
    on_junction_5s: bool
    """On a junction's internal lane at +5 s."""


def _path(road: RoadMap, lane: str, route: list[str]) -> Path2D | None:
    if lane not in road.lanes:
        return None
    return road.path_ahead(lane, route)


def measure_run(folder: Path, roads: dict[str, RoadMap]) -> list[EventMeasures]:
    """The measures of every event of one run folder (a `cosim run --hazards` or a shard)."""
    events = pq.read_table(folder / "events.parquet").to_pylist()
    cols = ["event_id", "frame", "role", "vehicle_id", "x", "y", "heading", "speed", "accel"]
    cols += ["yaw_rate", "length", "width", "lane_id"]
    tracks = pq.read_table(folder / "tracks.parquet", columns=cols)
    recent = LAST - round(START_UP / DT)
    # The target's and the hazard's whole tracks (the hazard's for the stimulus), the others'
    # last `START_UP` s (the vehicle ahead at +5 s).
    own = pc.is_in(tracks["role"], pa.array(["target", "hazard"]))
    keep = pc.or_(own, pc.greater_equal(tracks["frame"], recent))
    tracks = tracks.filter(keep).sort_by([("event_id", "ascending"), ("frame", "ascending")])
    data = {c: tracks[c].to_numpy(zero_copy_only=False) for c in cols}
    starts = np.searchsorted(data["event_id"], [e["event_id"] for e in events], side="left")
    ends = np.searchsorted(data["event_id"], [e["event_id"] for e in events], side="right")
    out = []
    for ev, a, b in zip(events, starts, ends, strict=True):
        road = roads.setdefault(ev["net"], RoadMap(bundled(ev["net"]).net_file))
        rows = {c: v[a:b] for c, v in data.items()}
        m = _measure_event(ev, rows, road)
        if m is not None:
            out.append(m)
    return out


def _measure_event(
    ev: dict[str, object], rows: dict[str, np.ndarray], road: RoadMap
) -> EventMeasures | None:
    target = rows["role"] == "target"
    frame = rows["frame"][target]
    if frame.size != 200 or not np.array_equal(frame, np.arange(200)):
        return None  # the target left the network in its window
    t = {c: v[target] for c, v in rows.items()}
    collision_time = ev["collision_time"]
    end = 200 if collision_time is None else WINDOW_BEFORE + round(float(str(collision_time)) / DT)
    after = slice(WINDOW_BEFORE, max(end, WINDOW_BEFORE + 1))
    accel, speed = t["accel"], t["speed"]
    braking = accel[after] <= -BRAKE_ON
    # Braking already at the onset (SUMO's own, before the driver took over) dates no reaction.
    at_onset = bool(braking[0])
    on = None if at_onset else first_sustained(braking, HOLD_FRAMES)
    lanes = [str(x) if x is not None else "" for x in t["lane_id"]]
    route = route_edges(lanes[WINDOW_BEFORE:])
    path = _path(road, lanes[WINDOW_BEFORE], route)
    lead = _stimulus_lead(ev, rows, path)
    lateral = 0.0
    if path is not None:
        _, d, _ = path.project_many(np.stack([t["x"][after], t["y"][after]], axis=1))
        lateral = float(np.max(np.abs(d - d[0])))
    ahead_speed, ahead_gap, ahead_slowest = _ahead_at_end(rows, t, lanes[LAST], route, road)
    return EventMeasures(
        event_id=int(str(ev["event_id"])),
        net=str(ev["net"]),
        conflict_type=str(ev["conflict_type"]),
        collision=bool(ev["collision"]),
        maneuver=str(ev["maneuver"]),
        onset_speed=float(speed[WINDOW_BEFORE]),
        speed_5s=float(speed[LAST]),
        speed_drop=float(speed[WINDOW_BEFORE] - speed[LAST]),
        peak_decel=float(max(-accel[after].min(), 0.0)),
        brake_duration=float(braking.sum() * DT),
        brake_reaction=None if on is None else on * DT + lead,
        stimulus_lead=lead,
        braking_at_onset=at_onset,
        reaction_time=_float_or_none(ev["reaction_time"]),
        peak_lat_accel=float(np.max(np.abs(lat_accel_smoothed(speed, t["yaw_rate"])[after]))),
        lateral_displacement=lateral,
        min_ttc=_float_or_none(ev.get("min_ttc")),
        recovered_time=_float_or_none(ev.get("recovered_time")),
        ahead_speed_5s=ahead_speed,
        ahead_gap_5s=ahead_gap,
        ahead_slowest_recent=ahead_slowest,
        lane_left_5s=_lane_left(road, lanes[LAST], float(t["x"][LAST]), float(t["y"][LAST])),
        on_junction_5s=lanes[LAST].startswith(":"),
    )


def _stimulus_lead(
    ev: dict[str, object], rows: dict[str, np.ndarray], path: Path2D | None
) -> float:
    """Seconds before the onset from which the hazard's action runs on up to it (the stimulus).

    Read from the hazard's track over the window's first half, as a naturalistic study dates
    a stimulus from the video and the kinematics: a rear-end's leader decelerating harder
    than `STIMULUS_DECEL`, an intruder's lateral speed on the target's path (`path`, its lane
    at the onset) above `STEER_START_SPEED`.
    """
    hazard = rows["role"] == "hazard"
    frame = rows["frame"][hazard]
    before = np.flatnonzero(frame <= WINDOW_BEFORE)
    if before.size < 2:
        return 0.0
    order = before[np.argsort(frame[before])]
    if frame[order[-1]] != WINDOW_BEFORE:
        return 0.0
    if ev["conflict_type"] == "rear_end":
        active = rows["accel"][hazard][order] <= -STIMULUS_DECEL
    elif path is None:
        return 0.0
    else:
        xy = np.stack([rows["x"][hazard][order], rows["y"][hazard][order]], axis=1)
        _, d, _ = path.project_many(xy)
        toward = -np.sign(d) * np.diff(d, prepend=d[0]) / DT  # m/s towards the path
        active = toward > STEER_START_SPEED
    n = 0
    while n < active.size and active[active.size - 1 - n]:
        n += 1
    return n * DT


def _lane_left(road: RoadMap, lane: str, x: float, y: float) -> float | None:
    info = road.lanes.get(lane)
    if info is None or info.internal:
        return None
    s, _, _ = Path2D(info.shape).project(x, y)
    return max(info.length - s, 0.0)


def _ahead_at_end(
    rows: dict[str, np.ndarray],
    t: dict[str, np.ndarray],
    lane: str,
    route: list[str],
    road: RoadMap,
) -> tuple[float | None, float | None, float | None]:
    """The vehicle ahead of the target on its path at the last frame: (speed, gap, slowest).

    `slowest`: its lowest speed (m/s) over the last `START_UP` s.
    """
    path = _path(road, lane, route)
    if path is None:
        return None, None, None
    last = (rows["frame"] == LAST) & (rows["role"] != "target")
    if not last.any():
        return None, None, None
    xy = np.stack([rows["x"][last], rows["y"][last]], axis=1)
    s, d, heading = path.project_many(xy)
    s0, d0, _ = path.project(float(t["x"][LAST]), float(t["y"][LAST]))
    gap = s - s0 - 0.5 * (rows["length"][last] + t["length"][LAST])
    overlap = np.abs(d - d0) < 0.5 * (rows["width"][last] + t["width"][LAST])
    ok = (s > s0) & overlap & (gap < AHEAD_RANGE)
    if not ok.any():
        return None, None, None
    k = int(np.flatnonzero(ok)[np.argmin(s[ok])])
    speed = float(rows["speed"][last][k] * math.cos(rows["heading"][last][k] - heading[k]))
    own = rows["vehicle_id"] == rows["vehicle_id"][last][k]
    slowest = min(float(rows["speed"][own].min()), speed)
    return speed, float(gap[k]), slowest


def _float_or_none(value: object) -> float | None:
    return None if value is None else float(str(value))


def run_folders(root: Path) -> list[Path]:
    """The run folders of `root`: a dataset's shards, or `root` itself."""
    shards = sorted(p for p in root.glob("shard_*") if p.is_dir())
    return shards or [root]


def measure(root: Path) -> list[EventMeasures]:
    """The measures of every event of a run folder or a dataset."""
    roads: dict[str, RoadMap] = {}
    return [m for folder in run_folders(root) for m in measure_run(folder, roads)]


@dataclass
class Targets:
    """The issue's targets for a population, measured on its non-collision events."""

    non_collision: int
    fast_ahead: int
    fast_ahead_kept_half: int
    standing: int
    standing_behind_standing: int
    standing_at_lane_end: int
    handed_back: int

    def lines(self) -> list[str]:
        """Human-readable figures."""
        n = max(self.non_collision, 1)
        f = max(self.fast_ahead, 1)
        return [
            f"non-collision events: {self.non_collision}",
            f"vehicle ahead at +5 s at >= {FAST_AHEAD:g} m/s: {self.fast_ahead}, target kept "
            f">= half its onset speed in {self.fast_ahead_kept_half} "
            f"({100 * self.fast_ahead_kept_half / f:.1f} %)",
            f"standing at +5 s: {self.standing}, of them behind a (nearly) standing vehicle: "
            f"{self.standing_behind_standing}",
            f"handed back within the window: {self.handed_back} "
            f"({100 * self.handed_back / n:.1f} %)",
        ]


def behind_standing(m: EventMeasures) -> bool:
    """Whether it is within 30 m behind a vehicle that (nearly) stands, or did lately.

    Lately: within the last `START_UP` s (a queue setting off).
    """
    return (
        m.ahead_slowest_recent is not None
        and m.ahead_slowest_recent < NEARLY_STANDING
        and m.ahead_gap_5s is not None
        and m.ahead_gap_5s < 30.0
    )


def at_junction(m: EventMeasures) -> bool:
    """Within `STOP_LINE` of its lane's end, or on a junction, at +5 s."""
    return m.on_junction_5s or (m.lane_left_5s is not None and m.lane_left_5s < STOP_LINE)


def standing_elsewhere(ms: list[EventMeasures]) -> list[EventMeasures]:
    """Targets standing at +5 s without a collision, not at a junction, not in a queue.

    Neither behind a (nearly) standing vehicle nor at a junction: the issue's second target
    says there should be none.
    """
    t = [m for m in ms if not m.collision and m.speed_5s < STANDING]
    return [m for m in t if not at_junction(m) and not behind_standing(m)]


def targets(ms: list[EventMeasures]) -> Targets:
    """The figures of the issue's targets over `ms`."""
    free = [m for m in ms if not m.collision]
    fast = [m for m in free if m.ahead_speed_5s is not None and m.ahead_speed_5s >= FAST_AHEAD]
    kept = [m for m in fast if m.speed_5s >= 0.5 * m.onset_speed]
    standing = [m for m in free if m.speed_5s < STANDING]
    behind = [m for m in standing if behind_standing(m)]
    at_end = [m for m in standing if m not in behind and at_junction(m)]
    return Targets(
        non_collision=len(free),
        fast_ahead=len(fast),
        fast_ahead_kept_half=len(kept),
        standing=len(standing),
        standing_behind_standing=len(behind),
        standing_at_lane_end=len(at_end),
        handed_back=sum(m.recovered_time is not None for m in free),
    )


def summary(ms: list[EventMeasures]) -> str:
    """A few medians and the targets of `ms`, for a quick look at a run."""
    free = [m for m in ms if not m.collision]

    def med(values: list[float | None]) -> str:
        v = [x for x in values if x is not None]
        return f"{np.median(v):.2f} (n={len(v)})" if v else "-"

    lines = [
        f"events {len(ms)}, non-collision {len(free)}",
        "non-collision medians: onset speed "
        + med([m.onset_speed for m in free])
        + ", speed +5 s "
        + med([m.speed_5s for m in free])
        + ", peak decel "
        + med([m.peak_decel for m in free])
        + ", brake duration "
        + med([m.brake_duration for m in free])
        + ", brake reaction "
        + med([m.brake_reaction for m in free])
        + ", hand-back "
        + med([m.recovered_time for m in free]),
        *targets(ms).lines(),
    ]
    return "\n".join(lines)


def measure_values(ms: list[EventMeasures], name: str, free_only: bool = True) -> np.ndarray:
    vals = [getattr(m, name) for m in ms if not (free_only and m.collision)]
    return np.array([v for v in vals if v is not None], dtype=np.float64)


def lat_accel_smoothed(speed: np.ndarray, yaw_rate: np.ndarray) -> np.ndarray:
    """Speed x yaw rate over 0.25 s (5-frame moving average), m/s^2."""
    raw = speed * yaw_rate
    return np.convolve(raw, np.ones(5) / 5.0, mode="same")


def braking_peaks(ms: list[EventMeasures]) -> np.ndarray:
    """Peak decelerations (m/s^2) of the targets that braked (>= 3 m/s^2, as the labels)."""
    return np.array([m.peak_decel for m in ms if m.peak_decel >= 3.0])
