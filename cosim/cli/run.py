"""`cosim run` and `cosim record`: one simulation into a run folder, and a Rerun recording.

The two commands take the same options, declared once in `cosim.cli.run_options`, which also
turns them into the run's config. SUMO (libsumo) loads only once a run starts, torch only for
a learned predictor, rerun only for a recording. The simulation is called in `_run_free` and
`_run_hazards`.
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, TypeVar

import typer

from cosim import nets as netlib
from cosim.cli.common import console, err_console, fail, progress_bar, stopped
from cosim.cli.run_options import RunOptions, free_flow_config, hazard_run_config, run_options
from cosim.output_folder import published_path

if TYPE_CHECKING:
    from cosim.assist import AssistChoice
    from cosim.online_prediction import PredictionLoop, PredictorChoice
    from cosim.rerun_recording import RerunRecording
    from cosim.runner.loop import LoopSummary, RunKind
    from cosim.runner.observer import RunObserver

S = TypeVar("S", bound="LoopSummary")

# The options of one command only.
RunOutOpt = Annotated[Path | None, typer.Option(help="Output folder (default: runs/NET-seedN).")]
RecordingOpt = Annotated[
    Path | None, typer.Option(help="The Rerun recording (default: runs/NET-seedN.rrd).")
]
TablesOpt = Annotated[Path | None, typer.Option(help="Also keep the run's tables in this folder.")]


@run_options
def run_command(opts: RunOptions, out: RunOutOpt = None) -> None:
    """Simulate a network at 20 Hz and record it.

    With --hazards N: hazards strike the targets until N safety-critical events are recorded
    (events, tracks, lanes, run.json), then a Table II-style summary is printed. The predictor
    predicts the targets in the loop; how it did (minADE/minFDE at the onsets, collision
    warnings) is printed and saved in run.json. Without: every vehicle is recorded
    (trajectories, lanes, run.json).
    """
    _execute(opts, out, None)


@run_options
def record_command(opts: RunOptions, out: RecordingOpt = None, tables: TablesOpt = None) -> None:
    """`cosim run`, and everything logged to a Rerun recording (replay: `cosim view FILE`).

    The recording holds the lanes, every vehicle's footprint and trail, each target's
    predicted modes, its risk and predicted risk, its neighbours' risk, and the events, on the
    timelines `step` and `sim_time`, with a default layout embedded.
    """
    from cosim.output_folder import OutputError

    spec = _resolve_net(opts.net, opts.routes)
    rrd = out if out is not None else Path("runs") / f"{spec.name}-seed{opts.seed}.rrd"
    try:
        _check_recording_path(rrd, opts.overwrite)
    except OutputError as err:
        fail(str(err), code=2)
    if tables is not None:
        _execute(opts, tables, rrd)
        return
    with tempfile.TemporaryDirectory(prefix="cosim-record-") as tmp:
        _execute(opts, Path(tmp), rrd)


def _resolve_net(net: str, routes: Path | None) -> netlib.NetSpec:
    try:
        spec = netlib.resolve(net)
        if routes is not None:
            spec = netlib.with_routes(spec, routes)
    except netlib.NetError as err:
        # An unknown bundled name is a usage error (2); a broken file is a data error (1).
        fail(str(err), code=1 if ("/" in net or net.endswith(".xml")) else 2)
    return spec


def _check_recording_path(rrd: Path, overwrite: bool) -> None:
    """Refuse a recording path that exists (unless `overwrite`) or cannot be written."""
    from cosim.output_folder import OutputError

    if rrd.is_dir():
        raise OutputError(f"{rrd}: is a folder, not a recording file")
    if rrd.exists() and not overwrite:
        raise OutputError(f"{rrd}: exists (use --overwrite to replace it)")
    try:
        rrd.parent.mkdir(parents=True, exist_ok=True)
        probe = rrd.with_name(f".{rrd.name}.write-test")
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise OutputError(f"{rrd}: cannot write there ({err.strerror})") from err


def _exporting(path: Path) -> None:
    """Say that the predictor's graph is being exported (once per checkpoint)."""
    err_console.print(
        f"exporting the predictor for ONNX Runtime to {path} (once per checkpoint, half a "
        "minute; --runtime torch skips it)",
        highlight=False,
    )


