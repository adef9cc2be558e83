"""The collision warning of `shared/spec/metrics.md`, per source: operating point, curves, report.

```bash
python -m tools.warning --data DATA --free FREE_RUN[,FREE_RUN...] \
    --models cv,mtr=predictor/checkpoints/mtr_small.json,\
risk_aware=predictor/checkpoints/risk_aware_small.json \
    --out runs/warning [--events 0] [--free-vehicles 12] [--doc docs/warning.md]
```

Every source (`cosim.warning`: the predictors' P, with the other vehicles at constant
velocity and no hazard marked, and the TTC warning, always) scores each val and test event's
target at every warning step (10 Hz) from 3 s before the onset to its contact or the window's
end, replaying the recorded frames through the code the loop runs; and the chosen vehicles of
free-flow runs (`cosim run --net NET --duration S`) at every step of their drive, which is free
driving: no hazard is staged there, so every warning is a false alarm. The free-flow vehicles
alternate between val and test in the order they entered. Per rule (threshold tau, n steps in
a row):

- warned share: collision events with a warning raised in [onset - 2 s, contact);
  lead time: contact - the first such warning;
- false-alarm events: non-collision events with a warning raised in [onset - 2 s, onset + 5 s];
- false alarms per hour: raised warnings (rising edges) per hour of free driving scored.

The operating point of each source: on val, the rule that warns the most collisions with at
most 10 % false-alarm events (ties: the longer median lead, then fewer false alarms per hour);
its figures are reported on test. Writes `OUT/warning.json`, `OUT/warning.md`, `OUT/scores.npz`
(every score series) and `OUT/warning.png` (on test, over tau at each source's n: warned share
and median lead time against false-alarm events); `--doc` copies the Markdown and the figure
beside a doc.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import shutil
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from cosim.nets import bundled
from cosim.roads import RoadMap
from cosim.warning import (
    PredictedCollision,
    TimeToCollision,
    WarningRule,
    WarningSource,
)
from predictor.config import TaskConfig
from predictor.contract.manifest import open_source
from tools.warning_series import (
    CACHE_VERSION,
    SPLITS,
    EventSeries,
    FreeSeries,
    event_series,
    free_series,
)

EARLIEST_WARNING = -2.0
"""Seconds before the onset from which a warning counts for the event."""
MAX_FALSE_ALARM_SHARE = 0.10
"""The operating point warns the most collisions with at most this share of false-alarm events."""
TARGET_FALSE_ALARMS_PER_HOUR = 1.0
TARGET_WARNED = 0.90
TARGET_LEAD = 1.0
"""The issue's targets for the risk-aware warning (18): at <= 10 % false-alarm events and
<= 1 false alarm per hour, >= 90 % of collisions warned with a median lead of >= 1.0 s."""
CONSECUTIVE = (1, 2, 3, 5, 8, 10, 15)
"""Steps in a row (0.1 s each) tried."""
P_THRESHOLDS = tuple(np.round(np.arange(0.05, 1.0001, 0.05), 2).tolist())
TTC_THRESHOLDS = (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0)
"""TTC thresholds tau_ttc (s); the score threshold is 1 / tau_ttc."""


# ---------------------------------------------------------------- the figures of a rule


@dataclass(frozen=True)
class RuleFigures:
    """A warning rule's figures on one split.

    Attributes:
        threshold, consecutive: the rule (for TTC the threshold is tau_ttc in s).
        collisions, warned: collision events, and how many were warned.
        warned_share: warned / collisions.
        median_lead, mean_lead: lead times of the warned (s).
        non_collisions, false_alarm_events: events without collision, with a false alarm.
        false_alarm_share: false_alarm_events / non_collisions.
        free_hours, free_alarms: free driving scored (h), warnings raised in it.
        false_alarms_per_hour: free_alarms / free_hours.
    """

    threshold: float
    consecutive: int
    collisions: int
    warned: int
    warned_share: float
    median_lead: float
    mean_lead: float
    non_collisions: int
    false_alarm_events: int
    false_alarm_share: float
    free_hours: float
    free_alarms: int
    false_alarms_per_hour: float


def rule_figures(
    rule: WarningRule, shown: float, ev: EventSeries, free: FreeSeries | None, source: str
) -> RuleFigures:
    """The figures of `rule` (`shown`: its threshold as reported) on one split."""
    active = rule.active(ev.scores[source])  # (E, S)
    inside = ev.times >= EARLIEST_WARNING - 1e-9
    hit = active & inside[None]
    collided = np.isfinite(ev.collision_time)
    warned = hit[collided].any(axis=1)
    first = np.argmax(hit[collided], axis=1)
    leads = (ev.collision_time[collided] - ev.times[first])[warned]
    fa = hit[~collided].any(axis=1)
    hours, alarms = 0.0, 0
    if free is not None and source in free.scores:
        a = rule.active(free.scores[source])
        before = np.concatenate([np.zeros((a.shape[0], 1), bool), a[:, :-1]], axis=1)
        alarms = int((a & ~before).sum())
        hours = free.hours
    n_c, n_s = int(collided.sum()), int((~collided).sum())
    return RuleFigures(
        threshold=shown, consecutive=rule.consecutive,
        collisions=n_c, warned=int(warned.sum()),
        warned_share=float(warned.mean()) if n_c else math.nan,
        median_lead=float(np.median(leads)) if leads.size else math.nan,
        mean_lead=float(np.mean(leads)) if leads.size else math.nan,
        non_collisions=n_s, false_alarm_events=int(fa.sum()),
        false_alarm_share=float(fa.mean()) if n_s else math.nan,
        free_hours=hours, free_alarms=alarms,
        false_alarms_per_hour=alarms / hours if hours > 0 else math.nan,
    )  # fmt: skip


def rules_of(source: str) -> list[tuple[WarningRule, float]]:
    """Every rule tried for a source, with its threshold as reported."""
    if source == TimeToCollision.name:
        return [(WarningRule(1.0 / t, n), t) for n in CONSECUTIVE for t in TTC_THRESHOLDS]
    return [(WarningRule(t, n), t) for n in CONSECUTIVE for t in P_THRESHOLDS]


def operating_point(figures: Sequence[RuleFigures]) -> int:
    """Index of the rule that warns the most with <= 10 % false-alarm events (module doc)."""

    def key(f: RuleFigures) -> tuple[float, float, float]:
        lead = f.median_lead if math.isfinite(f.median_lead) else -1.0
        per_hour = f.false_alarms_per_hour if math.isfinite(f.false_alarms_per_hour) else 0.0
        return (f.warned_share if math.isfinite(f.warned_share) else 0.0, lead, -per_hour)

    ok = [i for i, f in enumerate(figures) if f.false_alarm_share <= MAX_FALSE_ALARM_SHARE]
    if not ok:  # nothing is quiet enough: the quietest
        return int(np.argmin([f.false_alarm_share for f in figures]))
    return max(ok, key=lambda i: key(figures[i]))


def _clean(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_clean(v) for v in x]
    return x


def evaluate(
    events: dict[str, EventSeries], free: dict[str, FreeSeries]
) -> dict[str, dict[str, Any]]:
    """Per source: every rule's figures on val and test, and the operating point chosen on val."""
    out: dict[str, dict[str, Any]] = {}
    for source in events["val"].scores:
        rules = rules_of(source)
        per = {
            split: [
                rule_figures(r, shown, events[split], free.get(split), source) for r, shown in rules
            ]
            for split in SPLITS
        }
        i = operating_point(per["val"])
        out[source] = {"chosen": i, "val": per["val"], "test": per["test"]}
    return out


