"""How realistic the drivers are: the v2 and v3 populations against published driving studies.

Makes (or reads) one dataset per population on the four training nets (`cosim dataset`),
measures every event's target from the recorded tables (speed drop over the 5 s after onset,
peak deceleration, braking duration, brake reaction time, peak lateral acceleration, lateral
displacement, min TTC, time to hand-back, speed at +5 s against the vehicle ahead then), and
writes docs/realism.md with its figures in docs/realism/, beside the published figures of
naturalistic-driving and simulator studies, and the issue's targets measured.

    python -m tools.realism [--events 800] [--data-dir runs/realism] [--workers 1]
    python -m tools.realism --summary RUN_DIR...      # print the measures of run folders

The tool is four modules: this one (the datasets, the commands it runs and the report),
`tools.realism_measures` (what is measured of each event), `tools.realism_studies` (the
published figures and their citations) and `tools.realism_figures` (the figures and the
distribution tables).

The datasets are made once (`cosim dataset` finishes or keeps a folder made with the same
arguments); the other figures of the report come from their own commands, run by hand and
passed in: `--table-ii`, `--offroad`, `--bench`, `--ssm-check` (see docs/realism.md).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq

from cosim.nets import DATASET_NETS
from tools import offroad, ssm_check
from tools.realism_figures import POPULATIONS, ROOT, distributions
from tools.realism_measures import (
    FAST_AHEAD,
    LAST,
    NEARLY_STANDING,
    STANDING,
    START_UP,
    STOP_LINE,
    EventMeasures,
    braking_peaks,
    measure,
    measure_values,
    run_folders,
    standing_elsewhere,
    summary,
    targets,
)
from tools.realism_studies import DECEL_RANGE, HUNDRED_CAR_DECEL, REACTION_RANGE
from tools.table_ii import PAPER, from_dataset

DOC = ROOT / "docs" / "realism.md"


def build_dataset(folder: Path, drivers: str, events: int, seed: int, workers: int) -> None:
    """`cosim dataset` for one population (kept or finished if it is there already)."""
    cmd = [
        sys.executable, "-m", "cosim", "dataset", "--out", str(folder), "--events", str(events),
        "--nets", ",".join(DATASET_NETS), "--seed", str(seed), "--workers", str(workers),
        "--drivers", drivers,
    ]  # fmt: skip
    subprocess.run(cmd, check=True)


def dataset_command(folder: Path, drivers: str, events: int, seed: int, workers: int) -> str:
    """The command that makes (or finishes) a population's dataset."""
    return (
        f"cosim dataset --out {folder} --events {events} --nets {','.join(DATASET_NETS)} "
        f"--seed {seed} --workers {workers} --drivers {drivers}"
    )


def cv_min_fde(folder: Path) -> tuple[float, int, str]:
    """Constant velocity's non-collision minFDE (m) on the test split, its samples, command."""
    out = folder / "eval_cv"
    cmd = ["cosim", "evaluate", "--data", str(folder), "--models", "cv", "--split", "test"]
    cmd += ["--out", str(out), "--overwrite"]
    subprocess.run([sys.executable, "-m", *cmd], check=True, capture_output=True)
    doc = json.loads((out / "metrics.json").read_text())
    group = doc["models"]["cv"]["classical"]["k=1"]["non_collision"]
    return float(group["minFDE"]), int(group["count"]), " ".join(cmd)


@dataclass
class Share:
    """One Table II row: the dataset's share (%, over the nets the paper's mix holds for)."""

    block: str
    name: str
    share: float
    paper: float


