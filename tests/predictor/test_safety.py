from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.config import TaskConfig
from predictor.inference import evaluate_safety, predict_samples
from predictor.model import RiskAwarePredictor
from predictor.safety import (
    FRICTION_ACCEL,
    drivability,
    ground_truth_risk,
    lateral_acceleration,
    mode_outcomes,
    path_states,
    roc_auc,
    safety_metrics,
    tailored_metrics,
)
from predictor.samples import Samples
from tests.predictor.conftest import Vehicle, intentions, small, synthetic_scene

TASK = TaskConfig()
T = TASK.future_times


def test_path_states() -> None:
    straight = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)
    heading, speed, yaw = path_states(straight, T)
    np.testing.assert_allclose(heading, 0.0, atol=1e-12)
    np.testing.assert_allclose(speed, 20.0)
    np.testing.assert_allclose(yaw, 0.0, atol=1e-9)
    still = np.zeros((len(T), 2))
    heading, speed, _ = path_states(still, T)
    assert (heading == 0.0).all() and (speed == 0.0).all()
    left = np.stack([np.zeros_like(T), 10.0 * T], axis=-1)  # straight up the y axis
    heading, _, yaw = path_states(left, T)
    np.testing.assert_allclose(heading, np.pi / 2)
    # A quarter turn in 0.05 s at 10 m/s: the yaw rate is held to 8 m/s^2 / 10 m/s.
    assert yaw[0] == pytest.approx(0.8) and (yaw[1:] == 0.0).all()
    # A circle of radius 50 m at 10 m/s: 0.2 rad/s, the tangent's heading 0.2 t.
    arc = 50.0 * np.stack([np.sin(0.2 * T), 1.0 - np.cos(0.2 * T)], axis=-1)
    heading, speed, yaw = path_states(arc, T)
    # (The first chord runs from t = 0 to 0.15 s: its direction is that of t = 0.075 s.)
    np.testing.assert_allclose(heading[1:-1], 0.2 * T[1:-1], atol=1e-3)
    assert heading[0] == pytest.approx(0.2 * 0.075, abs=1e-3)
    np.testing.assert_allclose(speed[:-1], 10.0, rtol=1e-3)
    np.testing.assert_allclose(yaw[2:-1], 0.2, atol=1e-3)
    # A zigzag of +-5 cm on a straight line: the heading stays within 0.05 rad of it.
    zigzag = straight + np.stack([np.zeros_like(T), 0.05 * (-1.0) ** np.arange(len(T))], -1)
    heading, speed, yaw = path_states(zigzag, T)
    assert np.abs(heading).max() < 0.05 and np.abs(yaw).max() <= 8.0 / 19.0
    np.testing.assert_allclose(speed[1:-1], 20.0, rtol=1e-3)


def test_drivability() -> None:
    straight = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)
    # A circle of radius 50 m at 10 m/s needs 2 m/s^2; at 25 m/s, 12.5: beyond friction.
    slow = 50.0 * np.stack([np.sin(0.2 * T), 1.0 - np.cos(0.2 * T)], axis=-1)
    fast = 50.0 * np.stack([np.sin(0.5 * T), 1.0 - np.cos(0.5 * T)], axis=-1)
    np.testing.assert_allclose(lateral_acceleration(slow, T)[2:-1], 2.0, rtol=1e-2)
    np.testing.assert_allclose(lateral_acceleration(fast, T)[2:-1], 12.5, rtol=1e-2)
    # A zigzag of +-1 m at 20 m/s: unbounded here, where the tailored metrics bound it.
    zigzag = straight + np.stack([np.zeros_like(T), (-1.0) ** np.arange(len(T))], -1)
    assert np.median(lateral_acceleration(zigzag, T)) > 100.0
    modes = np.stack([np.stack([straight, slow]), np.stack([fast, zigzag])])  # (2, 2, Tf, 2)
    d = drivability(modes, T)
    assert d["steps"] == 4 * len(T)
    # straight and slow within (one step of slow's start is a jump from heading 0); fast and
    # zigzag beyond at almost every step.
    assert 0.45 < d["within_friction"] < 0.55
    assert d["lat_accel_p95"] > FRICTION_ACCEL
    # `valid` counts only the steps given: the first sample's.
    valid = np.zeros((2, len(T)), np.bool_)
    valid[0] = True
    assert drivability(modes, T, valid)["within_friction"] > 0.95
    recorded = drivability(np.stack([straight, fast]), T, valid)
    assert recorded["within_friction"] == 1.0 and recorded["steps"] == len(T)
    assert drivability(modes, T, np.zeros((2, len(T)), np.bool_))["steps"] == 0


