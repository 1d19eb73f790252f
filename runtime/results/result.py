"""The outcome of a run, the same for every engine and every law: named series at tick
boundaries and the trigger ticks.

``series`` holds each entry of the agents' ``history()`` stacked over followers,
``(n_ticks + 1, N, ...)``. For the paper's law (``FollowerAgent``) these are x, v, u, w_hat, w
and the formation error ``x_i - x_0 - sigma_i``, computed here from x; a plug-in law may give
its own ``"error"`` entry (the convergence metrics read it). Every series is also an
attribute (``result.x``, ``result.error``...).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zenform.agents.contract import is_default_agent
from zenform.agents.formation import formation_error_series
from zenform.agents.scenario import Scenario

#: the paper law's series, in the order ``timeseries.npz`` has always stored them
SERIES = ("x", "v", "u", "error", "w_hat", "w")
#: names in ``timeseries.npz`` that are not series
RESERVED = ("t", "trigger_agent", "trigger_tick")


@dataclass
class SimResult:
    """``t`` (K,) and ``series[name]`` (K, N, ...) sampled at t = k*tick, k = 0..n_ticks.

    ``trigger_ticks[i]`` holds the ticks k at whose end follower i broadcast (its trigger
    instants are ``(k + 1) * tick``); t = 0 is not a trigger. A faulted in-process run also
    sets ``fault_events`` (M, 6) and ``held_at_end`` (per follower, the (K, B) broadcasts it
    held last); they are None otherwise. The record of a run that failed (``partial``) has
    ``last_tick`` (N,): the last tick whose row each follower's record holds (-1: none); the
    rows past it are NaN.
    """

    t: np.ndarray
    series: dict[str, np.ndarray]
    trigger_ticks: list[np.ndarray]
    info: dict = field(default_factory=dict)
    fault_events: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)
    held_at_end: list[np.ndarray] | None = field(default=None, init=False, repr=False, compare=False)
    last_tick: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    def __getattr__(self, name: str) -> np.ndarray:
        # only reached when normal lookup fails: a series by name (x, v, error, ...)
        series = self.__dict__.get("series")
        if series is not None and name in series:
            return series[name]
        raise AttributeError(f"{type(self).__name__} has no attribute or series {name!r}")

    @classmethod
    def from_histories(cls, scenario: Scenario, histories: list[dict], trigger_ticks: list,
                       info: dict | None = None, *, adopt: bool = False) -> SimResult:
        """Assemble per-agent histories (``Agent.history()``) into one result. ``adopt``: each
        follower's arrays become views into the stacks as they are filled, so that its own
        copy is freed as soon as it is stacked (the dicts of ``histories`` change): a run's
        records are never held twice over."""
        t = np.arange(scenario.n_ticks + 1) * scenario.time.tick
        names = list(histories[0]) if histories else []
        stack = {name: _stacked(histories, name, adopt) for name in names}
        if "error" not in stack and "x" in stack and _paper_law(scenario):
            stack["error"] = formation_error_series(scenario.leader, scenario.formation, t, stack["x"])
        return cls(t=t, series=_ordered(stack),
                   trigger_ticks=[np.asarray(k, dtype=np.int64) for k in trigger_ticks],
                   info=dict(info or {}))

    @classmethod
    def from_series(cls, t: np.ndarray, series: dict[str, np.ndarray], trigger_ticks: list,
                    info: dict | None = None) -> SimResult:
        """A result of stacked series (K, N, ...), the paper's series first."""
        return cls(t=t, series=_ordered(series), trigger_ticks=[np.asarray(k, dtype=np.int64) for k in trigger_ticks],
                   info=dict(info or {}))

    @property
    def partial(self) -> bool:
        """Whether this is the record of a run that failed (``last_tick`` says how far each
        follower got)."""
        return self.last_tick is not None

    @property
    def n_followers(self) -> int:
        return len(self.trigger_ticks)

    def trigger_times(self, tick: float) -> list[np.ndarray]:
        return [(k + 1) * tick for k in self.trigger_ticks]

    def arrays(self) -> dict[str, np.ndarray]:
        """What ``timeseries.npz`` holds: ``t``, every series by name, the triggers."""
        out = {"t": self.t, **self.series}
        agents = np.concatenate([np.full(len(k), i) for i, k in enumerate(self.trigger_ticks)]
                                or [np.zeros(0)]).astype(np.int64)
        ticks = np.concatenate(self.trigger_ticks or [np.zeros(0)]).astype(np.int64)
        out["trigger_agent"] = agents
        out["trigger_tick"] = ticks
        return out

    @classmethod
    def from_arrays(cls, arrays, info: dict | None = None) -> SimResult:
        """The inverse of ``arrays()``, for any law's ``timeseries.npz``."""
        series = {name: arrays[name] for name in arrays if name not in RESERVED}
        agents, ticks = arrays["trigger_agent"], arrays["trigger_tick"]
        if series:
            n = next(iter(series.values())).shape[1]
        else:
            n = int(agents.max()) + 1 if len(agents) else 0
        return cls(t=arrays["t"], series=_ordered(series),
                   trigger_ticks=[ticks[agents == i] for i in range(n)], info=dict(info or {}))


def _ordered(stack: dict) -> dict:
    """The paper's series first, in their historical order, then the others as given."""
    out = {name: stack[name] for name in SERIES if name in stack}
    out.update((name, arr) for name, arr in stack.items() if name not in out)
    return out


def _paper_law(scenario) -> bool:
    """True when the scenario runs the paper's law (no ``[agent]`` table, or naming it)."""
    return scenario.agent is None or is_default_agent(scenario)


def _stacked(histories: list[dict], name: str, adopt: bool) -> np.ndarray:
    """``np.stack`` of every follower's ``name`` on axis 1, filled one follower at a time
    (with ``adopt`` each follower's array replaced by its view into the stack)."""
    first = np.asarray(histories[0][name])
    if first.ndim == 0 or any(np.shape(h[name]) != first.shape for h in histories):
        return np.stack([np.asarray(h[name]) for h in histories], axis=1)   # (its own error)
    out = np.empty((first.shape[0], len(histories), *first.shape[1:]),
                   dtype=np.result_type(*[h[name] for h in histories]))
    for i, h in enumerate(histories):
        out[:, i] = h[name]
        if adopt:
            h[name] = out[:, i]
    return out
