"""Trigger families: eq. (11) and its extensions, as parts any law can reuse.

``Trigger`` decides at the end of each tick whether the agent broadcasts, by the rule of its
``TriggerConfig``: ``"static"`` (eq. (11), the paper's), ``"model"`` (against the receivers'
first-order hold) or ``"dynamic"`` (Girard 2015). Periodic checking (``check_every``,
``check_from``), relative thresholds (``eps_rel``), the broadcast slope (``slope``) and the
tanh boundary layer (``boundary``) compose with each rule. Each rule's equation,
inter-event bound and source: docs/triggers.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from zenform.agents.predictor import predict_held

RULES = ("static", "model", "dynamic")
#: the error a dynamic rule measures: against the last broadcast, or against the hold
BASES = ("static", "model")
BOUNDARIES = ("none", "tanh")
#: the slope ``x'^c`` a broadcast carries: the velocity, low-passed, or the filtered virtual control
SLOPES = ("velocity", "filtered", "virtual", "smoothed")


@dataclass(frozen=True)
class TriggerConfig:
    """One agent's trigger. ``basis`` is the error of ``"dynamic"`` (``"static"`` or
    ``"model"``); ``horizon`` and ``tick`` feed the model rule's hold."""

    rule: str = "static"
    eps_x: float = 0.01
    eps_v: float = 0.01
    eps_rel: float = 0.0
    check_every: int = 1
    check_from: float = 0.0
    beta: float = 1.0
    sigma: float = 1.0
    theta: float = 1.0
    eta0: float = 0.0
    boundary: str = "none"
    boundary_width: float = 1.0
    basis: str = "static"
    horizon: float = math.inf
    tick: float = 0.001
    slope: str = "velocity"
    slope_tau: float = 0.02

    @property
    def uses_model(self) -> bool:
        return self.rule == "model" or (self.rule == "dynamic" and self.basis == "model")


def grid_start(cfg: TriggerConfig) -> int:
    """The first tick of the checking grid: ``ceil(check_from / h)`` (every tick before)."""
    return int(math.ceil(cfg.check_from / cfg.tick - 1e-9))


def slope_gain(tau: float, tick: float) -> float:
    """``a = 1 - exp(-h / tau)``: the exact one-tick gain of ``s' = (x' - s) / tau`` with
    ``x'`` held over the tick (module docstring, "Broadcast slope")."""
    return -math.expm1(-tick / tau)


def filtered_slope(s, v, gain: float) -> np.ndarray:
    """One tick of the low-pass slope: ``s_{k+1} = s_k + a (x'_{k+1} - s_k)``."""
    s = np.asarray(s, dtype=float)
    return s + gain * (np.asarray(v, dtype=float) - s)


def excess(ex, ev, eps_x: float, eps_v: float) -> float:
    """``g = max(||e_x|| / eps_x, ||e_v|| / eps_v) - 1``: (11) fires iff ``g >= 0``."""
    gx = float(np.linalg.norm(ex)) / eps_x
    gv = float(np.linalg.norm(ev)) / eps_v if ev is not None else 0.0
    return max(gx, gv) - 1.0


def boundary_layer(g: float, mode: str, width: float) -> float:
    """Remark 5 in the trigger's signal: ``psi(g) = w tanh(g / w)`` or ``g``."""
    return width * math.tanh(g / width) if mode == "tanh" else g


def eta_step(eta: float, g_after: float, cfg: TriggerConfig) -> float:
    """Girard's internal variable over one tick (module docstring), clamped at 0."""
    h = cfg.tick
    psi = boundary_layer(g_after, cfg.boundary, cfg.boundary_width)
    return max(0.0, (1.0 - cfg.beta * h) * eta - h * cfg.sigma * psi)


def dynamic_fires(g: float, eta: float, theta: float) -> bool:
    """Girard's rule in excess form: ``g >= 0`` and ``theta g >= eta``."""
    return g >= 0.0 and theta * g >= eta


