"""Events as Argoverse 2 motion-forecasting scenarios: a scenario Parquet and a local map each.

Written as av2-api 0.3.6 reads them (`scenario_serialization.load_argoverse_scenario_parquet`,
`map_api.ArgoverseStaticMap.from_json`), without importing av2 (docs/export.md):

    SPLIT/SCENARIO_ID/scenario_SCENARIO_ID.parquet
    SPLIT/SCENARIO_ID/log_map_archive_SCENARIO_ID.json

The scenario is the event window at 10 Hz (every second recorded frame), from 4.9 s before the
onset to 4.9 s after it: 99 timesteps, the first 50 observed, the onset the last observed one
(av2's own scenarios observe 50 steps too, and then have 60 future steps where ours have 49).
The target is the focal track, the hazard vehicle a scored track, every other vehicle an
unscored one. Positions are footprint centres in the network's coordinates (m), headings in
radians (0 = +x, counter-clockwise), velocities the speed along the heading (m/s), as
`tracks.parquet` holds them. The sizes av2's schema lacks are extra columns. The local map
beside each scenario is cut from its network's by `cosim.export.av2_map`.
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from cosim.export.av2_map import MAP_RADIUS, NetMap, NetMaps
from predictor.contract.manifest import DataSource, ShardFolder
from predictor.contract.tables import columns, read_table
from predictor.contract.window import ONSET_FRAME, STEP_LENGTH, WINDOW

STRIDE = 2
"""Recorded frames (20 Hz) per av2 timestep (10 Hz)."""
OBSERVED_STEPS = 50
"""Observed timesteps, the onset the last of them (av2's 5 s of history)."""
FIRST_FRAME = ONSET_FRAME - (OBSERVED_STEPS - 1) * STRIDE
"""Recorded frame of timestep 0."""
TIMESTEPS = (WINDOW - 1 - FIRST_FRAME) // STRIDE + 1
"""Timesteps of an exported scenario (99)."""

TRACK_CATEGORY = {"target": 3, "hazard": 2, "background": 1}
"""av2's `TrackCategory` by `tracks.parquet` role: FOCAL_TRACK, SCORED_TRACK, UNSCORED_TRACK."""

_OBJECT_TYPES: dict[str, tuple[str, ...]] = {
    "vehicle": (
        "passenger", "private", "taxi", "hov", "evehicle", "emergency", "authority", "army",
        "vip", "delivery", "truck", "trailer",
    ),
    "bus": ("bus", "coach"),
    "motorcyclist": ("motorcycle", "moped"),
    "cyclist": ("bicycle", "scooter"),
    "pedestrian": ("pedestrian", "wheelchair"),
}  # fmt: skip
OBJECT_TYPE_OF_VCLASS: Mapping[str, str] = {
    vclass: object_type for object_type, classes in _OBJECT_TYPES.items() for vclass in classes
}
"""av2's `ObjectType` value of each SUMO vehicle class; every other class (rail, tram, ship,
aircraft, drone, cable car, the custom classes) is `unknown`."""
UNKNOWN_OBJECT = "unknown"

SCENARIO = pa.schema(
    [
        pa.field("observed", pa.bool_()),
        pa.field("track_id", pa.string()),
        pa.field("object_type", pa.string()),
        pa.field("object_category", pa.int64()),
        pa.field("timestep", pa.int64()),
        pa.field("position_x", pa.float64()),
        pa.field("position_y", pa.float64()),
        pa.field("heading", pa.float64()),
        pa.field("velocity_x", pa.float64()),
        pa.field("velocity_y", pa.float64()),
        pa.field("scenario_id", pa.string()),
        pa.field("start_timestamp", pa.int64()),
        pa.field("end_timestamp", pa.int64()),
        pa.field("num_timestamps", pa.int64()),
        pa.field("focal_track_id", pa.string()),
        pa.field("city", pa.string()),
        # Beyond av2's schema (docs/export.md).
        pa.field("length", pa.float64()),
        pa.field("width", pa.float64()),
        pa.field("sumo_vclass", pa.string()),
    ]
)
"""The columns of an exported scenario: av2's, in its order, then ours."""

TRACK_COLUMNS = columns(
    "tracks", "event_id", "frame", "vehicle_id", "role", "x", "y", "heading", "speed",
    "length", "width", "vclass",
)  # fmt: skip
EVENT_COLUMNS = columns("events", "event_id", "net", "target_id", "hazard_id", "onset_time")

Progress = Callable[[int], None]
"""Called with the number of scenarios written so far."""


def scenario_id(net: str, event_id: int) -> str:
    """The scenario id (and folder name) of an event: `NET_EVENTID`."""
    return f"{net}_{int(event_id)}"


@dataclass(frozen=True)
class _Event:
    event_id: int
    net: str
    target_id: str
    hazard_id: str
    onset_time: float
    split: str | None


def scenario_table(event: _Event, rows: Mapping[str, np.ndarray]) -> pa.Table:
    """One event's scenario in `SCENARIO`'s columns, from its `tracks.parquet` rows.

    `rows` are sorted by vehicle and frame (`_event_rows`), so the scenario is sorted by track
    and timestep.

    Raises:
        ValueError: the target is not recorded at the onset, or a role is unknown.
    """
    frame = rows["frame"].astype(np.int64)
    keep = (frame >= FIRST_FRAME) & ((frame - FIRST_FRAME) % STRIDE == 0)
    vehicle = rows["vehicle_id"][keep]
    timestep = (frame[keep] - FIRST_FRAME) // STRIDE
    onset_step = (ONSET_FRAME - FIRST_FRAME) // STRIDE
    if not np.any((vehicle == event.target_id) & (timestep == onset_step)):
        raise ValueError(
            f"event {event.event_id}: the target {event.target_id!r} is not recorded at the onset"
        )

    def col(name: str) -> np.ndarray:
        out: np.ndarray = rows[name][keep]
        return out

    heading, speed = col("heading").astype(np.float64), col("speed").astype(np.float64)
    role, vclass = col("role"), col("vclass")
    unknown = sorted({str(r) for r in role} - set(TRACK_CATEGORY))
    if unknown:
        raise ValueError(f"event {event.event_id}: unknown roles {unknown} in tracks.parquet")
    n = len(vehicle)
    sid = scenario_id(event.net, event.event_id)
    start = round((event.onset_time + (FIRST_FRAME - ONSET_FRAME) * STEP_LENGTH) * 1e9)
    step_ns = round(STRIDE * STEP_LENGTH * 1e9)
    return pa.table(
        {
            "observed": timestep < OBSERVED_STEPS,
            "track_id": vehicle.astype(str),
            "object_type": [OBJECT_TYPE_OF_VCLASS.get(str(c), UNKNOWN_OBJECT) for c in vclass],
            "object_category": np.array([TRACK_CATEGORY[str(r)] for r in role], dtype=np.int64),
            "timestep": timestep.astype(np.int64),
            "position_x": col("x").astype(np.float64),
            "position_y": col("y").astype(np.float64),
            "heading": heading,
            "velocity_x": speed * np.cos(heading),
            "velocity_y": speed * np.sin(heading),
            "scenario_id": [sid] * n,
            "start_timestamp": np.full(n, start, dtype=np.int64),
            "end_timestamp": np.full(n, start + (TIMESTEPS - 1) * step_ns, dtype=np.int64),
            "num_timestamps": np.full(n, TIMESTEPS, dtype=np.int64),
            "focal_track_id": [event.target_id] * n,
            "city": [event.net] * n,
            "length": col("length").astype(np.float64),
            "width": col("width").astype(np.float64),
            "sumo_vclass": vclass.astype(str),
        },
        schema=SCENARIO,
    )


def _events(shard: ShardFolder, source: DataSource) -> list[_Event]:
    """The events of a shard with their splits (None: in no split of the manifest)."""
    rows = read_table(shard.path / "events.parquet", "events", EVENT_COLUMNS).to_pylist()
    splits = source.split_of(r["event_id"] for r in rows)
    return [_Event(**r, split=s) for r, s in zip(rows, splits, strict=True)]


def _event_rows(tracks: pa.Table) -> Iterator[tuple[int, dict[str, np.ndarray]]]:
    """(event id, its rows as numpy columns), event by event."""
    tracks = tracks.sort_by([(c, "ascending") for c in ("event_id", "vehicle_id", "frame")])
    data = {name: tracks.column(name).to_numpy(zero_copy_only=False) for name in TRACK_COLUMNS}
    ids = data["event_id"]
    starts = np.flatnonzero(np.concatenate([[True], ids[1:] != ids[:-1]])) if len(ids) else ()
    for a, b in itertools.pairwise([*(int(i) for i in starts), len(ids)]):
        yield int(ids[a]), {name: col[a:b] for name, col in data.items()}


@dataclass(frozen=True)
class Written:
    """What `write` wrote.

    Attributes:
        scenarios: scenarios by split.
        events: the exported events' rows of `events.parquet`, with `scenario_id` and `split`.
        unsplit: events in no split of the manifest (not exported).
    """

    scenarios: Mapping[str, int]
    events: pa.Table
    unsplit: int


def write(
    source: DataSource,
    out: Path,
    splits: Sequence[str] | None = None,
    on_progress: Progress | None = None,
) -> Written:
    """Every event of `source` (in `splits`; None: all) as a scenario folder under `out/SPLIT/`.

    Raises:
        ValueError: a table that cannot be read, a network file that is missing or does not
            match the recorded lanes, an event whose target is not recorded at its onset.
    """
    maps = NetMaps()
    counts: dict[str, int] = {}
    rows_of_events: list[pa.Table] = []
    unsplit = 0
    done = 0
    for shard in source.shards:
        events = _events(shard, source)
        unsplit += sum(e.split is None for e in events)
        events = [e for e in events if e.split is not None]
        events = [e for e in events if splits is None or e.split in splits]
        if not events:
            continue
        nets = {e.net for e in events}
        if len(nets) != 1:
            raise ValueError(f"{shard.path}: events of several networks ({', '.join(nets)})")
        net_map = maps.of(shard, events[0].net)
        wanted = {e.event_id: e for e in events}
        tracks = read_table(shard.path / "tracks.parquet", "tracks", TRACK_COLUMNS)
        found: set[int] = set()
        for event_id, rows in _event_rows(tracks):
            event = wanted.get(event_id)
            if event is None:
                continue
            found.add(event_id)
            split = str(event.split)
            _write_scenario(out / split, event, rows, net_map)
            counts[split] = counts.get(split, 0) + 1
            done += 1
            if on_progress is not None:
                on_progress(done)
        if missing := sorted(set(wanted) - found):
            raise ValueError(f"{shard.path}: events {missing[:5]} have no tracks")
        rows_of_events.append(_events_rows(shard, [wanted[e] for e in sorted(found)]))
    table = pa.concat_tables(rows_of_events) if rows_of_events else pa.table({})
    return Written(counts, table, unsplit)


def _write_scenario(
    folder: Path, event: _Event, rows: Mapping[str, np.ndarray], net_map: NetMap
) -> None:
    scenario = scenario_table(event, rows)
    sid = scenario_id(event.net, event.event_id)
    where = folder / sid
    where.mkdir(parents=True)
    pq.write_table(scenario, where / f"scenario_{sid}.parquet", compression="zstd")
    xy = np.stack(
        [scenario.column("position_x").to_numpy(), scenario.column("position_y").to_numpy()],
        axis=1,
    )
    local = net_map.cut(net_map.lanes_near(xy))
    text = json.dumps(local, separators=(",", ":"), allow_nan=False)
    (where / f"log_map_archive_{sid}.json").write_text(text)


def _events_rows(shard: ShardFolder, events: Sequence[_Event]) -> pa.Table:
    """The rows of `events` in the shard's `events.parquet`, with their scenario id and split."""
    table = read_table(shard.path / "events.parquet", "events")
    by_id = {e.event_id: e for e in events}
    table = table.filter(pa.array([int(i) in by_id for i in table.column("event_id").to_pylist()]))
    kept = [by_id[int(i)] for i in table.column("event_id").to_pylist()]
    ids = [scenario_id(e.net, e.event_id) for e in kept]
    table = table.append_column("scenario_id", pa.array(ids, pa.string()))
    return table.append_column("split", pa.array([e.split for e in kept], pa.string()))


def describe_layout() -> dict[str, Any]:
    """The layout constants an export states in its `export.json`."""
    return {
        "timesteps": TIMESTEPS,
        "observed_timesteps": OBSERVED_STEPS,
        "hz": 1.0 / (STRIDE * STEP_LENGTH),
        "first_frame": FIRST_FRAME,
        "map_radius_m": MAP_RADIUS,
        "onset_timestep": (ONSET_FRAME - FIRST_FRAME) // STRIDE,
        "time_of_timestep_0_s": (FIRST_FRAME - ONSET_FRAME) * STEP_LENGTH,
    }
