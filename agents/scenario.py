"""Scenario files (TOML): loading, ``--set`` overrides, and validation of every key at once.

Precedence, in this one place: ``--set`` overrides > the scenario file > the defaults below
(the defaults are the paper's Table 3 gains and Section 5 model).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zenform.agents.errors import Problem, ScenarioError
from zenform.agents.formation import SHAPES
from zenform.agents.leader import TRAJECTORIES

INTEGRATORS = ("euler", "rk4")
LAWS = ("fixed_time", "finite_time")
SIGNS = ("sgn", "tanh")

# section -> key -> (kind, default); default None means required (or shape-dependent).
SCHEMA: dict[str, dict[str, tuple[str, Any]]] = {
    "": {"name": ("str", "scenario"), "seed": ("int>=0", 0)},
    "time": {
        "duration": ("pos", None), "tick": ("pos", 0.001), "substeps": ("int>=1", 100),
        "integrator": ("str", "euler"), "adaptive": ("bool", False),
        "stability_factor": ("pos", 0.5), "max_refine": ("int>=1", 100000),
    },
    "graph": {"adjacency": ("matrix", None), "leader": ("vector", None)},
    "leader": {
        "trajectory": ("str", None), "r": ("float", 0.0), "omega": ("float", 0.0),
        "vz": ("float", 0.0), "origin": ("vec3", [0.0, 0.0, 0.0]),
        "velocity": ("vec3", [0.0, 0.0, 0.0]),
    },
    "formation": {
        "shape": ("str", None), "radius": ("pos", 0.5), "omega": ("float", 0.0),
        "phases_deg": ("vector", None), "offsets": ("points", None),
    },
    "followers": {
        "positions": ("points", None), "position_scale": ("pos", 1.0),
        "velocities": ("points", None), "mass": ("pos", 2.0),
        "drag": ("vec3>=0", [0.1, 0.1, 0.2]), "gravity": ("vec3", [0.0, 0.0, -9.8]),
        "disturbance_std": ("vec3>=0", [0.1, 0.1, 0.2]),
    },
    "controller": {
        "law": ("str", "fixed_time"), "observer": ("str", "fixed_time"), "sign": ("str", "sgn"),
        "tanh_width": ("pos", 0.01), "p": ("float", 1.0 / 3.0), "q": ("float", 3.0),
        "k1": ("gain", 10.0), "k2": ("gain", 10.0), "k3": ("gain", 0.1), "k4": ("gain", 40.0),
        "k5": ("gain", 2.5), "k6": ("gain", 2.5), "k7": ("gain", 10.0), "k8": ("gain", 0.5),
        "k9": ("gain", 0.5), "gamma": ("gain", 0.1), "tf": ("pos", 0.2), "a": ("pos", 0.1),
        "predictor": ("mode", False), "predictor_horizon": ("pos", 0.1),
    },
    "trigger": {"eps_x": ("pos", 0.01), "eps_v": ("pos", 0.01),
                "loss_compensation": ("mode", False), "silence_ticks": ("int>=1", 20),
                "period_ticks": ("int>=0", 0)},
    # Fault injection (runtime/faults.py): applied at the receiving end of each directed link
    "faults": {
        "loss": ("prob", 0.0), "burst": ("any", None), "delay_ticks": ("int>=0", 0),
        "tau_max": ("float>=0", 0.0), "links": ("any", None), "outages": ("any", None),
        "partitions": ("any", None), "crash": ("any", None),
    },
}

#: controller.predictor: false = "off"; true = "age" (extrapolate over the message's whole
#: age, bridges delays and losses); "delay" (only over the delivery delay)
PREDICTORS = ("off", "age", "delay")
#: trigger.loss_compensation: false = "off"; true = "linear" (eps (1 - p)); "sqrt"
#: (eps sqrt(1 - p)); "silence" (re-broadcast after silence_ticks without a broadcast)
COMPENSATIONS = ("off", "linear", "sqrt", "silence")
BURST_KEYS = ("p_good_bad", "p_bad_good", "loss_good", "loss_bad")
LINK_KEYS = ("from", "to", "loss", "burst", "delay_ticks", "tau_max")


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
    links: dict          # (sender, receiver) -> LinkSpec overrides
    outages: tuple       # OutageSpec, partitions expanded to their cut links
    crash: tuple         # (agent, time) pairs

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


@dataclass(frozen=True)
class Scenario:
    name: str
    seed: int
    time: TimeSpec
    adjacency: np.ndarray    # (N, N): a_ij > 0 means follower i hears follower j
    leader_weights: np.ndarray  # (N,): b_i
    leader: LeaderSpec
    formation: FormationSpec
    followers: FollowersSpec
    controller: ControllerSpec
    trigger: TriggerSpec
    resolved: dict = field(repr=False, compare=False)  # the scenario as TOML data, defaults filled
    faults: FaultsSpec = NO_FAULTS
    predictor: str = "off"           # PREDICTORS
    predictor_horizon: float = 0.1   # s: the predictor never extrapolates further

    @property
    def plain(self) -> bool:
        """No fault and no extension: the paper's scheme exactly (the grouped fast path)."""
        return (not self.faults.active and self.predictor == "off"
                and self.trigger.loss_compensation == "off" and self.trigger.period_ticks == 0)  # the scenario as TOML data, defaults filled

    @property
    def n_followers(self) -> int:
        return self.adjacency.shape[0]

    @property
    def n_ticks(self) -> int:
        return self.time.n_ticks

    def neighbours(self, i: int) -> tuple[int, ...]:
        return tuple(int(j) for j in np.flatnonzero(self.adjacency[i] > 0))