def table_ii_shares(folder: Path) -> list[Share]:
    """Table II's rows from a dataset's run summaries (as `tools.table_ii --data` sums them)."""
    summaries = from_dataset(folder)
    nets = sorted(summaries)
    ramp = [n for n in nets if summaries[n].get("merges_possible")]
    fields = {"conflict": "by_conflict", "collision": "by_collision", "maneuver": "by_maneuver"}
    out = []
    for block, field in fields.items():
        over = ramp if block == "conflict" and ramp else nets
        counts: list[dict[str, int]] = [summaries[n][field] for n in over]  # type: ignore[misc]
        total = sum(sum(c.values()) for c in counts)
        for name, paper in PAPER[block].items():
            got = sum(c.get(name, 0) for c in counts)
            out.append(Share(block, name, 100.0 * got / max(total, 1), float(paper)))
    return out


def bench(hazards: int, repeat: int) -> tuple[dict[str, float], str]:
    """Events per core-hour of v2 and v3 (`tools.bench_events`), and its command."""
    with tempfile.TemporaryDirectory() as tmp:
        figures = Path(tmp) / "bench.json"
        args = ["--hazards", str(hazards), "--targets", "8", "--drivers", ",".join(POPULATIONS)]
        args += ["--repeat", str(repeat), "--no-doc"]
        cmd = [sys.executable, "-m", "tools.bench_events", *args, "--json", str(figures)]
        subprocess.run(cmd, check=True, capture_output=True)
        rows = json.loads(figures.read_text())["rows"]
    per_hour = {}
    for row in rows:
        drivers = str(row["figure"]).rsplit("drivers ", 1)[1]
        per_hour[drivers] = float(str(row["value"]).replace(",", ""))
    return per_hour, " ".join(["python -m tools.bench_events", *args])


def verdict(ok: bool) -> str:
    """The report's word for a target."""
    return "**pass**" if ok else "**miss**"


