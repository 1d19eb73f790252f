"""The ``zenform`` command."""

from __future__ import annotations

from typing import Annotated

import typer

from zenform.cli import distributed as distributed_commands
from zenform.cli import hosts as host_commands
from zenform.cli import inspect as inspect_commands
from zenform.cli import sim as sim_commands
from zenform.cli import view as view_commands

# rich_markup_mode=None: click's plain help, which wraps at 80 columns without cutting
# option text into a narrow column or truncating examples with "…"
app = typer.Typer(no_args_is_help=True, add_completion=False, rich_markup_mode=None,
                  help="Distributed event-triggered fixed-time formation control (Yue et al., 2026).")


def _version(value: bool) -> None:
    if value:
        from zenform import __version__

        typer.echo(f"zenform {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_version, is_eager=True, help="Print the version and exit.")] = False) -> None:
    """Distributed event-triggered fixed-time formation control (Yue et al., 2026)."""


for fn in (sim_commands.sim, sim_commands.compare, sim_commands.check, sim_commands.sweep):
    app.command()(fn)
distributed_commands.register(app)
host_commands.register(app)
view_commands.register(app)
inspect_commands.register(app)

_LISTING = 61   # click's room for a command's line at 80 columns: 78 - 6 - len("coordinator")


def _fit_listing(typer_app: typer.Typer) -> None:
    """Where a command's first sentence would be cut with "..." in ``zenform --help``, list
    the part before its colon ("Show one run directory: metrics, ..." -> "Show one run
    directory.")."""
    for info in typer_app.registered_commands:
        doc = (info.callback.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        first = doc.split(". ")[0].rstrip(".")
        if info.short_help is None and len(first) + 1 > _LISTING and ":" in first:
            info.short_help = first.split(":")[0] + "."


_fit_listing(app)


def main() -> None:  # pragma: no cover
    app(prog_name="zenform")
