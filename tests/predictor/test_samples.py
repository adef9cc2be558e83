from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from predictor import features
from predictor.config import TaskConfig
from predictor.contract.manifest import open_source, split_of
from predictor.contract.window import COLLISION_GROUPS, collision_group
from predictor.features import MODEL_INPUTS
from predictor.samples import (
    Samples,
    bucketed_batches,
    describe,
    load_samples,
    to_world_frame,
)
from predictor.samples.lanes import map_polylines, map_polylines_around, resample_lanes
from tests.predictor.conftest import EVENTS_OF_RUN, Vehicle, make_dataset, synthetic_scene

TASK = TaskConfig()


def tracks_of(run_dir: Path) -> dict[str, np.ndarray]:
    table = pq.read_table(run_dir / "tracks.parquet")
    return {c: table.column(c).to_numpy(zero_copy_only=False) for c in table.column_names}


def test_shapes_and_dtypes(samples: Samples) -> None:
    e, n, th, tf = EVENTS_OF_RUN, TASK.max_agents, TASK.history_steps, TASK.future_steps
    m, p = TASK.max_polylines, TASK.polyline_points
    expected = {
        "agents": ((e, n, th, len(features.AGENT_LAYOUT)), np.float32),
        "agents_valid": ((e, n, th), np.bool_),
        "risk": ((e, n, th, len(features.RISK_LAYOUT)), np.float32),
        "map": ((e, m, p, len(features.MAP_LAYOUT)), np.float32),
        "map_valid": ((e, m, p), np.bool_),
        "future": ((e, n, tf, len(features.FUTURE_LAYOUT)), np.float32),
        "future_valid": ((e, n, tf), np.bool_),
        "future_risk": ((e, tf, len(features.RISK_CHANNELS)), np.float32),
        "event_id": ((e,), np.int64),
        "group": ((e,), np.int64),
        "origin": ((e, 3), np.float64),
        "target_size": ((e, 2), np.float64),
        "target_mass": ((e,), np.float64),
        "others_future": ((e, TASK.max_others, tf, len(features.OTHERS_LAYOUT)), np.float32),
        "others_valid": ((e, TASK.max_others, tf), np.bool_),
        "collision_time": ((e,), np.float64),
        "collision_rel_speed": ((e,), np.float64),
    }
    assert set(expected) == set(samples.arrays())
    empty = Samples.concat([], TASK)  # no events: the same arrays, E = 0
    for name, (shape, dtype) in expected.items():
        array = samples.arrays()[name]
        assert array.shape == shape, name
        assert array.dtype == dtype, name
        assert empty.arrays()[name].shape == (0, *shape[1:]), name
        assert empty.arrays()[name].dtype == dtype, name
    assert describe(samples)["samples"] == e


def test_target_is_agent_zero_at_the_origin_heading_x(samples: Samples) -> None:
    now = samples.agents[:, 0, -1]
    f = features.AGENT_LAYOUT.index
    assert samples.agents_valid[:, 0, -1].all()
    np.testing.assert_allclose(now[:, f("x")], 0.0, atol=1e-4)
    np.testing.assert_allclose(now[:, f("y")], 0.0, atol=1e-4)
    np.testing.assert_allclose(now[:, f("heading_cos")], 1.0, atol=1e-6)
    np.testing.assert_allclose(now[:, f("heading_sin")], 0.0, atol=1e-6)
    np.testing.assert_allclose(now[:, f("vy")], 0.0, atol=1e-4)
    assert (now[:, f("time")] == 0.0).all()


def test_the_features_do_not_tell_which_vehicle_is_the_hazard() -> None:
    """The same scene with the hazard label on another vehicle: the same model inputs."""
    ahead = [Vehicle("a", "hazard", 20.0, 10.0, -3.0), Vehicle("b", "background", 45.0, 12.0)]
    swapped = [Vehicle("a", "background", 20.0, 10.0, -3.0), Vehicle("b", "hazard", 45.0, 12.0)]
    ego = Vehicle("ego", "target", 0.0, 12.0)
    one, two = synthetic_scene([ego, *ahead]), synthetic_scene([ego, *swapped])
    for name in MODEL_INPUTS:
        np.testing.assert_array_equal(getattr(one, name), getattr(two, name), err_msg=name)
    assert not any(f.startswith("role") for f in features.AGENT_LAYOUT.fields)


