"""Bad input on purpose: networks SUMO cannot use, a disk that fills up, files that fail to write,
recordings cut short or foreign, and no code path that unpickles. Each: a one-line error naming
the file, a non-zero exit, and nothing else touched."""

from __future__ import annotations

import ast
import hashlib
import json
import os
import resource
import signal
import subprocess
import sys
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from pathlib import Path

import pyarrow as pa
import pytest

from cosim.bounds import BoundsError
from cosim.dataset import DatasetConfig, DatasetError, build, shard_problem
from predictor.contract.tables import EVENTS, AtomicParquetWriter
from tests.conftest import ROOT, cli_made, run_cli, tmpfs, wait_for_file

SOURCES = ("cosim", "predictor", "risk", "tools")
"""The packages whose code runs on users' files (the tests make pickles on purpose)."""
PICKLING_MODULES = {"pickle", "cPickle", "_pickle", "dill", "cloudpickle", "joblib", "shelve"}


def error_line(stderr: str) -> str:
    """The one `error:` line of a failed command (a progress bar may precede it)."""
    lines = [ln for ln in stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def _keyword(call: ast.Call, name: str) -> object:
    for kw in call.keywords:
        if kw.arg == name:
            return kw.value.value if isinstance(kw.value, ast.Constant) else kw.value
    return None


def unpickling(source: str, where: str) -> list[str]:
    """The places in `source` that import a pickling module or load a pickle."""
    problems = []
    for node in ast.walk(ast.parse(source, where)):
        if isinstance(node, ast.Import | ast.ImportFrom):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            names += [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            hit = {n.split(".")[0] for n in names} & PICKLING_MODULES
            if hit:
                problems.append(f"{where}:{node.lineno} imports {', '.join(sorted(hit))}")
        if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
            continue
        owner, name = ast.unparse(node.func.value), node.func.attr
        if owner == "torch" and name == "load" and _keyword(node, "weights_only") is not True:
            problems.append(f"{where}:{node.lineno} torch.load without weights_only=True")
        if owner in ("np", "numpy") and name == "load" and _keyword(node, "allow_pickle"):
            problems.append(f"{where}:{node.lineno} np.load with allow_pickle")
        if name == "read_pickle" or (owner == "torch.jit" and name == "load"):
            problems.append(f"{where}:{node.lineno} {owner}.{name}")
    return problems


def test_no_code_path_deserialises_pickles() -> None:
    problems = []
    for package in SOURCES:
        for path in sorted((ROOT / package).rglob("*.py")):
            problems += unpickling(path.read_text(), str(path.relative_to(ROOT)))
    assert not problems, problems


def test_the_pickle_check_finds_what_it_looks_for() -> None:
    code = (
        "import pickle\nfrom joblib import load\nimport torch\nimport numpy as np\n"
        "torch.load('m.pt')\ntorch.load('m.pt', weights_only=False)\n"
        "torch.load('m.pt', weights_only=True)\nnp.load('a.npy', allow_pickle=True)\n"
        "np.load('a.npz')\n"
    )
    assert [p.split(" ", 1)[0] for p in unpickling(code, "x.py")] == [
        "x.py:1", "x.py:2", "x.py:5", "x.py:6", "x.py:8",
    ]  # fmt: skip


UNKNOWN_NODE_NET = (
    '<net version="1.20"><location netOffset="0,0" convBoundary="0,0,10,0" '
    'origBoundary="0,0,10,0" projParameter="!"/><edge id="e" from="a" to="b">'
    '<lane id="e_0" index="0" speed="10" length="10" shape="0,0 10,0"/></edge>'
    '<junction id="a" type="dead_end" x="0" y="0" incLanes="" intLanes="" shape="0,0"/></net>'
)
"""A network sumolib reads and SUMO refuses: an edge to a junction that does not exist."""


def odd_net(folder: Path, content: str) -> tuple[Path, Path]:
    """`odd.net.xml` holding `content` and `r.rou.xml`, one vehicle on the edge `e`, in `folder`."""
    net = folder / "odd.net.xml"
    net.write_text(content)
    routes = folder / "r.rou.xml"
    routes.write_text('<routes><vehicle id="a" depart="0"><route edges="e"/></vehicle></routes>')
    return net, routes


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        # Valid XML, a <net> with a passenger lane, but not what SUMO's reader accepts.
        ('<net><edge id="e"><lane id="e_0" length="10" shape="0,0 10,0"/></edge></net>',
         "SUMO's reader cannot load this network"),
        # sumolib reads it; SUMO refuses it (an edge to a junction that does not exist).
        (UNKNOWN_NODE_NET, "Unknown to-node 'b'"),
    ],
)  # fmt: skip
@pytest.mark.parametrize("hazards", [[], ["--hazards", "2"]])
def test_a_network_sumo_cannot_use_is_a_one_line_error(
    tmp_path: Path, content: str, problem: str, hazards: list[str]
) -> None:
    net, routes = odd_net(tmp_path, content)
    out = tmp_path / "o"
    proc = run_cli("run", "--net", str(net), "--routes", str(routes), "--duration", "5",
                   *hazards, "--out", str(out))  # fmt: skip
    assert proc.returncode == 1
    line = error_line(proc.stderr)
    assert problem in line and str(net) in line
    assert not out.exists()  # nothing written


