from __future__ import annotations

import numpy as np
import pytest

from predictor.config import TaskConfig
from predictor.contract.window import COLLISION_GROUPS
from predictor.features import FUTURE_LAYOUT
from predictor.inference import SamplePredictions, evaluate_classical
from predictor.metrics import (
    brier_min_fde,
    classical_metrics,
    displacement,
    metrics_by_group,
    min_ade,
    min_fde,
    miss,
    mode_spread,
    scored_steps,
    top_k,
)
from predictor.samples import Samples

GT = np.array([[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]])  # (1, 3, 2)


def modes(*offsets: tuple[float, float]) -> np.ndarray:
    """(1, K, 3, 2): the ground truth shifted by a constant offset per mode."""
    return np.stack([GT[0] + np.array(o) for o in offsets])[None]


def test_mode_spread_counts_endpoints_that_differ() -> None:
    # Ends at x = 3 + offset: 0 and 0.5 are one (within 1 m), 0.5 and 1.2 would be one too
    # but 0.5 was dropped, so 1.2 (1.2 m from the kept 0) stays; 5 differs.
    spread = mode_spread(modes((0.0, 0.0), (0.5, 0.0), (1.2, 0.0), (5.0, 0.0)))
    assert spread["distinct_endpoints"] == 3.0
    assert spread["nearest_pair_median"] == pytest.approx(0.5)
    two = np.concatenate([modes((0, 0), (0, 3), (0, 6)), modes((0, 0), (0, 0.1), (0, 0.2))])
    assert mode_spread(two) == {"distinct_endpoints": 2.0, "nearest_pair_median": 1.55}
    assert mode_spread(modes((0.0, 0.0)))["distinct_endpoints"] == 1.0


def test_min_ade_and_fde() -> None:
    pred = modes((0.0, 3.0), (0.0, 1.0))
    assert min_ade(pred, GT).tolist() == [1.0]
    assert min_fde(pred, GT).tolist() == [1.0]
    drift = np.array([[[[1.0, 0.0], [2.0, 0.0], [3.0, 4.0]]]])
    assert min_ade(drift, GT)[0] == pytest.approx(4.0 / 3.0)
    assert min_fde(drift, GT)[0] == pytest.approx(4.0)


def test_valid_mask_uses_the_last_valid_step() -> None:
    drift = np.array([[[[1.0, 0.0], [2.0, 0.0], [3.0, 4.0]]]])
    valid = np.array([[True, True, False]])
    ade, fde = displacement(drift, GT, valid)
    assert ade[0, 0] == 0.0 and fde[0, 0] == 0.0


def test_miss_rate_threshold_is_strict() -> None:
    assert miss(np.array([1.0, 2.0, 2.01])).tolist() == [False, False, True]
    assert miss(np.array([2.5]), threshold=3.0).tolist() == [False]


def test_brier_uses_the_probability_of_the_best_mode() -> None:
    pred = modes((0.0, 3.0), (0.0, 1.0))
    probs = np.array([[0.75, 0.25]])
    assert brier_min_fde(pred, probs, GT)[0] == pytest.approx(1.0 + 0.75**2)


def test_top_k_renormalises_over_the_kept_modes() -> None:
    pred = modes(*[(0.0, float(i)) for i in range(8)])
    probs = np.array([[0.05, 0.3, 0.05, 0.2, 0.1, 0.1, 0.1, 0.1]])
    top, p = top_k(pred, probs, 6)
    assert top.shape == (1, 6, 3, 2)
    np.testing.assert_allclose(p.sum(), 1.0)
    np.testing.assert_allclose(p[0], np.array([0.3, 0.2, 0.1, 0.1, 0.1, 0.1]) / 0.9)
    assert top[0, 0, 0, 1] == 1.0 and top[0, 1, 0, 1] == 3.0
    one, p1 = top_k(pred, probs, 1)
    assert one[0, 0, 0, 1] == 1.0 and p1.tolist() == [[1.0]]


def test_classical_metrics_k1_and_k6() -> None:
    # Mode 0 (most probable) is 4 m off; mode 1 is exact.
    pred = modes((0.0, 4.0), (0.0, 0.0))
    probs = np.array([[0.6, 0.4]])
    k6 = classical_metrics(pred, probs, GT, k=6)
    assert k6 == {
        "minADE": 0.0,
        "minFDE": 0.0,
        "MR": 0.0,
        "brier_minFDE": pytest.approx(0.36),
        "count": 1.0,
    }
    k1 = classical_metrics(pred, probs, GT, k=1)
    assert (k1["minADE"], k1["minFDE"], k1["MR"], k1["brier_minFDE"]) == (4.0, 4.0, 1.0, 4.0)


