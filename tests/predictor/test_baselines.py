from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.baselines import PhysicsPredictor, RecurrentPredictor
from predictor.config import TaskConfig, model_config
from predictor.metrics import min_ade
from predictor.samples import Samples
from tests.predictor.conftest import HEADING, START, Vehicle, synthetic_scene

TASK = TaskConfig()


def straight_scene(speed: float, accel: float) -> Samples:
    """A target driving straight with constant acceleration, a car 30 m ahead."""
    return synthetic_scene(
        [Vehicle("a", "target", 0.0, speed, accel), Vehicle("b", "background", 30.0, speed)]
    )


def target_future(samples: Samples) -> np.ndarray:
    return samples.future[:, 0, :, :2].astype(np.float64)


def test_cv_is_exact_at_constant_velocity() -> None:
    scene = straight_scene(speed=20.0, accel=0.0)
    batch = scene.batch([0])
    for kind in ("cv", "ca"):
        pred = PhysicsPredictor(kind, TASK).predict(batch)
        assert pred.trajectories.shape == (1, 1, 50, 2)
        assert pred.probabilities.tolist() == [[1.0]]
        ade = min_ade(pred.trajectories.numpy(), target_future(scene))
        assert ade[0] < 1e-3, kind
    np.testing.assert_allclose(target_future(scene)[0, -1], [20.0 * 4.95, 0.0], atol=1e-3)


def test_ca_is_exact_at_constant_acceleration_and_cv_is_not() -> None:
    scene = straight_scene(speed=10.0, accel=1.5)
    batch = scene.batch([0])
    gt = target_future(scene)
    ca = PhysicsPredictor("ca", TASK).predict(batch).trajectories.numpy()
    cv = PhysicsPredictor("cv", TASK).predict(batch).trajectories.numpy()
    assert min_ade(ca, gt)[0] < 1e-3
    assert min_ade(cv, gt)[0] > 1.0
    # The world frame: back along the heading from the start point.
    world = PhysicsPredictor("ca", TASK).predict(batch).world_trajectories(scene.origin)
    s = 10.0 * 4.95 + 0.75 * 4.95**2
    np.testing.assert_allclose(
        world[0, 0, -1], START + s * np.array([np.cos(HEADING), np.sin(HEADING)]), atol=1e-3
    )


def test_unknown_physics_model() -> None:
    with pytest.raises(ValueError, match="unknown physics model"):
        PhysicsPredictor("cvv", TASK)


@pytest.mark.parametrize("kind", ["lstm", "gru"])
def test_recurrent_baselines(samples: Samples, kind: str) -> None:
    torch.manual_seed(0)
    model = RecurrentPredictor(kind, model_config(kind, rnn_hidden=32))
    batch = samples.batch(np.arange(4))
    pred = model.predict(batch)
    assert pred.trajectories.shape == (4, 6, 50, 2)
    torch.testing.assert_close(pred.probabilities.sum(dim=1), torch.ones(4))
    assert pred.risk is None
    optimizer = torch.optim.AdamW(model.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        terms = model.loss(batch)
        optimizer.zero_grad()
        terms.total.backward()  # type: ignore[no-untyped-call]
        optimizer.step()
        losses.append(terms.total.item())
    assert losses[-1] < 0.8 * losses[0]
