"""The signals that stop a command, and holding them over what must not be cut in two."""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""What stops a command cleanly (`cosim.cli.StopSignals`)."""


@contextlib.contextmanager
def held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM over the block and deliver the first one after it.

    For what must happen together or not at all: an event's rows in the tracks file and its
    row in the events table, which a Ctrl-C between the two would leave disagreeing. The
    signal then reaches the handler it would have reached, a moment later. Outside the main
    thread (where Python cannot set handlers) and for ignored signals nothing is held.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending: list[int] = []

    def hold(signum: int, frame: FrameType | None) -> None:
        pending.append(signum)

    previous = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    # None: a handler not set from Python, which cannot be put back; SIG_IGN stays ignored.
    replaced = {s: h for s, h in previous.items() if h is not None and h is not signal.SIG_IGN}
    for s in replaced:
        signal.signal(s, hold)
    try:
        yield
    finally:
        for s, h in replaced.items():
            signal.signal(s, h)
        if pending:
            signal.raise_signal(pending[0])
