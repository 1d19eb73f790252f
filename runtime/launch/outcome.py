"""What a distributed run produced, and the run directory's files written from it."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from zenform.runtime.errors import RunAborted
from zenform.runtime.figures.draw import start_figures
from zenform.runtime.launch.options import Output
from zenform.runtime.lockstep.pacing import summarise
from zenform.runtime.network import faults
from zenform.runtime.results.failure import as_law_error
from zenform.runtime.results.result import SimResult
from zenform.runtime.results.rundir import PartialRecord, RunDir
from zenform.runtime.results.traffic import build_traffic
from zenform.runtime.wire.keys import Keys

if TYPE_CHECKING:
    from zenform.runtime.lockstep.coordinator import Coordinator

#: the engine of a distributed run, in its run directory's manifest and its default name
#: (``runs/<name>-distributed-<time>``, from ``zenform run`` and ``zenform.simulate`` alike)
DISTRIBUTED = "distributed"


@dataclass
class DistributedRun:
    """What a distributed run produced, for the run-directory writer."""

    run_id: str
    prefix: str
    endpoint: str | None                 # the router's (None where none was given)
    processes: list[dict]
    histories: dict[int, dict] = field(repr=False)
    trigger_ticks: dict[int, list[int]] = field(repr=False)
    traffic: dict = field(repr=False)
    wall_s: float = 0.0
    timing: dict = field(default_factory=dict)
    metrics: dict | None = field(default=None, repr=False)
    fault_events: object = field(default=None, repr=False)   # (M, 6) faults.EVENT_FIELDS or None
    recording: dict | None = None        # where the rerun recording went (``Output.recording``)

    def sim_result(self, scenario):
        """The histories as a ``SimResult`` (the same type the reference engine returns); each
        follower's arrays become views into its stacks (``adopt``: one copy of the record)."""
        n = len(self.histories)
        return SimResult.from_histories(scenario, [self.histories[i] for i in range(n)],
                                        [self.trigger_ticks[i] for i in range(n)],
                                        info={"engine": DISTRIBUTED, "run_id": self.run_id}, adopt=True)


def finish_rundir(rundir, scenario, run: DistributedRun, processes: list[dict], output: Output) -> None:
    """The end of a distributed run's directory: processes, results, traffic, faults, and
    the figures (``output.figures``)."""
    rundir.write_manifest(processes=processes)
    tol = output.tol
    result = run.sim_result(scenario)
    drawing = start_figures(rundir.figures_dir, scenario, result, tol=tol) if output.figures else None
    if run.fault_events is not None:     # the fault totals in traffic.json; the crashes as the coordinator saw them
        run.traffic.update(faults.summary(run.fault_events, scenario) | {"crashed": run.traffic.get("crashed", [])})
    run.metrics = rundir.finish(result, traffic=run.traffic, fault_events=run.fault_events, tol=tol,
                                drawing=drawing, info={"timing": run.timing, "wall_s": run.wall_s})


def record_abort(rundir, coord, exc: BaseException) -> None:
    """An aborted run: the run directory (if any) says why, and keeps the records the
    surviving agents handed over (``write_partial``) when the coordinator got that far."""
    if rundir is None:
        return
    rundir.fail(exc)
    if coord is not None and coord.partial:
        write_partial(rundir, coord)


def write_partial(rundir, coord) -> None:
    """The records the agents handed over when the run was aborted (``partial.npz``,
    ``RunDir.write_partial``), with the coordinator's tick and the messages rejected."""
    got = sorted(coord.partial.items())
    record = PartialRecord(histories={i: r.history for i, r in got},
                           trigger_ticks={i: list(r.trigger_ticks) for i, r in got},
                           last_tick={i: r.counters.get("last_tick") for i, r in got})
    rundir.write_partial(record, coordinator_tick=coord.tick,
                         rejected={"coordinator": coord.codec.counts(),
                                   **{f"agent {i}": r.counters.get("rejected", {}) for i, r in got}})


