"""How far SUMO's own saved state replays a stretch of traffic: why `cosim.benefit` forks.

    python -m tools.savestate_check [--net highway_merge] [--at 120] [--steps 200]

Runs free flow to `--at` s, saves SUMO's state (`simulation.saveState`, with its random
generators: `--save-state.rng`), records `--steps` steps, loads the state back
(`simulation.loadState`) and records the same steps again; then the same stretch from a
forked copy of the process. Prints, for each, the largest difference in position (m) and
speed (m/s) of the vehicles in both. No TraCI command acts here: what a hazard, a driver or an
assist sets over TraCI (speed modes, `setSpeed`, `moveToXY`) would come on top.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa

from cosim import nets
from cosim.benefit import table_bytes, table_from_bytes
from cosim.simulation import _SIM_VARS, Frame, Simulation


def record(sim: Simulation, steps: int) -> list[Frame]:
    """The next `steps` frames."""
    return [sim.step() for _ in range(steps)]


def to_wire(frames: Sequence[Frame]) -> bytes:
    """The frames' vehicle ids, positions and speeds as an Arrow IPC stream (no pickle)."""
    table = pa.table(
        {
            "frame": np.repeat(np.arange(len(frames)), [len(f.vehicle_id) for f in frames]),
            **{
                c: np.concatenate([np.asarray(getattr(f, c)) for f in frames])
                for c in ("vehicle_id", "x", "y", "speed")
            },
        }
    )
    return table_bytes(table)


def from_wire(data: bytes, n: int) -> list[SimpleNamespace]:
    """`to_wire`'s `n` frames back, each with `vehicle_id`, `x`, `y`, `speed` arrays."""
    table = table_from_bytes(data)
    cols = {c: table[c].to_numpy(zero_copy_only=False) for c in table.column_names}
    return [
        SimpleNamespace(**{c: v[cols["frame"] == i] for c, v in cols.items() if c != "frame"})
        for i in range(n)
    ]


def difference(
    a: Sequence[Frame | SimpleNamespace], b: Sequence[Frame | SimpleNamespace]
) -> tuple[float, float, int]:
    """(largest position difference (m), largest speed difference (m/s), vehicles compared)."""
    pos, speed, seen = 0.0, 0.0, set()
    for fa, fb in zip(a, b, strict=True):
        ib = {v: i for i, v in enumerate(fb.vehicle_id)}
        for i, v in enumerate(fa.vehicle_id):
            j = ib.get(v)
            if j is None:
                continue
            seen.add(v)
            pos = max(pos, float(np.hypot(fa.x[i] - fb.x[j], fa.y[i] - fb.y[j])))
            speed = max(speed, abs(float(fa.speed[i] - fb.speed[j])))
    return pos, speed, len(seen)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--net", default="highway_merge")
    parser.add_argument("--at", type=float, default=120.0, help="seconds before saving")
    parser.add_argument("--steps", type=int, default=200, help="steps replayed (20 Hz)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    sim = Simulation(nets.bundled(args.net), seed=args.seed, extra_args=("--save-state.rng",))
    with sim, tempfile.TemporaryDirectory() as tmp:
        state = str(Path(tmp) / "state.xml")
        record(sim, round(args.at / 0.05))
        sim.api.simulation.saveState(state)
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the forked copy lives the same stretch and sends it back
            os.close(read)
            with os.fdopen(write, "wb") as pipe:
                pipe.write(to_wire(record(sim, args.steps)))
            os._exit(0)
        os.close(write)
        with os.fdopen(read, "rb") as pipe:
            forked = from_wire(pipe.read(), args.steps)
        os.waitpid(pid, 0)
        first = record(sim, args.steps)
        sim.api.simulation.loadState(state)
        sim.api.simulation.subscribe(_SIM_VARS)  # loading drops the subscriptions too
        again = record(sim, args.steps)
    for label, other in (("loadState", again), ("fork", forked)):
        pos, speed, n = difference(first, other)
        print(
            f"{args.net}, {args.steps} steps from {args.at:g} s, {label}: {n} vehicles, largest "
            f"difference {pos:.3g} m in position, {speed:.3g} m/s in speed"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
