"""The closed-loop benefit's figures, with 95 % confidence intervals, as JSON and Markdown.

`shared/spec/metrics.md` (Closed-loop benefit). The outcomes are paired (`cosim.benefit`):
every event was lived with every assist, so a confidence interval comes from resampling the
events, the same resample for every assist (a paired bootstrap, `BOOTSTRAP` resamples, the
2.5th and 97.5th percentiles). Brakings outside events are counts over hours of free driving,
not per event: theirs is the exact Poisson interval of the count.

Per assist, over the events every assist's replay recorded:
- `collisions`, `collisions_1s`, `_2s`, `_5s`: per 1,000 events, contacts within 1, 2, 5 s of
  the onset (`collisions` is any within the window's 5 s, as `_5s`).
- `avoided`, `caused`: per 1,000 events, collisions without an assist that this one avoided,
  and contacts it had where there was none without it.
- `rel_speed_mean`, `rel_speed_p90`: relative speed at contact (m/s) over its collisions.
- `cost`: risk.md's collision cost, summed, per 1,000 events.
- `unnecessary_per_event`: share of events in which it braked and that had no collision
  without it.
- `brakings_outside_per_hour`: its brakings on idle targets per hour of their driving (None
  when its shadow did not run, `cosim benefit --free-driving`).
- `unnecessary_per_hour`: (unnecessary in events + outside) per hour watched (events' replays
  plus free driving), with the exact Poisson interval of that count; None without a shadow
  (the events' hours alone would overstate it many times).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats  # type: ignore[import-untyped]

from cosim.benefit import NO_ASSIST, FreeDriving, Outcome

BOOTSTRAP = 2000
"""Resamples of the paired bootstrap."""
CONFIDENCE = 0.95
PER_EVENTS = 1000
"""Counts are given per this many events."""
METRICS = (
    ("collisions", "collisions per 1,000 events"),
    ("collisions_1s", "  within 1 s"),
    ("collisions_2s", "  within 2 s"),
    ("collisions_5s", "  within 5 s"),
    ("avoided", "avoided per 1,000 (vs none)"),
    ("caused", "caused per 1,000 (vs none)"),
    ("rel_speed_mean", "relative speed at contact, mean (m/s)"),
    ("rel_speed_p90", "relative speed at contact, p90 (m/s)"),
    ("cost", "collision cost per 1,000 events"),
    ("unnecessary_per_event", "unnecessary brakings per event"),
    ("brakings_outside_per_hour", "brakings outside events per hour"),
    ("unnecessary_per_hour", "unnecessary brakings per hour"),
)
"""The table's rows: key, label."""


@dataclass(frozen=True)
class Paired:
    """The outcomes as arrays `(E, A)`: E events (recorded by every assist), A assists.

    Attributes:
        assists: the A names, `none` first.
        keys: `(net, seed, event_id)` of each event.
        collision, within_1, within_2: bool `(E, A)`.
        rel_speed, cost: at contact, NaN without.
        braked: the assist braked in the event's window.
        seconds: simulated seconds each replay lived.
        dropped: events left out because some replay dropped them.
    """

    assists: tuple[str, ...]
    keys: list[tuple[str, int, int]]
    collision: np.ndarray
    within_1: np.ndarray
    within_2: np.ndarray
    rel_speed: np.ndarray
    cost: np.ndarray
    braked: np.ndarray
    seconds: np.ndarray
    dropped: int


def pair(outcomes: Sequence[Outcome], assists: Sequence[str]) -> Paired:
    """Arrange outcomes by event and assist; events some replay did not record are left out.

    Raises:
        ValueError: `none` is not among `assists`, or an event lacks an assist's outcome.
    """
    if NO_ASSIST not in assists:
        raise ValueError("the benefit is measured against no assist: list 'none'")
    names = (NO_ASSIST, *[a for a in assists if a != NO_ASSIST])
    by: dict[tuple[str, int, int], dict[str, Outcome]] = {}
    for o in outcomes:
        by.setdefault((o.net, o.seed, o.event_id), {})[o.assist] = o
    keys, dropped = [], 0
    for key in sorted(by):
        got = by[key]
        missing = [a for a in names if a not in got]
        if missing:
            raise ValueError(f"event {key}: no outcome with {', '.join(missing)}")
        if all(got[a].recorded for a in names):
            keys.append(key)
        else:
            dropped += 1

    def grid(value: Any) -> np.ndarray:
        return np.array([[value(by[k][a]) for a in names] for k in keys], dtype=np.float64)

    def time_of(o: Outcome) -> float:
        return o.collision_time if o.collision and o.collision_time is not None else math.inf

    shape = (len(keys), len(names))
    t = grid(time_of).reshape(shape)
    return Paired(
        assists=names,
        keys=keys,
        collision=grid(lambda o: o.collision).reshape(shape).astype(bool),
        within_1=t <= 1.0,
        within_2=t <= 2.0,
        rel_speed=grid(lambda o: o.rel_speed if o.collision else math.nan).reshape(shape),
        cost=grid(lambda o: o.cost if o.collision else math.nan).reshape(shape),
        braked=grid(lambda o: o.brake_time is not None).reshape(shape).astype(bool),
        seconds=grid(lambda o: o.seconds).reshape(shape),
        dropped=dropped,
    )


