"""A few training steps that write their loss curve: run plainly, or under `torchrun`.

python tests/predictor/ddp_job.py DATA OUT
torchrun --standalone --nproc_per_node 2 tests/predictor/ddp_job.py DATA OUT
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import torch

from predictor.train import Progress, train
from predictor.train_config import TrainConfig

EPOCHS, GLOBAL_BATCH = 3, 2


def main() -> None:
    data, out = Path(sys.argv[1]), Path(sys.argv[2])
    torch.set_num_threads(1)
    steps: list[dict[str, float]] = []

    def keep(p: Progress) -> None:
        if p.val is None:
            steps.append({"epoch": p.epoch, "step": p.step, "steps": p.steps, **p.terms})

    config = TrainConfig(
        data, epochs=EPOCHS, seed=2, lr=1e-3, batch_size=GLOBAL_BATCH,
        overrides={"n_end": 4, "dropout": 0.0},
    )  # fmt: skip
    result = train(config, out, on_progress=keep)
    rank = int(os.environ.get("RANK", "0"))
    history = [h["train"]["total"] for h in result.history]
    report = {"steps": steps, "history": history, "best_epoch": result.best_epoch}
    (out / f"curve.rank{rank}.json").write_text(json.dumps(report))
    # The job is done: leave without the interpreter's teardown. Once (2026-12-18, a loaded
    # machine, 1 of 4 runs) rank 1 aborted there ("terminate called without an active
    # exception", gloo's threads) after both ranks had written their results and
    # `train` had destroyed the process group; the test is about the training.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