def test_roc_auc() -> None:
    assert roc_auc([0.1, 0.4, 0.35, 0.8], [False, False, True, True]) == 0.75
    assert roc_auc([0.5, 0.5], [False, True]) == 0.5
    assert np.isnan(roc_auc([0.1, 0.2], [True, True]))


def rear_end() -> Samples:
    """A stopped car 50 m ahead of a target at 20 m/s that does not brake: contact when the
    gap of 45.5 m is closed, at t = 2.275 s, 20 m/s relative speed."""
    return synthetic_scene(
        [Vehicle("a", "target", 0.0, 20.0), Vehicle("b", "background", 50.0, 0.0)],
        collision_time=2.275,
        collision_rel_speed=20.0,
    )


def modes_cv_and_still() -> np.ndarray:
    cv = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)
    return np.stack([cv, np.zeros_like(cv)])[None]  # (1, 2, Tf, 2)


def test_mode_outcomes_of_a_rear_end() -> None:
    out = mode_outcomes(modes_cv_and_still(), rear_end(), TASK)
    assert out.contact.tolist() == [[True, False]]
    # First future step with x >= 45.5 m: t = 2.35 s (steps at 0.05 + 0.1 k).
    assert out.contact_time[0, 0] == pytest.approx(2.35)
    assert out.contact_time[0, 1] == 5.0
    assert out.contact_speed[0, 0] == pytest.approx(20.0, abs=1e-6)
    assert out.contact_speed[0, 1] == 0.0
    assert out.risk[0, 0] == 1.0  # overlap: R_0 = 999
    # Standing 50 m behind a standing car: beyond the DRF's reach (3.5 s x 5 m/s).
    assert out.risk[0, 1] == 0.0


def test_safety_metrics_of_a_rear_end() -> None:
    scene = rear_end()
    probs = np.array([[0.7, 0.3]])
    m = safety_metrics(modes_cv_and_still(), probs, scene, TASK)
    assert (m["n_collision"], m["n_non_collision"]) == (1.0, 0.0)
    assert m["MR_coll_k1"] == 0.0 and m["MR_coll_k6"] == 0.0
    assert m["MSE_time_k1"] == pytest.approx(0.075**2)
    assert m["MSE_velo_k1"] == pytest.approx(0.0, abs=1e-9)
    assert m["P_coll_collision"] == pytest.approx(0.7)
    assert np.isnan(m["MSE_risk_k1"]) and np.isnan(m["AUC_P_coll"])
    # The most probable mode standing still: a collision missed at k = 1, not at k = 6.
    flipped = safety_metrics(modes_cv_and_still(), probs[:, ::-1], scene, TASK)
    assert flipped["MR_coll_k1"] == 1.0 and flipped["MR_coll_k6"] == 0.0
    assert flipped["MSE_time_k1"] == pytest.approx((5.0 - 2.275) ** 2)
    assert flipped["MSE_velo_k1"] == pytest.approx(400.0)
    assert flipped["MSE_velo_k6"] == pytest.approx(0.0, abs=1e-9)


def test_per_risk_query_and_head_error() -> None:
    scene = rear_end()
    mode_risk = np.zeros((1, 2, len(T), 3))
    mode_risk[0, 0, :, 2] = 0.4
    m = safety_metrics(
        modes_cv_and_still(),
        np.array([[0.7, 0.3]]),
        scene,
        TASK,
        risk_query=np.array([[1, 0]]),
        risk_levels=(300.0, 999.0),
        mode_risk=mode_risk,
    )
    assert m["crash_rate_q999"] == 1.0 and m["crash_rate_q300"] == 0.0
    assert m["mean_R0_q999"] == 999.0 and m["mean_R0_q300"] == 0.0
    # r_gt of this scene is 1 (its true future overlaps the car); the head said 0.4.
    assert m["APR_MAE_risk"] == pytest.approx(0.6, abs=1e-6)


def test_the_ground_truth_future_finds_the_recorded_collisions(samples: Samples) -> None:
    truth = samples.future[:, 0, :, :2][:, None]
    out = mode_outcomes(truth, samples, TASK)
    collided = samples.group > 0
    assert (out.contact[:, 0] == collided).all()
    np.testing.assert_allclose(
        out.contact_time[collided, 0], samples.collision_time[collided], atol=0.06
    )
    np.testing.assert_allclose(
        out.contact_speed[collided, 0], samples.collision_rel_speed[collided], atol=1.0
    )
    m = safety_metrics(truth, np.ones((len(samples), 1)), samples, TASK)
    assert m["MR_coll_k1"] == 0.0 and m["AUC_P_coll"] == 1.0
    assert m["MR_risk_k6"] == 0.0


