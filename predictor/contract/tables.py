"""The recorded tables and their columns (`shared/spec/data.md`), and how they are written and read.

Units are SI. Frames: world = SUMO network coordinates (m); heading in radians, 0 = +x,
counter-clockwise; positions are footprint centres (SUMO's front bumper is converted once, in
`cosim.simulation`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from predictor.contract.files import atomic_path, held, replace_durably, tmp_path

SCHEMA_VERSION = 1

VEHICLE_FIELDS: list[pa.Field] = [
    pa.field("vehicle_id", pa.string(), nullable=False),
    pa.field("x", pa.float64(), nullable=False),  # footprint centre (m)
    pa.field("y", pa.float64(), nullable=False),
    pa.field("heading", pa.float64(), nullable=False),  # rad, 0 = +x, counter-clockwise
    pa.field("speed", pa.float64(), nullable=False),  # m/s
    pa.field("accel", pa.float64(), nullable=False),  # m/s^2, longitudinal
    pa.field("yaw_rate", pa.float64(), nullable=False),  # rad/s, backward difference
    pa.field("length", pa.float64(), nullable=False),  # m
    pa.field("width", pa.float64(), nullable=False),  # m
    pa.field("lane_id", pa.string(), nullable=True),  # null off-road
    pa.field("vclass", pa.string(), nullable=False),  # SUMO vehicle class
]
"""Per-vehicle state columns shared by `trajectories.parquet` and `tracks.parquet`."""

STATE_COLUMNS = ("x", "y", "heading", "speed", "accel", "yaw_rate", "length", "width")
"""The numeric states of a vehicle at a frame (of `VEHICLE_FIELDS`): what a history holds."""

TRAJECTORIES = pa.schema(
    [
        pa.field("step", pa.int64(), nullable=False),
        pa.field("time", pa.float64(), nullable=False),  # simulation time (s)
        *VEHICLE_FIELDS,
    ],
    metadata={"table": "trajectories", "schema_version": str(SCHEMA_VERSION)},
)
"""Continuous 20 Hz recording of every vehicle: one row per (step, vehicle)."""

TRACKS = pa.schema(
    [
        pa.field("event_id", pa.int64(), nullable=False),
        pa.field("frame", pa.int32(), nullable=False),  # 0..199, onset at 100
        pa.field("t", pa.float64(), nullable=False),  # s relative to onset
        pa.field("role", pa.string(), nullable=False),  # target | hazard | background
        *VEHICLE_FIELDS,
    ],
    metadata={"table": "tracks", "schema_version": str(SCHEMA_VERSION)},
)
"""Event windows: one row per (event, vehicle, frame)."""

EVENTS = pa.schema(
    [
        pa.field("event_id", pa.int64(), nullable=False),
        pa.field("net", pa.string(), nullable=False),
        pa.field("seed", pa.int64(), nullable=False),
        pa.field("target_id", pa.string(), nullable=False),
        pa.field("hazard_id", pa.string(), nullable=False),
        pa.field("conflict_type", pa.string(), nullable=False),  # rear_end | cut_in | merge
        pa.field("onset_time", pa.float64(), nullable=False),
        pa.field("collision", pa.bool_(), nullable=False),
        pa.field("collision_time", pa.float64(), nullable=True),
        pa.field("collision_partner", pa.string(), nullable=True),
        pa.field("collision_rel_speed", pa.float64(), nullable=True),
        pa.field("maneuver", pa.string(), nullable=False),
        pa.field("driver_profile", pa.string(), nullable=False),
        pa.field("reaction_time", pa.float64(), nullable=True),
        # Surrogate safety measures, target vs hazard after onset (`cosim.ssm`), and the hand-back.
        pa.field("min_ttc", pa.float64(), nullable=True),  # s
        pa.field("min_thw", pa.float64(), nullable=True),  # s
        pa.field("max_drac", pa.float64(), nullable=True),  # m/s^2
        pa.field("pet", pa.float64(), nullable=True),  # s, cut-in and merge
        pa.field("recovered_time", pa.float64(), nullable=True),  # s after onset
        # An assist's (`cosim.assist`) first raised warning and first braking in the window,
        # s after onset (negative: before it); null without one. Tables written before them
        # lack them (`OPTIONAL_COLUMNS`).
        pa.field("assist_warning_time", pa.float64(), nullable=True),
        pa.field("assist_brake_time", pa.float64(), nullable=True),
    ],
    metadata={"table": "events", "schema_version": str(SCHEMA_VERSION)},
)
"""One row per hazard event."""

POINT = pa.struct([pa.field("x", pa.float64()), pa.field("y", pa.float64())])

LANES = pa.schema(
    [
        pa.field("net", pa.string(), nullable=False),
        pa.field("lane_id", pa.string(), nullable=False),
        pa.field("edge_id", pa.string(), nullable=False),
        pa.field("lane_index", pa.int32(), nullable=False),
        pa.field("internal", pa.bool_(), nullable=False),  # junction-internal lane
        pa.field("width", pa.float64(), nullable=False),  # m
        pa.field("speed_limit", pa.float64(), nullable=False),  # m/s
        pa.field("allows_passenger", pa.bool_(), nullable=False),
        pa.field("centerline", pa.list_(POINT), nullable=False),  # (x, y) points, m
        # The lane graph (`cosim.export.topology`), added after schema version 1's first runs:
        # older tables lack these (`LANE_TOPOLOGY_COLUMNS`, `OPTIONAL_COLUMNS`).
        pa.field("successors", pa.list_(pa.string()), nullable=False),  # sorted lane ids
        pa.field("predecessors", pa.list_(pa.string()), nullable=False),  # sorted lane ids
        pa.field("left_neighbor", pa.string(), nullable=True),  # index + 1; null at the edge
        pa.field("right_neighbor", pa.string(), nullable=True),  # index - 1; null at the edge
        pa.field("allowed_classes", pa.list_(pa.string()), nullable=False),  # sorted vClasses
    ],
    metadata={"table": "lanes", "schema_version": str(SCHEMA_VERSION)},
)
"""The map: one row per lane, internal junction lanes included, with its lane graph."""

LANE_TOPOLOGY_COLUMNS = (
    "successors",
    "predecessors",
    "left_neighbor",
    "right_neighbor",
    "allowed_classes",
)
"""The columns of `LANES` that runs recorded before the lane graph was added lack."""

SIGNALS = pa.schema(
    [
        # Event windows (hazard runs): the event and the window's frame; null in a free-flow
        # recording, whose rows are every step.
        pa.field("event_id", pa.int64(), nullable=True),
        pa.field("frame", pa.int32(), nullable=True),  # 0..199, onset at 100
        pa.field("step", pa.int64(), nullable=False),  # executed step, as in `TRAJECTORIES`
        pa.field("time", pa.float64(), nullable=False),  # simulation time (s)
        pa.field("tls_id", pa.string(), nullable=False),  # SUMO traffic light
        pa.field("link_index", pa.int32(), nullable=False),  # its link (index in its state)
        pa.field("from_lane", pa.string(), nullable=False),
        pa.field("to_lane", pa.string(), nullable=False),
        pa.field("via_lane", pa.string(), nullable=True),  # the internal lane; null if none
        pa.field("state", pa.string(), nullable=False),  # SUMO's letter: r, y, g, G, o, ...
    ],
    metadata={"table": "signals", "schema_version": str(SCHEMA_VERSION)},
)
"""Traffic-light states: one row per (event, frame, controlled link) of an event window, or
per (step, controlled link) of a free-flow recording. Only networks with traffic lights have
the file (`SIGNALS_FILE`)."""

SIGNALS_FILE = "signals.parquet"
"""The signals table's file: in a run folder (and a shard) of a network with traffic lights
only, and absent from runs recorded before it was added."""

TABLES: Mapping[str, pa.Schema] = {
    "trajectories": TRAJECTORIES,
    "tracks": TRACKS,
    "events": EVENTS,
    "lanes": LANES,
    "signals": SIGNALS,
}

OPTIONAL_COLUMNS: Mapping[str, tuple[str, ...]] = {
    "events": ("assist_warning_time", "assist_brake_time"),
    "lanes": LANE_TOPOLOGY_COLUMNS,
}
"""Columns of a schema that tables written before them lack. `read_table` of a whole table
reads such a table without them (every column it has), and fails on no other missing column;
a reader that names one of them needs it, and fails on such a table."""


class AtomicParquetWriter:
    """Write a Parquet table in row groups to a temporary file, renamed into place on close.

    Readers never see a half-written file: the final name appears only once the footer is
    written and reads back. Closing after an exception or Ctrl-C elsewhere still publishes
    what was written so far (a valid file); a failed write (a full disk) publishes nothing;
    only a hard kill leaves the hidden temporary file behind.
    """

    def __init__(self, path: Path, schema: pa.Schema) -> None:
        self.path = Path(path)
        self.schema = schema
        self._tmp = tmp_path(self.path)
        self._writer = pq.ParquetWriter(self._tmp, schema, compression="zstd")
        self.rows = 0
        self._failed = False

    def write(self, columns: Mapping[str, Any], sort_by: Sequence[str] = ()) -> None:
        """Append one row group given as column name -> array-like (all schema columns).

        `sort_by` orders the rows (ascending) before writing, so the file does not depend on
        the order in which a backend happened to report them.
        """
        table = pa.Table.from_pydict(dict(columns), schema=self.schema)
        if sort_by:
            table = table.sort_by([(name, "ascending") for name in sort_by])
        if table.num_rows:
            # A Ctrl-C or SIGTERM waits for the row group to be complete (it would otherwise
            # leave a file that is not a table, and nothing of the run would be published).
            with held():
                try:
                    self._writer.write_table(table)
                except BaseException:
                    self._failed = True  # e.g. a full disk: what is on disk is not a table
                    raise
                self.rows += table.num_rows

    def close(self) -> None:
        """Write the footer and rename the file into place (idempotent).

        Only a file whose footer reads back with every row written is published: after a
        failed write (a full disk) the temporary file is removed instead.

        Raises:
            OSError: the footer could not be written or does not read back.
        """
        if self._writer is None:
            return
        writer, self._writer = self._writer, None
        try:
            writer.close()
            if not self._failed:
                rows = pq.read_metadata(self._tmp).num_rows
                if rows != self.rows:
                    raise OSError(f"{self.path}: {rows} of {self.rows} rows read back")
        except (OSError, pa.ArrowException) as err:
            self._tmp.unlink(missing_ok=True)
            if self._failed:
                return  # the write's own error is on its way up
            raise OSError(f"{self.path}: could not be completed ({err})") from err
        if self._failed:
            self._tmp.unlink(missing_ok=True)
            return
        replace_durably(self._tmp, self.path)


def write_table(path: Path, table: pa.Table) -> None:
    """Write a whole table atomically (temporary file, then rename; removed if writing fails)."""
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


TABLE_FILES = ("events.parquet", "tracks.parquet", "lanes.parquet")
"""The tables every run folder (and every shard of a dataset) holds."""


def columns(name: str, *names: str) -> tuple[str, ...]:
    """`names`, checked to be columns of table `name`: a reader's choice of columns.

    Raises:
        KeyError: a name that is not a column of the table (a reader out of date with the
            contract fails at import, not on the first file).
    """
    known = TABLES[name].names
    unknown = [n for n in names if n not in known]
    if unknown:
        raise KeyError(f"not columns of the {name} table: {', '.join(unknown)}")
    return names


def read_table(path: Path | str, name: str, columns: Sequence[str] | None = None) -> pa.Table:
    """Read a recorded table (all its columns, or `columns`) and check the columns are there.

    Args:
        path: the Parquet file.
        name: its table in `TABLES`.
        columns: the columns to read, every one required. None: every column of the file, all
            of the schema's required but its `OPTIONAL_COLUMNS`, which tables written before
            them lack (whether a table has them: its `column_names`).

    Raises:
        ValueError: the file is not Parquet or lacks columns of schema `name`, with the file and
            the problem (and for columns added later, that the table predates them).
    """
    later = OPTIONAL_COLUMNS.get(name, ())
    every = [c for c in TABLES[name].names if c not in later]
    wanted = every if columns is None else list(columns)
    try:
        schema = pq.read_schema(path)
        missing = [c for c in wanted if c not in schema.names]
        if missing:
            why = " (written before they were added)" if set(missing) <= set(later) else ""
            raise ValueError(
                f"{path}: not a {name} table, missing columns {', '.join(missing)}{why}"
            )
        if columns is None:
            return pq.read_table(path)  # every column the file has, beyond the schema's too
        return pq.read_table(path, columns=wanted)
    except (OSError, pa.ArrowException) as err:
        problem = (str(err).splitlines() or [type(err).__name__])[0]
        raise ValueError(f"{path}: not a readable Parquet table ({problem})") from err
