"""The closed-loop benefit's figure: per network, each assist's collisions and needless brakes.

    python -m tools.benefit_figure --benefit DIR/benefit.json --out docs/figures/closed_loop.png

Reads what `cosim benefit` wrote. Left: collisions per 1,000 events; right: unnecessary
brakings per event; each with its 95 % paired-bootstrap interval, a group per network.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

PANELS = (
    ("collisions", "collisions per 1,000 events"),
    ("unnecessary_per_event", "unnecessary brakings per event"),
)


def draw(doc: dict[str, Any], out: Path) -> None:
    """Draw `benefit.json`'s tables (`doc`) into the PNG `out`."""
    tables: dict[str, Any] = doc["tables"]
    assists: list[str] = doc["assists"]
    groups = list(tables)
    fig, axes = plt.subplots(1, len(PANELS), figsize=(6 * len(PANELS), 4.2))
    width = 0.8 / len(assists)
    for ax, (key, label) in zip(axes, PANELS, strict=True):
        for k, assist in enumerate(assists):
            vals = [tables[g]["metrics"][key][assist] for g in groups]
            v = np.array([np.nan if x[0] is None else x[0] for x in vals])
            lo = np.array([np.nan if x[1] is None else x[1] for x in vals])
            hi = np.array([np.nan if x[2] is None else x[2] for x in vals])
            pos = np.arange(len(groups)) + (k - (len(assists) - 1) / 2) * width
            ax.bar(pos, v, width, label=assist)
            ax.errorbar(pos, v, yerr=[v - lo, hi - v], fmt="none", ecolor="black", capsize=2)
        ax.set_xticks(np.arange(len(groups)))
        ax.set_xticklabels(
            [f"{g}\n({tables[g]['events']} events)" for g in groups], rotation=30, ha="right"
        )
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[1].legend(title="assist", loc="upper right", fontsize="small")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--benefit", type=Path, required=True, help="cosim benefit's JSON")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args(argv)
    draw(json.loads(args.benefit.read_text()), args.out)
    print(f"-> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
