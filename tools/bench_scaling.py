"""How cost grows: step time against vehicles and targets, dataset throughput against workers.

    python -m tools.bench_scaling [--quick] [--no-doc]

- Vehicles: free-flow `cosim run` (recording every vehicle) on `ring_merge` and on a
  generated grid (SUMO's `netgenerate --grid`, random trips from `cosim run`), from about 50
  to 400 vehicles. On the ring, N circulating vehicles are inserted at standstill in the first
  seconds (`ring_routes`; the bundled demand inserts its circulating vehicles at speed and
  needs minutes to fill the ring beyond about 200), with the bundled ramp traffic; on the
  grid, the random trips' rate is swept with `--scale`.
- SUMO alone: the same SUMO command and demand stepped by libsumo with nothing else in the
  loop (`--sumo-child`), with and without the sublane model (`--lateral-resolution`), to
  tell SUMO's step from the rest of the loop and the sublane model from the rest of SUMO.
- Targets: hazard runs (`cosim run --hazards`) on `ring_merge` with 1 to 16 target vehicles
  over the same simulated time.
- Workers: `cosim dataset` of the same shards with 1 and 2 (and more, where there are cores)
  workers: events per wall-clock second and per CPU second.

Each measured run is its own process pinned to one core with `taskset` (the dataset runs get
`--workers` cores); time per step is the CPU time of the run's own stepping loop (`run.json`'s
`cpu_time`, the process's CPU seconds, SUMO included) over its steps, so that other jobs on
a shared core do not inflate it. At the smallest and the largest size of each sweep the same
run is repeated under cProfile, and its own time (tottime) is summed per part of the loop, to
name the part that dominates; the profiler runs from the first step to the end of the loop
(`--profile-child`), so start-up, imports and the final report are left out. Writes
docs/scaling.png and the `scaling` section of docs/benchmarks.md.

One module of about 500 lines, as one benchmark script: its measured children
(`--profile-child`, `--sumo-child`) are this same file run again in pinned processes, and the
sweeps, the plot and the section read one after the other as the run does them.
"""

from __future__ import annotations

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

from tools.benchdoc import DOC, benchmark_parser, this_command, write_section

PNG = DOC.parent / "scaling.png"
PARTS = (
    ("SUMO step", ("libsumo._libsumo.simulation_step",), ()),
    ("other libsumo calls", ("libsumo._libsumo.",), ()),
    ("frames (cosim.simulation)", (), ("cosim/simulation.py",)),
    ("recording (Arrow, Parquet)", (), ("cosim/trajectory_recorder.py", "pyarrow")),
    ("hazards, drivers, events", (), ("cosim/hazards.py", "cosim/drivers.py", "cosim/events.py",
                                      "cosim/frame_risk.py", "cosim/runner/hazard_run.py",
                                      "cosim/runner/targets.py", "cosim/runner/trigger.py",
                                      "cosim/runner/event_life.py",
                                      "cosim/runner/clearing.py")),
    ("risk", (), ("risk/",)),
    ("numpy", ("numpy",), ("numpy/",)),
)  # fmt: skip
"""Parts of a step: (name, substrings of the function name, of the file name)."""
GRID_NUMBER = 8
GRID_DURATION = 120.0  # s
GRID_SCALES = (1.25, 2.5, 5.0, 8.0, 11.0)
"""The grid's side and demand: random trips take a few minutes to cross it, so the mean
number of vehicles grows with the simulated time as well as the demand."""


@dataclass(frozen=True)
class Point:
    """One measured run."""

    label: str
    x: float
    ms_per_step: float
    mean_vehicles: float
    profile: dict[str, float] | None = None
    alone: dict[bool, tuple[float, float]] | None = None
    """SUMO alone, with (True) and without (False) the sublane model: (ms/step, vehicles)."""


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

    import cosim.runner.loop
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
    # The loop (free flow and hazards alike) ends by writing run.json.
    cosim.runner.loop.write_run_json = stop_before(cosim.runner.loop.write_run_json)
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


def measure(
    tmp: Path, label: str, x: float, args: list[str], profiled: bool, alone: bool = False
) -> Point:
    """One run of `cosim run ARGS` (and a profiled repeat, and SUMO alone, if asked)."""
    out = tmp / f"{label}-{x:g}".replace(" ", "_")
    s = cosim_run(out, args)
    shares = None
    if profiled:
        prof = tmp / f"{out.name}.prof"
        cosim_run(out.with_name(out.name + "-prof"), args, prof)
        shares = profile_shares(prof)
    sumo_alone = None
    if alone:
        doc = json.loads((out / "run.json").read_text())
        command = doc["sumo_command"]
        sumo_alone = {sub: sumo_alone_run(command, s["steps"], sub)[:2] for sub in (True, False)}
    ms = s["cpu_time"] / max(s["steps"], 1) * 1e3
    point = Point(label, x, ms, s.get("mean_vehicles", math.nan), shares, sumo_alone)
    extra = (
        "; SUMO alone {:.2f} ms/step ({:.0f} vehicles), without sublanes {:.2f} ({:.0f})".format(
            *sumo_alone[True], *sumo_alone[False]
        )
        if sumo_alone
        else ""
    )
    print(f"{label} x={x:g}: {point.mean_vehicles:.0f} vehicles, {ms:.2f} ms/step{extra}")
    sys.stdout.flush()
    return point


