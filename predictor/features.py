"""Named feature layouts: every feature tensor's last axis is built from, and read by, name.

A layout is an ordered tuple of field names; `stack` builds the tensor from a mapping of name
to array and refuses a mapping that misses or adds a name, and `index` finds a field. Nothing
in the package indexes a feature axis by a bare number.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from predictor._types import AnyArray


@dataclass(frozen=True)
class FieldLayout:
    """The ordered fields of a feature axis.

    Attributes:
        name: what the layout describes (for error messages).
        fields: the field names, in order along the feature axis.
        scales: a typical magnitude of each field (in its unit), by name; a network divides
            its inputs by these so that metres, m/s and one-hots all enter at about 1.
            Empty for layouts that are outputs.
    """

    name: str
    fields: tuple[str, ...]
    scales: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if len(set(self.fields)) != len(self.fields):
            raise ValueError(f"{self.name}: duplicate field names in {self.fields}")
        if self.scales and set(self.scales) != set(self.fields):
            raise ValueError(
                f"{self.name}: scales must name every field exactly; missing "
                f"{sorted(set(self.fields) - set(self.scales))}, unknown "
                f"{sorted(set(self.scales) - set(self.fields))}"
            )
        if any(not v > 0 for v in self.scales.values()):
            raise ValueError(f"{self.name}: scales must be > 0")

    def __len__(self) -> int:
        return len(self.fields)

    def index(self, field: str) -> int:
        """Position of `field` on the feature axis.

        Raises:
            ValueError: `field` is not one of the layout's fields.
        """
        try:
            return self.fields.index(field)
        except ValueError:
            raise ValueError(
                f"{self.name} has no field {field!r}; fields: {', '.join(self.fields)}"
            ) from None

    def indices(self, *fields: str) -> list[int]:
        """Positions of several fields, in the order given."""
        return [self.index(f) for f in fields]

    def inverse_scales(self) -> AnyArray:
        """`(len(self),)` float32: 1 / scale of each field, in feature order.

        Raises:
            ValueError: the layout has no scales.
        """
        if not self.scales:
            raise ValueError(f"{self.name} has no input scales")
        return np.array([1.0 / self.scales[f] for f in self.fields], dtype=np.float32)

    def stack(self, values: Mapping[str, AnyArray], dtype: type = np.float32) -> AnyArray:
        """The feature tensor `(..., len(self))` from one array `(...)` per field.

        Raises:
            ValueError: a field is missing or an unknown name is given.
        """
        missing = [f for f in self.fields if f not in values]
        extra = sorted(set(values) - set(self.fields))
        if missing or extra:
            raise ValueError(f"{self.name}: missing fields {missing}, unknown fields {extra}")
        return np.stack([np.asarray(values[f], dtype=dtype) for f in self.fields], axis=-1)


VEHICLE_TYPES: tuple[str, ...] = ("car", "heavy", "two_wheeler", "other")
"""The vehicle type one-hot's categories."""

_TYPE_OF_VCLASS: dict[str, str] = {
    **dict.fromkeys(
        (
            "passenger",
            "private",
            "taxi",
            "hov",
            "evehicle",
            "emergency",
            "authority",
            "army",
            "vip",
            "ignoring",
            "custom1",
            "custom2",
            "delivery",
        ),
        "car",
    ),
    **dict.fromkeys(
        ("truck", "trailer", "bus", "coach", "tram", "rail_urban", "subway", "rail"), "heavy"
    ),
    **dict.fromkeys(("rail_electric", "rail_fast", "container"), "heavy"),
    **dict.fromkeys(("motorcycle", "moped", "bicycle", "scooter"), "two_wheeler"),
    **dict.fromkeys(
        ("pedestrian", "wheelchair", "cable_car", "ship", "aircraft", "drone"), "other"
    ),
}
TYPE_OF_VCLASS: Mapping[str, str] = MappingProxyType(_TYPE_OF_VCLASS)
"""Vehicle type category of every SUMO vehicle class (the classes of `risk.VCLASS_MASSES`)."""

ROLES: tuple[str, ...] = ("target", "hazard", "background")
"""The `role` values of `tracks.parquet`: simulator labels, never model inputs (no car knows
which vehicle is about to become a hazard, `shared/spec/metrics.md`)."""

