"""The figures and distribution tables of docs/realism.md (`tools.realism`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cosim.events import STEER_START_SPEED
from tools.realism_measures import (
    AHEAD_RANGE,
    BRAKE_ON,
    FAST_AHEAD,
    STIMULUS_DECEL,
    EventMeasures,
    braking_peaks,
    measure_values,
)
from tools.realism_studies import (
    DECEL_RANGE,
    DINAKAR_SHARES,
    G_ACC,
    HUNDRED_CAR_DECEL,
    REACTION_RANGE,
    WEIR_LAT,
    cite,
)

POPULATIONS = ("v2", "v3")
ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "realism"


def figure_hist(
    name: str,
    title: str,
    unit: str,
    data: dict[str, np.ndarray],
    bins: np.ndarray,
    marks: list[tuple[float, str]] = (),  # type: ignore[assignment]
    band: tuple[float, float, str] | None = None,
) -> str:
    """A histogram of each population's values with published figures marked; its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6), dpi=110)
    if band is not None:
        ax.axvspan(band[0], band[1], color="#cfe8cf", alpha=0.6, label=band[2])
    colours = {"v2": "#999999", "v3": "#d62728"}
    for pop, values in data.items():
        if values.size:
            weights = np.full(values.size, 100.0 / values.size)
            ax.hist(np.clip(values, bins[0], bins[-1]), bins=list(bins), weights=weights,
                    histtype="step", linewidth=1.8, color=colours[pop],
                    label=f"{pop} (n={values.size}, median {np.median(values):.2f})")  # fmt: skip
    for x, label in marks:
        ax.axvline(x, color="#1f5bd6", linestyle="--", linewidth=1.0)
        ax.annotate(label, (x, ax.get_ylim()[1] * 0.92), rotation=90, fontsize=7,
                    ha="right", va="top", color="#1f5bd6")  # fmt: skip
    ax.set_xlabel(f"{title} ({unit})")
    ax.set_ylabel("% of events")
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    path = FIGURES / f"{name}.png"
    fig.savefig(path)
    plt.close(fig)
    return f"realism/{name}.png"


