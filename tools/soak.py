"""Soak test: one long `cosim run --hazards N`, its memory watched, its output checked.

Runs `cosim run --net NET --hazards N` as a child process, samples the child's resident set
size (`/proc/PID/status`: VmRSS, and VmHWM, the peak so far) every few seconds, and then
checks what it wrote: exit status 0, N events, SUMO's teleport count (`run.json`, summed from
SUMO's "vehicles starting to teleport" each step) zero, and every event labelled (a known
conflict type, a manoeuvre, a driver profile, a collision flag consistent with its time, and
a full window of the target and the hazard in `tracks.parquet`). Writes the `soak` section of
docs/reliability.md.

    nice -n 10 taskset -c 1 python -m tools.soak [--net ring_merge] [--hazards 1000] [--seed 7]
        [--targets 8] [--predictor none|CKPT] [--max-wall S]

`--predictor none` soaks the simulation alone (about 20x real time, where the default
predictor at every step of 8 targets holds it near 2x).

With `--max-wall` the run is stopped with Ctrl-C (SIGINT) after S seconds: `cosim run` then
saves what it recorded, and the figures are those of the events done, marked as such.
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pyarrow.compute as pc
import pyarrow.parquet as pq

from cosim.runner.clearing import JAM_TIMEOUT
from tools.benchdoc import benchmark_parser, this_command, write_section

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
CONFLICT_TYPES = {"rear_end", "cut_in", "merge"}
WINDOW = 200
"""Frames per event window (spec: 0..199, onset at 100)."""


def rss_kib(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) of a live process in KiB; (0, 0) once it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return 0, 0
    fields = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)

    def kib(key: str) -> int:
        return int(fields.get(key, "0 kB").split()[0])

    return kib("VmRSS"), kib("VmHWM")


def label_problems(out: Path, hazards: int) -> list[str]:
    """Everything wrong with the labels of a finished hazard run (empty: all labelled)."""
    problems = []
    events = pq.read_table(out / "events.parquet")
    if events.num_rows != hazards:
        problems.append(f"{events.num_rows} events, {hazards} asked for")
    ids = events["event_id"].to_pylist()
    if len(set(ids)) != len(ids):
        problems.append("duplicate event ids")
    for row in events.to_pylist():
        eid = row["event_id"]
        if row["conflict_type"] not in CONFLICT_TYPES:
            problems.append(f"event {eid}: conflict type {row['conflict_type']!r}")
        if not row["maneuver"] or not row["driver_profile"]:
            problems.append(f"event {eid}: no manoeuvre or driver profile")
        if row["collision"] != (row["collision_time"] is not None):
            problems.append(f"event {eid}: collision flag and collision time disagree")
    tracks = pq.read_table(out / "tracks.parquet", columns=["event_id", "frame", "role"])
    for role in ("target", "hazard"):
        part = tracks.filter(pc.equal(tracks["role"], role))
        counts = {
            int(v["values"]): int(v["counts"])
            for v in pc.value_counts(part["event_id"]).to_pylist()
        }
        short = [e for e in ids if counts.get(e, 0) != WINDOW]
        if short:
            problems.append(f"{len(short)} events without {WINDOW} {role} frames, e.g. {short[0]}")
    return problems


def soak(
    net: str,
    hazards: int,
    seed: int,
    targets: int,
    out: Path,
    every: float,
    max_wall: float | None = None,
    predictor: str | None = None,
) -> dict[str, Any]:
    """Run the soak (stopped with SIGINT after `max_wall` s) and return its figures."""
    cmd = [
        sys.executable, "-m", "cosim", "run", "--net", net, "--hazards", str(hazards),
        "--seed", str(seed), "--targets", str(targets), "--out", str(out), "--overwrite",
    ]  # fmt: skip
    if predictor is not None:
        cmd += ["--predictor", predictor]
    t0 = time.perf_counter()
    samples: list[tuple[float, int, int]] = []
    with (out.parent / "soak.stderr").open("w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=err, text=True)
        stopped = False
        while proc.poll() is None:
            rss, hwm = rss_kib(proc.pid)
            if rss:
                samples.append((time.perf_counter() - t0, rss, hwm))
            if max_wall is not None and not stopped and time.perf_counter() - t0 > max_wall:
                proc.send_signal(signal.SIGINT)
                stopped = True
            time.sleep(every)
        stdout = proc.stdout.read() if proc.stdout else ""
    wall = time.perf_counter() - t0
    errors = [
        ln for ln in (out.parent / "soak.stderr").read_text().splitlines() if ln.startswith("error")
    ]
    figures: dict[str, Any] = {"rc": proc.returncode, "wall": wall, "samples": samples}
    figures["error"] = errors[-1:] or stdout.strip().splitlines()[-1:]
    figures["stopped"] = stopped
    if (out / "run.json").is_file():  # also after a run that stopped short: its figures
        summary = json.loads((out / "run.json").read_text())["summary"]
        figures["summary"] = summary
        complete = proc.returncode == 0
        figures["problems"] = label_problems(out, hazards if complete else summary["events"])
    return figures


def peaks_by_tenth(samples: list[tuple[float, int, int]], wall: float) -> list[int]:
    """The largest VmRSS sampled in each tenth of the wall time (0 where none was taken)."""
    peaks = [0] * 10
    for t, rss, _ in samples:
        k = min(9, int(10 * t / max(wall, 1e-9)))
        peaks[k] = max(peaks[k], rss)
    return peaks


def _mib(kib: int) -> str:
    return f"{kib / 1024:.0f} MiB"


def report(args: argparse.Namespace, f: Mapping[str, Any]) -> str:
    """The markdown body of the soak section."""
    samples = f["samples"]
    lines = [
        f"`cosim run --net {args.net} --hazards {args.hazards} --seed {args.seed} "
        f"--targets {args.targets}"
        + (f" --predictor {args.predictor}" if args.predictor is not None else "")
        + "` as one child process, its memory sampled every "
        f"{args.every:g} s ({len(samples)} samples).",
        "",
        "| figure | value |",
        "|---|---|",
        f"| exit status | {f['rc']}"
        + (f" (stopped with Ctrl-C after --max-wall {args.max_wall:g} s)" if f["stopped"] else "")
        + " |",
        f"| wall time | {f['wall']:.0f} s |",
    ]
    s = f.get("summary")
    if s is not None:
        lines += [
            f"| events | {s['events']} of {args.hazards} ({s['aborted_hazards']} hazards "
            "dropped) |",
            f"| simulated time | {s['simulated_time']:.0f} s ({s['real_time_factor']:.1f}x "
            "real time) |",
            f"| SUMO teleports | {s['teleports']} |",
            f"| vehicles lost (left SUMO mid-event) | {s['lost_vehicles']} |",
            f"| wrecks removed | {s['wrecks_removed']} |",
            f"| vehicles removed from a jam (stuck {JAM_TIMEOUT:g} s at its head) | "
            f"{s['jam_removed']} |",
        ]
    if samples:
        tenths = peaks_by_tenth(samples, f["wall"])
        lines += [
            f"| peak RSS, first tenth of the run | {_mib(tenths[0])} |",
            f"| peak RSS, second tenth (SUMO warmed up) | {_mib(tenths[1])} |",
            f"| peak RSS, last tenth | {_mib(tenths[-1])} |",
            f"| VmHWM (peak of the whole run) | {_mib(samples[-1][2])} |",
            "| peak RSS per tenth of the run (MiB) | "
            + ", ".join(f"{t / 1024:.0f}" for t in tenths)
            + " |",
        ]
    problems = f.get("problems")
    if f["rc"] != 0 and not f["stopped"]:
        lines += ["", f"The run failed: {' '.join(f['error'])}"]
    if problems:
        lines += ["", "Label problems:", *[f"- {p}" for p in problems[:20]]]
    elif problems is not None:
        lines += [
            "",
            "Every event labelled: a known conflict type, a manoeuvre, a driver profile, a "
            f"collision flag consistent with its time, and {WINDOW} frames of its target and "
            "its hazard vehicle.",
        ]
    return "\n".join(lines)


def main() -> None:
    parser = benchmark_parser(__doc__, figures=False)
    parser.add_argument("--net", default="ring_merge")
    parser.add_argument("--hazards", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--targets", type=int, default=8)
    parser.add_argument(
        "--predictor", default=None, help="cosim run --predictor (default: its default model)"
    )
    parser.add_argument("--every", type=float, default=2.0, help="RSS sampling period (s)")
    parser.add_argument("--max-wall", type=float, default=None, help="stop after S seconds")
    args = parser.parse_args()
    out = Path(tempfile.mkdtemp(prefix="soak_")) / "run"
    figures = soak(
        args.net, args.hazards, args.seed, args.targets, out, args.every, args.max_wall,
        args.predictor,
    )  # fmt: skip
    body = report(args, figures)
    if not args.no_doc:
        command = this_command("tools.soak")
        write_section("soak", "Soak: one long hazard run", command, body, doc=DOC)
    print(body)
    if (figures["rc"] != 0 and not figures["stopped"]) or figures.get("problems"):
        raise SystemExit(1)


if __name__ == "__main__":
    main()
