"""`cosim dataset` (3 shards of 1 event) SIGKILLed for real at chosen and random moments, or
stopped with SIGTERM, then rerun to completion.

Each kill is a real SIGKILL of the real command: at a moment the test chooses from outside (a
shard half simulated), or from inside, by a `python -c` wrapper of the real command line that
kills itself at an exact point (right after a shard's rename, halfway through the manifest).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from cosim.dataset import shard_problem
from predictor.contract.files import file_sha256
from predictor.contract.manifest import CHECKSUMS, SHARD_FILES, shard_file_sha256
from tests.conftest import ROOT, cli_made, popen_cosim, run_cli, wait_for_file

ARGS = ["--nets", "highway_merge", "--events", "3", "--events-per-shard", "1", "--seed", "3"]
TABLES = ("events.parquet", "tracks.parquet", "lanes.parquet")

KILLING_CLI = """
import json, os, signal, sys
import cosim.dataset.builder as d
import cosim.dataset.shards as shards
from cosim.cli import main

point = sys.argv.pop(1)
if point == "after_rename":
    run_shard = shards.run_shard

    def run_shard_then_die(*args, **kwargs):
        run_shard(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGKILL)

    shards.run_shard = run_shard_then_die
elif point == "in_manifest":
    write = d.write_json_atomic

    def die_halfway(path, doc, **kwargs):
        if path.name != "manifest.json":
            return write(path, doc, **kwargs)
        text = json.dumps(doc, indent=1)
        path.with_name(f".{path.name}.{os.getpid()}.tmp").write_text(text[: len(text) // 2])
        os.kill(os.getpid(), signal.SIGKILL)

    d.write_json_atomic = die_halfway
sys.argv[0] = "cosim"
main()
"""


def killed_at(point: str, out: Path) -> subprocess.CompletedProcess[str]:
    """Run `cosim dataset` that SIGKILLs itself at `point`."""
    return subprocess.run(
        [sys.executable, "-c", KILLING_CLI, point, "dataset", "--out", str(out), *ARGS,
         "--workers", "1"],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip


def processes_mentioning(text: str) -> list[int]:
    """Pids of live processes whose command line contains `text`."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and text in (proc / "cmdline").read_text():
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same dataset built without interruption, with two workers."""
    return cli_made(tmp_path_factory, "ds", "dataset", *ARGS, "--workers", "2")


@pytest.mark.slow
def test_killed_at_every_kind_of_moment_then_finished(reference: Path, tmp_path: Path) -> None:
    out = tmp_path / "ds"

    # 1. Killed right after the first shard's rename: the shard is complete, nothing else is.
    proc = killed_at("after_rename", out)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert (out / "shard_0000" / CHECKSUMS).is_file()
    assert not (out / "manifest.json").exists()

    # 2. Killed from outside at a random moment while the second shard is being simulated;
    # meanwhile a second build of the same folder is refused.
    build = subprocess.Popen(
        [sys.executable, "-m", "cosim", "dataset", "--out", str(out), *ARGS, "--workers", "1"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    wait_for_file(out, "..shard_0001.tmp.*.tmp/lanes.parquet")
    rival = run_cli("dataset", "--out", str(out), *ARGS)
    assert rival.returncode == 1 and "another cosim dataset" in rival.stderr, rival.stderr
    delay = random.uniform(0.0, 2.0)
    time.sleep(delay)
    build.send_signal(signal.SIGKILL)
    build.communicate(timeout=30)
    assert not (out / "shard_0001").exists() or (out / "shard_0001" / CHECKSUMS).is_file()
    deadline = time.time() + 1.0  # the kernel kills them with their parent, at once
    while processes_mentioning(str(out)) and time.time() < deadline:
        time.sleep(0.1)
    assert not processes_mentioning(str(out)), f"a shard run outlived its build (kill {delay}s)"

    # 3. A complete shard corrupted on disk is found out and redone.
    tracks = out / "shard_0000" / "tracks.parquet"
    data = bytearray(tracks.read_bytes())
    data[len(data) // 2] ^= 0xFF
    tracks.write_bytes(bytes(data))

    # 4. Killed halfway through writing the manifest.
    proc = killed_at("in_manifest", out)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert "tracks.parquet no longer match" in proc.stderr
    assert not (out / "manifest.json").exists() and list(out.glob(".manifest.json.*.tmp"))

    # 5. The last rerun only writes the manifest: the dataset is the uninterrupted one.
    proc = run_cli("dataset", "--out", str(out), *ARGS, "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert_same_dataset(out, reference)


def assert_same_dataset(out: Path, reference: Path) -> None:
    """`out` is finished, verified, with no leftover, and holds `reference`'s shards and split."""
    assert not list(out.glob(".*.tmp")), "leftovers of the interrupted builds"
    m = json.loads((out / "manifest.json").read_text())
    ids: list[int] = []
    for shard in m["shards"]:
        folder = out / shard["path"]
        assert set(shard["files"]) == set(SHARD_FILES)
        for name, digest in shard["files"].items():
            assert shard_file_sha256(folder, name) == digest, (folder, name)
        ids += pq.read_table(folder / "events.parquet")["event_id"].to_pylist()
        for name in TABLES:  # content, not bytes: Parquet metadata may differ
            assert pq.read_table(folder / name).equals(
                pq.read_table(reference / shard["path"] / name)
            ), (shard["path"], name)
    assert len(ids) == 3 == len(set(ids))
    assert m["split"] == json.loads((reference / "manifest.json").read_text())["split"]


@pytest.mark.slow
def test_sigterm_stops_the_shard_runs_keeps_complete_shards_and_a_rerun_finishes(
    reference: Path, tmp_path: Path
) -> None:
    out = tmp_path / "ds"
    build = popen_cosim("dataset", "--out", str(out), *ARGS, "--workers", "1")
    wait_for_file(out, "..shard_0001.tmp.*.tmp/lanes.parquet")  # shard 0 done, shard 1 simulating
    time.sleep(random.uniform(0.0, 0.3))
    build.send_signal(signal.SIGTERM)  # to the build only, as `kill PID` does
    _, err = build.communicate(timeout=60)
    assert build.returncode == 143, err
    # Shard 1 of one event can finish before the signal on a free core (under a second): then
    # it is kept complete too. Either way only complete shards stay.
    kept = [f"shard_{i:04d}" for i in range(2) if (out / f"shard_{i:04d}").is_dir()]
    assert kept in (["shard_0000"], ["shard_0000", "shard_0001"]), sorted(os.listdir(out))
    assert "Traceback" not in err and f"stopped by SIGTERM: {len(kept)} complete shards kept" in err
    # The build stopped its shard run before exiting: nothing runs on, nothing half-written.
    assert not processes_mentioning(str(out)), "a shard run outlived its build"
    assert sorted(p.name for p in out.iterdir()) == [".lock", "dataset.json", *kept]
    assert all(shard_problem(out / name) is None for name in kept)

    proc = run_cli("dataset", "--out", str(out), *ARGS, "--workers", "1")
    assert proc.returncode == 0, proc.stderr
    assert "simulating it again" not in proc.stderr  # the kept shard was intact
    assert_same_dataset(out, reference)


def test_a_missing_or_foreign_checksum_file_means_the_shard_is_redone(tmp_path: Path) -> None:
    folder = tmp_path / "shard_0000"
    folder.mkdir()
    for name in SHARD_FILES:
        (folder / name).write_text("{}")
    assert "missing checksums.json" in str(shard_problem(folder))
    (folder / CHECKSUMS).write_text("not json")
    assert "unreadable" in str(shard_problem(folder))
    run = {"summary": {"events": 2}, "config": {"hazards": 2}}
    (folder / "run.json").write_text(json.dumps(run))
    (folder / CHECKSUMS).write_text(json.dumps({n: "0" * 64 for n in SHARD_FILES}))
    assert "no longer match" in str(shard_problem(folder))
    (folder / CHECKSUMS).write_text(json.dumps({n: file_sha256(folder / n) for n in SHARD_FILES}))
    assert shard_problem(folder) is None
    run["summary"]["events"] = 1
    (folder / "run.json").write_text(json.dumps(run))
    (folder / CHECKSUMS).write_text(json.dumps({n: file_sha256(folder / n) for n in SHARD_FILES}))
    assert "1 of 2 events" in str(shard_problem(folder))
    assert os.listdir(folder)  # nothing was removed: shard_problem only looks
