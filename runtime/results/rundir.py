"""The run directory, one layout for every engine.

``RunDir`` writes ``manifest.json``, ``metrics.json``, ``timeseries.npz``, ``traffic.json``
and ``figures/``. Each file goes to a temporary name and is renamed into place. The manifest
says ``complete: false`` until the last file is in, so a run cut short never passes as done.
A run that failed keeps its error in the manifest, the agent's whole traceback (a law that
raised) in ``error.txt`` and the record so far in ``partial.npz`` (``PartialRecord``).
Reading a run directory back, a partial one too, is here as well. The layout:
docs/scenarios.md, "The run directory".
"""

from __future__ import annotations

import importlib.metadata as md
import io
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from zenform.agents.formation import formation_error_series
from zenform.agents.scenario import Scenario, scenario_from_dict
from zenform.runtime.network import faults
from zenform.runtime.results.code_hash import code_hashes
from zenform.runtime.results.metrics import DEFAULT_TOL, compute_metrics
from zenform.runtime.results.result import SimResult

#: the record a failed run leaves, and the traceback of a law that raised
PARTIAL_FILE = "partial.npz"
ERROR_FILE = "error.txt"
#: what a run writes after its manifest (an overwritten run's are removed first)
RESULT_FILES = ("timeseries.npz", "metrics.json", "traffic.json", "faults.npz", PARTIAL_FILE, ERROR_FILE)
#: the paper's law by its ``[agent] class`` (its entry point is ``paper``)
PAPER_LAW = "zenform.agents.agent:FollowerAgent"


class RunDirError(OSError):
    """The run directory cannot be used (exists already, not writable)."""


@dataclass(frozen=True)
class PartialRecord:
    """What the followers of a failed run had done: per follower ``histories[i]`` (its
    ``history()`` arrays), ``trigger_ticks[i]`` and ``last_tick[i]``, the last tick whose row
    the record holds (rows past it are NaN)."""

    histories: dict[int, dict]
    trigger_ticks: dict[int, list[int]]
    last_tick: dict[int, int | None]


def versions() -> dict:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for dist in ("zenform", "numpy", "numba", "eclipse-zenoh", "msgpack", "matplotlib"):
        try:
            out[dist] = md.version(dist)
        except md.PackageNotFoundError:
            out[dist] = None
    return out


