"""The predictor's risk input channels (spec section 3) from a target's pairwise risk.

Per agent (p_i, cost_i / 999, R_i / 999) and per target frame (max_i p_i, the riskiest agent's
cost / 999, R_0 / 999), from `risk.pairwise_risk`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from risk._checks import FloatArray
from risk.pairwise import PairwiseRisk, pairwise_risk
from risk.params import DEFAULT_RISK_PARAMS, RiskParams
from risk.states import VehicleStates


@dataclass(frozen=True)
class RiskFeatures:
    """The predictor's risk input channels (spec section 3), each normalised by 999.

    Attributes:
        agents: per agent and frame (p_i, cost_i / 999, R_i / 999), `(..., N, T, 3)`. The cost
            channel is not capped: a heavy, fast obstacle scores above 1.
        target: per frame (max_i p_i, cost_j / 999, R_0 / 999), `(..., T, 3)`, where j is the
            agent with the largest R_i; among agents tied at the largest R_i, the largest cost;
            0 where no agent has R_i > 0 (no agent poses a risk) or there are no agents.
    """

    agents: FloatArray
    target: FloatArray


def features_from_risk(
    risk: PairwiseRisk, params: RiskParams = DEFAULT_RISK_PARAMS
) -> RiskFeatures:
    """The predictor's risk channels (see `RiskFeatures`) from an evaluated `PairwiseRisk`."""
    cap = params.risk_cap
    agents = np.stack([risk.p, risk.cost / cap, risk.R / cap], axis=-1)
    frames = risk.R_0.shape
    if risk.R.shape[-2] == 0:
        top_p = np.zeros(frames)
        top_cost = np.zeros(frames)
    else:
        top_p = risk.p.max(axis=-2)
        r_i = risk.R
        top_r = r_i.max(axis=-2, keepdims=True)
        tied = (r_i == top_r) & (top_r > 0.0)
        top_cost = np.where(tied, risk.cost, 0.0).max(axis=-2)
    target = np.stack([top_p, top_cost / cap, risk.R_0 / cap], axis=-1)
    return RiskFeatures(agents=agents, target=target)


def risk_features(
    target: VehicleStates,
    obstacles: VehicleStates,
    params: RiskParams = DEFAULT_RISK_PARAMS,
    valid: ArrayLike | None = None,
) -> RiskFeatures:
    """The predictor's risk input channels (spec section 3) of a target and its agents.

    Args:
        target: the target vehicle, `(..., T)`.
        obstacles: the other agents, `(..., N, T)`.
        params: the constants.
        valid: optional mask `(..., N, T)` of present agents (see `pairwise_risk`).

    Returns:
        `RiskFeatures`: agents `(..., N, T, 3)`, target `(..., T, 3)`.
    """
    return features_from_risk(pairwise_risk(target, obstacles, params, valid), params)
