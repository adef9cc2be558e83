"""The `cosim` command line."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, NoReturn

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from cosim import nets as netlib
from cosim.run import OutputError, RunConfig, prepare_output, run

app = typer.Typer(
    help="Safety-critical trajectory data from SUMO, and a risk-aware predictor in the loop.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
err_console = Console(stderr=True)
console = Console()


def fail(message: str, code: int = 1) -> NoReturn:
    """Print a one-line error to stderr and exit with `code` (2 = usage error)."""
    err_console.print(f"[bold red]error:[/] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


@app.command("nets")
def nets_command() -> None:
    """List the bundled networks with their descriptions."""
    for name in netlib.bundled_names():
        console.print(f"[bold]{name:<20}[/] {netlib.bundled(name).description}", highlight=False)


def _resolve_net(net: str, routes: Path | None) -> netlib.NetSpec:
    try:
        spec = netlib.resolve(net)
        if routes is not None:
            spec = netlib.with_routes(spec, routes)
    except netlib.NetError as err:
        # An unknown bundled name is a usage error (2); a broken file is a data error (1).
        fail(str(err), code=1 if ("/" in net or net.endswith(".xml")) else 2)
    return spec


@app.command("run")
def run_command(
    net: Annotated[
        str, typer.Option(help="Bundled network name (see `cosim nets`) or a .net.xml path.")
    ],
    hazards: Annotated[
        int | None,
        typer.Option(help="Record this many hazard events (else a free-flow recording).", min=1),
    ] = None,
    targets: Annotated[int, typer.Option(help="Target vehicles whose drivers react.", min=1)] = 4,
    first_event_id: Annotated[
        int, typer.Option(help="With --hazards: number events from here.", min=0, hidden=True)
    ] = 0,
    no_hazard_timeout: Annotated[
        float,
        typer.Option(
            help="With --hazards: give up after this many simulated s without one.", min=1.0
        ),
    ] = 600.0,
    duration: Annotated[
        float | None,
        typer.Option(
            help="Simulated seconds [free flow: 600; with --hazards: an upper limit].", min=0.05
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="SUMO seed: the same seed gives the same run.")] = 0,
    scale: Annotated[
        float, typer.Option(help="Background traffic density multiplier.", min=0.0)
    ] = 1.0,
    out: Annotated[
        Path | None, typer.Option(help="Output folder [default: runs/NET-seedN].")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option(help="Replace the run files in a non-empty --out.")
    ] = False,
    routes: Annotated[
        Path | None, typer.Option(help="Your own route file (default: bundled or generated).")
    ] = None,
    backend: Annotated[str, typer.Option(help="libsumo (in-process) or traci.")] = "libsumo",
    gui: Annotated[bool, typer.Option(help="Watch in sumo-gui (uses TraCI).")] = False,
) -> None:
    """Simulate a network at 20 Hz and record it.

    With --hazards N: hazards strike the targets until N safety-critical events are recorded
    (events, tracks, lanes, run.json), then a Table II-style summary is printed. Without: every
    vehicle is recorded (trajectories, lanes, run.json).
    """
    if backend not in ("libsumo", "traci"):
        fail(f"unknown backend {backend!r}: use libsumo or traci", code=2)
    spec = _resolve_net(net, routes)
    out_dir = out if out is not None else Path("runs") / f"{spec.name}-seed{seed}"
    try:
        prepare_output(out_dir, overwrite)
    except OutputError as err:
        fail(str(err), code=2)
    if not spec.route_files:
        try:
            spec = netlib.generate_routes(spec, out_dir, duration or 3600.0, seed)
        except netlib.NetError as err:
            fail(str(err))
        console.print(f"Generated background traffic: {spec.route_files[0]}", highlight=False)
    if hazards is not None:
        _run_hazards(
            spec,
            out_dir,
            hazards,
            targets,
            duration,
            seed,
            scale,
            backend,
            gui,
            no_hazard_timeout,
            first_event_id,
        )
        return
    duration = 600.0 if duration is None else duration
    config = RunConfig(
        duration=duration,
        seed=seed,
        scale=scale,
        backend="traci" if gui else backend,  # type: ignore[arg-type]
        gui=gui,
    )
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:>7.1f}/{task.total:.0f} s simulated"),
        TextColumn("{task.fields[rtf]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=err_console, transient=False) as bar:
        task = bar.add_task(spec.name, total=duration, rtf="")

        def progress(sim_s: float, wall_s: float) -> None:
            bar.update(task, completed=sim_s, rtf=f"{sim_s / max(wall_s, 1e-9):.1f}x real time")

        summary = run(spec, config, out_dir, progress=progress)
        bar.update(task, completed=summary.simulated_time)
    console.print(
        f"{'Interrupted: saved' if summary.interrupted else 'Recorded'} "
        f"{summary.simulated_time:.1f} s of {spec.name} ({summary.vehicles_seen} vehicles, "
        f"{summary.rows} rows) in {summary.wall_time:.1f} s, "
        f"{summary.real_time_factor:.1f}x real time -> {out_dir}",
        highlight=False,
    )
    if summary.interrupted:
        raise typer.Exit(130)


def _run_hazards(
    spec: netlib.NetSpec,
    out_dir: Path,
    hazards: int,
    targets: int,
    duration: float | None,
    seed: int,
    scale: float,
    backend: str,
    gui: bool,
    no_hazard_timeout: float,
    first_event_id: int,
) -> None:
    from dataclasses import replace

    from cosim.hazards import HazardParams
    from cosim.scenario import HazardRunConfig, HazardRunner, table_ii

    config = HazardRunConfig(
        hazards=hazards,
        targets=targets,
        max_time=duration or 0.0,
        hazard=replace(HazardParams(), no_hazard_timeout=no_hazard_timeout),
        first_event_id=first_event_id,
        seed=seed,
        scale=scale,
        backend="traci" if gui else backend,  # type: ignore[arg-type]
        gui=gui,
    )
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:>5.0f}/{task.total:.0f} events"),
        TextColumn("{task.fields[sim]}"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=err_console, transient=False) as bar:
        task = bar.add_task(spec.name, total=hazards, sim="")

        def progress(events: int, sim_s: float, wall_s: float) -> None:
            rtf = sim_s / max(wall_s, 1e-9)
            bar.update(
                task, completed=events, sim=f"{sim_s:7.0f} s simulated, {rtf:5.1f}x real time"
            )

        summary = HazardRunner(spec, config, out_dir, progress=progress).run()
        bar.update(task, completed=summary.events)
    console.print(table_ii(summary), highlight=False)
    console.print(
        f"{summary.events} events in {summary.simulated_time:.0f} s simulated, "
        f"{summary.wall_time:.1f} s wall ({summary.real_time_factor:.1f}x real time, "
        f"{summary.events_per_hour:.0f} events/hour); {summary.aborted_hazards} hazards dropped "
        f"(no onset within the timeout, or a vehicle left mid-event) -> {out_dir}",
        highlight=False,
    )
    if summary.interrupted:
        raise typer.Exit(130)
    if summary.events < hazards:
        fail(f"stopped after {summary.events} of {hazards} events: {summary.stopped_reason}")


@app.command("dataset")
def dataset_command(
    out: Annotated[Path, typer.Option(help="Dataset folder (shards + manifest.json).")],
    events: Annotated[int, typer.Option(help="Events in the whole dataset.", min=1)],
    nets: Annotated[
        str, typer.Option(help="Comma-separated bundled networks, taken in turn per shard.")
    ] = "ring_merge,highway_merge,curved_road,urban_intersection",
    workers: Annotated[
        int | None,
        typer.Option(help="Shards at once [local: 2; ray: the cluster's CPUs].", min=1),
    ] = None,
    seed: Annotated[int, typer.Option(help="Base seed; shard seeds derive from it.")] = 0,
    events_per_shard: Annotated[int, typer.Option(help="Events per shard (run).", min=1)] = 200,
    targets: Annotated[
        int, typer.Option(help="Target vehicles per run (more: faster generation).", min=1)
    ] = 8,
    holdout_net: Annotated[
        str | None, typer.Option(help="Keep this network's events out of train/val/test.")
    ] = None,
    backend: Annotated[
        str, typer.Option(help="local (processes here) or ray (a Ray cluster; the cluster extra).")
    ] = "local",
    address: Annotated[
        str | None,
        typer.Option(help="With ray: the cluster [default: RAY_ADDRESS, else a local instance]."),
    ] = None,
) -> None:
    """Generate a dataset: hazard runs in parallel processes, one shard each, a manifest.

    Rerun with the same arguments to finish an interrupted dataset: complete shards are kept.
    The dataset is the same whichever backend and worker count made it.
    """
    from cosim.dataset import BACKENDS, build

    if backend not in BACKENDS:
        fail(f"unknown backend {backend!r}: use {' or '.join(BACKENDS)}", 2)

    names = [n.strip() for n in nets.split(",") if n.strip()]
    for name in names:
        if name not in netlib.bundled_names():
            fail(f"unknown network {name!r}; bundled: {', '.join(netlib.bundled_names())}", 2)
    if holdout_net is not None and holdout_net not in names:
        fail(f"--holdout-net {holdout_net!r} is not one of --nets", 2)
    columns = (
        TextColumn("[bold]dataset"),
        BarColumn(),
        TextColumn("{task.completed:>6.0f}/{task.total:.0f} events"),
        TextColumn("{task.fields[running]} shards running"),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=err_console, transient=False) as bar:
        task = bar.add_task("dataset", total=events, running=0)

        def progress(done: int, running: int) -> None:
            bar.update(task, completed=done, running=running)

        try:
            manifest = build(
                out, names, events, workers, seed, events_per_shard, holdout_net, progress,
                targets, backend, address,
            )  # fmt: skip
        except RuntimeError as err:
            fail(str(err))
    split, shards = manifest["split"], manifest["shards"]
    assert isinstance(split, dict) and isinstance(shards, list)
    console.print(
        f"{events} events in {len(shards)} shards -> {out}/manifest.json; split: "
        + ", ".join(f"{k} {len(v)}" for k, v in split.items()),
        highlight=False,
    )


@app.command("train")
def train_command(
    data: Annotated[Path, typer.Option(help="Dataset folder (manifest.json) or a run folder.")],
    out: Annotated[Path, typer.Option(help="Where the checkpoints go.")],
    model: Annotated[str, typer.Option(help="risk_aware, risk_aware_4rq, mtr, lstm or gru.")] = (
        "risk_aware"
    ),
    config: Annotated[str, typer.Option(help="small (CPU) or paper (GPU).")] = "small",
    epochs: Annotated[int, typer.Option(help="Epochs in total.", min=1)] = 20,
    seed: Annotated[int, typer.Option(help="Seed of shuffling and initialisation.")] = 0,
    lr: Annotated[float, typer.Option(help="AdamW learning rate.", min=0.0)] = 1e-4,
    batch_size: Annotated[int, typer.Option(help="Samples per step.", min=1)] = 32,
    resume: Annotated[bool, typer.Option(help="Continue from OUT's last checkpoint.")] = False,
    threads: Annotated[int, typer.Option(help="CPU threads for torch.", min=1)] = 1,
    before_onset: Annotated[
        str,
        typer.Option(
            help="Extra training samples per event, this many frames (20 Hz) before the onset, "
            "comma-separated (e.g. 20,40); validation stays at the onset."
        ),
    ] = "",
) -> None:
    """Train a trajectory predictor on recorded events (best and last checkpoints in --out).

    Under `torchrun` (`torchrun --nproc_per_node 2 -m cosim train ...`) it trains with
    DistributedDataParallel; --batch-size is then the global batch, and only rank 0 reports.
    """
    import os

    import torch

    from predictor.train import Progress as TrainProgress
    from predictor.train import train

    torch.set_num_threads(threads)
    try:
        extra = [int(f) for f in before_onset.split(",") if f.strip()]
    except ValueError:
        fail(f"--before-onset {before_onset!r}: expected comma-separated frame counts", 2)
    if not data.exists():
        fail(f"{data}: no such dataset or run folder", 2)
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("epoch {task.fields[epoch]}"),
        TextColumn("{task.fields[terms]}"),
        TimeElapsedColumn(),
    )
    reporting = int(os.environ.get("RANK", "0")) == 0  # under torchrun, rank 0 speaks
    with Progress(*columns, console=err_console, transient=False, disable=not reporting) as bar:
        task = bar.add_task(model, total=epochs, epoch="", terms="")

        def progress(p: TrainProgress) -> None:
            terms = " ".join(f"{k} {v:.3g}" for k, v in list(p.terms.items())[:4])
            if p.val is not None:
                k6 = p.val.get("k=6", {})
                all_ = k6.get("all", k6) if isinstance(k6, dict) else {}
                terms = " ".join(
                    f"val {k} {float(v):.2f}"
                    for k, v in all_.items()
                    if k in ("minADE", "minFDE") and isinstance(v, int | float)
                )
            bar.update(
                task,
                completed=p.epoch + (p.step / max(p.steps, 1) if p.val is None else 1),
                epoch=f"{p.epoch + 1}/{p.epochs}",
                terms=terms,
            )

        try:
            result = train(
                data, model, config, out, epochs, seed, lr=lr, batch_size=batch_size,
                resume=resume, before_onset=extra, on_progress=progress,
            )  # fmt: skip
        except (ValueError, FileNotFoundError) as err:
            fail(str(err))
    if not reporting:
        return
    console.print(
        f"best epoch {result.best_epoch + 1}: val {result.best_metric:.2f} -> {result.best}",
        highlight=False,
    )


def main() -> None:
    """Entry point for `python -m cosim`."""
    app(prog_name="cosim")


if __name__ == "__main__":
    main()
