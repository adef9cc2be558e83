"""Draw the DRF of one vehicle, like the paper's Fig. 4b, as a visual check of `risk.drf`.

    python -m tools.draw_drf            # writes docs/drf_curved.png and docs/drf_straight.png

Curved: 10 m/s on a 50 m turning radius (yaw rate 0.2 rad/s, turning left), as in Fig. 4b.
Straight: the same speed, yaw rate 0. The field is normalised to 0..1 (its peak A is 1).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Rectangle

import risk

DOCS = Path(__file__).resolve().parents[1] / "docs"
SPEED = 10.0  # m/s
RADIUS = 50.0  # m
LENGTH, WIDTH = 4.5, 1.8  # m, the target's footprint


def draw(yaw_rate: float, title: str, path: Path) -> None:
    """Render the field of a target at the origin heading +x, with its predicted path."""
    x, y = np.meshgrid(np.linspace(-8, 40, 481), np.linspace(-10, 16, 261))
    field = risk.drf(x, y, SPEED, yaw_rate)
    field = field / field.max()
    fig, ax = plt.subplots(figsize=(8.0, 4.8), dpi=120)
    mesh = ax.pcolormesh(x, y, field, cmap="jet", vmin=0.0, vmax=1.0, shading="auto")
    fig.colorbar(mesh, ax=ax, label="DRF (normalised)", shrink=0.75)
    s = np.linspace(0, 45, 200)  # beyond s_max = 35 m, where the field ends
    if yaw_rate:
        k = yaw_rate / SPEED
        path_x, path_y = np.sin(k * s) / k, (1 - np.cos(k * s)) / k
    else:
        path_x, path_y = s, 0 * s
    ax.plot(path_x, path_y, "w--", lw=1, label="constant turn rate and velocity path")
    ax.add_patch(
        Rectangle((-LENGTH / 2, -WIDTH / 2), LENGTH, WIDTH, fc="white", ec="black", label="target")
    )
    ax.set(xlabel="x, forward (m)", ylabel="y, left (m)", title=title, aspect="equal")
    ax.set_xlim(-8, 40)
    ax.set_ylim(-10, 16)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DOCS, help="folder for the PNGs")
    args = parser.parse_args()
    draw(
        SPEED / RADIUS,
        f"DRF at {SPEED:g} m/s, turning radius {RADIUS:g} m (left)",
        args.out / "drf_curved.png",
    )
    draw(0.0, f"DRF at {SPEED:g} m/s, driving straight", args.out / "drf_straight.png")


if __name__ == "__main__":
    main()
