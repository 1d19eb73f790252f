"""The scenario schema and a reader that converts keys by kind and collects every problem.

``SCHEMA`` maps section -> key -> ``(kind, default)``; a default of None means required, or
dependent on another key. ``_Reader.get`` converts a key by its kind, records a problem
(never raises) when it cannot, and writes the value as given, or its default, into
``resolved`` (the scenario as TOML data, defaults filled, that run manifests keep).
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Callable, Iterator, Sequence
from typing import Any

import numpy as np

from zenform.agents.errors import Problem
from zenform.agents.scenario.deploy import DEPLOY_KEYS
from zenform.agents.scenario.faults import FAULT_KEYS

# section -> key -> (kind, default); default None means required (or shape-dependent).
SCHEMA: dict[str, dict[str, tuple[str, Any]]] = {
    "": {"name": ("str", "scenario"), "seed": ("int>=0", 0), "compare_with_paper": ("bool", False)},
    "time": {
        "duration": ("pos", None), "tick": ("pos", 0.001), "substeps": ("int>=1", 100),
        "integrator": ("str", "euler"), "adaptive": ("bool", False),
        "stability_factor": ("pos", 0.5), "max_refine": ("int>=1", 100000),
    },
    # adjacency (and leader weights), or a generated graph: type, n, k, radius, seed,
    # directed, and leader as a list of follower indices (agents/scenario/graph.py)
    "graph": {"adjacency": ("matrix", None), "leader": ("vector", None), "type": ("str", None),
              "n": ("int>=2", None), "k": ("int>=1", 1), "radius": ("pos", None),
              "seed": ("int>=0", 0), "directed": ("bool", False)},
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
        "layout": ("str", None), "scale": ("pos", 1.0), "seed": ("int>=0", 0),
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
                "period_ticks": ("int>=0", 0),
                # the trigger families (agents/triggers.py); read only when given, so a
                # scenario without them resolves exactly as before
                "rule": ("str", "static"), "check_every": ("int>=1", 1), "check_from": ("float>=0", 0.0),
                "eps_rel": ("float>=0", 0.0), "beta": ("float>=0", 1.0), "sigma": ("pos", 1.0),
                "theta": ("pos", 1.0), "eta0": ("float>=0", 0.0), "boundary": ("str", "none"),
                "boundary_width": ("pos", 1.0), "basis": ("str", "static"),
                "slope": ("str", "velocity"), "slope_tau": ("pos", 0.02)},
    # Fault injection (runtime/network/faults.py): applied at the receiving end of each directed link
    "faults": FAULT_KEYS,
    # A plug-in law (agents/contract.py): class = "module:attr" or a registered name
    "agent": {"class": ("any", None), "params": ("table", {})},
    # Which host daemons run the followers (agents/scenario/deploy.py)
    "deploy": DEPLOY_KEYS,
}


class _Bad(Exception):
    """A conversion failure: ``reason``, and the value to report if not the one given."""

    def __init__(self, reason: str, value: Any = None, *, replace: bool = False) -> None:
        super().__init__(reason)
        self.reason, self.value, self.replace = reason, value, replace


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _string(kind: str, value: Any) -> str:
    if not isinstance(value, str):
        raise _Bad("must be a string")
    return value


def _mode(kind: str, value: Any) -> bool | str:
    if not isinstance(value, (bool, str)):
        raise _Bad("must be true, false or a mode name")
    return value


def _nonneg(kind: str, value: Any) -> float:
    if not _number(value):
        raise _Bad("must be a finite number")
    if kind == "prob" and not 0 <= value < 1:
        raise _Bad("must lie in [0, 1) (a probability; p < 1, Section 6)")
    if value < 0:
        raise _Bad("must be >= 0")
    return float(value)


def _boolean(kind: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise _Bad("must be true or false")
    return value


def _integer(kind: str, value: Any) -> int:
    if not isinstance(value, int) or isinstance(value, bool):
        raise _Bad("must be a whole number")
    low = int(kind.split(">=")[1])
    if value < low:
        raise _Bad(f"must be >= {low}")
    return value


def _real(kind: str, value: Any) -> float:
    if not _number(value):
        raise _Bad("must be a finite number")
    if kind == "pos" and value <= 0:
        raise _Bad("must be positive")
    return float(value)


def _vec3(kind: str, value: Any) -> np.ndarray:
    if kind == "gain" and _number(value):
        value = [value] * 3
    if not (isinstance(value, list) and len(value) == 3 and all(_number(v) for v in value)):
        what = "a positive number or a list of 3 (diagonal gain)" if kind == "gain" else "a list of 3 numbers"
        raise _Bad(f"must be {what}", value, replace=True)
    arr = np.array(value, dtype=float)
    if kind == "gain" and np.any(arr <= 0):
        raise _Bad("gains must be positive (the paper's gains are positive definite)", value, replace=True)
    if kind == "vec3>=0" and np.any(arr < 0):
        raise _Bad("must be non-negative", value, replace=True)
    return arr


def _rows(kind: str, value: Any) -> np.ndarray:
    if not (isinstance(value, list) and value and all(isinstance(r, list) for r in value)
            and all(_number(v) for r in value for v in r)):
        raise _Bad("must be a list of lists of numbers")
    if len({len(r) for r in value}) != 1:
        raise _Bad("rows must have the same length")
    arr = np.array(value, dtype=float)
    if kind == "points" and arr.shape[1] != 3:
        raise _Bad(f"must have 3 columns (x, y, z), has {arr.shape[1]}")
    return arr


def _vector(kind: str, value: Any) -> np.ndarray:
    if not (isinstance(value, list) and value and all(_number(v) for v in value)):
        raise _Bad("must be a list of numbers")
    return np.array(value, dtype=float)


def _table(kind: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _Bad("must be a table")
    return dict(value)


_CONVERTERS: dict[str, Callable[[str, Any], Any]] = {"str": _string, "any": lambda kind, value: value, "mode": _mode,
               "prob": _nonneg, "float>=0": _nonneg, "bool": _boolean, "float": _real, "pos": _real,
               "vec3": _vec3, "vec3>=0": _vec3, "gain": _vec3, "matrix": _rows, "points": _rows,
               "vector": _vector, "table": _table}


def convert(kind: str, value: Any) -> Any:
    """``value`` converted by its schema kind; raises ``_Bad``."""
    fn = _integer if kind.startswith("int") else _CONVERTERS.get(kind)
    if fn is None:
        raise AssertionError(kind)
    return fn(kind, value)


class _Reader:
    """Reads one scenario's data: ``get`` converts, ``bad`` records a problem."""

    def __init__(self, data: dict[str, Any], source: str) -> None:
        self.data = data if isinstance(data, dict) else {}
        self.source = source
        self.problems: list[Problem] = []
        self.resolved: dict[str, Any] = {}

    def table(self, section: str) -> dict[str, Any]:
        """The section's table as given ({} when absent or not a table)."""
        if section == "":
            return self.data
        t = self.data.get(section, {})
        return t if isinstance(t, dict) else {}

    def given(self, section: str, key: str) -> bool:
        return key in self.table(section)

    def present(self, section: str) -> bool:
        """Whether the section was given at all."""
        return section in self.data

    def bad(self, key: str, value: Any, reason: str) -> None:
        self.problems.append(Problem(key, value, reason))

    def unknown(self, table: dict[str, Any], allowed: list[str], prefix: str) -> None:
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
        try:
            ok = convert(kind, value)
        except _Bad as exc:
            self.bad(dotted, exc.value if exc.replace else value, exc.reason)
            return None
        target = self.resolved if section == "" else self.resolved.setdefault(section, {})
        target[key] = value
        return ok

    def require(self, section: str, key: str, why: str = "required") -> Any:
        value = self.get(section, key)
        if value is None and not self.given(section, key):
            self.bad(f"{section}.{key}", None, why)
        return value

    def choice(self, section: str, key: str, options: Sequence[str]) -> Any:
        value = self.get(section, key)
        if value is not None and value not in options:
            close = difflib.get_close_matches(str(value), list(options), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            self.bad(f"{section}.{key}", value, f"must be one of {', '.join(options)}{hint}")
            return None
        return value

    def mode(self, section: str, key: str, options: Sequence[str], on: str) -> str:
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
        return str(value)

    def not_used(self, section: str, keys: Sequence[str], why: str) -> None:
        """Report each of ``keys`` given in ``section`` as not applying (``why``)."""
        for key in keys:
            if self.given(section, key):
                self.bad(f"{section}.{key}", self.table(section)[key], f"not used {why}")

    def agent_id(self, key: str, value: Any, n: int | None) -> int | None:
        if not isinstance(value, int) or isinstance(value, bool) or n is None or not 0 <= value < n:
            self.bad(key, value, f"must be a follower index 0..{(n or 1) - 1}")
            return None
        return value

    def tables(self, name: str, allowed: list[str], shape: str) -> Iterator[tuple[str, dict[str, Any]]]:
        """``(key, table)`` for each entry of the list of tables at ``name`` ("faults.links"):
        a non-table is reported (``must be a table SHAPE``) and skipped, unknown keys reported."""
        section, _, key_name = name.partition(".")
        for idx, item in enumerate(self.list_of_tables(name, self.get(section, key_name))):
            key = f"{name}[{idx}]"
            if not isinstance(item, dict):
                self.bad(key, item, f"must be a table {shape}")
                continue
            self.unknown(item, allowed, key + ".")
            yield key, item

    def list_of_tables(self, key: str, value: Any) -> list[Any]:
        if value is None:
            return []
        if not isinstance(value, list):
            self.bad(key, value, "must be a list of tables")
            return []
        return value
