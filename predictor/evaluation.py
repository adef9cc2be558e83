"""Evaluate models on one split: every metric of `shared/spec/metrics.md`, and its files.

`evaluate_models(data_dir, split, models)` predicts every model on the same samples and
computes the classical metrics (`predictor.metrics`, per collision group, k = 1 and 6) and
the tailored ones (`predictor.safety`, over all samples and per group). `write_evaluation`
writes to a folder:

- `metrics.json`: every number, per model (`METRICS_FORMAT`; NaN written as null). The
  classical metrics twice: `classical` with collision samples scored up to their first
  contact (the spec's main Table III), `classical_full` over the full 5 s for every sample.
  An ERQ model (NMS within each risk level, the spec's) is also scored with plain endpoint
  NMS, as a second entry `LABEL (plain NMS)` (`predictor.model_sources.PLAIN_NMS`, its
  `variant_of` the label).
- `tables.md`, `table_*.csv`: the paper's tables, generated from `metrics.json`
  (`predictor.tables`).
- `predictions.parquet`: one row per (sample, model, mode) of the top 6: `sample_id`,
  `model`, `mode` (0 = most probable), `probability` (renormalised over the top 6),
  `risk_query` (null without ERQ), `t`, `x`, `y` (lists over the future steps: s after
  onset, world-frame m), and the mode's outcomes `contact`, `contact_time` (s; 5 if none),
  `contact_speed` (m/s; 0 if none), `max_risk` (r_m = max R_0 / 999).
- `samples.parquet`: one row per sample: `sample_id`, `event_id`, `group`,
  `collision_time`, `collision_rel_speed` (null: none), `r_gt`, `t`, `x`, `y` (the target's
  true future, world frame, NaN where not recorded), `valid`, `scored` (the steps the main
  table scores: `valid` up to the first contact of a collision sample).

The models come from `predictor.model_sources`: `cv`, `ca` or a checkpoint (its JSON, its
stem, or a training folder holding `best.json`), optionally labelled `LABEL=PATH`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from predictor._types import AnyArray, FloatArray
from predictor.checkpoint import json_safe
from predictor.config import TaskConfig
from predictor.contract.files import read_versioned_json, write_json_atomic
from predictor.contract.manifest import SPLITS
from predictor.contract.window import COLLISION_GROUPS
from predictor.features import FUTURE_LAYOUT
from predictor.inference import SamplePredictions, evaluate_classical, predict_samples
from predictor.metrics import mode_spread, scored_steps
from predictor.model_sources import ModelSource, common_task, plain_nms_variant
from predictor.safety import (
    ModeOutcomes,
    drivability,
    ground_truth_risk,
    mode_outcomes,
    tailored_metrics,
    top_modes,
)
from predictor.samples import Samples, load_samples, to_world_frame

METRICS_FORMAT = "predictor-evaluation"
METRICS_VERSION = 2
"""2: `classical` up to the contact of collision samples, `classical_full` beside it, ERQ
models within-level NMS with a plain-NMS entry (version 1 scored the full 5 s, plain NMS)."""
TOP_K = 6
"""Modes the metrics use (the paper's k = 6)."""
OUTCOME_CHUNK = 32
"""Samples per call of `mode_outcomes` (bounds its memory: 32 x 6 modes x 32 vehicles x 50)."""


@dataclass(frozen=True)
class ModelResult:
    """One model's predictions (top 6, renormalised) and their outcomes and metrics.

    Attributes:
        source: the model.
        trajectories: `(E, k, Tf, 2)` agent frame (m), most probable first.
        probabilities: `(E, k)`, summing to 1.
        risk_query: `(E, k)` int or None.
        mode_risk: `(E, k, Tf, 3)` the APR head's risk channels or None.
        outcomes: `mode_outcomes` of those modes.
        classical: `predictor.inference.evaluate_classical`'s `{"k=6": {group: ...}, "k=1": ...}`,
            collision samples up to their contact.
        classical_full: the same over the full future for every sample.
        tailored: `{group or "all": tailored_metrics(...)}`.
        drivability: `{"top6": ..., "most_probable": ...}` of `predictor.safety.drivability`
            (the lateral acceleration the kept modes need, against friction) and `spread`,
            `predictor.metrics.mode_spread` (how many different endpoints they are).
    """

    source: ModelSource
    trajectories: FloatArray
    probabilities: FloatArray
    risk_query: AnyArray | None
    mode_risk: FloatArray | None
    outcomes: ModeOutcomes
    classical: Mapping[str, Mapping[str, Mapping[str, float]]]
    classical_full: Mapping[str, Mapping[str, Mapping[str, float]]]
    tailored: Mapping[str, Mapping[str, float]]
    drivability: Mapping[str, Mapping[str, float]]


@dataclass(frozen=True)
class Evaluation:
    """Every model's results on one sample set."""

    data_dir: Path
    split: str
    task: TaskConfig
    samples: Samples
    results: list[ModelResult]

    def metrics_doc(self, command: str | None = None) -> dict[str, Any]:
        """The content of `metrics.json` (strict JSON: NaN as None)."""
        models: dict[str, Any] = {}
        for r in self.results:
            entry = r.source.describe()
            entry["classical"] = r.classical
            entry["classical_full"] = r.classical_full
            entry["tailored"] = r.tailored
            entry["drivability"] = r.drivability
            if r.source.risk_levels:
                overall = r.tailored["all"]
                entry["risk_queries"] = [
                    {
                        "level": level,
                        "crash_rate": overall[f"crash_rate_q{level:g}"],
                        "mean_max_R0": overall[f"mean_R0_q{level:g}"],
                        "modes": overall[f"modes_q{level:g}"],
                    }
                    for level in r.source.risk_levels
                ]
            models[r.source.label] = entry
        doc = {
            "format": METRICS_FORMAT,
            "version": METRICS_VERSION,
            "command": command,
            "data": {
                "dir": str(Path(self.data_dir).resolve()),
                "split": self.split,
                "samples": len(self.samples),
                "groups": self.samples.group_counts(),
                "task": asdict(self.task),
                # The recorded futures read as the modes are (up to a collision's contact):
                # what a drivable path reads.
                "drivability": recorded_drivability(self.samples, self.task),
            },
            "k": TOP_K,
            "models": models,
        }
        safe: dict[str, Any] = json_safe(doc)
        return safe


Progress = Callable[[str, int, int], None]
"""`on_progress(what, done, total)`: `what` names the model and stage; done/total in steps."""


def _outcomes(
    trajectories: FloatArray,
    samples: Samples,
    task: TaskConfig,
    on_chunk: Callable[[int], None] | None,
) -> ModeOutcomes:
    parts = []
    for start in range(0, len(samples), OUTCOME_CHUNK):
        index = np.arange(start, min(start + OUTCOME_CHUNK, len(samples)))
        parts.append(mode_outcomes(trajectories[index], samples.subset(index), task))
        if on_chunk is not None:
            on_chunk(len(index))
    return ModeOutcomes.concat(parts)


def evaluate_model(
    source: ModelSource,
    samples: Samples,
    task: TaskConfig,
    batch_size: int = 64,
    device: str = "cpu",
    on_step: Callable[[str, int], None] | None = None,
) -> ModelResult:
    """Predict and score one model on `samples` (see the module docstring).

    `on_step(stage, n)` is called with `predict` or `outcomes` and the samples just done.
    """
    done = [0]

    def predicted(n: int, _total: int) -> None:
        if on_step is not None:
            on_step("predict", n - done[0])
        done[0] = n

    pred = predict_samples(source.predictor, samples, batch_size, device, on_batch=predicted)
    traj, prob, query, head = top_modes(
        pred.trajectories,
        pred.probabilities,
        TOP_K,
        risk_query=pred.risk_query if source.risk_levels else None,
        mode_risk=pred.mode_risk,
    )
    top = SamplePredictions(pred.event_id, traj, prob, pred.risk, head, query, pred.origin)
    classical = evaluate_classical(top, samples, task)
    classical_full = evaluate_classical(top, samples, task, "full")
    outcomes = _outcomes(
        traj, samples, task, None if on_step is None else (lambda n: on_step("outcomes", n))
    )
    tailored: dict[str, dict[str, float]] = {}
    for name, sel in [("all", np.ones(len(samples), np.bool_))] + [
        (g, samples.group == i) for i, g in enumerate(COLLISION_GROUPS)
    ]:
        tailored[name] = tailored_metrics(
            outcomes.subset(sel),
            prob[sel],
            samples.subset(sel),
            None if query is None else query[sel],
            source.risk_levels,
            None if head is None else head[sel],
        )
    paths = {
        "top6": drivability(traj, task.future_times),
        "most_probable": drivability(traj[:, 0], task.future_times),
        "spread": mode_spread(traj),
    }
    return ModelResult(
        source, traj, prob, query, head, outcomes, classical, classical_full, tailored, paths
    )


def recorded_drivability(samples: Samples, task: TaskConfig) -> dict[str, float]:
    """`predictor.safety.drivability` of the targets' recorded futures.

    Over the steps the main table scores: a collision sample's up to its contact.
    """
    gt = samples.future[:, 0][..., FUTURE_LAYOUT.indices("x", "y")].astype(np.float64)
    scored = scored_steps(
        samples.future_valid[:, 0], samples.group, samples.collision_time, task.future_times
    )
    return drivability(gt, task.future_times, scored)


def evaluate_models(
    data_dir: Path | str,
    split: str,
    models: Sequence[ModelSource],
    cache_dir: Path | str | bool | None = True,
    batch_size: int = 64,
    device: str = "cpu",
    on_progress: Progress | None = None,
    plain_nms: bool = True,
) -> Evaluation:
    """Every model on the samples of `split` of a dataset or run folder.

    `plain_nms`: each ERQ model is also scored with plain endpoint NMS, right after it
    (`plain_nms_variant`).

    Raises:
        ValueError: an unknown split, a split without samples, data that does not convert
            under the models' task, checkpoints of different tasks.
    """
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    if not models:
        raise ValueError("no models to evaluate")
    task = common_task(models)
    if plain_nms:
        models = [
            m for source in models for m in (source, plain_nms_variant(source)) if m is not None
        ]

    def loaded(done: int, total: int) -> None:
        if on_progress is not None:
            on_progress(f"loading samples: shard {done}/{total}", 0, 1)

    samples = load_samples(data_dir, split, task, cache_dir, on_shard=loaded)
    if len(samples) == 0:
        raise ValueError(f"{data_dir}: the {split!r} split has no samples")
    total = 2 * len(samples) * len(models)
    done = [0]
    results = []
    for source in models:

        def step(stage: str, n: int, label: str = source.label) -> None:
            done[0] += n
            if on_progress is not None:
                on_progress(f"{label}: {stage}", done[0], total)

        results.append(evaluate_model(source, samples, task, batch_size, device, step))
    return Evaluation(Path(data_dir), split, task, samples, results)


def _list_column(values: FloatArray) -> pa.Array:
    """`(R, T)` floats as a list<float64> column."""
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float64).reshape(-1))
    offsets = pa.array(np.arange(0, values.size + 1, values.shape[1], dtype=np.int32))
    return pa.ListArray.from_arrays(offsets, flat)


