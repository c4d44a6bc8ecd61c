"""The `transitnet` command line (Typer + Rich): one module per command group in this package.

Every command runs inside `user_errors` (cli.errors), the one place that turns an expected
failure into one line on stderr (exit code 2; Ctrl-C: exit code 130) — no traceback reaches
the user. What several commands share (loading a city and routes, the JSON output) is in
cli.support; the options several commands declare alike are in cli.options.
"""

from __future__ import annotations

import typer

from transitnet.cli import (benchmark, city, demo, design, experiment, generalization, network,
                            outputs, simulate, train)
from transitnet.cli.parsing import OneLineUsageErrors

app = typer.Typer(add_completion=False, no_args_is_help=True, cls=OneLineUsageErrors,
                  help="Design city bus route networks and prove them in simulation.")

for _group in (city, network, simulate, design, demo, experiment, train, outputs, benchmark,
               generalization):
    _group.register(app)  # the order of `transitnet --help`


def main() -> None:  # pragma: no cover - console entry point
    app()
