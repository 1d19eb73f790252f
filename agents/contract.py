"""The agent contract: what a law must provide for every engine to drive it.

A law is one class, built as ``Class(scenario, index)`` for follower ``index``. The engines
call only the four methods of ``Agent``; the delivery rule, faults, traffic accounting and
the run directory are theirs. A scenario names the class in its ``[agent]`` table, and
without one the paper's ``FollowerAgent`` runs. ``checked_agent_class(scenario)`` resolves
the law, checks ``[agent.params]`` against the parameters it declares (``Params``,
``law_params.py``) and the graph against what it needs (``needs_leader``), and steps
follower 0 once (``check_agent``), so a bad class, a mistyped parameter or a graph the law
cannot run on is rejected at load (``ScenarioError``, exit 2), never mid-run.
docs/write-your-own-law.md.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from importlib import metadata
from typing import Protocol, runtime_checkable

import numpy as np

from zenform.agents import graphs, law_params
from zenform.agents.errors import Problem, ScenarioError

#: the entry-point group in which installed packages register laws by name
ENTRY_POINT_GROUP = "zenform.agents"
#: the paper's law, run when a scenario has no ``[agent]`` table (the one name of it; the
#: ``paper`` entry point in pyproject.toml registers the same class)
PAPER_LAW = "zenform.agents.agent:FollowerAgent"
METHODS = ("initial_broadcast", "step", "broadcast", "history")
#: the optional group hook: ``step_group(agents, k, helds)``, a classmethod or staticmethod
#: that advances several followers of the class (one process's, in scale mode) over tick k,
#: follower ``agents[i]`` holding ``helds[i]``, and returns whether each broadcasts: what
#: ``agent.step(k, held)`` of each would do, bit for bit (without it each one ``step``s)
GROUP_HOOK = "step_group"
#: the scenario tables the paper's law reads (optional for a plug-in law)
PAPER_TABLES = ("leader", "formation", "followers", "controller", "trigger")


@runtime_checkable
class Agent(Protocol):
    """One follower of a distributed law, stepped one tick at a time.

    ``B`` is the broadcast length, the law's choice (a float64 vector on the wire); ``K``
    the number of neighbours, ``scenario.neighbours(index)``, in that order.
    """

    def initial_broadcast(self) -> np.ndarray:
        """(B,): what the neighbours hold during tick 0, known without a message."""

    def step(self, k: int, held: np.ndarray) -> bool:
        """Advance over tick k, [k*tick, (k+1)*tick], holding ``held`` (K, B), the
        neighbours' newest broadcasts; return True to broadcast at the end of tick k."""

    def broadcast(self) -> np.ndarray:
        """(B,): the vector sent when ``step`` returned True (read right after it)."""

    def history(self) -> dict[str, np.ndarray]:
        """Named records at the tick boundaries, each (n_ticks + 1, ...); an ``"error"``
        entry, if present, feeds the convergence metrics."""

    # Optional: ``warm_up(scenario, index)``, a classmethod or staticmethod that triggers any
    # JIT compilation before a distributed agent declares itself ready; ``Params``, a frozen
    # dataclass of its ``[agent.params]`` (``law_params.py``: names, types, defaults, ranges),
    # read with ``law_params.read_params``; and the capabilities (``CAPABILITIES``) as class
    # attributes.


#: what a law may declare as class attributes, with the contract's defaults (a law that
#: declares nothing gets these): ``supports_predictor``: its broadcast is a 3-D position
#: then velocity, so the runtime may hold a neighbour's position predicted from its age
#: (``controller.predictor``, Section 6); otherwise the raw broadcasts are held.
#: ``needs_leader``: the graph must hold a spanning tree rooted at the leader (Assumption 2,
#: ``graph.leader``); False (a leaderless law, e.g. consensus): a spanning tree rooted at
#: some follower (``graph_problems``). Either way no follower may be cut off.
CAPABILITIES = {"supports_predictor": False, "needs_leader": True}


@dataclass(frozen=True)
class LawInfo:
    """What the runtime knows of a law before it runs: the broadcast length B (measured on
    a follower's ``initial_broadcast()``) and the capabilities its class declares."""

    broadcast_length: int
    supports_predictor: bool = CAPABILITIES["supports_predictor"]
    needs_leader: bool = CAPABILITIES["needs_leader"]

    @classmethod
    def of(cls, agent) -> LawInfo:
        """The info of ``agent``'s law (an instance: B is measured on it)."""
        return cls(broadcast_length=int(np.size(agent.initial_broadcast())), **capabilities(agent))


#: how a law's results read, as class attributes (none declared: no unit, no title):
#: ``units``, {series name: unit} (``{"error": "m"}``), on the axes, metrics and ``--tol``;
#: ``title``, what the law is (and whose), as the subtitle of its reports
PRESENTATION = ("units", "title")


def law_units(law) -> dict[str, str]:
    """The units ``law`` (its class or an instance) declares, by series name; {} if none."""
    units = getattr(law, "units", None)
    return {str(k): str(v) for k, v in units.items()} if isinstance(units, dict) else {}