class Trigger:
    """One agent's trigger state: the last broadcast ``(x^c, x'^c)``, its tick ``k^c``
    (``-1`` for the t = 0 state every neighbour knows) and ``eta``.

    ``decide(k, x, v, local)`` is called once per tick, in order, after the agent has
    integrated tick k; True means "broadcast now", and the trigger has then recorded
    ``(x, v)`` as the new last broadcast. ``reset(k, x, v)`` records a broadcast made for
    another reason (a forced re-broadcast). ``v`` may be None for a law that broadcasts no
    velocity (the hold is then zero-order). Deterministic: equal inputs, equal decisions,
    which is what makes every engine agree.
    """

    def __init__(self, cfg: TriggerConfig, x0, v0=None):
        self.cfg = cfg
        self.xc = np.array(x0, dtype=float)
        self.vc = None if v0 is None else np.array(v0, dtype=float)
        self.kc = -1
        self.eta = float(cfg.eta0)

    @property
    def last(self) -> tuple:
        """``(x^c, x'^c, k^c)``: the last broadcast and the tick it was made at (copies)."""
        return self.xc.copy(), None if self.vc is None else self.vc.copy(), self.kc

    def reset(self, k: int, x, v=None) -> None:
        """Record a broadcast of ``(x, v)`` at the end of tick ``k``."""
        self.xc = np.array(x, dtype=float)
        self.vc = None if v is None else np.array(v, dtype=float)
        self.kc = int(k)

    def reference(self, k: int) -> np.ndarray:
        """What the neighbours will use for ``x`` in tick ``k + 1`` if nothing is sent now:
        the hold of the model rule, else the last broadcast."""
        if not self.cfg.uses_model or self.vc is None:
            return self.xc
        return predict_held(self.xc, self.vc, k + 1, self.kc, self.cfg.tick, self.cfg.horizon)

    def _excess(self, k: int, x, v, local) -> float:
        cfg = self.cfg
        zx, zv = local if local is not None else (0.0, 0.0)
        ex = np.asarray(x, dtype=float) - self.reference(k)
        ev = None if v is None or self.vc is None else np.asarray(v, dtype=float) - self.vc
        return excess(ex, ev, cfg.eps_x + cfg.eps_rel * zx, cfg.eps_v + cfg.eps_rel * zv)

    def decide(self, k: int, x, v=None, local=None) -> bool:
        """Broadcast at the end of tick k? ``local = (||z_x||, ||z_v||)`` feeds the relative
        thresholds (ignored when ``eps_rel = 0``)."""
        cfg = self.cfg
        on_grid = k % cfg.check_every == 0 or k < grid_start(cfg)
        if cfg.rule != "dynamic" and not on_grid:
            return False
        g = self._excess(k, x, v, local)
        if cfg.rule == "dynamic":
            fired = on_grid and dynamic_fires(g, self.eta, cfg.theta)
            self.eta = eta_step(self.eta, -1.0 if fired else g, cfg)
        else:
            fired = g >= 0.0
        if fired:
            self.reset(k, x, v)
        return fired


def config_from_spec(spec, eps: tuple[float, float], *, tick: float, horizon: float) -> TriggerConfig:
    """A ``TriggerConfig`` from a scenario's ``TriggerSpec`` and the thresholds the agent
    really uses (``predictor.agent_thresholds``: loss-compensated)."""
    return TriggerConfig(rule=spec.rule, eps_x=float(eps[0]), eps_v=float(eps[1]),
                         eps_rel=spec.eps_rel, check_every=spec.check_every,
                         check_from=spec.check_from, beta=spec.beta,
                         sigma=spec.sigma, theta=spec.theta, eta0=spec.eta0,
                         boundary=spec.boundary, boundary_width=spec.boundary_width,
                         basis=spec.basis, horizon=float(horizon), tick=float(tick),
                         slope=spec.slope, slope_tau=spec.slope_tau)


def scenario_trigger(scenario, index: int, x0, v0=None) -> Trigger:
    """Follower ``index``'s trigger from the scenario's ``[trigger]`` table (a plug-in law's
    entry point; the hold uses ``controller.predictor_horizon``). Without a ``[trigger]``
    table: the defaults, eq. (11) with ``eps_x = eps_v = 0.01``."""
    from zenform.agents.predictor import agent_thresholds
    if scenario.trigger is None:
        return Trigger(TriggerConfig(tick=scenario.time.tick, horizon=scenario.predictor_horizon), x0, v0)
    cfg = config_from_spec(scenario.trigger, agent_thresholds(scenario, index),
                           tick=scenario.time.tick, horizon=scenario.predictor_horizon)
    return Trigger(cfg, x0, v0)