def predictions_table(evaluation: Evaluation) -> pa.Table:
    """`predictions.parquet` (see the module docstring)."""
    t = evaluation.task.future_times
    parts = []
    for r in evaluation.results:
        e, k = r.probabilities.shape
        world = to_world_frame(r.trajectories, evaluation.samples.origin).reshape(e * k, -1, 2)
        query = (
            pa.nulls(e * k, pa.int64())
            if r.risk_query is None
            else pa.array(r.risk_query.reshape(-1).astype(np.int64))
        )
        parts.append(
            pa.table(
                {
                    "sample_id": pa.array(np.repeat(np.arange(e, dtype=np.int64), k)),
                    "model": pa.array([r.source.label] * (e * k), pa.string()),
                    "mode": pa.array(np.tile(np.arange(k, dtype=np.int16), e)),
                    "probability": pa.array(r.probabilities.reshape(-1)),
                    "risk_query": query,
                    "t": _list_column(np.broadcast_to(t, (e * k, len(t)))),
                    "x": _list_column(world[..., 0]),
                    "y": _list_column(world[..., 1]),
                    "contact": pa.array(r.outcomes.contact.reshape(-1)),
                    "contact_time": pa.array(r.outcomes.contact_time.reshape(-1)),
                    "contact_speed": pa.array(r.outcomes.contact_speed.reshape(-1)),
                    "max_risk": pa.array(r.outcomes.risk.reshape(-1)),
                }
            )
        )
    return pa.concat_tables(parts)


