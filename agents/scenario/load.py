"""Scenario files (TOML): loading, ``--set`` overrides, and validation of every key at once.

Precedence, in this one place: ``--set`` overrides > the scenario file > the defaults of
``SCHEMA`` (``reader``: the paper's Table 3 gains and Section 5 model). Every problem is
collected and raised together as one ``ScenarioError``. Without an ``[agent]`` table the
scenario needs the paper law's tables. With one it needs only ``name``, ``seed``, ``[time]``
and ``[graph]``, and any paper table it gives is still validated.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from zenform.agents.contract import PAPER_LAW, PAPER_TABLES
from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.formation import SHAPES
from zenform.agents.layouts import LAYOUTS
from zenform.agents.leader import TRAJECTORIES
from zenform.agents.scenario.deploy import read_deploy
from zenform.agents.scenario.faults import read_faults
from zenform.agents.scenario.graph import read_graph
from zenform.agents.scenario.reader import SCHEMA, _Reader
from zenform.agents.scenario.spec import (
    COMPENSATIONS,
    INTEGRATORS,
    LAWS,
    PREDICTORS,
    SIGNS,
    AgentSpec,
    ControllerSpec,
    FollowersSpec,
    FormationSpec,
    LeaderSpec,
    Scenario,
    TimeSpec,
    TriggerSpec,
)
from zenform.agents.triggers import BASES, BOUNDARIES, RULES, SLOPES

# ----------------------------------------------------------------------------- loading

#: what ``parse_override`` gives for ``KEY=`` (nothing after ``=``): remove the key
REMOVE = object()


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b=VALUE``: VALUE is TOML, or else a plain string (``law=finite_time`` works);
    ``a.b=`` with nothing after ``=`` is ``REMOVE`` (the key goes, its default applies;
    an empty string is ``a.b=""``)."""
    if "=" not in text:
        raise ScenarioError([Problem(text, text, "an override is KEY=VALUE, e.g. controller.law=finite_time")],
                            "--set")
    key, value = text.split("=", 1)
    key = key.strip()
    parsed: Any
    if not value.strip():
        parsed = REMOVE
    else:
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError([Problem(key, value, "not a dotted key")], "--set")
    return parts, parsed


