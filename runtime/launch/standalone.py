"""The single processes of a swarm that spans machines: a bare router (``zenform router``)
and the coordinator as a process of its own (``zenform coordinator``)."""

from __future__ import annotations

import os
import signal
import socket
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

from zenform.runtime.engine.factory import agent_factory_for, broadcast_length
from zenform.runtime.launch.launcher import QUIET
from zenform.runtime.launch.options import NEW_RUN, NO_RUN_DIR, Credentials, Output, Topology
from zenform.runtime.launch.outcome import DistributedRun, RunFrame
from zenform.runtime.lockstep.coordinator import Coordinator, CoordinatorReport
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import protocol
from zenform.runtime.wire.keys import Keys

#: the clock of a multi-host coordinator unless told otherwise: a grant every tick, and the
#: start-up time agents started by hand on other machines take
MULTIHOST_CLOCK = ClockOptions(timeouts=Timeouts(startup=protocol.MULTIHOST_STARTUP_TIMEOUT))


def run_coordinator(scenario, *, credentials: Credentials, topology: Topology,
                    created: Callable[[Coordinator], None] | None = None, **options) -> CoordinatorReport:
    """The coordinator as a process of its own (``zenform coordinator``) of the run of
    ``credentials`` (its secret None: the insecure key derived from the run id).

    With ``topology.connect``: a client of that router. With ``topology.listen`` (and no
    ``connect``): it is the router itself, and agents connect to it. ``options`` go to
    ``Coordinator`` (``clock``, ``progress``, ``broadcast_length``); ``created(coordinator)``
    hears it before it runs (its ``partial`` outlives an abort).
    """
    if topology.connect:
        opener = lambda: transport.open_client(list(topology.connect))  # noqa: E731
    elif topology.listen:
        opener = lambda: transport.open_router(list(topology.listen))  # noqa: E731
    else:
        raise ValueError("the coordinator needs a router to connect to or an endpoint to listen on")
    with opener() as session:
        coord = Coordinator(session, scenario, run_id=credentials.id, secret=credentials.secret, **options)
        if created is not None:
            created(coord)      # e.g. to keep its ``partial`` records after an abort
        return coord.run()


def coordinate(scenario, *, credentials: Credentials = NEW_RUN, topology: Topology,
               clock: ClockOptions = MULTIHOST_CLOCK, progress: Progress = QUIET, output: Output = NO_RUN_DIR,
               on_start: Callable[[dict], None] | None = None, agent_factory=None) -> DistributedRun:
    """The coordinator of a multi-host run (``zenform coordinator``), into ``output``'s run directory.

    The agents are started elsewhere (``zenform agent --id I --run-id RUN_ID``, with the same
    ``clock.sync``); this waits (``clock.timeouts.startup``) for all of them, drives the ticks
    and writes the run directory. ``topology``: the router's endpoint(s) (``connect``), or be
    the router (``listen``). Kernel byte counts are ``null`` (the router's sockets are not this
    process's). ``credentials``: the run id (None: a new one) and the run's secret, shared with
    the agents out of band (``--secret-file`` / ``$ZENFORM_SECRET``; None: the insecure key
    derived from the run id: tags then reject garbage, not spoofing). The agents learn a pace
    from the first grant. ``agent_factory``: the agents' law, for the state byte counts (None:
    the scenario's).
    """
    credentials = credentials.named()
    run_id = credentials.id
    endpoint = (topology.connect or topology.listen or (None,))[0]
    processes = [{"role": "coordinator", "pid": os.getpid(), "host": socket.gethostname()}]
    if not topology.connect:
        processes.insert(0, {"role": "router", "pid": os.getpid(), "endpoint": endpoint})
    frame = RunFrame(scenario, output, run_id=run_id, sigterm=False, router_endpoint=endpoint,
                     transport_mode="client", sync=clock.sync, processes=processes)
    if on_start is not None:
        on_start({"run_id": run_id, "prefix": Keys(run_id).prefix, "endpoint": endpoint, "processes": processes})
    with frame:
        report = run_coordinator(scenario, credentials=credentials, topology=topology,
                                 created=lambda coord: setattr(frame, "coord", coord), clock=clock, progress=progress,
                                 broadcast_length=broadcast_length(agent_factory_for(agent_factory, scenario),
                                                                   scenario))
    # the agents ran elsewhere: their pids come back in their counters
    for i in sorted(report.results):
        processes.append({"role": "agent", "index": i, "pid": report.results[i].counters.get("pid"),
                          "remote": True})
    return frame.finish(frame.run(report, endpoint=endpoint, processes=processes), processes)


@contextmanager
def sigint_sets(stop: threading.Event) -> Iterator[None]:
    """SIGINT sets ``stop`` while in the block (main thread only), whatever this process
    inherited: a job a script starts in the background begins with SIGINT ignored, and
    Python then never turns it into ``KeyboardInterrupt``."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: stop.set())
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def run_router(listen, *, stop: threading.Event | None = None,
               on_ready: Callable[[], None] | None = None) -> None:
    """A bare Zenoh router (``zenform router``) until ``stop`` is set or SIGINT (Ctrl-C, or
    ``kill -INT`` of a router a script started); ``on_ready()`` once it listens."""
    stop = stop or threading.Event()
    with transport.open_router(listen), sigint_sets(stop):
        if on_ready is not None:
            on_ready()
        try:
            while not stop.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
