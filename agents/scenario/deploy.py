"""The ``[deploy]`` table: which host daemons a multi-host run uses, and (optionally) which
followers each one runs; its keys and their validation.

``zenform run SCENARIO --connect ENDPOINT`` reads it (``--hosts`` replaces ``hosts``), and a
local run ignores it. Every problem is reported with the scenario's others. What a placement
means (round robin, the hosts' capacity) belongs to ``runtime/hosts/placement.py``, which
checks a table with the same functions. docs/multi-host.md.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Any

from zenform.agents.errors import Problem

if TYPE_CHECKING:
    from zenform.agents.scenario.reader import _Reader

DEPLOY_KEYS: dict[str, tuple[str, Any]] = {"hosts": ("any", None), "place": ("table", None)}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$")   # as runtime/hosts/plane.check_host_name


def check_hosts(hosts: object, key: str = "deploy.hosts") -> list[Problem]:
    """Problems with a list of host names."""
    if not isinstance(hosts, list) or not hosts:
        return [Problem(key, hosts, "must be a non-empty list of host names")]
    problems = [Problem(key, h, "a host name is 1-32 letters, digits, '_', '.', '-' (starting with a "
                                "letter or digit)") for h in hosts if not isinstance(h, str) or not _NAME.match(h)]
    dupes = sorted({h for h in hosts if isinstance(h, str) and hosts.count(h) > 1})
    if dupes:
        problems.append(Problem(key, hosts, f"host(s) {', '.join(dupes)} listed twice"))
    return problems


def check_place(n: int, hosts: list[str], place: dict[str, Any]) -> tuple[dict[str, list[int]], list[Problem]]:
    """The ``place`` table as read, ``{host: followers}`` (every host of ``hosts``, in order, the
    entries that are valid), and its problems."""
    out: dict[str, list[int]] = {h: [] for h in hosts}
    where: dict[int, str] = {}
    problems: list[Problem] = []
    for host, indices in place.items():
        key = f"deploy.place.{host}"
        if host not in out:
            problems.append(Problem(key, indices, f"unknown host (the hosts are {', '.join(hosts)})"))
            continue
        if not isinstance(indices, list):
            problems.append(Problem(key, indices, "must be a list of follower indices"))
            continue
        for i in indices:
            if not isinstance(i, int) or isinstance(i, bool) or not 0 <= i < n:
                problems.append(Problem(key, i, f"must be a follower index 0..{n - 1}"))
            elif i in where:
                problems.append(Problem(key, i, f"follower {i} is placed twice (also on {where[i]})"))
            else:
                where[i] = host
                out[host].append(i)
    missing = [i for i in range(n) if i not in where]
    if missing:
        problems.append(Problem("deploy.place", sorted(place), f"follower(s) {', '.join(map(str, missing))} "
                                                              "placed on no host"))
    return out, problems


def read_deploy(r: _Reader, n: int | None) -> None:
    """Check ``[deploy]`` (problems into the reader) and keep it in ``resolved``."""
    if not r.present("deploy"):
        return
    hosts = r.get("deploy", "hosts")
    place = r.get("deploy", "place")
    if hosts is None:
        if place is not None:
            r.bad("deploy.hosts", None, "required with deploy.place")
        return
    problems = check_hosts(hosts)
    if not problems and place is not None and n is not None:
        problems += check_place(n, hosts, place)[1]
    r.problems.extend(problems)
