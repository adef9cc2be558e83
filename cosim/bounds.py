"""Sizes a run or a dataset may have on this machine, checked before anything is simulated.

A `--scale`, `--duration`, `--hazards` or `--events` that cannot fit is refused with the
estimate that says why (`BoundsError`), rather than found out after minutes, gigabytes or the
kernel's OOM killer. The figures below were measured on the project's 2-core machine
(libsumo) and are deliberately rough: they guard against the absurd, not the ambitious.

- SUMO builds each vehicle as it is loaded, whether or not it can enter the network: the
  vehicles a demand asks for pile up in its insertion queue. `highway_merge` at `--scale 10000`
  (9,170 vehicles a second) held 46,680 loaded vehicles after 2 s simulated and 146 MB more than
  at the start: `BYTES_PER_VEHICLE`.
- A stop signal waits for the SUMO step in hand (libsumo keeps Python's interpreter lock
  through a step, so no handler runs inside one) and then for SUMO's close; both grow with the
  vehicles waiting in the insertion queue (`cosim run --net highway_merge --scale 5450`, libsumo
  timed directly: `python -m tools.stop_time`): a step took 0.02 s with a few
  thousand waiting, 0.065 s with 200,000, 0.1 s with 500,000 (`STEP_S_PER_QUEUED`); the
  close 0.41 s with 244,510 and 0.66 s with 500,696, and 0.39 s with about 112,000 in a
  `cosim run` on the busy machine (`CLOSE_S_PER_QUEUED`). `MAX_QUEUED` keeps the two under
  `STOP_WAIT`, so that a SIGTERM ends a run within a second. Steps of a second
  and more came from demand beyond the bounds: 2.2 s for one step at 27,500 vehicles a second
  (`--scale 30000`), tens of seconds at 91,700.
- Up to about 3,000 vehicles a second SUMO loads what the flows ask (`--scale 3000` on
  highway_merge: 28,373 loaded in 10 s for 27,500 asked); at 5,000 a second it loaded 7,500 to
  8,400 a second, so the estimates below would understate the queue: `MAX_DEMAND`.
- Below its `--scale 1` demand a bundled network's vehicles leave as fast as they come (the
  1,000-event soak of docs/reliability.md ran 4 h simulated in flat memory, about 15 KiB an event
  for the files' footers): only the demand beyond it is counted as queueing.
- A hazard event takes about 80 kB on disk (its tracks, 200 frames of its window: shards of
  `cosim dataset` hold 63-79 kB an event) and a hazard run needs about `SIM_S_PER_EVENT` of
  simulated time an event (the 1,000-event soak of docs/reliability.md: 14,962 s).

Imports neither SUMO nor torch.
"""

from __future__ import annotations

import math
import os
import re
import shutil
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

BYTES_PER_VEHICLE = 3_200
"""Memory of one loaded SUMO vehicle (B), departed or still waiting to enter."""
MAX_DEMAND = 3_000.0
"""Vehicles a second of demand (after `--scale`) up to which SUMO loads what the flows ask."""
STEP_S_PER_QUEUED = 0.17e-6
"""Seconds a SUMO step takes per vehicle waiting in its insertion queue (measured here)."""
CLOSE_S_PER_QUEUED = 3.4e-6
"""Seconds SUMO's close (freeing its vehicles) takes per waiting vehicle: the slowest measured
here, with the machine's two cores busy (1.3-1.7 us when one was free)."""
STOP_WAIT = 0.4
"""Seconds a stop signal may wait for the step in hand and SUMO's close: the rest of a stop
(the trajectory file's last row group, up to 0.3 s; run.json and the folder's publication;
the process's exit, about 0.2 s) takes up to 0.55 s here, so that a SIGTERM ends a run
within a second."""
MAX_QUEUED = int(STOP_WAIT / (STEP_S_PER_QUEUED + CLOSE_S_PER_QUEUED))
"""Vehicles a run may leave waiting to enter the network (about 112,000)."""
MAX_DURATION = 86_400.0
"""The longest run in simulated seconds: a day, the bundled route files' flows end there."""
BYTES_PER_EVENT = 80_000
"""Disk space of one hazard event (B): its tracks, its row, a share of the lanes."""
BYTES_PER_EVENT_IN_MEMORY = 15_000
"""Memory a hazard run keeps an event until its files are closed (B): the soak's 15 KiB."""
SIM_S_PER_EVENT = 15.0
"""Simulated seconds a hazard run needs an event, to size an open-ended run's memory."""
MEMORY_SHARE = 0.5
"""What share of the memory available now a run may plan to use."""


class BoundsError(ValueError):
    """A size that cannot fit; the message gives the estimate and the limit."""


def demand_rate(route_files: Sequence[Path]) -> float:
    """Vehicles a second that the route files ask SUMO to load at `--scale 1`.

    Flows count by their `period` (`exp(RATE)` or seconds), `vehsPerHour`, `probability` (a
    chance each second) or `number` over `begin`-`end`; single vehicles and trips by their count
    over the span of their departures (at least 1 s). An unreadable file counts as nothing:
    SUMO reports it when it starts.
    """
    rate = 0.0
    for path in route_files:
        try:
            root = ET.parse(path).getroot()
        except (OSError, ET.ParseError):
            continue
        departs: list[float] = []
        for el in root.iter():
            tag = el.tag
            if tag == "flow":
                rate += _flow_rate(el.attrib)
            elif tag in ("vehicle", "trip"):
                departs.append(_number(el.get("depart"), 0.0))
        if departs:
            rate += len(departs) / max(max(departs) - min(departs), 1.0)
    return rate


