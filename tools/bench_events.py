"""Benchmark: safety-critical events per wall-clock hour on one core (`cosim run --hazards`).

Each configuration runs as its own `cosim run` process pinned to one CPU (`taskset`), so the
figure is per core; the events/hour come from the run's own wall time (SUMO start-up and the
warm-up included). Writes the `events` section of docs/benchmarks.md.

    python -m tools.bench_events [--net ring_merge] [--hazards 100] [--targets 4,8,16]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tools.benchdoc import write_figures, write_section

PAPER_EVENTS, PAPER_HOURS = 1879, 22.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--net", default="ring_merge")
    parser.add_argument("--hazards", type=int, default=100)
    parser.add_argument("--targets", default="4,8,16")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--no-doc", action="store_true")
    parser.add_argument("--json", help="also write the headline figures here (tools.bench)")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench_events_"))
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    rows, figures = [], []
    for n in (int(t) for t in args.targets.split(",")):
        out = tmp / f"t{n}"
        cmd = [
            *pin, sys.executable, "-m", "cosim", "run", "--net", args.net,
            "--hazards", str(args.hazards), "--targets", str(n), "--seed", str(args.seed),
            "--predictor", "none",
            "--out", str(out),
        ]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True)
        wall = time.perf_counter() - t0
        s = json.loads((out / "run.json").read_text())["summary"]
        per_hour = s["events"] / wall * 3600.0
        rows.append(
            f"| {n} | {s['events']} | {s['simulated_time']:.0f} | {wall:.1f} | "
            f"{s['real_time_factor']:.1f}x | {per_hour:,.0f} |"
        )
        print(rows[-1], flush=True)
        figures.append(
            (
                f"events per core-hour, {n} targets",
                f"{per_hour:,.0f}",
                f"the paper: {PAPER_EVENTS / PAPER_HOURS:.0f} per hour of driving",
            )
        )
    body = (
        f"`cosim run --net {args.net} --hazards {args.hazards} --seed {args.seed} --targets N`, "
        "one process pinned to one core, wall time of the whole process.\n\n"
        "| targets | events | simulated (s) | wall (s) | real-time factor "
        "| events per core-hour |\n"
        "|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
        f"For scale: the paper recorded {PAPER_EVENTS} events in {PAPER_HOURS} h of driving "
        f"({PAPER_EVENTS / PAPER_HOURS:.0f} per hour). Target: 10,000 events per core-hour."
    )
    write_figures(args.json, figures)
    if not args.no_doc:
        write_section(
            "events",
            "Hazard events per core-hour",
            " ".join(["python -m tools.bench_events", *sys.argv[1:]]),
            body,
        )
    print(body)


if __name__ == "__main__":
    main()