def write_report(
    args: argparse.Namespace,
    folders: dict[str, Path],
    ms: dict[str, list[EventMeasures]],
    cv: dict[str, tuple[float, int, str]],
    shares: dict[str, list[Share]],
    off: dict[str, offroad.OffRoad],
    teleports: dict[str, int],
    per_hour: tuple[dict[str, float], str] | None,
    ssm_section: str | None,
) -> str:
    """The markdown of docs/realism.md, figures written alongside."""
    command = " ".join(["python -m tools.realism", *sys.argv[1:]])
    tg = {pop: targets(ms[pop]) for pop in POPULATIONS}
    free = {pop: [m for m in ms[pop] if not m.collision] for pop in POPULATIONS}
    lines = [
        "# Realism of the synthetic drivers: v2 and v3 against driving studies",
        "",
        f"Generated by `{command}`; every figure below comes from that command (the commands "
        "it ran are named beside their figures). Regenerate with the same command: the "
        "datasets are kept and reused.",
        "",
        "## The datasets",
        "",
        "| population | events | non-collision | made with |",
        "|---|---|---|---|",
    ]
    for pop in POPULATIONS:
        cmd = dataset_command(folders[pop], pop, args.events, args.seed, args.workers)
        lines.append(f"| {pop} | {len(ms[pop])} | {len(free[pop])} | `{cmd}` |")
    lines += [
        "",
        "Every measure is of the target, from its recorded tracks (`tracks.parquet`, 20 Hz) "
        "after the onset, up to its first contact where it has one (what a hit car does is "
        "no evasive manoeuvre); distributions are over the events without a collision unless "
        "said otherwise. Events whose target left the network within its window are left out "
        f"(v2: {len(_all_events(folders['v2'])) - len(ms['v2'])}, "
        f"v3: {len(_all_events(folders['v3'])) - len(ms['v3'])}).",
        "",
        "## The issue's targets, measured",
        "",
        "| target | v3 | v2 | v3 |",
        "|---|---|---|---|",
    ]
    v3, v2 = tg["v3"], tg["v2"]

    def share(a: int, b: int) -> str:
        return f"{a} of {b} ({100 * a / max(b, 1):.1f} %)"

    lines.append(
        f"| speed at +5 s at least half the onset speed, non-collision events whose vehicle "
        f"ahead at +5 s drives >= {FAST_AHEAD:g} m/s (goal: >= 90 %) "
        f"| {share(v3.fast_ahead_kept_half, v3.fast_ahead)} "
        f"| {share(v2.fast_ahead_kept_half, v2.fast_ahead)} "
        f"| {verdict(v3.fast_ahead_kept_half >= 0.9 * v3.fast_ahead)} |"
    )
    other = {p: tg[p].standing - tg[p].standing_behind_standing - tg[p].standing_at_lane_end
             for p in POPULATIONS}  # fmt: skip
    lines.append(
        f"| standing (< {STANDING:g} m/s) at +5 s without a collision: behind a vehicle "
        f"below {NEARLY_STANDING:g} m/s within 30 m, at +5 s or in the {START_UP:g} s before "
        f"(a queue setting off) / on a junction or within {STOP_LINE:g} m "
        "of its lane's end (a light, a right of way) / neither, listed below (goal: only "
        "behind a (nearly) standing vehicle) "
        f"| {v3.standing}: {v3.standing_behind_standing} / {v3.standing_at_lane_end} / "
        f"{other['v3']} | {v2.standing}: {v2.standing_behind_standing} / "
        f"{v2.standing_at_lane_end} / {other['v2']} | {verdict(other['v3'] == 0)} |"
    )
    elsewhere = standing_elsewhere(ms["v3"])
    lines.append(
        "| handed back within the window, non-collision events (goal: >= 90 %) "
        f"| {share(v3.handed_back, v3.non_collision)} "
        f"| {share(v2.handed_back, v2.non_collision)} "
        f"| {verdict(v3.handed_back >= 0.9 * v3.non_collision)} |"
    )
    rt = {p: measure_values(ms[p], "brake_reaction") for p in POPULATIONS}
    rt_ok = bool(rt["v3"].size) and REACTION_RANGE[0] <= np.median(rt["v3"]) <= REACTION_RANGE[1]
    lines.append(
        f"| median brake reaction time within the published {REACTION_RANGE[0]:g}-"
        f"{REACTION_RANGE[1]:g} s (below) | {np.median(rt['v3']):.2f} s "
        f"| {np.median(rt['v2']):.2f} s | {verdict(rt_ok)} |"
    )
    pk = {p: braking_peaks(ms[p]) for p in POPULATIONS}
    pk_ok = bool(pk["v3"].size) and bool(
        (pk["v3"] <= DECEL_RANGE[1] + 1e-9).all()
        and abs(np.median(pk["v3"]) - HUNDRED_CAR_DECEL[0]) <= HUNDRED_CAR_DECEL[1]
    )
    lines.append(
        f"| peak decelerations of braking targets within SHRP2's {DECEL_RANGE[0]:.1f}-"
        f"{DECEL_RANGE[1]:.1f} m/s^2, median within the 100-Car 0.50 g +- 0.27 g "
        f"| median {np.median(pk['v3']):.2f}, max {pk['v3'].max():.2f} m/s^2 "
        f"| median {np.median(pk['v2']):.2f}, max {pk['v2'].max():.2f} m/s^2 | {verdict(pk_ok)} |"
    )
    worst = {p: max(abs(r.share - r.paper) for r in shares[p]) for p in POPULATIONS}
    lines.append(
        "| `tools.table_ii --data` on the dataset: largest gap of any Table II row "
        f"(goal: <= 10 pp; rows below) | {worst['v3']:.1f} pp | {worst['v2']:.1f} pp "
        f"| {verdict(worst['v3'] <= 10.0)} |"
    )
    lines.append(
        "| targets off the road while driving (`python -m tools.offroad DATASET`), "
        f"teleports (run.json) | {off['v3'].while_driving}, {teleports['v3']} "
        f"| {off['v2'].while_driving}, {teleports['v2']} "
        f"| {verdict(off['v3'].while_driving == 0 and teleports['v3'] == 0)} |"
    )
    lines.append(
        "| constant velocity's non-collision minFDE on the test split (no goal: reported; "
        f"the paper's 5.4 m) | {cv['v3'][0]:.2f} m ({cv['v3'][1]} samples) "
        f"| {cv['v2'][0]:.2f} m ({cv['v2'][1]} samples) | - |"
    )
    if per_hour is not None:
        rate, _ = per_hour
        ok = rate["v3"] >= 0.9 * rate["v2"]
        lines.append(
            "| events per core-hour (`tools.bench_events`, below; goal: v3 >= 90 % of v2) "
            f"| {rate['v3']:,.0f} ({100 * rate['v3'] / rate['v2']:.0f} % of v2) "
            f"| {rate['v2']:,.0f} | {verdict(ok)} |"
        )
    if elsewhere:
        lines += ["", "v3's targets standing at +5 s neither behind a (nearly) standing vehicle "
                  "nor at a junction:", ""]  # fmt: skip
        for m in elsewhere:
            ahead = (
                "nothing ahead on its path"
                if m.ahead_speed_5s is None
                else f"vehicle ahead at {m.ahead_speed_5s:.2f} m/s, {m.ahead_gap_5s:.1f} m"
            )
            lines.append(
                f"- event {m.event_id} ({m.net}, {m.conflict_type}, {m.maneuver}): onset speed "
                f"{m.onset_speed:.1f} m/s, {ahead}"
            )
    lines += ["", "Commands behind the rows:", ""]
    for pop in POPULATIONS:
        lines.append(f"- CV minFDE, {pop}: `{cv[pop][2]}`")
        lines.append(f"- Table II, {pop}: `python -m tools.table_ii --data {folders[pop]}`")
        lines.append(f"- off the road, {pop}: `python -m tools.offroad {folders[pop]}`")
    if per_hour is not None:
        lines.append(f"- events per core-hour: `{per_hour[1]}` (CPU time, one core)")
    lines += [
        "",
        "### Table II rows",
        "",
        "| block | row | v3 | v2 | paper |",
        "|---|---|---|---|---|",
    ]
    for r3, r2 in zip(shares["v3"], shares["v2"], strict=True):
        lines.append(
            f"| {r3.block} | {r3.name} | {r3.share:.1f} % ({r3.share - r3.paper:+.1f}) "
            f"| {r2.share:.1f} % ({r2.share - r2.paper:+.1f}) | {r3.paper:g} % |"
        )
    lines += ["", *table_ii_notes(folders, shares), ""]
    lines += ["", *make_run_compare(args.data_dir), ""]
    lines += ["", *distributions(ms), ""]
    if ssm_section is not None:
        lines += [
            "## Surrogate safety measures against SUMO's ssm device",
            "",
            "`min_ttc`, `max_drac` and `min_thw` of `events.parquet` (`cosim/ssm.py`) against "
            "what SUMO's own ssm device logs step by step for the same target and hazard over "
            "the same frames, on rear-end events (`tools/ssm_check.py`; TGAP is SUMO's time "
            "gap, the events' time headway). Two sets of frames: those from the onset until "
            "SUMO first maps the target onto another lane (the measures recomputed from the "
            "tracks with `cosim.ssm`), and the whole window (onset to +4.95 s or the contact: "
            "the events' columns themselves):",
            "",
            ssm_section,
            "",
            *SSM_NOTES,
            "",
        ]
    return "\n".join(lines) + "\n"