def current_umask() -> int:
    """The process's umask, read without changing it where Linux shows it (the
    ``os.umask`` round trip briefly changes it for every thread)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to a temporary name beside ``path`` and rename it into place, with
    the mode a plain ``open`` would give (0666 less the umask; mkstemp's is 0600)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        os.fchmod(fd, 0o666 & ~current_umask())
        write_fd(fd, data)
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError) and exc.filename is None:   # a full disk names no file: this one
            exc.filename = str(path)
        raise


def write_fd(fd: int, data: bytes) -> None:
    """Write ``data`` to the open file ``fd`` and close it."""
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)


def atomic_write_json(path: Path, obj) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=2, default=_json_default) + "\n").encode())


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def default_run_dir(scenario: Scenario, engine: str, root: str | Path = "runs") -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path(root) / f"{scenario.name}-{engine}-{stamp}"


class RunDir:
    """A run directory being written: manifest first (incomplete), results last."""

    def __init__(self, path: str | Path, scenario: Scenario, engine: str, *,
                 overwrite: bool = False, extra: dict | None = None):
        self.path = Path(path)
        if (self.path / "manifest.json").exists() and not overwrite:
            raise RunDirError(f"{self.path} already holds a run; choose another --out or pass --overwrite")
        if self.path.is_dir() and not (self.path / "manifest.json").exists() and any(self.path.iterdir()):
            raise RunDirError(f"{self.path} holds files and no run; a run goes into a new or empty folder: "
                              f"choose another --out")
        if self.path.is_dir():
            _drop_results(self.path)      # an overwritten run's: none of them may pass for the new one's
        try:
            self.path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunDirError(f"cannot create run directory {self.path}: {exc.strerror}") from None
        self.scenario = scenario
        self._t0 = time.perf_counter()
        self.manifest = {
            "complete": False,
            "engine": engine,
            "name": scenario.name,
            "seed": scenario.seed,
            "started": datetime.now(UTC).isoformat(timespec="seconds"),
            "command": sys.argv,
            "versions": versions(),
            "code": code_hashes(scenario).as_dict(),
            "scenario": scenario.resolved,
            **(extra or {}),
        }
        self.write_manifest()

    def write_manifest(self, **fields) -> None:
        self.manifest.update(fields)
        atomic_write_json(self.path / "manifest.json", self.manifest)

    def fail(self, error: BaseException) -> None:
        """Record why the run stopped; the directory stays marked incomplete. An agent's
        traceback (``error.traceback``: a law that raised) goes to ``error.txt``, whose path
        the error then carries (``error.error_file``)."""
        tb = getattr(error, "traceback", None)
        extra = {}
        if isinstance(tb, str) and tb:
            path = self.path / ERROR_FILE
            try:
                atomic_write_bytes(path, f"{type(error).__name__}: {error}\n\n{tb}".encode())
                extra["error_file"] = ERROR_FILE
                error.error_file = str(path)   # type: ignore[attr-defined]  # AgentFailed's
            except OSError:
                pass                      # no room for it: the manifest's error still says what failed
        self.write_manifest(complete=False, error=f"{type(error).__name__}: {error}",
                            wall_time=time.perf_counter() - self._t0, **extra)

    def fail_quietly(self, error: OSError) -> None:
        """``fail(error)``, unless the manifest cannot be written either (the same full
        disk): ``error`` is what the caller raises, with a note that the manifest lacks it."""
        try:
            self.fail(error)
        except OSError as also:
            error.add_note(f"{self.path / 'manifest.json'} does not record it: {also.strerror or also}")

    def write_partial(self, record: PartialRecord, **manifest) -> None:
        """The followers' record so far: ``partial.npz`` holds ``<field>.<i>`` (each
        follower's history arrays) and ``trigger_ticks.<i>``; the manifest (still
        ``complete: false``) says what is there, with ``manifest``'s fields beside."""
        arrays = {}
        for i, history in sorted(record.histories.items()):
            for name, a in history.items():
                arrays[f"{name}.{i}"] = a
            arrays[f"trigger_ticks.{i}"] = np.asarray(record.trigger_ticks.get(i, ()), dtype=np.int64)
        atomic_write_bytes(self.path / PARTIAL_FILE, _npz_bytes(arrays, compressed=True))
        self.write_manifest(partial={
            "file": PARTIAL_FILE, "agents": sorted(record.histories),
            "last_tick": {str(i): record.last_tick.get(i) for i in sorted(record.histories)}, **manifest})

    @property
    def figures_dir(self) -> Path:
        """Where the figures go (``figures.draw.start_figures`` draws them there)."""
        return self.path / "figures"

    def finish(self, result: SimResult, *, traffic: dict | None = None, fault_events=None,
               tol: float = DEFAULT_TOL, drawing=None, info: dict | None = None) -> dict:
        """Write the arrays, the metrics, ``traffic.json`` (``traffic``; this is its one
        writer) and, for a faulted run, ``faults.npz`` (``fault_events``, (M, 6)); wait for
        ``drawing`` (figures being drawn into ``figures_dir`` by their owner, anything with a
        ``wait()``: ``figures.draw.start_figures``), then mark the run complete."""
        metrics = compute_metrics(result, self.scenario.time.tick, tol)
        try:
            atomic_write_bytes(self.path / "timeseries.npz", _npz_bytes(result.arrays()))
            atomic_write_json(self.path / "metrics.json", metrics)
            if traffic is not None:
                atomic_write_json(self.path / "traffic.json", traffic)
            if fault_events is not None:
                record = faults.record_arrays(fault_events)
                atomic_write_bytes(self.path / "faults.npz", _npz_bytes(record, compressed=True))
        except OSError as exc:        # a full disk: the manifest says so, if it still can be written
            self.fail_quietly(exc)
            raise
        if drawing is not None:
            drawing.wait()
        self.write_manifest(complete=True, wall_time=time.perf_counter() - self._t0,
                            finished=datetime.now(UTC).isoformat(timespec="seconds"),
                            **({"info": info} if info else {}))
        return metrics


def _drop_results(path: Path) -> None:
    """Remove the files a run writes after its manifest from the run directory ``path``."""
    for name in RESULT_FILES:
        try:
            (path / name).unlink()
        except FileNotFoundError:
            pass


def _npz_bytes(arrays: dict, *, compressed: bool = False) -> bytes:
    """An npz, uncompressed unless asked: float series barely compress, and zlib costs more
    time than the space saves (docs/performance.md, "Writing the run directory"); ``np.load``
    reads both forms."""
    bio = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(bio, **arrays)
    return bio.getvalue()


def load_manifest_and_result(path: str | Path) -> tuple[dict, SimResult]:
    """Read a run directory back: its manifest and its result; for a run that failed, the
    partial record (``partial.npz``) as a result whose ``last_tick`` says up to which tick
    each follower got."""
    path = Path(path)
    manifest = json.loads((path / "manifest.json").read_text())
    if not (path / "timeseries.npz").exists():
        if is_partial(path, manifest):
            return manifest, load_partial(path, manifest)
        why = f"; it stopped on {manifest['error']}" if manifest.get("error") else ""
        raise RunDirError(f"{path}: no timeseries.npz and no {PARTIAL_FILE} (the run is incomplete{why})"
                          if not manifest.get("complete") else f"{path}: no timeseries.npz")
    with np.load(path / "timeseries.npz") as data:
        result = SimResult.from_arrays({k: data[k] for k in data.files})
    return manifest, result


