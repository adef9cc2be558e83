from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from predictor import layers
from predictor.config import ModelConfig, model_config
from predictor.decoder import LayerPrediction
from predictor.encoder import scene_tensors
from predictor.features import RISK_CHANNELS, TRAJECTORY_LAYOUT
from predictor.layers import PolylineEncoder
from predictor.model import RiskAwarePredictor
from predictor.prediction import batch_nms, smooth_paths
from predictor.samples import Samples
from tests.predictor.conftest import intentions, small

TF = 50


def build(samples: Samples, config: ModelConfig) -> RiskAwarePredictor:
    torch.manual_seed(0)
    return RiskAwarePredictor(config, intentions(samples, config.n_end))


def test_shapes_through_every_stage(samples: Samples) -> None:
    config = small(d_decoder=32)  # encoder and decoder widths differ, as in the paper
    model = build(samples, config)
    batch = samples.batch(np.arange(4))
    b, n, m = 4, batch.agents.shape[1], batch.map.shape[1]
    out = model(batch)
    enc = out.encoding
    assert enc.agents.shape == (b, n, 64) and enc.map.shape == (b, m, 64)
    assert enc.risk is not None and enc.risk.shape == (b, n, 64)
    assert enc.agents_pos.shape == (b, n, 2) and enc.map_pos.shape == (b, m, 2)
    assert enc.dense_future.shape == (b, n, TF, len(TRAJECTORY_LAYOUT))
    q = config.n_end * 3
    assert len(out.layers) == config.n_decoder_layers
    for layer in out.layers:
        assert layer.trajectories.shape == (b, q, TF, len(TRAJECTORY_LAYOUT))
        assert layer.logits.shape == (b, q)
        assert layer.risk is not None and layer.risk.shape == (b, q, TF, len(RISK_CHANNELS))
    pred = model.predict(batch)
    assert pred.trajectories.shape == (b, 6, TF, 2)
    torch.testing.assert_close(pred.probabilities.sum(dim=1), torch.ones(b))
    assert (pred.probabilities[:, :-1] >= pred.probabilities[:, 1:]).all()
    assert pred.risk is not None and pred.risk.shape == (b, TF, 3)
    assert pred.mode_risk is not None and pred.mode_risk.shape == (b, 6, TF, 3)
    assert pred.risk_query is not None and pred.risk_query.shape == (b, 6)
    assert ((pred.risk_query >= 0) & (pred.risk_query < 3)).all()
    assert pred.world_trajectories(batch.origin).shape == (b, 6, TF, 2)


@pytest.mark.parametrize(
    ("rse", "erq", "apr"),
    [(False, False, False), (True, False, False), (False, True, False), (False, False, True)],
)
def test_each_switch_alone(samples: Samples, rse: bool, erq: bool, apr: bool) -> None:
    config = small("mtr", rse=rse, erq=erq, apr=apr, n_end=6)
    model = build(samples, config)
    batch = samples.batch(np.arange(3))
    out = model(batch)
    assert (out.encoding.risk is not None) == rse
    q = 6 * (3 if erq else 1)
    assert out.final.logits.shape == (3, q)
    assert (out.final.risk is not None) == apr
    pred = model.predict(batch)
    assert pred.trajectories.shape == (3, 6, TF, 2)
    assert (pred.risk is not None) == apr
    assert (pred.risk_query is not None) == erq
    terms = model.loss(batch)
    assert torch.isfinite(terms.total)
    assert (terms.risk.item() > 0) == apr


def test_padding_does_not_change_predictions(samples: Samples) -> None:
    model = build(samples, small()).eval()
    index = np.arange(len(samples))
    trimmed = model.predict(samples.batch(index))
    padded = model.predict(samples.batch(index, trim=False))
    torch.testing.assert_close(padded.trajectories, trimmed.trajectories, atol=1e-4, rtol=0)
    torch.testing.assert_close(padded.probabilities, trimmed.probabilities, atol=1e-5, rtol=0)