def samples_table(evaluation: Evaluation) -> pa.Table:
    """`samples.parquet` (see the module docstring)."""
    s = evaluation.samples
    t = evaluation.task.future_times
    gt = s.future[:, 0][..., FUTURE_LAYOUT.indices("x", "y")].astype(np.float64)
    valid = s.future_valid[:, 0]
    world = np.where(valid[..., None], to_world_frame(gt, s.origin), np.nan)
    e = len(s)
    bools = pa.array(valid.reshape(-1))
    scored = scored_steps(valid, s.group, s.collision_time, t)
    offsets = pa.array(np.arange(0, valid.size + 1, valid.shape[1], dtype=np.int32))

    def nullable(x: FloatArray) -> pa.Array:
        return pa.array(x, mask=~np.isfinite(x))

    return pa.table(
        {
            "sample_id": pa.array(np.arange(e, dtype=np.int64)),
            "event_id": pa.array(s.event_id.astype(np.int64)),
            "group": pa.array([COLLISION_GROUPS[g] for g in s.group], pa.string()),
            "collision_time": nullable(s.collision_time),
            "collision_rel_speed": nullable(s.collision_rel_speed),
            "r_gt": pa.array(ground_truth_risk(s)),
            "t": _list_column(np.broadcast_to(t, (e, len(t)))),
            "x": _list_column(world[..., 0]),
            "y": _list_column(world[..., 1]),
            "valid": pa.ListArray.from_arrays(offsets, bools),
            "scored": pa.ListArray.from_arrays(offsets, pa.array(scored.reshape(-1))),
        }
    )


