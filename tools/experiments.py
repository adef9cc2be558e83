"""The paper's experiments on our data: train with `cosim train`, score with `cosim evaluate`.

Tables III and IV (CV, CA, LSTM, GRU, MTR, risk-aware with 3 and with 4 risk queries),
Table V (MTR, + RSE, + ERQ, + APR), Table VI (N_risk 2 to 6), Table VII (risk loss weight
1 / 0.3 / 0.1 / 0.03), Table VIII (crash rate and max risk per risk query level), and the
same models on a network held out from training. Resumable: a finished training (its
`last.json` at the last epoch) and an evaluation newer than its checkpoint are skipped; an
interrupted training resumes. `report` writes `docs/results.md` from the `metrics.json`
files alone (`tools.experiments_report`).

    python -m tools.experiments run --data runs/ds6k --out runs/experiments
    python -m tools.experiments run --data runs/ds6k --out runs/experiments --only cv,ca,mtr
    python -m tools.experiments run ... --checkpoint mtr=/elsewhere/mtr   # use, don't train
    python -m tools.experiments report --out runs/experiments --report docs/results.md
    python -m tools.experiments list

On a GPU: `--config paper` (and the paper's `--lr 1e-4 --epochs 200 --batch-size 64`).
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from predictor.baselines import PHYSICS_MODELS
from predictor.train import patience_spent


@dataclass(frozen=True)
class Experiment:
    """One model to train (or a physics model to evaluate).

    Attributes:
        name: its folder and its label in `metrics.json`.
        model: `cosim train --model` (or `cv`, `ca`).
        title: its row in the tables.
        overrides: `cosim train --set` fields.
        seed_offset: trained with `--seed` plus this (another draw of the same recipe).
    """

    name: str
    model: str
    title: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    seed_offset: int = 0

    @property
    def learned(self) -> bool:
        """Whether it is trained (not a physics model)."""
        return self.model not in PHYSICS_MODELS


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("cv", "cv", "CV"),
    Experiment("ca", "ca", "CA"),
    Experiment("lstm", "lstm", "LSTM"),
    Experiment("gru", "gru", "GRU"),
    Experiment("mtr", "mtr", "MTR"),
    # MTR with as many endpoint queries as the risk-aware models' 16 endpoints (their 48
    # queries are 16 x 3 risk levels): Table V compares components at equal spread.
    Experiment("mtr16", "mtr", "MTR-16", {"n_end": 16}),
    Experiment("risk_aware", "risk_aware", "Ours-3rq"),
    Experiment("risk_aware_4rq", "risk_aware_4rq", "Ours-4rq"),
    # Table V: MTR-16, + RSE, + ERQ (the same 16 endpoints x 3 risk levels), + APR (= Ours-3rq;
    # the paper's last row is its Ours-4rq). 16 endpoints throughout: with scores that carry
    # little information, more endpoint queries alone lower minADE.
    Experiment("mtr_rse", "mtr", "MTR-16 + RSE", {"rse": True, "n_end": 16}),
    Experiment("mtr_rse_erq", "risk_aware", "MTR + RSE + ERQ", {"apr": False}),
    # Table VI: the paper gives the levels of N_risk = 3 and 4 only; these are ours, from
    # 300 to 999 like theirs.
    Experiment("nrisk2", "risk_aware", "2", {"risk_levels": [300, 999]}),
    Experiment("nrisk5", "risk_aware", "5", {"risk_levels": [300, 450, 600, 750, 999]}),
    Experiment("nrisk6", "risk_aware", "6", {"risk_levels": [300, 420, 540, 660, 780, 999]}),
    # Table VII: the risk loss weight (0.3 is the default, Ours-3rq).
    Experiment("wrisk1", "risk_aware", "1", {"risk_loss_weight": 1.0}),
    Experiment("wrisk0.1", "risk_aware", "0.1", {"risk_loss_weight": 0.1}),
    Experiment("wrisk0.03", "risk_aware", "0.03", {"risk_loss_weight": 0.03}),
    # The spread between two trainings of one recipe that differ only in the seed: how large
    # a difference between two rows above has to be before it says anything.
    Experiment("risk_aware_seed1", "risk_aware", "Ours-3rq, seed + 1", seed_offset=1),
    Experiment("mtr_seed1", "mtr", "MTR, seed + 1", seed_offset=1),
    Experiment("gru_seed1", "gru", "GRU, seed + 1", seed_offset=1),
)
BY_NAME = {e.name: e for e in EXPERIMENTS}
MAIN = ("cv", "ca", "lstm", "gru", "mtr", "mtr16", "risk_aware", "risk_aware_4rq")
"""The models of Tables III and IV, also evaluated on the held-out network."""
SEED_PAIRS = (
    ("risk_aware", "risk_aware_seed1"),
    ("mtr", "mtr_seed1"),
    ("gru", "gru_seed1"),
)
"""(first, second) trainings of one recipe with two seeds."""

TABLE_ROWS: Mapping[str, tuple[str, list[tuple[str, str]]]] = {
    "v": (
        "Components",
        [
            ("MTR-16", "mtr16"),
            ("+ RSE", "mtr_rse"),
            ("+ RSE + ERQ", "mtr_rse_erq"),
            ("+ RSE + ERQ + APR", "risk_aware"),
        ],
    ),
    "vi": (
        "Query Number",
        [
            ("2", "nrisk2"),
            ("3", "risk_aware"),
            ("4", "risk_aware_4rq"),
            ("5", "nrisk5"),
            ("6", "nrisk6"),
        ],
    ),
    "vii": (
        "Risk Weight",
        [("1", "wrisk1"), ("0.3", "risk_aware"), ("0.1", "wrisk0.1"), ("0.03", "wrisk0.03")],
    ),
}


@dataclass(frozen=True)
class Settings:
    """What `run` was asked for."""

    data: Path
    out: Path
    config: str
    epochs: int
    lr: float
    batch_size: int
    seed: int
    before_onset: str
    patience: int
    cache: Path | None
    holdout_data: Path | None
    holdout_split: str
    checkpoints: Mapping[str, Path]


def cosim(*args: str) -> list[str]:
    """The `cosim` command line of this interpreter."""
    return [sys.executable, "-m", "cosim", *args]


def shown(command: Sequence[str]) -> str:
    """A command as a user types it (`cosim ...`)."""
    words = list(command)
    if words[:3] == [sys.executable, "-m", "cosim"]:
        words = ["cosim", *words[3:]]
    return shlex.join(words)


def train_dir(s: Settings, e: Experiment) -> Path:
    """Where `e` is (or was) trained."""
    return s.checkpoints.get(e.name, s.out / "train" / e.name)


def training_done(folder: Path, epochs: int, patience: int = 0) -> bool:
    """A finished training: its `last.json` reached `epochs`, or the patience rule stopped it.

    The rule is `predictor.train.patience_spent`: `patience` epochs past the best one.
    """
    last = folder / "last.json"
    if not (last.is_file() and (folder / "best.json").is_file()):
        return False
    meta = json.loads(last.read_text()).get("meta", {})
    epoch = int(meta.get("epoch", -1))
    return epoch + 1 >= epochs or patience_spent(patience, epoch, int(meta.get("best_epoch", -1)))


def train_command(s: Settings, e: Experiment) -> list[str]:
    """The `cosim train` of experiment `e` (resuming what is there)."""
    args = [
        "train", "--data", str(s.data), "--out", str(train_dir(s, e)), "--model", e.model,
        "--config", s.config, "--epochs", str(s.epochs), "--lr", f"{s.lr:g}",
        "--batch-size", str(s.batch_size), "--seed", str(s.seed + e.seed_offset), "--resume",
    ]  # fmt: skip
    if s.before_onset:
        args += ["--before-onset", s.before_onset]
    if s.patience:
        args += ["--patience", str(s.patience)]
    if s.cache is not None:
        args += ["--cache", str(s.cache)]
    for key, value in e.overrides.items():
        args += ["--set", f"{key}={json.dumps(value, separators=(',', ':'))}"]
    return cosim(*args)


def evaluate_command(s: Settings, e: Experiment, data: Path, split: str, out: Path) -> list[str]:
    """The `cosim evaluate` of `e` alone on `split` of `data`."""
    source = e.model if not e.learned else f"{e.name}={train_dir(s, e)}"
    args = ["evaluate", "--data", str(data), "--split", split, "--models", source]
    args += ["--out", str(out), "--overwrite"]  # run again when its checkpoint is newer
    if s.cache is not None:
        args += ["--cache", str(s.cache)]
    return cosim(*args)


def up_to_date(metrics: Path, checkpoint: Path | None) -> bool:
    """An evaluation that exists and is newer than its checkpoint."""
    if not metrics.is_file():
        return False
    return checkpoint is None or metrics.stat().st_mtime >= checkpoint.stat().st_mtime


def has_split(data: Path, split: str) -> bool:
    """Whether `data`'s manifest lists events in `split` (a run folder has no holdout)."""
    manifest = data / "manifest.json"
    if not manifest.is_file():
        return split != "holdout"
    return bool(json.loads(manifest.read_text()).get("split", {}).get(split))


