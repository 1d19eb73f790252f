"""One follower as an object: its parameters, state, disturbance stream, trigger and record.

The paper's law as one implementation of the agent contract (``agents/contract.py``), the
one a scenario without an ``[agent]`` table runs. The in-process reference engine and every
distributed agent process drive the same ``FollowerAgent`` through ``step(k, held)``, so the
two engines run the same code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from zenform.agents import kernel, params
from zenform.agents.errors import DivergenceError
from zenform.agents.formation import formation_offset
from zenform.agents.leader import leader_state
from zenform.agents.predictor import agent_thresholds, forced_broadcast
from zenform.agents.scenario import Scenario
from zenform.agents.sign import SGN, TANH
from zenform.agents.trigger import should_trigger
from zenform.agents.triggers import Trigger, config_from_spec, filtered_slope, slope_gain

#: ticks of disturbance drawn at once (the values are the same as drawing tick by tick): by
#: the reference engine, per compiled call; by a stepped agent (``FollowerAgent.step``, each
#: distributed node) ``STEP_NOISE_CHUNK`` at a time, so that no tick of a paced run pays for
#: 512 ticks of draws (512 x substeps x 3 normals: a few ms, every 512th tick late)
NOISE_CHUNK = 512
STEP_NOISE_CHUNK = 16


@dataclass
class AgentState:
    """Named views into the (4, 3) state buffer the kernel integrates."""

    buffer: np.ndarray

    @property
    def position(self) -> np.ndarray:
        return self.buffer[kernel.X]

    @property
    def velocity(self) -> np.ndarray:
        return self.buffer[kernel.V]

    @property
    def observer(self) -> np.ndarray:
        """``delta_i`` of eq. (4)."""
        return self.buffer[kernel.DELTA]

    @property
    def filter(self) -> np.ndarray:
        """``alpha_f,i`` of eq. (15)."""
        return self.buffer[kernel.AF]


def agent_params(scenario: Scenario, index: int) -> params.AgentParams:
    """The kernel's parameter tuple for follower ``index``."""
    sc, tables = scenario, scenario.paper_tables
    c, followers, lead, shape = tables.controller, tables.followers, tables.leader, tables.formation
    nbr = np.array(scenario.neighbours(index), dtype=np.int64)
    a = scenario.adjacency[index, nbr].astype(float)
    b = float(scenario.leader_weights[index])
    rows = {name: getattr(c, name) for name in params.VEC_ROWS[:10]}
    if c.observer == "finite_time":          # Remark 3: the finite-time observer has no sig^q term
        rows["k2"] = np.zeros(3)
    rows.update(drag=followers.drag, gravity=followers.gravity,
                leader_origin=lead.origin, leader_velocity=lead.velocity)
    vec = np.ascontiguousarray([rows[name] for name in params.VEC_ROWS], dtype=float)
    return params.AgentParams(
        index=index, nbr=nbr, a=a, b=b, degree=float(a.sum() + b), vec=vec,
        tf=c.tf, a_f=c.a, p=c.p, q=c.q, use_q=1.0 if c.law == "fixed_time" else 0.0,
        sign_mode=TANH if c.sign == "tanh" else SGN, width=c.tanh_width,
        input_gain=1.0 / followers.mass,
        leader_code=lead.code, leader_r=lead.r, leader_omega=lead.omega,
        leader_vz=lead.vz,
        shape_code=shape.code, radius=shape.radius, shape_omega=shape.omega,
        phases=shape.phases.copy(), offsets=np.ascontiguousarray(shape.offsets),
        tick=sc.time.tick, substeps=sc.time.substeps,
        integrator=params.RK4 if sc.time.integrator == "rk4" else params.EULER,
        adaptive=bool(sc.time.adaptive), stability_factor=sc.time.stability_factor,
        max_refine=sc.time.max_refine)


def disturbance_streams(scenario: Scenario) -> list[np.random.Generator]:
    """One generator per follower: ``SeedSequence(seed).spawn(N)``."""
    children = np.random.SeedSequence(scenario.seed).spawn(scenario.n_followers)
    return [np.random.default_rng(s) for s in children]