AGENT_LAYOUT = FieldLayout(
    "agent features",
    (
        "x",  # position (m), agent frame
        "y",
        "heading_sin",  # heading relative to the target's heading at t0
        "heading_cos",
        "vx",  # velocity (m/s), agent frame
        "vy",
        "ax",  # longitudinal acceleration along the heading (m/s^2), agent frame
        "ay",
        "yaw_rate",  # rad/s, positive counter-clockwise
        "length",  # m
        "width",
        *(f"type_{t}" for t in VEHICLE_TYPES),
        "time",  # s relative to the prediction time t0
    ),
    {
        "x": 20.0,
        "y": 20.0,
        "heading_sin": 1.0,
        "heading_cos": 1.0,
        "vx": 10.0,
        "vy": 10.0,
        "ax": 3.0,
        "ay": 3.0,
        "yaw_rate": 0.2,
        "length": 5.0,
        "width": 2.0,
        **{f"type_{t}": 1.0 for t in VEHICLE_TYPES},
        "time": 1.0,
    },
)
"""Per agent and history step. Rows of absent steps are all zero (see the valid mask). Only
what a car's sensors could measure: no simulator label (the `role`, the onset, the driver
profile; `shared/spec/metrics.md`). The target is agent 0."""


RISK_CHANNELS = FieldLayout("risk channels", ("p", "cost", "risk"))
"""The paper's three risk channels (`shared/spec/risk.md` section 3), normalised by 999:
for an agent (p_i, cost_i / 999, R_i / 999); for the target (max_i p_i, cost of the riskiest
agent / 999, R_0 / 999). The cost channel is not capped."""

RISK_LAYOUT = FieldLayout(
    "risk features",
    (*RISK_CHANNELS.fields, "time"),
    {"p": 1.0, "cost": 1.0, "risk": 1.0, "time": 1.0},
)
"""Per agent and history step: the risk channels and the step's time (s relative to the
prediction time t0, as the agents' `time`)."""

MAP_LAYOUT = FieldLayout(
    "map features",
    (
        "x",  # centreline point (m), agent frame
        "y",
        "dir_x",  # unit tangent of the lane at the point, agent frame
        "dir_y",
        "lane_width",  # m
        "internal",  # 1 on a junction-internal lane
    ),
    {"x": 20.0, "y": 20.0, "dir_x": 1.0, "dir_y": 1.0, "lane_width": 4.0, "internal": 1.0},
)
"""Per polyline point."""

MODEL_INPUTS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"agents": AGENT_LAYOUT.fields, "risk": RISK_LAYOUT.fields, "map": MAP_LAYOUT.fields}
)
"""The input feature layouts by sample array: what a checkpoint records it was trained on
(`predictor.checkpoint`), and refuses to load if they differ."""

FUTURE_LAYOUT = FieldLayout("future states", ("x", "y", "vx", "vy"))
"""Ground-truth future per agent and future step, agent frame (m, m/s)."""

OTHERS_LAYOUT = FieldLayout(
    "other vehicles' futures",
    ("x", "y", "heading", "speed", "yaw_rate", "length", "width", "mass"),
)
"""Ground-truth future of every other vehicle per future step, for the safety metrics:
position (m) and heading (rad, relative to the target's at t0) in the agent frame, speed
(m/s), yaw rate (rad/s), footprint (m) and mass (kg, `risk.mass_of_vclass`)."""


TRAJECTORY_LAYOUT = FieldLayout(
    "predicted trajectory",
    ("mu_x", "mu_y", "log_std_x", "log_std_y", "rho", "vx", "vy"),
)
"""Per future step of a predicted trajectory: the Gaussian of the position (mean in m,
log-std of m, correlation) and the velocity (m/s), agent frame."""

TRAJECTORY_OUTPUT_SCALE: Mapping[str, float] = MappingProxyType(
    {
        "mu_x": 10.0,
        "mu_y": 10.0,
        "log_std_x": 1.0,
        "log_std_y": 1.0,
        "rho": 1.0,
        "vx": 5.0,
        "vy": 5.0,
    }
)
"""What one unit of a trajectory head's raw output is worth, per field (m, log m, 1, m/s).
Positions spread over tens of metres: in these units a head's outputs stay near 1, and
Adam's bounded steps move them at a useful pace."""

TRAJECTORY_PRIOR_LOG_STD = math.log(5.0)
"""The log-std (of m) a trajectory head starts from (raw output 0): 5 m, the order of the
anchors' errors, so that the first steps' NLL and its gradients are not dominated by
far-off means under a 1 m standard deviation."""
