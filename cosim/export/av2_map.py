"""A network's map in Argoverse 2's terms, and each exported scenario's local map cut from it.

The map holds the lanes within `MAP_RADIUS` of any exported position: lane segments with
their boundaries (the centreline moved half the lane's width to each side), successors,
predecessors and neighbours (as `lanes.parquet` records them, or for runs recorded before it
held them the network file's, both `cosim.export.topology`'s graph; only those inside the map),
and the drivable areas of their edges and junctions.

`cosim.export.av2` writes the cut maps beside the scenarios.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from cosim import nets as netlib
from cosim.export.topology import NetTopology, links_of_table, read_topology, with_links
from predictor.contract.manifest import ShardFolder
from predictor.contract.tables import LANE_TOPOLOGY_COLUMNS, read_table

MAP_RADIUS = 50.0
"""A lane within this distance (m) of any exported position is in the scenario's map."""


def _offset(line: np.ndarray, distance: float) -> np.ndarray:
    """`line` `(P, 2)` moved `distance` m to its left (negative: right), corners mitred."""
    d = np.diff(line, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    normals = np.stack([-d[:, 1], d[:, 0]], axis=1)  # left of each segment
    at = np.vstack([normals[:1], normals[:-1] + normals[1:], normals[-1:]])
    at /= np.linalg.norm(at, axis=1, keepdims=True)
    # A mitred corner lies 1 / cos(half the turn) farther out; capped at sharp turns.
    seg = np.vstack([normals[:1], normals])
    scale = 1.0 / np.maximum(np.sum(at * seg, axis=1), 0.25)
    out: np.ndarray = line + at * (distance * scale)[:, None]
    return out


def _points(xy: np.ndarray) -> list[dict[str, float]]:
    return [{"x": round(float(x), 4), "y": round(float(y), 4), "z": 0.0} for x, y in xy]


def _ring_area(xy: np.ndarray) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


@dataclass(frozen=True)
class NetMap:
    """One network's map in av2's terms, from which each scenario's map is cut.

    Attributes:
        lane_ids: the SUMO lanes with an av2 lane type, sorted; their index is their av2 id.
        segments: each lane's JSON object, references as SUMO ids (resolved when cut).
        segment_lines: every lane's centreline as segments `(S, 2, 2)` (m).
        segment_lane: the index into `lane_ids` of each segment `(S,)`.
        areas: drivable area JSON objects by the SUMO edge or junction they cover.
        area_lanes: the lanes whose presence brings in each drivable area.
        crossings: pedestrian crossing JSON objects by the SUMO crossing lane.
        crossing_junctions: the junctions each crossing lies in (its areas bring it in).
    """

    lane_ids: tuple[str, ...]
    segments: Mapping[str, dict[str, Any]]
    segment_lines: np.ndarray
    segment_lane: np.ndarray
    areas: Mapping[str, dict[str, Any]]
    area_lanes: Mapping[str, frozenset[str]]
    crossings: Mapping[str, dict[str, Any]]
    crossing_junctions: Mapping[str, frozenset[str]]

    @staticmethod
    def build(lanes: pa.Table, topology: NetTopology) -> NetMap:
        """The map of a network from its `lanes.parquet` (geometry) and its lane graph.

        Raises:
            ValueError: the table's lanes are not the network's.
        """
        table = lanes.to_pydict()
        if set(table["lane_id"]) != set(topology.lanes):
            raise ValueError("lanes.parquet does not hold the lanes of the network file")
        centre = {
            lane_id: np.array([[p["x"], p["y"]] for p in line], dtype=np.float64)
            for lane_id, line in zip(table["lane_id"], table["centerline"], strict=True)
        }
        width = dict(zip(table["lane_id"], table["width"], strict=True))
        # Repeated points have no direction to offset along.
        for lane_id, line in centre.items():
            keep = np.concatenate([[True], np.linalg.norm(np.diff(line, axis=0), axis=1) > 1e-9])
            centre[lane_id] = line[keep]
        lane_ids = tuple(
            sorted(
                i
                for i, link in topology.lanes.items()
                if link.lane_type is not None and len(centre[i]) >= 2
            )
        )
        index = {lane_id: i for i, lane_id in enumerate(lane_ids)}
        segments: dict[str, dict[str, Any]] = {}
        left_of: dict[str, np.ndarray] = {}
        right_of: dict[str, np.ndarray] = {}
        for lane_id in lane_ids:
            link = topology.lanes[lane_id]
            half = float(width[lane_id]) / 2.0
            left_of[lane_id] = _offset(centre[lane_id], half)
            right_of[lane_id] = _offset(centre[lane_id], -half)
            segments[lane_id] = {
                "id": index[lane_id],
                "is_intersection": link.internal,
                "lane_type": link.lane_type,
                "left_lane_boundary": _points(left_of[lane_id]),
                "right_lane_boundary": _points(right_of[lane_id]),
                "left_lane_mark_type": _mark(link.internal, link.left in index),
                "right_lane_mark_type": _mark(link.internal, link.right in index),
                "left_neighbor_id": link.left,
                "right_neighbor_id": link.right,
                "predecessors": list(link.predecessors),
                "successors": list(link.successors),
                "sumo_lane_id": lane_id,
            }
        lines = [np.stack([centre[i][:-1], centre[i][1:]], axis=1) for i in lane_ids]
        segment_lane = np.concatenate(
            [np.full(len(line), k, dtype=np.int64) for k, line in enumerate(lines)]
        )
        areas: dict[str, dict[str, Any]] = {}
        area_lanes: dict[str, frozenset[str]] = {}
        next_id = len(lane_ids)
        # One area per normal edge: its leftmost lane's left boundary, back along its
        # rightmost lane's right boundary.
        for edge_id, edge_lanes in sorted(topology.edge_lanes.items()):
            kept = [lane_id for lane_id in edge_lanes if lane_id in index]
            if not kept:
                continue
            ring = np.vstack([left_of[kept[-1]], right_of[kept[0]][::-1]])
            areas[edge_id] = _area(next_id, ring, edge_id)
            area_lanes[edge_id] = frozenset(kept)
            next_id += 1
        for junction, shape in sorted(topology.junction_shapes.items()):
            ring = np.array(shape, dtype=np.float64).reshape(-1, 2)
            if len(ring) < 3 or _ring_area(ring) < 1.0:
                continue  # a dead end's outline is a line
            touching = frozenset(
                lane_id
                for lane_id in lane_ids
                if junction in topology.edge_junctions[topology.lanes[lane_id].edge_id]
            )
            if touching:
                areas[junction] = _area(next_id, ring, junction)
                area_lanes[junction] = touching
                next_id += 1
        crossings: dict[str, dict[str, Any]] = {}
        for lane_id in sorted(topology.crossings):
            if len(centre[lane_id]) < 2:
                continue
            half = float(width[lane_id]) / 2.0
            crossings[lane_id] = {
                "id": next_id,
                "edge1": _points(_offset(centre[lane_id], half)),
                "edge2": _points(_offset(centre[lane_id], -half)),
                "sumo_lane_id": lane_id,
            }
            next_id += 1
        crossing_junctions = {
            lane_id: frozenset(topology.edge_junctions[topology.lanes[lane_id].edge_id])
            for lane_id in crossings
        }
        return NetMap(
            lane_ids, segments, np.concatenate(lines), segment_lane,
            areas, area_lanes, crossings, crossing_junctions,
        )  # fmt: skip

    def lanes_near(self, xy: np.ndarray, radius: float = MAP_RADIUS) -> set[str]:
        """The lanes whose centreline passes within `radius` m of any point `(N, 2)`."""
        # Points closer than a metre to one already taken change nothing at this radius.
        pts = np.unique(np.round(xy), axis=0)
        a, b = self.segment_lines[:, 0], self.segment_lines[:, 1]
        ab = b - a
        length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
        near = np.zeros(len(self.lane_ids), dtype=np.bool_)
        for start in range(0, len(pts), 256):
            p = pts[start : start + 256, None, :]  # (n, 1, 2)
            u = np.clip(np.sum((p - a) * ab, axis=2) / length2, 0.0, 1.0)
            d = np.linalg.norm(p - (a + u[..., None] * ab), axis=2)  # (n, S)
            hit = (d <= radius).any(axis=0)
            near[np.unique(self.segment_lane[hit])] = True
        return {self.lane_ids[i] for i in np.flatnonzero(near)}

    def cut(self, lanes: set[str]) -> dict[str, Any]:
        """The map of `lanes`: references to lanes outside it dropped, ids as integers."""
        ids = {lane_id: self.segments[lane_id]["id"] for lane_id in lanes}

        def inside(refs: Sequence[str]) -> list[int]:
            return sorted(ids[r] for r in refs if r in ids)

        segments = {}
        for lane_id in sorted(lanes, key=ids.__getitem__):
            seg = dict(self.segments[lane_id])
            seg["predecessors"] = inside(seg["predecessors"])
            seg["successors"] = inside(seg["successors"])
            for side in ("left_neighbor_id", "right_neighbor_id"):
                seg[side] = ids.get(seg[side]) if seg[side] is not None else None
            segments[str(seg["id"])] = seg
        areas = [key for key in self.areas if self.area_lanes[key] & lanes]
        crossings = [c for c in self.crossings if self.crossing_junctions[c] & set(areas)]
        return {
            "drivable_areas": {str(self.areas[k]["id"]): self.areas[k] for k in areas},
            "lane_segments": segments,
            "pedestrian_crossings": {
                str(self.crossings[c]["id"]): self.crossings[c] for c in crossings
            },
        }


def _mark(internal: bool, has_neighbour: bool) -> str:
    """av2's lane marking: none in a junction, dashed between lanes, solid at the road's edge."""
    if internal:
        return "NONE"
    return "DASHED_WHITE" if has_neighbour else "SOLID_WHITE"


def _area(area_id: int, ring: np.ndarray, sumo_id: str) -> dict[str, Any]:
    closed = np.vstack([ring, ring[:1]])
    return {"id": area_id, "area_boundary": _points(closed), "sumo_id": sumo_id}


def net_files(shard: ShardFolder, net: str) -> list[Path]:
    """Where a shard's network may be: the file its run.json names, the bundled one of its name.

    Either may be absent (a dataset made elsewhere, a user's network) or another network (a
    user's network named like a bundled one); `NetMaps.of` takes the first whose lanes are the
    recorded ones.
    """
    found: list[Path] = []
    try:
        named = json.loads((shard.path / "run.json").read_text()).get("net_file")
    except (OSError, json.JSONDecodeError, AttributeError):
        named = None
    if isinstance(named, str) and Path(named).is_file():
        found.append(Path(named).resolve())
    if net in netlib.bundled_names():
        found.append(netlib.bundled(net).net_file.resolve())
    return list(dict.fromkeys(found))


@dataclass
class NetMaps:
    """The lane graphs and maps read so far, by network file."""

    topologies: dict[Path, NetTopology] = field(default_factory=dict)
    maps: dict[tuple[Path, bool], NetMap] = field(default_factory=dict)

    def of(self, shard: ShardFolder, net: str) -> NetMap:
        """The map of a shard's network: the first of `net_files` with its recorded lanes.

        The lanes' successors, predecessors, neighbours, types and junction flags are those
        `lanes.parquet` records where it has `LANE_TOPOLOGY_COLUMNS` (the network file's for runs
        recorded before); the junction outlines and crossings of the drivable areas come from
        the network file.

        Raises:
            ValueError: an unreadable `lanes.parquet`; no network file whose lanes are those
                of the shard's `lanes.parquet`.
        """
        lanes = read_table(shard.path / "lanes.parquet", "lanes")  # the graph where it has it
        candidates = net_files(shard, net)
        recorded = set(lanes.column("lane_id").to_pylist())
        for net_file in candidates:
            if net_file not in self.topologies:
                self.topologies[net_file] = read_topology(net_file)
            topology = self.topologies[net_file]
            if set(topology.lanes) == recorded:
                graph = all(c in lanes.column_names for c in LANE_TOPOLOGY_COLUMNS)
                if (net_file, graph) not in self.maps:
                    if graph:
                        topology = with_links(topology, links_of_table(lanes.to_pydict()))
                    self.maps[net_file, graph] = NetMap.build(lanes, topology)
                return self.maps[net_file, graph]
        tried = ", ".join(str(c) for c in candidates) or "none (not bundled, none in run.json)"
        raise ValueError(
            f"{shard.path}: no network file of {net!r} has the lanes of its lanes.parquet (the "
            f"map needs it; tried {tried})"
        )
