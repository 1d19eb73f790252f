"""The ``zenform`` command."""

from __future__ import annotations

import typer

from zenform.cli import distributed as distributed_commands
from zenform.cli import sim as sim_commands
from zenform.cli import view as view_commands

app = typer.Typer(no_args_is_help=True, add_completion=False,
                  help="Distributed event-triggered fixed-time formation control (Yue et al., 2026).")

for fn in (sim_commands.sim, sim_commands.compare, sim_commands.check, sim_commands.sweep):
    app.command()(fn)
distributed_commands.register(app)
view_commands.register(app)


def main() -> None:  # pragma: no cover
    app(prog_name="zenform")
