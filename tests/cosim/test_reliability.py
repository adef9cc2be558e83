"""Nothing lost, nothing mislabelled (issue 22): real `cosim` processes, real signals.

Reruns that would mix data are refused with one line; outputs are replaced only by complete
ones; one writer per output folder; sizes that cannot fit are refused before simulating; every
failure is one `error:` line and leaves no temporary behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import tomllib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from cosim import nets
from cosim.output_folder import OutputError, OutputFolder, exchange, lock_path
from predictor.contract.files import LockedError, exclusive_lock
from predictor.contract.manifest import CLOCK_FIELDS, run_json_sha256
from tests.conftest import (
    ROOT,
    cli_made,
    default_disposition,
    popen_cosim,
    run_cli,
    tmpfs,
    wait_for_file,
)

DS_ARGS = ["--nets", "ring_merge,highway_merge", "--events", "2", "--events-per-shard", "1"]


def tree_digest(folder: Path) -> dict[str, str]:
    """sha256 of every file under `folder`, by relative path (hidden ones included).

    A dataset's `.lock` is left out: each build that takes it writes its pid there.
    """
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != ".lock"
    }


def error_lines(stderr: str) -> list[str]:
    """The non-empty lines of stderr."""
    return [line for line in stderr.splitlines() if line.strip()]


def one_error(proc: subprocess.CompletedProcess[str], code: int) -> str:
    """The single `error:` line of a failed command, checked: exit `code`, nothing else."""
    lines = error_lines(proc.stderr)
    print(f"[exit {proc.returncode}] {proc.stderr.strip()}")  # for docs/reliability.md's table
    assert proc.returncode == code, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished 2-shard dataset (1 event each on ring_merge and highway_merge)."""
    return cli_made(tmp_path_factory, "ds", "dataset", *DS_ARGS, "--workers", "2")