def test_a_record_sumo_cannot_start_leaves_no_recording(tmp_path: Path) -> None:
    net, routes = odd_net(tmp_path, UNKNOWN_NODE_NET)
    rrd = tmp_path / "events.rrd"
    proc = run_cli("record", "--net", str(net), "--routes", str(routes), "--duration", "5",
                   "--out", str(rrd))  # fmt: skip
    assert proc.returncode == 1
    assert "Unknown to-node 'b'" in error_line(proc.stderr)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["odd.net.xml", "r.rou.xml"]


def test_a_failed_write_publishes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "events.parquet"
    writer = AtomicParquetWriter(path, EVENTS)

    def full_disk(table: pa.Table) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(writer._writer, "write_table", full_disk)
    row = {f.name: [None] for f in EVENTS}
    row.update(event_id=[1], net=["n"], seed=[0], target_id=["t"], hazard_id=["h"],
               conflict_type=["rear_end"], onset_time=[1.0], collision=[False],
               maneuver=["none"], driver_profile=["average"])  # fmt: skip
    with pytest.raises(OSError, match="No space"):
        writer.write(row)
    writer.close()  # the error is the write's; close removes the half-written file
    assert not path.exists() and not list(tmp_path.iterdir())


def _fsize_limit(limit: int) -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))