SSM_NOTES = [
    "Why they differ where they do:",
    "",
    "- **Lanes against footprints.** SUMO's device follows lanes: once a swerving target's "
    "centre crosses into the next lane SUMO maps it there and its leader is whoever leads in "
    "that lane. The events' measures follow footprints: the hazard stays ahead on the "
    "target's path as long as the two overlap sideways, which a half-finished swerve (a "
    "target braking hard while it steers) keeps doing for seconds. Over the whole window "
    "this is most of the difference; over the frames the target keeps its onset lane the two "
    "agree closely (the first three rows).",
    "- **Speeds.** The tracks record a driven target's model speed at the end of each step; "
    "SUMO takes a car moved with `moveToXY` at its displacement over the step, a mean: a car "
    "braking at 6 m/s^2 differs by 0.15 m/s, and TTC (gap / closing speed) and DRAC "
    "(closing speed^2 / 2 gap) inherit it, DRAC twice.",
    "- **Contact.** At the contact frame the events' gap is gone (TTC and time headway 0, "
    "DRAC undefined); SUMO's last logged step still has a gap of a few decimetres (TGAP "
    "0.1 s) and a DRAC that grows without bound as the gap closes: near contacts the maxima "
    "are large and differ in proportion.",
    "- **Rounding.** SUMO writes two decimals: a DRAC of a few tenths of a m/s^2 is a few "
    "percent off by that alone.",
]


