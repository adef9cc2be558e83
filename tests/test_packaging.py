"""The wheel as a user gets it: what it holds, and `cosim` run from a plain install of it.

The wheel is built from a copy of the build's inputs (a build in the checkout would leave
`build/` there, whose stale files setuptools puts into later wheels). It is installed, without
its dependencies, into a new virtual environment that sees the dependencies of this one through
a `.pth` file: a line of a `.pth` file only adds a folder to `sys.path`, it does not run the
`.pth` files in it, so this environment's editable install of the project (a finder a `.pth`
file installs) stays out and `cosim` can only come from the wheel. Every command runs in a
folder outside the checkout, without PYTHONPATH.
"""

from __future__ import annotations

import os
import re
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from tests.conftest import ROOT

PACKAGES = ("cosim", "predictor", "risk", "sumo_nets")
BUILD_INPUTS = (*PACKAGES, "pyproject.toml", "README.md", "LICENSE")
NETS = sorted(p.parent.name for p in (ROOT / "sumo_nets").glob("*/*.net.xml"))
CHECKPOINTS = sorted(p.name for p in (ROOT / "predictor" / "checkpoints").iterdir())
# A Python warning class as setuptools prints them (`BuildBackendWarning: Package ... is
# absent`, `SetuptoolsDeprecationWarning`); pip's own `WARNING:` lines about this machine's
# package index are not the build's.
WARNING = re.compile(r"[A-Za-z]Warning\b")


def _build_wheel(tmp: Path) -> tuple[Path, str]:
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in BUILD_INPUTS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=ignore)
        else:
            shutil.copy2(ROOT / name, src / name)
    dist = tmp / "dist"
    proc = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--wheel-dir", str(dist), str(src)],
        capture_output=True, text=True, timeout=600, check=False,
    )  # fmt: skip
    log = proc.stdout + proc.stderr
    assert proc.returncode == 0, log
    (wheel,) = dist.glob("riskaware_cosim-*.whl")
    return wheel, log


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The wheel and the build's output."""
    return _build_wheel(tmp_path_factory.mktemp("wheel"))


@pytest.mark.slow
def test_the_wheel_builds_without_a_warning(built: tuple[Path, str]) -> None:
    _, log = built
    assert not WARNING.findall(log), log


@pytest.mark.slow
def test_the_wheel_holds_every_module_net_checkpoint_marker_and_the_license(
    built: tuple[Path, str],
) -> None:
    wheel, _ = built
    names = set(zipfile.ZipFile(wheel).namelist())
    # Every module of the checkout's packages: a subpackage the discovery missed (a folder
    # without __init__.py) would be absent.
    for package in PACKAGES:
        for module in (ROOT / package).rglob("*.py"):
            rel = module.relative_to(ROOT).as_posix()
            assert rel in names, f"{rel} is not in the wheel"
        assert f"{package}/py.typed" in names
    assert len(NETS) >= 5
    for net in NETS:
        for suffix in (".net.xml", ".rou.xml", ".netccfg", ".nod.xml", ".edg.xml"):
            assert f"sumo_nets/{net}/{net}{suffix}" in names
        assert f"sumo_nets/{net}/meta.json" in names
    assert {"risk_aware_small.json", "risk_aware_small.safetensors"} <= set(CHECKPOINTS)
    for checkpoint in CHECKPOINTS:
        assert f"predictor/checkpoints/{checkpoint}" in names
    assert "cosim/driver_profiles.csv" in names  # the v1 and v2 drivers (cosim.drivers)
    (license_file,) = [n for n in names if n.endswith(".dist-info/licenses/LICENSE")]
    text = zipfile.ZipFile(wheel).read(license_file).decode()
    assert text.startswith("MIT License") and "the riskaware-cosim authors" in text
    (metadata,) = [n for n in names if n.endswith(".dist-info/METADATA")]
    assert "License-Expression: MIT" in zipfile.ZipFile(wheel).read(metadata).decode()
    # Only the packages and the wheel's metadata: no tests, tools or other checkout files.
    others = {n.split("/")[0] for n in names} - set(PACKAGES)
    assert len(others) == 1 and others.pop().endswith(".dist-info")


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_cosim_runs_from_a_plain_install_of_the_wheel_elsewhere(
    built: tuple[Path, str], tmp_path: Path
) -> None:
    wheel, _ = built
    env_dir = tmp_path / "env"
    subprocess.run([sys.executable, "-m", "venv", str(env_dir)], check=True, timeout=300)
    python = env_dir / "bin" / "python"
    proc = subprocess.run(
        [str(python), "-m", "pip", "install", "--no-deps", "--no-index", str(wheel)],
        capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (env_site,) = (env_dir / "lib").glob("python3*/site-packages")
    (env_site / "_dependencies.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    environ = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            args, cwd=elsewhere, env=environ, capture_output=True, text=True, timeout=600,
            check=False,
        )  # fmt: skip

    where = run(
        str(python), "-c",
        "import cosim, predictor.checkpoint as c, sumo_nets; "
        "print(cosim.__file__); print(c.DEFAULT_CHECKPOINT); print(sumo_nets.__file__)",
    )  # fmt: skip
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert Path(line).is_relative_to(env_site), f"{line} is not from the wheel"
        assert Path(line).is_file()

    cosim = str(env_dir / "bin" / "cosim")
    nets = run(cosim, "nets")
    assert nets.returncode == 0, nets.stderr
    assert set(NETS) <= {ln.split()[0] for ln in nets.stdout.splitlines() if ln.strip()}

    # The default predictor is the shipped checkpoint, read from the installed package data.
    done = run(cosim, "run", "--net", "ring_merge", "--hazards", "1", "--seed", "2",
               "--out", "ring_merge")  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert "warning" not in done.stderr.lower(), done.stderr  # no fallback to constant velocity
    assert str(env_site / "predictor" / "checkpoints" / "risk_aware_small.json") in (
        (elsewhere / "ring_merge" / "run.json").read_text()
    )
    assert {"events.parquet", "tracks.parquet", "lanes.parquet", "run.json"} <= {
        p.name for p in (elsewhere / "ring_merge").iterdir()
    }