def test_a_sample_does_not_see_the_rest_of_its_batch(samples: Samples) -> None:
    model = build(samples, small()).eval()
    alone = model.predict(samples.batch([2], trim=False))
    together = model.predict(samples.batch(np.arange(len(samples)), trim=False))
    torch.testing.assert_close(together.trajectories[2:3], alone.trajectories, atol=1e-4, rtol=0)


def test_later_layers_look_round_the_endpoints_the_earlier_ones_predict(samples: Samples) -> None:
    """MTR's query-centre update: it changes only the layers after the first, and only
    through the first layer's predicted endpoints."""
    moving = build(samples, small())
    fixed = build(samples, small(query_centre_update=False))
    fixed.load_state_dict(moving.state_dict())
    batch = samples.batch(np.arange(4))
    a, b = moving(batch).layers, fixed(batch).layers
    assert torch.equal(a[0].trajectories, b[0].trajectories)
    assert not torch.allclose(a[1].trajectories, b[1].trajectories)
    # Only through the endpoints: moving the first layer's trajectory head moves the second
    # layer's output with the update, and leaves it alone without.
    for model, before, moves in ((moving, a, True), (fixed, b, False)):
        head = model.decoder.layers[0].traj_head[-1]
        assert isinstance(head, torch.nn.Linear)
        with torch.no_grad():
            head.bias += 0.5
        after = model(batch).layers[1].trajectories
        assert torch.allclose(after, before[1].trajectories) != moves
    # Inference runs the first layer's heads for the centres, and gives the training's last layer.
    moving.eval()
    with torch.no_grad():
        last = moving(batch).final.trajectories
    assert torch.allclose(moving.final_layer(*scene_tensors(batch))[0], last, atol=1e-5)


def test_intention_points_must_fit_the_config(samples: Samples) -> None:
    with pytest.raises(ValueError, match=r"intention points must be \(4, 2\)"):
        RiskAwarePredictor(small(), torch.zeros(5, 2))


def test_paper_config_forward() -> None:
    config = model_config("risk_aware", "paper")
    model = RiskAwarePredictor(config, torch.randn(16, 2) * 20)
    n_params = sum(p.numel() for p in model.parameters())
    assert 20e6 < n_params < 200e6
    assert model.encoder.layers[0].attn.q_proj.in_features == 256
    assert model.decoder.layers[0].traj_self.attn.q_proj.in_features == 512


def nms_case() -> tuple[torch.Tensor, torch.Tensor]:
    ends = torch.tensor([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [10.0, 2.0], [30.0, 0.0]])
    traj = torch.zeros(1, 5, 3, 2)
    traj[0, :, -1] = ends
    scores = torch.tensor([[0.30, 0.25, 0.20, 0.15, 0.10]])
    return traj, scores


def test_nms_suppresses_close_endpoints() -> None:
    traj, scores = nms_case()
    keep = batch_nms(traj, scores, n_modes=3, distance=2.5)
    assert keep.tolist() == [[0, 2, 4]]  # 1 is 1 m from 0, 3 is 2 m from 2


def test_nms_fills_up_with_the_best_suppressed() -> None:
    traj, scores = nms_case()
    keep = batch_nms(traj, scores, n_modes=4, distance=2.5)
    assert keep.tolist() == [[0, 2, 4, 1]]
    with pytest.raises(ValueError, match="cannot keep 6 of 5"):
        batch_nms(traj, scores, n_modes=6, distance=2.5)


def test_nms_within_classes_never_suppresses_across_them() -> None:
    traj, scores = nms_case()
    # 1 lies 1 m from 0 but in another class: both kept; 3 is 2 m from 2, of its class.
    classes = torch.tensor([0, 1, 0, 0, 1])
    keep = batch_nms(traj, scores, n_modes=4, distance=2.5, classes=classes)
    assert keep.tolist() == [[0, 1, 2, 4]]
    with pytest.raises(ValueError, match=r"classes must be \(5,\)"):
        batch_nms(traj, scores, n_modes=3, distance=2.5, classes=classes[:4])