def apply_overrides(data: dict[str, Any], overrides: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """Return a copy of the scenario data with ``--set`` overrides applied in order (the
    tables on an override's path are copied, so ``data`` itself is never changed). ``KEY=``
    removes KEY, so that one override can undo a key another makes invalid
    (``--set graph.type=random_geometric --set graph.k=``)."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for text in overrides:
        parts, value = parse_override(text)
        key = ".".join(parts)
        node = out
        for p in parts[:-1]:
            child = node.setdefault(p, {})
            if not isinstance(child, dict):
                raise ScenarioError([Problem(key, value, f"{p} is not a table")], "--set")
            node[p] = node = dict(child)
        if value is not REMOVE:
            node[parts[-1]] = value
        elif parts[-1] in node:
            del node[parts[-1]]
        else:
            raise ScenarioError([Problem(key, "", "not in the scenario (nor set before): nothing to remove")], "--set")
    return out


def load_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = ()) -> Scenario:
    """Read a scenario file, apply the overrides, validate everything; raise ScenarioError."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ScenarioError([Problem("file", str(path), exc.strerror or str(exc))], str(path)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError([Problem("toml", str(path), f"not valid TOML: {exc}")], str(path)) from None
    return scenario_from_dict(apply_overrides(data, overrides), source=str(path))


def scenario_from_dict(data: dict[str, Any], source: str = "scenario") -> Scenario:
    """Validate scenario data (as parsed from TOML) and build the frozen Scenario."""
    return build(_Reader(data, source))


# ----------------------------------------------------------------------------- sections

def _check_tables(r: _Reader) -> None:
    """Unknown top-level keys and sections, non-table sections, unknown keys in each."""
    top = [k for k in SCHEMA[""]] + [s for s in SCHEMA if s]
    r.unknown(r.data, top, "")
    for section in SCHEMA:
        if section and section in r.data:
            if not isinstance(r.data[section], dict):
                r.bad(section, r.data[section], "must be a table ([section])")
            else:
                r.unknown(r.data[section], list(SCHEMA[section]), section + ".")


def _runs_paper_law(r: _Reader) -> bool:
    """No ``[agent]`` table, or one naming the paper's law: the paper's tables are needed."""
    return not r.present("agent") or r.table("agent").get("class") == PAPER_LAW


def build(r: _Reader) -> Scenario:
    """Read every section (collecting problems), then raise them or build the Scenario."""
    _check_tables(r)
    name = r.get("", "name")
    seed = r.get("", "seed")
    compare = r.get("", "compare_with_paper")
    time = _time(r)
    paper = _runs_paper_law(r)
    adjacency, leader_w = read_graph(r, leader_required=paper)
    n = adjacency.shape[0] if adjacency is not None else None
    wanted = {s: paper or r.present(s) for s in PAPER_TABLES}
    leader = _leader(r) if wanted["leader"] else None
    formation = _formation(r, n) if wanted["formation"] else None
    followers = _followers(r, n) if wanted["followers"] else None
    controller = _controller(r) if wanted["controller"] else None
    trigger = _trigger(r) if wanted["trigger"] else None
    predictor, horizon = _predictor(r) if wanted["controller"] else ("off", 0.1)
    _check_model_trigger(r, trigger, predictor, paper)
    faults = read_faults(r, n, adjacency, time.duration)
    agent = _agent(r)
    read_deploy(r, n)
    if r.problems or adjacency is None or leader_w is None:     # None only beside a problem
        raise ScenarioError(r.problems, r.source)
    return Scenario(name=name, seed=seed, time=time, adjacency=adjacency, leader_weights=leader_w,
                    leader=leader, formation=formation, followers=followers,
                    controller=controller, trigger=trigger, resolved=r.resolved,
                    faults=faults, predictor=predictor, predictor_horizon=horizon,
                    agent=agent, compare_with_paper=compare)


def _time(r: _Reader) -> TimeSpec:
    duration = r.require("time", "duration")
    tick = r.get("time", "tick")
    substeps = r.get("time", "substeps")
    integrator = r.choice("time", "integrator", INTEGRATORS)
    spec = TimeSpec(duration, tick, substeps, integrator, r.get("time", "adaptive"),
                    r.get("time", "stability_factor"), r.get("time", "max_refine"))
    if duration is not None and tick is not None:
        ticks = duration / tick
        if not math.isfinite(ticks) or ticks > 1e12:
            r.bad("time.duration", duration, f"is more than 10^12 ticks (tick = {tick})")
        elif abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks) or round(ticks) < 1:
            r.bad("time.duration", duration, f"must be a whole number of ticks (tick = {tick})")
    return spec


def _leader(r: _Reader) -> LeaderSpec:
    trajectory = r.choice("leader", "trajectory", tuple(TRAJECTORIES))
    if trajectory is None and not r.given("leader", "trajectory"):
        r.bad("leader.trajectory", None, f"required: one of {', '.join(TRAJECTORIES)}")
    return LeaderSpec(trajectory, TRAJECTORIES.get(trajectory, -1), r.get("leader", "r"),
                      r.get("leader", "omega"), r.get("leader", "vz"),
                      r.get("leader", "origin"), r.get("leader", "velocity"))


def _formation(r: _Reader, n: int | None) -> FormationSpec | None:
    shape = r.choice("formation", "shape", tuple(SHAPES))
    if shape is None and not r.given("formation", "shape"):
        r.bad("formation.shape", None, f"required: one of {', '.join(SHAPES)}")
    radius = r.get("formation", "radius")
    omega = r.get("formation", "omega")
    phases = r.get("formation", "phases_deg")
    offsets = r.get("formation", "offsets")
    if n is None:
        return None
    if shape == "rotating_polygon":
        if phases is None:
            phases = np.arange(n) * 360.0 / n
            r.resolved.setdefault("formation", {})["phases_deg"] = phases.tolist()
        elif phases.shape != (n,):
            r.bad("formation.phases_deg", phases.tolist(), f"must have one phase per follower ({n})")
        offsets = np.zeros((n, 3))
    elif shape == "offsets":
        if offsets is None:
            if not r.given("formation", "offsets"):
                r.bad("formation.offsets", None, "required for shape = \"offsets\"")
            offsets = np.zeros((n, 3))
        elif offsets.shape != (n, 3):
            r.bad("formation.offsets", offsets.tolist(), f"must have one offset per follower ({n})")
        phases = np.zeros(n)
    else:
        return None
    return FormationSpec(shape, SHAPES[shape], n, radius, omega, np.deg2rad(phases), offsets)


