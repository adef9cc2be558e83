"""Stop signals held over what must not be cut in two (an event's tracks and its row)."""

from __future__ import annotations

import signal
from types import FrameType

import pytest

from cosim import signals


def test_a_signal_in_the_block_is_delivered_after_it() -> None:
    def stop(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        done = []
        with pytest.raises(KeyboardInterrupt), signals.held():
            signal.raise_signal(signal.SIGTERM)
            done.append("tracks")  # the block runs to its end first
            done.append("row")
        assert done == ["tracks", "row"]
        assert signal.getsignal(signal.SIGTERM) is stop  # the handler is back
        with signals.held():  # nothing pending: nothing raised
            pass
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_an_ignored_signal_stays_ignored() -> None:
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with signals.held():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            signal.raise_signal(signal.SIGINT)
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)