@pytest.mark.slow
def test_a_file_size_limit_mid_run_is_a_clear_error(tmp_path: Path) -> None:
    # RLIMIT_FSIZE (no root needed): lanes.parquet (4 kB) fits, tracks.parquet (~190 kB) not.
    # The run is written beside OUT and put in place only when complete: nothing appears.
    out = tmp_path / "o"
    proc = subprocess.run(
        [sys.executable, "-m", "cosim", "run", "--net", "highway_merge", "--hazards", "3",
         "--seed", "2", "--predictor", "none", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
        preexec_fn=lambda: _fsize_limit(50_000),
    )  # fmt: skip
    assert proc.returncode == 1
    line = error_line(proc.stderr)
    assert str(out) in line and "File too large" in line
    assert not out.exists() and not list(tmp_path.iterdir())  # no temporary, no lock left


def free_bytes(folder: Path) -> int:
    """Bytes free on the file system of `folder`."""
    stat = os.statvfs(folder)
    return stat.f_bavail * stat.f_frsize


DISK_DS = ["--nets", "highway_merge", "--events-per-shard", "2", "--workers", "1"]


@pytest.fixture
def disk_for_two_shards(tmp_path: Path) -> Iterator[Path]:
    """A 400 kB tmpfs: two 2-event shards of highway_merge fit (120-150 kB each)."""
    yield from tmpfs(tmp_path / "disk", "400k")


@pytest.mark.slow
def test_the_disk_check_counts_the_whole_build_and_a_rerun_only_what_is_left(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    disk = next(tmpfs(tmp_path / "disk", "300k"))
    try:  # all 6 events are counted (480 kB; the disk has 300), not only the first shard's
        out = disk / "ds"
        proc = run_cli("dataset", "--out", str(out), "--events", "6", *DISK_DS)
        assert "6 events take about 480 kB" in error_line(proc.stderr) and proc.returncode == 2
        assert not out.exists()
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)
    # A rerun counts what is left: the build's own figures, the disk check stopping it.
    out = tmp_path / "ds"
    build(DatasetConfig(("ring_merge",), 1, events_per_shard=1), out, workers=1)
    before = sorted(p.name for p in out.iterdir())
    counted: list[int] = []

    def refuse(events: int, where: Path) -> None:
        counted.append(events)
        raise BoundsError("counted")

    monkeypatch.setattr("cosim.dataset.builder.check_disk", refuse)
    with pytest.raises(BoundsError):
        build(DatasetConfig(("ring_merge",), 3, events_per_shard=1), out, workers=1)
    assert counted == [2]  # before the plan: 3 less the 1 the folder may hold
    monkeypatch.setattr("cosim.dataset.builder.check_disk", lambda e, w: counted.append(e))
    monkeypatch.setattr("cosim.dataset.builder.shard_executor", refuse_to_run)
    with pytest.raises(BoundsError):
        build(DatasetConfig(("ring_merge",), 3, events_per_shard=1), out, workers=1)
    assert counted == [2, 2, 2]  # and, exactly, the 2 shards left to simulate
    assert sorted(p.name for p in out.iterdir()) == before  # nothing simulated or removed


@contextmanager
def refuse_to_run(*args: object) -> Iterator[None]:
    """Stands in for `shard_executor`: the test stops the build before any shard runs."""
    raise BoundsError("stopped before the shards")
    yield


@pytest.mark.slow
def test_a_disk_that_fills_during_a_dataset_keeps_the_shards_before(
    disk_for_two_shards: Path,
) -> None:
    disk, out = disk_for_two_shards, disk_for_two_shards / "ds"
    proc = run_cli("dataset", "--out", str(out), "--events", "2", *DISK_DS)
    assert proc.returncode == 0, proc.stderr
    # Extended to 4 events: the estimate passes (160 kB left); the disk then fills while the
    # second shard's run writes (another writer takes what is free), and the shard fails.
    config = DatasetConfig(("highway_merge",), 4, events_per_shard=2)
    with ThreadPoolExecutor(1) as pool:
        building = pool.submit(build, config, out, workers=1)
        wait_for_file(out, "..shard_0001.tmp.*.tmp/lanes.parquet")
        (disk / "filler").write_bytes(b"\0" * free_bytes(disk))
        with pytest.raises(DatasetError, match=r"shard_0001.*(No space left|kB free)"):
            building.result(timeout=300)
    assert shard_problem(out / "shard_0000") is None  # complete, checksums verified
    assert not (out / "shard_0001").exists()
    # The manifest is still the complete 2-event dataset's: the extension never finished.
    assert json.loads((out / "manifest.json").read_text())["events"] == 2
    assert not list(out.glob(".*.tmp"))  # the failed shard's files are gone: space freed
    assert json.loads((out / "shard_0000" / "run.json").read_text())["summary"]["events"] == 2


@pytest.mark.slow
def test_a_full_disk_during_record_is_one_error_line_and_leaves_no_temporary(
    tmp_path: Path,
) -> None:
    disk = next(tmpfs(tmp_path / "disk", "2m"))
    try:
        (disk / "filler").write_bytes(b"\0" * (free_bytes(disk) - 300_000))
        rrd = disk / "x.rrd"
        proc = run_cli("record", "--net", "ring_merge", "--hazards", "1", "--predictor", "cv",
                       "--out", str(rrd))  # fmt: skip
        print(proc.stderr)  # for docs/reliability.md
        assert proc.returncode == 1, proc.stderr
        assert "Traceback" not in proc.stderr
        last = error_line(proc.stderr)
        assert last.startswith("error: ") and f"{rrd}: could not write the recording" in last
        assert "0 bytes free there" in last
        assert sorted(p.name for p in disk.iterdir()) == ["filler"]  # no temporary
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real `cosim record` of 1 event on ring_merge, constant-velocity predictions."""
    rrd = cli_made(tmp_path_factory, "events.rrd", "record", "--net", "ring_merge",
                   "--hazards", "1", "--predictor", "cv")  # fmt: skip
    assert not list(rrd.parent.glob(".*")), "a temporary left beside the recording"
    return rrd


def test_a_complete_recording_passes_the_check(recording: Path) -> None:
    proc = run_cli("view", "--check", str(recording))
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"{recording}: a complete Rerun recording (cosim/ring_merge")
    assert "a layout embedded" in proc.stdout


PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(200)


@pytest.mark.parametrize(
    ("cut", "problem"),
    [
        ("empty", "empty file (0 bytes), not a Rerun recording"),
        ("2", "truncated: 2 bytes, less than a recording's header"),  # inside RRF2
        ("10", "truncated: 10 bytes, less than a recording's header"),  # inside the header
        ("30", "truncated: it ends at byte 30, inside a message"),  # the first message
        ("half", "inside a message"),  # in the middle of a chunk
        ("-1", "truncated: it ends without the footer"),  # the last byte of the footer
        (
            "flip",
            "damaged or unreadable (Rerun: CRC check failed",
        ),  # a byte of the manifest flipped
        ("png", "not a Rerun recording: it starts with b'\\x89PNG'"),
    ],
)
def test_a_cut_short_or_foreign_recording_is_refused_before_the_viewer(
    recording: Path, tmp_path: Path, cut: str, problem: str
) -> None:
    data = recording.read_bytes()
    bad = tmp_path / "bad.rrd"
    if cut == "png":
        bad.write_bytes(PNG)
    elif cut == "empty":
        bad.write_bytes(b"")
    elif cut == "half":
        bad.write_bytes(data[: len(data) // 2])
    elif cut == "flip":
        flipped = bytearray(data)
        flipped[-60] ^= 0xFF
        bad.write_bytes(bytes(flipped))
    else:
        bad.write_bytes(data[: int(cut)])
    before = hashlib.sha256(bad.read_bytes()).hexdigest()
    proc = run_cli("view", str(bad), timeout=60)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    line = error_line(proc.stderr)
    # Nothing else on stderr: a viewer started would have logged its start-up.
    assert proc.stderr.strip().splitlines() == [line]
    assert line.startswith(f"error: {bad}: ") and problem in line, line
    if cut not in ("empty", "png", "flip"):
        assert "not finished (its writer killed) or an incomplete copy" in line
    assert hashlib.sha256(bad.read_bytes()).hexdigest() == before
    assert [p.name for p in tmp_path.iterdir()] == ["bad.rrd"]  # nothing written beside it


def test_a_missing_recording_or_a_folder_is_a_usage_error(tmp_path: Path) -> None:
    for path, problem in ((tmp_path / "none.rrd", "no such recording"), (tmp_path, "a folder")):
        proc = run_cli("view", str(path))
        assert proc.returncode == 2
        assert problem in error_line(proc.stderr)


def test_a_killed_record_leaves_the_earlier_recording_whole(
    recording: Path, tmp_path: Path
) -> None:
    # `cosim record --overwrite` SIGKILLed mid-run: the recording it was replacing is intact,
    # and what it had written is a hidden temporary, never a truncated file under the name.
    rrd = tmp_path / "events.rrd"
    rrd.write_bytes(recording.read_bytes())
    before = hashlib.sha256(rrd.read_bytes()).hexdigest()
    proc = subprocess.Popen(
        [sys.executable, "-m", "cosim", "record", "--net", "ring_merge", "--hazards", "50",
         "--predictor", "cv", "--out", str(rrd), "--overwrite"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    wait_for_file(tmp_path, ".events.rrd.*.tmp", 100_000, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert hashlib.sha256(rrd.read_bytes()).hexdigest() == before
    assert run_cli("view", "--check", str(rrd)).returncode == 0
    (left,) = tmp_path.glob(".events.rrd.*.tmp")
    proc = run_cli("view", str(left))
    assert proc.returncode == 1 and "truncated" in error_line(proc.stderr)