def table_ii_notes(folders: dict[str, Path], shares: dict[str, list[Share]]) -> list[str]:
    """Which Table II rows miss, and what the events behind them are."""
    counts: dict[str, dict[tuple[str, str, bool], int]] = {}
    unacted: dict[str, int] = {}  # hit before the driver acted at all
    for pop, folder in folders.items():
        c: dict[tuple[str, str, bool], int] = {}
        for e in _all_events(folder):
            key = (str(e["net"]), str(e["maneuver"]), bool(e["collision"]))
            c[key] = c.get(key, 0) + 1
            if e["maneuver"] == "none" and e["collision"] and e["reaction_time"] is None:
                unacted[pop] = unacted.get(pop, 0) + 1
        counts[pop] = c
    lines = []
    for pop in POPULATIONS:
        far = [r for r in shares[pop] if abs(r.share - r.paper) > 10.0]
        if far:
            rows = ", ".join(f"{r.name} {r.share - r.paper:+.1f} pp" for r in far)
            lines.append(f"Rows more than 10 pp from the paper, {pop}: {rows}.")
    lines.append("")

    def n(pop: str, maneuver: str, collision: bool | None = None, net: str | None = None) -> int:
        return sum(
            v for (nt, m, col), v in counts[pop].items()
            if m == maneuver and (collision is None or col == collision)
            and (net is None or nt == net)
        )  # fmt: skip

    lines += [
        "What is behind the manoeuvre rows: `none` is, in "
        f"{n('v3', 'none', True)} of v3's {n('v3', 'none')} events (v2: {n('v2', 'none', True)} "
        f"of {n('v2', 'none')}), a target hit before what its driver did reached the labels' "
        "thresholds (3 m/s^2 held 0.15 s, 0.5 m sideways; the labels stop at the contact), in "
        f"{unacted.get('v3', 0)} (v2: {unacted.get('v2', 0)}) before its driver acted at all; "
        "the paper lists no such events. `braking_only` comes most from "
        f"urban_intersection ({n('v3', 'braking_only', net='urban_intersection')} of v3's "
        f"{n('v3', 'braking_only')}, v2 {n('v2', 'braking_only', net='urban_intersection')} of "
        f"{n('v2', 'braking_only')}), where targets drive at 5-7 m/s: a v3 driver slower than "
        "7 m/s when its swerve is due changes no lane (it would stand across two lanes of a "
        "queue); one whose first action the swerve is dodges within its lane, one that braked "
        "first, by then nearly standing, only brakes. The paper's drives had no such street.",
    ]
    return lines