def _figures(p: Paired, rows: np.ndarray, free: Sequence[FreeDriving | None]) -> np.ndarray:
    """Every metric `(M, A)` over the events `rows` (a resample of them)."""
    n = max(len(rows), 1)
    c = p.collision[rows]
    base = c[:, :1]
    rel, cost = p.rel_speed[rows], p.cost[rows]
    unnecessary = p.braked[rows] & ~base
    out = np.full((len(METRICS), len(p.assists)), np.nan)
    out[0] = c.sum(0) / n * PER_EVENTS
    out[1] = p.within_1[rows].sum(0) / n * PER_EVENTS
    out[2] = p.within_2[rows].sum(0) / n * PER_EVENTS
    out[3] = out[0]
    out[4] = (base & ~c).sum(0) / n * PER_EVENTS
    out[5] = (~base & c).sum(0) / n * PER_EVENTS
    for a in range(len(p.assists)):
        speeds = rel[c[:, a], a]
        if speeds.size:
            out[6, a], out[7, a] = speeds.mean(), np.percentile(speeds, 90)
    out[8] = np.nansum(cost, 0) / n * PER_EVENTS
    out[9] = unnecessary.sum(0) / n
    event_hours = p.seconds[rows].sum(0) / 3600.0
    for a, f in enumerate(free):
        outside = f.brakings if f is not None else 0
        hours = event_hours[a] + (f.target_hours if f is not None else 0.0)
        if f is not None and f.target_hours > 0:
            out[10, a] = f.brakings / f.target_hours
        if f is not None or p.assists[a] == NO_ASSIST:  # without a shadow: not measured
            out[11, a] = (unnecessary[:, a].sum() + outside) / max(hours, 1e-12)
    out[4:6, 0] = 0.0
    return out


def _poisson(count: int, hours: float) -> tuple[float, float]:
    """The exact (Garwood) 95 % interval of a rate of `count` events in `hours`."""
    alpha = 1.0 - CONFIDENCE
    lo = 0.0 if count == 0 else stats.chi2.ppf(alpha / 2, 2 * count) / 2
    hi = stats.chi2.ppf(1 - alpha / 2, 2 * count + 2) / 2
    return float(lo / hours), float(hi / hours)


def benefit_table(p: Paired, free: Mapping[str, FreeDriving], seed: int = 0) -> dict[str, Any]:
    """Each metric of each assist: its value and 95 % interval (module doc).

    Args:
        p: the paired outcomes.
        free: each assist's free driving (`PairedSummary.free`; empty without a shadow).
        seed: the bootstrap's random seed.

    Returns:
        `{"events", "dropped", "assists", "metrics": {key: {assist: [value, lo, hi]}}}`;
        a value or bound is None where it is undefined (no collision to take a speed of).
    """
    fr = [free.get(a) for a in p.assists]
    every = np.arange(len(p.keys))
    value = _figures(p, every, fr)
    rng = np.random.default_rng(seed)
    draws = np.stack([
        _figures(p, rng.integers(0, len(every), len(every)), fr) for _ in range(BOOTSTRAP)
    ]) if len(every) else np.full((1, *value.shape), np.nan)  # fmt: skip
    alpha = 100 * (1.0 - CONFIDENCE) / 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all NaN: no collision to take
        lo = np.nanpercentile(draws, alpha, axis=0)
        hi = np.nanpercentile(draws, 100 - alpha, axis=0)
    event_hours = p.seconds.sum(0) / 3600.0
    unnecessary = (p.braked & ~p.collision[:, :1]).sum(0)
    for a, f in enumerate(fr):
        if f is not None and f.target_hours > 0:
            lo[10, a], hi[10, a] = _poisson(f.brakings, f.target_hours)
            count, hours = int(unnecessary[a]) + f.brakings, event_hours[a] + f.target_hours
            lo[11, a], hi[11, a] = _poisson(count, hours)

    def num(x: float) -> float | None:
        return None if not math.isfinite(x) else round(float(x), 6)

    metrics = {
        key: {a: [num(value[m, i]), num(lo[m, i]), num(hi[m, i])] for i, a in enumerate(p.assists)}
        for m, (key, _) in enumerate(METRICS)
    }
    return {
        "events": len(p.keys),
        "dropped": p.dropped,
        "assists": list(p.assists),
        "bootstrap": BOOTSTRAP,
        "confidence": CONFIDENCE,
        "free_driving_hours": {a: f.target_hours for a, f in free.items()},
        "metrics": metrics,
    }


def markdown(table: Mapping[str, Any], title: str) -> str:
    """The table as Markdown: a row per metric, a column per assist, value [95 % interval]."""
    assists = list(table["assists"])
    lines = [
        f"### {title}",
        "",
        f"{table['events']} paired events ({table['dropped']} left out: a replay dropped them); "
        f"95 % intervals from {table['bootstrap']} paired bootstrap resamples of the events "
        "(brakings outside events: exact Poisson).",
        "",
        "| metric | " + " | ".join(assists) + " |",
        "|---|" + "---|" * len(assists),
    ]

    def cell(v: list[float | None]) -> str:
        value, lo, hi = v
        if value is None:
            return "-"
        if value == 0.0 and lo == 0.0 and hi == 0.0:
            return "0"
        digits = 0 if abs(value) >= 100 else (1 if abs(value) >= 1 else 3)
        if lo is None or hi is None:
            return f"{value:.{digits}f}"
        return f"{value:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"

    for key, label in METRICS:
        row = table["metrics"][key]
        lines.append(f"| {label} | " + " | ".join(cell(row[a]) for a in assists) + " |")
    return "\n".join(lines) + "\n"
