"""`docs/results.md` from the experiments' `metrics.json` files alone (`tools.experiments report`).

Every table of the paper that `tools.experiments` ran (III to VIII, the held-out network), the
relative changes of ours against MTR, the spread between two seeds of one recipe, the NMS
variants, the dataset and the trainings; the hand-written reading between `READING_START` and
`READING_END` is kept when the report is regenerated.
"""

from __future__ import annotations

import itertools
import json
import shlex
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from predictor.contract.window import COLLISION_GROUPS
from predictor.evaluation import merge_metrics, read_metrics
from predictor.model_sources import PLAIN_NMS
from predictor.tables import (
    COLLISION_PROBABILITY,
    GROUP_TITLES,
    SUMMARY,
    TABLE_III,
    TABLE_III_FULL,
    TABLE_III_K1,
    TABLE_IV,
    TABLE_V,
    TABLE_VI,
    Column,
    Table,
    build_table,
    group_counts,
    lookup,
    markdown,
    risk_levels_note,
    risk_query_table,
)
from tools.experiments import BY_NAME, MAIN, SEED_PAIRS, TABLE_ROWS


def merged(folder: Path) -> dict[str, Any] | None:
    """Every `metrics.json` under `folder/*/`, merged (None if there is none)."""
    docs = [read_metrics(p) for p in sorted(folder.glob("*/metrics.json"))]
    return merge_metrics(docs) if docs else None


def titled(doc: Mapping[str, Any], names: Sequence[str]) -> list[tuple[str, str]]:
    """(title, label) rows of the experiments `names` that the doc holds."""
    return [(BY_NAME[n].title if n in BY_NAME else n, n) for n in names if n in doc["models"]]


def _section(caption: str, table: Table, note: str = "") -> str:
    if not table.rows:
        return f"### {caption}\n\nNot run yet.\n"
    return f"### {caption}\n\n{markdown(table)}" + (f"\n{note}\n" if note else "")


def relative_changes(
    doc: Mapping[str, Any], ours: str, baseline: str, columns: Sequence[Column]
) -> list[tuple[Column, float, float]]:
    """Per column (ours, baseline) where both exist."""
    table = build_table(doc, columns, rows=[("o", ours), ("b", baseline)])
    if len(table.rows) < 2:
        return []
    pairs = zip(table.columns, table.rows[0][1], table.rows[1][1], strict=True)
    return [(c, a, b) for c, a, b in pairs if a is not None and b is not None]


def seed_spread(doc: Mapping[str, Any], first: str, second: str) -> str:
    """The generated reading of two seeds of one recipe: how far apart their metrics are.

    Per table, the median and the largest |second - first| / |first| over its metrics (%).
    """
    parts = []
    for name, columns in (("classical (Table III)", TABLE_III), ("tailored (Table IV)", TABLE_IV)):
        pairs = [(c, a, b) for c, a, b in relative_changes(doc, second, first, columns) if b]
        if not pairs:
            return ""
        changes = [abs(a - b) / abs(b) for _, a, b in pairs]
        worst = max(range(len(pairs)), key=changes.__getitem__)
        parts.append(
            f"{name} median {100 * statistics.median(changes):.1f} %, largest "
            f"{100 * changes[worst]:.1f} % ({pairs[worst][0].group} {pairs[worst][0].name})"
        )
    return f"- {second} against {first}, per metric: " + "; ".join(parts) + "."


