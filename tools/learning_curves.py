"""Learning curves of the experiments' trainings: validation minFDE and training loss per epoch.

    python -m tools.learning_curves --out runs/experiments --figure docs/figures/learning_curves.png

Reads `OUT/train/*/last.json` (each training's per-epoch history, `predictor.train`), draws
for every training its validation minFDE (k = 6, every group together, the metric the
best checkpoint and the patience rule go by) and its training loss, the best epoch marked,
and prints per training: epochs run, best epoch, whether the best was the last (a training
still improving when it ended), and the last epochs' improvement.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt


@dataclass(frozen=True)
class Curve:
    """One training's history.

    Attributes:
        name: its folder's name (the experiment).
        val_min_fde: validation minFDE (k = 6, all groups, m) per epoch.
        train_loss: the mean total training loss per epoch.
        lr: the learning rate per epoch.
        best_epoch: 0-based epoch of the best validation minFDE.
    """

    name: str
    val_min_fde: list[float]
    train_loss: list[float]
    lr: list[float]
    best_epoch: int

    @property
    def still_improving(self) -> bool:
        """The best epoch is the last one run."""
        return self.best_epoch == len(self.val_min_fde) - 1


def read_curve(folder: Path) -> Curve | None:
    """The history in `folder/last.json`, or None where there is none yet."""
    last = folder / "last.json"
    if not last.is_file():
        return None
    meta = json.loads(last.read_text()).get("meta", {})
    history = meta.get("history", [])
    if not history:
        return None
    return Curve(
        name=folder.name,
        val_min_fde=[float(h["val"]["k=6"]["all"]["minFDE"]) for h in history],
        train_loss=[float(h["train"]["total"]) for h in history],
        lr=[float(h["lr"]) for h in history],
        best_epoch=int(meta.get("best_epoch", -1)),
    )


def draw(curves: list[Curve], path: Path) -> None:
    """Validation minFDE (left) and training loss (right, log scale) against the epoch."""
    fig, (ax_val, ax_loss) = plt.subplots(1, 2, figsize=(11, 4.2))
    for c in curves:
        epochs = range(1, len(c.val_min_fde) + 1)
        (line,) = ax_val.plot(epochs, c.val_min_fde, marker="o", ms=3, label=c.name)
        ax_val.plot(
            c.best_epoch + 1, c.val_min_fde[c.best_epoch], "*", ms=11, color=line.get_color()
        )
        ax_loss.plot(epochs, c.train_loss, marker="o", ms=3, color=line.get_color(), label=c.name)
    ax_val.set(xlabel="epoch", ylabel="validation minFDE, k = 6, all groups (m)")
    ax_val.set_title("validation (the best epoch starred)")
    ax_loss.set(xlabel="epoch", ylabel="training loss (total)", yscale="log")
    ax_loss.set_title("training loss")
    for ax in (ax_val, ax_loss):
        ax.grid(alpha=0.3)
    ax_val.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def summary(c: Curve) -> str:
    """One line: epochs, best epoch, last improvement."""
    fde = c.val_min_fde
    gain = (fde[-2] - fde[-1]) / fde[-2] if len(fde) > 1 else float("nan")
    state = "still improving at its last epoch" if c.still_improving else "past its best"
    return (
        f"{c.name}: {len(fde)} epochs, best {c.best_epoch + 1} ({fde[c.best_epoch]:.2f} m), "
        f"last epoch {gain:+.1%} on the one before; {state}; lr at the end {c.lr[-1]:g}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="the experiments folder")
    parser.add_argument("--figure", type=Path, default=Path("docs/figures/learning_curves.png"))
    parser.add_argument("--only", help="comma-separated trainings (default: every one)")
    args = parser.parse_args()
    folders = sorted(p for p in (args.out / "train").glob("*") if p.is_dir())
    if args.only:
        wanted = [n.strip() for n in args.only.split(",")]
        folders = [f for f in folders if f.name in wanted]
    curves = [c for c in map(read_curve, folders) if c is not None]
    if not curves:
        raise SystemExit(f"{args.out / 'train'}: no training with a history yet")
    draw(curves, args.figure)
    for c in curves:
        print(summary(c))
    print(f"-> {args.figure}")


if __name__ == "__main__":
    main()