def test_metrics_by_group() -> None:
    pred = np.concatenate([modes((0.0, 1.0)), modes((0.0, 3.0))])
    gt = np.concatenate([GT, GT])
    out = metrics_by_group(pred, np.ones((2, 1)), gt, np.array([0, 3]))
    assert out["non_collision"]["minFDE"] == 1.0 and out["collision_5s"]["minFDE"] == 3.0
    assert out["all"]["minFDE"] == 2.0 and out["all"]["MR"] == 0.5
    assert out["collision_1s"]["count"] == 0.0 and np.isnan(out["collision_1s"]["minADE"])


def test_bad_inputs_say_why() -> None:
    with pytest.raises(ValueError, match=r"ground truth must be \(N, T, 2\)"):
        min_ade(modes((0.0, 0.0)), GT[:, :2])
    with pytest.raises(ValueError, match="probabilities must be finite and >= 0"):
        top_k(modes((0.0, 0.0)), np.array([[-1.0]]), 6)
    with pytest.raises(ValueError, match="at least one valid"):
        min_ade(modes((0.0, 0.0)), GT, np.zeros((1, 3), dtype=bool))
    with pytest.raises(ValueError, match=r"\(N, K, T, 2\)"):
        min_fde(GT, GT)


def test_collision_samples_are_scored_up_to_their_contact() -> None:
    times = (1 + 2 * np.arange(50)) / 20.0  # the 10 Hz grid of a 20 Hz window: 0.05 .. 4.95
    valid = np.ones((4, 50), dtype=bool)
    valid[3, 40:] = False  # the target left the network
    group = np.array([0, 1, 2, 0])
    tc = np.array([np.nan, 1.0, 1.05, np.nan])
    scored = scored_steps(valid, group, tc, times)
    # Contact at 1.0 s lies between steps (0.95, 1.05): scored up to 0.95; at 1.05 through it.
    assert scored.sum(axis=1).tolist() == [50, 10, 11, 40]
    assert times[scored[2]][-1] == pytest.approx(1.05)
    np.testing.assert_array_equal(scored_steps(valid, group, tc, times, "full"), valid)
    with pytest.raises(ValueError, match="unknown horizon 'crash'"):
        scored_steps(valid, group, tc, times, "crash")
    # A mode exact up to the contact and 10 m off after it: no error up to the contact.
    gt = np.stack([times * 10.0, np.zeros(50)], axis=-1)[None].repeat(4, axis=0)
    pred = gt.copy()
    pred[:, times > 1.0, 1] = 10.0
    full = classical_metrics(pred[:, None], np.ones((4, 1)), gt, valid, k=1)
    assert full["minFDE"] == 10.0
    by_group = metrics_by_group(pred[:, None], np.ones((4, 1)), gt, group, scored, k=1)
    assert by_group["collision_1s"]["minADE"] == 0.0 and by_group["collision_1s"]["minFDE"] == 0.0
    assert by_group["collision_2s"]["minFDE"] == 10.0  # its contact step is scored, 10 m off


def test_evaluation_scores_the_recorded_collisions_up_to_their_contact(samples: Samples) -> None:
    """The true future up to each contact, then 10 m aside: only the full-5 s table sees it."""
    task = TaskConfig()
    gt = samples.future[:, 0][..., FUTURE_LAYOUT.indices("x", "y")].astype(np.float64)
    after = task.future_times[None, :] > np.nan_to_num(samples.collision_time, nan=np.inf)[:, None]
    pred = gt + 10.0 * after[..., None] * np.array([0.0, 1.0])
    collided = samples.group > 0
    assert collided.any() and after[collided].any()
    predictions = SamplePredictions(
        samples.event_id, pred[:, None], np.ones((len(samples), 1)), None, None, None,
        samples.origin,
    )  # fmt: skip
    contact = evaluate_classical(predictions, samples, task)["k=1"]
    full = evaluate_classical(predictions, samples, task, "full")["k=1"]
    for group in {COLLISION_GROUPS[g] for g in samples.group[collided]}:
        assert contact[group]["minADE"] == pytest.approx(0.0, abs=1e-4), group
        assert contact[group]["minFDE"] == pytest.approx(0.0, abs=1e-4), group
        assert full[group]["minFDE"] == pytest.approx(10.0, abs=1e-4), group
    assert contact["non_collision"] == full["non_collision"]
