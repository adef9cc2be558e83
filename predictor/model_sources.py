"""The models an evaluation names: `cv`, `ca` or checkpoints, parsed, loaded and described.

`parse_models("cv,ours=runs/train/risk_aware")` gives (label, source) pairs, `load_models`
the `ModelSource`s (physics models take the checkpoints' task), `plain_nms_variant` an ERQ
model's second entry scored with plain endpoint NMS. `predictor.evaluation` scores them.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from predictor.baselines import PHYSICS_MODELS, PhysicsPredictor
from predictor.checkpoint import checkpoint_paths, load_checkpoint
from predictor.config import MODEL_NAMES, ModelConfig, TaskConfig
from predictor.prediction import Prediction, Predictor
from predictor.samples import Batch

PLAIN_NMS = " (plain NMS)"
"""The label suffix of an ERQ model's entry scored with plain endpoint NMS."""


@dataclass(frozen=True)
class ModelSource:
    """One model to evaluate.

    Attributes:
        label: its name in the tables.
        model_name: `cv`, `ca`, or the checkpoint's model (`MODEL_NAMES`).
        predictor: the loaded model.
        config: the checkpoint's config (None for the physics models).
        checkpoint: the checkpoint JSON (None for the physics models).
        meta: the checkpoint's meta (training arguments and history).
        variant_of: for the plain-NMS entry of an ERQ model (`plain_nms_variant`), the
            label of the model it is; None otherwise.
    """

    label: str
    model_name: str
    predictor: Predictor
    config: ModelConfig | None = None
    checkpoint: Path | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    variant_of: str | None = None

    @property
    def risk_levels(self) -> tuple[float, ...]:
        """The risk intention levels of an ERQ model, else ()."""
        if self.config is None or not self.config.erq:
            return ()
        return self.config.risk_levels

    def describe(self) -> dict[str, Any]:
        """JSON-ready: model, source, config, weights checksum, training summary."""
        out: dict[str, Any] = {"model": self.model_name, "source": self.model_name}
        if self.checkpoint is not None and self.config is not None:
            doc = json.loads(self.checkpoint.read_text())
            out.update(
                source=str(self.checkpoint),
                weights_sha256=doc.get("weights_sha256"),
                config=self.config.to_dict(),
                training=training_summary(self.meta, _whole_training(self.checkpoint)),
            )
        if self.risk_levels:
            out["nms"] = "plain" if self.variant_of is not None else "within_risk_level"
        if self.variant_of is not None:
            out["variant_of"] = self.variant_of
        return out


class _PlainNMS:
    """An ERQ model predicting with plain endpoint NMS (`RiskAwarePredictor.predict`)."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def predict(self, batch: Batch) -> Prediction:
        """The model's prediction, NMS over every query."""
        prediction: Prediction = self.model.predict(batch, plain_nms=True)
        return prediction


def plain_nms_variant(source: ModelSource) -> ModelSource | None:
    """The ERQ model of `source` scored with plain endpoint NMS; None for other models."""
    if not source.risk_levels:
        return None
    return replace(
        source,
        label=source.label + PLAIN_NMS,
        predictor=_PlainNMS(source.predictor),
        variant_of=source.label,
    )


def _whole_training(checkpoint: Path) -> Mapping[str, Any] | None:
    """The meta of the training's last epoch beside a `best.json` (its `last.json`), if any.

    A best checkpoint's own history ends at the best epoch; the epochs and seconds of the
    whole training are the last one's.
    """
    last = checkpoint.with_name("last.json")
    if checkpoint.name != "best.json" or not last.is_file():
        return None
    meta = json.loads(last.read_text()).get("meta")
    return meta if isinstance(meta, Mapping) else None