def disturbance_stream(scenario: Scenario, index: int) -> np.random.Generator:
    """Follower ``index``'s generator of ``disturbance_streams``, built alone: the child
    ``spawn(N)[index]`` is ``SeedSequence(seed, spawn_key=(index,))``."""
    return np.random.default_rng(np.random.SeedSequence(scenario.seed, spawn_key=(int(index),)))


class Disturbance:
    """Follower i's ``d_i`` (Section 5): one Gaussian draw per substep and axis, scaled by
    ``disturbance_std``, from its own generator, drawn ``NOISE_CHUNK`` (or ``STEP_NOISE_CHUNK``) ticks at a time
    (the values do not depend on the chunking: the generator fills in order)."""

    def __init__(self, rng: np.random.Generator, std: np.ndarray, substeps: int):
        self._rng = rng
        self._std = np.asarray(std, dtype=float)
        self.substeps = int(substeps)
        self.drawn = 0                  # ticks drawn so far

    def fill(self, out: np.ndarray) -> None:
        """Draw the next ``len(out)`` ticks into ``out`` (T, substeps, 3), in place."""
        self._rng.standard_normal(out=out)
        out *= self._std
        self.drawn += len(out)


class KernelBuffers(NamedTuple):
    """The arrays the compiled step reads and writes in place (``kernel.agent_step``), for
    an engine that steps a group of agents in one compiled call (``runtime/engine/reference.py``):
    it stacks them, runs, and writes them back with ``restore``."""

    packed: params.Packed  # params.pack(agent_params)
    state: np.ndarray      # (4, 3) x, v, delta, alpha_f
    last: np.ndarray       # (6,) the last broadcast
    record: np.ndarray     # (5, n_ticks + 1, 3), rows kernel.RECORD_ROWS
    aux_first: np.ndarray  # (4, 3)
    aux_last: np.ndarray   # (4, 3)


