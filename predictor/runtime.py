"""The runtimes a loaded model predicts in: ONNX Runtime (the loop's default) or PyTorch.

`RiskAwarePredictor.final_layer` (the encoder and the last decoder layer's heads) is exported
by `torch.export` and `torch.onnx` with the target, agent and polyline axes dynamic, and run by
ONNX Runtime on one thread; NMS stays in PyTorch (`RiskAwarePredictor.prediction_from`), the
same code for both runtimes. ONNX Runtime runs the graph's few hundred small operations with
less overhead each than PyTorch's dispatcher (docs/benchmarks.md has the figures); the outputs
agree with PyTorch's to rounding (trajectories within 1e-4 m, probabilities within 1e-5: a test
on recorded samples).

The exported graph is made from whatever model is loaded, once, and cached
(`default_cache_dir()`, `NAME-DIGEST.onnx`, DIGEST of the model: its class, config and every
parameter and buffer), with its description beside it, `NAME-DIGEST.onnx.json`:
`{"format": "predictor-onnx", "version": 1, "model_sha256": ..., "onnx_sha256": ...,
"versions": {"torch": ..., "onnxscript": ..., "onnxruntime": ...}, "outputs": [...]}`.
A cached graph is used only while it matches: the model's digest, its own bytes, the versions
installed now, and, at every load, PyTorch's outputs on a fixed synthetic probe scene (which
catches a change of the model's code under the same weights). Anything else is exported anew,
or refused with a one-line `ValueError` when rebuilding is not allowed: never used.
Exporting takes about half a minute of one core for the small model (`make venv` does it for
the shipped checkpoints):

    python -m predictor.runtime                      # the shipped checkpoints
    python -m predictor.runtime runs/train/mtr/best.json
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.metadata
import json
import logging
import os
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from predictor.config import DEFAULT_RUNTIME, RUNTIMES
from predictor.contract.files import atomic_path, file_sha256, write_json_atomic
from predictor.decoder import LayerPrediction
from predictor.encoder import SCENE_FIELDS, scene_tensors
from predictor.features import AGENT_LAYOUT, MAP_LAYOUT, RISK_LAYOUT
from predictor.model import FinalLayer, RiskAwarePredictor
from predictor.prediction import Prediction, Predictor
from predictor.samples import Batch

FORMAT = "predictor-onnx"
VERSION = 2
"""The description's format; a new version (a change of the export) exports anew. 2: the
graph of issue 19's cheaper model code (the same outputs, fewer and smaller operations): a
graph of version 1 still passes the probe, so only the version keeps it from being used."""
OUTPUT_NAMES = ("trajectories", "logits", "query_risk")
"""`final_layer`'s outputs, in order (`query_risk`, the risk of every query, only with APR; not
`risk`, an input's name)."""
PROBE_TOLERANCE = 1e-4
"""The largest difference allowed between the graph's and PyTorch's outputs on the probe scene,
relative to each output's largest magnitude (at least 1). Rounding alone gives about 1e-6; a
graph of other weights or code differs by far more."""
MAX_SIZE = 4096
"""The largest number of targets, agents or polylines an exported graph takes."""
VERSIONED = ("torch", "onnxscript", "onnxruntime")
"""The packages an exported graph depends on: another version of any exports anew."""


def default_cache_dir() -> Path:
    """Where exported graphs go: `$XDG_CACHE_HOME/riskaware-cosim/onnx` (`~/.cache` without)."""
    root = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(root) / "riskaware-cosim" / "onnx"


def installed_versions() -> dict[str, str]:
    """The installed versions of `VERSIONED`."""
    return {name: importlib.metadata.version(name) for name in VERSIONED}


def model_sha256(model: RiskAwarePredictor) -> str:
    """Digest of what the graph is made of: the class, the config, every parameter and buffer.

    Buffers include the non-persistent ones (the intention points, the risk levels); each
    tensor counts with its name, dtype and shape.
    """
    digest = hashlib.sha256(type(model).__qualname__.encode())
    digest.update(repr(model.config).encode())
    for name, tensor in [*model.named_parameters(), *model.named_buffers()]:
        t = tensor.detach().cpu().contiguous()
        digest.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        digest.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return digest.hexdigest()


def cache_paths(name: str, digest: str, cache_dir: Path) -> tuple[Path, Path]:
    """(graph, description) of a model `name` with `digest` in `cache_dir`."""
    path = cache_dir / f"{name}-{digest[:16]}.onnx"
    return path, path.with_name(path.name + ".json")