def training_summary(
    meta: Mapping[str, Any], whole: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """From a checkpoint's meta: epochs run, best epoch, its validation metric, seconds.

    `whole`: the meta of the same training's last epoch, for the epochs and seconds of the
    whole training (a best checkpoint's history ends at the best epoch).
    """
    history = (whole or meta).get("history", [])
    seconds = sum(float(h.get("seconds", 0.0)) for h in history if isinstance(h, Mapping))
    args = meta.get("args", {})
    return {
        "epochs_run": len(history),
        "best_epoch": meta.get("best_epoch"),
        "best_val_minFDE": meta.get("best_metric"),
        "seconds": seconds,
        "train_events": meta.get("train_events"),
        "val_events": meta.get("val_events"),
        "args": args if isinstance(args, Mapping) else {},
    }


def resolve_checkpoint(path: Path | str) -> Path:
    """The checkpoint JSON named by `path`.

    `path`: a JSON, a safetensors file, a stem, or a training folder (its `best.json`).

    Raises:
        ValueError: nothing there.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "best.json"
    json_path, _ = checkpoint_paths(p)
    if not json_path.is_file():
        raise ValueError(f"{path}: no checkpoint there (looked for {json_path})")
    return json_path


def _default_label(json_path: Path) -> str:
    stem = json_path.with_suffix("").name
    return json_path.parent.name if stem in ("best", "last") and json_path.parent.name else stem


def parse_models(spec: str | Sequence[str]) -> list[tuple[str, str]]:
    """(label, source) pairs from `cv,ca,runs/a/best.json,ours=runs/b` (or a list of those).

    Raises:
        ValueError: an empty list, an unknown name, a learned model named without a
            checkpoint, a missing checkpoint, or a label given twice.
    """
    tokens = spec.split(",") if isinstance(spec, str) else list(spec)
    tokens = [t.strip() for t in tokens if t.strip()]
    if not tokens:
        raise ValueError("no models given: name cv, ca or checkpoints, comma-separated")
    pairs: list[tuple[str, str]] = []
    for token in tokens:
        label, sep, source = token.partition("=")
        if not sep or "/" in label:  # no label, or an "=" inside a path
            label, source = "", token
        if source in PHYSICS_MODELS:
            pairs.append((label or source, source))
            continue
        if not Path(source).exists() and not checkpoint_paths(source)[0].is_file():
            if source in MODEL_NAMES:
                raise ValueError(
                    f"model {source!r} is learned: give its checkpoint (e.g. "
                    f"runs/train/{source}/best.json); only cv and ca need none"
                )
            raise ValueError(
                f"unknown model {source!r}: give cv, ca or a checkpoint (JSON, stem or "
                "training folder)"
            )
        json_path = resolve_checkpoint(source)
        pairs.append((label or _default_label(json_path), str(json_path)))
    labels = [label for label, _ in pairs]
    twice = sorted({x for x in labels if labels.count(x) > 1})
    if twice:
        raise ValueError(
            f"model label(s) {', '.join(twice)} given twice: name them LABEL=PATH to tell apart"
        )
    return pairs


def load_models(pairs: Sequence[tuple[str, str]], device: str = "cpu") -> list[ModelSource]:
    """Load every model of `parse_models`; physics models take the checkpoints' task.

    Raises:
        ValueError: a broken checkpoint (`load_checkpoint`'s reasons), or checkpoints made
            for different tasks (they would need different samples).
    """
    learned: list[ModelSource] = []
    for label, source in pairs:
        if source in PHYSICS_MODELS:
            continue
        model, info = load_checkpoint(source, device)
        learned.append(
            ModelSource(label, info.model_name, model, info.config, Path(source), info.meta)  # type: ignore[arg-type]
        )
    task = common_task(learned)
    out: list[ModelSource] = []
    by_label = {m.label: m for m in learned}
    for label, source in pairs:
        if source in PHYSICS_MODELS:
            out.append(ModelSource(label, source, PhysicsPredictor(source, task)))
        else:
            out.append(by_label[label])
    return out


def common_task(models: Sequence[ModelSource]) -> TaskConfig:
    """The one `TaskConfig` of the learned models (`TaskConfig()` if none).

    Raises:
        ValueError: two checkpoints were trained on different sample definitions.
    """
    tasks = [(m, m.config.task) for m in models if m.config is not None]
    if not tasks:
        return TaskConfig()
    first, task = tasks[0]
    for other, t in tasks[1:]:
        if t != task:
            diff = [
                f"{k} {getattr(task, k)} vs {getattr(t, k)}"
                for k in asdict(task)
                if getattr(task, k) != getattr(t, k)
            ]
            raise ValueError(
                f"{first.checkpoint} and {other.checkpoint} were trained for different tasks "
                f"({'; '.join(diff)}): evaluate them separately"
            )
    return task
