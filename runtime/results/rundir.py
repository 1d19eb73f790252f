"""The run directory, one layout for every engine.

``RunDir`` writes ``manifest.json``, ``metrics.json``, ``timeseries.npz``, ``traffic.json``
and ``figures/``. Each file goes to a temporary name and is renamed into place. The manifest
says ``complete: false`` until the last file is in, so a run cut short never passes as done.
Reading a run directory back is here too. The layout: docs/scenarios.md, "The run directory".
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
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from zenform.agents.scenario import Scenario
from zenform.runtime.network import faults
from zenform.runtime.results.metrics import DEFAULT_TOL, compute_metrics
from zenform.runtime.results.result import SimResult


class RunDirError(OSError):
    """The run directory cannot be used (exists already, not writable)."""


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
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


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
            "scenario": scenario.resolved,
            **(extra or {}),
        }
        self.write_manifest()

    def write_manifest(self, **fields) -> None:
        self.manifest.update(fields)
        atomic_write_json(self.path / "manifest.json", self.manifest)

    def fail(self, error: BaseException) -> None:
        """Record why the run stopped; the directory stays marked incomplete."""
        self.write_manifest(complete=False, error=f"{type(error).__name__}: {error}",
                            wall_time=time.perf_counter() - self._t0)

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
        atomic_write_bytes(self.path / "timeseries.npz", _npz_bytes(result.arrays()))
        atomic_write_json(self.path / "metrics.json", metrics)
        if traffic is not None:
            atomic_write_json(self.path / "traffic.json", traffic)
        if fault_events is not None:
            record = faults.record_arrays(fault_events)
            atomic_write_bytes(self.path / "faults.npz", _npz_bytes(record, compressed=True))
        if drawing is not None:
            drawing.wait()
        self.write_manifest(complete=True, wall_time=time.perf_counter() - self._t0,
                            finished=datetime.now(UTC).isoformat(timespec="seconds"),
                            **({"info": info} if info else {}))
        return metrics


def _npz_bytes(arrays: dict, *, compressed: bool = False) -> bytes:
    """An npz, uncompressed unless asked: float series barely compress, and zlib costs more
    time than the space saves (docs/performance.md, "Writing the run directory"); ``np.load``
    reads both forms."""
    bio = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(bio, **arrays)
    return bio.getvalue()


def load_manifest_and_result(path: str | Path) -> tuple[dict, SimResult]:
    """Read a run directory back: its manifest and its result."""
    path = Path(path)
    manifest = json.loads((path / "manifest.json").read_text())
    with np.load(path / "timeseries.npz") as data:
        result = SimResult.from_arrays({k: data[k] for k in data.files})
    return manifest, result


def load_fault_events(path: str | Path) -> np.ndarray:
    """A run directory's ``faults.npz`` as the (M, 6) event array (``faults.EVENT_FIELDS``)."""
    with np.load(Path(path) / "faults.npz") as data:
        return faults.events_of(data)