def comparison(doc: Mapping[str, Any], ours: str, baseline: str) -> str:
    """The generated reading: wins of `ours` over `baseline` per table, mean changes."""
    lines = []
    for name, columns in (("classical (Table III)", TABLE_III), ("tailored (Table IV)", TABLE_IV)):
        pairs = relative_changes(doc, ours, baseline, columns)
        if not pairs:
            return ""
        wins = [c for c, a, b in pairs if (a < b if c.better == "low" else a > b)]
        ties = [c for c, a, b in pairs if a == b]
        losses = [c for c, _, _ in pairs if c not in wins and c not in ties]
        lines.append(
            f"- {name}: {ours} is better on {len(wins)} of {len(pairs)} metrics"
            + (f", equal on {len(ties)}" if ties else "")
            + f"; worse on: {', '.join(f'{c.group} {c.name}' for c in losses) or 'none'}."
        )
    for metric in ("minADE", "minFDE"):
        changes = []
        for g in COLLISION_GROUPS:
            col = Column(g, metric, ("classical", "k=6", g, metric))
            pairs = relative_changes(doc, ours, baseline, [col])
            if pairs and pairs[0][2] > 0:
                changes.append((g, 100.0 * (pairs[0][1] - pairs[0][2]) / pairs[0][2]))
        if changes:
            mean = sum(c for _, c in changes) / len(changes)
            per = ", ".join(f"{g} {c:+.1f}%" for g, c in changes)
            lines.append(
                f"- {metric} (k = 6) of {ours} against {baseline}: {mean:+.1f}% on average "
                f"over the groups ({per}); the paper's goal is about -10%."
            )
    return "\n".join(lines)


def nms_section(doc: Mapping[str, Any]) -> str:
    """The ERQ models with NMS within each risk level (the spec's) and with plain NMS."""
    erq = [name for name in BY_NAME if name + PLAIN_NMS in doc["models"]]
    rows = [
        (f"{BY_NAME[n].title}{title}", n + suffix)
        for n in erq
        for title, suffix in (("", ""), (", plain NMS", PLAIN_NMS))
    ]
    caption = "NMS within each risk level against plain endpoint NMS"
    if not rows:
        return f"### {caption}\n\nNot run yet.\n"
    modes = risk_query_table(doc, [label for _, label in rows], groups=("Modes",))
    return (
        f"### {caption}\n\nThe ERQ models above keep their 6 modes by NMS within each risk "
        "level (`shared/spec/metrics.md`); the same checkpoints with endpoint NMS over every "
        f"query:\n\n{markdown(build_table(doc, SUMMARY, rows))}\nModes per risk query "
        f"level:\n\n{markdown(modes)}\nLevels: {risk_levels_note(doc, modes)}.\n"
    )


DRIVABLE_SHARE = 0.95
"""Issue 17's target: the kept modes within friction at this share of their steps or more."""


def _spread(drivability: Mapping[str, Any]) -> str:
    """`distinct endpoints | nearest pair` cells of a model's `drivability.spread` (or -)."""
    spread = drivability.get("spread") or {}
    cells = (spread.get("distinct_endpoints"), spread.get("nearest_pair_median"))
    return " | ".join("-" if v is None else f"{v:.2f}" for v in cells)  # one mode: no pair


def drivability_section(doc: Mapping[str, Any], names: Sequence[str]) -> str:
    """The lateral acceleration the kept modes need (`predictor.safety.drivability`)."""
    caption = "Drivable and distinct modes: the lateral acceleration read from each path"
    rows = [(title, doc["models"][label].get("drivability")) for title, label in titled(doc, names)]
    rows = [(title, d) for title, d in rows if d]
    if not rows:
        return f"### {caption}\n\nNot run yet (metrics.json without `drivability`).\n"
    lines = [
        "| Method | within 8.8 m/s^2, top 6 | within, most probable | median (m/s^2) | "
        "p95 (m/s^2) | median yaw rate (rad/s) | target | distinct endpoints of 6 | "
        "nearest two endpoints (m) |",
        "|---|---:|---:|---:|---:|---:|---|---:|---:|",
    ]
    recorded = doc["data"].get("drivability")
    if recorded:
        lines.append(
            f"| recorded futures | {recorded['within_friction']:.1%} | | "
            f"{recorded['lat_accel_median']:.2f} | {recorded['lat_accel_p95']:.2f} | "
            f"{recorded['yaw_rate_median']:.3f} | | | |"
        )
    for title, d in rows:
        top, first = d["top6"], d["most_probable"]
        met = "met" if top["within_friction"] >= DRIVABLE_SHARE else (
            f"missed by {DRIVABLE_SHARE - top['within_friction']:.1%}")  # fmt: skip
        lines.append(
            f"| {title} | {top['within_friction']:.1%} | {first['within_friction']:.1%} | "
            f"{top['lat_accel_median']:.2f} | {top['lat_accel_p95']:.2f} | "
            f"{top['yaw_rate_median']:.3f} | {met} | {_spread(d)} |"
        )
    return (
        f"### {caption}\n\nThe lateral acceleration (speed x yaw rate) at every future step "
        "of the 6 kept modes, read chord by chord: each step's heading from the previous "
        "position, nothing smoothed (`predictor.safety.drivability`), against mu g = 8.8 "
        "m/s^2; the target: at least "
        f"{DRIVABLE_SHARE:.0%} of steps within it. The recorded futures are read the same way "
        "(up to a collision's contact). Distinct endpoints: the kept modes left when each, in "
        "probability order, is dropped if it ends within 1 m of one kept before it "
        "(`predictor.metrics.mode_spread`); nearest two: the median over samples of the "
        "smallest distance between two endpoints.\n\n" + "\n".join(lines) + "\n"
    )