def _number(text: str | None, default: float) -> float:
    try:
        return float(text) if text is not None else default
    except ValueError:
        return default  # "triggered", "now": no time to count by


def _flow_rate(attrib: dict[str, str]) -> float:
    """Vehicles a second of one `<flow>`."""
    period = attrib.get("period", "")
    if m := re.fullmatch(r"\s*exp\(\s*([0-9.eE+-]+)\s*\)\s*", period):
        return float(m.group(1))
    if period:
        p = _number(period, 0.0)
        return 1.0 / p if p > 0 else 0.0
    if "vehsPerHour" in attrib:
        return _number(attrib["vehsPerHour"], 0.0) / 3600.0
    if "probability" in attrib:
        return _number(attrib["probability"], 0.0)
    if "number" in attrib:
        span = _number(attrib.get("end"), 3600.0) - _number(attrib.get("begin"), 0.0)
        return _number(attrib["number"], 0.0) / max(span, 1.0)
    return 0.0


def memory_available() -> int:
    """Bytes of memory available now (`MemAvailable` of /proc/meminfo; physical memory else)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def disk_free(folder: Path) -> int:
    """Bytes free on the file system that holds `folder` (or its nearest existing parent)."""
    p = folder.resolve()
    while not p.exists():
        p = p.parent
    return shutil.disk_usage(p).free


def _count(n: float) -> str:
    """A count for a message: digits grouped, or a power of ten when they would not fit."""
    return f"{n:,.0f}" if n < 1e15 else f"{n:.3g}"


def _size(n: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n / 1e3:.3g} kB"


def check_duration(duration: float | None) -> None:
    """A `--duration` must be a finite number of simulated seconds, at most `MAX_DURATION`."""
    if duration is not None and not (math.isfinite(duration) and duration <= MAX_DURATION):
        raise BoundsError(
            f"--duration {duration:g}: at most {MAX_DURATION:.0f} s (a day) of simulated time"
        )


def check_run(
    net: str,
    route_files: Sequence[Path],
    scale: float,
    duration: float | None,
    hazards: int | None,
    out: Path,
) -> None:
    """Refuse a run whose demand, memory or disk cannot fit this machine.

    Args:
        net: the network's name, for the messages.
        route_files: its background traffic.
        scale: `--scale`.
        duration: simulated seconds (`--duration`; None: free flow's 600 s, or a hazard run
            until its events are recorded).
        hazards: `--hazards` (None: free flow).
        out: where the run is written (its file system's free space).

    Raises:
        BoundsError: the estimate against the limit, in one line.
    """
    check_duration(duration)
    if not math.isfinite(scale):
        raise BoundsError(f"--scale {scale:g}: not a finite number")
    base = demand_rate(route_files)
    rate = base * scale
    if rate > MAX_DEMAND:
        raise BoundsError(
            f"--scale {scale:g} asks SUMO for {_count(rate)} vehicles a second on {net} "
            f"({base:.3g} at --scale 1), more than {MAX_DEMAND:,.0f}: SUMO then loads more "
            "than its flows say and its insertion queue grows past what a stop can wait for; "
            f"use at most --scale {MAX_DEMAND / max(base, 1e-9):.4g}"
        )
    if hazards is not None:
        check_disk(hazards, out)
    horizon = duration if duration is not None else 600.0 if hazards is None else None
    if horizon is None:
        assert hazards is not None
        horizon = hazards * SIM_S_PER_EVENT
    # The network carries its --scale 1 demand (no queue grows there, docs/reliability.md's
    # soak); what a larger scale asks beyond it is taken to wait in SUMO's insertion queue.
    excess = max(rate - base, 0.0)
    queued = excess * horizon
    if queued > MAX_QUEUED:
        wait = queued * (STEP_S_PER_QUEUED + CLOSE_S_PER_QUEUED)
        raise BoundsError(
            f"--scale {scale:g} over {horizon:,.0f} s simulated on {net} queues up to "
            f"{_count(queued)} vehicles beyond what its roads carry at --scale 1, more than "
            f"{MAX_QUEUED:,}: a stop signal would wait about {wait:.3g} s for SUMO's step and "
            f"close; use at most --scale {1 + MAX_QUEUED / (horizon * max(base, 1e-9)):.4g} "
            "for this length of run"
        )
    worst = queued * BYTES_PER_VEHICLE + (hazards or 0) * BYTES_PER_EVENT_IN_MEMORY
    available = memory_available()
    if worst > MEMORY_SHARE * available:
        raise BoundsError(
            f"--scale {scale:g} over {horizon:,.0f} s simulated on {net} queues up to "
            f"{_count(queued)} vehicles beyond what its roads carry at --scale 1, about "
            f"{_size(worst)} of memory; {_size(available)} is available here"
        )


def check_disk(events: int, out: Path) -> None:
    """Refuse `events` hazard events whose files cannot fit the free space where `out` is."""
    need, free = events * BYTES_PER_EVENT, disk_free(out)
    if need > free:
        raise BoundsError(
            f"{_count(events)} events take about {_size(need)} ({BYTES_PER_EVENT // 1000} kB an "
            f"event); {out} has {_size(free)} free"
        )
