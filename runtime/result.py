"""The outcome of a run, the same for every engine: arrays at tick boundaries and triggers."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from zenform.agents.agent import formation_error_series
from zenform.agents.scenario import Scenario

SERIES = ("x", "v", "u", "error", "w_hat", "w")


@dataclass
class SimResult:
    """``t`` (K,) and (K, N, 3) series sampled at t = k*tick, k = 0..n_ticks.

    ``trigger_ticks[i]`` holds the ticks k at whose end follower i broadcast (its trigger
    instants are ``(k + 1) * tick``); t = 0 is not a trigger.
    """

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    u: np.ndarray
    error: np.ndarray
    w_hat: np.ndarray
    w: np.ndarray
    trigger_ticks: list[np.ndarray]
    info: dict = field(default_factory=dict)

    @classmethod
    def from_histories(cls, scenario: Scenario, histories: list[dict], trigger_ticks: list,
                       info: dict | None = None) -> "SimResult":
        """Assemble per-agent histories (FollowerAgent.history()) into one result."""
        t = np.arange(scenario.n_ticks + 1) * scenario.time.tick
        stack = {name: np.stack([h[name] for h in histories], axis=1) for name in ("x", "v", "u", "w_hat", "w")}
        error = formation_error_series(scenario, t, stack["x"])
        return cls(t=t, error=error, trigger_ticks=[np.asarray(k, dtype=np.int64) for k in trigger_ticks],
                   info=dict(info or {}), **stack)

    @property
    def n_followers(self) -> int:
        return self.x.shape[1]

    def trigger_times(self, tick: float) -> list[np.ndarray]:
        return [(k + 1) * tick for k in self.trigger_ticks]

    def arrays(self) -> dict[str, np.ndarray]:
        """What ``timeseries.npz`` holds."""
        out = {"t": self.t, **{name: getattr(self, name) for name in SERIES}}
        agents = np.concatenate([np.full(len(k), i) for i, k in enumerate(self.trigger_ticks)]
                                or [np.zeros(0)]).astype(np.int64)
        ticks = np.concatenate(self.trigger_ticks or [np.zeros(0)]).astype(np.int64)
        out["trigger_agent"] = agents
        out["trigger_tick"] = ticks
        return out

    @classmethod
    def from_arrays(cls, arrays, info: dict | None = None) -> "SimResult":
        n = arrays["x"].shape[1]
        agents, ticks = arrays["trigger_agent"], arrays["trigger_tick"]
        return cls(t=arrays["t"], trigger_ticks=[ticks[agents == i] for i in range(n)],
                   info=dict(info or {}), **{name: arrays[name] for name in SERIES})