def is_partial(path: str | Path, manifest: dict) -> bool:
    """Whether the run directory holds a partial record and no complete one."""
    return (not manifest.get("complete") and isinstance(manifest.get("partial"), dict)
            and (Path(path) / PARTIAL_FILE).exists())


def partial_summary(manifest: dict) -> str | None:
    """How far a failed run's partial record goes, in a few words (None: no partial record):
    ``partial.npz: 6 followers, up to ticks 50-53 of 2000``."""
    info = manifest.get("partial")
    if manifest.get("complete") or not isinstance(info, dict):
        return None
    ticks = [int(k) for k in (info.get("last_tick") or {}).values() if k is not None]
    time_ = (manifest.get("scenario") or {}).get("time") or {}
    of = f" of {round(time_['duration'] / time_['tick'])}" if time_.get("duration") and time_.get("tick") else ""
    span = "no tick" if not ticks else (f"tick {ticks[0]}" if min(ticks) == max(ticks)
                                        else f"ticks {min(ticks)}-{max(ticks)}")
    n = len(info.get("agents") or [])
    return f"{info.get('file', PARTIAL_FILE)}: {n} follower{'s' if n != 1 else ''}, up to {span}{of}"


def load_partial(path: str | Path, manifest: dict) -> SimResult:
    """``partial.npz`` as a ``SimResult`` of every follower, with ``last_tick`` (N,): the last
    tick whose row each follower's record holds, rows past it NaN (-1 and all rows NaN for a
    follower whose record never came)."""
    info = manifest["partial"]
    resolved = manifest.get("scenario") or {}
    with np.load(Path(path) / info.get("file", PARTIAL_FILE)) as data:
        record = _per_follower({k: data[k] for k in data.files})
    if not record:
        raise RunDirError(f"{path}: {PARTIAL_FILE} holds no follower's record")
    adjacency = (resolved.get("graph") or {}).get("adjacency")
    n = max(len(adjacency) if isinstance(adjacency, list) else 0, max(record) + 1)
    template = next(iter(record.values()))[0]
    rows = len(next(iter(template.values()))) if template else 0
    reported = {int(i): k for i, k in (info.get("last_tick") or {}).items()}
    # a record without its last tick holds every row it has; a follower without one, none
    last = np.array([(rows - 1 if reported.get(i) is None else int(reported[i])) if i in record else -1
                     for i in range(n)], dtype=np.int64)
    blank = {name: np.full(a.shape, np.nan) for name, a in template.items()}
    histories = [{name: _cut(a, int(last[i])) for name, a in (record[i][0] if i in record else blank).items()}
                 for i in range(n)]
    ticks = [record[i][1] if i in record else np.zeros(0, dtype=np.int64) for i in range(n)]
    tick = float((resolved.get("time") or {}).get("tick", 1.0))
    t = np.arange(rows) * tick
    stack = {name: np.stack([h[name] for h in histories], axis=1) for name in template}
    if "error" not in stack and "x" in stack and _paper_law(resolved):
        stack["error"] = _formation_error(resolved, t, stack["x"])
    result = SimResult.from_series(t, stack, ticks, info={"partial": True})
    result.last_tick = last
    return result


def _per_follower(arrays: dict) -> dict[int, tuple[dict, np.ndarray]]:
    """``<field>.<i>`` and ``trigger_ticks.<i>`` as follower i's (history, trigger ticks)."""
    out: dict[int, tuple[dict, np.ndarray]] = {}
    for key, a in arrays.items():
        name, _, index = key.rpartition(".")
        if not index.isdigit():
            continue
        history = out.setdefault(int(index), ({}, np.zeros(0, dtype=np.int64)))[0]
        if name == "trigger_ticks":
            out[int(index)] = (history, a.astype(np.int64))
        else:
            history[name] = a
    return out


def _cut(a: np.ndarray, last: int) -> np.ndarray:
    """``a`` with its rows past ``last`` NaN (a float array; others as they are)."""
    if not np.issubdtype(a.dtype, np.floating):
        return a
    out = a.copy()
    out[max(last + 1, 0):] = np.nan
    return out


def _paper_law(resolved: dict) -> bool:
    """Whether the resolved scenario runs the paper's law (no ``[agent]`` class, or naming it)."""
    return (resolved.get("agent") or {}).get("class") in (None, "paper", PAPER_LAW)


def _formation_error(resolved: dict, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The paper law's formation error ``x_i - x_0 - sigma_i`` from the resolved scenario."""
    sc = scenario_from_dict(resolved, source="manifest.json")
    return formation_error_series(sc.leader, sc.formation, t, x)


def load_fault_events(path: str | Path) -> np.ndarray:
    """A run directory's ``faults.npz`` as the (M, 6) event array (``faults.EVENT_FIELDS``)."""
    with np.load(Path(path) / "faults.npz") as data:
        return faults.events_of(data)
