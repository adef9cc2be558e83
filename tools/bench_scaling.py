"""How cost grows: step time against vehicles and targets, dataset throughput against workers.

    python -m tools.bench_scaling [--quick] [--no-doc]

- Vehicles: free-flow `cosim run` (recording every vehicle) on `ring_merge` and on a
  generated grid (SUMO's `netgenerate --grid`, random trips from `cosim run`), the demand
  swept with `--scale` so the mean number of vehicles runs from about 50 to 400.
- Targets: hazard runs (`cosim run --hazards`) on `ring_merge` with 1 to 16 target vehicles
  over the same simulated time.
- Workers: `cosim dataset` of the same shards with 1 and 2 (and more, where there are cores)
  workers: events per wall-clock second.

Each measured run is its own process pinned to one core with `taskset` (the dataset runs get
`--workers` cores); time per step is the run's own stepping-loop wall time (`run.json`) over
its steps. At the smallest and the largest size of each sweep the same run is repeated under
cProfile, and its own time (tottime) is summed per part of the loop, to name the part that
dominates; the profiler runs from the first step to the end of the loop (`--profile-child`),
so start-up, imports and the final report are left out. Writes docs/scaling.png and the
`scaling` section of docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import pstats
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tools.benchdoc import DOC, write_section

PNG = DOC.parent / "scaling.png"
DT = 0.05  # s, 20 Hz
PARTS = (
    ("SUMO step", ("libsumo._libsumo.simulation_step",), ()),
    ("other libsumo calls", ("libsumo._libsumo.",), ()),
    ("frames (cosim.simulation)", (), ("cosim/simulation.py",)),
    ("recording (Arrow, Parquet)", (), ("cosim/recording.py", "pyarrow")),
    ("hazards, drivers, events", (), ("cosim/hazards.py", "cosim/drivers.py", "cosim/events.py",
                                      "cosim/scenario.py")),
    ("risk", (), ("risk/",)),
    ("numpy", ("numpy",), ("numpy/",)),
)  # fmt: skip
"""Parts of a step: (name, substrings of the function name, of the file name)."""


@dataclass(frozen=True)
class Point:
    """One measured run."""

    label: str
    x: float
    ms_per_step: float
    mean_vehicles: float
    profile: dict[str, float] | None = None


def part_of(filename: str, function: str) -> str:
    """The part of the loop a profiled function belongs to (`PARTS`, else "other")."""
    for name, functions, files in PARTS:
        if any(f in function for f in functions) or any(f in filename for f in files):
            return name
    return "other"


def profile_shares(path: Path) -> dict[str, float]:
    """Share of the profiled process's own time (tottime) per part, largest first."""
    stats = pstats.Stats(str(path)).stats  # type: ignore[attr-defined]
    totals: dict[str, float] = {}
    for (filename, _line, function), (_cc, _nc, tottime, _ct, _callers) in stats.items():
        part = part_of(filename, function)
        totals[part] = totals.get(part, 0.0) + tottime
    whole = sum(totals.values()) or 1.0
    return dict(sorted(((k, v / whole) for k, v in totals.items()), key=lambda kv: -kv[1]))


