"""A real Dask cluster on loopback for the sweep tests: ``dask scheduler`` and ``dask worker``
processes started by the test, each in a process group of its own, killed at the end."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

START_S = 60.0               # a loaded 2-core CI machine: interpreter start and imports of dask


@dataclass
class LoopbackCluster:
    folder: Path
    scheduler: subprocess.Popen | None = None
    workers: list[subprocess.Popen] = field(default_factory=list)
    address: str = ""

    @property
    def file(self) -> Path:
        return self.folder / "scheduler.json"

    def start_scheduler(self) -> None:
        self.file.unlink(missing_ok=True)
        self.scheduler = _start([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                 "--port", "0", "--no-dashboard", "--scheduler-file", str(self.file)],
                                self.folder / "scheduler.log")
        self.address = _wait_for(lambda: json.loads(self.file.read_text())["address"] if self.file.exists() else None)

    def add_worker(self) -> subprocess.Popen:
        n = len(self.workers)
        worker = _start([sys.executable, "-m", "distributed.cli.dask_worker", "--scheduler-file", str(self.file),
                         "--nthreads", "1", "--nworkers", "1", "--no-dashboard", "--host", "127.0.0.1",
                         "--name", f"w{n}"], self.folder / f"worker{n}.log")
        self.workers.append(worker)
        return worker

    def wait_workers(self, client, n: int) -> None:
        _wait_for(lambda: len(client.scheduler_info()["workers"]) >= n or None)

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL the process group (a nanny and its worker) and reap it."""
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        proc.wait(timeout=10)

    def stop(self) -> None:
        for proc in [*self.workers, *([self.scheduler] if self.scheduler else [])]:
            self.kill(proc)


def _start(cmd: list[str], log: Path) -> subprocess.Popen:
    with open(log, "wb") as fh:
        return subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)


def _wait_for(probe):
    deadline = time.monotonic() + START_S
    while time.monotonic() < deadline:
        try:
            value = probe()
        except (OSError, ValueError, KeyError):
            value = None
        if value:
            return value
        time.sleep(0.1)
    raise TimeoutError(f"not ready within {START_S:g} s")
