"""Targets that leave the road after their hazard's onset, in recorded events.

Reads the events and tracks of run folders (`cosim run --hazards`) or datasets (`cosim
dataset`, every shard). A target is off the road at a frame whose `lane_id` is empty: SUMO has
it on no lane (its driver model put it there with `moveToXY`). Each such event counts once:
*while driving* if it left the road before any contact, *after its contact* otherwise (a hit
target brakes straight on, docs/events.md). Beside them, the runs' `lost_vehicles`: a target
still off the road when its window ends cannot be handed back to SUMO, which drops it.

    python -m tools.offroad runs/ds5k runs/holdout_rural_merge runs/rm3
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import pyarrow.compute as pc
import pyarrow.parquet as pq


@dataclass
class OffRoad:
    """What one folder's events hold: events, departures (while driving, after a contact)."""

    events: int = 0
    while_driving: int = 0
    after_contact: int = 0
    lost_vehicles: int = 0
    drivers: str = "v1"


def run_folders(root: Path) -> list[Path]:
    """The run folders of `root`: a dataset's shards, or `root` itself."""
    shards = sorted(p for p in root.glob("shard_*") if p.is_dir())
    return shards or [root]


def count(root: Path) -> OffRoad:
    """The targets of `root`'s events that leave the road at or after the onset."""
    out = OffRoad()
    for folder in run_folders(root):
        if not (folder / "events.parquet").is_file():
            raise SystemExit(f"{folder}: no events.parquet (not a `cosim run --hazards` folder)")
        events = {r["event_id"]: r for r in pq.read_table(folder / "events.parquet").to_pylist()}
        out.events += len(events)
        doc = json.loads((folder / "run.json").read_text())
        out.lost_vehicles += int(doc["summary"].get("lost_vehicles", 0))
        out.drivers = doc["config"].get("drivers", "v1")  # runs before --drivers were v1
        tracks = pq.read_table(
            folder / "tracks.parquet", columns=["event_id", "t", "role", "lane_id"]
        )
        target = pc.and_(pc.equal(tracks["role"], "target"), pc.greater_equal(tracks["t"], 0.0))
        off_road = pc.or_kleene(pc.is_null(tracks["lane_id"]), pc.equal(tracks["lane_id"], ""))
        off = tracks.filter(pc.and_(target, pc.fill_null(off_road, True)))
        first: dict[int, float] = {}
        for event_id, t in zip(off["event_id"].to_pylist(), off["t"].to_pylist(), strict=True):
            first[event_id] = min(t, first.get(event_id, t))
        for event_id, t in first.items():
            contact = events[event_id]["collision_time"]
            if contact is not None and contact <= t:
                out.after_contact += 1
            else:
                out.while_driving += 1
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+", type=Path, help="run folders or datasets")
    args = parser.parse_args()
    counts = [(root, count(root)) for root in args.folders]  # every folder read before printing
    print("| events | drivers | targets off the road while driving | after their contact "
          "| `lost_vehicles` |")  # fmt: skip
    print("|---|---|---|---|---|")
    for root, c in counts:
        print(f"| `{root}`, {c.events} | {c.drivers} | {c.while_driving} | {c.after_contact} "
              f"| {c.lost_vehicles} |")  # fmt: skip


if __name__ == "__main__":
    main()