def test_erq_nms_keeps_every_risk_level_of_one_endpoint(samples: Samples) -> None:
    """The 3 risk cells of an endpoint end 0.5 m apart: plain NMS keeps one of them only."""
    config = small(n_end=4, path_smoothing=0.0)  # the endpoints as they are put here
    model = build(samples, config)
    q = config.n_queries  # 4 endpoints x 3 levels, q = i * 3 + j
    traj = torch.zeros(1, q, TF, len(TRAJECTORY_LAYOUT))
    for i in range(4):
        for j in range(3):
            traj[0, i * 3 + j, -1, :2] = torch.tensor([20.0 * i, 0.5 * j])
    logits = torch.linspace(2.0, 0.0, q)[None]  # endpoint 0's cells first
    final = LayerPrediction(traj, logits, None)
    within = model.prediction_from(final)
    plain = model.prediction_from(final, plain_nms=True)
    assert within.risk_query is not None and plain.risk_query is not None
    assert within.risk_query[0].tolist() == [0, 1, 2, 0, 1, 2]  # endpoints 0 and 1, all levels
    # Plain: one cell of each endpoint survives, the suppressed ones fill up to 6.
    assert plain.risk_query[0].tolist() == [0, 1, 2, 0, 0, 0]
    assert within.trajectories[0, :, -1, 0].tolist() == [0.0] * 3 + [20.0] * 3
    assert plain.trajectories[0, :, -1, 0].tolist() == [0.0] * 3 + [20.0, 40.0, 60.0]


def test_kept_modes_are_smoothed_not_moved() -> None:
    t = torch.arange(1, TF + 1, dtype=torch.float64) * 0.1
    # Constant acceleration (a quadratic) passes unchanged; a zigzag of period two is damped
    # by 1 / (1 + 64 lambda) away from the ends.
    quadratic = torch.stack([20.0 * t - 2.0 * t**2, 0.3 * t**2], dim=-1)
    torch.testing.assert_close(smooth_paths(quadratic, 3.0), quadratic, atol=1e-4, rtol=0)
    zigzag = (-1.0) ** torch.arange(TF, dtype=torch.float64)
    damped = smooth_paths(torch.stack([zigzag, zigzag], -1), 3.0)[10:-10]
    assert damped.abs().max() < 2.0 / 193.0
    assert smooth_paths(quadratic + 1.0, 0.0).equal(quadratic + 1.0)
    # The model decodes through it: the same outputs with lambda 0 and 3 differ by S.
    traj = torch.randn(2, 16, TF, len(TRAJECTORY_LAYOUT))
    logits = torch.randn(2, 16)
    config = small(rse=False, erq=False, apr=False, n_end=16, path_smoothing=0.0)
    model = RiskAwarePredictor(config, torch.zeros(16, 2))
    raw = model.prediction_from(LayerPrediction(traj, logits, None)).trajectories
    model.config = dataclasses.replace(model.config, path_smoothing=3.0)
    smoothed = model.prediction_from(LayerPrediction(traj, logits, None)).trajectories
    torch.testing.assert_close(smoothed, smooth_paths(raw, 3.0))
    with pytest.raises(ValueError, match="path_smoothing"):
        small(path_smoothing=-1.0)


def _greedy_nms(ends: np.ndarray, scores: np.ndarray, n_modes: int, distance: float) -> list[int]:
    """One scene's NMS, written out as MTR's loop: the reference `batch_nms` must equal."""
    order = np.argsort(-scores, kind="stable")
    kept: list[int] = []
    for q in order:
        close = [np.hypot(*(ends[q] - ends[k])) < distance for k in kept]
        if len(kept) < n_modes and not any(close):
            kept.append(int(q))
    rest = [int(q) for q in order if q not in kept]
    return (kept + rest)[:n_modes]


def test_nms_matches_the_greedy_loop() -> None:
    rng = np.random.default_rng(3)
    b, q = 16, 48
    ends = rng.normal(0.0, 4.0, (b, q, 2))
    ends[:, ::3] = ends[:, 1::3] + 0.5  # pairs of near-duplicates, as the risk queries make
    scores = rng.random((b, q))
    traj = torch.zeros(b, q, 5, 2, dtype=torch.float64)
    traj[:, :, -1] = torch.from_numpy(ends)
    keep = batch_nms(traj, torch.from_numpy(scores), n_modes=6, distance=2.5).numpy()
    for i in range(b):
        assert keep[i].tolist() == _greedy_nms(ends[i], scores[i], 6, 2.5)


