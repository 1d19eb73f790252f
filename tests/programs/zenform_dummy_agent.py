"""A tiny deterministic follower with the ``FollowerAgent`` interface, for runtime tests.

Each agent is pulled toward the mean of the positions it holds and pushed by its own
sinusoid; it triggers when its state has moved more than ``threshold`` from its last
broadcast. Cheap (a few µs a tick), so tests and benchmarks measure the transport.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class DummyTime:
    tick: float = 0.01


@dataclass(frozen=True)
class DummyScenario:
    adjacency: np.ndarray
    n_ticks: int
    time: DummyTime = field(default_factory=DummyTime)
    seed: int = 0
    threshold: float = 0.05

    name: str = "dummy"
    # the rest of what the runtime reads from any scenario (ScenarioLike, agents/scenario/spec.py)
    plain: bool = True       # no faults, no extension
    agent: None = None
    leader: None = None
    formation: None = None

    @property
    def n_followers(self) -> int:
        return self.adjacency.shape[0]

    @property
    def resolved(self) -> dict:
        """What a run directory's manifest records (only an aborted run's is written)."""
        return {"n_followers": self.n_followers, "n_ticks": self.n_ticks, "seed": self.seed}


def ring(n: int, n_ticks: int, **kw) -> DummyScenario:
    """Each follower listens to its two ring neighbours."""
    a = np.zeros((n, n))
    for i in range(n):
        a[i, (i - 1) % n] = a[i, (i + 1) % n] = 1.0
    return DummyScenario(a, n_ticks, **kw)


class DummyAgent:
    def __init__(self, scenario: DummyScenario, index: int):
        self.index = index
        a = scenario.adjacency
        self.neighbours = tuple(int(j) for j in np.flatnonzero(a[index] > 0) if j != index)
        rng = np.random.default_rng(np.random.SeedSequence(scenario.seed).spawn(a.shape[0])[index])
        self.x = rng.uniform(-1.0, 1.0, 3)
        self.v = np.zeros(3)
        self.dt = scenario.time.tick
        self.threshold = getattr(scenario, "threshold", 0.05)
        self.omega = 1.0 + 0.25 * index
        self._last = self.initial_broadcast()
        self.trigger_ticks: list[int] = []
        n = scenario.n_ticks + 1
        self._x = np.full((n, 3), np.nan)
        self._x[0] = self.x
        self._held = np.full((n, max(len(self.neighbours), 1) * 6), np.nan)

    def initial_broadcast(self) -> np.ndarray:
        return np.concatenate([self.x, self.v])

    def broadcast(self) -> np.ndarray:
        return self._last.copy()

    def step(self, k: int, held: np.ndarray) -> bool:
        held = np.asarray(held, dtype=float).reshape(len(self.neighbours), 6)
        self._held[k, : held.size] = held.ravel()
        target = held[:, :3].mean(axis=0) if len(held) else np.zeros(3)
        force = np.sin(self.omega * k * self.dt + np.arange(3))
        self.v = 2.0 * (target - self.x) + force
        self.x = self.x + self.dt * self.v
        self._x[k + 1] = self.x
        now = np.concatenate([self.x, self.v])
        if np.abs(now - self._last).max() > self.threshold:
            self._last = now
            self.trigger_ticks.append(k)
            return True
        return False

    def history(self) -> dict[str, np.ndarray]:
        return {"x": self._x, "held": self._held}


class VectorAgent:
    """Event-triggered average consensus of single integrators on a B-vector (a plug-in law
    whose broadcast is not the paper's 6): ``x' = sum_j (x_hat_j - x_hat_i)``, broadcast when
    ``|x - x_hat_i|`` exceeds the threshold. ``B`` is the class's."""

    B = 1

    def __init__(self, scenario: DummyScenario, index: int):
        a = scenario.adjacency
        self.neighbours = tuple(int(j) for j in np.flatnonzero(a[index] > 0) if j != index)
        rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 7]).spawn(a.shape[0])[index])
        self.x = rng.uniform(-1.0, 1.0, self.B)
        self.dt = scenario.time.tick
        self.threshold = getattr(scenario, "threshold", 0.05)
        self._last = self.x.copy()
        self._rec = np.full((scenario.n_ticks + 1, self.B), np.nan)
        self._rec[0] = self.x

    def initial_broadcast(self) -> np.ndarray:
        return self.x.copy()

    def broadcast(self) -> np.ndarray:
        return self._last.copy()

    def step(self, k: int, held: np.ndarray) -> bool:
        held = np.asarray(held, dtype=float).reshape(len(self.neighbours), self.B)
        self.x = self.x + self.dt * (held - self._last).sum(axis=0)
        self._rec[k + 1] = self.x
        if np.abs(self.x - self._last).max() > self.threshold:
            self._last = self.x.copy()
            return True
        return False

    def history(self) -> dict[str, np.ndarray]:
        return {"x": self._rec}


class ScalarAgent(VectorAgent):
    B = 1


class WideAgent(VectorAgent):
    B = 10          # 16 items in the State body: msgpack's array16 head