def test_evaluate_safety_of_a_model(samples: Samples) -> None:
    torch.manual_seed(0)
    config = small()
    model = RiskAwarePredictor(config, intentions(samples))
    pred = predict_samples(model, samples, batch_size=4)
    m = evaluate_safety(pred, samples, config.task, config.risk_levels)
    for key in ("MSE_risk_k6", "MR_coll_k6", "AUC_P_coll", "crash_rate_q600", "APR_MSE_risk"):
        assert np.isfinite(m[key]), key
    assert m["n_collision"] + m["n_non_collision"] == len(samples)


def following() -> Samples:
    """A target at 20 m/s 30.2 m behind a car at 10 m/s; in truth the target brakes to the
    car's speed and never touches it. A mode at constant speed closes the 25.7 m gap at
    10 m/s: first contact at t = 2.57 s, the first step at or after it 2.65 s."""
    return synthetic_scene(
        [Vehicle("a", "target", 0.0, 20.0, -4.0), Vehicle("b", "background", 30.2, 10.0)]
    )


def test_a_mode_that_hits_a_moving_partner_and_one_that_passes_beside() -> None:
    scene = following()
    hit = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)
    beside = np.stack([20.0 * T, np.full_like(T, 2.0)], axis=-1)  # 2 m left: 0.2 m clear
    out = mode_outcomes(np.stack([hit, beside])[None], scene, TASK)
    assert out.contact.tolist() == [[True, False]]
    assert out.contact_time[0].tolist() == pytest.approx([2.65, 5.0])
    assert out.contact_speed[0].tolist() == pytest.approx([10.0, 0.0], abs=1e-6)
    assert out.risk[0, 0] == 1.0 and 0.0 < out.risk[0, 1] < 1.0
    np.testing.assert_array_equal(out.risk, out.risk_steps.max(axis=-1))


def test_risk_error_of_a_non_collision_sample() -> None:
    scene = following()
    r_gt = float(ground_truth_risk(scene)[0])
    assert 0.0 < r_gt < 1.0  # close behind a slower car, braking, no contact
    truth = scene.future[:, 0, :, :2][:, None].astype(np.float64)
    hit = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)[None, None]
    modes = np.concatenate([hit, truth], axis=1)  # the collision is the most probable mode
    m = safety_metrics(modes, np.array([[0.8, 0.2]]), scene, TASK)
    assert (m["n_collision"], m["n_non_collision"]) == (0.0, 1.0)
    assert m["MSE_risk_k1"] == pytest.approx((100.0 * (1.0 - r_gt)) ** 2)
    # The true path through the risk code again: the same risk up to the step-wise speed.
    assert m["MSE_risk_k6"] < 1.0 and m["MR_risk_k6"] == 0.0
    assert m["P_coll_non_collision"] == pytest.approx(0.8)
    assert np.isnan(m["MSE_velo_k1"]) and np.isnan(m["MR_coll_k6"])


def test_only_the_top_6_count_and_their_probabilities_are_renormalised() -> None:
    scene = rear_end()
    cv = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)
    still = np.zeros_like(cv)
    # 8 modes: the colliding one is 3rd most probable (0.2); the least probable two also
    # collide but fall outside the top 6 (kept mass 0.9).
    modes = np.stack([still, still, cv, still, still, still, cv, cv])[None]
    probs = np.array([[0.3, 0.15, 0.2, 0.1, 0.1, 0.05, 0.05, 0.05]])
    m = safety_metrics(modes, probs, scene, TASK)
    assert m["P_coll_collision"] == pytest.approx(0.2 / 0.9)
    assert m["MR_coll_k1"] == 1.0 and m["MR_coll_k6"] == 0.0
    assert m["MSE_time_k6"] == pytest.approx(0.075**2)
    top1 = safety_metrics(modes, probs, scene, TASK, k=1)
    assert top1["P_coll_collision"] == 0.0 and top1["MR_coll_k6"] == 1.0


def test_metrics_of_groups_of_samples_from_their_outcomes() -> None:
    scenes = Samples.concat([rear_end(), following()], TASK)
    cv = np.stack([20.0 * T, np.zeros_like(T)], axis=-1)
    modes = np.stack([cv, np.zeros_like(cv)])[None].repeat(2, axis=0)
    probs = np.array([[0.7, 0.3], [0.4, 0.6]])
    out = mode_outcomes(modes, scenes, TASK)
    m = tailored_metrics(out, probs, scenes)
    assert (m["P_coll_collision"], m["P_coll_non_collision"]) == pytest.approx((0.7, 0.4))
    assert m["AUC_P_coll"] == 1.0 and m["P_coll_all"] == pytest.approx(0.55)
    first = tailored_metrics(out.subset(np.array([0])), probs[:1], scenes.subset([0]))
    assert first["MSE_time_k1"] == m["MSE_time_k1"] and np.isnan(first["MSE_risk_k1"])
    with pytest.raises(ValueError, match="disagree"):
        tailored_metrics(out, probs[:1], scenes)
