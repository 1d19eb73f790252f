"""The Python API: run a scenario from a notebook or a script, read any run back.

```python
import zenform
run = zenform.simulate("scenarios/paper.toml", overrides={"controller.law": "finite_time"})
run.metrics["convergence_time"], run.timeseries["error"].shape       # (K,) ... (K, N, 3)
again = zenform.load_run(run.path)
```

``simulate`` writes the same run directory as ``zenform sim`` (``engine="sim"``, the
in-process reference engine) or ``zenform run`` (``engine="distributed"``: one OS process per
follower over Zenoh) and returns it as a ``Run``. Errors are the library's exceptions
(``ScenarioError``, ``AgentContractError``, ``DivergenceError``, ``TransportError``...);
nothing is printed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ENGINES = ("sim", "distributed")


@dataclass
class Run:
    """A run directory read back: ``path``, ``manifest``, ``metrics``, ``traffic`` (None
    if absent), ``timeseries`` (``t``, every series by name, ``trigger_agent``,
    ``trigger_tick``) and ``result`` (the same as a ``SimResult``: ``run.result.x`` ...)."""

    path: Path
    manifest: dict
    metrics: dict
    traffic: dict | None
    _result: Any = field(default=None, repr=False)

    @property
    def result(self):
        """The run's ``SimResult``, read from ``timeseries.npz`` when first asked for."""
        if self._result is None:
            from zenform.runtime.results.rundir import load_run as load_dir

            self._result = load_dir(self.path)[1]
        return self._result

    @property
    def timeseries(self) -> dict[str, np.ndarray]:
        return self.result.arrays()

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("complete"))


def load_run(path: str | Path) -> Run:
    """Read a run directory written by any engine (``zenform sim``/``run``/``simulate``)."""
    from zenform.runtime.results.rundir import load_run as load_dir

    path = Path(path)
    manifest, result = load_dir(path)
    return Run(path=path, manifest=manifest, metrics=_json(path / "metrics.json") or {},
               traffic=_json(path / "traffic.json"), _result=result)


def simulate(scenario, engine: str = "sim", out: str | Path | None = None,
             overrides: dict | list[str] | tuple[str, ...] | None = None, *,
             tol: float | None = None, figures: bool = True, overwrite: bool = False,
             **options) -> Run:
    """Run ``scenario`` (a TOML path or a ``Scenario``) into the run directory ``out``
    (default ``runs/<name>-<engine>-<time>``, as the CLI) and return it as a ``Run``.

    ``overrides``: ``{"controller.law": "finite_time"}`` (Python values) or a list of
    ``"key=value"`` strings, as ``--set``. ``options`` go to the engine: for ``"sim"``
    ``progress(done, total, broadcasts)`` and ``status(text)``; for ``"distributed"`` those of
    ``zenform.runtime.launch.launcher.run_distributed`` (``mode``, ``sync``, ``agents_per_process``,
    ``wait_timeout``, ``progress``, ``recording``...).
    """
    from zenform.runtime.results.metrics import DEFAULT_TOL
    from zenform.runtime.results.rundir import default_run_dir

    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r} is not one of {', '.join(ENGINES)}")
    sc = scenario_of(scenario, overrides)
    path = Path(out) if out is not None else default_run_dir(sc, engine)
    tol = DEFAULT_TOL if tol is None else float(tol)
    if engine == "sim":
        from zenform.runtime.studies.jobs import simulate as run_sim

        unknown = sorted(set(options) - {"progress", "status"})
        if unknown:
            raise TypeError(f"engine 'sim' takes no option(s) {', '.join(unknown)}")
        run_sim(scenario=sc, out=path, tol=tol, figures=figures, overwrite=overwrite, **options)
    else:
        from zenform.agents.contract import checked_agent_class
        from zenform.runtime.launch.launcher import run_distributed

        checked_agent_class(sc)           # a bad plug-in fails here, before any process starts
        run_distributed(sc, out_dir=path, figures=figures, overwrite=overwrite, tol=tol, **options)
    return written_run(path)


def written_run(path: Path) -> Run:
    """A run directory just written: its small files now, the arrays when first asked for."""
    return Run(path=path, manifest=_json(path / "manifest.json"), metrics=_json(path / "metrics.json") or {},
               traffic=_json(path / "traffic.json"))


def scenario_of(scenario, overrides=None):
    """A ``Scenario`` from a path or a ``Scenario``, with the overrides applied."""
    from zenform.agents.scenario import Scenario, apply_overrides, load_scenario, scenario_from_dict

    sets = override_strings(overrides)
    if isinstance(scenario, Scenario):
        if not sets:
            return scenario
        return scenario_from_dict(apply_overrides(scenario.resolved, sets), source=scenario.name)
    return load_scenario(scenario, sets)


def override_strings(overrides) -> list[str]:
    """``{"a.b": value}`` as ``["a.b=<TOML value>"]``; a list of strings unchanged."""
    if overrides is None:
        return []
    if isinstance(overrides, dict):
        return [f"{key}={toml_value(value)}" for key, value in overrides.items()]
    if isinstance(overrides, str):
        return [overrides]
    return [str(item) for item in overrides]


def toml_value(value) -> str:
    """A Python value as a TOML literal (bool, int, float, str, list, dict, numpy scalars)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")) if not math.isfinite(v) else repr(v)
    if isinstance(value, str):
        return json.dumps(value)          # a TOML basic string
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple, np.ndarray)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"override value {value!r} ({type(value).__name__}) has no TOML form")


def _json(path: Path):
    return json.loads(path.read_text()) if path.exists() else None
