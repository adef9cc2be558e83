"""The paper's tables, generated from `metrics.json` docs (`predictor.evaluation`), never typed.

A table is a list of `Column`s, each a path into one model's entry of the doc, and a list of
rows (a title and a model label). `build_table` reads the numbers, `markdown` lays them out
as the paper does (a row of column groups, a row of metric names; the best entry of a column
in bold) and `csv_text` writes them with machine names. Missing numbers (an empty group, a
model without risk queries) show as `-`.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from predictor.contract.window import COLLISION_GROUPS

GROUP_TITLES: Mapping[str, str] = {
    "non_collision": "Non-collision",
    "collision_1s": "Collision-in-1s",
    "collision_2s": "Collision-in-2s",
    "collision_5s": "Collision-in-5s",
    "all": "All",
}


@dataclass(frozen=True)
class Column:
    """One column: where its number is and how it reads.

    Attributes:
        group: the column group title (the paper's upper header row).
        name: the metric's title.
        path: keys into a model's entry of `metrics.json`.
        digits: decimals shown.
        better: `low` or `high` to bold the best entry; None for no ranking.
        percent: show as a percentage.
    """

    group: str
    name: str
    path: tuple[str, ...]
    digits: int = 3
    better: Literal["low", "high"] | None = "low"
    percent: bool = False

    @property
    def key(self) -> str:
        """The CSV header: the path joined by dots."""
        return ".".join(self.path)


def classical_columns(
    k: int = 6,
    groups: Sequence[str] = COLLISION_GROUPS,
    metrics: Sequence[tuple[str, str]] = (
        ("ADE", "minADE"),
        ("FDE", "minFDE"),
        ("MR", "MR"),
        ("b-FDE", "brier_minFDE"),
    ),
    section: str = "classical",
) -> list[Column]:
    """Table III's columns: per group minADE, minFDE, MR, brier-minFDE at k.

    `section`: `classical` (collision samples up to their contact, the spec's main table) or
    `classical_full` (every sample over the full 5 s).
    """
    return [
        Column(GROUP_TITLES[g], name, (section, f"k={k}", g, key))
        for g in groups
        for name, key in metrics
    ]


def _tailored(group: str, name: str, key: str, digits: int = 3, **kw: Any) -> Column:
    return Column(group, name, ("tailored", "all", key), digits, **kw)


def _at_k(group: str, *keys: str, digits: int = 3) -> list[Column]:
    """Tailored columns named after their keys: `MSE_risk_k6` is `MSE_risk k=6`."""
    return [_tailored(group, "{} k={}".format(*key.rsplit("_k", 1)), key, digits) for key in keys]


TABLE_III = classical_columns(6)
TABLE_III_K1 = classical_columns(1)
TABLE_III_FULL = classical_columns(6, section="classical_full")
"""Table III with every sample scored over the full 5 s (collision samples through the crash)."""
TABLE_IV = [
    *_at_k("Traffic Risk", "MSE_risk_k1", "MSE_risk_k6", digits=1),
    *_at_k("Traffic Risk", "MR_risk_k6"),
    *_at_k("Collision Velocity", "MSE_velo_k1", "MSE_velo_k6", "MR_velo_k6"),
    *_at_k("Collision Time", "MSE_time_k1", "MSE_time_k6", "MR_time_k6"),
    *_at_k("Collision Miss Rate", "MR_coll_k1", "MR_coll_k6"),
]
"""The paper's 11 tailored metrics."""
_P = "Estimated collision probability"
COLLISION_PROBABILITY = [
    _tailored(_P, "all", "P_coll_all", better=None, percent=True),
    _tailored(_P, "collision", "P_coll_collision", better="high", percent=True),
    _tailored(_P, "non-collision", "P_coll_non_collision", percent=True),
    _tailored(_P, "AUROC", "AUC_P_coll", better="high"),
]
APR_HEAD = [
    _tailored("APR head risk vs r_gt", "MSE k=1", "APR_MSE_risk", 1),
    _tailored("APR head risk vs r_gt", "MSE k=6", "APR_MSE_risk_k6", 1),
    _tailored("APR head risk vs r_gt", "MAE k=1 (all)", "APR_MAE_risk"),
]
TABLE_V = [
    *classical_columns(6, metrics=(("ADE", "minADE"), ("FDE", "minFDE"))),
    *_at_k("Traffic Risk", "MSE_risk_k6", digits=1),
    *_at_k("Traffic Risk", "MR_risk_k6"),
    *_at_k("Collision Velocity", "MSE_velo_k6", "MR_velo_k6"),
    *_at_k("Miss Rate", "MR_coll_k6"),
]
TABLE_VI = [
    *classical_columns(
        6, groups=("non_collision", "collision_5s"), metrics=(("ADE", "minADE"), ("FDE", "minFDE"))
    ),
    *_at_k("Tailored Metrics", "MR_risk_k6", "MR_velo_k6", "MR_coll_k6"),
]
"""Tables VI and VII share these columns."""
SUMMARY = [
    *classical_columns(6, groups=("all",), metrics=(("ADE", "minADE"), ("FDE", "minFDE"))),
    *classical_columns(1, groups=("all",), metrics=(("ADE k=1", "minADE"), ("FDE k=1", "minFDE"))),
    *_at_k("Tailored", "MR_risk_k6", "MR_coll_k6"),
    _tailored("Tailored", "AUROC P_coll", "AUC_P_coll", better="high"),
]
"""A few headline numbers over all samples (what `cosim evaluate` prints)."""


@dataclass(frozen=True)
class Table:
    """A generated table.

    Attributes:
        title: the row header (`Method`, `Query Number`, ...).
        columns: the columns.
        rows: per row its title and its values (None: missing).
    """

    title: str
    columns: list[Column]
    rows: list[tuple[str, list[float | None]]]


def lookup(entry: Mapping[str, Any], path: Sequence[str]) -> float | None:
    """The finite number at `path` (keys) inside `entry`, or None where absent or not one."""
    value: Any = entry
    for key in path:
        if not isinstance(value, Mapping) or key not in value:
            return None
        value = value[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return None
    return float(value)


def build_table(
    doc: Mapping[str, Any],
    columns: Sequence[Column],
    rows: Sequence[tuple[str, str]] | None = None,
    title: str = "Method",
) -> Table:
    """The numbers of `columns` for each (row title, model label) of `rows`.

    `rows` None: every model of the doc, titled by its label. Labels missing from the doc
    are skipped.
    """
    models: Mapping[str, Any] = doc["models"]
    chosen = [(m, m) for m in models] if rows is None else [r for r in rows if r[1] in models]
    return Table(
        title,
        list(columns),
        [(name, [lookup(models[label], c.path) for c in columns]) for name, label in chosen],
    )


def _format(value: float | None, column: Column) -> str:
    if value is None:
        return "-"
    if column.percent:
        return f"{100.0 * value:.1f}%"
    return f"{value:.{column.digits}f}"


def _best(table: Table, j: int) -> float | None:
    column = table.columns[j]
    values = [v[j] for _, v in table.rows if v[j] is not None]
    if column.better is None or len(values) < 2:
        return None
    shown = [float(_format(v, column).rstrip("%")) for v in values]
    return min(shown) if column.better == "low" else max(shown)


def markdown(table: Table) -> str:
    """The table as Markdown: column groups, then metric names, then one row per model."""
    groups: list[str] = []
    for i, c in enumerate(table.columns):
        groups.append(c.group if i == 0 or table.columns[i - 1].group != c.group else "")
    best = [_best(table, j) for j in range(len(table.columns))]
    lines = [
        "| " + " | ".join([table.title, *groups]) + " |",
        "|" + "---|" * (len(table.columns) + 1),
        "| " + " | ".join(["", *(c.name for c in table.columns)]) + " |",
    ]
    for name, values in table.rows:
        cells = []
        for j, (v, c) in enumerate(zip(values, table.columns, strict=True)):
            text = _format(v, c)
            if v is not None and best[j] is not None and float(text.rstrip("%")) == best[j]:
                text = f"**{text}**"
            cells.append(text)
        lines.append("| " + " | ".join([name, *cells]) + " |")
    return "\n".join(lines) + "\n"


def csv_text(table: Table) -> str:
    """The table as CSV with full precision: `row` then one column per metric path."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(["row", *(c.key for c in table.columns)])
    for name, values in table.rows:
        writer.writerow([name, *("" if v is None else repr(v) for v in values)])
    return buffer.getvalue()


ROMAN = ("I", "II", "III", "IV", "V", "VI", "VII", "VIII")


RISK_QUERY_GROUPS = ("Crash Rate", "Maximum Traffic Risk", "Modes")
"""The column groups of Table VIII (`risk_query_table`)."""


def risk_query_table(
    doc: Mapping[str, Any],
    labels: Sequence[str] | None = None,
    groups: Sequence[str] = RISK_QUERY_GROUPS,
) -> Table:
    """Table VIII, per risk query level (I = lowest) and ERQ model.

    The crash rate of the top-6 modes that level produced, the mean of their max R_0 (raw
    0..999), and how many of the top-6 modes it produced; `groups` picks which of these.
    """
    models: Mapping[str, Any] = doc["models"]
    chosen = [m for m in (labels or list(models)) if m in models and models[m].get("risk_queries")]
    columns = [Column("Crash Rate", m, ("crash_rate", m), 3, None, True) for m in chosen]
    columns += [Column("Maximum Traffic Risk", m, ("mean_max_R0", m), 1, None) for m in chosen]
    columns += [Column("Modes", m, ("modes", m), 0, None) for m in chosen]
    columns = [c for c in columns if c.group in groups]
    depth = max((len(models[m]["risk_queries"]) for m in chosen), default=0)
    rows: list[tuple[str, list[float | None]]] = []
    for i in range(depth):
        values: list[float | None] = []
        for c in columns:
            queries = models[c.path[1]]["risk_queries"]
            values.append(lookup(queries[i], c.path[:1]) if i < len(queries) else None)
        rows.append((ROMAN[i], values))
    return Table("Risk Query Level", columns, rows)


def risk_levels_note(doc: Mapping[str, Any], table: Table) -> str:
    """Which raw level each Roman numeral of a `risk_query_table` is, per model."""
    labels = sorted({c.path[1] for c in table.columns})
    parts = []
    for m in labels:
        queries = doc["models"][m]["risk_queries"]
        levels = [f"{ROMAN[i]} = {q['level']:g}" for i, q in enumerate(queries)]
        parts.append(f"{m}: {', '.join(levels)}")
    return "; ".join(parts)


def group_counts(doc: Mapping[str, Any]) -> str:
    """`non-collision 480, collision-in-1s 30, ...` of the doc's samples."""
    groups: Mapping[str, int] = doc["data"]["groups"]
    return ", ".join(f"{GROUP_TITLES[g]} {n}" for g, n in groups.items())


def evaluation_tables(doc: Mapping[str, Any]) -> dict[str, tuple[str, Table]]:
    """The tables of one evaluation, by file stem: (caption, table)."""
    out = {
        "table_iii": (
            "Table III: classical metrics, k = 6 (collision samples scored up to their contact)",
            build_table(doc, TABLE_III),
        ),
        "table_iii_k1": (
            "Table III at k = 1 (the most probable mode)",
            build_table(doc, TABLE_III_K1),
        ),
        "table_iii_full": (
            "Table III over the full 5 s (every sample, collision samples through the crash)",
            build_table(doc, TABLE_III_FULL),
        ),
        "table_iv": (
            "Table IV: the tailored safety-critical metrics",
            build_table(doc, TABLE_IV),
        ),
        "collision_probability": (
            "Estimated collision probability (Section VI.B): mean P over all, collision and "
            "non-collision samples; AUROC of P as a detector of collision samples",
            build_table(doc, COLLISION_PROBABILITY),
        ),
    }
    apr = build_table(doc, APR_HEAD)
    apr = Table(apr.title, apr.columns, [r for r in apr.rows if any(v is not None for v in r[1])])
    if apr.rows:
        out["apr_head"] = ("The APR head's own predicted risk against r_gt", apr)
    viii = risk_query_table(doc)
    if viii.rows:
        out["table_viii"] = (
            f"Table VIII: modes by risk query level ({risk_levels_note(doc, viii)})",
            viii,
        )
    return out


def tables_markdown(doc: Mapping[str, Any]) -> str:
    """`tables.md`: every table of `evaluation_tables`, with the data it was computed on."""
    data = doc["data"]
    head = [
        "# Evaluation tables",
        "",
        f"Generated from `metrics.json` (do not edit). Data: `{data['dir']}`, split "
        f"`{data['split']}`, {data['samples']} samples ({group_counts(doc)}).",
    ]
    if doc.get("command"):
        head += ["", f"Command: `{doc['command']}`"]
    parts = ["\n".join(head) + "\n"]
    for caption, table in evaluation_tables(doc).values():
        parts.append(f"## {caption}\n\n{markdown(table)}")
    return "\n".join(parts)


def write_tables(doc: Mapping[str, Any], out_dir: Path | str) -> None:
    """`tables.md` and one CSV per table into `out_dir`."""
    out = Path(out_dir)
    (out / "tables.md").write_text(tables_markdown(doc))
    for stem, (_, table) in evaluation_tables(doc).items():
        (out / f"{stem}.csv").write_text(csv_text(table))
