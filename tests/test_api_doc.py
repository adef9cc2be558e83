"""docs/api.md runs: its `python` blocks, in order, in one namespace, on a real small dataset.

The dataset is the one the page says to make (`cosim dataset ... --events 4`); the blocks run
in the folder that holds it, as a reader of the page would run them.
"""

from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest

from tests.conftest import ROOT, run_cli

PAGE = ROOT / "docs" / "api.md"


def blocks(fence: str) -> list[str]:
    """The code blocks of the page fenced as `fence`, in order."""
    return re.findall(rf"^```{fence}\n(.*?)^```", PAGE.read_text(), flags=re.M | re.S)


def test_the_page_has_an_example_of_each_task() -> None:
    code = "\n".join(blocks("python"))
    for name in ("open_source", "read_table", "load_samples", "load_checkpoint",
                 "predict_samples", "pairwise_risk", "classical_metrics"):  # fmt: skip
        assert name in code, name


@pytest.mark.slow
def test_every_example_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (command,) = blocks("bash")
    args = shlex.split(command.replace("\\\n", " "))
    assert args[0] == "cosim"
    proc = run_cli(*args[1:], cwd=tmp_path, timeout=900)  # a busy machine is slow
    assert proc.returncode == 0, proc.stdout + proc.stderr
    namespace: dict[str, object] = {"__name__": "api_doc"}
    here = Path.cwd()
    os.chdir(tmp_path)
    try:
        for i, code in enumerate(blocks("python")):
            exec(compile(code, f"{PAGE}:block {i + 1}", "exec"), namespace)
    finally:
        os.chdir(here)
    printed = capsys.readouterr().out
    # The page's comments quote what it printed: SUMO's runs are reproducible, so they hold.
    for quoted in (
        "1000003 urban_intersection cut_in False 200 target frames, 22 vehicles",
        ":acc_end_0_0 from ['ring_acc_1'] to ['ring_1_0']",
        "1000003    rrrrrrrrrrrrGGGG",
        "(4, 32, 20, 16) (4, 32, 50, 4)",
        "R_0 = 336.1; riskiest: circ_south.22 (p = 0.44, cost = 759.0)",
        "{'minADE': 2.905, 'minFDE': 7.099, 'MR': 1.0, 'brier_minFDE': 7.748, 'count': 4.0}",
    ):
        assert quoted in printed, quoted
        assert " ".join(quoted.split()) in " ".join(PAGE.read_text().split()), quoted
