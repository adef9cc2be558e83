"""Driver-centred risk quantification (the paper's Section IV, `shared/spec/risk.md`).

Pure numpy; knows nothing of SUMO. Frames: world = metres, heading in radians (0 = +x,
counter-clockwise); target frame = origin at the target's centre, x forward, y left.
"""

from risk.channels import RiskFeatures, features_from_risk, risk_features
from risk.cost import collision_cost
from risk.field import drf
from risk.geometry import FirstContact, boxes_overlap, first_contact, footprint_outline
from risk.pairwise import PairwiseRisk, pairwise_risk
from risk.params import DEFAULT_RISK_PARAMS, VCLASS_MASSES, RiskParams, mass_of_vclass
from risk.states import VehicleStates

__all__ = [
    "DEFAULT_RISK_PARAMS",
    "VCLASS_MASSES",
    "FirstContact",
    "PairwiseRisk",
    "RiskFeatures",
    "RiskParams",
    "VehicleStates",
    "boxes_overlap",
    "collision_cost",
    "drf",
    "features_from_risk",
    "first_contact",
    "footprint_outline",
    "mass_of_vclass",
    "pairwise_risk",
    "risk_features",
]
