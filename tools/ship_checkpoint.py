"""Copy a trained checkpoint into `predictor/checkpoints/` as a shipped one.

    python -m tools.ship_checkpoint runs/train/risk_aware/best.json --data runs/ds5k
    python -m tools.ship_checkpoint runs/train/mtr/best.json --data runs/ds5k

The checkpoint is loaded (validated), and written again under its shipped name
(`predictor.checkpoint.SHIPPED_CHECKPOINTS`) with a meta that says where it came from: the
dataset (its manifest's sha256, nets, events per split), the training arguments, the best
epoch and its validation metrics, the training time, and the git commit. The per-epoch history
stays with the training folder.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
from pathlib import Path

from predictor.checkpoint import SHIPPED_CHECKPOINTS, CheckpointInfo, load_checkpoint
from predictor.checkpoint import save_checkpoint as save


def dataset_meta(data: Path) -> dict[str, object]:
    """What identifies the dataset: its manifest's digest, networks, events per split."""
    raw = (data / "manifest.json").read_bytes()
    manifest = json.loads(raw)
    return {
        "manifest_sha256": hashlib.sha256(raw).hexdigest(),
        "nets": manifest["nets"],
        "events": manifest["events"],
        "seed": manifest["seed"],
        "split": {k: len(v) for k, v in manifest["split"].items()},
    }


def git_commit() -> str | None:
    """The commit of the working tree (None outside git)."""
    done = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True)
    return done.stdout.strip() if done.returncode == 0 else None


def main() -> None:
    """Validate, re-describe, and write the shipped checkpoint."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoint", type=Path, help="a training run's best.json")
    parser.add_argument("--data", type=Path, required=True, help="the dataset it was trained on")
    args = parser.parse_args()
    model, info = load_checkpoint(args.checkpoint, "cpu")
    if info.model_name not in SHIPPED_CHECKPOINTS:
        raise SystemExit(f"{args.checkpoint}: model {info.model_name!r} is not a shipped one")
    meta = dict(info.meta)
    history = list(meta.pop("history", []))
    best = next((h for h in history if h["epoch"] == meta.get("best_epoch")), None)
    meta.update(
        {
            "dataset": dataset_meta(args.data),
            "training_seconds": round(sum(float(h["seconds"]) for h in history), 1),
            "epochs_trained": len(history),
            "best_val": None if best is None else best["val"],
            "source": str(args.checkpoint),
            "commit": git_commit(),
        }
    )
    shipped = SHIPPED_CHECKPOINTS[info.model_name]
    out = CheckpointInfo(info.model_name, info.config, info.intention_points, meta)
    json_path, weights = save(shipped.with_suffix(""), model, out)
    load_checkpoint(json_path, "cpu")  # what was written loads
    size = weights.stat().st_size / 1e6
    print(f"{args.checkpoint} -> {json_path} ({size:.1f} MB of weights)")


if __name__ == "__main__":
    main()