def test_named_fields_match_the_tracks(samples: Samples, run_dir: Path) -> None:
    tracks = tracks_of(run_dir)
    events = pq.read_table(run_dir / "events.parquet").to_pydict()
    f = features.AGENT_LAYOUT.index
    for i, event_id in enumerate(samples.event_id):
        rows = (tracks["event_id"] == event_id) & (tracks["frame"] == TASK.onset_frame)
        target = rows & (tracks["role"] == "target")
        assert tracks["vehicle_id"][target][0] == events["target_id"][i]
        speed = tracks["speed"][target][0]
        assert samples.agents[i, 0, -1, f("vx")] == pytest.approx(speed, abs=1e-3)
        assert samples.agents[i, 0, -1, f("length")] == pytest.approx(tracks["length"][target][0])
        # Every other agent seen at the onset: its agent-frame position maps back to the world.
        for k in range(1, int(samples.agents_valid[i].any(axis=1).sum())):
            if not samples.agents_valid[i, k, -1]:
                continue
            local = samples.agents[i, k, -1, features.AGENT_LAYOUT.indices("x", "y")]
            world = to_world_frame(local[None, None], samples.origin[i : i + 1])[0, 0]
            dist = np.hypot(tracks["x"][rows] - world[0], tracks["y"][rows] - world[1])
            assert dist.min() < 1e-3
        assert samples.group[i] == collision_group(events["collision_time"][i])


def test_target_future_maps_back_to_the_recorded_track(samples: Samples, run_dir: Path) -> None:
    tracks = tracks_of(run_dir)
    xy = samples.future[:, 0][..., features.FUTURE_LAYOUT.indices("x", "y")]
    world = to_world_frame(xy, samples.origin)
    for i, event_id in enumerate(samples.event_id):
        sel = (tracks["event_id"] == event_id) & (tracks["role"] == "target")
        frame = tracks["frame"][sel]
        for j, fr in enumerate(TASK.future_frames):
            at = frame == fr
            assert samples.future_valid[i, 0, j] == at.any()
            if at.any():
                np.testing.assert_allclose(
                    world[i, j], [tracks["x"][sel][at][0], tracks["y"][sel][at][0]], atol=1e-3
                )


def test_risk_channels_are_consistent(samples: Samples) -> None:
    p, _cost, r = (features.RISK_LAYOUT.index(c) for c in features.RISK_CHANNELS.fields)
    target, agents = samples.risk[:, 0], samples.risk[:, 1:]
    np.testing.assert_allclose(target[..., p], agents[..., p].max(axis=1), atol=1e-6)
    # R_0 = min(999, sum R_i) over the kept agents (the history risk uses exactly those).
    np.testing.assert_allclose(
        target[..., r], np.minimum(1.0, agents[..., r].sum(axis=1)), atol=1e-5
    )
    assert (samples.risk[~samples.agents_valid] == 0.0).all()
    assert ((samples.risk[..., p] >= 0.0) & (samples.risk[..., p] <= 1.0)).all()


def test_collision_events_reach_full_future_risk(samples: Samples) -> None:
    r_max = samples.future_risk[..., features.RISK_CHANNELS.index("risk")].max(axis=1)
    collided = samples.group != COLLISION_GROUPS.index("non_collision")
    assert collided.any() and (~collided).any()
    np.testing.assert_allclose(r_max[collided], 1.0)
    assert (r_max <= 1.0).all()


def test_map_polylines(samples: Samples) -> None:
    used = samples.map_valid.any(axis=2)
    count = used.sum(axis=1)
    assert (count > 0).all()
    for i, c in enumerate(count):
        assert used[i, :c].all() and not used[i, c:].any()  # packed from index 0
    xy = samples.map[..., features.MAP_LAYOUT.indices("x", "y")][samples.map_valid]
    assert (np.hypot(xy[:, 0], xy[:, 1]) <= TASK.map_radius + 1e-3).all()
    d = samples.map[..., features.MAP_LAYOUT.indices("dir_x", "dir_y")][samples.map_valid]
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 1.0, atol=1e-5)
    # Nearest polylines first.
    dist = np.where(samples.map_valid, np.hypot(samples.map[..., 0], samples.map[..., 1]), np.inf)
    nearest = dist.min(axis=2)[0, : count[0]]
    assert (np.diff(nearest) >= -1e-3).all()


