"""The command line as a user meets it: listings, bad input, Ctrl-C and SIGTERM, a user's own
network."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import typing
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cosim.nets import bundled_names
from tests.conftest import ROOT, popen_cosim, run_cli, wait_for_file


def test_nets_lists_every_bundled_network_with_its_description() -> None:
    proc = run_cli("nets")
    assert proc.returncode == 0
    names = bundled_names()
    assert {"ring_merge", "highway_merge", "curved_road", "urban_intersection"} <= set(names)
    for name in names:
        line = next(ln for ln in proc.stdout.splitlines() if ln.startswith(name))
        assert len(line.split(None, 1)[1]) > 20  # a real description


def test_help_names_the_commands() -> None:
    proc = run_cli("--help")
    assert proc.returncode == 0
    assert "run" in proc.stdout and "nets" in proc.stdout


# Reports, when the process ends, which of the heavy libraries it loaded.
LOADED_PROBE = """
import atexit, json, sys
report = sys.argv[1]
atexit.register(lambda: open(report, "w").write(json.dumps(
    sorted(m for m in ("libsumo", "traci", "torch", "rerun") if m in sys.modules))))
import cosim.cli
if len(sys.argv) > 2:
    sys.argv = ["cosim", *sys.argv[2:]]
    cosim.cli.main()
