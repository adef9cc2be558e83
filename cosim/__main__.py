"""The `cosim` command: `python -m cosim` and the installed `cosim` script both start at `main`.

Until the command's own stop handling is installed (`cosim.cli.common.StopSignals`, once the
command line is parsed), SIGINT and SIGTERM end the process with one line and 128 + the signal:
loading the command line takes about half a second, and Ctrl-C in it printed Python's
`KeyboardInterrupt` traceback. Nothing is written before then. The installed script
(`[project.scripts]` in pyproject.toml) points here rather than at the typer app, whose import
is that half second: its wrapper imports this module (and the `cosim` package, a version
string) and calls `main`, which installs the handlers before anything else loads.
"""

import os
import signal
from types import FrameType


def _stopped_early(signum: int, frame: FrameType | None) -> None:
    name = signal.Signals(signum).name
    os.write(2, f"stopped by {name}: before the command began; nothing written\n".encode())
    os._exit(128 + signum)  # no clean-up to do: imports only


def main() -> None:
    """Run the `cosim` command line, a stop signal handled from this first line on."""
    for signum in (signal.SIGINT, signal.SIGTERM):
        if signal.getsignal(signum) is not signal.SIG_IGN:  # nohup and background jobs: kept
            signal.signal(signum, _stopped_early)
    from cosim.cli import main as command_line  # after the handlers: a stop while it loads

    command_line()


if __name__ == "__main__":
    main()