@pytest.fixture(scope="module")
def a_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished `cosim run --hazards 3` on ring_merge (events 0 and 1 train, 2 val)."""
    return cli_made(tmp_path_factory, "run", "run", "--net", "ring_merge", "--hazards", "3",
                    "--predictor", "none")  # fmt: skip


# --- a dataset folder remembers its options -------------------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize(
    ("other", "named"),
    [
        (["--nets", "rural_merge", "--holdout-net", "rural_merge"],
         ["--nets ring_merge,highway_merge, not rural_merge",
          "--holdout-net none, not rural_merge"]),
        (["--seed", "3"], ["--seed 0, not 3"]),
        (["--targets", "2"], ["--targets 8, not 2"]),
        (["--events-per-shard", "2"], ["--events-per-shard 1, not 2"]),
        (["--drivers", "v2"], ["--drivers v3, not v2"]),
    ],
)  # fmt: skip
def test_a_rerun_with_other_options_is_refused_naming_the_difference(
    dataset: Path, other: list[str], named: list[str]
) -> None:
    before = tree_digest(dataset)
    args = dict(zip(DS_ARGS[::2], DS_ARGS[1::2], strict=True))
    args.update(dict(zip(other[::2], other[1::2], strict=True)))
    proc = run_cli("dataset", "--out", str(dataset), *[x for kv in args.items() for x in kv])
    line = one_error(proc, 1)
    assert all(n in line for n in named), line
    assert tree_digest(dataset) == before  # nothing removed, nothing simulated


@pytest.mark.slow
def test_a_folder_without_dataset_json_is_checked_by_its_manifest_and_shards(
    dataset: Path, tmp_path: Path
) -> None:
    old = tmp_path / "old"
    shutil.copytree(dataset, old)
    (old / "dataset.json").unlink()  # as built before this change: the manifest only
    proc = run_cli("dataset", "--out", str(old), *DS_ARGS, "--seed", "5")
    assert "--seed 0, not 5" in one_error(proc, 1)
    (old / "manifest.json").unlink()  # as killed before this change: the shards only
    proc = run_cli("dataset", "--out", str(old), *DS_ARGS, "--seed", "5")
    line = one_error(proc, 1)
    assert "shard_0000: made with seed 0, not 50000" in line, line
    # Its own options finish it, without simulating anything, and record them from now on.
    proc = run_cli("dataset", "--out", str(old), *DS_ARGS)
    assert proc.returncode == 0, proc.stderr
    assert tree_digest(old / "shard_0000") == tree_digest(dataset / "shard_0000")
    assert json.loads((old / "dataset.json").read_text())["seed"] == 0


@pytest.mark.slow
def test_fewer_events_are_refused_and_the_same_command_finishes_an_interrupted_build(
    dataset: Path, tmp_path: Path
) -> None:
    d = tmp_path / "d"
    shutil.copytree(dataset, d)
    proc = run_cli("dataset", "--out", str(d), *DS_ARGS[:2], "--events", "1",
                   "--events-per-shard", "1")  # fmt: skip
    assert "shard_0001" in one_error(proc, 1)
    shutil.rmtree(d / "shard_0001")  # interrupted: one shard missing, no manifest
    (d / "manifest.json").unlink()
    proc = run_cli("dataset", "--out", str(d), *DS_ARGS, "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    ours, theirs = (json.loads((f / "manifest.json").read_text()) for f in (d, dataset))
    assert ours["split"] == theirs["split"]
    # Same content, same checksums: run.json's clock fields are not hashed.
    assert [s["files"] for s in ours["shards"]] == [s["files"] for s in theirs["shards"]]
    a, b = (f / "shard_0001" / "run.json" for f in (d, dataset))
    assert a.read_bytes() != b.read_bytes()  # the wall times differ


def test_run_json_checksum_leaves_out_the_clock_only(tmp_path: Path) -> None:
    summary = {"events": 3, "wall_time": 1.5, "cpu_time": 1.2, "real_time_factor": 9.0,
               "events_per_hour": 7.0}  # fmt: skip
    doc: dict[str, Any] = {"net": "n", "config": {"seed": 1}, "summary": summary}
    a, b, c = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "c.json"
    a.write_text(json.dumps(doc))
    clocked = {**doc, "summary": {**doc["summary"], **{k: 99.0 for k in CLOCK_FIELDS}}}
    b.write_text(json.dumps(clocked, indent=2))
    c.write_text(json.dumps({**doc, "summary": {**doc["summary"], "events": 4}}))
    assert run_json_sha256(a) == run_json_sha256(b) != run_json_sha256(c)


# --- outputs replaced only by complete ones -------------------------------------------------


@pytest.mark.slow
def test_a_failed_overwrite_leaves_the_earlier_run_whole(a_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    shutil.copytree(a_run, out)
    before = tree_digest(out)
    proc = run_cli("run", "--net", "ring_merge", "--hazards", "1", "--predictor", "none",
                   "--out", str(out))  # fmt: skip
    assert "folder is not empty (use --overwrite" in one_error(proc, 2)
    bad = tmp_path / "bad.rou.xml"  # a route over an edge the network does not have
    bad.write_text('<routes><route id="r" edges="nowhere"/>'
                   '<vehicle id="v" route="r" depart="0"/></routes>')  # fmt: skip
    proc = run_cli("run", "--net", "ring_merge", "--routes", str(bad), "--duration", "5",
                   "--out", str(out), "--overwrite")  # fmt: skip
    line = one_error(proc, 1)
    assert f"{bad}: SUMO would not start" in line, line  # the routes' fault, not the network's
    assert tree_digest(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.rou.xml", "run"]


@pytest.mark.slow
def test_a_killed_overwrite_leaves_the_earlier_run_and_the_next_run_cleans_up(
    a_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "run"
    shutil.copytree(a_run, out)
    before = tree_digest(out)
    proc = popen_cosim("run", "--net", "ring_merge", "--duration", "3000", "--out", str(out),
                       "--overwrite")  # fmt: skip
    wait_for_file(tmp_path, ".run.*.tmp/.trajectories.parquet.*.tmp", 1000, proc)
    # Meanwhile a second writer of the same folder is refused, naming the first.
    rival = run_cli("run", "--net", "ring_merge", "--duration", "1", "--out", str(out),
                    "--overwrite")  # fmt: skip
    assert f"another cosim run (pid {proc.pid}) is writing it" in one_error(rival, 2)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert tree_digest(out) == before  # the earlier run, whole
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == sorted([".run.lock", f".run.{proc.pid}.tmp", "run"])  # what SIGKILL leaves
    # The dead writer's lock does not block; its temporary is removed by the next run.
    again = run_cli("run", "--net", "ring_merge", "--duration", "2", "--out", str(out),
                    "--overwrite")  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]
    assert sorted(p.name for p in out.iterdir()) == ["lanes.parquet", "run.json",
                                                     "trajectories.parquet"]  # fmt: skip
    assert json.loads((out / "run.json").read_text())["summary"]["simulated_time"] == 2.0


@pytest.mark.slow
def test_sigterm_in_heavy_steps_stops_the_run_after_the_step(tmp_path: Path) -> None:
    # highway_merge at --scale 3000 for 40 s: 2,750 vehicles a second of demand and about
    # 110,000 left waiting by the end, within the bounds (`cosim.bounds.MAX_QUEUED`); SUMO's
    # steps take some hundredths of a second, and its insertion queue grows.
    out = tmp_path / "o"
    proc = popen_cosim("run", "--net", "highway_merge", "--scale", "3000", "--duration", "40",
                       "--out", str(out))  # fmt: skip
    wait_for_file(tmp_path, ".o.*.tmp/lanes.parquet", proc=proc)  # SUMO starts next
    time.sleep(5.0)  # into the heavy steps
    t0 = time.perf_counter()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    took = time.perf_counter() - t0
    assert proc.returncode == 143, err
    doc = json.loads((out / "run.json").read_text())
    assert doc["summary"]["interrupted"] is True and doc["summary"]["simulated_time"] < 40
    # The loop stops after the step it is in (a tenth of a second or so); SUMO's close, which
    # frees its queue of waiting vehicles, the files' end and the exit follow (Python's own
    # teardown skipped: `cosim.cli.common.quick_exit`): 0.3-1.3 s here, on a shared machine.
    print(f"SIGTERM to exit: {took:.2f} s at {doc['summary']['simulated_time']:.1f} s simulated")
    assert took < 2.0, took


# --- one writer per output ------------------------------------------------------------------


def test_the_lock_refuses_a_live_holder_and_not_a_dead_one(tmp_path: Path) -> None:
    lock = tmp_path / ".x.lock"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from pathlib import Path; "
         "from predictor.contract.files import exclusive_lock\n"
         f"with exclusive_lock(Path({str(lock)!r}), 'x', 'cosim test'):\n"
         "    print('held', flush=True); time.sleep(60)"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
    refused = rf"x: another cosim test \(pid {holder.pid}\)"
    with pytest.raises(LockedError, match=refused), exclusive_lock(lock, "x", "cosim test"):
        pass
    holder.kill()
    holder.wait()
    assert lock.exists()  # a SIGKILL leaves the file; the kernel released the lock
    with exclusive_lock(lock, "x", "cosim test"):
        assert lock.read_text().split()[0] != str(holder.pid)
    assert not lock.exists()


def test_output_folder_publishes_whole_or_leaves_the_earlier_one(tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "run.json").write_text("old")
    ours = ("a run", lambda p: (p / "run.json").is_file())
    with pytest.raises(OutputError, match="use --overwrite"):
        OutputFolder(out, False, ours, "cosim test").__enter__()
    with pytest.raises(RuntimeError), OutputFolder(out, True, ours, "cosim test") as f:
        (f.tmp / "run.json").write_text("new")
        raise RuntimeError("failed midway")
    assert (out / "run.json").read_text() == "old"
    with OutputFolder(out, True, ours, "cosim test") as f:
        (f.tmp / "run.json").write_text("new")
        f.publish()
    assert (out / "run.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]
    assert not lock_path(out).exists()
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    (a / "x").write_text("a")
    exchange(a, b)
    assert (b / "x").read_text() == "a" and not (a / "x").exists()


# --- bounds checked before simulating -------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["run", "--net", "highway_merge", "--duration", "30", "--scale", "100000"],
         "91,667 vehicles a second"),
        (["run", "--net", "highway_merge", "--duration", "30", "--scale", "1e300"],
         "vehicles a second"),
        (["run", "--net", "highway_merge", "--duration", "inf"], "--duration inf: at most"),
        (["run", "--net", "highway_merge", "--scale", "3000", "--duration", "86400"],
         "a stop signal would wait about"),
        (["run", "--net", "highway_merge", "--scale", "3000", "--duration", "600"],
         "1,649,451 vehicles beyond what its roads carry at --scale 1, more than 112,044"),
        (["run", "--net", "highway_merge", "--scale", "3300", "--duration", "10"],
         "more than 3,000"),
        (["run", "--net", "ring_merge", "--hazards", "100000000000"], "TB (80 kB an event)"),
        (["dataset", "--events", "100000000000"], "TB (80 kB an event)"),
    ],
)  # fmt: skip
def test_sizes_that_cannot_fit_are_refused_at_once(
    tmp_path: Path, args: list[str], says: str
) -> None:
    t0 = time.perf_counter()
    proc = run_cli(*args, "--out", str(tmp_path / "o"))
    assert says in one_error(proc, 2)
    assert not list(tmp_path.iterdir())  # nothing written
    assert time.perf_counter() - t0 < 30  # refused, not simulated


def test_the_memory_of_a_queue_is_checked_against_what_is_available(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from cosim import bounds

    routes = nets.bundled("highway_merge").route_files
    # 2,749 vehicles a second beyond --scale 1 for 40 s: 109,963 waiting, within MAX_QUEUED;
    # about 352 MB of memory, refused where only 600 MB is available (half may be planned).
    bounds.check_run("highway_merge", routes, 3000, 40, None, tmp_path)
    monkeypatch.setattr(bounds, "memory_available", lambda: 600_000_000)
    with pytest.raises(bounds.BoundsError, match="about 352 MB of memory; 600 MB is available"):
        bounds.check_run("highway_merge", routes, 3000, 40, None, tmp_path)


def test_demand_of_the_bundled_nets_is_read_from_their_flows() -> None:
    from cosim.bounds import demand_rate

    rate = demand_rate(nets.bundled("highway_merge").route_files)
    assert rate == pytest.approx(0.75 + 1 / 6)  # its two flows, period exp(0.75), exp(1/6)


# --- one error line, no traceback -----------------------------------------------------------


@pytest.mark.slow
@pytest.mark.timeout(900)  # several trainings: torch loads each time
def test_training_refuses_to_overwrite_or_resume_on_other_data(a_run: Path, tmp_path: Path) -> None:
    model = tmp_path / "m"
    args = ["--model", "gru", "--epochs", "1", "--batch-size", "4", "--set", "rnn_hidden=8"]
    trained = run_cli("train", "--data", str(a_run), "--out", str(model), *args)
    assert trained.returncode == 0, trained.stderr
    before = tree_digest(model)
    proc = run_cli("train", "--data", str(a_run), "--out", str(model), *args)
    assert "holds a training (use --resume" in one_error(proc, 2)
    other = tmp_path / "other"
    shutil.copytree(a_run, other)
    proc = run_cli("train", "--data", str(other), "--out", str(model), *args, "--resume")
    assert f"trained on {a_run}, not {other}" in one_error(proc, 1)
    proc = run_cli("train", "--data", str(a_run), "--out", str(model), *args, "--lr", "1e300")
    assert "--lr 1e+300" in one_error(proc, 2)
    assert tree_digest(model) == before
    # --overwrite trains beside it; a second training is refused meanwhile; stopped, the new
    # one is dropped and the old one stays; complete, it replaces the old one.
    longer = [*args[:2], "--epochs", "1000", *args[4:]]
    first = popen_cosim("train", "--data", str(a_run), "--out", str(model), *longer,
                        "--overwrite")  # fmt: skip
    # Its first epoch saved (torch's import and an epoch: a minute or two on a busy machine).
    wait_for_file(tmp_path, ".m.*.tmp/last.json", proc=first, timeout=600)
    proc = run_cli("train", "--data", str(a_run), "--out", str(model), *args, "--resume")
    assert f"another cosim train (pid {first.pid}) is writing it" in one_error(proc, 2)
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate(timeout=60)
    assert first.returncode == 143, err
    # The last line (a stop draws its progress bar first, as a training's always has).
    assert error_lines(err)[-1] == (f"stopped by SIGTERM: the new training was not complete: "
                                    f"{model} is as it was")  # fmt: skip
    assert "Traceback" not in err
    assert tree_digest(model) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m", "other"]
    proc = run_cli("train", "--data", str(a_run), "--out", str(model), *args, "--seed", "1",
                   "--overwrite")  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert tree_digest(model) != before
    assert json.loads((model / "last.json").read_text())["meta"]["args"]["seed"] == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m", "other"]


@pytest.fixture
def tiny_disk(tmp_path: Path) -> Iterator[Path]:
    """A 256 kB tmpfs (root only: the test skips elsewhere)."""
    yield from tmpfs(tmp_path / "disk", "256k")


def fill(disk: Path, leave: int) -> None:
    """Fill the file system of `disk` but `leave` bytes (about: whole blocks)."""
    free = os.statvfs(disk).f_bavail * os.statvfs(disk).f_frsize
    (disk / "filler").write_bytes(b"\0" * max(free - leave, 0))


@pytest.mark.slow
@pytest.mark.timeout(900)  # several trainings: torch loads each time
def test_a_full_disk_in_train_and_evaluate_is_one_line_and_leaves_nothing(
    a_run: Path, tiny_disk: Path
) -> None:
    fill(tiny_disk, 8_192)
    model = tiny_disk / "m"
    proc = run_cli("train", "--data", str(a_run), "--out", str(model), "--model", "gru",
                   "--epochs", "1", "--batch-size", "4", "--set", "rnn_hidden=64")  # fmt: skip
    line = one_error(proc, 1)
    assert "could not write the checkpoints" in line and "No space left" in line, line
    assert not [p for p in model.rglob("*") if p.name.startswith(".")]  # no .epoch.tmp
    cache = tiny_disk.parent / "cache"
    proc = run_cli("evaluate", "--data", str(a_run), "--models", "cv", "--split", "train",
                   "--out", str(tiny_disk / "e"), "--cache", str(cache))  # fmt: skip
    line = one_error(proc, 1)
    assert "could not write the evaluation" in line and "No space left" in line, line
    assert sorted(p.name for p in tiny_disk.iterdir()) == ["filler", "m"]


@pytest.mark.slow
def test_overwrite_on_a_read_only_file_system_is_refused_before_simulating(
    a_run: Path, tiny_disk: Path
) -> None:
    out = tiny_disk / "run"
    out.mkdir()
    (out / "run.json").write_text("{}")
    ro = subprocess.run(["mount", "-o", "remount,ro", str(tiny_disk)], check=False)
    assert ro.returncode == 0
    proc = run_cli("run", "--net", "ring_merge", "--duration", "2", "--out", str(out),
                   "--overwrite")  # fmt: skip
    assert "Read-only file system" in one_error(proc, 2) or "not writable" in proc.stderr
    assert (out / "run.json").read_text() == "{}"


def catches(pid: int, signum: int) -> bool:
    """Whether process `pid` has a handler for `signum` (Linux: /proc/PID/status SigCgt)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("SigCgt:"):
            return bool(int(line.split()[1], 16) >> (signum - 1) & 1)
    return False


