"""Every Zenoh key expression of a distributed run, built here and nowhere else.

All keys of a run live under ``zenform/<run_id>``, so runs that share a router never see
each other's traffic. ``Keys(run_id)`` builds each key: States, acks, tick notes, results,
hellos, the grant key and the liveliness tokens. ``check_run_id`` says which run ids are
valid. Who publishes and who subscribes on each key: docs/wire-format.md, "Keys".
"""

from __future__ import annotations

import re

ROOT = "zenform"
_RUN_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,23}$")


def check_run_id(run_id: str) -> str:
    """A run id is one key chunk: letters, digits, ``_.-``, at most 24 characters (keeps a state
    message under 100 bytes)."""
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