def _execute(opts: RunOptions, out: Path | None, rrd: Path | None) -> None:
    """`cosim run` with `opts` into the folder `out`, and a Rerun recording if `rrd`.

    The run is written into a hidden folder beside `out` and put in place once its files are
    saved, a run stopped by a signal included (`cosim.output_folder.OutputFolder`): a run that
    fails, or is killed, leaves `out` as it was. With --overwrite, files in `out` that are not
    a run's are kept.
    """
    from cosim.bounds import BoundsError, check_duration
    from cosim.output_folder import OutputError, OutputFolder
    from cosim.runner.output import is_run_file

    try:
        check_duration(opts.duration)
    except BoundsError as err:
        fail(str(err), code=2)
    spec = _resolve_net(opts.net, opts.routes)
    out_dir = out if out is not None else Path("runs") / f"{spec.name}-seed{opts.seed}"
    if spec.route_files:
        _check_bounds(spec, opts, out_dir)  # before any folder is made, or torch loaded
    choice = None
    # `--predictor none` (dataset shards) needs no predictor: cosim.online_prediction, which
    # imports torch (about 2 s of CPU a process), is then not imported at all.
    if opts.hazards is not None and opts.predictor != "none":
        from cosim.online_prediction import choose_predictor

        try:
            choice = choose_predictor(
                opts.predictor, runtime=opts.runtime.value, on_export=_exporting
            )
        except ValueError as err:
            fail(f"--predictor: {err}")
        if choice.warning is not None:
            err_console.print(f"[bold yellow]warning:[/] {choice.warning}", highlight=False)
    assist = _choose_assist(opts)
    command = "cosim record" if rrd is not None else "cosim run"
    folder = OutputFolder(
        out_dir, opts.overwrite, ("a run", lambda p: True), command,
        carry=lambda entry: not is_run_file(entry),  # --overwrite replaces the run's files
    )  # fmt: skip
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(folder)
        except OutputError as err:
            fail(str(err), code=2)
        interrupted, shortfall = _simulate_into(spec, folder.tmp, opts, choice, rrd, assist)
        folder.publish()
    if interrupted:
        saved = f"{out_dir} and {rrd}" if rrd is not None else str(out_dir)
        stopped(f"what was simulated until then is saved in {saved}")
    if shortfall is not None:
        fail(shortfall)


def _check_bounds(spec: netlib.NetSpec, opts: RunOptions, out_dir: Path) -> None:
    """Refuse a run that cannot fit this machine (`cosim.bounds.check_run`), exit 2."""
    from cosim.bounds import BoundsError, check_run

    try:
        check_run(
            spec.name, spec.route_files, opts.scale, opts.duration, opts.hazards, out_dir.parent
        )
    except BoundsError as err:
        fail(str(err), code=2)


def _simulate_into(
    spec: netlib.NetSpec,
    run_dir: Path,
    opts: RunOptions,
    choice: PredictorChoice | None,
    rrd: Path | None,
    assist: AssistChoice | None,
) -> tuple[bool, str | None]:
    """Simulate into the new folder `run_dir`: (stopped by a signal, shortfall or None).

    Every failure is one `error:` line (`fail`); a recording is published here.
    """
    from cosim.simulation import SimulationError

    if not spec.route_files:
        try:
            spec = netlib.generate_routes(spec, run_dir, opts.duration or 3600.0, opts.seed)
        except netlib.NetError as err:
            fail(str(err))
        except OSError as err:  # a full disk while randomTrips writes
            fail(f"{published_path(run_dir)}: could not generate traffic ({err})")
        _check_bounds(spec, opts, run_dir)
        console.print(
            f"Generated background traffic: {spec.route_files[0].name} (in the run folder)",
            highlight=False,
        )
    recording = None
    try:
        if rrd is not None:
            from cosim.lanes import lanes_table
            from cosim.rerun_recording import RerunRecording

            recording = RerunRecording(
                rrd, f"{spec.name}-seed{opts.seed}", lanes_table(spec.net_file, spec.name)
            )
        if opts.hazards is not None:
            interrupted, shortfall = _run_hazards(spec, run_dir, opts, choice, recording, assist)
        else:
            interrupted, shortfall = _run_free(spec, run_dir, opts, recording), None
    except SimulationError as err:
        if recording is not None:
            recording.discard()
        fail(str(err))
    except OSError as err:  # a full disk: nothing replaces the earlier run
        if recording is not None:
            recording.discard()
        fail(f"{published_path(run_dir)}: could not write the run ({err}); nothing replaced")
    except KeyboardInterrupt:
        # Stopped outside the simulation loop (which saves what it recorded): before it
        # began, or while saving at its end. A recording not yet published is not kept.
        if recording is not None:
            recording.discard()
        raise
    if recording is not None:
        try:
            recording.publish()
        except OSError as err:
            fail(str(err))
        console.print(f"Recording -> {rrd} (replay: cosim view {rrd})", highlight=False)
    return interrupted, shortfall


def _choose_assist(opts: RunOptions) -> AssistChoice | None:
    """`--assist` resolved (a checkpoint loaded) before anything is simulated."""
    if opts.assist == "none":
        return None
    if opts.hazards is None:
        fail("--assist needs --hazards: the assist brakes the targets", code=2)
    from cosim.assist import choose_assist

    try:
        return choose_assist(opts.assist)
    except ValueError as err:
        fail(f"--assist: {err}", code=2)


