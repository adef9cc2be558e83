"""Draw one recorded event like the paper's Fig. 7 (top row) to PNG.

Lanes grey dashed, the target red, the hazard vehicle blue, others purple; each vehicle's
history (before onset) dashed, its future (after onset) dotted, its footprint at the onset
solid. Reads only the recorded tables (events, tracks, lanes).

    python -m tools.draw_event RUN_DIR --event 3 --out docs/events/cut_in.png
    python -m tools.draw_event RUN_DIR --per-type 2 --out-dir docs/events
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq

import risk

COLOURS = {"target": "#d62728", "hazard": "#1f5bd6", "background": "#8e44ad"}


def draw(run: Path, event_id: int, out: Path, radius: float = 60.0) -> None:
    """Draw event `event_id` of the run folder `run` to `out`."""
    events = pq.read_table(run / "events.parquet").to_pylist()
    ev = next((e for e in events if e["event_id"] == event_id), None)
    if ev is None:
        raise SystemExit(f"{run}: no event {event_id}")
    tracks = pq.read_table(run / "tracks.parquet", filters=[("event_id", "=", event_id)])
    lanes = pq.read_table(run / "lanes.parquet").to_pylist()
    rows = tracks.to_pydict()
    tid = ev["target_id"]
    onset = pc.and_(pc.equal(tracks["vehicle_id"], tid), pc.equal(tracks["frame"], 100))
    at = tracks.filter(onset).to_pylist()[0]
    # Drawn in the target's frame at the onset: target at the origin heading +x.
    c0, s0 = math.cos(at["heading"]), math.sin(at["heading"])

    def local(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = np.asarray(x) - at["x"], np.asarray(y) - at["y"]
        return c0 * dx + s0 * dy, -s0 * dx + c0 * dy

    cx, cy = 0.0, 0.0
    fig, ax = plt.subplots(figsize=(10, 4.5), dpi=120)
    for lane in lanes:
        lx, ly = local(*np.array([(p["x"], p["y"]) for p in lane["centerline"]]).T)
        pts = np.stack([lx, ly], axis=1)
        if np.min(np.hypot(pts[:, 0] - cx, pts[:, 1] - cy)) < 1.6 * radius:
            ax.plot(pts[:, 0], pts[:, 1], ls=(0, (6, 6)), color="0.75", lw=0.8, zorder=1)
    vids = sorted(set(rows["vehicle_id"]))
    frame = np.asarray(rows["frame"])
    vid_arr = np.asarray(rows["vehicle_id"])
    for vid in vids:
        sel = vid_arr == vid
        order = np.argsort(frame[sel])
        f = frame[sel][order]
        x, y = local(np.asarray(rows["x"])[sel][order], np.asarray(rows["y"])[sel][order])
        role = np.asarray(rows["role"])[sel][0]
        colour = COLOURS[role]
        z = 3 if role != "background" else 2
        past, future = f <= 100, f >= 100
        ax.plot(x[past], y[past], ls="--", color=colour, lw=1.4, zorder=z)
        ax.plot(x[future], y[future], ls=":", color=colour, lw=1.8, zorder=z)
        if 100 in f:
            i = int(np.flatnonzero(f == 100)[0])
            k = np.flatnonzero(sel)[order][i]
            h = rows["heading"][k] - at["heading"]
            box = risk.footprint_outline(x[i], y[i], h, rows["length"][k], rows["width"][k])
            ax.fill(box[:, 0], box[:, 1], color=colour, alpha=0.85, zorder=z + 1)
    ax.set_xlim(cx - radius, cx + 1.6 * radius)
    ax.set_ylim(cy - 0.45 * radius, cy + 0.45 * radius)
    ax.set_aspect("equal")
    ax.set_xlabel("along the target's heading at onset (m)")
    ax.set_ylabel("left (m)")
    col = (
        f"collision after {ev['collision_time']:.2f} s at {ev['collision_rel_speed']:.1f} m/s"
        if ev["collision"]
        else "no collision"
    )
    ax.set_title(
        f"{ev['net']} event {event_id}: {ev['conflict_type']}, {ev['maneuver']} "
        f"({ev['driver_profile']}), {col}",
        fontsize=10,
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--event", type=int)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--per-type", type=int, default=0, help="draw N events of each type")
    parser.add_argument("--out-dir", type=Path, default=Path("docs/events"))
    args = parser.parse_args()
    if args.event is not None:
        draw(args.run, args.event, args.out or args.out_dir / f"event_{args.event}.png")
        return
    events = pq.read_table(args.run / "events.parquet").to_pylist()
    for kind in ("rear_end", "cut_in", "merge"):
        chosen = [e for e in events if e["conflict_type"] == kind][: args.per_type]
        for e in chosen:
            name = f"{e['net']}_{kind}_{e['event_id']}.png"
            draw(args.run, e["event_id"], args.out_dir / name)
            print(args.out_dir / name)


if __name__ == "__main__":
    main()