def verdicts(result: dict[str, dict[str, Any]], ours: str) -> list[str]:
    """The issue's warning targets for source `ours`, each met or missed, with the numbers."""
    if ours not in result:
        return [f"no source {ours!r}: the targets are not assessed"]
    r = result[ours]["test"][result[ours]["chosen"]]
    ttc = result["ttc"]["test"][result["ttc"]["chosen"]]
    lines = []

    def said(ok: bool, what: str) -> None:
        lines.append(f"- {'**met**' if ok else '**missed**'}: {what}")

    said(
        r.false_alarm_share <= MAX_FALSE_ALARM_SHARE,
        f"false-alarm events <= 10 %: {100 * r.false_alarm_share:.1f} %",
    )
    said(
        math.isfinite(r.false_alarms_per_hour)
        and r.false_alarms_per_hour <= TARGET_FALSE_ALARMS_PER_HOUR,
        f"<= 1 false alarm per hour of free driving: {r.false_alarms_per_hour:.2f} per hour "
        f"({r.free_alarms} in {r.free_hours:.2f} h)",
    )
    said(
        r.warned_share >= TARGET_WARNED,
        f"warns >= 90 % of collisions: {100 * r.warned_share:.1f} % ({r.warned} of {r.collisions})",
    )
    said(
        math.isfinite(r.median_lead) and r.median_lead >= TARGET_LEAD,
        f"median lead time >= 1.0 s: {r.median_lead:.2f} s",
    )
    # Leading TTC at the same false-alarm rate: ours at the best rule no noisier than TTC's point.
    same = [f for f in result[ours]["test"] if f.false_alarm_share <= ttc.false_alarm_share + 1e-12]
    best = max(same, key=lambda f: (f.warned_share, f.median_lead)) if same else None
    if best is None:
        said(
            False,
            f"leads TTC at its false-alarm share ({100 * ttc.false_alarm_share:.1f} %): "
            "no rule of ours is that quiet",
        )
    else:
        said(best.warned_share > ttc.warned_share
             or (best.warned_share == ttc.warned_share and best.median_lead > ttc.median_lead),
             f"leads TTC at its false-alarm share ({100 * ttc.false_alarm_share:.1f} %): warns "
             f"{100 * best.warned_share:.1f} % (median lead {best.median_lead:.2f} s) against "
             f"TTC's {100 * ttc.warned_share:.1f} % ({ttc.median_lead:.2f} s)")  # fmt: skip
    return lines