def _positions(r: _Reader, n: int | None) -> np.ndarray | None:
    """``followers.positions`` as written, or generated by ``followers.layout``."""
    if not r.given("followers", "layout"):
        r.not_used("followers", ("scale", "seed"), "without followers.layout")
        written: np.ndarray | None = r.require("followers", "positions",
                                               "required (or followers.layout = circle, grid or random)")
        return written
    layout = r.choice("followers", "layout", tuple(LAYOUTS))
    if r.given("followers", "positions"):
        r.bad("followers.positions", r.table("followers")["positions"],
              "give either followers.positions or followers.layout, not both")
    if layout is None:
        return None
    if layout != "random":
        r.not_used("followers", ("seed",), f'by layout = "{layout}"')
    scale = r.get("followers", "scale")
    args = (scale, r.get("followers", "seed")) if layout == "random" else (scale,)
    if n is None or any(a is None for a in args):
        return None
    return LAYOUTS[layout](n, *args)


def _followers(r: _Reader, n: int | None) -> FollowersSpec | None:
    positions = _positions(r, n)
    scale = r.get("followers", "position_scale")
    if positions is not None and scale is not None:
        positions = positions * scale          # the initial-distance study scales these
    velocities = r.get("followers", "velocities")
    spec_args = [r.get("followers", k) for k in ("mass", "drag", "gravity", "disturbance_std")]
    if n is None or positions is None:
        return None
    if positions.shape != (n, 3):
        r.bad("followers.positions", positions.tolist(),
              f"must have one position per follower ({n}), has {positions.shape[0]}")
    if velocities is None:
        velocities = np.zeros((n, 3))
        r.resolved.setdefault("followers", {})["velocities"] = velocities.tolist()
    elif velocities.shape != (n, 3):
        r.bad("followers.velocities", velocities.tolist(), f"must have one velocity per follower ({n})")
    return FollowersSpec(positions, velocities, *spec_args)