def execute(command: list[str], log: Path) -> None:
    """Run a command, its output to the terminal and appended to `log`; stop on failure."""
    print(f"$ {shown(command)}", flush=True)
    log.parent.mkdir(parents=True, exist_ok=True)
    with log.open("a") as f:
        f.write(f"$ {shown(command)}\n")
    started = time.perf_counter()
    done = subprocess.run(command, check=False, stderr=subprocess.STDOUT, stdout=subprocess.PIPE)
    text = done.stdout.decode(errors="replace")
    with log.open("a") as f:
        f.write(text + f"# exit {done.returncode} after {time.perf_counter() - started:.0f} s\n")
    print(text[-2000:], flush=True)
    if done.returncode != 0:
        raise SystemExit(f"failed ({done.returncode}): {shown(command)}; see {log}")


def run(s: Settings, names: Sequence[str]) -> None:
    """Train and evaluate the experiments `names`, skipping what is done."""
    log = s.out / "commands.log"
    for name in names:
        e = BY_NAME[name]
        checkpoint = None
        if e.learned:
            folder = train_dir(s, e)
            if name in s.checkpoints:
                print(f"{name}: using {folder}", flush=True)
            elif training_done(folder, s.epochs, s.patience):
                print(f"{name}: trained ({folder})", flush=True)
            else:
                execute(train_command(s, e), log)
            checkpoint = folder / "best.json"
        targets = [(s.data, "test", s.out / "eval" / name)]
        holdout = s.holdout_data or s.data
        if name in MAIN and has_split(holdout, s.holdout_split):
            targets.append((holdout, s.holdout_split, s.out / "eval_holdout" / name))
        for data, split, out in targets:
            if up_to_date(out / "metrics.json", checkpoint):
                print(f"{name}: evaluated on {split} ({out})", flush=True)
                continue
            execute(evaluate_command(s, e, data, split, out), log)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    go = sub.add_parser("run", help="train and evaluate (resumable)")
    go.add_argument("--data", type=Path, required=True)
    go.add_argument("--out", type=Path, default=Path("runs/experiments"))
    go.add_argument("--config", default="small")
    go.add_argument("--epochs", type=int, default=8)
    go.add_argument("--lr", type=float, default=1e-3, help="1e-3 on a CPU; the paper's 1e-4")
    go.add_argument("--batch-size", type=int, default=32)
    go.add_argument("--seed", type=int, default=0)
    go.add_argument(
        "--before-onset", default="20,40",
        help="cosim train --before-onset: extra training samples 1 and 2 s before the onset",
    )  # fmt: skip
    go.add_argument(
        "--patience", type=int, default=0,
        help="cosim train --patience: stop once validation minFDE has not improved for this "
        "many epochs (--epochs is then the most)",
    )  # fmt: skip
    go.add_argument("--cache", type=Path, help="sample cache (default: beside the data)")
    go.add_argument("--only", help="comma-separated experiment names (default: all)")
    go.add_argument("--holdout-data", type=Path, help="data of the held-out net (default --data)")
    go.add_argument("--holdout-split", default="holdout")
    go.add_argument(
        "--checkpoint", action="append", default=[], metavar="NAME=FOLDER",
        help="use this training folder for NAME instead of training it",
    )  # fmt: skip
    go.add_argument("--dry-run", action="store_true", help="print the commands only")
    rep = sub.add_parser("report", help="write the results page from the metrics files")
    rep.add_argument("--out", type=Path, default=Path("runs/experiments"))
    rep.add_argument("--report", type=Path, default=Path("docs/results.md"))
    rep.add_argument("--data", type=Path, help="the dataset (default: the one evaluated)")
    sub.add_parser("list", help="the experiments")
    args = parser.parse_args()
    if args.what == "list":
        for e in EXPERIMENTS:
            print(f"{e.name:<16} {e.model:<16} {e.title:<18} {dict(e.overrides) or ''}")
        return
    if args.what == "report":
        # Imported here: the report module reads this one's experiment definitions.
        from tools.experiments_report import report

        report(args.out, args.report, args.data, shown(["cosim", *sys.argv[1:]]).replace(
            "cosim", "python -m tools.experiments", 1))  # fmt: skip
        print(f"-> {args.report}")
        return
    names = [n.strip() for n in (args.only or ",".join(BY_NAME)).split(",") if n.strip()]
    unknown = [n for n in names if n not in BY_NAME]
    if unknown:
        raise SystemExit(f"unknown experiment(s) {', '.join(unknown)}; see `list`")
    checkpoints: dict[str, Path] = {}
    for item in args.checkpoint:
        name, _, folder = item.partition("=")
        if name not in BY_NAME or not folder:
            raise SystemExit(f"--checkpoint {item!r}: expected NAME=FOLDER with a known NAME")
        checkpoints[name] = Path(folder)
    s = Settings(
        args.data, args.out, args.config, args.epochs, args.lr, args.batch_size, args.seed,
        args.before_onset, args.patience, args.cache, args.holdout_data, args.holdout_split,
        checkpoints,
    )  # fmt: skip
    if args.dry_run:
        for name in names:
            e = BY_NAME[name]
            if e.learned and name not in checkpoints:
                print(shown(train_command(s, e)))
            print(shown(evaluate_command(s, e, s.data, "test", s.out / "eval" / name)))
        return
    run(s, names)


if __name__ == "__main__":
    main()