class FollowerAgent:
    """Follower ``index`` of a scenario, stepped one tick at a time."""

    #: its broadcast is ``x, x'`` (B = 6): the runtime may hold it predicted (``contract.CAPABILITIES``)
    supports_predictor = True
    #: how its results read (``contract.PRESENTATION``): SI units of its series, the paper it is
    units = {"x": "m", "v": "m/s", "u": "N", "error": "m", "w": "m/s²", "w_hat": "m/s²"}
    title = "Distributed event-triggered fixed-time formation control (Yue et al., Mathematics 2026, 14(4), 588)"

    def __init__(self, scenario: Scenario, index: int, *, compiled: bool = True):
        self.scenario = scenario
        self._tables = tables = scenario.paper_tables
        self.index = index
        self.params = agent_params(scenario, index)
        self.neighbours = scenario.neighbours(index)
        self._compiled = compiled
        self._packed = params.pack(self.params) if compiled else None
        self._tick_fn = kernel.agent_tick if compiled else kernel.agent_tick_numpy
        # (11)'s thresholds; tightened by the loss-aware trigger, infinite for the periodic baseline
        self._eps = agent_thresholds(scenario, index)
        tr = tables.trigger
        self._forcing = tr.period_ticks > 0 or tr.loss_compensation == "silence"
        # any other family (agents/triggers.py) is decided here after the step, the kernel
        # then told infinite thresholds; the paper's (11) stays inside the compiled call
        self._trigger: Trigger | None = None
        self._kernel_eps = self._eps
        self._relative = False
        self._slope_mode = "velocity"
        self.disturbance = Disturbance(disturbance_stream(scenario, index),
                                       tables.followers.disturbance_std, scenario.time.substeps)
        self._noise = np.empty((0, scenario.time.substeps, 3))
        self._noise_start = 0
        self.state = AgentState(np.zeros((4, 3)))
        self.state.position[:] = tables.followers.positions[index]
        self.state.velocity[:] = tables.followers.velocities[index]
        self.state.observer[:] = self.state.velocity   # Pi(0) = 0: W_hat(0) = 0
        self._last = self.initial_broadcast()
        if not tr.paper:
            cfg = config_from_spec(tr, self._eps, tick=scenario.time.tick,
                                   horizon=scenario.predictor_horizon)
            self._trigger = Trigger(cfg, self._last[:3], self._last[3:])
            self._kernel_eps = (math.inf, math.inf)
            self._relative = cfg.eps_rel > 0
            self._slope_mode = cfg.slope
            self._slope_gain = slope_gain(cfg.slope_tau, cfg.tick)
            self._slope_tau = cfg.slope_tau
        self._slope = self.state.velocity.copy()      # the "filtered" slope's state, s(0) = x'(0)
        self._smooth_x = self.state.position.copy()   # the "smoothed" position's state
        n = scenario.n_ticks + 1
        # one (5, n, 3) buffer, rows kernel.RECORD_ROWS, that the compiled step writes
        self._rec_buf = np.full((len(kernel.RECORD_ROWS), n, 3), np.nan)
        self._rec = {name: self._rec_buf[r] for r, name in enumerate(kernel.RECORD_ROWS)}
        self._rec["x"][0] = self.state.position
        self._rec["v"][0] = self.state.velocity
        self._aux_first = np.zeros((4, 3))
        self._aux_last = np.zeros((4, 3))
        self._started = False
        self.trigger_ticks: list[int] = []
        self.max_refine_seen = 1

    @property
    def thresholds(self) -> tuple:
        """(eps_x, eps_v): the trigger thresholds of (11) this follower uses (tightened by the
        loss-aware trigger, infinite for the periodic baseline)."""
        return self._eps

    def initial_broadcast(self) -> np.ndarray:
        """(6,): x(0), x'(0); known to the neighbours at t = 0 without a message."""
        return np.concatenate([self.state.position, self.state.velocity])

    def broadcast(self) -> np.ndarray:
        """(6,): the state sent at the last trigger instant (``x^c, x'^c``)."""
        return self._last.copy()

    def _noise_for(self, k: int) -> np.ndarray:
        i = k - self._noise_start
        if i >= len(self._noise) or i < 0:
            if k != self.disturbance.drawn:
                raise ValueError(f"ticks must be stepped in order (asked {k})")
            self._noise_start = k
            self._noise = np.empty((STEP_NOISE_CHUNK, self.disturbance.substeps, 3))
            self.disturbance.fill(self._noise)
            i = 0
        return self._noise[i]

    def start(self, held: np.ndarray) -> None:
        """What the first ``step`` does first: ``alpha_f(0) = alpha(0)`` with the
        neighbours' initial broadcasts ``held`` (K, 6)."""
        if not self._started:
            kernel.initial_filter(self.params, self.state.buffer,
                                  np.ascontiguousarray(held, dtype=float).reshape(len(self.neighbours), 6))
            self._started = True

    def kernel_buffers(self) -> KernelBuffers:
        """The compiled step's in-place arrays (the agent's own, not copies)."""
        if self._packed is None:
            raise ValueError("kernel_buffers needs a compiled agent")
        return KernelBuffers(self._packed, self.state.buffer, self._last, self._rec_buf,
                             self._aux_first, self._aux_last)

    def add_triggers(self, ticks, max_refine: int) -> None:
        """Record trigger ticks and the largest refinement of steps made outside ``step``."""
        self.trigger_ticks.extend(int(k) for k in ticks)
        self.max_refine_seen = max(self.max_refine_seen, int(max_refine))

    def step(self, k: int, held: np.ndarray) -> bool:
        """Integrate tick k with the neighbours' broadcasts ``held`` (K, 6) in neighbour
        order; return True if the agent triggers (broadcasts) at the end of the tick."""
        held = np.ascontiguousarray(held, dtype=float).reshape(len(self.neighbours), 6)
        buf = self.state.buffer
        self.start(held)
        if self._packed is not None:    # compiled: tick, record rows and trigger (11) in one call
            status, refine, fired = kernel.agent_step(
                *self._packed, k, buf, held, self._noise_for(k), self._aux_first, self._aux_last,
                self._rec_buf, self._last, *self._kernel_eps)
        else:
            status, refine = self._tick_fn(self.params, k, buf, held, self._noise_for(k),
                                           self._aux_first, self._aux_last)
        self.max_refine_seen = max(self.max_refine_seen, refine)
        if status != kernel.OK:
            detail = ("non-finite or exploding state" if status == kernel.DIVERGED else
                      f"needs {refine} sub-substeps, above time.max_refine = {self.params.max_refine}")
            raise DivergenceError(self.index, k, k * self.params.tick, detail)
        if not self._compiled:      # the readable form of kernel._record_and_trigger
            rec = self._rec
            if k == 0:
                rec["u"][0], rec["w_hat"][0], rec["w"][0] = self._aux_first[:3]
            rec["x"][k + 1] = buf[kernel.X]
            rec["v"][k + 1] = buf[kernel.V]
            rec["u"][k + 1], rec["w_hat"][k + 1], rec["w"][k + 1] = self._aux_last[:3]
            x, v = buf[kernel.X], buf[kernel.V]
            fired = should_trigger(x, v, self._last[:3], self._last[3:], *self._kernel_eps)   # (11)
            if fired:
                self._last[:3] = x
                self._last[3:] = v
        if self._trigger is not None:
            fired = self._family_decides(k, held)
        if not fired and self._forcing and forced_broadcast(
                self.scenario, k, self.trigger_ticks[-1] if self.trigger_ticks else -1):
            trigger = self._trigger
            pos = self.broadcast_position() if trigger is not None else buf[kernel.X]
            slope = self.slope() if trigger is not None else buf[kernel.V]
            self._last[:3] = pos                # periodic baseline or silence re-broadcast
            self._last[3:] = slope
            fired = True
            if trigger is not None:
                trigger.reset(k, pos, slope)
        if fired:
            self.trigger_ticks.append(k)
            return True
        return False

    def slope(self) -> np.ndarray:
        """The ``x'^c`` a broadcast now would carry (``trigger.slope``): the velocity, its
        low-passed value, or the filtered virtual control ``alpha_f`` of (15)."""
        if self._slope_mode in ("filtered", "smoothed"):
            return self._slope
        if self._slope_mode == "virtual":
            return self.state.filter
        return self.state.velocity

    def broadcast_position(self) -> np.ndarray:
        """The ``x^c`` a broadcast now would carry: the position, or with ``slope =
        "smoothed"`` its low-passed value advanced by the filter's lag, ``x_f + tau s``."""
        if self._slope_mode == "smoothed":
            return self._smooth_x + self._slope_tau * self._slope
        return self.state.position

    def _family_decides(self, k: int, held: np.ndarray) -> bool:
        """A trigger family's decision at the end of tick k (agents/triggers.py); the
        trigger's ``x'`` is the slope the broadcast carries (``slope``)."""
        if self._slope_mode in ("filtered", "smoothed"):
            self._slope = filtered_slope(self._slope, self.state.velocity, self._slope_gain)
        if self._slope_mode == "smoothed":
            self._smooth_x = filtered_slope(self._smooth_x, self.state.position, self._slope_gain)
        x, v = self.broadcast_position(), self.slope()
        local = self.local_error(k, held) if self._relative else None
        assert self._trigger is not None     # step asks only an agent with a trigger family
        fired = self._trigger.decide(k, x, v, local)
        if fired:
            self._last[:3] = x
            self._last[3:] = v
        return fired

    def local_error(self, k: int, held: np.ndarray) -> tuple[float, float]:
        """``(||z_x||, ||z_v||)`` at ``t = (k+1) h``, the local formation error the relative
        thresholds scale with: ``z = sum_j a_ij ((x_i - sigma_i) - (x_hat_j - sigma_j))
        + b_i (x_i - x_0 - sigma_i)``, with the neighbours' held states (and likewise for
        the velocities); the signal of Dimarogonas, Frazzoli, Johansson (2012), formation form."""
        p, f = self.params, self._tables.formation
        t = (k + 1) * p.tick

        def offset(j):
            return np.array(formation_offset(f.code, f.radius, f.omega, f.phases, f.offsets, j, t))

        own = np.concatenate([self.state.position, self.state.velocity]) - offset(self.index)
        z = np.zeros(6)
        for r, j in enumerate(self.neighbours):
            z += p.a[r] * (own - (held[r] - offset(j)))
        if p.b > 0:
            lead = self._tables.leader
            x0 = np.array(leader_state(lead.code, lead.r, lead.omega, lead.vz, lead.origin,
                                       lead.velocity, t), dtype=float)
            z += p.b * (own - x0)
        return float(np.linalg.norm(z[:3])), float(np.linalg.norm(z[3:]))

    def history(self) -> dict[str, np.ndarray]:
        """The recorded rows at tick boundaries t = k*tick, k = 0..n_ticks, each (K, 3)."""
        return {name: arr.copy() for name, arr in self._rec.items()}