def make_run_compare(root: Path) -> list[str]:
    """The issue's `make run` (ring_merge, 50 hazards, seed 1) with v2 and v3, side by side."""
    lines = [
        "## The issue's `make run`, with v2 and v3",
        "",
        "The issue's numbers came from `make run` (ring_merge, 50 hazards, seed 1) with v2. "
        "Here is that run with each population (`--predictor none`: the predictor only "
        "watches):",
        "",
        "| drivers | command | non-collision | median speed at onset / +5 s (m/s) "
        "| standing at +5 s | of them while the hazard drives >= 8 m/s |",
        "|---|---|---|---|---|---|",
    ]
    for pop in POPULATIONS:
        out = root / f"make_run_{pop}"
        cmd = ["cosim", "run", "--net", "ring_merge", "--hazards", "50", "--seed", "1"]
        cmd += ["--predictor", "none", "--drivers", pop, "--out", str(out)]
        if not (out / "run.json").is_file():
            subprocess.run([sys.executable, "-m", *cmd, "--overwrite"], check=True,
                           capture_output=True)  # fmt: skip
        ms = [m for m in measure(out) if not m.collision]
        hazard = _hazard_speed_5s(out)
        standing = [m for m in ms if m.speed_5s < STANDING]
        fast = [m for m in standing if hazard.get(m.event_id, 0.0) >= 8.0]
        lines.append(
            f"| {pop} | `{' '.join(cmd)}` | {len(ms)} "
            f"| {np.median([m.onset_speed for m in ms]):.1f} / "
            f"{np.median([m.speed_5s for m in ms]):.1f} | {len(standing)} | {len(fast)} |"
        )
    return lines


def _hazard_speed_5s(folder: Path) -> dict[int, float]:
    tracks = pq.read_table(
        folder / "tracks.parquet", columns=["event_id", "frame", "role", "speed"]
    )
    last = tracks.filter(
        pc.and_(pc.equal(tracks["role"], "hazard"), pc.equal(tracks["frame"], LAST))
    )
    return dict(zip(last["event_id"].to_pylist(), last["speed"].to_pylist(), strict=True))


def _all_events(folder: Path) -> list[dict[str, object]]:
    return [e for f in run_folders(folder) for e in pq.read_table(f / "events.parquet").to_pylist()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--summary", nargs="+", type=Path, help="print the measures of runs")
    parser.add_argument("--json", type=Path, help="with --summary: also write every measure")
    parser.add_argument("--events", type=int, default=800, help="events per population")
    parser.add_argument("--data-dir", type=Path, default=Path("runs/realism"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--bench-hazards", type=int, default=100, help="0: no benchmark")
    parser.add_argument("--bench-repeat", type=int, default=1)
    parser.add_argument("--ssm-hazards", type=int, default=25, help="0: no ssm cross-check")
    args = parser.parse_args()
    if args.summary:
        all_ms = []
        for root in args.summary:
            got = measure(root)
            all_ms += got
            print(f"## {root}\n{summary(got)}\n")
        if args.json:
            args.json.write_text(json.dumps([asdict(m) for m in all_ms], indent=1))
        return
    folders = {pop: args.data_dir / pop for pop in POPULATIONS}
    for pop, folder in folders.items():
        print(f"dataset {pop}: {folder}", flush=True)
        build_dataset(folder, pop, args.events, args.seed, args.workers)
    ms = {pop: measure(folder) for pop, folder in folders.items()}
    for pop in POPULATIONS:
        print(f"## {pop}\n{summary(ms[pop])}\n", flush=True)
    cv = {pop: cv_min_fde(folder) for pop, folder in folders.items()}
    shares = {pop: table_ii_shares(folder) for pop, folder in folders.items()}
    off = {pop: offroad.count(folder) for pop, folder in folders.items()}
    teleports = {
        pop: sum(
            int(json.loads((f / "run.json").read_text())["summary"].get("teleports", 0))
            for f in run_folders(folder)
        )
        for pop, folder in folders.items()
    }
    per_hour = bench(args.bench_hazards, args.bench_repeat) if args.bench_hazards else None
    ssm_section = None
    if args.ssm_hazards:
        pairs = []
        for net in ("ring_merge", "highway_merge"):
            pairs += ssm_check.run_net(net, args.ssm_hazards, args.seed + 1, "v3", args.data_dir)
        ssm_section = ssm_check.report(pairs, ssm_check.command(args.ssm_hazards, args.seed + 1))
    text = write_report(args, folders, ms, cv, shares, off, teleports, per_hour, ssm_section)
    DOC.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