def test_the_map_of_several_origins_is_each_ones_alone(run_dir: Path) -> None:
    # The loop takes every target's polylines in one call: each target's must be what it
    # alone gets (an origin off the map among them, whose polylines are none).
    lanes = resample_lanes(pq.read_table(run_dir / "lanes.parquet"), TASK.polyline_spacing)
    rng = np.random.default_rng(0)
    at = lanes.xy[rng.integers(0, len(lanes.xy), 6)] + rng.normal(0.0, 5.0, (6, 2))
    origins = np.concatenate([at, rng.uniform(-np.pi, np.pi, (6, 1))], axis=1)
    origins = np.concatenate([origins[:3], [[1e6, 1e6, 0.0]], origins[3:]])
    feats, valid = map_polylines_around(lanes, origins, TASK)
    assert valid[:3].any() and not valid[3].any()
    for e, origin in enumerate(origins):
        alone_feats, alone_valid = map_polylines(lanes, origin, TASK)
        np.testing.assert_array_equal(feats[e], alone_feats)
        np.testing.assert_array_equal(valid[e], alone_valid)


def test_batch_trimming_keeps_everything(samples: Samples) -> None:
    full = samples.batch(np.arange(len(samples)), trim=False)
    trimmed = samples.batch(np.arange(len(samples)))
    n, m = trimmed.agents.shape[1], trimmed.map.shape[1]
    assert n < full.agents.shape[1] and m <= full.map.shape[1]
    assert not full.agents_valid[:, n:].any() and not full.map_valid[:, m:].any()
    assert (full.agents[:, :n] == trimmed.agents).all()
    assert (full.future[:, :n] == trimmed.future).all()


def test_training_samples_drop_only_what_the_metrics_need(samples: Samples) -> None:
    light = samples.without_others()
    assert light.others_future.shape == (len(samples), 0, 50, 8) and light.others_valid.size == 0
    assert light.others_future.base is None  # not a view: the full arrays can be freed
    for name, array in samples.arrays().items():
        if not name.startswith("others"):
            assert getattr(light, name) is array, name
    both = Samples.concat([light, light], TASK)
    assert len(both) == 2 * len(samples) and both.batch([0, 1]).others_future.shape[1] == 0


def test_bucketed_batches_hold_every_sample_once_and_pad_less() -> None:
    rng = np.random.default_rng(0)
    # Four nets' scenes, agents and polylines growing together (as they do: dense traffic
    # on big junctions), mixed.
    typical = np.array([[6, 40], [10, 44], [20, 80], [28, 94]])[rng.integers(0, 4, 1000)]
    sizes = np.clip(typical + rng.integers(-4, 5, (1000, 2)), 1, [32, 96])
    batches = bucketed_batches(sizes, 32, np.random.default_rng(1), pool=8)
    assert sorted(np.concatenate(batches).tolist()) == list(range(1000))
    assert len(batches) == 32 and max(len(b) for b in batches) == 32  # 1000 = 3 pools + 232
    again = bucketed_batches(sizes, 32, np.random.default_rng(1), pool=8)
    assert all((a == b).all() for a, b in zip(batches, again, strict=True))  # seeded

    def padded_tokens(plan: list[np.ndarray]) -> int:
        return sum(len(b) * int(2 * sizes[b, 0].max() + sizes[b, 1].max()) for b in plan)

    order = np.random.default_rng(1).permutation(1000)
    drawn = [order[i : i + 32] for i in range(0, 1000, 32)]
    # Random batches pad nearly every sample to about the most agents and polylines.
    own = int((2 * sizes[:, 0] + sizes[:, 1]).sum())
    assert padded_tokens(drawn) > 1.5 * own and padded_tokens(batches) < 1.25 * own
    with pytest.raises(ValueError, match="must be >= 1"):
        bucketed_batches(sizes, 0, rng)