# pip's wrapper of a `[project.scripts]` entry point: the installed `cosim` command
# (`PipScriptMaker.script_template`, pip/_internal/operations/install/wheel.py).
CONSOLE_SCRIPT = """import sys
from {module} import {func}
if __name__ == '__main__':
    sys.argv[0] = sys.argv[0].removesuffix('.exe')
    sys.exit({func}())
"""


def console_script(folder: Path) -> Path:
    """The `cosim` script pip installs from this checkout's pyproject.toml, in `folder`."""
    entry = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]["cosim"]
    module, func = entry.split(":")
    script = folder / "cosim"
    script.write_text(f"#!{sys.executable}\n" + CONSOLE_SCRIPT.format(module=module, func=func))
    script.chmod(0o755)
    return script


def entry_points(folder: Path) -> dict[str, list[str]]:
    """The two ways the command starts: `python -m cosim` and the installed script."""
    return {"python -m cosim": [sys.executable, "-m", "cosim"],
            "cosim script": [str(console_script(folder))]}  # fmt: skip


def signalled(cmd: list[str], sig: int, after: float = 0.0) -> subprocess.CompletedProcess[str]:
    """`cmd nets`, sent `sig` `after` s once `cosim`'s first line has run (its handler is set).

    Python catches no SIGTERM of its own: once SIGTERM is caught, `cosim.__main__.main` has
    begun, and the command line (typer, rich: 0.3-1 s here) is still loading. Before it,
    Python itself starts (docs/reliability.md: what a Ctrl-C does there).
    """
    proc = subprocess.Popen(
        [*cmd, "nets"], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},  # this checkout, not an installed one
        preexec_fn=lambda: default_disposition(sig),
    )  # fmt: skip
    deadline = time.time() + 30
    while proc.poll() is None and not catches(proc.pid, signal.SIGTERM):
        assert time.time() < deadline
        time.sleep(0.001)
    time.sleep(after)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_stop_while_the_command_line_loads_is_one_line(tmp_path: Path, sig: int) -> None:
    for name, cmd in entry_points(tmp_path).items():
        proc = signalled(cmd, sig)
        print(f"{name}: [exit {proc.returncode}] {proc.stderr.strip()}")
        # 0: a fast machine had finished; otherwise the stop, in one line.
        assert proc.returncode in (0, 128 + sig), (name, proc.stderr)
        assert "Traceback" not in proc.stderr and len(error_lines(proc.stderr)) <= 1, name
        if proc.returncode:
            assert error_lines(proc.stderr) == [
                f"stopped by {signal.Signals(sig).name}: before the command began; nothing written"
            ]


@pytest.mark.slow
def test_ctrl_c_at_any_moment_of_the_start_is_never_a_traceback(tmp_path: Path) -> None:
    # SIGINT from cosim's first line on, through the import of the command line, to the end
    # of `cosim nets`: each is a stop in one line (130) or, sent after it ended, nothing (0).
    seen: dict[str, set[int]] = {}
    for name, cmd in entry_points(tmp_path).items():
        for after in [0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.8, 1.2]:
            proc = signalled(cmd, signal.SIGINT, after)
            if proc.returncode == -signal.SIGINT:
                # Sent as Python finalised a finished command: `_PySignal_Fini` has put the
                # default disposition back, so the signal ends the process itself. The
                # command's output is whole and nothing is said: a stop too late to matter.
                assert proc.stderr == "" and "urban_intersection" in proc.stdout, (name, proc)
                continue
            assert proc.returncode in (130, 0), (name, after, proc.stderr)
            assert "Traceback" not in proc.stderr, (name, after, proc.stderr)
            assert len(error_lines(proc.stderr)) <= 1, (name, after, proc.stderr)
            seen.setdefault(name, set()).add(proc.returncode)
    print(seen)
    assert all(130 in codes for codes in seen.values()), seen  # the start was hit
