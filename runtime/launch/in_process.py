"""The real node and coordinator code of a run on in-process transports (``memory.Hub``, one per
traffic plane): every participant a thread of this process, no network. For tests and for
checking a lock-step part without Zenoh."""

from __future__ import annotations

import threading

from zenform.runtime.engine.factory import agent_factory_for, broadcast_length
from zenform.runtime.launch.options import Credentials
from zenform.runtime.launch.spawn import NodeSpec, run_nodes
from zenform.runtime.lockstep.coordinator import Coordinator
from zenform.runtime.lockstep.options import ClockOptions, Timeouts
from zenform.runtime.transport.bus import CLOCK, CONTROL, Planes
from zenform.runtime.transport.memory import Hub


def run_in_process(scenario, *, run_id: str = "inproc", agent_factory=None, sync: str = "coordinator",
                   wait_timeout: float = 30.0, startup_timeout: float = 60.0, threads: int = 1,
                   hubs: dict | None = None):
    """The real node and coordinator code on two ``Hub``s (``hubs``: ``{"control": Hub,
    "clock": Hub}``, made here if not given): the agents in ``threads`` threads (each driving
    its share round-robin, as scale mode does), the coordinator here on the clock hub.
    Returns the coordinator's report (``outcome.assemble_run`` makes it a run)."""
    hubs = {CONTROL: Hub(), CLOCK: Hub()} if hubs is None else hubs
    n = int(scenario.n_followers)
    clock = ClockOptions(sync, Timeouts(startup_timeout, wait_timeout))
    specs = [NodeSpec(i, Credentials(run_id), agent_factory, clock) for i in range(n)]
    errors: list[BaseException] = []
    b = broadcast_length(agent_factory_for(agent_factory, scenario), scenario)

    def open_planes():
        return Planes(hubs[CONTROL].transport(), hubs[CLOCK].transport())

    with hubs[CLOCK].transport() as bus:
        coord = Coordinator(bus, scenario, run_id=run_id, clock=clock, broadcast_length=b)

        def drive(share):
            try:
                run_nodes(scenario, [s.node(scenario, open_planes) for s in share])
            except BaseException as exc:  # noqa: BLE001 - re-raised below
                errors.append(exc)
                coord.fail(exc)

        workers = [threading.Thread(target=drive, args=(specs[t::threads],), daemon=True,
                                    name=f"zenform-inproc-{t}") for t in range(threads)]
        for w in workers:
            w.start()
        try:
            report = coord.run()
        finally:
            for w in workers:
                w.join(timeout=wait_timeout)
    if errors:
        raise errors[0]
    return report