"""


@pytest.mark.parametrize(
    ("args", "loaded"),
    [
        ((), []),  # import cosim.cli
        (("nets",), []),
        (("--help",), []),
        *[((command, "--help"), []) for command in ("run", "record", "view", "dataset")],
        *[((command, "--help"), []) for command in ("train", "evaluate")],
        (("train", "--data", "{tmp}/nothing", "--out", "{tmp}/m"), ["torch"]),
        (("run", "--net", "{tmp}/nope.net.xml", "--hazards", "1", "--predictor", "none"),
         ["libsumo", "traci"]),
    ],
)  # fmt: skip
def test_a_command_loads_sumo_and_torch_only_if_it_needs_them(
    tmp_path: Path, args: tuple[str, ...], loaded: list[str]
) -> None:
    report = tmp_path / "loaded.json"
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    subprocess.run(
        [sys.executable, "-c", LOADED_PROBE, str(report), *argv],
        capture_output=True, cwd=ROOT, timeout=120, check=False,
    )  # fmt: skip
    assert json.loads(report.read_text()) == loaded


@pytest.mark.parametrize(
    ("args", "error"),
    [
        (("run", "--backend", "sumo"), "unknown backend 'sumo': use libsumo or traci"),
        (("record", "--drivers", "v0"), "unknown --drivers 'v0': use v1, v2 or v3"),
        (("run", "--runtime", "tensorrt"), "unknown --runtime 'tensorrt': use onnx or torch"),
        (("dataset", "--out", "{tmp}/d", "--events", "1", "--backend", "slurm"),
         "unknown backend 'slurm': use local or ray"),
        (("train", "--data", "{tmp}", "--out", "{tmp}/m", "--model", "cnn"),
         "--set: unknown model 'cnn'; known: risk_aware, risk_aware_4rq, mtr, lstm, gru, cv, ca"),
        (("train", "--data", "{tmp}", "--out", "{tmp}/m", "--config", "huge"),
         "--set: unknown config 'huge'; known: paper, small"),
        (("evaluate", "--data", "{tmp}", "--models", "cv", "--out", "{tmp}/e", "--split", "dev"),
         "unknown split 'dev'; known: train, val, test, holdout"),
    ],
)  # fmt: skip
def test_a_value_outside_an_options_choices_is_a_one_line_usage_error(
    tmp_path: Path, args: tuple[str, ...], error: str
) -> None:
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if argv[0] in ("run", "record"):
        argv += ["--net", "ring_merge", "--hazards", "1", "--out", str(tmp_path / "o")]
    proc = run_cli(*argv)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"error: {error}"
    assert not list(tmp_path.iterdir())


def test_run_and_record_take_the_same_options() -> None:
    import typer

    from cosim.cli import app

    commands = typer.main.get_group(app).commands
    run = {p.name: p for p in commands["run"].params}
    record = {p.name: p for p in commands["record"].params}
    after_out = list(run).index("out") + 1
    assert list(record) == [*list(run)[:after_out], "tables", *list(run)[after_out:]]
    for name, option in run.items():
        seen = [(o.opts, o.help, o.default, o.hidden, o.min, o.max) for o in (option, record[name])]
        assert name == "out" or seen[0] == seen[1], name


def test_the_sumo_backends_are_the_simulations() -> None:
    from cosim.cli.choices import SumoBackend
    from cosim.simulation import Backend

    assert [b.value for b in SumoBackend] == list(typing.get_args(Backend))


def test_unknown_network_is_a_one_line_usage_error(tmp_path: Path) -> None:
    proc = run_cli("run", "--net", "atlantis", "--out", str(tmp_path / "o"))
    assert proc.returncode == 2
    err = proc.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "atlantis" in err and "ring_merge" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("<net><edge", "not valid XML"),
        ('<routes><vehicle id="a" depart="0"/></routes>', "not a SUMO network"),
        ('<net><edge id="e"><lane id="e_0" allow="pedestrian"/></edge></net>', "no lane"),
    ],
)
def test_malformed_network_is_a_clear_error(tmp_path: Path, content: str, problem: str) -> None:
    net = tmp_path / "bad.net.xml"
    net.write_text(content)
    proc = run_cli("run", "--net", str(net), "--out", str(tmp_path / "o"))
    assert proc.returncode == 1
    assert problem in proc.stderr and str(net) in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


def test_missing_network_file(tmp_path: Path) -> None:
    proc = run_cli("run", "--net", str(tmp_path / "nope.net.xml"))
    assert proc.returncode == 1 and "no such network file" in proc.stderr


def test_brackets_in_a_path_or_a_help_text_are_printed_not_read_as_markup(
    tmp_path: Path,
) -> None:
    # Rich reads "[...]" as a style tag and drops it: the path in an error, and defaults
    # written in a help text, vanished.
    missing = tmp_path / "[draft]" / "nope.net.xml"
    proc = run_cli("run", "--net", str(missing))
    assert proc.returncode == 1 and str(missing) in proc.stderr
    proc = run_cli("dataset", "--help")
    assert proc.returncode == 0 and "local: 2" in proc.stdout


def test_non_empty_output_is_refused_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    keep = out / "notes.txt"
    keep.write_text("mine")
    proc = run_cli("run", "--net", "highway_merge", "--duration", "2", "--out", str(out))
    assert proc.returncode == 2 and "not empty" in proc.stderr
    proc = run_cli(
        "run", "--net", "highway_merge", "--duration", "2", "--out", str(out), "--overwrite"
    )
    assert proc.returncode == 0, proc.stderr
    assert keep.read_text() == "mine"  # --overwrite replaces run files only
    assert (out / "trajectories.parquet").exists()


def test_user_network_gets_generated_traffic(tmp_path: Path) -> None:
    net = ROOT / "sumo_nets" / "curved_road" / "curved_road.net.xml"
    copy = tmp_path / "mine.net.xml"
    copy.write_bytes(net.read_bytes())
    out = tmp_path / "o"
    proc = run_cli("run", "--net", str(copy), "--duration", "60", "--seed", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert (out / "mine.generated.rou.xml").exists()
    doc = json.loads((out / "run.json").read_text())
    assert doc["net"] == "mine" and doc["summary"]["vehicles_seen"] > 0
    assert pq.read_metadata(out / "trajectories.parquet").num_rows > 0


@pytest.mark.slow
def test_ctrl_c_closes_sumo_and_keeps_valid_files(tmp_path: Path) -> None:
    out = tmp_path / "o"
    proc = popen_cosim("run", "--net", "ring_merge", "--duration", "3000", "--out", str(out),
                       sig=signal.SIGINT)  # fmt: skip
    # Interrupt once rows are being written (the first batch of the trajectories file is on
    # disk), not after a fixed time: on a busy machine the start alone can take seconds.
    # The run is written in .o.PID.tmp beside OUT; past the magic bytes:
    wait_for_file(tmp_path, ".o.*.tmp/.trajectories.parquet.*.tmp", 1000, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    doc = json.loads((out / "run.json").read_text())
    assert doc["summary"]["interrupted"] is True
    assert 0 < doc["summary"]["simulated_time"] < 3000
    table = pq.read_table(out / "trajectories.parquet")  # a complete, valid file
    assert table.num_rows == doc["summary"]["rows"] > 0
    assert not list(out.glob(".*.tmp"))


@pytest.mark.parametrize("command", ["run", "record"])
def test_sigterm_stops_a_hazard_run_as_ctrl_c_does(tmp_path: Path, command: str) -> None:
    out = tmp_path / "o"
    rrd = tmp_path / "events.rrd"
    where = ["--out", str(out)] if command == "run" else ["--out", str(rrd), "--tables", str(out)]
    proc = popen_cosim(command, "--net", "ring_merge", "--hazards", "50", "--predictor", "cv",
                       *where)  # fmt: skip
    # Stop once the first event's window is in the tracks file (a row group written).
    wait_for_file(tmp_path, ".o.*.tmp/.tracks.parquet.*.tmp", 1000, proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143, err
    assert "Traceback" not in err and "stopped by SIGTERM" in err, err
    doc = json.loads((out / "run.json").read_text())
    assert doc["summary"]["interrupted"] is True
    events = pq.read_table(out / "events.parquet")
    assert 1 <= events.num_rows == doc["summary"]["events"] < 50
    tracks = pq.read_table(out / "tracks.parquet")  # complete, valid files
    assert set(tracks["event_id"].to_pylist()) == set(events["event_id"].to_pylist())
    assert not list(out.glob(".*.tmp"))
    if command == "record":
        assert [p.name for p in tmp_path.iterdir() if p.is_file()] == ["events.rrd"]
        check = run_cli("view", "--check", str(rrd))
        assert check.returncode == 0 and "a complete Rerun recording" in check.stdout, check


@pytest.mark.slow
def test_train_command_writes_checkpoints(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    proc = run_cli(
        "run", "--net", "urban_intersection", "--hazards", "6", "--seed", "1",
        "--predictor", "none", "--out", str(run_dir),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "model"
    proc = run_cli(
        "train", "--data", str(run_dir), "--out", str(out), "--model", "gru", "--epochs", "1",
        "--batch-size", "4", "--set", "rnn_hidden=32", "--patience", "3",
        "--cache", str(tmp_path / "cache"),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "best epoch 1" in proc.stdout
    # The samples cached where --cache says, nothing written into the data folder.
    assert list((tmp_path / "cache").glob("*.npz")) and not (run_dir / ".predictor_cache").exists()
    assert json.loads((out / "best.json").read_text())["meta"]["args"]["patience"] == 3
    assert json.loads((out / "best.json").read_text())["config"]["rnn_hidden"] == 32
    for name in ("best.json", "best.safetensors", "last.json", "last.optimizer.safetensors"):
        assert (out / name).is_file(), name
    proc = run_cli("train", "--data", str(tmp_path / "nothing"), "--out", str(out))
    assert proc.returncode == 2 and "no such dataset" in proc.stderr


@pytest.mark.parametrize(
    ("override", "problem"),
    [
        ("rse", "expected KEY=VALUE"),
        ("rse=maybe", "ModelConfig.rse must be true or false, got 'maybe'"),
        ("risk_levels=[300,1200]", "risk_levels must lie in [0, 999]"),
        ("wings=2", "unexpected keyword argument 'wings'"),
    ],
)
def test_train_overrides_are_checked_before_training(
    tmp_path: Path, override: str, problem: str
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    proc = run_cli("train", "--data", str(run), "--out", str(tmp_path / "m"), "--set", override)
    assert proc.returncode == 2 and problem in proc.stderr, proc.stderr
    assert not (tmp_path / "m").exists()