def write_evaluation(
    evaluation: Evaluation, out_dir: Path | str, command: str | None = None
) -> dict[str, Any]:
    """Write every file of the module docstring to `out_dir`; returns the metrics doc."""
    from predictor.tables import write_tables

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc = evaluation.metrics_doc(command)
    write_json_atomic(out / "metrics.json", doc, allow_nan=False)
    pq.write_table(predictions_table(evaluation), out / "predictions.parquet")
    pq.write_table(samples_table(evaluation), out / "samples.parquet")
    write_tables(doc, out)
    return doc


def read_metrics(path: Path | str) -> dict[str, Any]:
    """A `metrics.json` (or the folder holding it).

    Raises:
        ValueError: not readable, or not this format and version.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "metrics.json"
    return read_versioned_json(p, "a metrics file", METRICS_FORMAT, METRICS_VERSION)


def merge_metrics(docs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """One doc with the models of several evaluations of the same samples.

    Raises:
        ValueError: the docs evaluated different data, splits or tasks, or share a label.
    """
    if not docs:
        raise ValueError("merge_metrics: nothing to merge")
    first = docs[0]
    models: dict[str, Any] = {}

    def samples_of(doc: Mapping[str, Any]) -> dict[str, Any]:
        # The folder as a path, not as typed: `runs/x` and `/work/runs/x` are one dataset.
        return {**doc["data"], "dir": str(Path(doc["data"]["dir"]).resolve())}

    for doc in docs:
        if samples_of(doc) != samples_of(first):
            raise ValueError(
                f"metrics of {doc['data']['dir']} ({doc['data']['split']}) and of "
                f"{first['data']['dir']} ({first['data']['split']}) are not the same samples"
            )
        for label, entry in doc["models"].items():
            if label in models:
                raise ValueError(f"model label {label!r} is in two metrics files")
            models[label] = entry
    return {**first, "command": None, "models": models}
