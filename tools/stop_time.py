"""How long a stop signal waits in a heavy run: SUMO's step and close, and SIGTERM to exit.

Two measurements behind `cosim.bounds.MAX_QUEUED` (docs/reliability.md):

- `queue`: libsumo stepped directly at `--scale` for `--duration` simulated seconds; every
  simulated second, the time of one step and the vehicles waiting to enter (SUMO's
  `getMinExpectedNumber` less those on the road), then the time of SUMO's close.
- `sigterm`: a real `cosim run` (`--predictor none`, free flow) sent SIGTERM `--after` wall
  seconds after SUMO started (its `lanes.parquet` written); the seconds from the signal to the
  process's exit, its exit status and the simulated time its `run.json` saved.

    python -m tools.stop_time queue --net highway_merge --scale 3000 --duration 116
    python -m tools.stop_time sigterm --net highway_merge --scale 3000 --duration 116 --after 100

Times are wall-clock on whatever else the machine is doing: run the two side by side only on
an otherwise idle machine, or say what else ran.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from predictor.contract.window import STEP_LENGTH


def queue(net: str, scale: float, duration: float) -> None:
    """Print, each simulated second, one step's time and the vehicles waiting; then the close."""
    from cosim import nets
    from cosim.simulation import Simulation

    sim = Simulation(nets.bundled(net), seed=0, scale=scale)
    sim.start()
    api = sim.api
    per_second = round(1.0 / STEP_LENGTH)
    print("| simulated s | one step (s) | vehicles waiting | on the road |")
    print("|---|---|---|---|")
    for k in range(round(duration / STEP_LENGTH)):
        t0 = time.perf_counter()
        api.simulationStep()
        took = time.perf_counter() - t0
        if (k + 1) % per_second == 0:
            road = api.vehicle.getIDCount()
            waiting = api.simulation.getMinExpectedNumber() - road
            print(
                f"| {(k + 1) * STEP_LENGTH:.0f} | {took:.3f} | {waiting:,} | {road} |", flush=True
            )
    t0 = time.perf_counter()
    sim.close()
    print(f"\nSUMO's close: {time.perf_counter() - t0:.3f} s")


def sigterm(net: str, scale: float, duration: float, after: float, checkout: Path | None) -> None:
    """Print the seconds from SIGTERM to the exit of a real `cosim run`, and what it saved.

    `checkout`: run the `cosim` of this source tree (another branch, to compare), else this one.
    """
    tmp = Path(tempfile.mkdtemp(prefix="stop_time."))
    out = tmp / "o"
    try:
        proc = subprocess.Popen(
            [sys.executable, "-m", "cosim", "run", "--net", net, "--scale", f"{scale:g}",
             "--duration", f"{duration:g}", "--predictor", "none", "--out", str(out)],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "PYTHONPATH": str(checkout)} if checkout else None,
        )  # fmt: skip
        while not list(tmp.glob(".o.*.tmp/lanes.parquet")):
            if proc.poll() is not None:
                sys.exit(f"cosim run ended before SUMO started: {proc.communicate()[1]}")
            time.sleep(0.01)
        time.sleep(after)
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate()
        took = time.perf_counter() - t0
        summary = json.loads((out / "run.json").read_text())["summary"]
        print(
            f"SIGTERM to exit: {took:.2f} s (exit {proc.returncode}; "
            f"{summary['simulated_time']:.1f} s simulated, interrupted: "
            f"{summary['interrupted']}); last line: {err.strip().splitlines()[-1]}"
        )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def main(argv: list[str] | None = None) -> None:
    """The command line (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("queue", "sigterm"))
    parser.add_argument("--net", default="highway_merge")
    parser.add_argument("--scale", type=float, required=True)
    parser.add_argument("--duration", type=float, required=True, help="simulated seconds")
    parser.add_argument("--after", type=float, default=5.0, help="sigterm: wall s before it")
    parser.add_argument("--checkout", type=Path, help="sigterm: the source tree of cosim to run")
    args = parser.parse_args(argv)
    if args.what == "queue":
        queue(args.net, args.scale, args.duration)
    else:
        sigterm(args.net, args.scale, args.duration, args.after, args.checkout)


if __name__ == "__main__":
    main()
