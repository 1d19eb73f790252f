"""``zenform host``: the daemon that hosts a machine's followers of multi-host runs."""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Annotated

import typer

from zenform.cli.common import EXIT_INPUT, EXIT_RUNTIME, fail, is_zenoh_error, zenoh_message
from zenform.cli.distributed import NO_HOST_SECRET, ConnectOpt, SecretOpt, _check_endpoints, _secret
from zenform.cli.zenoh_opts import ZenohConfigOpt, use_zenoh_config

DEFAULT_CAPACITY = 64


def host(connect: ConnectOpt = None,
         name: Annotated[str | None, typer.Option(
             "--name", "-n", help="This host's name in --hosts and [deploy] (1-32 of letters, digits, _ . -).")] = None,
         capacity: Annotated[int, typer.Option(
             "--capacity", help="The most followers it hosts at once (all runs together).", min=1)] = DEFAULT_CAPACITY,
         zenoh_config: ZenohConfigOpt = None, secret_file: SecretOpt = None) -> None:
    """Host followers of multi-host runs on this machine until Ctrl-C.

    Announces itself on the router (name, capacity, zenform version, a hash of its zenform
    code), starts the agent processes a `zenform run --hosts` assigns to it, reports their
    exits and reaps them when the run ends or the coordinator vanishes. It runs only the code
    installed here: the scenario travels, the code does not, and a run whose law hashes
    otherwise here than on the launcher is refused.
    """
    from zenform.runtime.hosts.daemon import serve_host
    from zenform.runtime.hosts.plane import check_host_name

    connect = _check_endpoints("--connect", connect)
    if not connect:
        fail("give --connect ROUTER_ENDPOINT (the router every host and the coordinator join)", EXIT_INPUT)
    if name is None:
        fail("give --name NAME (what `zenform run --hosts` and [deploy] hosts call this machine)", EXIT_INPUT)
    try:
        check_host_name(name)
    except ValueError as exc:
        fail(f"--name: {exc}", EXIT_INPUT)
    use_zenoh_config(zenoh_config)
    secret = _secret(secret_file, create=False, missing=NO_HOST_SECRET)
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)

    def log(text: str) -> None:
        sys.stderr.write(f"zenform host {name}: {text}\n")
        sys.stderr.flush()

    def ready():
        log(f"joined {', '.join(connect)} (capacity {capacity}, pid {os.getpid()}); waiting for runs "
            "(Ctrl-C stops it)")

    log(f"joining {', '.join(connect)} ...")
    try:
        serve_host(name=name, connect=connect, capacity=capacity, secret=secret, stop=stop, on_ready=ready,
                   log=log)
    except Exception as exc:  # zenoh raises its own type for a bad endpoint
        if not is_zenoh_error(exc):
            raise
        fail(f"host {name}: {zenoh_message(exc)}", EXIT_RUNTIME)
    log("stopped")
    # Every agent is reaped and the session closed (serve_host's with-block). Leave without
    # interpreter finalisation: a Zenoh runtime thread that touches a Python object while the
    # interpreter finalises aborts the process (SIGABRT, "exception not rethrown"; seen once
    # in ~10 runs of the netns daemon test).
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def register(app: typer.Typer) -> None:
    app.command()(host)
