from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from predictor.features import TRAJECTORY_LAYOUT
from predictor.losses import assign_queries, gaussian_nll, max_future_risk
from predictor.model import RiskAwarePredictor
from predictor.samples import Samples
from tests.predictor.conftest import intentions, small


def steps(mu: list[tuple[float, float]], log_std: float = 0.0, rho: float = 0.0) -> torch.Tensor:
    out = torch.zeros(len(mu), len(TRAJECTORY_LAYOUT))
    for i, (x, y) in enumerate(mu):
        out[i, TRAJECTORY_LAYOUT.indices("mu_x", "mu_y")] = torch.tensor([float(x), float(y)])
    out[:, TRAJECTORY_LAYOUT.indices("log_std_x", "log_std_y")] = log_std
    out[:, TRAJECTORY_LAYOUT.index("rho")] = rho
    return out


def test_gaussian_nll_known_values() -> None:
    gt = torch.tensor([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]])
    valid = torch.tensor([True, True, True])
    # Unit std, no correlation: 0.5 * (dx^2 + dy^2) per step, summed.
    assert gaussian_nll(steps([(0, 0)] * 3), gt, valid).item() == pytest.approx(0.5 * (1 + 4))
    assert gaussian_nll(steps([(0, 0)] * 3), gt, ~valid).item() == 0.0
    # Clamped: log-std -10 counts as -1.609, correlation 0.9 as 0.5.
    pred = steps([(0, 0), (1, 0), (0, 2)], log_std=-10.0, rho=0.9)
    expected = 3 * (2 * -1.609 + 0.5 * math.log(1 - 0.25))
    assert gaussian_nll(pred, gt, valid).item() == pytest.approx(expected, rel=1e-5)


def test_assignment_picks_the_nearest_endpoint_and_risk_level() -> None:
    points = torch.tensor([[0.0, 0.0], [50.0, 0.0], [50.0, 5.0]])
    levels = torch.tensor([300.0, 600.0, 999.0])
    ends = torch.tensor([[48.0, 4.0], [2.0, 0.0], [60.0, -1.0]])
    risks = torch.tensor([990.0, 0.0, 460.0])
    q = assign_queries(ends, points, risks, levels)
    assert q.tolist() == [2 * 3 + 2, 0 * 3 + 0, 1 * 3 + 1]
    assert assign_queries(ends, points, None, None).tolist() == [2, 0, 1]


def test_max_future_risk_is_on_the_raw_scale(samples: Samples) -> None:
    batch = samples.batch(np.arange(len(samples)))
    r = max_future_risk(batch)
    assert r.shape == (len(samples),)
    assert ((r >= 0) & (r <= 999.0 + 1e-3)).all()
    assert torch.isclose(r[torch.from_numpy(samples.group > 0)], torch.tensor(999.0)).all()


def test_overfitting_a_handful_of_samples(samples: Samples) -> None:
    torch.manual_seed(0)
    model = RiskAwarePredictor(small(), intentions(samples))
    batch = samples.batch(np.arange(4))
    optimizer = torch.optim.AdamW(model.parameters(), lr=5e-3, weight_decay=0.01)
    gt = batch.target_future[:, None]

    def min_ade() -> float:
        modes = model.predict(batch).trajectories
        return float((modes - gt).norm(dim=-1).mean(dim=-1).min(dim=1).values.mean())

    ade_before = min_ade()
    curve = []
    for _ in range(30):
        terms = model.loss(batch)
        optimizer.zero_grad()
        terms.total.backward()  # type: ignore[no-untyped-call]
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1000.0)
        optimizer.step()
        curve.append(terms.as_floats())
    first, last = curve[0], curve[-1]
    assert last["total"] < 0.35 * first["total"]
    for term in ("reg", "cls", "risk", "dense"):
        assert last[term] < first[term], term
    assert min_ade() < 0.5 * ade_before
