"""Benchmark `cosim record` against `cosim run`: real-time factor, recording overhead, file size.

Both run the same hazard events (`ring_merge`, 4 targets, a seed) with the small risk-aware
checkpoint predicting every step, each a whole process pinned to one core. Without the shipped
checkpoint a stand-in of the same architecture (the small config, untrained weights) is
written: inference costs the same whatever the weights.

    python -m tools.bench_record --hazards 10
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from predictor.build import build_model
from predictor.checkpoint import DEFAULT_CHECKPOINT, CheckpointInfo, save_checkpoint
from predictor.config import model_config
from tools.benchdoc import write_figures, write_section


def stand_in(folder: Path) -> Path:
    """An untrained small risk-aware checkpoint in `folder`."""
    config = model_config("risk_aware", "small")
    points = np.random.default_rng(0).normal(0.0, 20.0, (config.n_end, 2))
    model = build_model("risk_aware", config, points)
    json_path, _ = save_checkpoint(
        folder / "stand_in", model, CheckpointInfo("risk_aware", config, points)
    )
    return json_path


def timed(cmd: list[str], core: int) -> float:
    """Wall seconds of `cmd` pinned to `core`."""
    t0 = time.perf_counter()
    subprocess.run(["taskset", "-c", str(core), *cmd], check=True, capture_output=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--hazards", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--core", type=int, default=1)
    parser.add_argument("--predictor", type=Path, default=None)
    parser.add_argument("--json", help="also write the headline figures here (tools.bench)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        ckpt = args.predictor or (DEFAULT_CHECKPOINT if DEFAULT_CHECKPOINT.is_file() else None)
        which = "the shipped checkpoint" if ckpt is not None else "an untrained stand-in"
        if ckpt is None:
            ckpt = stand_in(tmp)
        elif args.predictor is not None:
            which = f"`{args.predictor}`"
        common = [
            "--net", "ring_merge", "--hazards", str(args.hazards), "--seed", str(args.seed),
            "--targets", "4", "--predictor", str(ckpt),
        ]  # fmt: skip
        cosim = [sys.executable, "-m", "cosim"]
        load = os.getloadavg()[0]
        run_wall = timed([*cosim, "run", *common, "--out", str(tmp / "run")], args.core)
        rec_wall = timed(
            [*cosim, "record", *common, "--out", str(tmp / "e.rrd"), "--tables", str(tmp / "rec")],
            args.core,
        )
        run_s = json.loads((tmp / "run" / "run.json").read_text())["summary"]
        rec_s = json.loads((tmp / "rec" / "run.json").read_text())["summary"]
        size = (tmp / "e.rrd").stat().st_size
    assert run_s["steps"] == rec_s["steps"], "the two runs must simulate the same steps"
    sim = rec_s["simulated_time"]
    online = rec_s["online"]
    per_call = 1e3 * online["predict_seconds"] / max(online["predicted_steps"], 1)
    overhead = rec_s["wall_time"] / run_s["wall_time"] - 1.0
    body = f"""
`ring_merge`, seed {args.seed}, {args.hazards} events, 4 targets, {which} of the small
risk-aware model predicting every target at every step (`--predict-every 1`), each command a
whole process pinned to one core (`taskset -c {args.core}`). {sim:.0f} s simulated
({rec_s["steps"]} steps; targets and predictions from the end of the 60 s warm-up on).
Load average when starting: {load:.1f} on {os.cpu_count()} CPUs (the machine was shared).

| command | process wall (s) | loop wall (s) | real-time factor (loop) |
|---|---|---|---|
| cosim run | {run_wall:.1f} | {run_s["wall_time"]:.1f} | {run_s["real_time_factor"]:.2f}x |
| cosim record | {rec_wall:.1f} | {rec_s["wall_time"]:.1f} | {rec_s["real_time_factor"]:.2f}x |

Recording adds **{100 * overhead:.0f}%** to the loop (target: at most 20%). One batched
prediction of the 4 targets: {per_call:.1f} ms (samples from the histories and the model).
Recording size: {size / 1e6:.1f} MB, **{size / 1e6 / (sim / 60):.2f} MB per simulated minute**.
Target: faster than real time with prediction at every step.
"""
    rtf = f"{rec_s['real_time_factor']:.2f}x"
    per_minute = f"{size / 1e6 / (sim / 60):.2f} MB per simulated minute"
    write_figures(
        args.json,
        [
            ("cosim record: real-time factor, 4 targets predicted every step", rtf,
             f"recording adds {100 * overhead:.0f}% to the loop"),
            ("cosim record: file size", per_minute, ""),
        ],
    )  # fmt: skip
    write_section(
        "record",
        "cosim record: real-time factor and file size",
        f"python -m tools.bench_record --hazards {args.hazards}",
        body,
    )
    print(body)


if __name__ == "__main__":
    main()
