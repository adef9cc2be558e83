"""The constants (one dataclass, the spec's defaults) and the masses by vehicle class."""

from __future__ import annotations

import dataclasses

import pytest

import risk
from risk import DEFAULT_RISK_PARAMS, RiskParams, mass_of_vclass


def test_defaults_are_the_spec() -> None:
    p = RiskParams()
    assert (p.A, p.B, p.C, p.D, p.E, p.s_min) == (1.0, 0.04, 0.5, 3.5, 1.0, 2.5)
    assert (p.E_b, p.w_b, p.w_a, p.w_r, p.risk_cap) == (1.0, 99.0, 1.0, 2.0, 999.0)
    assert (p.straight_curvature, p.v_floor_curvature, p.v_floor_s_max) == (1e-6, 0.1, 5.0)
    assert p == DEFAULT_RISK_PARAMS
    assert hash(p) == hash(RiskParams())


def test_params_are_frozen_and_overridable() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        DEFAULT_RISK_PARAMS.A = 0.5  # type: ignore[misc]
    p = dataclasses.replace(DEFAULT_RISK_PARAMS, w_r=3.0)
    assert p.w_r == 3.0 and p.w_b == 99.0
    assert p != DEFAULT_RISK_PARAMS


def test_masses_cannot_be_changed_behind_the_params_back() -> None:
    table = {"passenger": 1500.0}
    p = RiskParams(masses=table)
    table["passenger"] = 1.0
    assert mass_of_vclass("passenger", p) == 1500.0
    with pytest.raises(TypeError):
        p.masses["passenger"] = 2.0  # type: ignore[index]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("A", 0.0, "A must lie in"),
        ("A", 1.5, "A must lie in"),
        ("B", -0.1, "B must be >= 0"),
        ("D", 0.0, "D must be > 0"),
        ("w_r", -1.0, "w_r must be >= 0"),
        ("risk_cap", 0.0, "risk_cap must be > 0"),
        ("s_min", 20.0, "must exceed s_min"),
        ("C", float("nan"), "C must be a finite number"),
        ("v_floor_curvature", 0.0, "v_floor_curvature must be > 0"),
    ],
)
def test_invalid_params_raise(field: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RiskParams(**{field: value})


def test_invalid_mass_raises() -> None:
    with pytest.raises(ValueError, match="masses"):
        RiskParams(masses={"passenger": 0.0})


@pytest.mark.parametrize(
    ("vclass", "mass"),
    [
        # Fixed by the spec.
        ("passenger", 1500.0),
        ("truck", 10000.0),
        ("bus", 12000.0),
        ("motorcycle", 250.0),
        # The car class under its other SUMO names.
        ("private", 1500.0),
        ("taxi", 1500.0),
        ("evehicle", 1500.0),
        ("emergency", 1500.0),
        ("authority", 1500.0),
        ("army", 1500.0),
        ("vip", 1500.0),
        ("hov", 1500.0),
        # The rest of the road classes.
        ("delivery", 3500.0),
        ("trailer", 10000.0),
        ("coach", 12000.0),
        ("moped", 250.0),
        ("bicycle", 90.0),
        ("pedestrian", 75.0),
    ],
)
def test_mass_by_vehicle_class(vclass: str, mass: float) -> None:
    assert mass_of_vclass(vclass) == mass


def test_every_sumo_vehicle_class_has_a_mass() -> None:
    # sumolib's list of current class names, less its deprecated aliases (SUMO reports the
    # current names), plus SUMO's wildcard "ignoring".
    lane = pytest.importorskip("sumolib.net.lane")
    sumo = (lane.SUMO_VEHICLE_CLASSES - lane.SUMO_VEHICLE_CLASSES_DEPRECATED) | {"ignoring"}
    assert "rail_fast" in risk.VCLASS_MASSES  # a current class sumolib also lists as deprecated
    assert sumo <= set(risk.VCLASS_MASSES)
    assert set(risk.VCLASS_MASSES) - sumo <= {"rail_fast"}
    assert all(mass_of_vclass(c) > 0 for c in risk.VCLASS_MASSES)


@pytest.mark.parametrize("typo", ["Passenger", "car", "passanger", "", "truck ", "DEFAULT_VEHTYPE"])
def test_unknown_or_misspelled_class_raises(typo: str) -> None:
    with pytest.raises(ValueError, match="unknown SUMO vehicle class"):
        mass_of_vclass(typo)
