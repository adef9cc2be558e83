"""The benchmark suite: every figure of the project in one run, one summary table.

    python -m tools.bench all [--quick]     # every benchmark, then the summary table
    python -m tools.bench NAME [ARGS ...]   # one of them, ARGS passed on to its tool

Each benchmark is its own tool (`python -m tools.bench_NAME`), run as a child process: it
refreshes its own section of docs/benchmarks.md and hands its headline figures back as JSON
(`--json`, `tools.benchdoc.write_figures`). The suite adds the child's wall time and peak
resident memory (ru_maxrss from `wait4`: the largest of the child and every process it
waited for, e.g. the `cosim run` processes of `tools.bench_events`), and `all` writes the
`summary` section at the top of docs/benchmarks.md. Every ratio is measured side by side
inside one tool's run (bare SUMO + FCD and `cosim run` interleaved; the vectorised risk and
the per-point loop on the same scene).

`--quick`: tiny sizes, no docs written; a smoke test of the whole suite (a minute or two).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tools.benchdoc import write_section

BENCHES: dict[str, tuple[list[str], list[str]]] = {
    "loop": (["--duration", "300", "--repeat", "3"], ["--duration", "20", "--repeat", "1"]),
    "events": (
        ["--hazards", "100", "--targets", "8", "--drivers", "v3,v2"],
        ["--hazards", "4", "--targets", "8"],
    ),
    "risk": ([], []),
    "train": ([], ["--steps", "3", "--batch-size", "8"]),
    "inference": ([], ["--repeat", "10"]),
    "record": ([], []),
}
"""Per benchmark: (its arguments in `all`, in `all --quick`)."""
OPTIONAL = {"record": "tools.bench_record is not on this branch (Rerun logging overhead)"}
"""Benchmarks whose tool may be missing, and what to say then."""


@dataclass(frozen=True)
class Outcome:
    """One benchmark's run: its figures, wall time (s), peak RSS (MiB) and command."""

    name: str
    rows: list[dict[str, str]]
    wall: float
    peak_mib: float
    command: str


def run_child(cmd: list[str]) -> tuple[int, float, float]:
    """Run `cmd` (output passes through): exit code, wall time (s), peak RSS (MiB)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd)
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return proc.returncode, time.perf_counter() - t0, usage.ru_maxrss / 1024  # KiB on Linux


def accepts_json(module: str) -> bool:
    """Whether a tool takes `--json` (a tool written elsewhere may not)."""
    done = subprocess.run(
        [sys.executable, "-m", module, "--help"], capture_output=True, text=True, check=False
    )
    return "--json" in done.stdout


def run_bench(name: str, args: list[str], quick: bool) -> Outcome | None:
    """Run one benchmark's tool; None when its tool is optional and absent."""
    module = f"tools.bench_{name}"
    if importlib.util.find_spec(module) is None:
        if name in OPTIONAL:
            print(f"[bench] {name}: skipped, {OPTIONAL[name]}", flush=True)
            return None
        raise SystemExit(f"{module} not found")
    extra = ["--no-doc"] if quick else []
    with tempfile.TemporaryDirectory() as tmp:
        figures = Path(tmp) / "figures.json"
        use_json = name not in OPTIONAL or accepts_json(module)
        cmd = [
            sys.executable, "-m", module, *args, *extra,
            *(["--json", str(figures)] if use_json else []),
        ]  # fmt: skip
        print(f"[bench] {name}: {shlex.join(cmd[1:])}", flush=True)
        code, wall, peak = run_child(cmd)
        if code != 0:
            raise SystemExit(f"{module} failed (exit {code})")
        rows = json.loads(figures.read_text())["rows"] if figures.is_file() else []
    if not rows:
        rows = [{"figure": name, "value": "see its section", "ratio": ""}]
    shown = shlex.join(["python", "-m", module, *args])
    return Outcome(name, rows, wall, peak, shown)


def summary(outcomes: list[Outcome], load: tuple[float, float]) -> str:
    """The summary table (markdown)."""
    lines = [
        "| figure | value | against | peak RSS (MiB) | wall (s) | tool |",
        "|---|---:|---|---:|---:|---|",
    ]
    for o in outcomes:
        for i, r in enumerate(o.rows):
            mem, wall = (f"{o.peak_mib:,.0f}", f"{o.wall:.0f}") if i == 0 else ("", "")
            tool = f"`{o.command}`" if i == 0 else ""
            lines.append(
                f"| {r['figure']} | {r['value']} | {r['ratio']} | {mem} | {wall} | {tool} |"
            )
    skipped = [f"{n}: {why}" for n, why in OPTIONAL.items() if n not in {o.name for o in outcomes}]
    cpus = os.cpu_count()
    return (
        "One run of every benchmark, each its own process, one after the other; each tool's "
        "section below has the details. Peak RSS: the largest resident set of the tool and of "
        "the processes it ran (ru_maxrss). Load average (1 min) before and after: "
        f"{load[0]:.1f} and {load[1]:.1f} on {cpus} CPUs"
        + (
            " (the machine was shared with other jobs: the wall times are upper bounds)"
            if max(load) > 1.5
            else ""
        )
        + ".\n\n"
        + "\n".join(lines)
        + "\n"
        + (("\nNot measured: " + "; ".join(skipped) + ".\n") if skipped else "")
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("name", choices=["all", *BENCHES], help="a benchmark, or all")
    parser.add_argument("--quick", action="store_true", help="tiny sizes, docs untouched")
    args, rest = parser.parse_known_args()
    if args.name != "all":
        default, quick = BENCHES[args.name]
        outcome = run_bench(args.name, rest or (quick if args.quick else default), args.quick)
        if outcome is not None:
            for r in outcome.rows:
                print(f"{r['figure']}: {r['value']} ({r['ratio']})")
            print(f"peak RSS {outcome.peak_mib:,.0f} MiB, wall {outcome.wall:.0f} s")
        return
    load_before = os.getloadavg()[0]
    outcomes = []
    for name, (default, quick) in BENCHES.items():
        outcome = run_bench(name, quick if args.quick else default, args.quick)
        if outcome is not None:
            outcomes.append(outcome)
    body = summary(outcomes, (load_before, os.getloadavg()[0]))
    print(body)
    if not args.quick:
        write_section("summary", "Summary", "python -m tools.bench all", body, top=True)


if __name__ == "__main__":
    main()
