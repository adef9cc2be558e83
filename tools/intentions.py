"""Write the endpoint intention points of a dataset's training split next to the dataset.

    python -m tools.intentions --data runs/ds5k                # k = 16 and 64 (risk-aware, MTR)
    python -m tools.intentions --data runs/ds5k --k 16 --seed 0 --plot docs/intentions.png

The points are seeded k-means on the training targets' ground-truth endpoints
(`predictor.intentions`); `cosim train` computes the same file on its own when it is missing,
so this script is for looking at them before training, and for the picture.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from predictor.config import TaskConfig
from predictor.intentions import dataset_intentions, target_endpoints
from predictor.samples import default_cache_dir, load_samples


def main() -> None:
    """Compute, write, print (and optionally draw) the intention points."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, required=True, help="dataset or run folder")
    parser.add_argument("--k", type=int, action="append", help="points (default: 16 and 64)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--plot", type=Path, help="PNG of the endpoints and the points")
    args = parser.parse_args()
    train = load_samples(args.data, "train", TaskConfig())
    cache = default_cache_dir(args.data)
    ends, valid = target_endpoints(train)
    fig, axes = plt.subplots(1, len(args.k or [16, 64]), figsize=(6 * len(args.k or [16, 64]), 5))
    for ax, k in zip(list(getattr(axes, "flat", [axes])), args.k or [16, 64], strict=True):
        points = dataset_intentions(train, k, args.seed, cache)
        print(f"k = {k}: {len(points)} points from {int(valid.sum())} endpoints -> {cache}")
        ax.scatter(ends[valid, 0], ends[valid, 1], s=2, c="0.6", label="endpoints (train)")
        ax.scatter(points[:, 0], points[:, 1], s=30, c="tab:red", marker="x", label="intentions")
        ax.set(title=f"k = {k}", xlabel="x (m, target frame)", ylabel="y (m)")
        ax.legend(loc="upper left")
    if args.plot:
        fig.tight_layout()
        fig.savefig(args.plot, dpi=100)
        print(f"-> {args.plot}")


if __name__ == "__main__":
    main()
