"""`predictor.evaluation` and `cosim evaluate` on a real run, with a real (tiny) checkpoint."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq
import pytest

from predictor.contract.window import COLLISION_GROUPS
from predictor.evaluation import (
    evaluate_model,
    evaluate_models,
    merge_metrics,
    read_metrics,
    write_evaluation,
)
from predictor.model_sources import load_models, parse_models
from predictor.samples import load_samples
from predictor.tables import (
    TABLE_III,
    TABLE_IV,
    build_table,
    csv_text,
    markdown,
    tables_markdown,
    write_tables,
)
from predictor.train import train
from predictor.train_config import TrainConfig
from tests.conftest import run_cli


@pytest.fixture(scope="module")
def checkpoint(dataset_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A risk_aware checkpoint (4 endpoints x 3 risk levels) after one epoch on 4 events."""
    out = tmp_path_factory.mktemp("eval_ckpt") / "ours"
    overrides = {"n_end": 4, "dropout": 0.0}
    train(TrainConfig(dataset_dir, epochs=1, lr=1e-3, batch_size=4, overrides=overrides), out)
    return out


@pytest.fixture(scope="module")
def written(
    dataset_dir: Path, checkpoint: Path, tmp_path_factory: pytest.TempPathFactory
) -> tuple[Path, dict[str, Any]]:
    models = load_models(parse_models(f"cv,{checkpoint}"))
    evaluation = evaluate_models(dataset_dir, "train", models)
    out = tmp_path_factory.mktemp("eval_out")
    return out, write_evaluation(evaluation, out, "cosim evaluate ...")


def test_metrics_json_holds_every_metric_per_model_and_group(
    written: tuple[Path, dict[str, Any]],
) -> None:
    out, doc = written
    assert read_metrics(out) == doc
    assert doc["data"]["samples"] == 4 and sum(doc["data"]["groups"].values()) == 4
    # The ERQ model twice: NMS within each risk level (the spec's), and plain endpoint NMS.
    assert list(doc["models"]) == ["cv", "ours", "ours (plain NMS)"]
    groups = {*COLLISION_GROUPS, "all"}
    for entry in doc["models"].values():
        for section in ("classical", "classical_full"):
            assert set(entry[section]) == {"k=6", "k=1"}
            for k in ("k=6", "k=1"):
                assert set(entry[section][k]) == groups
        assert set(entry["tailored"]) == groups
        assert "MR_coll_k6" in entry["tailored"]["all"]
    ours = doc["models"]["ours"]
    assert ours["model"] == "risk_aware" and ours["training"]["epochs_run"] == 1
    assert [q["level"] for q in ours["risk_queries"]] == [300.0, 600.0, 999.0]
    assert sum(q["modes"] for q in ours["risk_queries"]) == 4 * 6
    assert "risk_queries" not in doc["models"]["cv"]
    assert "APR_MSE_risk" in ours["tailored"]["all"]
    plain = doc["models"]["ours (plain NMS)"]
    assert ours["nms"] == "within_risk_level" and "variant_of" not in ours
    assert plain["nms"] == "plain" and plain["variant_of"] == "ours"
    assert plain["weights_sha256"] == ours["weights_sha256"]
    assert sum(q["modes"] for q in plain["risk_queries"]) == 4 * 6


def test_the_parquet_files_recompute_the_numbers_without_the_project(
    written: tuple[Path, dict[str, Any]],
) -> None:
    out, doc = written
    pred = pq.read_table(out / "predictions.parquet").to_pylist()
    samples = pq.read_table(out / "samples.parquet").to_pylist()
    assert len(pred) == 4 * 1 + 2 * 4 * 6  # cv: one mode; ours, twice: six
    assert any(not all(s["scored"]) for s in samples)  # a collision, scored to its contact
    for label in ("cv", "ours", "ours (plain NMS)"):
        rows = [r for r in pred if r["model"] == label]
        ade, fde, ade_full, fde_full, p_coll = [], [], [], [], []
        for s in samples:
            gt = np.array([s["x"], s["y"]]).T
            scored = np.array(s["scored"])
            modes = [r for r in rows if r["sample_id"] == s["sample_id"]]
            assert sum(r["probability"] for r in modes) == pytest.approx(1.0)
            assert [r["mode"] for r in modes] == list(range(len(modes)))
            err = [np.hypot(*(np.array([r["x"], r["y"]]).T - gt).T) for r in modes]
            ade.append(min(e[scored].mean() for e in err))
            fde.append(min(e[scored][-1] for e in err))
            ade_full.append(min(e.mean() for e in err))
            fde_full.append(min(e[-1] for e in err))
            p_coll.append(sum(r["probability"] for r in modes if r["contact"]))
        classical = doc["models"][label]["classical"]["k=6"]["all"]
        assert classical["minADE"] == pytest.approx(np.mean(ade))
        assert classical["minFDE"] == pytest.approx(np.mean(fde))
        full = doc["models"][label]["classical_full"]["k=6"]["all"]
        assert full["minADE"] == pytest.approx(np.mean(ade_full))
        assert full["minFDE"] == pytest.approx(np.mean(fde_full))
        assert doc["models"][label]["tailored"]["all"]["P_coll_all"] == pytest.approx(
            np.mean(p_coll)
        )
    assert {s["group"] for s in samples} <= set(COLLISION_GROUPS)


