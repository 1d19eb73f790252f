"""Which host daemon runs which followers: round robin, or the scenario's ``[deploy] place``.

``place(n, hosts, capacity, place)`` returns ``{host: [follower, ...]}`` in the order of
``hosts``. Round robin (no ``place``): follower i goes to ``hosts[i % len(hosts)]``, skipping
hosts that are full. With ``place`` (``{"a": [0, 1], "b": [2, 3]}``) every follower must be
placed exactly once on a listed host. Every problem is collected and raised together as one
``ScenarioError`` (exit 2 at the CLI): an unknown host, a follower placed twice or not at
all, an index out of range, more followers on a host than its capacity.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.scenario.deploy import check_hosts, check_place


def round_robin(n: int, hosts: list[str], capacity: dict[str, int]) -> dict[str, list[int]]:
    """Follower i to the next host (cyclically) that has room; a problem if none has."""
    out: dict[str, list[int]] = {h: [] for h in hosts}
    total = sum(capacity.get(h, n) for h in hosts)
    if n > total:
        raise ScenarioError([Problem("deploy.hosts", hosts, f"{n} followers but the hosts take {total} "
                                     f"({', '.join(f'{h}: {capacity.get(h, n)}' for h in hosts)})")], "placement")
    h = 0
    for i in range(n):
        while len(out[hosts[h % len(hosts)]]) >= capacity.get(hosts[h % len(hosts)], n):
            h += 1
        out[hosts[h % len(hosts)]].append(i)
        h += 1
    return out


def place(n: int, hosts: list[str], capacity: dict[str, int] | None = None,
          place: Mapping[str, Any] | None = None) -> dict[str, list[int]]:
    """``{host: followers}`` for ``n`` followers on ``hosts`` (see the module docstring)."""
    capacity = dict(capacity or {})
    problems = check_hosts(list(hosts))
    if problems:
        raise ScenarioError(problems, "placement")
    if place is None:
        return round_robin(n, hosts, capacity)
    out, problems = check_place(n, hosts, dict(place))
    for h, indices in out.items():
        if h in capacity and len(indices) > capacity[h]:
            problems.append(Problem(f"deploy.place.{h}", indices, f"{len(indices)} followers on host {h}, "
                                                                  f"whose capacity is {capacity[h]}"))
    if problems:
        raise ScenarioError(problems, "placement")
    return out
