"""The Python API: run a scenario from a notebook or a script, read any run back.

``simulate(scenario, engine="sim" | "distributed", ...)`` writes the same run directory as
``zenform sim`` (the in-process reference engine) or ``zenform run`` (one OS process per
follower over Zenoh) and returns it as a ``Run``. ``load_run(path)`` reads any run directory
back, a failed run's partial record too. Errors are the library's exceptions
(``ScenarioError``, ``AgentContractError``, ``DivergenceError``, ``LawError`` for a law that
raises under either engine, ``TransportError``...); nothing is printed. README.md, "Write
your own law".
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from zenform.agents.contract import checked_agent_class
from zenform.agents.scenario import Scenario, apply_overrides, load_scenario, scenario_from_dict
from zenform.runtime.launch.options import Credentials, Output, Topology
from zenform.runtime.recording.options import RecordingOptions
from zenform.runtime.results.metrics import DEFAULT_TOL
from zenform.runtime.results.result import SimResult
from zenform.runtime.results.rundir import default_run_dir, load_manifest_and_result
from zenform.runtime.results.traffic import read_traffic
from zenform.runtime.wire import protocol

ENGINES = ("sim", "distributed")
#: the options of ``engine="sim"`` (``jobs.simulate_to_dir``'s)
SIM_OPTIONS = ("progress", "status")
#: the options of ``engine="distributed"``, the keywords of before the options objects
DISTRIBUTED_OPTIONS = ("agent_factory", "mode", "connect", "agents_per_process", "sync", "wait_timeout",
                       "startup_timeout", "pace", "pace_tolerance", "progress", "progress_interval", "status",
                       "recording", "run_id", "secret", "on_start")

Overrides = Mapping[str, Any] | Sequence[str] | str | None


@dataclass
class Run:
    """A run directory read back: ``path``, ``manifest``, ``metrics``, ``traffic`` (None
    if absent), ``timeseries`` (``t``, every series by name, ``trigger_agent``,
    ``trigger_tick``) and ``result`` (the same as a ``SimResult``: ``run.result.x`` ...)."""

    path: Path
    manifest: dict[str, Any]
    metrics: dict[str, Any]
    traffic: dict[str, Any] | None
    _result: SimResult | None = field(default=None, repr=False)

    @property
    def result(self) -> SimResult:
        """The run's ``SimResult``, read from ``timeseries.npz`` when first asked for."""
        if self._result is None:
            self._result = load_manifest_and_result(self.path)[1]
        return self._result

    @property
    def timeseries(self) -> dict[str, np.ndarray]:
        return self.result.arrays()

    @property
    def complete(self) -> bool:
        return bool(self.manifest.get("complete"))

    @property
    def partial(self) -> bool:
        """Whether this is the record of a run that failed (``partial.npz``): ``result`` and
        ``timeseries`` hold what the followers had done, ``last_tick`` how far each got."""
        return self.result.partial

    @property
    def last_tick(self) -> np.ndarray | None:
        """Per follower, the last tick whose row the partial record holds (rows past it are
        NaN; -1: no record came); None for a complete run."""
        return self.result.last_tick


def load_run(path: str | Path) -> Run:
    """Read a run directory written by any engine (``zenform sim``/``run``/``simulate``); of
    a run that failed, its partial record (``run.partial``, ``run.last_tick``)."""
    path = Path(path)
    manifest, result = load_manifest_and_result(path)
    return Run(path=path, manifest=manifest, metrics=_json(path / "metrics.json") or {},
               traffic=read_traffic(_json(path / "traffic.json")), _result=result)


def simulate(scenario: str | Path | Scenario, engine: str = "sim", out: str | Path | None = None,
             overrides: Overrides = None, *, tol: float | None = None, figures: bool = True,
             overwrite: bool = False, **options: Any) -> Run:
    """Run ``scenario`` (a TOML path or a ``Scenario``) into the run directory ``out``
    (default ``runs/<name>-<engine>-<time>``, as the CLI) and return it as a ``Run``.

    ``overrides``: ``{"controller.law": "finite_time"}`` (Python values) or a list of
    ``"key=value"`` strings, as ``--set``. ``options`` go to the engine: for ``"sim"``
    ``progress(done, total, broadcasts)`` and ``status(text)``; for ``"distributed"``
    ``DISTRIBUTED_OPTIONS`` (``mode``, ``sync``, ``agents_per_process`` (K or ``"auto"``), ``wait_timeout``,
    ``progress(d)``, ``recording={"rrd": FILE}``...), which become the options objects of
    ``zenform.runtime.hosts.launch.launch``.
    """
    if engine not in ENGINES:
        raise ValueError(f"engine {engine!r} is not one of {', '.join(ENGINES)}")
    unknown = sorted(set(options) - set(SIM_OPTIONS if engine == "sim" else DISTRIBUTED_OPTIONS))
    if unknown:
        raise TypeError(f"engine {engine!r} takes no option(s) {', '.join(unknown)}")
    sc = scenario_of(scenario, overrides)
    path = Path(out) if out is not None else default_run_dir(sc, engine)
    tol = DEFAULT_TOL if tol is None else float(tol)
    if engine == "sim":
        from zenform.runtime.studies.jobs import simulate_to_dir  # lazy: the reference engine only for "sim"

        simulate_to_dir(scenario=sc, out=path, tol=tol, figures=figures, overwrite=overwrite, **options)
    else:
        checked_agent_class(sc)           # a bad plug-in fails here, before any process starts
        _launch(sc, path, tol, figures, overwrite, options)
    return written_run(path)