OURS = "risk_aware"
"""The model the targets are about (Ours-3rq)."""
OURS_SEED = "risk_aware_seed1"
BASELINES = ("cv", "ca", "lstm", "gru", "mtr", "mtr16")
"""What Ours-3rq is to beat (issue 17): the best of these in each cell."""
TAILORED_WINS = 9
AUROC_TARGET = 0.85
K1_RATIO = 2.0
LEVEL_SHARE = 0.10


def _number(doc: Mapping[str, Any], label: str, path: Sequence[str]) -> float | None:
    """The metric at `path` of model `label`, or None where absent or not a number."""
    return lookup(doc["models"].get(label, {}), path)


def _best_baseline(
    doc: Mapping[str, Any], path: Sequence[str], higher: bool = False
) -> tuple[str, float] | None:
    """(label, value) of the best baseline at `path` (lowest unless `higher`)."""
    found = [(b, v) for b in BASELINES if (v := _number(doc, b, path)) is not None]
    if not found:
        return None
    return (max if higher else min)(found, key=lambda x: x[1])


def _distance_cells(doc: Mapping[str, Any]) -> tuple[int, int, list[str]]:
    """Ours against the best baseline on minADE and minFDE (k = 6) in every group.

    Returns (cells won by more than the two-seed spread, cells, the misses as text); the
    spread of a cell is |ours - ours with seed + 1| there (0 where no second seed ran).
    """
    won, cells, misses = 0, 0, []
    for g in COLLISION_GROUPS:
        for key in ("minADE", "minFDE"):
            path = ("classical", "k=6", g, key)
            ours, best = _number(doc, OURS, path), _best_baseline(doc, path)
            if ours is None or best is None:
                continue
            other = _number(doc, OURS_SEED, path)
            spread = abs(ours - other) if other is not None else 0.0
            cells += 1
            if ours < best[1] - spread:
                won += 1
            else:
                title = BY_NAME[best[0]].title
                misses.append(f"{GROUP_TITLES[g]} {key} {ours:.3f} against {title} {best[1]:.3f}")
    return won, cells, misses


def _bound_row(
    target: str, value: float | None, figure: str, met: bool
) -> tuple[str, str, bool | None]:
    """A targets row of one figure against a bound: `-` and not measured where it is None."""
    return (target, "-", None) if value is None else (target, figure, met)


