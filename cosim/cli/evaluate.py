"""`cosim evaluate`: models on one split, the paper's metrics and tables (`predictor.evaluation`).

Torch loads when it runs.
"""

from __future__ import annotations

import contextlib
import shlex
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from cosim.cli.choices import Split, choice_option
from cosim.cli.common import console, fail, progress_bar
from cosim.output_folder import published_path

if TYPE_CHECKING:
    from predictor.evaluation import Evaluation
    from predictor.model_sources import ModelSource

TEST = Split("test")
"""The default split: the held-out test events."""


def evaluate_command(
    data: Annotated[Path, typer.Option(help="Dataset folder (manifest.json) or a run folder.")],
    models: Annotated[
        str,
        typer.Option(
            help="Comma-separated: cv, ca, checkpoints (JSON, stem or training folder), "
            "optionally LABEL=PATH."
        ),
    ],
    out: Annotated[Path, typer.Option(help="Where metrics.json, the tables and Parquet go.")],
    split: Annotated[
        Split,
        choice_option(
            Split, "unknown split {value!r}; known: {known}", "train, val, test or holdout."
        ),
    ] = TEST,
    batch_size: Annotated[int, typer.Option(help="Samples per prediction batch.", min=1)] = 64,
    cache: Annotated[
        Path | None, typer.Option(help="Sample cache folder (default: DATA/.predictor_cache).")
    ] = None,
    threads: Annotated[int, typer.Option(help="CPU threads for torch.", min=1)] = 1,
    device: Annotated[
        str | None, typer.Option(help="cpu or cuda (default: cuda if available).")
    ] = None,
    overwrite: Annotated[
        bool, typer.Option(help="Replace an earlier evaluation at --out once this one is done.")
    ] = False,
) -> None:
    """Evaluate models on one split: the paper's classical and safety-critical metrics.

    Writes metrics.json (every metric, per model, per collision group, k = 1 and 6),
    tables.md and CSVs laid out as the paper's Tables III, IV and VIII and the collision
    probability, predictions.parquet and samples.parquet. OUT appears (or replaces an earlier
    evaluation, with --overwrite) only once every file is written.
    """
    import torch

    from predictor.model_sources import load_models, parse_models
    from predictor.tables import SUMMARY, build_table, group_counts, markdown

    torch.set_num_threads(threads)
    where = device or ("cuda" if torch.cuda.is_available() else "cpu")
    try:
        kind = torch.device(where).type
    except RuntimeError as err:
        fail(f"--device {where!r}: {err}", 2)
    if kind == "cuda" and not torch.cuda.is_available():
        fail(f"--device {where!r}: no CUDA device here", 2)
    if not data.exists():
        fail(f"{data}: no such dataset or run folder", 2)
    try:
        sources = load_models(parse_models(models), where)
    except ValueError as err:
        fail(str(err), 2)
    from cosim.output_folder import OutputError, OutputFolder

    folder = OutputFolder(out, overwrite, ("an evaluation", _is_evaluation), "cosim evaluate")
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(folder)
        except OutputError as err:
            fail(str(err), 2)
        evaluation, doc = _evaluate_into(folder.tmp, data, split, sources, cache, batch_size, where)
        folder.publish()
    console.print(
        markdown(build_table(doc, SUMMARY)) + "\n"
        f"{len(evaluation.samples)} {split.value} samples ({group_counts(doc)}), "
        f"{len(sources)} models -> {out}/metrics.json, tables.md",
        highlight=False,
    )


def _is_evaluation(folder: Path) -> bool:
    """A folder holds an evaluation (what --overwrite may replace)."""
    return (folder / "metrics.json").is_file()


def _evaluate_into(
    tmp: Path,
    data: Path,
    split: Split,
    sources: list[ModelSource],
    cache: Path | None,
    batch_size: int,
    where: str,
) -> tuple[Evaluation, dict[str, Any]]:
    """Evaluate and write every file into the new folder `tmp`: (the evaluation, metrics doc)."""
    from predictor.evaluation import evaluate_models, write_evaluation

    with progress_bar(
        "evaluate",
        None,
        "{task.percentage:>3.0f}%",
        "{task.fields[what]}",
        transient=True,  # erased: its summary, or an error writing the files, is the last line
        what="loading samples",
    ) as bar:

        def progress(what: str, done: int, total: int) -> None:
            bar.update(completed=done, total=total, what=what)

        try:
            evaluation = evaluate_models(
                data, split.value, sources, cache if cache is not None else True, batch_size,
                where, on_progress=progress,
            )  # fmt: skip
        except ValueError as err:
            fail(str(err))
    command = shlex.join(["cosim", *sys.argv[1:]])
    try:
        doc = write_evaluation(evaluation, tmp, command)
    except OSError as err:  # a full disk: nothing is published
        fail(f"{published_path(tmp)}: could not write the evaluation ({err})")
    return evaluation, doc
