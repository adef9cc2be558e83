"""The `cosim` command line: the app and its commands, one module per group of them.

| module | commands |
|---|---|
| `nets` | `cosim nets` |
| `run` | `cosim run`, `cosim record` |
| `run_options` | the options those two share (`RunOptions`) and the run config they ask for |
| `view` | `cosim view` |
| `dataset` | `cosim dataset` |
| `benefit` | `cosim benefit` |
| `train` | `cosim train` |
| `evaluate` | `cosim evaluate` |
| `export` | `cosim export` |
| `common` | consoles, one-line errors, stop signals, the progress bar |
| `choices` | the options' closed sets of values, as enums |

Importing it loads neither SUMO (libsumo) nor torch: each command imports what it needs when
it runs, so `cosim nets` and every `--help` start without them.
"""

from __future__ import annotations

import typer

from cosim.cli.benefit import benefit_command
from cosim.cli.common import STOP, Commands, quick_exit
from cosim.cli.dataset import dataset_command
from cosim.cli.evaluate import evaluate_command
from cosim.cli.export import export_command
from cosim.cli.nets import nets_command
from cosim.cli.run import record_command, run_command
from cosim.cli.train import train_command
from cosim.cli.view import view_command

app = typer.Typer(
    cls=Commands,
    help="Safety-critical trajectory data from SUMO, and a risk-aware predictor in the loop.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
app.command("nets")(nets_command)
app.command("run")(run_command)
app.command("record")(record_command)
app.command("view")(view_command)
app.command("dataset")(dataset_command)
app.command("train")(train_command)
app.command("evaluate")(evaluate_command)
app.command("export")(export_command)
app.command("benefit")(benefit_command)


def main() -> None:
    """Run the app (`cosim.__main__.main`, which handles a stop while this module loads).

    A command stopped by a signal ends with `quick_exit`: it has saved what it keeps, and
    Python's own teardown would make the stop take a second longer.
    """
    from cosim.dataset import die_with_parent

    die_with_parent()  # a shard process of `cosim dataset`: do not outlive it
    try:
        app(prog_name="cosim")
    except SystemExit as done:
        if STOP.received is not None:
            quick_exit(done.code)
        raise