def _reference_pointnet(
    enc: PolylineEncoder, points: torch.Tensor, valid: torch.Tensor
) -> torch.Tensor:
    """MTR's PointNet as written there: dense tensors, masked max-pool, the concatenation."""
    neg = torch.finfo(points.dtype).min
    x = points.new_zeros((*valid.shape, enc.d_hidden))
    x[valid] = enc.pre(points[valid])
    pooled = x.masked_fill(~valid[..., None], neg).max(dim=2).values
    both = torch.cat([x, pooled[:, :, None].expand_as(x)], dim=-1)
    x = points.new_zeros((*valid.shape, enc.d_hidden))
    x[valid] = enc.post(both[valid])
    pooled = x.masked_fill(~valid[..., None], neg).max(dim=2).values
    any_valid = valid.any(dim=-1)
    out = points.new_zeros((*any_valid.shape, enc.d_out))
    out[any_valid] = enc.out(pooled[any_valid])
    return out


def test_polyline_encoder_is_mtrs_pointnet() -> None:
    torch.manual_seed(0)
    enc = PolylineEncoder(7, 32, 16, 3)
    points = torch.randn(3, 5, 10, 7)
    valid = torch.rand(3, 5, 10) < 0.6
    valid[0, 1] = False  # a polyline without a valid point encodes to 0
    valid[1, 2] = False
    valid[1, 2, 4] = True  # one of a single point
    got = enc(points, valid)
    assert got.shape == (3, 5, 16)
    torch.testing.assert_close(got, _reference_pointnet(enc, points, valid), rtol=1e-5, atol=1e-6)
    assert torch.equal(got[0, 1], torch.zeros(16))


def _parameter_gradients(enc: PolylineEncoder, points: torch.Tensor, valid: torch.Tensor,
                         weights: torch.Tensor) -> dict[str, torch.Tensor]:  # fmt: skip
    enc.zero_grad()
    (enc(points, valid) * weights).sum().backward()
    return {name: p.grad.clone() for name, p in enc.named_parameters() if p.grad is not None}


def test_polyline_encoder_gradients_are_those_of_the_dense_max_pool(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The max-pool's own backward (on the valid points only) gives every parameter the
    gradient autograd gives through the dense amax, ties split alike."""
    torch.manual_seed(0)
    enc = PolylineEncoder(7, 32, 16, 3).double()
    points = torch.randn(4, 6, 10, 7, dtype=torch.float64)
    points[2, 3, 5:] = points[2, 3, 4]  # repeated points: equal maxima to split
    valid = torch.rand(4, 6, 10) < 0.7
    valid[0, 1] = False
    valid[2, 3, 4:] = True
    weights = torch.randn(4, 6, 16, dtype=torch.float64)
    got = _parameter_gradients(enc, points, valid, weights)
    encoded = enc(points, valid)
    monkeypatch.setattr(layers, "_max_pool", layers._dense_max)
    want = _parameter_gradients(enc, points, valid, weights)
    assert torch.equal(encoded, enc(points, valid))  # the training's maxima are the same
    assert got.keys() == want.keys() and len(got) == len(list(enc.parameters()))
    for name in got:
        torch.testing.assert_close(got[name], want[name], rtol=1e-10, atol=1e-12, msg=name)


def test_polyline_encoder_folds_the_input_scale_and_the_valid_flag_into_its_first_layer() -> None:
    torch.manual_seed(0)
    scale = torch.rand(8) + 0.5
    enc = PolylineEncoder(8, 32, 16, 3, scale, valid_flag=True)
    points = torch.randn(3, 5, 10, 7)
    valid = torch.rand(3, 5, 10) < 0.6
    valid[0, 1] = False
    with_flag = torch.cat([points, valid[..., None].float()], dim=-1) * scale
    plain = PolylineEncoder(8, 32, 16, 3)
    plain.load_state_dict(enc.state_dict())
    torch.testing.assert_close(enc(points, valid), plain(with_flag, valid), rtol=1e-5, atol=1e-6)
    assert torch.equal(enc(points, valid)[0, 1], torch.zeros(16))
