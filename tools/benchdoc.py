"""Write one benchmark's figures into its own section of docs/benchmarks.md.

Each benchmark owns a section delimited by `<!-- bench:NAME -->` and `<!-- /bench:NAME -->`;
rerunning a benchmark replaces only its section, so benchmarks can run in any order.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import sys
from pathlib import Path

DOC = Path(__file__).resolve().parents[1] / "docs" / "benchmarks.md"
HEADER = (
    "# Benchmarks\n\n"
    "Every figure below is written by the script named in its section; rerun it to refresh.\n"
)


def machine() -> str:
    """One line describing this machine (CPU count, platform, Python)."""
    return (
        f"{os.cpu_count()} CPUs, {platform.machine()}, {platform.system()} "
        f"{platform.release()}, Python {platform.python_version()}"
    )


def benchmark_parser(doc: str | None, figures: bool = True) -> argparse.ArgumentParser:
    """A benchmark's argument parser: described by `doc`'s first line, with its common options.

    `--no-doc` prints the figures without writing docs/; with `figures`, `--json PATH` also
    writes the headline figures for `tools.bench` (`write_figures`).
    """
    parser = argparse.ArgumentParser(description=(doc or "").splitlines()[0])
    parser.add_argument("--no-doc", action="store_true", help="print only, don't write docs/")
    if figures:
        parser.add_argument("--json", help="also write the headline figures here (tools.bench)")
    return parser


def this_command(module: str) -> str:
    """The command line that ran the tool `module` (`tools.bench_loop`), for `write_section`.

    `python -m module` with the arguments this process was given.
    """
    return " ".join([f"python -m {module}", *sys.argv[1:]])


def write_figures(path: str | Path | None, rows: list[tuple[str, str, str]]) -> None:
    """Hand a benchmark's headline figures to `tools.bench` (`--json PATH`; None: don't).

    Args:
        path: the JSON file to write, or None.
        rows: (figure, value, against what: a ratio or a baseline, or "").
    """
    if path is not None:
        figures = [{"figure": f, "value": v, "ratio": r} for f, v, r in rows]
        Path(path).write_text(json.dumps({"rows": figures}, indent=1) + "\n")


def write_section(
    name: str, title: str, command: str, body: str, top: bool = False, doc: Path | None = None
) -> None:
    """Replace (or add) the section `name` of `doc` (default docs/benchmarks.md).

    Args:
        name: stable key of the section, e.g. `risk`.
        title: heading shown in the document.
        command: the exact command that regenerates the section.
        body: markdown with the figures.
        top: a new section goes first (after the header), not last.
        doc: the markdown file (created with the benchmarks header if missing).
    """
    doc = DOC if doc is None else doc  # read at call time: tests point DOC elsewhere
    today = dt.date.today().isoformat()
    command = re.sub(r" --json \S+", "", command)  # tools.bench's hand-over file, not a setting
    section = (
        f"<!-- bench:{name} -->\n## {title}\n\n"
        f"Command: `{command}`  \nMachine: {machine()}  \nDate: {today}\n\n"
        f"{body.strip()}\n<!-- /bench:{name} -->\n"
    )
    text = doc.read_text() if doc.exists() else HEADER
    pattern = re.compile(
        rf"<!-- bench:{re.escape(name)} -->.*?<!-- /bench:{re.escape(name)} -->\n", re.S
    )
    if pattern.search(text):
        text = pattern.sub(lambda _: section, text)
    elif top and text.startswith(HEADER):
        text = HEADER + "\n" + section + text[len(HEADER) :]
    else:
        text = text + "\n" + section
    doc.parent.mkdir(parents=True, exist_ok=True)
    doc.write_text(text)
