"""The ``--zenoh-config FILE`` option every process command takes (``runtime/transport/zenoh_config.py``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from zenform.cli.common import EXIT_INPUT, fail

ZenohConfigOpt = Annotated[Path | None, typer.Option(
    "--zenoh-config", metavar="FILE",
    help="A Zenoh JSON5 configuration (e.g. the mTLS client file deploy/secure writes) under "
         "zenform's own settings: mode, listen/connect endpoints and scouting stay zenform's. "
         "Used by every session of this command and of the processes it starts.")]


def use_zenoh_config(path: Path | None) -> None:
    """Load, check and apply ``--zenoh-config`` (exit 2 with one line if it is unusable); a
    warning names the keys of the file that zenform's settings override."""
    if path is None:
        return
    from zenform.runtime.transport import zenoh_config, zenoh_transport

    try:
        data = zenoh_transport.use_config(path)
    except zenoh_config.ZenohConfigError as exc:
        fail(f"--zenoh-config {exc}", EXIT_INPUT)
    over = zenoh_config.overridden(data)
    if over:
        typer.echo(f"zenform: --zenoh-config {path}: zenform sets {', '.join(over)} itself (from its "
                   "options); the file's values for them are not used", err=True)
