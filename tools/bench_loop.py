"""Benchmark: our libsumo loop with recording against the bare `sumo` binary with FCD output.

Same network, seed and simulated duration; every command runs in its own process, interleaved,
`--repeat` times, and the median wall time is reported. Writes the `loop` section of
docs/benchmarks.md.

    python -m tools.bench_loop [--net ring_merge] [--duration 600] [--repeat 3]
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from cosim import nets
from cosim.simulation import sumo_binary
from cosim.sumo_options import sumo_args
from tools.benchdoc import benchmark_parser, this_command, write_figures, write_section


def timed(cmd: list[str]) -> float:
    """Wall time (s) of one command, which must succeed."""
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = benchmark_parser(__doc__)
    parser.add_argument("--net", default="ring_merge")
    parser.add_argument("--duration", type=float, default=600.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    spec = nets.bundled(args.net)
    tmp = Path(tempfile.mkdtemp(prefix="bench_loop_"))
    base = sumo_args(
        spec.net_file, spec.route_files, args.seed, extra=["--end", str(args.duration)]
    )
    commands = {
        "bare sumo": [sumo_binary("sumo"), *base],
        "bare sumo + --fcd-output": [
            sumo_binary("sumo"), *base, "--fcd-output", str(tmp / "fcd.xml"),
        ],
        "cosim run (libsumo, recording)": [
            sys.executable, "-m", "cosim", "run", "--net", args.net, "--seed", str(args.seed),
            "--duration", str(args.duration), "--out", str(tmp / "run"), "--overwrite",
        ],
    }  # fmt: skip
    times: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(args.repeat):
        for name, cmd in commands.items():
            times[name].append(timed(cmd))
    med = {k: statistics.median(v) for k, v in times.items()}
    run_json = json.loads((tmp / "run" / "run.json").read_text())["summary"]
    ref = med["bare sumo + --fcd-output"]
    rows = "\n".join(
        f"| {k} | {v:.2f} | {args.duration / v:.1f}x | {v / ref:.2f} |" for k, v in med.items()
    )
    body = (
        f"Network `{args.net}`, seed {args.seed}, {args.duration:.0f} s simulated at 20 Hz, "
        f"mean {run_json['mean_vehicles']:.0f} vehicles (max {run_json['max_vehicles']}); "
        f"median of {args.repeat} interleaved runs, whole processes (start-up included).\n\n"
        "| command | wall (s) | real-time factor | ratio to sumo + FCD |\n|---|---|---|---|\n"
        f"{rows}\n\n"
        f"Inside `cosim run`, the stepping loop itself took {run_json['wall_time']:.2f} s "
        f"(last repeat). Target: `cosim run` within 1.5x of bare sumo with FCD output: "
        f"**{med['cosim run (libsumo, recording)'] / ref:.2f}x**."
    )
    print(body)
    steps = args.duration / 0.05
    whole = med["cosim run (libsumo, recording)"]
    write_figures(
        args.json,
        [
            (
                "loop: steps/s, `cosim run` recording (its stepping loop)",
                f"{steps / run_json['wall_time']:,.0f}",
                f"whole process {whole / ref:.2f}x the wall of bare sumo + FCD",
            )
        ],
    )
    if not args.no_doc:
        write_section(
            "loop",
            "Stepping loop with recording vs bare SUMO",
            this_command("tools.bench_loop"),
            body,
        )


if __name__ == "__main__":
    main()