def without_sublanes(command: list[str]) -> list[str]:
    """SUMO options `command` without `--lateral-resolution` (SUMO's default: no sublanes)."""
    if "--lateral-resolution" not in command:
        raise ValueError("the command has no --lateral-resolution to take out")
    i = command.index("--lateral-resolution")
    return command[:i] + command[i + 2 :]


def sumo_alone_child(steps: int, options: list[str]) -> None:
    """Step SUMO `steps` times with libsumo and nothing else; print what it cost, as JSON.

    CPU ms per step, and vehicles: their mean over the steps and their number at the end.
    """
    import time

    import libsumo

    from cosim.simulation import sumo_binary

    libsumo.start([sumo_binary("sumo"), *options])
    vehicle_steps = 0
    t0 = time.process_time()
    for _ in range(steps):
        libsumo.simulationStep()
        vehicle_steps += libsumo.vehicle.getIDCount()
    cpu = time.process_time() - t0
    at_end = libsumo.vehicle.getIDCount()
    libsumo.close()
    result = {"ms_per_step": cpu / steps * 1e3, "mean_vehicles": vehicle_steps / steps}
    print(json.dumps({**result, "vehicles_at_end": at_end}))


def sumo_alone_run(options: list[str], steps: int, sublanes: bool) -> tuple[float, float, int]:
    """(CPU ms/step, mean vehicles, vehicles at the end) of SUMO alone, `sumo_alone_child`.

    `options`: the SUMO command without its binary; `sublanes` False drops the sublane model.
    """
    opts = options if sublanes else without_sublanes(options)
    cmd = [*pin(), sys.executable, "-m", "tools.bench_scaling", "--sumo-child", str(steps), *opts]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return float(result["ms_per_step"]), float(result["mean_vehicles"]), result["vehicles_at_end"]


def ring_routes(folder: Path, vehicles: int) -> Path:
    """ring_merge's demand with `vehicles` circulating vehicles instead of its own 50.

    They depart at standstill (`departSpeed="0"`) on free random places of the two long ring
    edges, in proportion to their length, during the first 10 s, so the ring holds them
    within seconds (inserted at speed, as the bundled demand does, a vehicle needs a gap of
    its speed times its headway, and above about 200 vehicles the ring fills over minutes).
    The bundled vehicle types, routes and ramp flows are kept.
    """
    import xml.etree.ElementTree as ET

    from cosim.nets import bundled
    from cosim.roads import RoadMap

    spec = bundled("ring_merge")
    tree = ET.parse(spec.route_files[0])
    root = tree.getroot()
    lanes = RoadMap(spec.net_file).lanes
    north_m, south_m = lanes["ring_1_0"].length, lanes["ring_2_0"].length  # the two long edges
    share = {"circ_north": north_m / (north_m + south_m)}
    share["circ_south"] = 1.0 - share["circ_north"]
    north = round(vehicles * share["circ_north"])
    for flow in root.findall("flow"):
        if flow.get("id") in share:
            n = north if flow.get("id") == "circ_north" else vehicles - north
            flow.set("number", str(n))
            flow.set("end", "10")
            flow.set("departSpeed", "0")
    path = folder / f"ring_merge.{vehicles}.rou.xml"
    tree.write(path, encoding="UTF-8", xml_declaration=True)
    return path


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


def dataset_rate(tmp: Path, workers: int, events: int, per_shard: int) -> tuple[float, float]:
    """`cosim dataset` with `workers` workers on as many cores: (events per second, per CPU s).

    Per second of the manifest's wall time, and per CPU second of all its processes.
    """
    import resource

    out = tmp / f"dataset-w{workers}"
    cmd = [
        *pin(workers), sys.executable, "-m", "cosim", "dataset", "--out", str(out),
        "--nets", "ring_merge", "--events", str(events), "--events-per-shard", str(per_shard),
        "--workers", str(workers), "--seed", "7",
    ]  # fmt: skip
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(cmd, check=True, capture_output=True)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    wall = float(json.loads((out / "manifest.json").read_text())["wall_time"])
    rate, cpu_rate = events / wall, events / cpu
    print(f"dataset, {workers} workers: {rate:.3f} events/s, {cpu_rate:.3f} per CPU s", flush=True)
    return rate, cpu_rate