def targets_section(doc: Mapping[str, Any], holdout: Mapping[str, Any] | None) -> str:
    """Issue 17's targets, each with its figure and whether it is met, from the metrics."""
    if OURS not in doc["models"]:
        return "Not run yet: no Ours-3rq evaluation.\n"
    rows: list[tuple[str, str, bool | None]] = []
    won, cells, misses = _distance_cells(doc)
    seeds = OURS_SEED in doc["models"]
    rows.append((
        "Ours-3rq better than the best of CV, CA, LSTM, GRU, MTR, MTR-16 on minADE and "
        "minFDE (k = 6) in every group, by more than the two-seed spread",
        f"{won} of {cells} cells" + ("" if seeds else " (no second seed: spread taken as 0)")
        + (f"; missed: {'; '.join(misses)}" if misses else ""),
        won == cells and seeds,
    ))  # fmt: skip
    wins, metrics, lost = 0, 0, []
    for c in TABLE_IV:
        ours, best = _number(doc, OURS, c.path), _best_baseline(doc, c.path)
        if ours is None or best is None:
            continue
        metrics += 1
        if ours < best[1]:
            wins += 1
        else:
            lost.append(f"{c.name} ({BY_NAME[best[0]].title} {best[1]:.3g}, ours {ours:.3g})")
    rows.append((
        f"Ours-3rq wins at least {TAILORED_WINS} of the 11 tailored metrics against the best "
        "baseline",
        f"{wins} of {metrics}" + (f"; lost: {', '.join(lost)}" if lost else ""),
        wins >= TAILORED_WINS,
    ))  # fmt: skip
    auc = _number(doc, OURS, ("tailored", "all", "AUC_P_coll"))
    rows.append(_bound_row(
        f"collision-probability AUROC at least {AUROC_TARGET}", auc,
        f"{auc:.3f}" if auc is not None else "",
        auc is not None and auc >= AUROC_TARGET,
    ))  # fmt: skip
    k1 = _number(doc, OURS, ("classical", "k=1", "all", "minADE"))
    k6 = _number(doc, OURS, ("classical", "k=6", "all", "minADE"))
    ratio = None if k1 is None or not k6 else k1 / k6
    rows.append(_bound_row(
        f"k = 1 minADE at most {K1_RATIO:g} times k = 6 (all groups)", ratio,
        f"{k1:.3f} / {k6:.3f} = {ratio:.2f}" if ratio is not None else "",
        ratio is not None and ratio <= K1_RATIO,
    ))  # fmt: skip
    levels = doc["models"][OURS].get("risk_queries") or []
    if levels:
        total = sum(q["modes"] for q in levels) or 1
        shares = [q["modes"] / total for q in levels]
        crash = [q["crash_rate"] for q in levels]
        rows.append((
            f"every risk level supplies at least {LEVEL_SHARE:.0%} of the kept modes",
            ", ".join(f"{q['level']:g}: {s:.1%}" for q, s in zip(levels, shares, strict=True)),
            min(shares) >= LEVEL_SHARE,
        ))  # fmt: skip
        rows.append((
            "the crash rate rises with the risk level (Table VIII)",
            ", ".join(f"{q['level']:g}: {c:.1%}" for q, c in zip(levels, crash, strict=True)),
            all(a < b for a, b in itertools.pairwise(crash)),
        ))  # fmt: skip
    if holdout is not None and OURS in holdout["models"]:
        won_h, cells_h, misses_h = _distance_cells(holdout)
        rows.append((
            "the same ordering on `rural_merge` (minADE and minFDE, k = 6, every group)",
            f"{won_h} of {cells_h} cells"
            + (f"; missed: {'; '.join(misses_h)}" if misses_h else ""),
            won_h == cells_h,
        ))  # fmt: skip
    drive = _number(doc, OURS, ("drivability", "top6", "within_friction"))
    rows.append(_bound_row(
        f"kept modes within friction (8.8 m/s^2) at {DRIVABLE_SHARE:.0%} of steps or more",
        drive, f"{drive:.1%}" if drive is not None else "",
        drive is not None and drive >= DRIVABLE_SHARE,
    ))  # fmt: skip
    verdict = {True: "met", False: "**missed**", None: "not measured"}
    lines = ["| target (issue 17) | figure | |", "|---|---|---|"]
    lines += [f"| {t} | {f} | {verdict[m]} |" for t, f, m in rows]
    return (
        "Generated from the metrics above; the best baseline is chosen per cell (per group "
        "and metric) among those evaluated. Test split unless said.\n\n" + "\n".join(lines) + "\n"
    )


