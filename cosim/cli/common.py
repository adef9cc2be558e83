"""What every `cosim` command shares: its consoles, one-line errors, stops and progress bar.

A usage error or a failure is one line on stderr (`fail`); SIGINT and SIGTERM stop every
command the same way (`StopSignals`, installed by the `Commands` group); a long command draws
one progress line on stderr (`progress_bar`). Imports neither SUMO nor torch.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from types import FrameType
from typing import Any, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from typer.core import TyperGroup

from predictor.contract.files import STOP_SIGNALS

err_console = Console(stderr=True)
console = Console()


def fail(message: str, code: int = 1) -> NoReturn:
    """Print a one-line error to stderr and exit with `code` (2 = usage error)."""
    # escape: a message quotes paths and values, and "[...]" in them is not markup
    err_console.print(f"[bold red]error:[/] {escape(message)}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


class StopSignals:
    """SIGINT and SIGTERM stop every command the same way: as Ctrl-C always has.

    The first of them raises `KeyboardInterrupt` in the main thread, which each command turns
    into a clean stop (a run saves what it recorded, a dataset stops its shard runs and keeps
    its complete shards, a training keeps its last complete epoch); the exit status is then
    128 + the signal's number, 130 for SIGINT and 143 for SIGTERM, as a shell reports a process
    killed by it. Later signals are ignored, so that a second Ctrl-C, or the SIGTERM `timeout`
    or a scheduler sends to a whole process group on top of the one a parent forwards, cannot
    interrupt the saving; SIGKILL still stops everything at once. A signal its parent made the
    process ignore (a job started in the background of a non-interactive shell ignores SIGINT)
    stays ignored.
    """

    SIGNALS = STOP_SIGNALS

    def __init__(self) -> None:
        self.received: int | None = None

    def install(self) -> None:
        """Handle the signals in this process (the main thread), unless they are ignored."""
        for signum in self.SIGNALS:
            if signal.getsignal(signum) is not signal.SIG_IGN:
                signal.signal(signum, self._handle)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.received is not None:
            return  # already stopping: let the files be saved
        self.received = signum
        raise KeyboardInterrupt

    @property
    def name(self) -> str:
        """The signal that stopped the command (SIGINT when none was seen: a plain Ctrl-C)."""
        return signal.Signals(self.received or signal.SIGINT).name

    @property
    def exit_code(self) -> int:
        """128 + the signal's number."""
        return 128 + (self.received or signal.SIGINT)


STOP = StopSignals()


def quick_exit(code: int | str | None) -> NoReturn:
    """End the process now with `code`, as `sys.exit` would, without Python's teardown.

    For a command stopped by a signal, whose files are saved and closed: the teardown (each of
    the ~900 modules a run imports freed, the garbage collector run over them) took 0.3-1 s
    on this machine, more than the rest of a stop (docs/reliability.md). What the teardown
    would do that matters is done first: other threads are waited for, `atexit` functions run
    (a library's flush or shutdown), stdout and stderr are flushed.
    """
    for thread in threading.enumerate():
        if thread is not threading.main_thread() and not thread.daemon:
            thread.join()
    atexit._run_exitfuncs()  # what Python's exit runs before its teardown
    if isinstance(code, str):  # as sys.exit: a message, printed, is status 1
        print(code, file=sys.stderr)
        code = 1
    for stream in (sys.stdout, sys.stderr):
        with suppress(OSError, ValueError):  # closed, or a pipe whose reader left
            stream.flush()
    os._exit(code or 0)


def stopped(what: str) -> NoReturn:
    """Say on stderr that a signal stopped the command and what it kept; exit 128 + signal."""
    err_console.print(
        f"[bold yellow]stopped by {STOP.name}:[/] {escape(what)}", highlight=False, soft_wrap=True
    )
    raise typer.Exit(STOP.exit_code)


class Commands(TyperGroup):
    """The `cosim` group: installs the stop signals and reports a stop no command handled."""

    def invoke(self, ctx: Any) -> Any:
        """Run the command; a stop it did not turn into an exit of its own exits 128 + signal."""
        STOP.install()
        try:
            return super().invoke(ctx)
        except KeyboardInterrupt:
            stopped("before it finished; files it had finished are kept")


class ProgressBar:
    """The progress line of one task: `update` its numbers, `print` a line above it."""

    def __init__(self, progress: Progress, task: TaskID) -> None:
        self._progress = progress
        self._task = task

    def update(self, **values: Any) -> None:
        """Set `completed`, `total` or a field the columns show."""
        self._progress.update(self._task, **values)

    def print(self, line: str) -> None:
        """A line of text above the bar."""
        self._progress.console.print(line, highlight=False, soft_wrap=True)

    def stop(self) -> None:
        """Stop drawing (before a message that ends the command)."""
        self._progress.stop()


@contextmanager
def progress_bar(
    label: str,
    total: float | None,
    count: str,
    detail: str,
    *,
    disable: bool = False,
    transient: bool = False,
    **fields: Any,
) -> Iterator[ProgressBar]:
    """One progress line on stderr: `label` in bold, a bar, `count`, `detail`, the time taken.

    Args:
        label: the task's name (its `description`).
        total: what `completed` counts up to; None while not known.
        count: the rich format of how far it is (`{task.completed}`, `{task.total}`, ...).
        detail: the rich format of what else it shows (`{task.fields[NAME]}`).
        disable: draw nothing (a `torchrun` rank other than 0).
        transient: erase the line when done (a command whose summary says it all); it is
            erased anyway when the block fails.
        **fields: the fields' first values.
    """
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn(count),
        TextColumn(detail),
        TimeElapsedColumn(),
    )
    with Progress(*columns, console=err_console, transient=transient, disable=disable) as progress:
        try:
            yield ProgressBar(progress, progress.add_task(label, total=total, **fields))
        except BaseException:
            # A failure (an error line already printed, or an exception on its way to one)
            # ends with its message, not the bar drawn after it.
            progress.live.transient = True
            raise
