"""The ``[faults]`` schema: per-link loss, Gilbert-Elliott bursts, delays, outages,
partitions and crashes (applied at the receiving end of each directed link by
``runtime/network/faults.py``), and their validation.

``read_faults(reader, n, adjacency, duration)`` parses the table with a ``_Reader``
(``agents/scenario/reader.py``), reporting every problem on the reader.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from zenform.agents.scenario.reader import _Reader

#: faults.* key -> (kind, default), the ``[faults]`` part of the scenario SCHEMA
FAULT_KEYS: dict[str, tuple[str, Any]] = {
    "loss": ("prob", 0.0), "burst": ("any", None), "delay_ticks": ("int>=0", 0),
    "tau_max": ("float>=0", 0.0), "links": ("any", None), "outages": ("any", None),
    "partitions": ("any", None), "crash": ("any", None),
}
BURST_KEYS = ("p_good_bad", "p_bad_good", "loss_good", "loss_bad")
LINK_KEYS = ("from", "to", "loss", "burst", "delay_ticks", "tau_max")


@dataclass(frozen=True)
class BurstSpec:
    """Gilbert-Elliott channel: a two-state Markov chain stepped once per message."""

    p_good_bad: float
    p_bad_good: float
    loss_good: float
    loss_bad: float

    @property
    def stationary_loss(self) -> float:
        """Long-run loss rate: ``pi_B loss_bad + (1 - pi_B) loss_good``,
        ``pi_B = p_gb / (p_gb + p_bg)``."""
        total = self.p_good_bad + self.p_bad_good
        pi_bad = self.p_good_bad / total if total > 0 else 0.0
        return pi_bad * self.loss_bad + (1 - pi_bad) * self.loss_good


@dataclass(frozen=True)
class LinkSpec:
    """The channel of one directed link sender -> receiver."""

    loss: float
    burst: BurstSpec | None
    delay_ticks: int
    tau_max: float

    @property
    def nominal_loss(self) -> float:
        return self.burst.stationary_loss if self.burst is not None else self.loss


@dataclass(frozen=True)
class OutageSpec:
    """Link sender -> receiver down for broadcasts sent in [start, end) (seconds)."""

    sender: int
    receiver: int
    start: float
    end: float


@dataclass(frozen=True)
class FaultsSpec:
    default: LinkSpec
    links: dict[tuple[int, int], LinkSpec]   # (sender, receiver) -> LinkSpec overrides
    outages: tuple[OutageSpec, ...]          # partitions expanded to their cut links
    crash: tuple[tuple[int, float], ...]     # (agent, time) pairs

    def link(self, sender: int, receiver: int) -> LinkSpec:
        return self.links.get((sender, receiver), self.default)

    @property
    def active(self) -> bool:
        """Whether any fault is configured (a fault-free run keeps the fast grouped path)."""
        specs = [self.default, *self.links.values()]
        return bool(self.outages or self.crash or any(
            s.loss > 0 or s.burst is not None or s.delay_ticks > 0 or s.tau_max > 0 for s in specs))

    def max_delay(self, tick: float) -> float:
        """Largest delivery delay any link can add (s): ``tau_max`` of Section 6."""
        specs = [self.default, *self.links.values()]
        return max(s.delay_ticks * tick + math.ceil(s.tau_max / tick - 1e-9) * tick for s in specs)


NO_FAULTS = FaultsSpec(LinkSpec(0.0, None, 0, 0.0), {}, (), ())


# ----------------------------------------------------------------------------- parsing

def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _prob(r: _Reader, key: str, value: Any, *, below_one: bool = True) -> float | None:
    if not _number(value):
        r.bad(key, value, "must be a probability (a number in [0, 1])")
        return None
    if not (0 <= value < 1 if below_one else 0 <= value <= 1):
        r.bad(key, value, "must lie in [0, 1)" if below_one else "must lie in [0, 1]")
        return None
    return float(value)


def _burst(r: _Reader, key: str, value: Any) -> BurstSpec | None:
    if not isinstance(value, dict):
        r.bad(key, value, "must be a table {p_good_bad, p_bad_good, loss_good, loss_bad}")
        return None
    r.unknown(value, list(BURST_KEYS), key + ".")
    missing = [k for k in BURST_KEYS if k not in value and k != "loss_good"]
    if missing:
        r.bad(key, value, f"needs {', '.join(missing)} (Gilbert-Elliott)")
        return None
    read = {k: _prob(r, f"{key}.{k}", value.get(k, 0.0), below_one=k != "loss_bad" and k != "p_bad_good")
            for k in BURST_KEYS}
    vals = {k: v for k, v in read.items() if v is not None}
    if len(vals) < len(read):
        return None
    if vals["p_bad_good"] <= 0:
        r.bad(f"{key}.p_bad_good", vals["p_bad_good"], "must be > 0 (the bad state must end)")
        return None
    spec = BurstSpec(**vals)
    if spec.stationary_loss >= 1:
        r.bad(key, value, "the long-run loss rate must stay below 1")
        return None
    return spec


def _window(r: _Reader, key: str, item: dict[str, Any], duration: float | None) -> tuple[float, float] | None:
    start, end = item.get("start", 0.0), item.get("end", duration if duration is not None else math.inf)
    numbers = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (start, end))
    if not numbers or start < 0 or end <= start:
        r.bad(key, item, "needs 0 <= start < end (seconds)")
        return None
    return float(start), float(end)


def _default_link(r: _Reader) -> LinkSpec:
    loss = r.get("faults", "loss")
    delay = r.get("faults", "delay_ticks")
    tau = r.get("faults", "tau_max")
    burst_raw = r.get("faults", "burst")
    burst = _burst(r, "faults.burst", burst_raw) if burst_raw is not None else None
    return LinkSpec(loss or 0.0, burst, delay or 0, tau or 0.0)


def _links(r: _Reader, n: int | None, adjacency: np.ndarray | None,
           default: LinkSpec) -> dict[tuple[int, int], LinkSpec]:
    links: dict[tuple[int, int], LinkSpec] = {}
    for key, item in r.tables("faults.links", list(LINK_KEYS), "{from, to, loss, burst, delay_ticks, tau_max}"):
        j, i = r.agent_id(key + ".from", item.get("from"), n), r.agent_id(key + ".to", item.get("to"), n)
        if j is None or i is None:
            continue
        if adjacency is not None and adjacency.shape == (n, n) and i != j and adjacency[i, j] <= 0:
            r.bad(key, item, f"follower {i} does not hear follower {j} (a_ij = 0): no such link")
        l_loss = _prob(r, key + ".loss", item["loss"]) if "loss" in item else default.loss
        l_burst = _burst(r, key + ".burst", item["burst"]) if "burst" in item else default.burst
        l_delay = item.get("delay_ticks", default.delay_ticks)
        if not isinstance(l_delay, int) or isinstance(l_delay, bool) or l_delay < 0:
            r.bad(key + ".delay_ticks", l_delay, "must be a whole number >= 0")
            l_delay = 0
        l_tau = item.get("tau_max", default.tau_max)
        if not isinstance(l_tau, (int, float)) or isinstance(l_tau, bool) or l_tau < 0:
            r.bad(key + ".tau_max", l_tau, "must be a number >= 0 (seconds)")
            l_tau = 0.0
        links[(j, i)] = LinkSpec(default.loss if l_loss is None else l_loss, l_burst, l_delay, float(l_tau))
    return links


def _outages(r: _Reader, n: int | None, duration: float | None) -> list[OutageSpec]:
    outages = []
    for key, item in r.tables("faults.outages", ["from", "to", "start", "end"], "{from, to, start, end}"):
        j, i = r.agent_id(key + ".from", item.get("from"), n), r.agent_id(key + ".to", item.get("to"), n)
        win = _window(r, key, item, duration)
        if j is not None and i is not None and win is not None:
            outages.append(OutageSpec(j, i, *win))
    return outages


def _partitions(r: _Reader, n: int | None, duration: float | None) -> list[OutageSpec]:
    """Each partition as the outages of every link between two of its groups."""
    outages = []
    for idx, item in enumerate(r.list_of_tables("faults.partitions", r.get("faults", "partitions"))):
        key = f"faults.partitions[{idx}]"
        if not isinstance(item, dict) or not isinstance(item.get("groups"), list):
            r.bad(key, item, "must be a table {groups = [[0, 1], [2, 3]], start, end}")
            continue
        r.unknown(item, ["groups", "start", "end"], key + ".")
        group_of: dict[int, int] = {}
        for g, members in enumerate(item["groups"]):
            for m in (members if isinstance(members, list) else [members]):
                a = r.agent_id(key + ".groups", m, n)
                if a is not None:
                    group_of[a] = g
        win = _window(r, key, item, duration)
        if win is not None and n is not None:
            # every link between two different groups (a follower not listed is its own group)
            for j in range(n):
                for i in range(n):
                    if i != j and group_of.get(j, -1 - j) != group_of.get(i, -1 - i):
                        outages.append(OutageSpec(j, i, *win))
    return outages


def _crashes(r: _Reader, n: int | None) -> tuple[tuple[int, float], ...]:
    crash: list[tuple[int, float]] = []
    for key, item in r.tables("faults.crash", ["agent", "time"], "{agent, time}"):
        a = r.agent_id(key + ".agent", item.get("agent"), n)
        t = item.get("time")
        if not isinstance(t, (int, float)) or isinstance(t, bool) or t < 0:
            r.bad(key + ".time", t, "must be a time >= 0 (seconds)")
        elif a is not None:
            crash.append((a, float(t)))
    if len({a for a, _ in crash}) != len(crash):
        r.bad("faults.crash", [list(c) for c in crash], "an agent can crash only once")
    return tuple(sorted(crash))


def read_faults(r: _Reader, n: int | None, adjacency: np.ndarray | None, duration: float | None) -> FaultsSpec:
    """The ``[faults]`` table (every key optional) for ``n`` followers on ``adjacency``."""
    default = _default_link(r)
    links = _links(r, n, adjacency, default)
    outages = _outages(r, n, duration) + _partitions(r, n, duration)
    return FaultsSpec(default, links, tuple(outages), _crashes(r, n))