def figure_ahead(ms: dict[str, list[EventMeasures]]) -> str:
    """Target speed at +5 s against the speed of the vehicle ahead of it then."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 4), dpi=110, sharey=True)
    for ax, pop in zip(axes, POPULATIONS, strict=True):
        free = [m for m in ms[pop] if not m.collision]
        ahead = [m for m in free if m.ahead_speed_5s is not None]
        none = [m for m in free if m.ahead_speed_5s is None]
        ax.scatter([m.ahead_speed_5s for m in ahead], [m.speed_5s / max(m.onset_speed, 0.1)
                   for m in ahead], s=6, alpha=0.5, color="#d62728")  # fmt: skip
        ax.axhline(0.5, color="#1f5bd6", linestyle="--", linewidth=1.0)
        ax.axvline(FAST_AHEAD, color="#1f5bd6", linestyle=":", linewidth=1.0)
        ax.set_title(f"{pop}: {len(ahead)} with a vehicle ahead, {len(none)} without", fontsize=9)
        ax.set_xlabel("speed of the vehicle ahead at +5 s (m/s)")
    axes[0].set_ylabel("target speed at +5 s / at onset")
    fig.tight_layout()
    FIGURES.mkdir(parents=True, exist_ok=True)
    path = FIGURES / "speed_vs_ahead.png"
    fig.savefig(path)
    plt.close(fig)
    return "realism/speed_vs_ahead.png"


def _pct(values: np.ndarray, q: float) -> str:
    return f"{np.percentile(values, q):.2f}" if values.size else "-"


def _row(label: str, unit: str, data: dict[str, np.ndarray]) -> str:
    cells = []
    for pop in POPULATIONS:
        v = data[pop]
        cells.append(
            f"{v.size} | {_pct(v, 10)} / {_pct(v, 50)} / {_pct(v, 90)}" if v.size else "0 | -"
        )
    return f"| {label} ({unit}) | " + " | ".join(cells) + " |"


def distributions(ms: dict[str, list[EventMeasures]]) -> list[str]:
    def data(name: str, free_only: bool = True) -> dict[str, np.ndarray]:
        return {p: measure_values(ms[p], name, free_only) for p in POPULATIONS}

    lines = [
        "## Distributions",
        "",
        "Columns: events with the measure, then its 10th / 50th / 90th percentile.",
        "",
        "| measure | v2 n | v2 p10 / p50 / p90 | v3 n | v3 p10 / p50 / p90 |",
        "|---|---|---|---|---|",
    ]
    peaks = {p: braking_peaks([m for m in ms[p] if not m.collision]) for p in POPULATIONS}
    rows = [
        ("speed drop over the 5 s", "m/s", data("speed_drop")),
        ("peak deceleration of braking targets", "m/s^2", peaks),
        ("braking duration (decel >= 1 m/s^2)", "s", data("brake_duration")),
        ("brake reaction time", "s", data("brake_reaction")),
        ("peak lateral acceleration", "m/s^2", data("peak_lat_accel")),
        ("lateral displacement", "m", data("lateral_displacement")),
        ("min TTC (events.parquet)", "s", data("min_ttc")),
        ("time to hand-back", "s", data("recovered_time")),
    ]
    for label, unit, d in rows:
        lines.append(_row(label, unit, d))
    onset_braking = {
        p: sum(m.braking_at_onset for m in ms[p] if not m.collision) for p in POPULATIONS
    }
    lead = {p: float(np.median([m.stimulus_lead for m in ms[p]])) for p in POPULATIONS}
    lines += [
        "",
        "Brake reaction time: from the stimulus, as the brake-reaction studies time it (the "
        "hazard's first visible action, read from its track: a leader's deceleration above "
        f"{STIMULUS_DECEL:g} m/s^2, an intruder moving towards the target's lane faster than "
        f"{STEER_START_SPEED:g} m/s, up to the onset; median v2 {lead['v2']:.2f} s, v3 "
        f"{lead['v3']:.2f} s before the onset), to the target's first deceleration of at "
        f"least {BRAKE_ON:g} m/s^2 held 0.15 s; targets already braking at the onset (SUMO's own "
        f"car-following, before the driver took over) date none and are left out (v2 "
        f"{onset_braking['v2']}, v3 {onset_braking['v3']}). Lateral acceleration: speed x yaw "
        "rate over 0.25 s (a 5-frame mean: one step in the recorded heading, such as SUMO's "
        "own when it takes a car over, is no manoeuvre). Lateral displacement: the largest "
        "offset from where the target was on its lane's centre path (its lanes at onset, along "
        "the edges it drove).",
        "",
    ]
    h100 = HUNDRED_CAR_DECEL[0]
    mean, _, p5, p95 = WEIR_LAT
    figs = {
        "speed_drop": figure_hist(
            "speed_drop", "speed drop from onset to +5 s", "m/s", data("speed_drop"),
            np.linspace(-5, 30, 36),
        ),
        "peak_decel": figure_hist(
            "peak_decel", "peak deceleration of braking targets", "m/s^2", peaks,
            np.linspace(3, 10, 29), [(h100, "100-Car 0.50 g")],
            (DECEL_RANGE[0], DECEL_RANGE[1], "SHRP2 0.23-1.09 g"),
        ),
        "brake_duration": figure_hist(
            "brake_duration", "time braking at >= 1 m/s^2", "s", data("brake_duration"),
            np.linspace(0, 5, 26),
        ),
        "brake_reaction": figure_hist(
            "brake_reaction", "brake reaction time", "s", data("brake_reaction"),
            np.linspace(0, 3, 31),
            [(0.725, "Green: expected"), (0.90, "100-Car 0.90"), (1.25, "Green: unexpected"),
             (1.5, "Green: surprise")],
            (REACTION_RANGE[0], REACTION_RANGE[1], "published range"),
        ),
        "peak_lat_accel": figure_hist(
            "peak_lat_accel", "peak lateral acceleration", "m/s^2", data("peak_lat_accel"),
            np.linspace(0, 10, 41), [(mean, "SAE 766060 mean 0.44 g")],
            (p5, p95, "SAE 766060 5th-95th percentile"),
        ),
        "lateral_displacement": figure_hist(
            "lateral_displacement", "largest lateral offset from the lane centre path", "m",
            data("lateral_displacement"), np.linspace(0, 6, 31), [(3.5, "one lane (3.5 m)")],
        ),
        "min_ttc": figure_hist(
            "min_ttc", "smallest TTC with the hazard after onset", "s", data("min_ttc", False),
            np.linspace(0, 8, 33), [(3.0, "SUMO ssm default threshold")],
        ),
        "recovered_time": figure_hist(
            "recovered_time", "time from onset to the hand-back", "s", data("recovered_time"),
            np.linspace(0, 5, 26),
        ),
        "speed_vs_ahead": figure_ahead(ms),
    }  # fmt: skip
    lines += [
        f"![speed drop]({figs['speed_drop']})",
        "",
        "The issue's complaint was v2's: targets braking to a stand behind hazards that drive "
        "on. v3's drop is that of a brake that comes off.",
        "",
        f"![peak deceleration]({figs['peak_decel']})",
        "",
        f"Published: 100-Car struck drivers braked at 0.50 g (SD 0.27; {cite('hundred_car')}); "
        f"SHRP2 drivers' emergency decelerations ranged from 0.23 g to 1.09 g "
        f"({cite('wood_zhang')}); of the braking through drivers of SHRP2 left-turn "
        "conflicts, 100 % reached 0.4 g, 99 % 0.5 g, 90 % 0.6 g, 58 % 0.7 g and 30 % 0.8 g "
        f"({cite('dinakar')}). Here (all braking targets, collisions included):",
        "",
        "| reached | " + " | ".join(f"{g:g} g" for g in DINAKAR_SHARES) + " |",
        "|---|" + "---|" * len(DINAKAR_SHARES),
        "| SHRP2 LTAP/OD | " + " | ".join(f"{v} %" for v in DINAKAR_SHARES.values()) + " |",
    ]
    for pop in POPULATIONS:
        all_peaks = braking_peaks(ms[pop])
        cells = [f"{100 * np.mean(all_peaks >= g * G_ACC):.0f} %" for g in DINAKAR_SHARES]
        lines.append(f"| {pop} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "The friction limit of the model is mu g = 8.8 m/s^2 (0.9 g): no target can reach "
        "1.09 g; a closed-loop v3 driver brakes as hard as the vehicle ahead needs, up to its "
        "planned maximum, so fewer reach the SHRP2 levels than v2's full brakes.",
        "",
        f"![braking duration]({figs['brake_duration']})",
        "",
        f"![brake reaction]({figs['brake_reaction']})",
        "",
        "Published: drivers fully aware of when and where the signal comes move the foot to "
        "the brake in about 0.70-0.75 s, respond to an unexpected but common signal (a lead "
        f"car's brake lights) in about 1.25 s, to a surprise in about 1.5 s ({cite('green')}); "
        "in naturalistic rear-end crashes and near-crashes braking typically starts less than "
        "a second after the lead vehicle's looming crosses a threshold, faster at higher "
        f"urgency ({cite('markkula')}); the 100-Car struck drivers re-applied the brake after "
        f"0.90 s (SD 0.15; {cite('hundred_car')}); SHRP2 drivers in crashes took 0.487 s "
        f"longer to react than in matched near-crashes ({cite('wood_zhang')}). The paper's "
        "volunteers drove knowing hazards would come: the expected end of that range.",
        "",
        f"![lateral acceleration]({figs['peak_lat_accel']})",
        "",
        "Published: swerving round a box dropped in the road at 50 mph, drivers reached "
        "0.44 g (SD 0.14 over 61 tests, so 0.15 g at the 5th and 0.72 g at the 95th "
        f"percentile; {cite('weir')}). Swerving targets are the ones that matter here: "
        "targets that only braked keep to their lane's bend.",
        "",
        f"![lateral displacement]({figs['lateral_displacement']})",
        "",
        "For scale: a naturalistic lane change takes 6.28 s on average (SD 2.0, 7,192 single "
        f"lane changes; {cite('lee')}); an evasive swerve is a lane change in a second or two.",
        "",
        f"![min TTC]({figs['min_ttc']})",
        "",
        "min TTC over all events (collisions reach 0); null where the target never closed in "
        "on the hazard ahead of it.",
        "",
        f"![hand-back]({figs['recovered_time']})",
        "",
        "v2 never hands back (its drivers keep the car to the window's end: `recovered_time` is "
        "null for v1 and v2).",
        "",
        f"![speed at +5 s]({figs['speed_vs_ahead']})",
        "",
        "Each non-collision event with a vehicle ahead of the target at +5 s (on its path, "
        f"footprints overlapping sideways, within {AHEAD_RANGE:g} m): the target's speed at "
        "+5 s over its speed at the onset, against that vehicle's speed. The issue's target: "
        f"right of the dotted line ({FAST_AHEAD:g} m/s), at least 90 % above the dashed one.",
    ]
    return lines