def markdown(result: dict[str, dict[str, Any]], meta: dict[str, Any], ours: str) -> str:
    """The report: the operating points on val and test, the verdicts, the command."""
    lines = [
        "| source | rule (chosen on val) | split | warned | median lead (s) | false-alarm events "
        "| false alarms / h (free h) |",
        "|---|---|---|---|---|---|---|",
    ]
    for source, r in result.items():
        i = r["chosen"]
        for split in SPLITS:
            f: RuleFigures = r[split][i]
            unit = "TTC <" if source == "ttc" else "P >="
            rule = f"{unit} {f.threshold:g}{' s' if source == 'ttc' else ''}, n = {f.consecutive}"
            lines.append(
                f"| {source} | {rule} | {split} "
                f"| {100 * f.warned_share:.1f} % ({f.warned}/{f.collisions}) "
                f"| {f.median_lead:.2f} "
                f"| {100 * f.false_alarm_share:.1f} % ({f.false_alarm_events}/{f.non_collisions}) "
                f"| {f.false_alarms_per_hour:.2f} ({f.free_hours:.2f}) |"
            )
    out = [
        "Operating points (the most collisions warned at <= 10 % false-alarm events on val):",
        "",
        *lines,
        "",
        f"Targets of issue 18 for `{ours}` on test:",
        "",
        *verdicts(result, ours),
        "",
        f"Data: `{meta['data']}` ({meta['events']}), free driving: {meta['free']}.",
        "",
        f"Command: `{meta['command']}`",
        "",
    ]
    return "\n".join(out)


