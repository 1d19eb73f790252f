"""One follower in its own OS process: the entry points around ``runtime/lockstep/node.py``.

``run_agent(scenario, index, ...)`` runs follower ``index`` on a Zenoh session until the
coordinator stops it (``zenform agent --id I``); ``run_agent_group`` runs several in one
thread (scale mode); ``spawn.agent_main`` is the target of the launcher's processes. The
protocol's rules are in ``runtime/wire/protocol.py``, the node in ``runtime/lockstep/node.py``.
"""

from __future__ import annotations

from zenform.runtime.engine.factory import (DEFAULT_FACTORY, agent_factory_for, initial_broadcasts,  # noqa: F401
                                     resolve_factory, warm_up)
from zenform.runtime.engine.factory import listeners_of  # noqa: F401
from zenform.runtime.lockstep.node import DECLARED, PUBLISHED, READY, TICK, AgentNode  # noqa: F401
from zenform.runtime.wire.protocol import (COORDINATOR, NEIGHBOURS, PROGRESS_EVERY, SYNCS,  # noqa: F401
                                      check_sync, progress_due)
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec, agent_main, die_with_parent, run_nodes  # noqa: F401


def run_agent(scenario, index: int, *, run_id: str, **options) -> dict:
    """Run follower ``index`` of a distributed run until the coordinator stops it; returns
    the agent's counters. ``options``: the fields of ``spawn.NodeSpec`` (``connect``,
    ``listen``, ``mode``, ``secret``, ``agent_factory``, ``wait_timeout``,
    ``startup_timeout``, ``recording``, ``sync``)."""
    return NodeSpec(int(index), run_id, **options).node(scenario).run()


def run_agent_group(scenario, nodes: list[NodeSpec]) -> dict[int, dict]:
    """Scale mode: several followers in this process, each a full participant (its own
    Zenoh session, tokens, subscriptions and publishers), driven round-robin by this thread
    (``spawn.run_nodes``). Returns each agent's counters."""
    return run_nodes(scenario, [n.node(scenario) for n in nodes])


#: the target of a spawned scale-mode process (one ``spawn.ProcessSpec`` with several nodes)
agent_group_main = agent_main