def test_tables_are_generated_from_metrics_json(written: tuple[Path, dict[str, Any]]) -> None:
    _, doc = written
    edited = json.loads(json.dumps(doc))
    edited["models"]["cv"]["classical"]["k=6"]["non_collision"]["minADE"] = 0.01234
    edited["models"]["ours"]["tailored"]["all"]["MR_coll_k6"] = 0.98765
    text = tables_markdown(edited)
    assert "**0.012**" in text  # the best minADE of its column, in bold
    assert "| ours |" in text and "0.988" in text
    rows = csv_text(build_table(edited, TABLE_IV)).splitlines()
    assert rows[0].split(",")[-1] == "tailored.all.MR_coll_k6"
    assert rows[2].startswith("ours,") and rows[2].endswith(",0.98765")
    table = build_table(edited, TABLE_III, rows=[("CV", "cv"), ("absent", "nope")])
    assert [name for name, _ in table.rows] == ["CV"]
    assert markdown(table).count("\n") == 4  # two header rows, the rule, one model


def test_written_tables_match_the_metrics(written: tuple[Path, dict[str, Any]]) -> None:
    out, doc = written
    assert (out / "tables.md").read_text() == tables_markdown(doc)
    first = (out / "table_iii.csv").read_text()
    write_tables(doc, out)
    assert (out / "table_iii.csv").read_text() == first
    stems = ("table_iii", "table_iii_k1", "table_iii_full", "table_iv", "collision_probability")
    for stem in (*stems, "table_viii"):
        assert (out / f"{stem}.csv").is_file(), stem


def test_merge_metrics(written: tuple[Path, dict[str, Any]]) -> None:
    _, doc = written
    cv = {**doc, "models": {"cv": doc["models"]["cv"]}}
    ours = {**doc, "models": {"ours": doc["models"]["ours"]}}
    assert list(merge_metrics([cv, ours])["models"]) == ["cv", "ours"]
    with pytest.raises(ValueError, match="in two metrics files"):
        merge_metrics([cv, cv])
    other = {**ours, "data": {**doc["data"], "split": "test"}}
    with pytest.raises(ValueError, match="not the same samples"):
        merge_metrics([cv, other])
    # The same folder typed relative to the working directory is the same data.
    absolute = Path(doc["data"]["dir"]).resolve()
    assert absolute.is_absolute()
    relative = {**ours, "data": {**doc["data"], "dir": os.path.relpath(absolute)}}
    assert list(merge_metrics([cv, relative])["models"]) == ["cv", "ours"]


def test_model_lists_that_do_not_resolve(checkpoint: Path, tmp_path: Path) -> None:
    assert parse_models("cv, ca") == [("cv", "cv"), ("ca", "ca")]
    assert parse_models(f"mine={checkpoint}")[0] == ("mine", str(checkpoint / "best.json"))
    assert parse_models(str(checkpoint / "last"))[0][0] == "ours"
    with pytest.raises(ValueError, match="unknown model 'kalman'"):
        parse_models("cv,kalman")
    with pytest.raises(ValueError, match="'mtr' is learned: give its checkpoint"):
        parse_models("mtr")
    with pytest.raises(ValueError, match="given twice"):
        parse_models(f"cv,{checkpoint},{checkpoint}")
    with pytest.raises(ValueError, match="no models"):
        parse_models(" , ")
    odd = tmp_path / "lr=1e-3"
    shutil.copytree(checkpoint, odd)
    assert parse_models(str(odd)) == [("lr=1e-3", str(odd / "best.json"))]
    # The same weights, but the JSON says they were trained on another sample definition.
    other = tmp_path / "other"
    shutil.copytree(checkpoint, other)
    doc = json.loads((other / "best.json").read_text())
    doc["config"]["task"]["max_others"] = 16
    (other / "best.json").write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"different tasks \(max_others 32 vs 16\)"):
        load_models(parse_models(f"{checkpoint},{other}"))


