"""The scenario as frozen dataclasses: what every engine and law reads once it is validated.

Built only by the loader (``agents/scenario/load.py``); the fault schema's dataclasses are in
``agents/scenario/faults.py``. A scenario with an ``[agent]`` table (a plug-in law) may leave
out the paper's tables: ``leader``, ``formation``, ``followers``, ``controller`` and
``trigger`` are then None. ``ScenarioLike`` is what the runtime reads from any scenario.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from zenform.agents import graphs
from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.scenario.faults import NO_FAULTS, FaultsSpec

INTEGRATORS = ("euler", "rk4")
LAWS = ("fixed_time", "finite_time")
SIGNS = ("sgn", "tanh")
#: controller.predictor: false = "off"; true = "age" (extrapolate over the message's whole
#: age, bridges delays and losses); "delay" (only over the delivery delay)
PREDICTORS = ("off", "age", "delay")
#: trigger.loss_compensation: false = "off"; true = "linear" (eps (1 - p)); "sqrt"
#: (eps sqrt(1 - p)); "silence" (re-broadcast after silence_ticks without a broadcast)
COMPENSATIONS = ("off", "linear", "sqrt", "silence")


@dataclass(frozen=True)
class TimeSpec:
    duration: float
    tick: float
    substeps: int
    integrator: str
    adaptive: bool
    stability_factor: float
    max_refine: int

    @property
    def n_ticks(self) -> int:
        return int(round(self.duration / self.tick))

    @property
    def substep(self) -> float:
        return self.tick / self.substeps


@dataclass(frozen=True)
class LeaderSpec:
    trajectory: str
    code: int
    r: float
    omega: float
    vz: float
    origin: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class FormationSpec:
    shape: str
    code: int
    n: int
    radius: float
    omega: float
    phases: np.ndarray       # (N,) radians
    offsets: np.ndarray      # (N, 3)


@dataclass(frozen=True)
class FollowersSpec:
    positions: np.ndarray    # (N, 3)
    velocities: np.ndarray   # (N, 3)
    mass: float
    drag: np.ndarray         # (3,) diagonal of C
    gravity: np.ndarray      # (3,)
    disturbance_std: np.ndarray  # (3,)


@dataclass(frozen=True)
class ControllerSpec:
    law: str
    observer: str
    sign: str
    tanh_width: float
    p: float
    q: float
    k1: np.ndarray
    k2: np.ndarray
    k3: np.ndarray
    k4: np.ndarray
    k5: np.ndarray
    k6: np.ndarray
    k7: np.ndarray
    k8: np.ndarray
    k9: np.ndarray
    gamma: np.ndarray
    tf: float
    a: float


@dataclass(frozen=True)
class TriggerSpec:
    eps_x: float
    eps_v: float
    loss_compensation: str = "off"   # COMPENSATIONS
    silence_ticks: int = 20
    period_ticks: int = 0            # > 0: periodic broadcast every P ticks (baseline)
    # the trigger families of agents/triggers.py (docs/triggers.md); defaults = eq. (11)
    rule: str = "static"             # RULES: "static" (11), "model", "dynamic"
    check_every: int = 1             # c > 1: checked only at ticks k % c == 0 (Heemels et al.)
    check_from: float = 0.0          # s: the grid starts here; every tick is checked before
    eps_rel: float = 0.0             # eps + eps_rel ||z||, z the local formation error
    beta: float = 1.0                # dynamic: eta' = -beta eta - sigma psi(g)
    sigma: float = 1.0
    theta: float = 1.0               # dynamic: fire when theta g >= eta
    eta0: float = 0.0
    boundary: str = "none"           # BOUNDARIES: "tanh" = Remark 5's layer in psi (dynamic)
    boundary_width: float = 1.0
    basis: str = "static"            # BASES: the dynamic rule's error (last broadcast or hold)
    slope: str = "velocity"          # SLOPES: the x' a broadcast carries (raw or low-passed)
    slope_tau: float = 0.02          # s: the "filtered" slope's time constant

    @property
    def paper(self) -> bool:
        """The paper's eq. (11) exactly (decided inside the compiled kernel)."""
        return (self.rule == "static" and self.check_every == 1 and self.eps_rel == 0.0
                and self.slope == "velocity")


