"""Every constant of the prediction task and of the models, in one place.

`TaskConfig` fixes what a sample is (history, future, agents, map); `ModelConfig` fixes a
network (widths, depths, the risk-aware switches, the loss weights). Two named model configs
exist: `small` (trainable on a CPU) and `paper` (the paper's Section VI.A). Override a field
with `dataclasses.replace`, e.g. `replace(model_config("small"), erq=False)`.

Time grid (the choice `shared/spec/metrics.md` asks to state): the recording is 20 Hz with the
onset at frame 100 of frames 0..199 (t = -5.0 .. +4.95 s); the model runs at 10 Hz.
- History: 2 s, 20 steps, frames 62, 64, ..., 100 (t = -1.9 .. 0.0 s); the onset is the last.
- Future: 5 s, 50 steps, frames 101, 103, ..., 199 (t = 0.05 .. 4.95 s). The window ends at
  +4.95 s, so no 10 Hz grid through the onset frame reaches +5.0 s; this grid is the 10 Hz
  grid that covers the whole recorded future, ending at its last frame.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from predictor._types import FloatArray, IntArray
from predictor.contract.window import ONSET_FRAME, RECORD_HZ, WINDOW

PATH_SMOOTHING = 3.0
"""lambda of the third-difference smoother of the learned models' kept modes
(`predictor.prediction.smooth_paths`). The decoders regress every future position on its own
and their modes zigzag by about 10 cm from step to step, which reads as 10 m/s^2 of lateral
acceleration at 20 m/s: half the steps beyond friction. With lambda = 3 a period-two zigzag
keeps 1/193 of its size while a recorded future moves 3 mm on average (13 cm at most);
minADE and minFDE changed by under 0.3 % (measured on session 8's ds4600 evaluation,
docs/evaluation.md, not on a test split reported since)."""

RISK_LEVELS_3: tuple[float, ...] = (300.0, 600.0, 999.0)
"""The paper's three risk intention queries (raw 0..999 risk scale)."""
RISK_LEVELS_4: tuple[float, ...] = (300.0, 500.0, 650.0, 999.0)
"""The paper's four risk intention queries (raw 0..999 risk scale)."""


@dataclass(frozen=True)
class TaskConfig:
    """What one sample holds: the time grid, the agents and the map around the target.

    Attributes:
        record_hz: rate of the recorded tracks (Hz).
        onset_frame: recorded frame of the prediction time t0: the hazard onset
            (`ONSET_FRAME`), the only t0 that evaluation uses; training may add samples
            at earlier frames (`before_onset`).
        n_frames: recorded frames per event window.
        stride: recorded frames per model step (2: 10 Hz from 20 Hz).
        history_steps: model steps of history, the onset included.
        future_steps: model steps of future.
        future_offset: recorded frames from the onset to the first future step.
        max_agents: agents per sample, the target (always index 0) included.
        max_others: other vehicles whose ground-truth futures a sample keeps for the safety
            metrics (nearest to the target over the future first).
        map_radius: lane points farther than this from the target at t0 are dropped (m).
        max_polylines: map polylines kept per sample (nearest first).
        polyline_points: points P per polyline.
        polyline_spacing: distance between resampled centreline points (m).
    """

    record_hz: float = RECORD_HZ
    onset_frame: int = ONSET_FRAME
    n_frames: int = WINDOW
    stride: int = 2
    history_steps: int = 20
    future_steps: int = 50
    future_offset: int = 1
    max_agents: int = 32
    max_others: int = 32
    map_radius: float = 100.0
    max_polylines: int = 96
    polyline_points: int = 10
    polyline_spacing: float = 2.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ValueError(f"TaskConfig.{f.name} must be a positive number, got {value}")
        if self.history_frames[0] < 0:
            raise ValueError(
                f"TaskConfig: {self.history_steps} history steps of stride {self.stride} reach "
                f"before frame 0 (onset at frame {self.onset_frame})"
            )
        if self.future_frames[-1] >= self.n_frames:
            raise ValueError(
                f"TaskConfig: the future reaches frame {self.future_frames[-1]}, but a window "
                f"has frames 0..{self.n_frames - 1}"
            )

    def before_onset(self, frames: int) -> TaskConfig:
        """The same task predicted `frames` recorded frames before the hazard onset.

        Extra training samples (`shared/spec/metrics.md` allows them): same shapes, the
        history and future grids moved back; collision times stay relative to t0.
        """
        return dataclasses.replace(self, onset_frame=ONSET_FRAME - frames)

    @property
    def dt(self) -> float:
        """Model step (s)."""
        return self.stride / self.record_hz

    @property
    def history_frames(self) -> IntArray:
        """Recorded frames of the history steps, `(history_steps,)`, the onset last."""
        first = self.onset_frame - (self.history_steps - 1) * self.stride
        return np.arange(first, self.onset_frame + 1, self.stride, dtype=np.int64)

    @property
    def future_frames(self) -> IntArray:
        """Recorded frames of the future steps, `(future_steps,)`."""
        first = self.onset_frame + self.future_offset
        return first + self.stride * np.arange(self.future_steps, dtype=np.int64)

    @property
    def history_times(self) -> FloatArray:
        """Seconds relative to the onset of the history steps, `(history_steps,)`."""
        return (self.history_frames - self.onset_frame) / self.record_hz

    @property
    def future_times(self) -> FloatArray:
        """Seconds after the onset of the future steps, `(future_steps,)`."""
        return (self.future_frames - self.onset_frame) / self.record_hz