def draw(result: dict[str, dict[str, Any]], out: Path) -> None:
    """Warned share and median lead against false-alarm events, over tau at the chosen n, test."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for source, r in result.items():
        chosen: RuleFigures = r["test"][r["chosen"]]
        curve = [f for f in r["test"] if f.consecutive == chosen.consecutive]
        x = [100 * f.false_alarm_share for f in curve]
        label = f"{source} (n = {chosen.consecutive})"
        (line,) = axes[0].plot(x, [100 * f.warned_share for f in curve], ".-", label=label)
        axes[1].plot(x, [f.median_lead for f in curve], ".-", color=line.get_color(), label=label)
        px = 100 * chosen.false_alarm_share
        axes[0].plot(
            [px], [100 * chosen.warned_share], "o", ms=9, mfc="none", color=line.get_color()
        )
        axes[1].plot([px], [chosen.median_lead], "o", ms=9, mfc="none", color=line.get_color())
    for ax in axes:
        ax.axvline(100 * MAX_FALSE_ALARM_SHARE, color="0.6", ls=":")
        ax.set_xlabel("false-alarm events (% of events without collision)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("collisions warned (%)")
    axes[1].set_ylabel("median lead time (s)")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Collision warning on the test split: over the threshold at each source's n "
        "(circle: the operating point chosen on val)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------- command line


def main(argv: Sequence[str] | None = None) -> int:
    """The command (module doc)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="dataset folder (or a run folder)")
    ap.add_argument("--free", default="", help="comma-separated free-flow run folders")
    ap.add_argument(
        "--models",
        default="cv,mtr=predictor/checkpoints/mtr_small.json,"
        "risk_aware=predictor/checkpoints/risk_aware_small.json",
        help="cv, ca or checkpoints, LABEL=PATH (as cosim evaluate); TTC is always added",
    )
    ap.add_argument("--ours", default="risk_aware", help="the source the targets are stated for")
    ap.add_argument("--events", type=int, default=0, help="at most this many per split (0: all)")
    ap.add_argument("--free-vehicles", type=int, default=4, help="scored per free-flow run")
    ap.add_argument(
        "--free-seconds", type=float, default=0.0, help="at most this long per vehicle (0: all)"
    )
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--doc", type=Path, help="also copy warning.md's tables and the figure here")
    args = ap.parse_args(argv)

    import torch

    from predictor.model_sources import load_models, parse_models

    torch.set_num_threads(1)
    try:
        models = load_models(parse_models(args.models))
        free_runs = [Path(p) for p in args.free.split(",") if p]
        for p in free_runs:
            if not (p / "trajectories.parquet").is_file():
                raise ValueError(f"{p}: not a free-flow run folder (no trajectories.parquet)")
        open_source(args.data)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    roads: dict[str, RoadMap] = {}
    task = next((m.config.task for m in models if m.config is not None), TaskConfig())

    def make_sources(net: str, lanes: pa.Table) -> list[WarningSource]:
        if net not in roads:
            roads[net] = RoadMap(bundled(net).net_file)
        srcs: list[WarningSource] = [
            PredictedCollision(m.label, m.predictor, task, lanes) for m in models
        ]
        return [*srcs, TimeToCollision(roads[net])]

    def log(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    args.out.mkdir(parents=True, exist_ok=True)
    # The cache is keyed by each source's name and checkpoint file (its bytes' hash).
    key = [
        [m.label, hashlib.sha256(m.checkpoint.read_bytes()).hexdigest() if m.checkpoint else ""]
        for m in models
    ] + [[TimeToCollision.name, ""], ["version", CACHE_VERSION]]
    cache = args.out / "cache"
    events = event_series(args.data, make_sources, SPLITS, args.events, log, cache, key)
    free = free_series(
        free_runs, make_sources, args.free_vehicles, args.free_seconds, SPLITS, log, cache, key
    )
    arrays: dict[str, Any] = {}
    for split in SPLITS:
        arrays[f"{split}/events/event_id"] = events[split].event_id
        arrays[f"{split}/events/collision_time"] = events[split].collision_time
        for src, m in events[split].scores.items():
            arrays[f"{split}/events/{src}"] = m
        for src, m in (free[split].scores if split in free else {}).items():
            arrays[f"{split}/free/{src}"] = m
    np.savez_compressed(args.out / "scores.npz", **arrays)
    result = evaluate(events, free)
    counts = {
        s: f"{len(events[s].event_id)} {s} events, "
        f"{int(np.isfinite(events[s].collision_time).sum())} collisions"
        for s in SPLITS
    }
    meta = {
        "data": str(args.data),
        "events": "; ".join(counts.values()),
        "free": ", ".join(
            f"{s}: {len(free[s].vehicles)} vehicles, {free[s].hours:.2f} h"
            for s in SPLITS
            if s in free
        )
        or "none",
        "command": "python -m tools.warning " + " ".join(sys.argv[1:] if argv is None else argv),
        "models": {m.label: str(m.checkpoint) if m.checkpoint else m.label for m in models},
    }
    doc = {
        "meta": meta,
        "sources": {
            s: {
                "chosen": {
                    "val": asdict(r["val"][r["chosen"]]),
                    "test": asdict(r["test"][r["chosen"]]),
                },
                "rules": {split: [asdict(f) for f in r[split]] for split in SPLITS},
            }
            for s, r in result.items()
        },
    }
    (args.out / "warning.json").write_text(json.dumps(_clean(doc), indent=1) + "\n")
    md = markdown(result, meta, args.ours)
    (args.out / "warning.md").write_text(md)
    draw(result, args.out / "warning.png")
    if args.doc is not None:
        shutil.copy(args.out / "warning.png", args.doc.parent / "figures" / "warning.png")
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
