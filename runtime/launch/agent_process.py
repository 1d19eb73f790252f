"""One follower in its own OS process, on Zenoh: ``run_agent`` (``zenform agent --id I``) and
``agent_main``, the target of the launcher's agent processes (``spawn.ProcessSpec``).

A process hosting several followers (scale mode) opens one session per traffic plane and
shares it among them (``run_group``): each follower keeps its own keys, tokens, admission
and messages, and what one follower sends another of the same process reaches it inside
the session. The node itself is ``runtime/lockstep/node.py``; the protocol's rules
``runtime/wire/protocol.py``.
"""

from __future__ import annotations

import os
import signal
import socket
import sys

from zenform.runtime.errors import TransportError
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec, die_with_parent, run_nodes, shared_endpoints
from zenform.runtime.lockstep.feeds import Feeds
from zenform.runtime.lockstep.finish import REPORTED
from zenform.runtime.results.code_hash import code_hashes
from zenform.runtime.results.code_hash import mismatch as code_mismatch
from zenform.runtime.results.failure import law_error
from zenform.runtime.transport.bus import Ticker
from zenform.runtime.transport.shared import shared_planes
from zenform.runtime.transport.zenoh_transport import open_planes


def zenoh_planes(spec: NodeSpec):
    """What opens ``spec``'s sessions: one Zenoh session per traffic plane (``bus.Planes``)."""
    return lambda: open_planes(spec.mode, listen=spec.listen, connect=spec.connect)


def run_agent(scenario, spec: NodeSpec) -> dict:
    """Run follower ``spec.index`` of a distributed run on Zenoh until the coordinator stops
    it; returns the agent's counters."""
    return spec.node(scenario, zenoh_planes(spec)).run()


def run_group(spec: ProcessSpec) -> dict[int, dict]:
    """Run the followers of ``spec`` in this thread on one session per plane, opened and
    closed here, which every node borrows (``shared.shared_planes``: one presence subscriber
    per key for all; ``feeds.Feeds``: one feed per key heard, each sample decoded once), their watchdogs on one thread
    (``bus.Ticker``), stepped as one group where one applies (``spawn.GroupDriver``), a
    node waiting for its first grant repeating the Hellos of the others (``company``);
    returns their counters."""
    listen, connect = shared_endpoints(spec.nodes)
    with open_planes(spec.nodes[0].mode, listen=listen, connect=connect) as planes, Ticker() as ticker:
        view = shared_planes(planes)
        nodes = [n.node(spec.scenario, lambda: view) for n in spec.nodes]
        feeds = Feeds()
        for node in nodes:
            node.mates, node.ticker, node.company = frozenset(n.index for n in spec.nodes), ticker, nodes
            node.feeds = feeds
        return run_nodes(spec.scenario, nodes, group=True)


def code_refusal(spec: ProcessSpec) -> str | None:
    """Why this process must not run ``spec`` (one line: its host, the module, both hashes):
    the code it would run is not the launcher's (``NodeSpec.code``), or None."""
    expected = spec.nodes[0].code
    if expected is None:
        return None
    return code_mismatch(expected, code_hashes(spec.scenario), me="the launcher",
                         them=f"host {socket.gethostname()} (pid {os.getpid()})")


def agent_main(spec: ProcessSpec) -> None:
    """Target of a spawned agent process: its nodes on Zenoh, until the coordinator stops
    them (several: on shared sessions, round robin in this thread, ``run_group``)."""
    if spec.die_with_parent:
        die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the launcher decides; it terminates us
    refusal = code_refusal(spec)
    if refusal is not None:
        print(f"zenform agent: {refusal}", file=sys.stderr)
        sys.exit(4)
    try:
        if len(spec.nodes) == 1:
            run_agent(spec.scenario, spec.nodes[0])
        else:
            run_group(spec)
    except TransportError as exc:
        print(f"zenform agent: {exc}", file=sys.stderr)
        sys.exit(3)
    except Exception as exc:
        if getattr(exc, REPORTED, False):
            sys.exit(1)     # its law's error: the Fault carried it, the launcher reports it
        law = law_error(exc, spec.nodes[0].index, None)
        if law is None:
            raise
        # no Fault went (the law raised before the sessions opened): the law's frames only
        who = ", ".join(str(n.index) for n in spec.nodes)
        print(f"zenform agent {who}: the law raised: {law.reason}\n{law.frames.rstrip()}", file=sys.stderr)
        sys.exit(1)