def plot(
    vehicles: dict[str, list[Point]], targets: list[Point], workers: dict[int, tuple[float, float]]
) -> None:
    """The four panels of docs/scaling.png: one per net, targets, workers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    for ax, (net, points) in zip(axes.flat, vehicles.items(), strict=False):
        v = np.array([p.mean_vehicles for p in points])
        ms = np.array([p.ms_per_step for p in points])
        ax.plot(v, ms, "o-", color="C0", label="cosim run (whole loop)")
        ax.plot(
            v,
            ms[0] / v[0] * v,
            ":",
            color="C0",
            alpha=0.6,
            label="proportional to cosim's first point",
        )
        for sub, style, colour, name in (
            (True, "s--", "C1", "SUMO alone"),
            (False, "^-.", "C2", "SUMO alone, no sublanes"),
        ):
            alone = [p.alone[sub] for p in points if p.alone is not None]
            if alone:
                xy = [a[1] for a in alone], [a[0] for a in alone]
                ax.plot(*xy, style, color=colour, label=name)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xticks(v, [f"{x:.0f}" for x in v])
        ax.minorticks_off()
        ax.set(xlabel="mean vehicles in the net (log)", ylabel="CPU ms per step (log)",
               title=f"free-flow recording, {net}")  # fmt: skip
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[1, 0]
    ax.plot([p.x for p in targets], [p.ms_per_step for p in targets], "o-")
    ax.set(xlabel="targets", ylabel="CPU ms per step", title="hazard runs, ring_merge",
           ylim=(0, None))  # fmt: skip
    ax.set_xscale("log", base=2)
    ax.set_xticks([p.x for p in targets], [f"{p.x:g}" for p in targets])
    ax.minorticks_off()
    ax.grid(alpha=0.3)
    ax = axes[1, 1]
    n = sorted(workers)
    ax.plot(n, [workers[w][0] for w in n], "o-", label="events per wall-clock second")
    ax.plot(n, [workers[w][1] for w in n], "s--", label="events per CPU second")
    ax.plot(n, [workers[n[0]][0] * w / n[0] for w in n], ":", label="linear")
    ax.set(xlabel="workers (one core each)", ylabel="events per second",
           title="cosim dataset", xticks=n, ylim=(0, None))  # fmt: skip
    if len(n) == 1:
        ax.set_title("cosim dataset (one free core: one worker measured)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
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
    if sys.argv[1:2] == ["--sumo-child"]:
        sumo_alone_child(int(sys.argv[2]), sys.argv[3:])
        return
    parser = benchmark_parser(__doc__, figures=False)
    parser.add_argument("--quick", action="store_true", help="tiny sizes (a smoke test)")
    parser.add_argument("--shared", action="store_true",
                        help="say in the doc that other jobs shared the machine")  # fmt: skip
    args = parser.parse_args()
    if args.quick:
        ring_duration, ring_counts, grid_duration, grid_scales = 10.0, (20, 40), 10.0, (1.0, 2.0)
        duration, target_counts, grid_number, ds = 10.0, (1, 2), 4, (2, 1)
    else:
        ring_duration, ring_counts = 60.0, (50, 100, 200, 300, 400)
        grid_duration, grid_scales = GRID_DURATION, GRID_SCALES
        duration, target_counts, grid_number, ds = 120.0, (1, 2, 4, 8, 16), GRID_NUMBER, (8, 2)
    load = [os.getloadavg()[0]]
    tmp = Path(tempfile.mkdtemp(prefix="bench_scaling_"))
    grid = grid_net(tmp, grid_number)
    grid_label = f"grid {grid_number}x{grid_number}"
    seed = ["--seed", "1"]
    vehicles: dict[str, list[Point]] = {"ring_merge": [], grid_label: []}
    for i, n in enumerate(ring_counts):
        args_ = ["--net", "ring_merge", "--routes", str(ring_routes(tmp, n)),
                 "--duration", f"{ring_duration:g}", *seed]  # fmt: skip
        profiled = i in (0, len(ring_counts) - 1)
        vehicles["ring_merge"].append(measure(tmp, "ring_merge", n, args_, profiled, alone=True))
    for i, scale in enumerate(grid_scales):
        args_ = ["--net", str(grid), "--duration", f"{grid_duration:g}", *seed,
                 "--scale", f"{scale:g}"]  # fmt: skip
        ends = i in (0, len(grid_scales) - 1)  # SUMO alone too, there only: it stays linear
        vehicles[grid_label].append(measure(tmp, grid_label, scale, args_, ends, alone=ends))
    targets = []
    for i, n in enumerate(target_counts):
        args_ = ["--net", "ring_merge", "--duration", f"{duration:g}", *seed,
                 "--hazards", "100000", "--targets", str(n), "--predictor", "none"]  # fmt: skip
        targets.append(measure(tmp, "targets", n, args_, i in (0, len(target_counts) - 1)))
    cores = len(os.sched_getaffinity(0))
    counts = sorted({1, 2, *([4] if cores >= 4 else []), *([cores] if cores > 2 else [])})
    workers = {w: dataset_rate(tmp, w, *ds) for w in counts if w <= cores}
    load.append(os.getloadavg()[0])
    shutil.rmtree(tmp, ignore_errors=True)

    lines = [
        "| net | demand | mean vehicles | ms/step | µs per vehicle-step | SUMO alone ms/step "
        "(vehicles) | SUMO alone, no sublanes ms/step (vehicles) |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    slopes = {}
    for net, points in vehicles.items():
        for p in points:
            demand = f"{p.x:g} circulating" if net == "ring_merge" else f"--scale {p.x:g}"
            alone = [
                f"{p.alone[sub][0]:.2f} ({p.alone[sub][1]:.0f})" if p.alone else "-"
                for sub in (True, False)
            ]
            lines.append(
                f"| {net} | {demand} | {p.mean_vehicles:.0f} | {p.ms_per_step:.2f} | "
                f"{p.ms_per_step / max(p.mean_vehicles, 1) * 1e3:.0f} | {alone[0]} | {alone[1]} |"
            )
        slopes[net] = [
            loglog_slope([p.mean_vehicles for p in points], [p.ms_per_step for p in points])
        ] + [
            loglog_slope(
                [p.alone[sub][1] for p in points if p.alone],
                [p.alone[sub][0] for p in points if p.alone],
            )
            for sub in (True, False)
        ]
    t_lines = ["| targets | ms/step |", "|---:|---:|"]
    t_lines += [f"| {p.x:g} | {p.ms_per_step:.2f} |" for p in targets]
    w_lines = ["| workers | events/s (wall) | speed-up | events per CPU second |",
               "|---:|---:|---:|---:|"]  # fmt: skip
    w_lines += [
        f"| {w} | {r:.3f} | {r / workers[1][0]:.2f}x | {c:.3f} |" for w, (r, c) in workers.items()
    ]
    fits = "; ".join(
        f"{net}: cosim run {b[0]:.2f}, SUMO alone {b[1]:.2f}, SUMO alone without sublanes "
        f"{b[2]:.2f}"
        for net, b in slopes.items()
    )
    shared = (
        f"The machine was shared with other jobs (load average {load[0]:.1f} before, "
        f"{load[1]:.1f} after, on {os.cpu_count()} CPUs): CPU times are little affected, "
        "wall-clock rates are lower bounds. "
        if args.shared or max(load) > 1.5
        else f"Load average {load[0]:.1f} before, {load[1]:.1f} after, on {os.cpu_count()} CPUs. "
    )
    one_core = (
        "Only one core was free to this benchmark, so only one worker was measured. "
        if cores < 2
        else ""
    )
    body = (
        "![CPU time per step against vehicles, targets and workers](scaling.png)\n\n"
        "Seed 1, each run its own process pinned to one core; time per step is CPU time: the "
        "stepping loop's process CPU seconds (`run.json`'s `cpu_time`, SUMO included, libsumo "
        "running in the process) over its steps. "
        + shared
        + "\n\n### Vehicles (free-flow recording)\n\n"
        f"`ring_merge`: {ring_duration:g} s simulated, N circulating vehicles inserted at "
        "standstill in the first 10 s plus the bundled ramp traffic (`ring_routes`). "
        f"{grid_label}: SUMO's `netgenerate --grid` (200 m blocks, 2 lanes each way, traffic "
        f"lights), {grid_duration:g} s simulated, random trips at `--scale` times one per "
        "1.5 s. SUMO alone: the same SUMO command stepped by libsumo with nothing else in the "
        "loop (a vehicle count per step), with and without `--lateral-resolution 0.8`; its "
        "vehicles differ a little from the cosim run's where the sublane model changes the "
        "insertions.\n\n"
        + "\n".join(lines)
        + f"\n\nFitted exponent of ms/step against vehicles (1 = linear): {fits}.\n\n"
        f"### Targets (hazard runs on ring_merge, `--predictor none`, {duration:g} s)\n\n"
        + "\n".join(t_lines)
        + "\n\n### Dataset generation against workers\n\n"
        f"`cosim dataset --nets ring_merge --events {ds[0]} --events-per-shard {ds[1]}`, "
        "pinned to as many cores as workers; events per second of the manifest's wall time, "
        "and per CPU second of all its processes. "
        + one_core
        + "\n\n"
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
        command = this_command("tools.bench_scaling")
        write_section("scaling", "How cost grows", command, body)
    else:
        print("(--no-doc: docs/ and docs/scaling.png untouched)")


if __name__ == "__main__":
    main()