def test_splits_that_cannot_be_evaluated(dataset_dir: Path) -> None:
    models = load_models(parse_models("cv"))
    seen: list[tuple[str, int, int]] = []
    evaluate_models(dataset_dir, "val", models, on_progress=lambda *a: seen.append(a))
    assert seen[0] == ("loading samples: shard 1/1", 0, 1)
    assert seen[-1] == ("cv: outcomes", 2, 2)  # 1 sample: predicted, then its outcomes
    with pytest.raises(ValueError, match="unknown split 'dev'"):
        evaluate_models(dataset_dir, "dev", models)
    with pytest.raises(ValueError, match="'holdout' split has no samples"):
        evaluate_models(dataset_dir, "holdout", models)


@pytest.mark.slow
def test_the_evaluate_command(dataset_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    out = tmp_path / "eval"
    proc = run_cli(
        "evaluate", "--data", str(dataset_dir), "--split", "train", "--models",
        f"cv,ca,{checkpoint}", "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "4 train samples" in proc.stdout and "| ours |" in proc.stdout
    doc = read_metrics(out / "metrics.json")
    assert list(doc["models"]) == ["cv", "ca", "ours", "ours (plain NMS)"]
    assert doc["command"].startswith("cosim evaluate --data")
    for args, code, message in [
        (("--models", "cv,kalman"), 2, "unknown model 'kalman'"),
        (("--models", "cv", "--split", "dev"), 2, "unknown split 'dev'"),
        (("--models", "cv", "--split", "holdout"), 1, "'holdout' split has no samples"),
    ]:
        proc = run_cli("evaluate", "--data", str(dataset_dir), "--out", str(out) + "2", *args)
        assert proc.returncode == code, proc.stderr
        err = proc.stderr.strip()
        assert message in err and "Traceback" not in err and len(err.splitlines()) <= 2


def test_the_results_report_is_generated_from_the_metrics_files(
    written: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    from tools.experiments_report import READING_END, READING_START, report

    _, doc = written
    ours = doc["models"]["ours"]
    # An "mtr" whose minADE is twice ours in every group and whose MR_coll k=6 is better.
    mtr = json.loads(json.dumps(ours))
    for g, m in mtr["classical"]["k=6"].items():
        if m["minADE"] is not None:
            m["minADE"] = 2.0 * ours["classical"]["k=6"][g]["minADE"]
    plain = {**doc["models"]["ours (plain NMS)"], "variant_of": "risk_aware"}
    for label, entries in (
        ("cv", {"cv": doc["models"]["cv"]}),
        ("risk_aware", {"risk_aware": ours, "risk_aware (plain NMS)": plain}),
        ("mtr", {"mtr": mtr}),
    ):
        folder = tmp_path / "exp" / "eval" / label
        folder.mkdir(parents=True)
        (folder / "metrics.json").write_text(json.dumps({**doc, "models": entries}))
    page = tmp_path / "results.md"
    text = report(tmp_path / "exp", page, None, "python -m tools.experiments report")
    assert "| Ours-3rq |" in text and "| MTR |" in text and "| CV |" in text
    assert "### Table III over the full 5 s" in text
    nms = text.split("### NMS within each risk level against plain endpoint NMS")[1]
    assert "| Ours-3rq |" in nms and "| Ours-3rq, plain NMS |" in nms
    training = text.split("## Training")[1].split("The commands")[0]
    assert "plain NMS" not in training  # one checkpoint, one row
    assert "minADE (k = 6) of risk_aware against mtr: -50.0% on average" in text
    assert "Not run yet." in text  # Table VII: no weights trained
    # The targets: against the best baseline of each cell (here MTR, at twice our minADE).
    targets = text.split("### The targets")[1].split("## Tables")[0]
    assert "| collision-probability AUROC at least 0.85 |" in targets
    row = next(line for line in targets.splitlines() if line.startswith("| Ours-3rq better"))
    assert "(no second seed: spread taken as 0)" in row and "| **missed** |" in row
    assert "Non-collision minFDE" in row and "minADE" not in row.split("missed:")[1].split(";")[0]
    assert "### Two seeds of one recipe\n\nNot run yet." in text
    assert "held-out network" in text and "Not run" in text
    # Drivability: the recorded futures and each model's kept modes, read from metrics.json.
    paths = text.split("### Drivable and distinct modes")[1].split("##")[0]
    recorded = doc["data"]["drivability"]
    assert f"| recorded futures | {recorded['within_friction']:.1%} |" in paths
    top = ours["drivability"]["top6"]
    assert f"| Ours-3rq | {top['within_friction']:.1%} |" in paths and "| CV | 100.0% |" in paths
    # The hand-written reading survives a regeneration; the tables follow the metrics.
    page.write_text(text.replace("Not written yet.", "Ours wins, narrowly."))
    again = report(tmp_path / "exp", page, None, "python -m tools.experiments report")
    assert again.split(READING_START)[1].split(READING_END)[0].strip() == "Ours wins, narrowly."


def test_the_seed_spread_is_read_from_the_second_training(
    written: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    from tools.experiments import BY_NAME, Settings, train_command
    from tools.experiments_report import report

    # The second seed is the same recipe with --seed + 1, in its own folder.
    s = Settings(Path("d"), tmp_path, "small", 8, 1e-3, 32, 5, "", 0, None, None, "holdout", {})
    command = train_command(s, BY_NAME["risk_aware_seed1"])
    assert command[command.index("--seed") + 1] == "6"
    assert command[command.index("--model") + 1] == "risk_aware"
    assert command[command.index("--out") + 1] == str(tmp_path / "train" / "risk_aware_seed1")
    _, doc = written
    ours = doc["models"]["ours"]
    # A second seed whose minADE is 10 % higher in every group, all else equal.
    other = json.loads(json.dumps(ours))
    for m in other["classical"]["k=6"].values():
        if m["minADE"] is not None:
            m["minADE"] *= 1.1
    for label, entry in (("risk_aware", ours), ("risk_aware_seed1", other)):
        folder = tmp_path / "exp" / "eval" / label
        folder.mkdir(parents=True)
        (folder / "metrics.json").write_text(json.dumps({**doc, "models": {label: entry}}))
    text = report(tmp_path / "exp", tmp_path / "r.md", None, "report")
    section = text.split("### Two seeds of one recipe")[1].split("### Table VIII")[0]
    assert "| Ours-3rq |" in section and "| Ours-3rq, seed + 1 |" in section
    # 4 of 16 classical metrics moved by 10 %: the median is 0, the largest 10 %.
    assert (
        "risk_aware_seed1 against risk_aware, per metric: classical (Table III) median "
        "0.0 %, largest 10.0 % (" in section
    )
    assert "tailored (Table IV) median 0.0 %, largest 0.0 %" in section


@pytest.mark.slow
def test_the_figures_are_drawn(dataset_dir: Path, checkpoint: Path, tmp_path: Path) -> None:
    from tools.draw_predictions import figure_7, figure_8, figure_9, pick_scenes

    models = load_models(parse_models(f"cv,{checkpoint}"))
    samples = load_samples(dataset_dir, "train")
    results = [evaluate_model(m, samples, models[1].config.task) for m in models]  # type: ignore[union-attr]
    scenes = pick_scenes(samples, 2)
    assert len(scenes) == 2 and len(set(scenes)) == 2
    assert (samples.group[scenes[0]] > 0) == bool((samples.group > 0).any())
    figure_7(results[1], samples, scenes, samples_times(), tmp_path / "f7.png", 50.0)
    figure_8(results, samples, scenes, tmp_path / "f8.png", 50.0)
    figure_9(results[1], samples, tmp_path / "f9.png", 50.0)
    for name in ("f7", "f8", "f9"):
        assert (tmp_path / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit, match="no risk intention queries"):
        figure_9(results[0], samples, tmp_path / "cv.png", 50.0)


def samples_times() -> np.ndarray:
    from predictor.config import TaskConfig

    return TaskConfig().future_times


def test_learning_curves_are_read_from_the_trainings(checkpoint: Path, tmp_path: Path) -> None:
    from tools.learning_curves import draw, read_curve, summary

    curve = read_curve(checkpoint)
    assert curve is not None and curve.name == "ours" and len(curve.val_min_fde) == 1
    history = json.loads((checkpoint / "last.json").read_text())["meta"]["history"]
    assert curve.val_min_fde[0] == history[0]["val"]["k=6"]["all"]["minFDE"]
    assert curve.still_improving  # one epoch: its best is its last
    assert summary(curve).startswith("ours: 1 epochs, best 1 (")
    assert read_curve(tmp_path) is None  # no training there
    draw([curve], tmp_path / "curves.png")
    assert (tmp_path / "curves.png").read_bytes()[:4] == b"\x89PNG"


def test_a_best_checkpoint_reports_its_whole_training(checkpoint: Path, tmp_path: Path) -> None:
    from predictor.model_sources import load_models, parse_models

    # A training whose best epoch came before its last: best.json's own history is shorter.
    folder = tmp_path / "run"
    shutil.copytree(checkpoint, folder)
    last = json.loads((folder / "last.json").read_text())
    epoch = dict(last["meta"]["history"][0], epoch=1, seconds=7.0)
    last["meta"]["history"].append(epoch)
    (folder / "last.json").write_text(json.dumps(last))
    (source,) = load_models(parse_models(str(folder / "best.json")))
    training = source.describe()["training"]
    assert training["epochs_run"] == 2 and training["best_epoch"] == 0
    assert training["seconds"] == pytest.approx(last["meta"]["history"][0]["seconds"] + 7.0)