def dataset_section(data: Path) -> str:
    """Nets, events per split, seed and the command that regenerates the dataset."""
    manifest = data / "manifest.json"
    if not manifest.is_file():
        return f"`{data}` (a run folder, split 80/10/10 by event hash).\n"
    m = json.loads(manifest.read_text())
    shards = m["shards"]
    per_net: dict[str, int] = {}
    for sh in shards:
        per_net[sh["net"]] = per_net.get(sh["net"], 0) + int(sh["events"])
    splits = ", ".join(f"{k} {len(v)}" for k, v in m["split"].items())
    nets = ", ".join(f"{n} {c}" for n, c in per_net.items())
    text = (
        f"`{data}`: {sum(per_net.values())} events in {len(shards)} shards (events per net: "
        f"{nets}); split {splits}; seed {m.get('seed', '?')}; held-out net: "
        f"{m.get('holdout_net') or 'none'}.\n"
    )
    if "nets" not in m or "events" not in m:
        return text + "(The manifest was not written by `cosim dataset`.)\n"
    command = [
        "cosim", "dataset", "--out", str(data), "--events", str(m["events"]),
        "--nets", ",".join(m["nets"]), "--seed", str(m["seed"]),
        "--events-per-shard", str(max(int(sh["events"]) for sh in shards)),
        "--targets", str(shards[0].get("targets", 8)),
        # A manifest from before driver populations had names was made by v1.
        "--drivers", str(m.get("drivers", "v1")),
    ]  # fmt: skip
    if m.get("holdout_net"):
        command += ["--holdout-net", m["holdout_net"]]
    return text + f"Regenerate with\n\n```\n{shlex.join(command)}\n```\n"


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def training_section(doc: Mapping[str, Any]) -> str:
    """Per learned model: epochs, best epoch, training time, checkpoint, its command args."""
    lines = ["| model | epochs | best epoch | val minFDE | training time | checkpoint |"]
    lines.append("|---|---|---|---|---|---|")
    for label, entry in doc["models"].items():
        t = entry.get("training")
        if not t or entry.get("variant_of"):
            continue
        best = t.get("best_epoch")
        lines.append(
            f"| {label} | {t['epochs_run']} | {'-' if best is None else best + 1} | "
            f"{t['best_val_minFDE']:.2f} | {_duration(t['seconds'])} | `{entry['source']}` |"
        )
    return "\n".join(lines) + "\n" if len(lines) > 2 else "No learned model evaluated yet.\n"


def commands_section(out: Path) -> str:
    """The distinct commands of `out/commands.log`, each once, in the order last run."""
    log = out / "commands.log"
    text = log.read_text() if log.is_file() else ""
    lines = [ln[2:] for ln in text.splitlines() if ln.startswith("$ ")]
    unique = list(dict.fromkeys(reversed(lines)))[::-1]
    return "```\n" + "\n".join(unique) + "\n```\n" if unique else "(none logged)\n"


READING_START = "<!-- reading: kept when the report is regenerated -->"
READING_END = "<!-- /reading -->"