def _launch(sc: Scenario, path: Path, tol: float, figures: bool, overwrite: bool, options: dict[str, Any]) -> None:
    """``engine="distributed"``: the options objects built from ``simulate``'s keywords."""
    # lazy: the distributed runtime (Zenoh, the lock-step core) only for engine="distributed"
    from zenform.runtime.hosts.launch import launch
    from zenform.runtime.lockstep.options import ClockOptions, Pacing, Progress, Timeouts

    o = options.get
    rec = o("recording")
    clock = ClockOptions(o("sync", protocol.COORDINATOR),
                         Timeouts(o("startup_timeout", protocol.LOCAL_STARTUP_TIMEOUT),
                                  o("wait_timeout", protocol.WAIT_TIMEOUT)),
                         Pacing(o("pace"), o("pace_tolerance")))
    launch(sc, agent_factory=o("agent_factory"), clock=clock,
           topology=Topology(o("mode", "client"), o("connect") or (), agents_per_process=o("agents_per_process") or 1),
           progress=Progress(o("progress"), o("progress_interval", 0.5), o("status")),
           output=Output(path, overwrite, figures, tol, RecordingOptions(**rec) if isinstance(rec, dict) else rec),
           credentials=Credentials(o("run_id"), o("secret")), on_start=o("on_start"))


def written_run(path: Path) -> Run:
    """A run directory just written: its small files now, the arrays when first asked for."""
    return Run(path=path, manifest=_json(path / "manifest.json"), metrics=_json(path / "metrics.json") or {},
               traffic=read_traffic(_json(path / "traffic.json")))


def scenario_of(scenario: str | Path | Scenario, overrides: Overrides = None) -> Scenario:
    """A ``Scenario`` from a path or a ``Scenario``, with the overrides applied."""
    sets = override_strings(overrides)
    if isinstance(scenario, Scenario):
        if not sets:
            return scenario
        return scenario_from_dict(apply_overrides(scenario.resolved, sets), source=scenario.name)
    return load_scenario(scenario, sets)


def override_strings(overrides: Overrides) -> list[str]:
    """``{"a.b": value}`` as ``["a.b=<TOML value>"]`` (``None``: ``"a.b="``, which removes the
    key, as ``--set a.b=``); a list of strings unchanged."""
    if overrides is None:
        return []
    if isinstance(overrides, dict):
        return [f"{key}=" + ("" if value is None else toml_value(value)) for key, value in overrides.items()]
    if isinstance(overrides, str):
        return [overrides]
    return [str(item) for item in overrides]


def toml_value(value: Any) -> str:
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


def sweep(scenario: str | Path, vary: Mapping[str, Sequence[Any]] | Sequence[str], overrides: Overrides = None, *,
          seeds: int = 1, out: str | Path, cluster: Any = None, progress: Any = None, **options: Any) -> list[dict]:
    """Run the grid ``vary`` (``{"faults.loss": [0, 0.1]}`` or ``["faults.loss=0,0.1"]``) times
    ``seeds`` seeds of the scenario file ``scenario`` into the sweep folder ``out``, as
    ``zenform sweep``; return the grid's rows. ``cluster``: None (local processes),
    ``"local"`` (a Dask ``LocalCluster``), a scheduler address (``"tcp://host:8786"``) or a
    ``distributed.Client`` (e.g. of dask-jobqueue's ``SLURMCluster``); ``progress(p)`` gets a
    ``SweepProgress``; ``options``: ``SweepOptions``' fields (``tol``, ``workers``,
    ``distributed``, ``keep_runs``, ``overwrite``, ``retry_failed``). docs/sweeps.md."""
    from zenform.runtime.studies.sweep import Grid, run_sweep  # lazy: the sweep's packages only for a sweep

    if isinstance(vary, Mapping):
        vary = [f"{key}=" + ",".join(toml_value(v) for v in values) for key, values in vary.items()]
    grid = Grid(str(scenario), tuple(override_strings(overrides)), tuple(vary), seeds)
    return run_sweep(grid, out=out, progress=progress, cluster=cluster, **options)


def _json(path: Path) -> Any:
    return json.loads(path.read_text()) if path.exists() else None