def law_title(law) -> str | None:
    """The title ``law`` declares (what it is and whose), or None."""
    title = getattr(law, "title", None)
    return title if isinstance(title, str) and title else None


def capabilities(law) -> dict[str, bool]:
    """What ``law`` (its class or an instance) declares of ``CAPABILITIES``; the contract's
    defaults for what it does not."""
    return {name: bool(getattr(law, name, default)) for name, default in CAPABILITIES.items()}


class AgentContractError(ScenarioError):
    """A law that cannot be run: not importable, or not keeping the contract."""

    def __init__(self, spec: str, reason: str):
        self.spec = spec
        self.reason = reason
        super().__init__([Problem("agent.class", spec, reason)], source="agent")


def _entry_point(name: str):
    found = [ep for ep in metadata.entry_points(group=ENTRY_POINT_GROUP) if ep.name == name]
    return found[0] if found else None


def registered_agents() -> dict[str, str]:
    """The laws installed under the ``zenform.agents`` entry-point group: name -> value."""
    return {ep.name: ep.value for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def load_agent_class(spec: str):
    """The class named by ``spec``: ``"module:attr"`` (attr may be dotted) or the name of an
    entry point in the ``zenform.agents`` group. Raises AgentContractError."""
    if not isinstance(spec, str) or not spec:
        raise AgentContractError(repr(spec), "agent.class must be 'module:attr' or a registered name")
    if ":" not in spec:
        ep = _entry_point(spec)
        if ep is None:
            known = ", ".join(sorted(registered_agents())) or "none"
            raise AgentContractError(spec, f"not 'module:attr' and no entry point {spec!r} in group "
                                           f"{ENTRY_POINT_GROUP!r} (registered: {known})")
        try:
            return ep.load()
        except Exception as exc:  # noqa: BLE001 - any import failure is the plug-in's
            raise AgentContractError(spec, f"entry point {ep.value!r} is not importable: "
                                           f"{type(exc).__name__}: {exc}") from exc
    mod, _, attr = spec.partition(":")
    try:
        obj = importlib.import_module(mod)
    except Exception as exc:  # noqa: BLE001
        raise AgentContractError(spec, f"module {mod!r} is not importable: {type(exc).__name__}: {exc}") from exc
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise AgentContractError(spec, f"module {mod!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def agent_spec_for(scenario) -> str:
    """The ``[agent] class`` of the scenario, else the paper's law."""
    spec = scenario.agent
    return spec.cls if spec is not None else PAPER_LAW


def agent_params_for(scenario) -> dict:
    """The ``[agent.params]`` table as a dict (empty without one)."""
    return dict(scenario.agent_params)


def agent_class_for(scenario):
    """The law the scenario runs (its ``[agent]`` table, else ``FollowerAgent``)."""
    return load_agent_class(agent_spec_for(scenario))


def checked_agent_class(scenario):
    """``agent_class_for`` and, for any law but the paper's, ``check_agent``: what an engine
    calls before it starts, so a bad class fails at load (AgentContractError), never mid-run."""
    cls = agent_class_for(scenario)
    spec = agent_spec_for(scenario)
    if cls is paper_law_class():
        missing = [name for name in PAPER_TABLES if getattr(scenario, name) is None]
        if missing:
            raise AgentContractError(spec, "the paper's law needs the scenario tables "
                                           + ", ".join(f"[{name}]" for name in missing))
        return cls
    named = spec if ":" in spec else f"{spec} = {_name(cls)}"
    _check_methods(cls, named)
    problems = graph_problems(scenario, capabilities(cls)["needs_leader"], named)
    params = law_params.declared(cls)
    if params is not None:
        problems += law_params.params_problems(params, agent_params_for(scenario), _short(cls))
    if problems:
        raise ScenarioError(problems, source=named)
    check_agent(cls, scenario, spec=named)
    return cls


def graph_problems(scenario, needs_leader: bool, law: str) -> list[Problem]:
    """What keeps the scenario's graph from running a law that needs (or not) a leader: a
    follower with no neighbour and no leader link; without a leader link at all, a law that
    needs one; for a leaderless law, no follower whose broadcasts reach all (a disconnected
    graph). A graph with leader links was checked at load (Assumption 2, ``scenario/graph.py``)."""
    a = np.asarray(scenario.adjacency, dtype=float)
    b = np.asarray(scenario.leader_weights, dtype=float)
    if a.shape[0] == 0:
        return []
    cut = np.flatnonzero(a.sum(axis=1) + b <= 0).tolist()
    problems = [Problem(f"graph.adjacency[{i}]", a[i].tolist(), f"follower {i} has no neighbour and no leader "
                        "link (d_i + b_i = 0)") for i in cut]
    if np.any(b > 0) or problems:
        return problems
    if needs_leader:
        return [Problem("graph.leader", None, f"{law} needs a leader: list the followers that hear it "
                        "(graph.leader = [0]), or, for a leaderless law, declare needs_leader = False "
                        "in its class (docs/write-your-own-law.md)")]
    if graphs.spanning_root(a) is None:
        parts = graphs.components(a)
        what = (f"disconnected: {len(parts)} components ({'; '.join(_listed(p) for p in parts)})"
                if len(parts) > 1 else "without a follower whose broadcasts reach every follower")
        return [Problem("graph", {"components": len(parts)}, f"the graph is {what}: a leaderless law "
                        "needs a spanning tree (for an undirected graph: connected)")]
    return []


def _listed(part: list[int]) -> str:
    return "followers " + ", ".join(map(str, part[:6])) + (", ..." if len(part) > 6 else "")


def _short(cls) -> str:
    return getattr(cls, "__qualname__", None) or repr(cls)


def paper_law_class():
    """The paper's law, ``FollowerAgent`` (imported here by its name, ``PAPER_LAW``: the contract
    does not import the law's compiled kernel)."""
    return load_agent_class(PAPER_LAW)


def is_default_agent(scenario) -> bool:
    """True when the scenario runs the paper's law (no ``[agent]`` or naming it)."""
    return agent_class_for(scenario) is paper_law_class()


def names_paper_law(scenario) -> bool:
    """True when the scenario runs the paper's law by its name (no ``[agent]`` table, or
    ``PAPER_LAW``), decided without importing any law: a run directory of a plug-in law
    still reads where the plug-in is not installed."""
    return scenario.agent is None or scenario.agent.cls == PAPER_LAW


def _name(cls) -> str:
    if not hasattr(cls, "__qualname__"):
        return repr(cls)
    return f"{getattr(cls, '__module__', '?')}:{cls.__qualname__}"


def _vector(spec: str, what: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise AgentContractError(spec, f"{what} is not a float vector: {exc}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise AgentContractError(spec, f"{what} must be a non-empty 1-D vector (B,), got shape {arr.shape}")
    return arr


def _check_methods(cls, spec: str) -> None:
    """A class with the contract's methods, else AgentContractError."""
    if not callable(cls):
        raise AgentContractError(spec, "is not a class (not callable as Class(scenario, index))")
    missing = [m for m in METHODS if not callable(getattr(cls, m, None))]
    if missing:
        raise AgentContractError(spec, f"missing method(s) {', '.join(missing)} of the agent contract "
                                       f"({', '.join(METHODS)})")


def check_agent(cls, scenario, index: int = 0, *, spec: str | None = None) -> None:
    """Build follower ``index`` (a throwaway instance), check its methods and, on a first
    step with the neighbours' initial broadcasts held, the shapes the contract asks for.
    Raises AgentContractError naming the class (``spec``, default its module:qualname) and
    what is wrong."""
    spec = spec or _name(cls)
    _check_methods(cls, spec)
    if scenario.n_followers == 0:
        return
    nbrs = scenario.neighbours(index)
    try:
        agent = cls(scenario, index)
        init = {j: cls(scenario, j).initial_broadcast() for j in nbrs}
        own = agent.initial_broadcast()
    except AgentContractError:
        raise
    except Exception as exc:  # noqa: BLE001 - the plug-in's own failure, reported as such
        raise AgentContractError(spec, f"Class(scenario, {index}) or initial_broadcast() raised "
                                       f"{type(exc).__name__}: {exc}") from exc
    b = _vector(spec, "initial_broadcast()", own).size
    for j, vec in init.items():
        if _vector(spec, f"initial_broadcast() of follower {j}", vec).size != b:
            raise AgentContractError(spec, f"initial_broadcast() of follower {j} has length "
                                           f"{np.size(vec)}, follower {index}'s has {b}")
    if scenario.n_ticks == 0:
        return
    held = np.array([init[j] for j in nbrs], dtype=np.float64).reshape(len(nbrs), b)
    try:
        fired = agent.step(0, held)
        out = agent.broadcast()
        hist = agent.history()
    except Exception as exc:  # noqa: BLE001
        raise AgentContractError(spec, f"the first step(0, held (K={len(nbrs)}, B={b})) raised "
                                       f"{type(exc).__name__}: {exc}") from exc
    if not isinstance(fired, (bool, np.bool_)):
        raise AgentContractError(spec, f"step() must return a bool, got {type(fired).__name__}")
    if _vector(spec, "broadcast()", out).size != b:
        raise AgentContractError(spec, f"broadcast() has length {np.size(out)}, "
                                       f"initial_broadcast() has {b}: B must not change")
    _check_history(spec, hist, scenario.n_ticks + 1)


def _check_history(spec: str, hist, n: int) -> None:
    if not isinstance(hist, dict) or not hist:
        raise AgentContractError(spec, "history() must return a non-empty dict of arrays")
    for name, arr in hist.items():
        if not isinstance(name, str) or not name.isidentifier() or name in ("t", "trigger_agent", "trigger_tick"):
            raise AgentContractError(spec, f"history() key {name!r} must be an identifier other than "
                                           "t, trigger_agent, trigger_tick")
        shape = np.shape(arr)
        if len(shape) == 0 or shape[0] != n:
            raise AgentContractError(spec, f"history()[{name!r}] has shape {shape}, "
                                           f"expected (n_ticks + 1 = {n}, ...)")