def test_the_cache_is_used_and_keyed_by_content(
    run_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    cache = tmp_path / "cache"
    first = load_samples(run_dir, cache_dir=cache)
    files = sorted(cache.glob("*.npz"))
    assert len(files) == 1

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("converted again despite the cache")

    monkeypatch.setattr("predictor.samples.cache.samples_from_tables", refuse)
    again = load_samples(run_dir, cache_dir=cache)
    for name, value in first.arrays().items():
        np.testing.assert_array_equal(again.arrays()[name], value)
    monkeypatch.undo()
    other = load_samples(run_dir, task=TaskConfig(max_agents=8), cache_dir=cache)
    assert other.agents.shape[1] == 8
    assert len(list(cache.glob("*.npz"))) == 2


def test_plain_run_folder_is_split_by_event_hash(run_dir: Path, samples: Samples) -> None:
    parts = {s: load_samples(run_dir, s, cache_dir=None) for s in ("train", "val", "test")}
    assert sum(len(p) for p in parts.values()) == len(samples)
    for name, part in parts.items():
        assert all(split_of(int(e)) == name for e in part.event_id)
    buckets = [split_of(i) for i in range(10_000)]
    assert abs(buckets.count("train") / 10_000 - 0.8) < 0.02
    assert len(load_samples(run_dir, "holdout", cache_dir=None)) == 0
    with pytest.raises(ValueError, match="unknown split"):
        load_samples(run_dir, "validation")


def test_dataset_folder_uses_the_manifest_split(dataset_dir: Path, samples: Samples) -> None:
    source = open_source(dataset_dir)
    assert source.split is not None and len(source.shards) == 1
    manifest = json.loads((dataset_dir / "manifest.json").read_text())
    for name in ("train", "val", "test"):
        part = load_samples(dataset_dir, name, cache_dir=None)
        assert sorted(part.event_id.tolist()) == sorted(manifest["split"][name])


def test_bad_folders_and_manifests(run_dir: Path, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="neither a dataset folder"):
        load_samples(tmp_path)
    bad = make_dataset(run_dir, tmp_path / "bad", {"train": [0]})
    manifest = json.loads((bad / "manifest.json").read_text())
    manifest["shards"][0]["files"]["tracks.parquet"] = "0" * 64
    (bad / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"tracks.parquet: sha256 .* does not match"):
        load_samples(bad, cache_dir=None)
    (bad / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match=r"manifest\.json: not readable JSON"):
        load_samples(bad)
    manifest["split"] = {"training": [0]}
    (bad / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="split 'training' unknown"):
        load_samples(bad)
    shutil.rmtree(bad / "shard_0000")
    manifest["split"] = {"train": [0]}
    (bad / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=r"lacks events\.parquet"):
        load_samples(bad)


def test_an_unwritable_cache_warns_and_still_loads(run_dir: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("a file where the cache folder would go")
    with pytest.warns(UserWarning, match="samples not cached"):
        part = load_samples(run_dir, "train", cache_dir=blocker / "cache")
    assert len(part) > 0


def test_samples_before_the_onset_move_the_time_grid(samples: Samples, run_dir: Path) -> None:
    early_task = TASK.before_onset(20)
    assert early_task.onset_frame == 80
    assert early_task.history_frames[-1] == 80 and early_task.future_frames[0] == 81
    early = load_samples(run_dir, task=early_task, cache_dir=False)
    tracks = tracks_of(run_dir)
    # Targets are recorded through their whole window: no event is left out.
    np.testing.assert_array_equal(early.event_id, samples.event_id)
    assert early.agents.shape == samples.agents.shape
    for i, event_id in enumerate(early.event_id):
        sel = (tracks["event_id"] == event_id) & (tracks["role"] == "target")
        at = tracks["frame"][sel] == 80
        np.testing.assert_allclose(
            early.origin[i, :2], [tracks["x"][sel][at][0], tracks["y"][sel][at][0]], atol=1e-9
        )
    # Collision times count from each sample's t0: one second later than from the onset.
    hit = np.isfinite(samples.collision_time)
    np.testing.assert_allclose(early.collision_time[hit], samples.collision_time[hit] + 1.0)
    assert np.isnan(early.collision_time[~hit]).all()
    with pytest.raises(ValueError, match="positive"):
        TASK.before_onset(100)
