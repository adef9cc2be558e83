"""Reading a Rerun recording (`.rrd`) back: is a file a complete recording the viewer can open?

`cosim view` checks its file with `check_recording` before it starts the viewer, and `cosim
record` checks its own recording before it publishes it (`RerunRecording.publish`).

A complete recording (rerun-sdk 0.41) is a stream of messages after an `RRF2` header, ended
by a footer that holds the manifest of its chunks. What a cut leaves (checked on real
recordings, `tests/cosim/test_bad_files.py`):

- cut in the header or inside a message: Rerun's reader refuses the whole file ("Message
  payload (start S, length L) exceeds file size (N)"), though the messages before the cut are
  intact (`rerun rrd stats` reads them);
- cut between two messages or inside the footer: every message reads, the footer is missing
  (Rerun warns and treats the file as a legacy one).

Both are refused, with the same explanation: such a file is a recording that was not
finished (its writer was killed) or an incomplete copy, and a viewer showing part of it
without saying so would pass a cut-short run off as a whole one. This module imports Rerun
only, so checking a file costs no predictor or SUMO import.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass
from pathlib import Path

RRD_MAGIC = b"RRF2"
"""The first bytes of every recording this rerun-sdk writes (its stream header's FourCC)."""
CUT_SHORT = "a recording that was not finished (its writer killed) or an incomplete copy"
"""Why a recording ends early, said in every refusal of a truncated file."""
_PAYLOAD_CUT = re.compile(r"start (\d+), length (\d+)\) exceeds file size \((\d+)\)")


class RecordingError(ValueError):
    """A file that is not a complete, readable Rerun recording; the message names the problem."""


@dataclass(frozen=True)
class RecordingInfo:
    """What a complete recording holds."""

    application_id: str
    recording_id: str
    chunks: int
    entities: int
    blueprint: bool

    def describe(self) -> str:
        """One line: its ids, its size in chunks and entities, whether a layout is embedded."""
        layout = "a layout embedded" if self.blueprint else "no layout embedded"
        return (
            f"a complete Rerun recording ({self.application_id}/{self.recording_id}: "
            f"{self.chunks} chunks, {self.entities} entities, {layout})"
        )


def _rerun_detail(err: BaseException, path: Path) -> str:
    """Rerun's message without its `Failed to ... at PATH: ` prefix (the caller names the file)."""
    text = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
    return text.split(f"{path}: ", 1)[-1]


def check_recording(path: Path) -> RecordingInfo:
    """Read `path` as a Rerun recording: header, every message, footer, every chunk decoded.

    Decoding every chunk (about 7 ms per MB) also finds damage inside a message that the
    header and footer do not show (a flipped byte where Rerun keeps no checksum may still go
    unnoticed).

    Raises:
        RecordingError: empty, not a recording, truncated, damaged, or without a recording
            store; the message is the problem, without the path.
        OSError: the file cannot be read.
    """
    import rerun as rr

    with path.open("rb") as f:
        head = f.read(len(RRD_MAGIC))
    if not head:
        raise RecordingError("empty file (0 bytes), not a Rerun recording")
    if not RRD_MAGIC.startswith(head):
        raise RecordingError(
            f"not a Rerun recording: it starts with {head!r}, a recording with {RRD_MAGIC!r}"
        )
    with warnings.catch_warnings(record=True) as caught:
        # Rerun warns (and reads on) when the footer is missing: that is a cut file here.
        warnings.simplefilter("always")
        try:
            reader = rr.chunk.RrdReader(path)
            recordings, blueprints = reader.recordings(), reader.blueprints()
        except (RuntimeError, ValueError) as err:
            detail = _rerun_detail(err, path)
            cut = _PAYLOAD_CUT.search(detail)
            if cut:
                start, length, size = (int(g) for g in cut.groups())
                raise RecordingError(
                    f"truncated: it ends at byte {size}, inside a message of {length} bytes "
                    f"from byte {start}: {CUT_SHORT}"
                ) from None
            if "too small" in detail:
                raise RecordingError(
                    f"truncated: {path.stat().st_size} bytes, less than a recording's header: "
                    f"{CUT_SHORT}"
                ) from None
            raise RecordingError(f"damaged or unreadable (Rerun: {detail})") from None
    if any("no footer" in str(w.message) for w in caught):
        raise RecordingError(
            f"truncated: it ends without the footer a finished recording has: {CUT_SHORT}"
        )
    if not recordings:
        raise RecordingError("holds no recording (only a layout, or nothing)")
    entry = recordings[0]
    try:
        store = reader.store(store=entry)
        chunks = sum(1 for _ in store.stream())
        entities = len(store.schema().entity_paths())
    except (RuntimeError, ValueError) as err:
        raise RecordingError(f"damaged or unreadable (Rerun: {_rerun_detail(err, path)})") from None
    return RecordingInfo(
        application_id=entry.application_id,
        recording_id=entry.recording_id,
        chunks=chunks,
        entities=entities,
        blueprint=bool(blueprints),
    )
