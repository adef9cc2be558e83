"""Every constant of the risk quantification, in one place (`shared/spec/risk.md`).

The defaults are the spec's. Override a constant by building a new `RiskParams`, e.g.
`RiskParams(D=3.0)`, or `dataclasses.replace(DEFAULT_RISK_PARAMS, w_r=3.0)`; every function
of `risk` takes one as its `params` argument.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

CAR_MASS = 1500.0
"""Mass (kg) of the car class; also used for SUMO classes that name no real vehicle."""

VCLASS_MASSES: Mapping[str, float] = MappingProxyType(
    {
        # The car class: every SUMO class that is a passenger car by another name.
        "passenger": CAR_MASS,
        "private": CAR_MASS,
        "taxi": CAR_MASS,
        "hov": CAR_MASS,
        "evehicle": CAR_MASS,
        "emergency": CAR_MASS,
        "authority": CAR_MASS,
        "army": CAR_MASS,
        "vip": CAR_MASS,
        # Classes that name no physical vehicle: SUMO's wildcard and user-defined classes.
        "ignoring": CAR_MASS,
        "custom1": CAR_MASS,
        "custom2": CAR_MASS,
        "delivery": 3500.0,
        "truck": 10000.0,
        "trailer": 10000.0,
        "bus": 12000.0,
        "coach": 12000.0,
        "motorcycle": 250.0,
        "moped": 250.0,
        "bicycle": 90.0,
        "scooter": 90.0,
        "pedestrian": 75.0,
        "wheelchair": 100.0,
        "tram": 40000.0,
        "rail_urban": 60000.0,
        "subway": 60000.0,
        "rail": 100000.0,
        "rail_electric": 100000.0,
        "rail_fast": 100000.0,
        "cable_car": 5000.0,
        "ship": 100000.0,
        "container": 30000.0,
        "aircraft": 50000.0,
        "drone": 5.0,
    }
)
"""Mass (kg) by SUMO vehicle class (SUMO 1.28's complete `vClass` list).

The spec fixes car 1500, truck 10000, bus 12000 and motorcycle 250 kg; the others are typical
laden masses of such vehicles (rider or pedestrian included). Every SUMO class is listed, so an
unlisted string is a typo or not a SUMO class, and `mass_of_vclass` rejects it.
"""


@dataclass(frozen=True)
class RiskParams:
    """The constants of the DRF, the collision cost and the comprehensive risk.

    Attributes:
        A: peak height of the DRF (probability, dimensionless), in (0, 1].
        B: widening slope of the DRF's lateral Gaussian (m of sigma per m of s).
        C: base width of the lateral Gaussian (m).
        D: look-ahead time (s): s_max = D * max(v, v_floor_s_max)^E.
        E: exponent of the look-ahead distance's growth with speed (dimensionless).
        s_min: smallest longitudinal position the profile distinguishes (m).
        E_b: constant basic cost of any collision.
        w_b: weight of the basic cost E_b.
        w_a: weight of the obstacle's kinetic energy E_a (per kJ).
        w_r: weight of the closing-motion energy E_r (per kJ).
        risk_cap: cap of R_i and R_0, and the normaliser of the risk channels (999).
        straight_curvature: |k| below this (1/m) counts as driving straight.
        v_floor_curvature: speed floor (m/s) in the curvature k = w / max(v, floor).
        v_floor_s_max: speed floor (m/s) in the look-ahead distance s_max.
        masses: mass (kg) by SUMO vehicle class.
    """

    A: float = 1.0
    B: float = 0.04
    C: float = 0.5
    D: float = 3.5
    E: float = 1.0
    s_min: float = 2.5
    E_b: float = 1.0
    w_b: float = 99.0
    w_a: float = 1.0
    w_r: float = 2.0
    risk_cap: float = 999.0
    straight_curvature: float = 1e-6
    v_floor_curvature: float = 0.1
    v_floor_s_max: float = 5.0
    masses: Mapping[str, float] = field(
        default_factory=lambda: VCLASS_MASSES, hash=False, repr=False
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "masses" and not (isinstance(value, float | int) and math.isfinite(value)):
                raise ValueError(f"RiskParams.{f.name} must be a finite number, got {value!r}")
        if not 0.0 < self.A <= 1.0:
            raise ValueError(f"RiskParams.A must lie in (0, 1] (a probability), got {self.A}")
        for name in ("B", "C", "E", "s_min", "E_b", "w_b", "w_a", "w_r"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"RiskParams.{name} must be >= 0, got {getattr(self, name)}")
        for name in (
            "D",
            "risk_cap",
            "straight_curvature",
            "v_floor_curvature",
            "v_floor_s_max",
        ):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"RiskParams.{name} must be > 0, got {getattr(self, name)}")
        if self.B * self.s_min + self.C <= 0.0:
            raise ValueError("RiskParams: the lateral width B * s_min + C must be > 0")
        shortest_reach = self.D * self.v_floor_s_max**self.E
        if shortest_reach <= self.s_min:
            raise ValueError(
                f"RiskParams: the shortest look-ahead D * v_floor_s_max^E = {shortest_reach} m "
                f"must exceed s_min = {self.s_min} m"
            )
        for vclass, mass in self.masses.items():
            if not (math.isfinite(mass) and mass > 0.0):
                raise ValueError(f"RiskParams.masses[{vclass!r}] must be > 0 kg, got {mass}")
        # A frozen, read-only copy: a caller's dict must not change the params behind its back.
        object.__setattr__(self, "masses", MappingProxyType(dict(self.masses)))


DEFAULT_RISK_PARAMS = RiskParams()
"""The spec's constants."""


def mass_of_vclass(vclass: str, params: RiskParams = DEFAULT_RISK_PARAMS) -> float:
    """Mass (kg) of a vehicle of the SUMO vehicle class `vclass`.

    Args:
        vclass: a SUMO `vClass` name exactly as SUMO spells it (lower case), e.g. `passenger`.
        params: the constants; `params.masses` is the table looked up.

    Returns:
        The mass in kg.

    Raises:
        ValueError: `vclass` is not a SUMO vehicle class (e.g. misspelled or capitalised).
    """
    try:
        return float(params.masses[vclass])
    except KeyError:
        raise ValueError(
            f"unknown SUMO vehicle class {vclass!r}; known: {', '.join(sorted(params.masses))}"
        ) from None
