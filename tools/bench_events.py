"""Benchmark: safety-critical events per core-hour (`cosim run --hazards`, dataset generation).

Each configuration runs as its own `cosim run --predictor none` process pinned to one CPU
(`taskset`), so the figure is per core. Events per core-hour come from the CPU time (user +
sys) of the whole process (start-up, SUMO's loading and the warm-up included): on a machine
shared with other jobs the wall time also counts the time the core went to them. The wall time
is reported beside it. With `--repeat N` each configuration runs N times (the tables are the
same each time) and the fastest run counts. Writes the `events` section of docs/benchmarks.md.

    python -m tools.bench_events [--net ring_merge] [--hazards 100] [--targets 4,8,16] [--repeat 1]
        [--drivers v3,v2]

With several `--drivers` each population runs each configuration, one after the other, and
the rows are labelled with it.
"""

from __future__ import annotations

import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim.drivers import DEFAULT_DRIVERS, POPULATIONS
from tools.benchdoc import benchmark_parser, this_command, write_figures, write_section

PAPER_EVENTS, PAPER_HOURS = 1879, 22.5


def run_once(cmd: list[str], out: Path) -> tuple[float, float]:
    """Run `cmd` (a fresh `--out` each time); return its (CPU, wall) seconds.

    CPU: user + sys of the finished child processes, taken around this one (the tool itself
    starts no other).
    """
    shutil.rmtree(out, ignore_errors=True)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--net", default="ring_merge")
    parser.add_argument("--hazards", type=int, default=100)
    parser.add_argument("--targets", default="4,8,16")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=1, help="runs per configuration (fastest)")
    parser.add_argument(
        "--drivers", default=DEFAULT_DRIVERS, help=f"comma-separated, of {sorted(POPULATIONS)}"
    )
    args = parser.parse_args()
    populations = args.drivers.split(",")
    for name in populations:
        if name not in POPULATIONS:
            parser.error(f"unknown --drivers {name!r}: use {', '.join(POPULATIONS)}")
    labelled = len(populations) > 1
    tmp = Path(tempfile.mkdtemp(prefix="bench_events_"))
    pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    rows, figures = [], []
    configurations = [(int(t), d) for t in args.targets.split(",") for d in populations]
    for n, drivers in configurations:
        out = tmp / f"t{n}_{drivers}"
        cmd = [
            *pin, sys.executable, "-m", "cosim", "run", "--net", args.net,
            "--hazards", str(args.hazards), "--targets", str(n), "--seed", str(args.seed),
            "--predictor", "none", "--drivers", drivers,
            "--out", str(out),
        ]  # fmt: skip
        runs = [run_once(cmd, out) for _ in range(max(args.repeat, 1))]
        cpu, wall = min(runs)
        s = json.loads((out / "run.json").read_text())["summary"]
        per_hour = s["events"] / cpu * 3600.0
        label = f"{n}, {drivers}" if labelled else f"{n}"
        rows.append(
            f"| {label} | {s['events']} | {s['simulated_time']:.0f} | {cpu:.1f} | {wall:.1f} | "
            f"{s['simulated_time'] / cpu:.1f}x | {per_hour:,.0f} | "
            f"{s['events'] / wall * 3600.0:,.0f} |"
        )
        print(rows[-1], flush=True)
        figures.append(
            (
                f"events per core-hour, {n} targets" + (f", drivers {drivers}" if labelled else ""),
                f"{per_hour:,.0f}",
                f"the paper: {PAPER_EVENTS / PAPER_HOURS:.0f} per hour of driving",
            )
        )
    load = os.getloadavg()[0]
    repeats = f"fastest of {args.repeat} runs" if args.repeat > 1 else "one run"
    body = (
        f"`cosim run --net {args.net} --hazards {args.hazards} --seed {args.seed} --targets N "
        f"--predictor none --drivers D` (D: {', '.join(populations)}), one process pinned to one "
        f"core, {repeats}; events per core-hour from the CPU time (user + sys) of the whole "
        "process, start-up included, and per hour "
        f"of its wall time. Load average (1 min) at the end: {load:.1f} on {os.cpu_count()} "
        "CPUs.\n\n"
        f"| targets{', drivers' if labelled else ''} | events | simulated (s) | CPU (s) | wall (s) "
        "| real-time factor (CPU) | events per core-hour | events per wall hour |\n"
        "|---|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n\n"
        f"For scale: the paper recorded {PAPER_EVENTS} events in {PAPER_HOURS} h of driving "
        f"({PAPER_EVENTS / PAPER_HOURS:.0f} per hour). Target: 10,000 events per core-hour."
    )
    write_figures(args.json, figures)
    if not args.no_doc:
        write_section(
            "events",
            "Hazard events per core-hour",
            this_command("tools.bench_events"),
            body,
        )
    print(body)


if __name__ == "__main__":
    main()