def report(out: Path, path: Path, data: Path | None, command: str) -> str:
    """`docs/results.md` from `out/eval*/*/metrics.json`; keeps its hand-written reading."""
    doc = merged(out / "eval")
    if doc is None:
        raise SystemExit(f"{out / 'eval'}: no metrics.json yet; run the experiments first")
    data = data or Path(doc["data"]["dir"])
    kept = "Not written yet.\n"
    if path.is_file() and READING_START in path.read_text():
        old = path.read_text()
        kept = old.split(READING_START, 1)[1].split(READING_END, 1)[0].strip("\n") + "\n"
    main = titled(doc, MAIN)
    viii = risk_query_table(doc, ["risk_aware", "risk_aware_4rq"])
    parts = [
        "# Results: the paper's tables on our data\n",
        "Generated by `tools/experiments.py report` from the `metrics.json` files of "
        "`cosim evaluate` (the numbers are never typed); the reading between the markers is "
        "written by hand and kept when the report is regenerated.\n",
        f"Report command: `{command}`\n",
        "## Dataset\n",
        dataset_section(data),
        f"Evaluated on the `{doc['data']['split']}` split: {doc['data']['samples']} samples "
        f"({group_counts(doc)}), one per event at the hazard onset.\n",
        "## Training\n",
        training_section(doc),
        "The commands that ran (from `commands.log` of the experiments folder, the last run "
        "of each):\n",
        commands_section(out),
        "## Reading\n",
        READING_START,
        kept.rstrip("\n"),
        READING_END,
        "",
        "Generated comparison (risk_aware = Ours-3rq against MTR):\n",
        comparison(doc, "risk_aware", "mtr") or "Needs both models.",
        "",
        "### The targets\n",
        targets_section(doc, merged(out / "eval_holdout")),
        "## Tables\n",
        _section(
            "Table III: classical metrics, k = 6 (collision samples scored up to their contact)",
            build_table(doc, TABLE_III, main),
        ),
        _section("Table III at k = 1", build_table(doc, TABLE_III_K1, main)),
        _section(
            "Table III over the full 5 s (collision samples scored through the crash)",
            build_table(doc, TABLE_III_FULL, main),
        ),
        _section("Table IV: tailored safety-critical metrics", build_table(doc, TABLE_IV, main)),
        _section(
            "Estimated collision probability (Section VI.B)",
            build_table(doc, COLLISION_PROBABILITY, main),
        ),
    ]
    for key, caption, columns in (
        ("v", "Table V: the risk-aware components added to MTR", TABLE_V),
        ("vi", "Table VI: the number of risk intention queries", TABLE_VI),
        ("vii", "Table VII: the weight of the risk loss", TABLE_VI),
    ):
        title, rows = TABLE_ROWS[key]
        table = build_table(doc, columns, rows=rows, title=title)
        parts.append(_section(caption, table if len(table.rows) > 1 else Table(title, [], [])))
    seeds = [pair for pair in SEED_PAIRS if all(n in doc["models"] for n in pair)]
    rows = [(BY_NAME[n].title, n) for pair in seeds for n in pair]
    parts.append("### Two seeds of one recipe\n")
    if not seeds:
        parts.append("Not run yet.\n")
    else:
        parts.append(
            "The same training twice, with `--seed` and `--seed` + 1 (everything else equal): "
            "how far apart two rows of the tables above must be before the difference is "
            "more than the spread of training.\n"
        )
        for caption, columns in (("Table III", TABLE_III), ("Table IV", TABLE_IV)):
            parts.append(f"{caption} columns:\n\n{markdown(build_table(doc, columns, rows))}")
        parts.append("\n".join(seed_spread(doc, a, b) for a, b in seeds) + "\n")
    parts.append(
        _section(
            "Table VIII: modes by risk query level",
            viii,
            f"Levels: {risk_levels_note(doc, viii)}." if viii.rows else "",
        )
    )
    parts.append(nms_section(doc))
    parts.append(drivability_section(doc, [*MAIN, *(n for n in BY_NAME if n not in MAIN)]))
    # Which risk query the top-6 modes come from, for every N_risk of Table VI.
    names = [label for _, label in TABLE_ROWS["vi"][1]]
    counts = risk_query_table(doc, names, groups=("Modes",))
    if len(counts.columns) > 2:
        parts.append(
            _section(
                "Table VIII's modes for the models of Table VI",
                counts,
                f"Levels: {risk_levels_note(doc, counts)}.",
            )
        )
    holdout = merged(out / "eval_holdout")
    parts.append("## A network held out from training\n")
    if holdout is None:
        parts.append(
            "Not run: the dataset has no held-out network. Generate one with "
            "`cosim dataset ... --holdout-net NET`, train on it, and rerun.\n"
        )
    else:
        where = Path(holdout["data"]["dir"])
        if where.is_absolute() and where.is_relative_to(Path.cwd()):
            where = where.relative_to(Path.cwd())  # as the commands above name it
        parts.append(dataset_section(where))
        parts.append(
            f"Split `{holdout['data']['split']}`: {holdout['data']['samples']} samples "
            f"({group_counts(holdout)}).\n"
        )
        rows = titled(holdout, MAIN)
        for caption, columns in (("Table III", TABLE_III), ("Table IV", TABLE_IV)):
            table = build_table(holdout, columns, rows)
            parts.append(_section(f"{caption} on the held-out network", table))
    figures = sorted(Path("docs/figures").glob("*.png")) if path.parent == Path("docs") else []
    if figures:
        parts.append("## Pictures\n")
        parts += [f"![{f.stem}](figures/{f.name})\n" for f in figures]
    text = "\n".join(parts)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text