def probe_scene(model: RiskAwarePredictor) -> tuple[torch.Tensor, ...]:
    """A fixed synthetic batch for exporting and checking: `SCENE_FIELDS` in order.

    Two targets, three agent slots, five polylines, with padding of every kind (an agent and
    a polyline never observed, an agent and a polyline observed in part), features drawn at
    about their scale (`FieldLayout.inverse_scales`). No size is 0 or 1, so `torch.export`
    keeps every dynamic axis symbolic.
    """
    task = model.config.task
    b, n, m, th, p = 2, 3, 5, task.history_steps, task.polyline_points
    rng = np.random.default_rng(0)

    def features(shape: tuple[int, ...], inverse_scales: np.ndarray) -> torch.Tensor:
        return torch.from_numpy((rng.standard_normal(shape) / inverse_scales).astype(np.float32))

    agents_valid = np.ones((b, n, th), np.bool_)
    agents_valid[0, 2] = False
    agents_valid[1, 1, : th // 2] = False
    map_valid = np.ones((b, m, p), np.bool_)
    map_valid[0, 4] = False
    map_valid[1, 2, p // 2 :] = False
    return (
        features((b, n, th, len(AGENT_LAYOUT)), AGENT_LAYOUT.inverse_scales()),
        torch.from_numpy(agents_valid),
        features((b, n, th, len(RISK_LAYOUT)), RISK_LAYOUT.inverse_scales()),
        features((b, m, p, len(MAP_LAYOUT)), MAP_LAYOUT.inverse_scales()),
        torch.from_numpy(map_valid),
    )


def export_onnx(model: RiskAwarePredictor, path: Path) -> None:
    """Export `model.final_layer` to the ONNX file `path` (atomically)."""
    scene = probe_scene(model)
    dims = [torch.export.Dim(n, min=1, max=MAX_SIZE) for n in ("targets", "agents", "polylines")]
    axes = ({0: dims[0], 1: dims[1]},) * 3 + ({0: dims[0], 1: dims[2]},) * 2
    n_out = 3 if model.config.apr else 2
    onnx_log = logging.getLogger("torch.onnx")
    level = onnx_log.level
    try:
        with warnings.catch_warnings():
            # The exporters' deprecation warnings and log lines (operators of packages not
            # installed) say nothing about this graph.
            warnings.simplefilter("ignore")
            onnx_log.setLevel(logging.ERROR)
            program = torch.export.export(
                FinalLayer(model).eval(), scene, dynamic_shapes={"scene": axes}
            )
            onnx = torch.onnx.export(
                program,
                scene,
                input_names=list(SCENE_FIELDS),
                output_names=list(OUTPUT_NAMES[:n_out]),
                dynamo=True,
                # onnxscript's optimiser folds the shape arithmetic of the dynamic axes, which
                # ONNX Runtime's own passes leave (2,379 nodes to 960; 7.8 against 8.8 ms
                # for 4 targets), in about 6 s of CPU.
                optimize=True,
                verbose=False,
            )
    finally:
        onnx_log.setLevel(level)
    if onnx is None:
        raise RuntimeError("torch.onnx.export returned no program")
    with atomic_path(path) as tmp:
        onnx.save(str(tmp))


@dataclass(frozen=True)
class OnnxPredictor:
    """A `RiskAwarePredictor` whose `final_layer` runs in ONNX Runtime; NMS in PyTorch.

    Attributes:
        model: the PyTorch model (its NMS and config; its `final_layer` is the reference).
        path: the exported graph.
        session: the ONNX Runtime session on it (one thread).
    """

    model: RiskAwarePredictor
    path: Path
    session: Any

    def final_layer(self, *scene: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """`RiskAwarePredictor.final_layer` of the scene tensors, in ONNX Runtime."""
        feed = {n: t.numpy() for n, t in zip(SCENE_FIELDS, scene, strict=True)}
        return tuple(torch.from_numpy(o) for o in self.session.run(None, feed))

    def predict(self, batch: Batch) -> Prediction:
        """`RiskAwarePredictor.predict` with the graph in ONNX Runtime."""
        out = self.final_layer(*scene_tensors(batch))
        with torch.inference_mode():
            return self.model.prediction_from(
                LayerPrediction(out[0], out[1], out[2] if len(out) > 2 else None)
            )


DISABLED_OPTIMIZERS = ("SkipLayerNormFusion",)
"""ONNX Runtime graph rewrites not applied: its fused residual-add and LayerNorm kernel took
three times as long as the two operations it replaces (110 against 34 us at 4 x 68 tokens of
64), 0.5 ms of a 4-target call (docs/benchmarks.md)."""


def _session(path: Path) -> Any:
    import onnxruntime

    options = onnxruntime.SessionOptions()
    # A batch of a few targets: more threads only spin against SUMO and each other.
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    options.log_severity_level = 3
    # Extended, not all: the remaining level only adds layout rewrites for convolutions.
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_EXTENDED
    return onnxruntime.InferenceSession(
        str(path),
        options,
        providers=["CPUExecutionProvider"],
        disabled_optimizers=list(DISABLED_OPTIMIZERS),
    )


def _mismatch(path: Path, meta_path: Path, digest: str) -> str | None:
    """Why the cached graph at `path` may not be used for a model of `digest`, or None."""
    if not path.is_file() or not meta_path.is_file():
        return "no exported graph of this model"
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        return "its description is unreadable"
    if not isinstance(meta, dict) or (meta.get("format"), meta.get("version")) != (FORMAT, VERSION):
        return f"its description is not {FORMAT} version {VERSION}"
    if meta.get("model_sha256") != digest:
        return "it was exported from other weights or another config"
    if meta.get("versions") != installed_versions():
        return f"it was exported with {meta.get('versions')}, installed are {installed_versions()}"
    if meta.get("onnx_sha256") != file_sha256(path):
        return "the file is not the one exported (sha256 differs)"
    return None


def probe_difference(model: RiskAwarePredictor, runtime: OnnxPredictor) -> float:
    """The largest relative difference between the graph's and PyTorch's probe outputs."""
    scene = probe_scene(model)
    with torch.inference_mode():
        want = model.final_layer(*scene)
    got = runtime.final_layer(*scene)
    if len(got) != len(want) or any(g.shape != w.shape for g, w in zip(got, want, strict=True)):
        return float("inf")
    return max(
        float((g - w).abs().max()) / max(1.0, float(w.abs().max()))
        for g, w in zip(got, want, strict=True)
    )


def onnx_predictor(
    model: RiskAwarePredictor,
    name: str,
    cache_dir: Path | None = None,
    rebuild: bool = True,
    on_export: Callable[[Path], None] | None = None,
) -> OnnxPredictor:
    """`model` in ONNX Runtime: its cached exported graph, exported first if need be.

    Args:
        model: the loaded model (eval mode).
        name: the graph's file name stem (the checkpoint's, say).
        cache_dir: where graphs are cached (default `default_cache_dir()`).
        rebuild: export anew when the cached graph is missing or does not match; False:
            refuse instead.
        on_export: called with the path before an export (minutes: tell the user).

    Raises:
        ValueError: (one line) no matching graph and `rebuild` is False, the graph cannot be
            written, or a freshly exported graph disagrees with PyTorch on the probe scene.
    """
    cache_dir = default_cache_dir() if cache_dir is None else cache_dir
    digest = model_sha256(model)
    path, meta_path = cache_paths(name, digest, cache_dir)
    problem = _mismatch(path, meta_path, digest)
    if problem is None:
        runtime = OnnxPredictor(model, path, _session(path))
        difference = probe_difference(model, runtime)
        if difference <= PROBE_TOLERANCE:
            return runtime
        problem = f"its outputs differ from PyTorch's by {difference:.2g} on the probe scene"
    if not rebuild:
        raise ValueError(f"{path}: not used: {problem} (python -m predictor.runtime exports it)")
    if on_export is not None:
        on_export(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        meta_path.unlink(missing_ok=True)
        export_onnx(model, path)
        write_json_atomic(
            meta_path,
            {
                "format": FORMAT,
                "version": VERSION,
                "model_sha256": digest,
                "onnx_sha256": file_sha256(path),
                "versions": installed_versions(),
                "outputs": list(OUTPUT_NAMES[: 3 if model.config.apr else 2]),
            },
        )
    except OSError as err:  # a cache folder that cannot be written, a full disk
        raise ValueError(f"{path}: cannot be exported there ({err.strerror or err})") from err
    runtime = OnnxPredictor(model, path, _session(path))
    difference = probe_difference(model, runtime)
    if difference > PROBE_TOLERANCE:
        raise ValueError(
            f"{path}: the exported graph differs from PyTorch by {difference:.2g} on the probe"
        )
    return runtime


def runtime_predictor(
    model: nn.Module, name: str, runtime: str = DEFAULT_RUNTIME, **options: Any
) -> Predictor:
    """`model` in `runtime` (`RUNTIMES`): ONNX Runtime for a `RiskAwarePredictor`, else itself.

    `options` go to `onnx_predictor`. The recurrent baselines have no exported graph: they
    predict in PyTorch whatever the runtime.

    Raises:
        ValueError: an unknown runtime, or what `onnx_predictor` raises.
    """
    if runtime not in RUNTIMES:
        raise ValueError(f"unknown runtime {runtime!r}: use {' or '.join(RUNTIMES)}")
    if runtime == "onnx" and isinstance(model, RiskAwarePredictor):
        return onnx_predictor(model, name, **options)
    predictor: Predictor = model  # type: ignore[assignment]
    return predictor


def main(argv: list[str] | None = None) -> None:
    """Export (or check) the cached graphs of checkpoints: the shipped ones by default."""
    from predictor.checkpoint import SHIPPED_CHECKPOINTS, load_checkpoint

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("checkpoint", nargs="*", type=Path, help="checkpoint JSON")
    parser.add_argument("--cache-dir", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    paths = args.checkpoint or [p for p in SHIPPED_CHECKPOINTS.values() if p.is_file()]
    for path in paths:
        model, _ = load_checkpoint(path)
        assert isinstance(model, RiskAwarePredictor), f"{path}: no exported graph for this model"
        t0 = time.perf_counter()
        runtime = onnx_predictor(model, Path(path).stem, args.cache_dir)
        print(f"{runtime.path} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)


if __name__ == "__main__":
    main()