# ----------------------------------------------------------------------------- loading

def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b=VALUE``: VALUE is TOML, or else a plain string (``law=finite_time`` works)."""
    if "=" not in text:
        raise ScenarioError([Problem(text, text, "an override is KEY=VALUE, e.g. controller.law=finite_time")],
                            "--set")
    key, value = text.split("=", 1)
    key = key.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError([Problem(key, value, "not a dotted key")], "--set")
    return parts, parsed


def apply_overrides(data: dict, overrides: list[str] | tuple[str, ...]) -> dict:
    """Return a copy of the scenario data with ``--set`` overrides applied."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for text in overrides:
        parts, value = parse_override(text)
        node = out
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ScenarioError([Problem(".".join(parts), value, f"{p} is not a table")], "--set")
        node[parts[-1]] = value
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


def scenario_from_dict(data: dict, source: str = "scenario") -> Scenario:
    """Validate scenario data (as parsed from TOML) and build the frozen Scenario."""
    return _Reader(data, source).build()


# ----------------------------------------------------------------------------- validation

class _Reader:
    def __init__(self, data: dict, source: str):
        self.data = data if isinstance(data, dict) else {}
        self.source = source
        self.problems: list[Problem] = []
        self.resolved: dict[str, Any] = {}

    def table(self, section: str) -> dict:
        """The section's table as given ({} when absent or not a table)."""
        if section == "":
            return self.data
        t = self.data.get(section, {})
        return t if isinstance(t, dict) else {}

    def given(self, section: str, key: str) -> bool:
        return key in self.table(section)

    def bad(self, key: str, value: Any, reason: str) -> None:
        self.problems.append(Problem(key, value, reason))

    def _unknown(self, table: dict, allowed: list[str], prefix: str) -> None:
        for k in table:
            if k not in allowed:
                close = difflib.get_close_matches(k, allowed, n=1)
                hint = f"; did you mean '{prefix}{close[0]}'?" if close else f"; known keys: {', '.join(allowed)}"
                self.bad(prefix + k, table[k], "unknown key" + hint)

    def get(self, section: str, key: str) -> Any:
        kind, default = SCHEMA[section][key]
        table = self.table(section)
        dotted = f"{section}.{key}" if section else key
        value = table.get(key, default)
        if value is None:
            return None
        ok = self._convert(dotted, kind, value)
        if ok is not None:
            target = self.resolved if section == "" else self.resolved.setdefault(section, {})
            target[key] = value
        return ok

    def require(self, section: str, key: str, why: str = "required") -> Any:
        value = self.get(section, key)
        if value is None and not self.given(section, key):
            self.bad(f"{section}.{key}", None, why)
        return value

    def _convert(self, key: str, kind: str, value: Any) -> Any:
        def number(v):
            return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)

        if kind == "str":
            if not isinstance(value, str):
                return self.bad(key, value, "must be a string")
            return value
        if kind == "any":
            return value
        if kind == "mode":
            if not isinstance(value, (bool, str)):
                return self.bad(key, value, "must be true, false or a mode name")
            return value
        if kind in ("prob", "float>=0"):
            if not number(value):
                return self.bad(key, value, "must be a finite number")
            if kind == "prob" and not 0 <= value < 1:
                return self.bad(key, value, "must lie in [0, 1) (a probability; p < 1, Section 6)")
            if value < 0:
                return self.bad(key, value, "must be >= 0")
            return float(value)
        if kind == "bool":
            if not isinstance(value, bool):
                return self.bad(key, value, "must be true or false")
            return value
        if kind.startswith("int"):
            if not isinstance(value, int) or isinstance(value, bool):
                return self.bad(key, value, "must be a whole number")
            low = int(kind.split(">=")[1])
            if value < low:
                return self.bad(key, value, f"must be >= {low}")
            return value
        if kind in ("float", "pos"):
            if not number(value):
                return self.bad(key, value, "must be a finite number")
            if kind == "pos" and value <= 0:
                return self.bad(key, value, "must be positive")
            return float(value)
        if kind in ("vec3", "vec3>=0", "gain"):
            if kind == "gain" and number(value):
                value = [value] * 3
            if not (isinstance(value, list) and len(value) == 3 and all(number(v) for v in value)):
                what = "a positive number or a list of 3 (diagonal gain)" if kind == "gain" else "a list of 3 numbers"
                return self.bad(key, value, f"must be {what}")
            arr = np.array(value, dtype=float)
            if kind == "gain" and np.any(arr <= 0):
                return self.bad(key, value, "gains must be positive (the paper's gains are positive definite)")
            if kind == "vec3>=0" and np.any(arr < 0):
                return self.bad(key, value, "must be non-negative")
            return arr
        if kind in ("matrix", "points"):
            if not (isinstance(value, list) and value and all(isinstance(r, list) for r in value)
                    and all(number(v) for r in value for v in r)):
                return self.bad(key, value, "must be a list of lists of numbers")
            if len({len(r) for r in value}) != 1:
                return self.bad(key, value, "rows must have the same length")
            arr = np.array(value, dtype=float)
            if kind == "points" and arr.shape[1] != 3:
                return self.bad(key, value, f"must have 3 columns (x, y, z), has {arr.shape[1]}")
            return arr
        if kind == "vector":
            if not (isinstance(value, list) and value and all(number(v) for v in value)):
                return self.bad(key, value, "must be a list of numbers")
            return np.array(value, dtype=float)
        raise AssertionError(kind)

    def choice(self, section: str, key: str, options) -> str | None:
        value = self.get(section, key)
        if value is not None and value not in options:
            close = difflib.get_close_matches(str(value), list(options), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            self.bad(f"{section}.{key}", value, f"must be one of {', '.join(options)}{hint}")
            return None
        return value

    def build(self) -> Scenario:
        if not isinstance(self.data, dict):
            raise ScenarioError([Problem("scenario", self.data, "must be a TOML table")], self.source)
        top = [k for k in SCHEMA[""]] + [s for s in SCHEMA if s]
        self._unknown(self.data, top, "")
        for section in SCHEMA:
            if section and section in self.data:
                if not isinstance(self.data[section], dict):
                    self.bad(section, self.data[section], "must be a table ([section])")
                else:
                    self._unknown(self.data[section], list(SCHEMA[section]), section + ".")

        name = self.get("", "name")
        seed = self.get("", "seed")
        time = self._time()
        adjacency, leader_w = self._graph()
        n = adjacency.shape[0] if adjacency is not None else None
        leader = self._leader()
        formation = self._formation(n)
        followers = self._followers(n)
        controller = self._controller()
        trigger = TriggerSpec(self.get("trigger", "eps_x"), self.get("trigger", "eps_v"),
                              self._mode("trigger", "loss_compensation", COMPENSATIONS, "linear"),
                              self.get("trigger", "silence_ticks"), self.get("trigger", "period_ticks"))
        predictor = self._mode("controller", "predictor", PREDICTORS, "age")
        horizon = self.get("controller", "predictor_horizon")
        faults = self._faults(n, time)
        if self.problems:
            raise ScenarioError(self.problems, self.source)
        return Scenario(name=name, seed=seed, time=time, adjacency=adjacency, leader_weights=leader_w,
                        leader=leader, formation=formation, followers=followers,
                        controller=controller, trigger=trigger, resolved=self.resolved,
                        faults=faults, predictor=predictor, predictor_horizon=horizon)

    def _mode(self, section: str, key: str, options, on: str) -> str:
        """A boolean-or-name switch: false -> "off", true -> ``on``, else one of ``options``."""
        value = self.get(section, key)
        if value is None or value is False:
            return "off"
        if value is True:
            return on
        if value not in options:
            close = difflib.get_close_matches(str(value), list(options), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            self.bad(f"{section}.{key}", value, f"must be true, false or one of {', '.join(options)}{hint}")
            return "off"
        return value

    # ------------------------------------------------------------------------- faults

    def _prob(self, key: str, value, *, below_one: bool = True) -> float | None:
        if not (isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)):
            return self.bad(key, value, "must be a probability (a number in [0, 1])")
        if not (0 <= value < 1 if below_one else 0 <= value <= 1):
            return self.bad(key, value, "must lie in [0, 1)" if below_one else "must lie in [0, 1]")
        return float(value)

    def _burst(self, key: str, value) -> BurstSpec | None:
        if not isinstance(value, dict):
            return self.bad(key, value, "must be a table {p_good_bad, p_bad_good, loss_good, loss_bad}")
        self._unknown(value, list(BURST_KEYS), key + ".")
        missing = [k for k in BURST_KEYS if k not in value and k != "loss_good"]
        if missing:
            return self.bad(key, value, f"needs {', '.join(missing)} (Gilbert-Elliott)")
        vals = {k: self._prob(f"{key}.{k}", value.get(k, 0.0), below_one=k != "loss_bad" and k != "p_bad_good")
                for k in BURST_KEYS}
        if any(v is None for v in vals.values()):
            return None
        if vals["p_bad_good"] <= 0:
            return self.bad(f"{key}.p_bad_good", vals["p_bad_good"], "must be > 0 (the bad state must end)")
        spec = BurstSpec(**vals)
        if spec.stationary_loss >= 1:
            return self.bad(key, value, "the long-run loss rate must stay below 1")
        return spec

    def _window(self, key: str, item: dict, duration) -> tuple[float, float] | None:
        start, end = item.get("start", 0.0), item.get("end", duration if duration is not None else math.inf)
        ok = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (start, end))
        if not ok or start < 0 or end <= start:
            return self.bad(key, item, "needs 0 <= start < end (seconds)")
        return float(start), float(end)

    def _agent_id(self, key: str, value, n) -> int | None:
        if not isinstance(value, int) or isinstance(value, bool) or n is None or not 0 <= value < n:
            return self.bad(key, value, f"must be a follower index 0..{(n or 1) - 1}")
        return value

    def _faults(self, n: int | None, time: TimeSpec) -> FaultsSpec:
        loss = self.get("faults", "loss")
        delay = self.get("faults", "delay_ticks")
        tau = self.get("faults", "tau_max")
        burst_raw = self.get("faults", "burst")
        burst = self._burst("faults.burst", burst_raw) if burst_raw is not None else None
        default = LinkSpec(loss or 0.0, burst, delay or 0, tau or 0.0)
        duration = time.duration if time is not None else None
        links: dict = {}
        for key, item in self._tables("faults.links", list(LINK_KEYS),
                                      "{from, to, loss, burst, delay_ticks, tau_max}"):
            j, i = self._agent_id(key + ".from", item.get("from"), n), self._agent_id(key + ".to", item.get("to"), n)
            if j is None or i is None:
                continue
            if self.data.get("graph", {}).get("adjacency") is not None and n is not None and i != j:
                adjacency = np.asarray(self.data["graph"]["adjacency"], dtype=float)
                if adjacency.shape == (n, n) and adjacency[i, j] <= 0:
                    self.bad(key, item, f"follower {i} does not hear follower {j} (a_ij = 0): no such link")
            l_loss = self._prob(key + ".loss", item["loss"]) if "loss" in item else default.loss
            l_burst = self._burst(key + ".burst", item["burst"]) if "burst" in item else default.burst
            l_delay = item.get("delay_ticks", default.delay_ticks)
            if not isinstance(l_delay, int) or isinstance(l_delay, bool) or l_delay < 0:
                self.bad(key + ".delay_ticks", l_delay, "must be a whole number >= 0")
                l_delay = 0
            l_tau = item.get("tau_max", default.tau_max)
            if not isinstance(l_tau, (int, float)) or isinstance(l_tau, bool) or l_tau < 0:
                self.bad(key + ".tau_max", l_tau, "must be a number >= 0 (seconds)")
                l_tau = 0.0
            links[(j, i)] = LinkSpec(default.loss if l_loss is None else l_loss, l_burst, l_delay, float(l_tau))
        outages = []
        for key, item in self._tables("faults.outages", ["from", "to", "start", "end"],
                                      "{from, to, start, end}"):
            j, i = self._agent_id(key + ".from", item.get("from"), n), self._agent_id(key + ".to", item.get("to"), n)
            win = self._window(key, item, duration)
            if j is not None and i is not None and win is not None:
                outages.append(OutageSpec(j, i, *win))
        for idx, item in enumerate(self._list("faults.partitions", self.get("faults", "partitions"))):
            key = f"faults.partitions[{idx}]"
            if not isinstance(item, dict) or not isinstance(item.get("groups"), list):
                self.bad(key, item, "must be a table {groups = [[0, 1], [2, 3]], start, end}")
                continue
            self._unknown(item, ["groups", "start", "end"], key + ".")
            group_of = {}
            for g, members in enumerate(item["groups"]):
                for m in (members if isinstance(members, list) else [members]):
                    a = self._agent_id(key + ".groups", m, n)
                    if a is not None:
                        group_of[a] = g
            win = self._window(key, item, duration)
            if win is not None and n is not None:
                # every link between two different groups (a follower not listed is its own group)
                for j in range(n):
                    for i in range(n):
                        if i != j and group_of.get(j, -1 - j) != group_of.get(i, -1 - i):
                            outages.append(OutageSpec(j, i, *win))
        crash = []
        for key, item in self._tables("faults.crash", ["agent", "time"], "{agent, time}"):
            a = self._agent_id(key + ".agent", item.get("agent"), n)
            t = item.get("time")
            if not isinstance(t, (int, float)) or isinstance(t, bool) or t < 0:
                self.bad(key + ".time", t, "must be a time >= 0 (seconds)")
            elif a is not None:
                crash.append((a, float(t)))
        if len({a for a, _ in crash}) != len(crash):
            self.bad("faults.crash", [list(c) for c in crash], "an agent can crash only once")
        return FaultsSpec(default, links, tuple(outages), tuple(sorted(crash)))

    def _tables(self, name: str, allowed: list[str], shape: str):
        """``(key, table)`` for each entry of the list of tables at ``name`` ("faults.links"):
        a non-table is reported (``must be a table SHAPE``) and skipped, unknown keys reported."""
        section, _, field = name.partition(".")
        for idx, item in enumerate(self._list(name, self.get(section, field))):
            key = f"{name}[{idx}]"
            if not isinstance(item, dict):
                self.bad(key, item, f"must be a table {shape}")
                continue
            self._unknown(item, allowed, key + ".")
            yield key, item

    def _list(self, key: str, value) -> list:
        if value is None:
            return []
        if not isinstance(value, list):
            self.bad(key, value, "must be a list of tables")
            return []
        return value

    def _time(self) -> TimeSpec | None:
        duration = self.require("time", "duration")
        tick = self.get("time", "tick")
        substeps = self.get("time", "substeps")
        integrator = self.choice("time", "integrator", INTEGRATORS)
        spec = TimeSpec(duration, tick, substeps, integrator, self.get("time", "adaptive"),
                        self.get("time", "stability_factor"), self.get("time", "max_refine"))
        if duration is not None and tick is not None:
            ticks = duration / tick
            if not math.isfinite(ticks) or ticks > 1e12:
                self.bad("time.duration", duration, f"is more than 10^12 ticks (tick = {tick})")
            elif abs(ticks - round(ticks)) > 1e-6 * max(1.0, ticks) or round(ticks) < 1:
                self.bad("time.duration", duration, f"must be a whole number of ticks (tick = {tick})")
        return spec

    def _graph(self):
        adjacency = self.require("graph", "adjacency")
        leader = self.require("graph", "leader")
        if adjacency is None:
            return None, leader
        n = adjacency.shape[0]
        ok = True
        if adjacency.shape != (n, n):
            self.bad("graph.adjacency", adjacency.tolist(), f"must be square, is {adjacency.shape[0]}x{adjacency.shape[1]}")
            ok = False
        elif np.any(adjacency < 0):
            self.bad("graph.adjacency", adjacency.tolist(), "weights must be non-negative")
            ok = False
        elif np.any(np.diag(adjacency) != 0):
            self.bad("graph.adjacency", adjacency.tolist(), "the diagonal must be zero (no self-loops)")
            ok = False
        if leader is not None and leader.shape != (n,):
            self.bad("graph.leader", leader.tolist(), f"must have one weight per follower ({n})")
            ok = False
        elif leader is not None and np.any(leader < 0):
            self.bad("graph.leader", leader.tolist(), "weights must be non-negative")
            ok = False
        if ok and leader is not None:
            degree = adjacency.sum(axis=1) + leader
            for i in np.flatnonzero(degree <= 0):
                self.bad(f"graph.adjacency[{i}]", adjacency[i].tolist(),
                         f"follower {i} has no neighbour and no leader link (d_i + b_i = 0)")
            reached = set(np.flatnonzero(leader > 0).tolist())
            frontier = list(reached)
            while frontier:
                j = frontier.pop()
                for i in np.flatnonzero(adjacency[:, j] > 0).tolist():
                    if i not in reached:
                        reached.add(i)
                        frontier.append(i)
            cut = sorted(set(range(n)) - reached)
            if cut and not np.any(degree <= 0):
                self.bad("graph", {"unreached": cut},
                         f"followers {cut} receive no information from the leader (Assumption 2: "
                         "the graph must contain a spanning tree rooted at the leader)")
        return adjacency, leader

    def _leader(self) -> LeaderSpec | None:
        trajectory = self.choice("leader", "trajectory", tuple(TRAJECTORIES))
        if trajectory is None and not self.given("leader", "trajectory"):
            self.bad("leader.trajectory", None, f"required: one of {', '.join(TRAJECTORIES)}")
        return LeaderSpec(trajectory, TRAJECTORIES.get(trajectory, -1), self.get("leader", "r"),
                          self.get("leader", "omega"), self.get("leader", "vz"),
                          self.get("leader", "origin"), self.get("leader", "velocity"))

    def _formation(self, n: int | None) -> FormationSpec | None:
        shape = self.choice("formation", "shape", tuple(SHAPES))
        if shape is None and not self.given("formation", "shape"):
            self.bad("formation.shape", None, f"required: one of {', '.join(SHAPES)}")
        radius = self.get("formation", "radius")
        omega = self.get("formation", "omega")
        phases = self.get("formation", "phases_deg")
        offsets = self.get("formation", "offsets")
        if n is None:
            return None
        if shape == "rotating_polygon":
            if phases is None:
                phases = np.arange(n) * 360.0 / n
                self.resolved.setdefault("formation", {})["phases_deg"] = phases.tolist()
            elif phases.shape != (n,):
                self.bad("formation.phases_deg", phases.tolist(), f"must have one phase per follower ({n})")
            offsets = np.zeros((n, 3))
        elif shape == "offsets":
            if offsets is None:
                if not self.given("formation", "offsets"):
                    self.bad("formation.offsets", None, "required for shape = \"offsets\"")
                offsets = np.zeros((n, 3))
            elif offsets.shape != (n, 3):
                self.bad("formation.offsets", offsets.tolist(), f"must have one offset per follower ({n})")
            phases = np.zeros(n)
        else:
            return None
        return FormationSpec(shape, SHAPES[shape], n, radius, omega, np.deg2rad(phases), offsets)

    def _followers(self, n: int | None) -> FollowersSpec | None:
        positions = self.require("followers", "positions")
        scale = self.get("followers", "position_scale")
        if positions is not None and scale is not None:
            positions = positions * scale          # the initial-distance study scales these
        velocities = self.get("followers", "velocities")
        spec_args = [self.get("followers", k) for k in ("mass", "drag", "gravity", "disturbance_std")]
        if n is None or positions is None:
            return None
        if positions.shape != (n, 3):
            self.bad("followers.positions", positions.tolist(), f"must have one position per follower ({n}), has {positions.shape[0]}")
        if velocities is None:
            velocities = np.zeros((n, 3))
            self.resolved.setdefault("followers", {})["velocities"] = velocities.tolist()
        elif velocities.shape != (n, 3):
            self.bad("followers.velocities", velocities.tolist(), f"must have one velocity per follower ({n})")
        return FollowersSpec(positions, velocities, *spec_args)

    def _controller(self) -> ControllerSpec:
        law = self.choice("controller", "law", LAWS)
        observer = self.choice("controller", "observer", LAWS)
        sign = self.choice("controller", "sign", SIGNS)
        p = self.get("controller", "p")
        q = self.get("controller", "q")
        if p is not None and not 0 < p < 1:
            self.bad("controller.p", p, "must lie in (0, 1) (fixed-time exponent, Lemma 1)")
        if q is not None and q <= 1:
            self.bad("controller.q", q, "must be > 1 (fixed-time exponent, Lemma 1)")
        gains = {k: self.get("controller", k) for k in ("k1", "k2", "k3", "k4", "k5", "k6", "k7", "k8", "k9", "gamma")}
        return ControllerSpec(law=law, observer=observer, sign=sign,
                              tanh_width=self.get("controller", "tanh_width"), p=p, q=q,
                              tf=self.get("controller", "tf"), a=self.get("controller", "a"), **gains)
