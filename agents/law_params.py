"""A law's declared parameters: the ``[agent.params]`` keys it takes, their types, defaults and ranges.

A law declares them as a frozen dataclass, its class attribute ``Params``; ``param`` adds a
range, a set of choices or a line of help to a field::

    @dataclass(frozen=True)
    class Params:
        gamma: float = param(1.5, gt=0, doc="velocity gain")
        dim: int = param(2, ge=1)
        x0: list | None = None          # N rows; None: drawn from the seed

``params_problems`` checks a ``[agent.params]`` table against it as the scenario's own keys
are checked: an unknown key (with a did-you-mean), a value of another type, a value out of
range, each a ``Problem`` naming ``agent.params.KEY``. ``read_params`` returns the filled-in
instance, or raises every problem at once (``ScenarioError``: exit 2). A law without
``Params`` takes its table as a free dict. docs/write-your-own-law.md, "Parameters".
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from typing import Any

from zenform.agents.errors import Problem, ScenarioError

_BOUNDS = {"ge": (lambda v, b: v >= b, ">="), "gt": (lambda v, b: v > b, ">"),
           "le": (lambda v, b: v <= b, "<="), "lt": (lambda v, b: v < b, "<")}


def param(default: Any = dataclasses.MISSING, *, ge: float | None = None, gt: float | None = None,
          le: float | None = None, lt: float | None = None, choices: tuple | None = None,
          doc: str = "") -> Any:
    """A ``Params`` field with its default and what ``params_problems`` checks besides the
    type: bounds (``ge``/``gt``/``le``/``lt``), ``choices``, and ``doc`` (for ``describe``)."""
    meta = {"ge": ge, "gt": gt, "le": le, "lt": lt, "choices": tuple(choices) if choices else None, "doc": doc}
    return dataclasses.field(default=default, metadata=meta)


def declared(law) -> type | None:
    """The ``Params`` dataclass ``law`` (a class or an instance) declares, else None."""
    params = getattr(law, "Params", None)
    return params if isinstance(params, type) and dataclasses.is_dataclass(params) else None


def _allowed(hint) -> tuple[tuple[type, ...], bool]:
    """``(the types a value may have, whether None is allowed)``; () types: anything."""
    origin = typing.get_origin(hint)
    if origin is typing.Union or origin is types.UnionType:
        parts = [_allowed(a) for a in typing.get_args(hint) if a is not type(None)]
        kinds = tuple(k for p, _ in parts for k in p)
        anything = any(not p for p, _ in parts)
        return (() if anything else kinds), type(None) in typing.get_args(hint)
    if hint is type(None):
        return (type(None),), True
    base = origin or hint
    if base is float:
        return (int, float), False
    if base in (list, tuple):
        return (list, tuple), False
    return ((base,) if isinstance(base, type) and base is not object else ()), False


def _type_problem(value, kinds: tuple[type, ...], none_ok: bool) -> str | None:
    if value is None and none_ok:
        return None
    if not kinds:
        return None
    if isinstance(value, bool) and bool not in kinds:
        return f"must be {_names(kinds)}, not a boolean"
    if not isinstance(value, kinds):
        return f"must be {_names(kinds)}"
    if isinstance(value, float) and not math.isfinite(value):
        return "must be a finite number"
    return None


def _names(kinds: tuple[type, ...]) -> str:
    words = {int: "a whole number", float: "a number", bool: "true or false", str: "a string",
             list: "a list", tuple: "a list", dict: "a table"}
    if float in kinds:
        kinds = tuple(k for k in kinds if k is not int)
    return " or ".join(dict.fromkeys(words.get(k, k.__name__) for k in kinds))


def _range_problem(value, meta) -> str | None:
    if meta.get("choices") and value not in meta["choices"]:
        close = difflib.get_close_matches(str(value), [str(c) for c in meta["choices"]], n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        return f"must be one of {', '.join(map(str, meta['choices']))}{hint}"
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        return None
    for name, (ok, word) in _BOUNDS.items():
        bound = meta.get(name)
        if bound is not None and not ok(value, bound):
            return f"must be {word} {bound:g}"
    return None


def _unknown(key: str, value, names: list[str], law: str) -> Problem:
    close = difflib.get_close_matches(key, names, n=1)
    hint = f"; did you mean 'agent.params.{close[0]}'?" if close else f"; known: {', '.join(names) or 'none'}"
    return Problem(f"agent.params.{key}", value, f"not a parameter of {law}{hint}")


def params_problems(params: type, given: dict, law: str) -> list[Problem]:
    """Every problem of the table ``given`` against the ``Params`` dataclass ``params``."""
    fields = {f.name: f for f in dataclasses.fields(params)}
    hints = typing.get_type_hints(params)
    problems = [_unknown(k, v, sorted(fields), law) for k, v in given.items() if k not in fields]
    for name, f in fields.items():
        if name not in given:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                problems.append(Problem(f"agent.params.{name}", None, f"required by {law}"))
            continue
        value = given[name]
        why = _type_problem(value, *_allowed(hints.get(name, Any))) or _range_problem(value, f.metadata)
        if why is not None:
            problems.append(Problem(f"agent.params.{name}", value, why))
    return problems


def _converted(value, hint):
    """A whole number given for a float field, as a float (the law computes with floats)."""
    kinds, _ = _allowed(hint)
    if kinds and float in kinds and int in kinds and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def read_params(params: type, given: dict, law: str):
    """The ``params`` instance of the table ``given``, defaults filled in; raises
    ``ScenarioError`` with every problem."""
    problems = params_problems(params, given, law)
    if problems:
        raise ScenarioError(problems, source=law)
    hints = typing.get_type_hints(params)
    return params(**{k: _converted(v, hints.get(k, Any)) for k, v in given.items()})
