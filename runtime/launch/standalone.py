"""The single processes of a swarm that spans machines: a bare router (``zenform router``)
and the coordinator as a process of its own (``zenform coordinator``)."""

from __future__ import annotations

import threading
from collections.abc import Callable

from zenform.runtime.lockstep.coordinator import Coordinator, CoordinatorReport
from zenform.runtime.transport import zenoh_transport as transport


def run_coordinator(scenario, *, run_id: str, connect=None, listen=None,
                    created: Callable[[Coordinator], None] | None = None, **options) -> CoordinatorReport:
    # ``options`` include ``secret`` (the run's key; None: the insecure run-id key)
    """The coordinator as a process of its own (``zenform coordinator``).

    With ``connect``: a client of that router. With ``listen`` (and no ``connect``): it is
    the router itself, and agents connect to it. ``options`` go to ``Coordinator``;
    ``created(coordinator)`` hears it before it runs (its ``partial`` outlives an abort).
    """
    if connect:
        opener = lambda: transport.open_client(connect)  # noqa: E731
    elif listen:
        opener = lambda: transport.open_router(listen)  # noqa: E731
    else:
        raise ValueError("the coordinator needs a router to connect to or an endpoint to listen on")
    with opener() as session:
        coord = Coordinator(session, scenario, run_id=run_id, **options)
        if created is not None:
            created(coord)      # e.g. to keep its ``partial`` records after an abort
        return coord.run()


def run_router(listen, *, stop: threading.Event | None = None,
               on_ready: Callable[[], None] | None = None) -> None:
    """A bare Zenoh router (``zenform router``) until ``stop`` is set or Ctrl-C;
    ``on_ready()`` once it listens."""
    stop = stop or threading.Event()
    with transport.open_router(listen):
        if on_ready is not None:
            on_ready()
        try:
            while not stop.wait(0.2):
                pass
        except KeyboardInterrupt:
            pass
