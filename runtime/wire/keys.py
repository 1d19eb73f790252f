"""Every Zenoh key expression of a distributed run, built here and nowhere else.

All keys of one run live under one prefix, ``zenform/<run_id>``, so several runs can share a
router without seeing each other's traffic (a subscriber of one run never matches a key of
another). ``<i>`` is a follower index written in decimal (``0``, ``1``, ... ``N-1``).

=====================================  =========================  ===========================
key expression                         publisher -> subscribers    payload (``runtime/wire/codec.py``)
=====================================  =========================  ===========================
``zenform/<run_id>/agent/<i>/state``   agent i -> agents that      ``State``: sent only at agent
                                       listen to i (a_ji > 0)      i's event-trigger instants
``zenform/<run_id>/agent/<i>/ack``     agent i -> coordinator      ``Ack`` once per tick (did i
                                                                   broadcast, with which seq);
                                                                   ``Fault`` if agent i fails
``zenform/<run_id>/agent/<i>/tick``    agent i -> agents that      neighbour sync: ``Ack`` (the
                                       listen to i                 quiet note) every tick i did
                                                                   not broadcast, with its seq
``zenform/<run_id>/agent/<i>/result``  agent i -> coordinator      ``Result``: history, trigger
                                                                   ticks and traffic counters,
                                                                   once, after the last tick
``zenform/<run_id>/agent/<i>/hello``   agent i -> coordinator      ``Hello``: agent i is ready;
                                                                   repeated until the first
                                                                   ``Grant`` (admission)
``zenform/<run_id>/clock/grant``       coordinator -> all agents   ``Grant`` (one per tick, to
                                                                   everyone at once) and
                                                                   ``Stop`` (end or abort)
``zenform/<run_id>/alive/coordinator`` liveliness token            -
``zenform/<run_id>/alive/control/<i>`` liveliness token            - (control plane: after agent
                                                                   i's state subscribers)
``zenform/<run_id>/alive/agent/<i>``   liveliness token            - (declared after all of
                                                                   agent i's subscribers)
``zenform/<run_id>/ready/agent/<i>``   liveliness token            - (declared once agent i has
                                                                   seen the ``alive`` token of
                                                                   every agent listening to it)
=====================================  =========================  ===========================

Planes (``bus.Planes``): ``agent/<i>/state`` and the token ``alive/control/<i>`` (declared
after agent i's control-plane subscribers) are the control plane's keys; every other key and
token is on the clock plane (``alive/agent/<i>`` is declared last, after both).

Subscriptions: agent i subscribes ``clock/grant`` and ``agent/<j>/state`` for each j it listens
to; it watches ``alive/coordinator``. The coordinator subscribes ``agent/*/ack``,
``agent/*/result`` and (until tick 0) ``agent/*/hello``, and watches ``alive/agent/*``. A process's token is declared only after all
its subscribers, so "token present" means "ready to receive". Because a token and the
subscribers declared before it travel the same link in order, an agent that holds the
``alive`` tokens of all its listeners knows their subscribers; it then declares its ``ready``
token and starts sending its ``Hello``, and the coordinator grants tick 0 only when every
agent's valid ``Hello`` is in (this matters in peer mode, where the agents' links to each
other come up in any order; tokens alone are hints: ``protocol`` "Membership").

A third-party tool can follow a live run by subscribing ``zenform/<run_id>/agent/*/state``
(or ``zenform/**`` for all runs). The only other puts are process-local wake-ups
(``Wake``, sent with ``allowed_destination=SESSION_LOCAL``), which never leave a process.
"""

from __future__ import annotations

import re

ROOT = "zenform"
_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,23}$")


def check_run_id(run_id: str) -> str:
    """A run id is one key chunk: letters, digits, ``_.-``, at most 24 characters (keeps a state message under 100 bytes)."""
    if not isinstance(run_id, str) or not _RUN_ID.match(run_id):
        raise ValueError(
            f"run id {run_id!r} must be 1-24 characters of letters, digits, '_', '.', '-' "
            "(it is one chunk of every key expression, and it travels in every message)")
    return run_id


class Keys:
    """The key expressions of one run (``Keys('r1').state(3) == 'zenform/r1/agent/3/state'``)."""

    def __init__(self, run_id: str):
        self.run_id = check_run_id(run_id)
        self.prefix = f"{ROOT}/{run_id}"

    def state(self, i: int) -> str:
        return f"{self.prefix}/agent/{int(i)}/state"

    def ack(self, i: int) -> str:
        return f"{self.prefix}/agent/{int(i)}/ack"

    def note(self, i: int) -> str:
        return f"{self.prefix}/agent/{int(i)}/tick"

    def hello(self, i: int) -> str:
        """Agent i's ``Hello`` (admission at start-up, ``protocol.admit_hello``)."""
        return f"{self.prefix}/agent/{int(i)}/hello"

    @property
    def all_hellos(self) -> str:
        return f"{self.prefix}/agent/*/hello"

    def result(self, i: int) -> str:
        return f"{self.prefix}/agent/{int(i)}/result"

    @property
    def all_acks(self) -> str:
        return f"{self.prefix}/agent/*/ack"

    @property
    def all_results(self) -> str:
        return f"{self.prefix}/agent/*/result"

    @property
    def all_states(self) -> str:
        return f"{self.prefix}/agent/*/state"

    @property
    def grant(self) -> str:
        return f"{self.prefix}/clock/grant"

    @property
    def alive_coordinator(self) -> str:
        return f"{self.prefix}/alive/coordinator"

    def alive_agent(self, i: int) -> str:
        return f"{self.prefix}/alive/agent/{int(i)}"

    def alive_control(self, i: int) -> str:
        """Agent i's control-plane token (declared after its control-plane subscribers)."""
        return f"{self.prefix}/alive/control/{int(i)}"

    @property
    def all_alive_control(self) -> str:
        return f"{self.prefix}/alive/control/*"

    @property
    def all_alive_agents(self) -> str:
        return f"{self.prefix}/alive/agent/*"

    def ready_agent(self, i: int) -> str:
        return f"{self.prefix}/ready/agent/{int(i)}"

    @property
    def all_ready_agents(self) -> str:
        return f"{self.prefix}/ready/agent/*"

    def agent_of(self, key: str) -> int:
        """The follower index in an ``agent/<i>/...`` or ``alive/agent/<i>`` key of this run."""
        parts = str(key).split("/")
        head = self.prefix.split("/")
        if parts[: len(head)] != head:
            raise ValueError(f"key {key!r} is not under {self.prefix!r}")
        rest = parts[len(head):]
        if len(rest) >= 2 and rest[0] == "agent":
            return int(rest[1])
        if len(rest) == 3 and rest[0] in ("alive", "ready") and rest[1] in ("agent", "control"):
            return int(rest[2])
        raise ValueError(f"key {key!r} does not name an agent")