def assemble_run(scenario, report, *, endpoint: str | None, processes: list[dict],
                 wall_s: float) -> DistributedRun:
    """A ``DistributedRun`` (histories, trigger ticks, traffic, timing) from the coordinator's
    report; also what a multi-host ``zenform coordinator`` uses after ``run_coordinator``."""
    run_id = report.run_id
    counters = {i: r.counters for i, r in report.results.items()}
    late = [c.pop("pace_late") for _, c in sorted(counters.items()) if "pace_late" in c]
    traffic = build_traffic(scenario, run_id, counters, report.counters, report.kernel)
    if "pace" in report.counters:       # --pace R: the late ticks (``pacing.summarise``)
        mine = report.counters.pop("pace_late", None)
        traffic["pacing"] = summarise(report.counters.pop("pace"), late + ([mine] if mine else []),
                                      scenario.n_ticks)
    ticks_s = report.counters["ticks_s"]
    timing = {
        "startup_s": report.counters["startup_s"], "ticks_s": ticks_s,
        "ticks_per_s": scenario.n_ticks / ticks_s if ticks_s > 0 else None,
        "coordinator_wait_s": report.counters["wait_s"],
        "coordinator_cpu_s": {k: report.counters[k] for k in ("cpu_main_s", "cpu_other_s")
                              if k in report.counters},
        "agents": {str(i): {k: c[k] for k in ("wait_s", "compute_s", "send_s", "cpu_main_s", "cpu_other_s")
                            if k in c}
                   for i, c in sorted(counters.items())},
    }
    events = None
    if not scenario.plain:
        flat = [v for i in sorted(counters) for v in counters[i].get("fault_events", [])]
        events = faults.event_array(faults.crash_events(scenario) + [tuple(flat[r:r + 6])
                                                                     for r in range(0, len(flat), 6)])
        traffic["crashed"] = report.counters.get("crashed", [])
        for c in counters.values():
            c.pop("fault_events", None)
    return DistributedRun(
        run_id=run_id, prefix=Keys(run_id).prefix, endpoint=endpoint, processes=processes,
        histories={i: r.history for i, r in sorted(report.results.items())},
        trigger_ticks={i: list(r.trigger_ticks) for i, r in sorted(report.results.items())},
        traffic=traffic, wall_s=wall_s, timing=timing, fault_events=events)


def sigterm_aborts() -> Callable[[], object]:
    """Turn SIGTERM into ``RunAborted`` while a run is on (main thread only); the restorer."""
    if threading.current_thread() is not threading.main_thread():
        return lambda: None

    def on_term(signum, frame):
        raise RunAborted(f"terminated by signal {signum}")
    previous = signal.signal(signal.SIGTERM, on_term)
    return lambda: signal.signal(signal.SIGTERM, previous)


class RunFrame:
    """What every launch of a distributed run does around it (``run_distributed``,
    ``run_hosted``, ``coordinate``): the run directory of ``output`` opened with the run's ids
    (``output.out_dir`` None: none), the wall clock from here, and as a ``with`` block: SIGTERM as ``RunAborted``
    (``sigterm``), and an abort recorded in the run directory with the survivors' records
    once a coordinator holds them (``coord``; ``on_abort`` callables run first). ``finish``
    makes the ``DistributedRun`` and finishes the directory."""

    def __init__(self, scenario, output: Output, *, run_id: str, sigterm: bool = True, **manifest):
        self.t_start = time.monotonic()
        self.scenario, self.output, self.sigterm = scenario, output, sigterm
        self.rundir = None
        if output.out_dir is not None:
            self.rundir = RunDir(output.out_dir, scenario, DISTRIBUTED, overwrite=output.overwrite,
                                 extra={"run_id": run_id, "key_prefix": Keys(run_id).prefix, **manifest})
        self.coord: Coordinator | None = None
        self.on_abort: list[Callable[[], object]] = []
        self._restore: Callable[[], object] = lambda: None

    def __enter__(self) -> RunFrame:
        if self.sigterm:
            self._restore = sigterm_aborts()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        """An abort recorded; an agent's law that raised (an ``AgentFailed`` with the law's
        frames) is raised as the ``LawError`` the reference engine raises too."""
        law = as_law_error(exc) if exc is not None else None
        try:
            if exc is not None:
                for undo in self.on_abort:
                    undo()
                record_abort(self.rundir, self.coord, law or exc)
        finally:
            self._restore()
        if law is not None and law is not exc:
            raise law from None

    def run(self, report, *, endpoint: str | None, processes: list[dict]) -> DistributedRun:
        """The ``DistributedRun`` of the coordinator's ``report`` (wall time up to now)."""
        return assemble_run(self.scenario, report, endpoint=endpoint, processes=processes,
                            wall_s=time.monotonic() - self.t_start)

    def finish(self, run: DistributedRun, processes: list[dict]) -> DistributedRun:
        """The run directory finished (``finish_rundir``), if there is one; ``run``."""
        if self.rundir is not None:
            finish_rundir(self.rundir, self.scenario, run, processes, self.output)
        return run
