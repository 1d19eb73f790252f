"""One follower in its own OS process, on Zenoh: ``run_agent`` (``zenform agent --id I``) and
``agent_main``, the target of the launcher's agent processes (``spawn.ProcessSpec``).

The node itself is ``runtime/lockstep/node.py``; the protocol's rules ``runtime/wire/protocol.py``.
"""

from __future__ import annotations

import signal
import sys

from zenform.runtime.errors import TransportError
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec, die_with_parent, run_nodes
from zenform.runtime.transport.zenoh_transport import open_planes


def zenoh_planes(spec: NodeSpec):
    """What opens ``spec``'s sessions: one Zenoh session per traffic plane (``bus.Planes``)."""
    return lambda: open_planes(spec.mode, listen=spec.listen, connect=spec.connect)


def run_agent(scenario, spec: NodeSpec) -> dict:
    """Run follower ``spec.index`` of a distributed run on Zenoh until the coordinator stops
    it; returns the agent's counters."""
    return spec.node(scenario, zenoh_planes(spec)).run()


def agent_main(spec: ProcessSpec) -> None:
    """Target of a spawned agent process: its nodes on Zenoh, until the coordinator stops
    them (several: round robin in this thread, ``spawn.run_nodes``)."""
    if spec.die_with_parent:
        die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher decides; it terminates us
    try:
        nodes = [n.node(spec.scenario, zenoh_planes(n)) for n in spec.nodes]
        if len(nodes) == 1:
            nodes[0].run()
        else:
            run_nodes(spec.scenario, nodes)
    except TransportError as exc:
        print(f"zenform agent: {exc}", file=sys.stderr)
        sys.exit(3)