def loglog_slope(x: list[float], y: list[float]) -> float:
    """Exponent b of the least-squares fit y = a x^b (1: linear, above 1: worse than linear)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


def pin(cores: int = 1) -> list[str]:
    """`taskset` onto the last `cores` cores (nothing where there is no taskset)."""
    if shutil.which("taskset") is None:
        return []
    mine = sorted(os.sched_getaffinity(0))[-cores:]
    return ["taskset", "-c", ",".join(map(str, mine))]


def profile_child(path: Path, cosim_args: list[str]) -> None:
    """Run `cosim ARGS` in this process, profiling from its first simulation step to its exit."""
    import cProfile

    import cosim.run
    import cosim.scenario
    from cosim import cli
    from cosim.simulation import Simulation

    profiler = cProfile.Profile()
    step = Simulation.step

    def profiled_step(self: Simulation) -> object:
        if not started:
            started.append(True)
            profiler.enable()
        return step(self)

    def stop_before(write: Callable[..., None]) -> Callable[..., None]:
        def wrapped(*args: object, **kwargs: object) -> None:
            profiler.disable()  # the loop is over: its summary and the report are not timed
            write(*args, **kwargs)

        return wrapped

    started: list[bool] = []
    Simulation.step = profiled_step  # type: ignore[method-assign,assignment]
    # Both loops (free flow, hazards) end by writing run.json.
    cosim.run.write_run_json = stop_before(cosim.run.write_run_json)
    cosim.scenario.write_run_json = stop_before(cosim.scenario.write_run_json)
    sys.argv = ["cosim", *cosim_args]
    try:
        cli.main()
    finally:
        profiler.disable()
        profiler.dump_stats(str(path))


def cosim_run(out: Path, args: list[str], profile: Path | None = None) -> dict[str, float]:
    """Run `cosim run ARGS --out OUT` pinned to one core; its run.json summary.

    A hazard run asked for more events than its `--duration` holds stops at the duration and
    exits 1 ("stopped after N of M events"): that is how the targets sweep fixes the time.
    """
    child = ["-m", "tools.bench_scaling", "--profile-child", str(profile), "--"]
    entry = child if profile is not None else ["-m", "cosim"]
    cmd = [*pin(), sys.executable, *entry, "run", *args, "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    stopped = done.returncode == 1 and "stopped after" in done.stderr + done.stdout
    if (done.returncode != 0 and not stopped) or not (out / "run.json").is_file():
        raise SystemExit(f"{' '.join(cmd)} failed: {done.stderr.strip()[-500:]}")
    summary: dict[str, float] = json.loads((out / "run.json").read_text())["summary"]
    return summary


def measure(tmp: Path, label: str, x: float, args: list[str], profiled: bool) -> Point:
    """One run of `cosim run ARGS` (and a profiled repeat if asked)."""
    out = tmp / f"{label}-{x:g}".replace(" ", "_")
    s = cosim_run(out, args)
    shares = None
    if profiled:
        prof = tmp / f"{out.name}.prof"
        cosim_run(out.with_name(out.name + "-prof"), args, prof)
        shares = profile_shares(prof)
    ms = s["wall_time"] / max(s["steps"], 1) * 1e3
    point = Point(label, x, ms, s.get("mean_vehicles", math.nan), shares)
    print(f"{label} x={x:g}: {point.mean_vehicles:.0f} vehicles, {ms:.2f} ms/step", flush=True)
    return point


def grid_net(folder: Path, number: int) -> Path:
    """A `number` x `number` grid of 200 m blocks, 2 lanes each way (SUMO's netgenerate)."""
    import sumo

    net = folder / f"grid{number}.net.xml"
    binary = Path(sumo.SUMO_HOME) / "bin" / "netgenerate"
    cmd = [
        str(binary), "--grid", "--grid.number", str(number), "--grid.length", "200",
        "--default.lanenumber", "2", "--default.speed", "13.89", "--tls.guess", "true",
        "--seed", "1", "--output-file", str(net),
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    return net


def dataset_rate(tmp: Path, workers: int, events: int, per_shard: int) -> float:
    """Events per wall-clock second of `cosim dataset` with `workers` workers on as many cores."""
    out = tmp / f"dataset-w{workers}"
    cmd = [
        *pin(workers), sys.executable, "-m", "cosim", "dataset", "--out", str(out),
        "--nets", "ring_merge", "--events", str(events), "--events-per-shard", str(per_shard),
        "--workers", str(workers), "--seed", "7",
    ]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True)
    wall = float(json.loads((out / "manifest.json").read_text())["wall_time"])
    rate = events / wall
    print(f"dataset, {workers} workers: {rate:.3f} events/s", flush=True)
    return rate


def plot(vehicles: dict[str, list[Point]], targets: list[Point], workers: dict[int, float]) -> None:
    """The three panels of docs/scaling.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    ax = axes[0]
    for net, points in vehicles.items():
        v = np.array([p.mean_vehicles for p in points])
        ms = np.array([p.ms_per_step for p in points])
        ax.plot(v, ms, "o-", label=net)
        ax.plot(v, ms[0] / v[0] * v, ":", color=ax.lines[-1].get_color(), alpha=0.6)
    ax.set(xlabel="mean vehicles in the net", ylabel="ms per step (20 Hz)",
           title="free-flow recording (dotted: proportional)")  # fmt: skip
    ax.legend()
    ax = axes[1]
    ax.plot([p.x for p in targets], [p.ms_per_step for p in targets], "o-")
    ax.set(xlabel="targets", ylabel="ms per step", title="hazard runs, ring_merge")
    ax.set_xscale("log", base=2)
    ax.set_xticks([p.x for p in targets], [f"{p.x:g}" for p in targets])
    ax = axes[2]
    n = sorted(workers)
    ax.plot(n, [workers[w] for w in n], "o-", label="measured")
    ax.plot(n, [workers[n[0]] * w / n[0] for w in n], ":", label="linear")
    ax.set(xlabel="workers (one core each)", ylabel="events per second",
           title="cosim dataset", xticks=n)  # fmt: skip
    ax.legend()
    fig.tight_layout()
    fig.savefig(PNG, dpi=110)
    plt.close(fig)


def profile_table(points: list[Point]) -> list[str]:
    lines = ["| run | ms/step | top parts of the process's own time |", "|---|---:|---|"]
    for p in points:
        if p.profile is not None:
            top = ", ".join(f"{k} {v:.0%}" for k, v in list(p.profile.items())[:4])
            size = (
                f"{p.x:g} targets"
                if math.isnan(p.mean_vehicles)
                else (f"{p.mean_vehicles:.0f} vehicles")
            )
            lines.append(f"| {p.label}, {size} | {p.ms_per_step:.2f} | {top} |")
    return lines


def main() -> None:
    if sys.argv[1:2] == ["--profile-child"]:
        profile_child(Path(sys.argv[2]), sys.argv[4:])
        return
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument("--no-doc", action="store_true", help="print only, don't write docs/")
    parser.add_argument("--shared", action="store_true",
                        help="say in the doc that other jobs shared the machine")  # fmt: skip
    args = parser.parse_args()
    if args.quick:
        duration, ring_scales, grid_scales = 10.0, (0.5, 1.0), (1.0, 2.0)
        target_counts, grid_number, ds = (1, 2), 4, (2, 1)
    else:
        duration, ring_scales, grid_scales = 120.0, (0.6, 1.2, 2.4, 3.6, 5.0), (1.0, 2.0, 4.0, 6.0)
        target_counts, grid_number, ds = (1, 2, 4, 8, 16), 8, (8, 2)
    load = [os.getloadavg()[0]]
    tmp = Path(tempfile.mkdtemp(prefix="bench_scaling_"))
    grid = grid_net(tmp, grid_number)
    base = ["--duration", f"{duration:g}", "--seed", "1"]
    vehicles: dict[str, list[Point]] = {"ring_merge": [], f"grid {grid_number}x{grid_number}": []}
    for (net, label), scales in (
        (("ring_merge", "ring_merge"), ring_scales),
        ((str(grid), f"grid {grid_number}x{grid_number}"), grid_scales),
    ):
        for i, scale in enumerate(scales):
            profiled = i in (0, len(scales) - 1)
            args_ = ["--net", net, *base, "--scale", f"{scale:g}"]
            vehicles[label].append(measure(tmp, label, scale, args_, profiled))
    targets = []
    for i, n in enumerate(target_counts):
        args_ = ["--net", "ring_merge", *base, "--hazards", "100000", "--targets", str(n)]
        targets.append(measure(tmp, "targets", n, args_, i in (0, len(target_counts) - 1)))
    cores = len(os.sched_getaffinity(0))
    counts = sorted({1, 2, *([4] if cores >= 4 else []), *([cores] if cores > 2 else [])})
    workers = {w: dataset_rate(tmp, w, *ds) for w in counts if w <= cores}
    load.append(os.getloadavg()[0])
    shutil.rmtree(tmp, ignore_errors=True)

    lines = [
        "| net | scale | mean vehicles | ms/step | µs per vehicle-step |",
        "|---|---:|---:|---:|---:|",
    ]
    slopes = {}
    for net, points in vehicles.items():
        for p in points:
            lines.append(
                f"| {net} | {p.x:g} | {p.mean_vehicles:.0f} | {p.ms_per_step:.2f} | "
                f"{p.ms_per_step / max(p.mean_vehicles, 1) * 1e3:.0f} |"
            )
        slopes[net] = loglog_slope(
            [p.mean_vehicles for p in points], [p.ms_per_step for p in points]
        )
    t_lines = ["| targets | ms/step |", "|---:|---:|"]
    t_lines += [f"| {p.x:g} | {p.ms_per_step:.2f} |" for p in targets]
    w_lines = ["| workers | events/s | speed-up |", "|---:|---:|---:|"]
    w_lines += [f"| {w} | {r:.3f} | {r / workers[1]:.2f}x |" for w, r in workers.items()]
    fits = ", ".join(f"{net} {b:.2f}" for net, b in slopes.items())
    shared = (
        f"The machine was shared with other jobs (load average {load[0]:.1f} before, "
        f"{load[1]:.1f} after, on {os.cpu_count()} CPUs): times are upper bounds. "
        if args.shared or max(load) > 1.5
        else f"Load average {load[0]:.1f} before, {load[1]:.1f} after, on {os.cpu_count()} CPUs. "
    )
    body = (
        f"![step time against vehicles, targets and workers](scaling.png)\n\n"
        f"{duration:g} s simulated per run, seed 1, each run its own process pinned to one core; "
        "time per step from the run's stepping loop (`run.json`: wall time over steps). "
        + shared
        + "\n\n### Vehicles (free-flow recording)\n\n"
        + "\n".join(lines)
        + f"\n\nFitted exponent of ms/step against vehicles (1 = linear): {fits}.\n\n"
        "### Targets (hazard runs on ring_merge)\n\n"
        + "\n".join(t_lines)
        + "\n\n### Dataset generation against workers\n\n"
        f"`cosim dataset --nets ring_merge --events {ds[0]} --events-per-shard {ds[1]}`, "
        "pinned to as many cores as workers; events per second of the manifest's wall time.\n\n"
        + "\n".join(w_lines)
        + "\n\n### What dominates\n\n"
        "cProfile of the smallest and the largest run of each sweep, from the first step to "
        "the end of the loop (start-up and the final report left out): own time (tottime) "
        "summed per part.\n\n"
        + "\n".join(profile_table([p for ps in vehicles.values() for p in ps] + targets))
        + "\n"
    )
    print(body)
    if not args.no_doc:
        plot(vehicles, targets, workers)
        command = " ".join(["python -m tools.bench_scaling", *sys.argv[1:]])
        write_section("scaling", "How cost grows", command, body)
    else:
        print("(--no-doc: docs/ and docs/scaling.png untouched)")


if __name__ == "__main__":
    main()
