"""Where a run's files go and how writing them fails: ``--out`` into a folder that holds files
and no run is refused (exit 2, nothing written) while an empty one is used; an overwritten
run leaves none of its old results behind; a full disk names the file and is recorded in the
manifest (ENOSPC from a patched writer: a small tmpfs needs privileges); ``zenform router``
started with SIGINT ignored, as a script's background job is, still stops on SIGINT."""

from __future__ import annotations

import errno
import json
import os
import select
import signal
import subprocess
import sys
import time

import pytest
from typer.testing import CliRunner

import zenform
from tests.conftest import PAPER
from zenform.cli.main import app
from zenform.runtime.results import rundir
from zenform.runtime.transport.zenoh_transport import loopback_endpoint

runner = CliRunner()
SHORT = ["--set", "time.duration=0.05", "--no-figures"]
#: a refused run starts nothing; a router is up within seconds (60: a loaded machine)
TIMEOUT = 60


def test_a_folder_with_files_and_no_run_is_refused(tmp_path):
    out = tmp_path / "notes"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    r = runner.invoke(app, ["sim", str(PAPER), "--out", str(out), *SHORT])
    assert r.exit_code == 2, r.output
    assert f"{out} holds files and no run" in r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    proc = subprocess.run([sys.executable, "-m", "zenform", "run", str(PAPER), "--out", str(out), *SHORT],
                          capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 2 and f"{out} holds files and no run" in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]


def test_an_empty_folder_is_used(tmp_path):
    out = tmp_path / "empty"
    out.mkdir()
    r = runner.invoke(app, ["sim", str(PAPER), "--out", str(out), *SHORT])
    assert r.exit_code == 0, r.output
    assert zenform.load_run(out).complete


def test_an_overwritten_run_keeps_none_of_the_old_results(tmp_path):
    out = tmp_path / "run"
    assert runner.invoke(app, ["sim", str(PAPER), "--out", str(out), *SHORT]).exit_code == 0
    (out / "partial.npz").write_bytes(b"old")
    (out / "error.txt").write_text("old")
    rundir.RunDir(out, zenform.api.scenario_of(PAPER, ["time.duration=0.05"]), "sim", overwrite=True)
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json"]


def _full_disk(monkeypatch, name: str) -> None:
    """Writing ``name`` (through ``atomic_write_bytes``) fails as on a full disk."""
    real = rundir.write_fd
    target = {"name": name}

    def write(fd: int, data: bytes) -> None:
        if os.readlink(f"/proc/self/fd/{fd}").split("/")[-1].startswith(f".{target['name']}."):
            os.close(fd)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        real(fd, data)

    monkeypatch.setattr(rundir, "write_fd", write)


def test_a_full_disk_names_the_file_and_the_manifest_records_it(tmp_path, monkeypatch):
    out = tmp_path / "run"
    _full_disk(monkeypatch, "timeseries.npz")
    with pytest.raises(OSError) as caught:
        zenform.simulate(PAPER, out=out, overrides={"time.duration": 0.05}, figures=False)
    assert caught.value.errno == errno.ENOSPC and caught.value.filename == str(out / "timeseries.npz")
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is False
    assert "No space left on device" in manifest["error"] and str(out / "timeseries.npz") in manifest["error"]
    assert not any(p.name.startswith(".timeseries.npz.") for p in out.iterdir())     # no temporary left


def test_a_full_disk_under_the_cli_is_one_line_naming_the_file(tmp_path, monkeypatch):
    out = tmp_path / "run"
    _full_disk(monkeypatch, "metrics.json")
    r = runner.invoke(app, ["sim", str(PAPER), "--out", str(out), *SHORT])
    assert r.exit_code == 4, r.output
    assert r.stderr.strip().splitlines()[-1] == f"zenform: {out / 'metrics.json'}: No space left on device"


def test_router_started_with_sigint_ignored_stops_on_sigint(reaped):
    # a script's background job starts with SIGINT ignored (POSIX job control)
    proc = reaped(subprocess.Popen([sys.executable, "-m", "zenform", "router", "--listen", loopback_endpoint()],
                                   stderr=subprocess.PIPE, text=True,
                                   preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)))
    assert proc.stderr is not None
    deadline, line = time.monotonic() + TIMEOUT, ""
    while "listening" not in line and time.monotonic() < deadline:
        if select.select([proc.stderr], [], [], 1.0)[0]:
            line = proc.stderr.readline()
            if not line:                                # it exited
                break
    assert "listening" in line, proc.poll()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=TIMEOUT) == 0