def _controller(r: _Reader) -> ControllerSpec:
    law = r.choice("controller", "law", LAWS)
    observer = r.choice("controller", "observer", LAWS)
    sign = r.choice("controller", "sign", SIGNS)
    p = r.get("controller", "p")
    q = r.get("controller", "q")
    if p is not None and not 0 < p < 1:
        r.bad("controller.p", p, "must lie in (0, 1) (fixed-time exponent, Lemma 1)")
    if q is not None and q <= 1:
        r.bad("controller.q", q, "must be > 1 (fixed-time exponent, Lemma 1)")
    gains = {k: r.get("controller", k) for k in ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k9", "gamma")}
    return ControllerSpec(law=law, observer=observer, sign=sign,
                          tanh_width=r.get("controller", "tanh_width"), p=p, q=q,
                          tf=r.get("controller", "tf"), a=r.get("controller", "a"), **gains)


#: the trigger-family keys (agents/triggers.py), read only when given (``_trigger``)
FAMILY_KEYS = ("rule", "check_every", "check_from", "eps_rel", "beta", "sigma", "theta", "eta0", "boundary",
               "boundary_width", "basis", "slope", "slope_tau")


def _trigger(r: _Reader) -> TriggerSpec:
    fam = {key: r.get("trigger", key) if r.given("trigger", key) else SCHEMA["trigger"][key][1]
           for key in FAMILY_KEYS}
    for key, options in (("rule", RULES), ("boundary", BOUNDARIES), ("basis", BASES),
                          ("slope", SLOPES)):
        if fam[key] is not None and fam[key] not in options:
            r.choice("trigger", key, options)       # records the problem with a did-you-mean
            fam[key] = SCHEMA["trigger"][key][1]
    fam = {k: (SCHEMA["trigger"][k][1] if v is None else v) for k, v in fam.items()}
    spec = TriggerSpec(r.get("trigger", "eps_x"), r.get("trigger", "eps_v"),
                       r.mode("trigger", "loss_compensation", COMPENSATIONS, "linear"),
                       r.get("trigger", "silence_ticks"), r.get("trigger", "period_ticks"), **fam)
    if (spec.period_ticks or 0) > 0 and not spec.paper:     # None: already reported
        r.bad("trigger.period_ticks", spec.period_ticks,
              "is the periodic-broadcast baseline and replaces the trigger: not with rule, "
              "check_every, eps_rel or slope")
    if spec.boundary == "tanh" and spec.rule != "dynamic":
        r.bad("trigger.boundary", spec.boundary, "'tanh' acts on the dynamic rule's budget only "
              "(a monotone layer leaves a threshold crossing unchanged): set rule = \"dynamic\"")
    if r.given("trigger", "basis") and spec.rule != "dynamic":
        r.bad("trigger.basis", spec.basis, "is the dynamic rule's error: set rule = \"dynamic\"")
    for key in ("beta", "sigma", "theta", "eta0", "boundary_width"):
        if r.given("trigger", key) and spec.rule != "dynamic":
            r.bad(f"trigger.{key}", getattr(spec, key), "is a dynamic-rule key: set rule = \"dynamic\"")
    if r.given("trigger", "check_from") and spec.check_every == 1:
        r.bad("trigger.check_from", spec.check_from, "is where the checking grid starts: "
              "set check_every > 1")
    if r.given("trigger", "slope_tau") and spec.slope not in ("filtered", "smoothed"):
        r.bad("trigger.slope_tau", spec.slope_tau, "is the low-pass time constant: "
              "set slope = \"filtered\" or \"smoothed\"")
    return spec


def _check_model_trigger(r: _Reader, trigger: TriggerSpec | None, predictor: str, paper: bool) -> None:
    """The model-based trigger predicts what the receivers' ``"age"`` predictor holds: the
    paper's law needs ``controller.predictor = true`` for the two to be the same hold."""
    uses_model = trigger is not None and (trigger.rule == "model"
                                          or (trigger.rule == "dynamic" and trigger.basis == "model"))
    if paper and uses_model and predictor != "age" and trigger is not None:
        r.bad("trigger.rule", trigger.rule, "the model-based trigger predicts the receivers' hold: "
              "it needs controller.predictor = true (\"age\"), got " + repr(predictor))


def _predictor(r: _Reader) -> tuple[str, float]:
    return r.mode("controller", "predictor", PREDICTORS, "age"), r.get("controller", "predictor_horizon")


def _agent(r: _Reader) -> AgentSpec | None:
    """The ``[agent]`` table: ``class`` a non-empty "module:attr" or registered name (not
    imported here: ``agents/contract.py`` does), ``params`` a free table."""
    if not isinstance(r.data.get("agent"), dict):
        return None                 # absent, or reported as not a table
    cls = r.get("agent", "class")
    params = r.get("agent", "params")
    raw = r.table("agent").get("class")
    what = "'module:attr' (e.g. \"mylaws.consensus:EventConsensus\") or the name of a registered law"
    if raw is None:
        r.bad("agent.class", None, f"required: {what}")
    elif not isinstance(cls, str):
        r.bad("agent.class", raw, f"must be a string: {what}")
        cls = None
    elif not cls.strip() or cls != cls.strip():
        r.bad("agent.class", raw, f"must be a non-empty string without surrounding spaces: {what}")
        cls = None
    elif ":" in cls and not all(part.strip() for part in cls.split(":", 1)):
        r.bad("agent.class", raw, f"must be {what}: both sides of ':' non-empty")
        cls = None
    if cls is None or params is None:
        return None
    return AgentSpec(cls, params)