@dataclass(frozen=True)
class AgentSpec:
    """The ``[agent]`` table: the law's class and its free ``[agent.params]`` table.

    ``cls`` is ``"module:attr"`` or a name in the ``zenform.agents`` entry-point group; it is
    imported by ``agents/contract.py``, never here.
    """

    cls: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class PaperTables:
    """The tables the paper's law reads, every one present (``Scenario.paper_tables``)."""

    leader: LeaderSpec
    formation: FormationSpec
    followers: FollowersSpec
    controller: ControllerSpec
    trigger: TriggerSpec


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    time: TimeSpec
    adjacency: np.ndarray    # (N, N): a_ij > 0 means follower i hears follower j
    leader_weights: np.ndarray  # (N,): b_i (zeros when a plug-in law has no leader)
    leader: LeaderSpec | None
    formation: FormationSpec | None
    followers: FollowersSpec | None
    controller: ControllerSpec | None
    trigger: TriggerSpec | None
    resolved: dict[str, Any] = field(repr=False, compare=False)  # the scenario as TOML data, defaults filled
    faults: FaultsSpec = NO_FAULTS
    predictor: str = "off"           # PREDICTORS
    predictor_horizon: float = 0.1   # s: the predictor never extrapolates further
    agent: AgentSpec | None = None   # None: the paper's law
    compare_with_paper: bool = False  # the report sets the metrics beside the paper's Table 4

    @property
    def plain(self) -> bool:
        """No fault and no extension: the paper's scheme exactly (the grouped fast path)."""
        trigger_plain = self.trigger is None or (self.trigger.loss_compensation == "off"
                                                 and self.trigger.period_ticks == 0
                                                 and self.trigger.paper)
        return not self.faults.active and self.predictor == "off" and trigger_plain

    @property
    def paper_tables(self) -> PaperTables:
        """The paper's tables; a ``ScenarioError`` names each one missing (a plug-in law's
        scenario may leave them out)."""
        leader, formation, followers = self.leader, self.formation, self.followers
        controller, trigger = self.controller, self.trigger
        if leader is None or formation is None or followers is None or controller is None or trigger is None:
            given = zip(("leader", "formation", "followers", "controller", "trigger"),
                        (leader, formation, followers, controller, trigger))
            raise ScenarioError([Problem(name, None, "required by the paper's law") for name, spec in given
                                 if spec is None], self.name)
        return PaperTables(leader, formation, followers, controller, trigger)

    @property
    def agent_params(self) -> dict[str, Any]:
        """The ``[agent.params]`` table as a dict ({} without an ``[agent]`` table); a deep
        copy each call, so no agent can change what another one is handed."""
        return copy.deepcopy(self.agent.params) if self.agent is not None else {}

    @property
    def n_followers(self) -> int:
        return int(self.adjacency.shape[0])

    @property
    def n_ticks(self) -> int:
        return self.time.n_ticks

    def neighbours(self, i: int) -> tuple[int, ...]:
        return graphs.neighbours(self.adjacency, i)


class TickLike(Protocol):
    """The part of ``TimeSpec`` that every scenario's ``time`` has."""

    @property
    def tick(self) -> float: ...


class ScenarioLike(Protocol):
    """What the runtime reads from any scenario: ``Scenario``, and a test's stand-in
    (``tests/programs/zenform_dummy_agent.py``) alike."""

    @property
    def name(self) -> str: ...
    @property
    def seed(self) -> int: ...
    @property
    def time(self) -> TickLike: ...
    @property
    def adjacency(self) -> np.ndarray: ...
    @property
    def resolved(self) -> dict[str, Any]: ...
    @property
    def agent(self) -> AgentSpec | None: ...
    @property
    def leader(self) -> LeaderSpec | None: ...
    @property
    def formation(self) -> FormationSpec | None: ...
    @property
    def plain(self) -> bool: ...
    @property
    def n_followers(self) -> int: ...
    @property
    def n_ticks(self) -> int: ...
