"""The options `cosim run` and `cosim record` share, declared once, and the run they ask for.

`RunOptions` holds them as one value; `run_options` makes a command's typer signature from its
fields; `free_flow_config` and `hazard_run_config` turn them into the run's frozen config
(`cosim.runner.config`). Nothing here loads SUMO.
"""

from __future__ import annotations

import functools
import inspect
import typing
from collections.abc import Callable
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cosim.cli.choices import (
    DEFAULT_POPULATION,
    DEFAULT_RUNTIME_CHOICE,
    Drivers,
    Runtime,
    SumoBackend,
    choice_option,
)

if TYPE_CHECKING:
    from cosim.runner.config import HazardRunConfig, RunConfig

NetOpt = Annotated[
    str, typer.Option(help="Bundled network name (see `cosim nets`) or a .net.xml path.")
]
HazardsOpt = Annotated[
    int | None,
    typer.Option(help="Record this many hazard events (else a free-flow recording).", min=1),
]
TargetsOpt = Annotated[int, typer.Option(help="Target vehicles whose drivers react.", min=1)]
FirstEventOpt = Annotated[
    int, typer.Option(help="With --hazards: number events from here.", min=0, hidden=True)
]
TimeoutOpt = Annotated[
    float,
    typer.Option(help="With --hazards: give up after this many simulated s without one.", min=1.0),
]
DurationOpt = Annotated[
    float | None,
    typer.Option(
        help="Simulated seconds (free flow: 600; with --hazards: an upper limit).", min=0.05
    ),
]
SeedOpt = Annotated[int, typer.Option(help="SUMO seed: the same seed gives the same run.")]
ScaleOpt = Annotated[float, typer.Option(help="Background traffic density multiplier.", min=0.0)]
OverwriteOpt = Annotated[bool, typer.Option(help="Replace the run files in a non-empty --out.")]
RoutesOpt = Annotated[
    Path | None, typer.Option(help="Your own route file (default: bundled or generated).")
]
BackendOpt = Annotated[
    SumoBackend,
    choice_option(
        SumoBackend, "unknown backend {value!r}: use {either}", "libsumo (in-process) or traci."
    ),
]
GuiOpt = Annotated[bool, typer.Option(help="Watch in sumo-gui (uses TraCI).")]
PredictorOpt = Annotated[
    str | None,
    typer.Option(
        help="With --hazards: a checkpoint (.json), cv, ca or none "
        "(default: the shipped predictor/checkpoints/risk_aware_small.json).",
        show_default=False,
    ),
]
DriversOpt = Annotated[
    Drivers,
    choice_option(
        Drivers,
        "unknown --drivers {value!r}: use {either}",
        "With --hazards: the driver population, v3 (closed-loop drivers who hand back; "
        "hazards that end), v2 (open-loop, tuned to the paper's manoeuvre mix) or v1 (the one "
        "that made the shipped dataset and checkpoints).",
    ),
]
AssistOpt = Annotated[
    str,
    typer.Option(
        help="With --hazards: an emergency brake on the targets driven by a collision "
        "warning: none, ttc, cv, risk_aware (the shipped checkpoint) or a checkpoint (.json).",
    ),
]
RuntimeOpt = Annotated[
    Runtime,
    choice_option(
        Runtime,
        "unknown --runtime {value!r}: use {either}",
        "With a learned --predictor: onnx (its graph in ONNX Runtime, exported once per "
        "checkpoint and cached; the faster) or torch (eager PyTorch, the reference).",
    ),
]
PredictEveryOpt = Annotated[
    int, typer.Option(help="With --hazards: predict the targets every k-th step.", min=1)
]


@dataclass(frozen=True)
class RunOptions:
    """The options of `cosim run` and `cosim record`, as one value.

    Each field's annotation is its typer option and its default the option's default: the two
    commands' signatures are made from these fields (`run_options`).
    """

    net: NetOpt
    hazards: HazardsOpt = None
    targets: TargetsOpt = 4
    first_event_id: FirstEventOpt = 0
    no_hazard_timeout: TimeoutOpt = 600.0
    duration: DurationOpt = None
    seed: SeedOpt = 0
    scale: ScaleOpt = 1.0
    overwrite: OverwriteOpt = False
    routes: RoutesOpt = None
    backend: BackendOpt = SumoBackend.LIBSUMO
    gui: GuiOpt = False
    predictor: PredictorOpt = None
    predict_every: PredictEveryOpt = 1
    drivers: DriversOpt = DEFAULT_POPULATION
    assist: AssistOpt = "none"
    runtime: RuntimeOpt = DEFAULT_RUNTIME_CHOICE

    @property
    def sumo_backend(self) -> str:
        """The backend the run uses: TraCI whenever sumo-gui watches."""
        return SumoBackend.TRACI.value if self.gui else self.backend.value


def run_options(command: Callable[..., None]) -> Callable[..., None]:
    """`command(opts, **own)` as a typer command that takes every `RunOptions` field.

    The command's own options (its parameters after `opts`) are listed after `--scale`, where
    `--out` has always been in `--help`.
    """
    hints = typing.get_type_hints(RunOptions, include_extras=True)
    shared = [
        inspect.Parameter(
            f.name,
            inspect.Parameter.KEYWORD_ONLY,
            default=inspect.Parameter.empty if f.default is MISSING else f.default,
            annotation=hints[f.name],
        )
        for f in fields(RunOptions)
    ]
    own = list(inspect.signature(command, eval_str=True).parameters.values())[1:]
    cut = [p.name for p in shared].index("scale") + 1
    params = [*shared[:cut], *(p.replace(kind=p.KEYWORD_ONLY) for p in own), *shared[cut:]]

    @functools.wraps(command)
    def with_options(**values: Any) -> None:
        opts = RunOptions(**{f.name: values.pop(f.name) for f in fields(RunOptions)})
        command(opts, **values)

    with_options.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
    with_options.__annotations__ = {p.name: p.annotation for p in params}
    return with_options


def free_flow_config(opts: RunOptions) -> RunConfig:
    """The free-flow run `opts` ask for (`cosim run` without --hazards)."""
    from cosim.runner.config import RunConfig

    return RunConfig(
        duration=600.0 if opts.duration is None else opts.duration,
        seed=opts.seed,
        scale=opts.scale,
        backend=opts.sumo_backend,  # type: ignore[arg-type]
        gui=opts.gui,
    )


def hazard_run_config(opts: RunOptions) -> HazardRunConfig:
    """The hazard run `opts` ask for (`cosim run --hazards N`)."""
    from dataclasses import replace

    from cosim.hazards import HazardParams
    from cosim.runner.config import HazardRunConfig

    assert opts.hazards is not None
    return HazardRunConfig(
        hazards=opts.hazards,
        targets=opts.targets,
        max_time=opts.duration or 0.0,
        hazard=replace(HazardParams(), no_hazard_timeout=opts.no_hazard_timeout),
        first_event_id=opts.first_event_id,
        drivers=opts.drivers.value,
        seed=opts.seed,
        scale=opts.scale,
        backend=opts.sumo_backend,  # type: ignore[arg-type]
        gui=opts.gui,
    )