def _simulate_in_a_bar(
    kind: RunKind[S],
    label: str,
    out_dir: Path,
    observer: RunObserver | None,
    total: float,
    count: str,
    step: Callable[[int, float, float], tuple[float, str]],
    done: Callable[[S], float],
) -> S:
    """`simulate` `kind` into `out_dir` under a progress line `label`; its summary.

    The line shows `count` (a rich format) of `total`; `step(events, sim_s, wall_s)` gives the
    bar's (completed, detail) as the run goes, `done(summary)` its completed at the end.
    """
    from cosim.runner.loop import simulate

    with progress_bar(label, total, count, "{task.fields[status]}", status="") as bar:

        def progress(events: int, sim_s: float, wall_s: float) -> None:
            completed, detail = step(events, sim_s, wall_s)
            bar.update(completed=completed, status=detail)

        summary = simulate(kind, out_dir, observer, progress)
        bar.update(completed=done(summary))
    return summary


def _run_free(
    spec: netlib.NetSpec, out_dir: Path, opts: RunOptions, recording: RerunRecording | None
) -> bool:
    """A free-flow run; True if it was stopped by a signal (what it recorded is saved)."""
    from cosim.runner.free_flow import FreeFlowRun

    config = free_flow_config(opts)
    observer = None
    if recording is not None:
        from cosim.predict_and_record import InLoop

        observer = InLoop(None, recording)

    summary = _simulate_in_a_bar(
        FreeFlowRun(spec, config), spec.name, out_dir, observer,
        config.duration, "{task.completed:>7.1f}/{task.total:.0f} s simulated",
        lambda events, sim_s, wall_s: (sim_s, f"{sim_s / max(wall_s, 1e-9):.1f}x real time"),
        lambda summary: summary.simulated_time,
    )  # fmt: skip
    console.print(
        f"{'Interrupted: saved' if summary.interrupted else 'Recorded'} "
        f"{summary.simulated_time:.1f} s of {spec.name} ({summary.vehicles_seen} vehicles, "
        f"{summary.rows} rows) in {summary.wall_time:.1f} s, "
        f"{summary.real_time_factor:.1f}x real time -> {published_path(out_dir)}",
        highlight=False,
    )
    return summary.interrupted


def _run_hazards(
    spec: netlib.NetSpec,
    out_dir: Path,
    opts: RunOptions,
    choice: PredictorChoice | None,
    recording: RerunRecording | None,
    assist: AssistChoice | None = None,
) -> tuple[bool, str | None]:
    """A hazard run: (stopped by a signal, why it recorded fewer events than asked or None).

    `choice` None is `--predictor none` (nothing predicted). Stopped, it has saved the events
    it finished.
    """
    from cosim.runner.hazard_run import HazardRun
    from cosim.runner.hazard_state import table_ii

    assert opts.hazards is not None
    config = hazard_run_config(opts)
    prediction: PredictionLoop | None = None
    if choice is not None and choice.model is not None:
        from cosim.lanes import lanes_table
        from cosim.online_prediction import PredictionLoop

        lanes = lanes_table(spec.net_file, spec.name)
        prediction = PredictionLoop(choice, lanes, opts.predict_every)
    observer = None
    if prediction is not None or recording is not None:
        from cosim.predict_and_record import InLoop  # imports rerun: only when watched

        observer = InLoop(prediction, recording)
    summary = _simulate_in_a_bar(
        HazardRun(spec, config, assist), spec.name, out_dir, observer,
        opts.hazards, "{task.completed:>5.0f}/{task.total:.0f} events",
        lambda events, sim_s, wall_s: (
            events, f"{sim_s:7.0f} s simulated, {sim_s / max(wall_s, 1e-9):5.1f}x real time"
        ),
        lambda summary: summary.events,
    )  # fmt: skip
    console.print(table_ii(summary), highlight=False)
    console.print(
        f"{summary.events} events in {summary.simulated_time:.0f} s simulated, "
        f"{summary.wall_time:.1f} s wall ({summary.real_time_factor:.1f}x real time, "
        f"{summary.events_per_hour:.0f} events/hour); {summary.aborted_hazards} hazards dropped "
        f"(no onset within the timeout, or a vehicle left mid-event) -> {published_path(out_dir)}",
        highlight=False,
    )
    if prediction is not None:
        console.print(prediction.metrics.summary(), highlight=False)
    if summary.interrupted or summary.events >= opts.hazards:
        return summary.interrupted, None
    return (
        False,
        f"stopped after {summary.events} of {opts.hazards} events: {summary.stopped_reason}",
    )
