"""Draw predictions like the paper's Fig. 7 and Fig. 9 to PNG.

Fig. 7 (`--fig 7`): for each chosen scene, the predicted modes (green, the more opaque the
more probable, stars at the endpoints) over the scene with the ground truth (the house style
of `tools.draw_event`: target red, hazard blue, others purple; history dashed, future
dotted, footprints at the onset), and under it the risk curves r = R_0 / 999 over the
future: ground truth red, each mode's (the risk code along the mode) green, the APR head's
own prediction for the most probable mode dotted. Fig. 8 (`--fig 8`, several comma-separated
`--checkpoint`s, `cv` and `ca` allowed): the most probable mode of each model over the same
scenes. Fig. 9 (`--fig 9`): one scene per risk query level, the modes coloured by the level
that produced them (light: low, dark: high).
Everything is drawn in the target's frame at the onset, from the samples alone.

    python -m tools.draw_predictions --data DATA --checkpoint runs/train/risk_aware \
        --fig 7 --out docs/figures/fig7.png
    python -m tools.draw_predictions --data DATA --checkpoint ... --fig 9 --out fig9.png
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import torch
from matplotlib.axes import Axes

import risk
from predictor.contract.window import COLLISION_GROUPS
from predictor.evaluation import ModelResult, evaluate_model
from predictor.features import AGENT_LAYOUT, MAP_LAYOUT, OTHERS_LAYOUT
from predictor.model_sources import common_task, load_models, parse_models
from predictor.safety import ground_truth_risk
from predictor.samples import Samples, load_samples
from tools.draw_event import COLOURS

GREEN = "#2ca02c"


def _role(samples: Samples, e: int, n: int) -> str:
    """The role an agent slot is drawn with: slot 0 is the target (`predictor.samples`).

    Samples do not say which vehicle was the hazard (a model sees only what a car could
    observe), so the others are drawn alike.
    """
    return "target" if n == 0 else "background"


def draw_scene(ax: Axes, samples: Samples, e: int, radius: float) -> None:
    """Lanes, every agent's history and footprint, every vehicle's true future; sample e."""
    m, mv = samples.map[e], samples.map_valid[e]
    for poly, ok in zip(m, mv, strict=True):
        if ok.any():
            x, y = poly[ok, MAP_LAYOUT.index("x")], poly[ok, MAP_LAYOUT.index("y")]
            ax.plot(x, y, ls=(0, (6, 6)), color="0.75", lw=0.8, zorder=1)
    ix, iy = AGENT_LAYOUT.index("x"), AGENT_LAYOUT.index("y")
    starts: list[tuple[np.ndarray, str]] = []
    for n in range(samples.agents.shape[1]):
        ok = samples.agents_valid[e, n]
        if not ok[-1]:
            continue
        role = _role(samples, e, n)
        a = samples.agents[e, n]
        ax.plot(a[ok, ix], a[ok, iy], ls="--", color=COLOURS[role], lw=1.2, zorder=3)
        heading = np.arctan2(
            a[-1, AGENT_LAYOUT.index("heading_sin")], a[-1, AGENT_LAYOUT.index("heading_cos")]
        )
        box = risk.footprint_outline(
            a[-1, ix], a[-1, iy], heading,
            a[-1, AGENT_LAYOUT.index("length")], a[-1, AGENT_LAYOUT.index("width")],
        )  # fmt: skip
        ax.fill(box[:, 0], box[:, 1], color=COLOURS[role], alpha=0.85, zorder=4)
        starts.append((a[-1, [ix, iy]], role))
    gt = samples.future[e, 0]
    ok = samples.future_valid[e, 0]
    ax.plot(gt[ok, 0], gt[ok, 1], ls=":", color=COLOURS["target"], lw=2.0, zorder=5)
    o, ov = samples.others_future[e], samples.others_valid[e]
    ox, oy = OTHERS_LAYOUT.index("x"), OTHERS_LAYOUT.index("y")
    for v in range(o.shape[0]):
        if not ov[v].any():
            continue
        first = o[v, np.argmax(ov[v]), [ox, oy]]
        near = [(np.hypot(*(p - first)), r) for p, r in starts if r != "target"]
        role = min(near)[1] if near and min(near)[0] < 5.0 else "background"
        ax.plot(o[v, ov[v], ox], o[v, ov[v], oy], ls=":", color=COLOURS[role], lw=1.4, zorder=3)
    ax.set_xlim(-0.5 * radius, 1.5 * radius)
    ax.set_ylim(-0.4 * radius, 0.4 * radius)
    ax.set_aspect("equal")


def draw_modes(ax: Axes, r: ModelResult, e: int, colours: list[str] | None = None) -> None:
    """The top modes of sample e, opacity by probability (or the given colours)."""
    p = r.probabilities[e]
    for j in range(len(p)):
        xy = r.trajectories[e, j]
        colour = GREEN if colours is None else colours[j]
        alpha = 0.35 + 0.65 * float(p[j] / p.max()) if colours is None else 0.9
        ax.plot(xy[:, 0], xy[:, 1], ls="--", color=colour, lw=1.5, alpha=alpha, zorder=6)
        ax.scatter(*xy[-1], marker="*", s=70, color=colour, alpha=alpha, zorder=7)


def draw_risk(ax: Axes, r: ModelResult, samples: Samples, e: int, times: np.ndarray) -> None:
    """True and predicted risk curves of sample e."""
    truth = samples.future_risk[e, :, 2] * samples.future_valid[e, 0]
    ax.plot(times, truth, color=COLOURS["target"], lw=2.0, label="ground truth")
    p = r.probabilities[e]
    for j in range(len(p)):
        alpha = 0.35 + 0.65 * float(p[j] / p.max())
        label = "modes (risk code)" if j == 0 else None
        ax.plot(times, r.outcomes.risk_steps[e, j], color=GREEN, alpha=alpha, lw=1.2, label=label)
    if r.mode_risk is not None:
        ax.plot(times, r.mode_risk[e, 0, :, 2], color=GREEN, ls=":", lw=1.8, label="APR head")
    ax.set_ylim(-0.03, 1.05)
    ax.set_xlabel("s after onset")
    ax.set_ylabel("risk R_0 / 999")


def _title(samples: Samples, e: int, r: ModelResult) -> str:
    group = COLLISION_GROUPS[int(samples.group[e])]
    tc = samples.collision_time[e]
    what = f"collision at {tc:.2f} s" if np.isfinite(tc) else "no collision"
    p = float((r.probabilities[e] * r.outcomes.contact[e]).sum())
    return f"event {int(samples.event_id[e])} ({group}): {what}; P_coll {100 * p:.0f}%"


def pick_scenes(samples: Samples, n: int) -> list[int]:
    """Half collision and half non-collision samples (the paper's Fig. 7), riskiest first."""
    r_gt = ground_truth_risk(samples)
    collided = np.flatnonzero(samples.group > 0)
    safe = np.flatnonzero(samples.group == 0)
    safe = safe[np.argsort(-r_gt[safe], kind="stable")]
    want = n // 2
    chosen = list(collided[:want]) + list(safe[: n - min(want, len(collided))])
    return [int(i) for i in chosen[:n]]


def figure_7(
    r: ModelResult, samples: Samples, scenes: list[int], times: np.ndarray, out: Path, radius: float
) -> None:
    """Modes over each scene, risk curves under it; `times` `(Tf,)` s after onset."""
    fig, axes = plt.subplots(2, len(scenes), figsize=(5.2 * len(scenes), 6.5), dpi=110,
                             gridspec_kw={"height_ratios": [1.3, 1]}, squeeze=False)  # fmt: skip
    for c, e in enumerate(scenes):
        draw_scene(axes[0, c], samples, e, radius)
        draw_modes(axes[0, c], r, e)
        axes[0, c].set_title(_title(samples, e, r), fontsize=9)
        draw_risk(axes[1, c], r, samples, e, times)
    axes[1, 0].legend(fontsize=8, loc="upper left")
    fig.suptitle(f"{r.source.label}: top-6 modes (green) and risk curves", fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def figure_8(results: list[ModelResult], samples: Samples, scenes: list[int], out: Path,
             radius: float) -> None:  # fmt: skip
    """The most probable mode of each model over each scene."""
    # Not the roles' red, blue and purple.
    palette = [GREEN, "#ff7f0e", "#8c564b", "#17becf", "#bcbd22", "#e377c2", "#7f7f7f"]
    colours = [palette[i % len(palette)] for i in range(len(results))]
    fig, axes = plt.subplots(1, len(scenes), figsize=(5.2 * len(scenes), 3.6), dpi=110,
                             squeeze=False)  # fmt: skip
    for c, e in enumerate(scenes):
        ax = axes[0, c]
        draw_scene(ax, samples, e, radius)
        for r, colour in zip(results, colours, strict=True):
            xy = r.trajectories[e, 0]
            hit = " (contact)" if r.outcomes.contact[e, 0] else ""
            ax.plot(xy[:, 0], xy[:, 1], ls="--", color=colour, lw=1.6, zorder=6,
                    label=f"{r.source.label}{hit}")  # fmt: skip
            ax.scatter(*xy[-1], marker="*", s=70, color=colour, zorder=7)
        ax.set_title(_title(samples, e, results[-1]), fontsize=8)
        ax.legend(fontsize=7, loc="lower left")
    fig.suptitle("The most probable mode of each model", fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def figure_9(r: ModelResult, samples: Samples, out: Path, radius: float) -> None:
    """One scene per risk query level: the scene whose most probable mode came from it."""
    levels = r.source.risk_levels
    if r.risk_query is None or not levels:
        raise SystemExit(f"{r.source.label} has no risk intention queries")
    shades = plt.get_cmap("Greens")(np.linspace(0.35, 1.0, len(levels)))
    scenes = []
    for j in range(len(levels)):
        top = np.flatnonzero(r.risk_query[:, 0] == j)
        anywhere = np.flatnonzero((r.risk_query == j).any(axis=1))
        pool = top if len(top) else anywhere
        scenes.append(int(pool[0]) if len(pool) else None)
    fig, axes = plt.subplots(1, len(levels), figsize=(5.2 * len(levels), 3.6), dpi=110,
                             squeeze=False)  # fmt: skip
    for c, e in enumerate(scenes):
        ax = axes[0, c]
        if e is None:
            ax.set_title(f"level {levels[c]:g}: no mode on this split", fontsize=9)
            ax.axis("off")
            continue
        draw_scene(ax, samples, e, radius)
        colours = [matplotlib.colors.to_hex(shades[int(q)]) for q in r.risk_query[e]]
        draw_modes(ax, r, e, colours)
        ax.set_title(f"top mode from level {levels[c]:g}; {_title(samples, e, r)}", fontsize=8)
    handles = [
        plt.Line2D([], [], color=shades[j], ls="--", label=f"risk query {lv:g}")
        for j, lv in enumerate(levels)
    ]
    fig.legend(handles=handles, loc="lower center", ncol=len(levels), fontsize=8)
    fig.suptitle(f"{r.source.label}: modes by the risk query that produced them", fontsize=11)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(out)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument(
        "--checkpoint", required=True, help="a checkpoint or LABEL=PATH (Fig. 8: several)"
    )
    parser.add_argument("--fig", choices=("7", "8", "9"), default="7")
    parser.add_argument("--scenes", type=int, default=4, help="Fig. 7: scenes to draw")
    parser.add_argument("--events", help="Fig. 7: comma-separated event ids instead")
    parser.add_argument("--radius", type=float, default=50.0)
    parser.add_argument("--cache", type=Path, help="sample cache (default: beside the data)")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    sources = load_models(parse_models(args.checkpoint))
    if args.fig != "8" and len(sources) != 1:
        raise SystemExit(f"--fig {args.fig} draws one model; Fig. 8 compares several")
    source = sources[-1]
    task = common_task(sources)
    samples = load_samples(args.data, args.split, task, args.cache or True)
    if args.events:
        wanted = [int(x) for x in args.events.split(",")]
        scenes = [int(np.flatnonzero(samples.event_id == w)[0]) for w in wanted]
    else:
        scenes = pick_scenes(samples, args.scenes)
    keep = sorted(set(scenes)) if args.fig != "9" else list(range(len(samples)))
    subset = samples.subset(np.asarray(keep))
    at = [keep.index(e) for e in scenes]
    if args.fig == "8":
        results = [evaluate_model(s, subset, task) for s in sources]
        figure_8(results, subset, at, args.out, args.radius)
        print(f"-> {args.out}")
        return
    result = evaluate_model(source, subset, task)
    if args.fig == "7":
        figure_7(result, subset, at, task.future_times, args.out, args.radius)
    else:
        figure_9(result, subset, args.out, args.radius)
    print(f"-> {args.out}")


if __name__ == "__main__":
    main()