@dataclass(frozen=True)
class ModelConfig:
    """A network and its training losses.

    Attributes:
        name: the config's name (`small`, `paper`, or a user's).
        d_encoder: token width of the scene encoder D_enc.
        d_decoder: query width of the decoder D_dec.
        n_encoder_layers: self-attention layers N_enc.
        n_decoder_layers: decoder layers N_dec.
        n_heads: attention heads of every attention module.
        dropout: dropout on the attention layers' outputs and in their feed-forward blocks.
        attention_dropout: dropout on the attention weights themselves. 0 by default: on a
            CPU it took 29 % of a training step (scaled_dot_product_attention leaves its fused
            kernel for the unfused one), and the small models underfit (every training's
            best epoch was its last), so the regularisation did not pay. Checkpoints from
            before the field trained with it equal to `dropout`.
        ff_factor: feed-forward width as a multiple of the layer width.
        polyline_layers: MLP layers of each PointNet polyline encoder before the pooling.
        rse: risk-incorporated scene encoder (risk tokens of their own).
        erq: endpoint-risk-combined intention queries (risk branch in the decoder).
        apr: auxiliary prediction of the future risk sequence.
        n_end: endpoint intention points N_end (k-means on training endpoints).
        risk_levels: risk intention queries on the raw 0..999 scale (used with `erq`).
        query_centre_update: MTR's dynamic query centres: from the second decoder layer on,
            the cross-attention's query position is each endpoint query's endpoint as the
            previous layer predicted it (the mean over its risk cells), not the fixed
            intention point. Checkpoints from before the field ran without it.
        n_modes: modes kept after NMS at inference.
        nms_distance: endpoint distance (m) under which NMS suppresses a mode.
        path_smoothing: lambda of the smoother the kept modes' positions pass through at
            inference (`predictor.prediction.smooth_paths`; 0: none). A decoding step like
            NMS, nothing learned: checkpoints from before the field are decoded with it too.
        risk_loss_weight: weight of L_risk in the total loss.
        dense_loss_weight: weight of L_dense in the total loss.
        velocity_loss_weight: weight of the velocity L1 inside the regression losses.
        rnn_hidden: hidden width of the LSTM / GRU baselines.
        task: the sample definition the model was built for.
    """

    name: str = "small"
    d_encoder: int = 64
    d_decoder: int = 64
    n_encoder_layers: int = 2
    n_decoder_layers: int = 2
    n_heads: int = 4
    dropout: float = 0.1
    attention_dropout: float = 0.0
    ff_factor: int = 4
    polyline_layers: int = 3
    rse: bool = True
    erq: bool = True
    apr: bool = True
    n_end: int = 16
    risk_levels: tuple[float, ...] = RISK_LEVELS_3
    query_centre_update: bool = True
    n_modes: int = 6
    nms_distance: float = 2.5
    path_smoothing: float = PATH_SMOOTHING
    risk_loss_weight: float = 0.3
    dense_loss_weight: float = 1.0
    velocity_loss_weight: float = 0.2
    rnn_hidden: int = 128
    task: TaskConfig = field(default_factory=TaskConfig)

    def __post_init__(self) -> None:
        object.__setattr__(self, "risk_levels", tuple(float(v) for v in self.risk_levels))
        for name in ("d_encoder", "d_decoder", "n_heads", "n_end", "n_modes", "rnn_hidden"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"ModelConfig.{name} must be >= 1, got {getattr(self, name)}")
        for name in ("d_encoder", "d_decoder"):
            if getattr(self, name) % self.n_heads:
                raise ValueError(
                    f"ModelConfig.{name} = {getattr(self, name)} is not divisible by "
                    f"n_heads = {self.n_heads}"
                )
        if self.n_decoder_layers < 1 or self.n_encoder_layers < 0 or self.polyline_layers < 1:
            raise ValueError("ModelConfig: needs >= 1 decoder layer and >= 1 polyline layer")
        for name in ("dropout", "attention_dropout"):
            if not 0.0 <= getattr(self, name) < 1.0:
                raise ValueError(
                    f"ModelConfig.{name} must lie in [0, 1), got {getattr(self, name)}"
                )
        if not (math.isfinite(self.path_smoothing) and self.path_smoothing >= 0):
            raise ValueError(
                f"ModelConfig.path_smoothing must be a finite number >= 0, got "
                f"{self.path_smoothing}"
            )
        if self.erq and not self.risk_levels:
            raise ValueError("ModelConfig: erq needs at least one risk level")
        if any(not 0.0 <= v <= 999.0 for v in self.risk_levels):
            raise ValueError(f"ModelConfig.risk_levels must lie in [0, 999]: {self.risk_levels}")
        if self.n_modes > self.n_queries:
            raise ValueError(
                f"ModelConfig: n_modes = {self.n_modes} exceeds the {self.n_queries} queries"
            )

    @property
    def n_risk(self) -> int:
        """Risk intention queries N_risk (1 without `erq`: one query per endpoint)."""
        return len(self.risk_levels) if self.erq else 1

    @property
    def n_queries(self) -> int:
        """Modes the decoder predicts before NMS: N_end x N_risk."""
        return self.n_end * self.n_risk

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (nested `task`, tuples as lists)."""
        out = dataclasses.asdict(self)
        out["risk_levels"] = list(self.risk_levels)
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ModelConfig:
        """Rebuild from `to_dict`'s output.

        A config written before a field of `ADDED_FIELDS` existed reads it as the value
        that config ran with.

        Raises:
            ValueError: unknown or missing fields, or invalid values; the message names them.
        """
        if isinstance(data, Mapping):
            data = {**{k: f(data) for k, f in ADDED_FIELDS.items() if k not in data}, **data}
        config: ModelConfig = _from_dict(cls, data)
        return config


ADDED_FIELDS: Mapping[str, Callable[[Mapping[str, Any]], Any]] = {
    "attention_dropout": lambda data: data.get("dropout"),
    "query_centre_update": lambda data: False,
    "path_smoothing": lambda data: PATH_SMOOTHING,
}
"""`ModelConfig` fields added after checkpoints were written, and, from such a config, the
value it ran with (the attention weights' dropout was `dropout`; the centres were fixed), or
for a decoding step, the value it is decoded with now (`path_smoothing`)."""


def _from_dict(cls: type[Any], data: Mapping[str, Any]) -> Any:
    if not isinstance(data, Mapping):
        raise ValueError(f"{cls.__name__}: expected a mapping, got {type(data).__name__}")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - set(known))
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown fields {', '.join(unknown)}")
    missing = sorted(set(known) - set(data))
    if missing:
        raise ValueError(f"{cls.__name__}: missing fields {', '.join(missing)}")
    defaults = cls() if cls is TaskConfig else ModelConfig()
    values: dict[str, Any] = {}
    for name, value in data.items():
        default = getattr(defaults, name)
        if name == "task":
            values[name] = _from_dict(TaskConfig, value)
        elif name == "risk_levels":
            if not isinstance(value, list | tuple):
                raise ValueError(f"{cls.__name__}.risk_levels must be a list, got {value!r}")
            values[name] = tuple(_number(cls, name, v) for v in value)
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ValueError(f"{cls.__name__}.{name} must be true or false, got {value!r}")
            values[name] = value
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{cls.__name__}.{name} must be an integer, got {value!r}")
            values[name] = value
        elif isinstance(default, float):
            values[name] = _number(cls, name, value)
        else:
            if not isinstance(value, str):
                raise ValueError(f"{cls.__name__}.{name} must be a string, got {value!r}")
            values[name] = value
    try:
        return cls(**values)
    except TypeError as err:
        raise ValueError(f"{cls.__name__}: {err}") from err


def _number(cls: type[Any], name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{cls.__name__}.{name} must be a number, got {value!r}")
    return float(value)


MODEL_CONFIGS: Mapping[str, ModelConfig] = {
    "small": ModelConfig(),
    "paper": ModelConfig(
        name="paper",
        d_encoder=256,
        d_decoder=512,
        n_encoder_layers=6,
        n_decoder_layers=6,
        n_heads=8,
        rnn_hidden=256,
    ),
}
"""The named configs. `small`: 64 wide, 2 + 2 layers, 4 heads (trains on a CPU).
`paper`: Section VI.A (D_enc 256, D_dec 512, 6 layers, 8 heads, dropout 0.1)."""

MODEL_NAMES: tuple[str, ...] = (
    "risk_aware",
    "risk_aware_4rq",
    "mtr",
    "lstm",
    "gru",
    "cv",
    "ca",
)
"""Models `model_config` knows. `risk_aware`: RSE + ERQ + APR, 16 endpoints x 3 risk levels
(Ours-3rq); `risk_aware_4rq`: 4 risk levels (Ours-4rq); `mtr`: every switch off, 64 endpoint
intentions (the MTR baseline); `lstm`, `gru`: recurrent baselines; `cv`, `ca`: physics."""

RUNTIMES: tuple[str, ...] = ("onnx", "torch")
"""What a learned model predicts in (`predictor.runtime`): `onnx`, its graph exported and run
by ONNX Runtime (the intention models; the recurrent ones stay in PyTorch), or `torch`, eager
PyTorch."""
DEFAULT_RUNTIME = "onnx"
"""The runtime of the loop (`cosim run`, `cosim record`): the faster one, docs/benchmarks.md."""


def model_config(model_name: str, config_name: str = "small", **overrides: Any) -> ModelConfig:
    """The config of a named model at a named size.

    Args:
        model_name: one of `MODEL_NAMES`.
        config_name: one of `MODEL_CONFIGS` (`small`, `paper`).
        **overrides: fields to replace afterwards (e.g. `rse=False` for an ablation).

    Raises:
        ValueError: an unknown model or config name, or an invalid override.
    """
    if config_name not in MODEL_CONFIGS:
        raise ValueError(
            f"unknown config {config_name!r}; known: {', '.join(sorted(MODEL_CONFIGS))}"
        )
    base = MODEL_CONFIGS[config_name]
    by_model: dict[str, dict[str, Any]] = {
        "risk_aware": {},
        "risk_aware_4rq": {"risk_levels": RISK_LEVELS_4},
        "mtr": {"rse": False, "erq": False, "apr": False, "n_end": 64},
        "lstm": {"rse": False, "erq": False, "apr": False},
        "gru": {"rse": False, "erq": False, "apr": False},
        "cv": {"rse": False, "erq": False, "apr": False},
        "ca": {"rse": False, "erq": False, "apr": False},
    }
    if model_name not in by_model:
        raise ValueError(f"unknown model {model_name!r}; known: {', '.join(MODEL_NAMES)}")
    try:
        return dataclasses.replace(base, **{**by_model[model_name], **overrides})
    except TypeError as err:
        raise ValueError(f"model_config: {err}") from err
