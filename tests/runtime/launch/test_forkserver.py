"""The agents' fork server (runtime/launch/agent_server.py): agents are forks of a server that
imported numpy, numba and the kernel and never Zenoh; they get the launcher's environment
and stdout as a spawned child did; the server and its agents go when the launcher does."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from tests.runtime.launch.test_runtime_distributed import alive, wait_until
from zenform.runtime.launch import agent_server
from zenform_fork_probe import probe

pytestmark = pytest.mark.zenoh
PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"


def _run_probe() -> dict:
    import multiprocessing as mp

    ctx = agent_server.context()
    name = f"ZENFORM_PROBE_{uuid.uuid4().hex[:8].upper()}"
    os.environ[name] = "set after the server started"
    try:
        recv, send = mp.Pipe(duplex=False)
        p = ctx.Process(target=agent_server.entry,
                        args=(probe, (send, name), dict(os.environ), agent_server.Stdio()))
        p.start()
        send.close()
        got = recv.recv()
        p.join(timeout=30)
        assert p.exitcode == 0
        got["name"], got["pid"] = name, p.pid
        return got
    finally:
        del os.environ[name]


def test_agents_fork_from_a_server_that_never_imported_zenoh(capfd):
    """The server preloads numpy, numba and the kernel; Zenoh is not imported in it (the
    probe looks before anything runs); the child sees the launcher's environment as it is
    when the child starts (set after the server did) and prints on the launcher's stdout."""
    if not agent_server.available():
        pytest.skip("no fork server on this platform")
    assert agent_server.prestart()
    got = _run_probe()
    assert got["zenoh_at_entry"] is False
    assert got["numba"] and got["kernel"]             # preloaded: the fork server's imports
    from zenform.agents import jit
    marker = jit.warm_marker()
    if marker.exists() and marker.stat().st_mtime < agent_server.started_at():
        assert got["overloads"] >= 1                  # compiled before the server started: loaded from the cache
    assert got["env"] == "set after the server started"
    assert got["ppid"] != os.getpid()                 # a child of the server, not of this process
    assert got["alive_fd"] is None                    # its copy of the server's pipe closed
    assert f"probe {got['name']} on stdout" in capfd.readouterr().out


def test_a_changed_fingerprint_falls_back_to_spawn(monkeypatch):
    """Imports the server made are checked: a changed NUMBA_* setting means spawn."""
    if not agent_server.available():
        pytest.skip("no fork server on this platform")
    agent_server.prestart()
    assert agent_server.context().get_start_method() == "forkserver"
    monkeypatch.setenv("NUMBA_OPT", "1")
    assert agent_server.context().get_start_method() == "spawn"
    got = _run_probe()
    assert got["ppid"] == os.getpid() and got["numba"] is False and got["zenoh_at_entry"] is False


def test_zenform_agent_start_spawn_asks_for_spawn(monkeypatch):
    monkeypatch.setenv(agent_server.START_ENV, "spawn")
    assert not agent_server.available()
    assert agent_server.context().get_start_method() == "spawn"


def test_sigkill_of_zenform_run_takes_the_server_and_agents_down(tmp_path, reaped):
    """No orphan when the launcher is SIGKILLed mid-run: the fork server sees the launcher
    go (every agent closed its copy of the server's pipe) and the agents' PR_SET_PDEATHSIG
    ends them."""
    marker = uuid.uuid4().hex
    out = tmp_path / "run"
    proc = reaped(subprocess.Popen([sys.executable, "-m", "zenform", "run", str(PAPER), "--set", "time.duration=300",
                                    "--out", str(out), "--no-figures"], env={**os.environ, "ZENFORM_TEST_MARK": marker},
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))

    def agents():
        try:
            m = json.loads((out / "manifest.json").read_text())
        except (OSError, ValueError):
            return None
        pids = [p["pid"] for p in m.get("processes", []) if p["role"] == "agent"]
        return pids or None

    wait_until(lambda: agents() is not None or proc.poll() is not None, 90.0, "the agents to start")
    pids = agents()
    assert pids, proc.stderr.read()
    server = {int(open(f"/proc/{p}/stat").read().split(")")[-1].split()[1]) for p in pids}
    assert len(server) == 1 and proc.pid not in server      # forked by one server, not by the launcher
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    wait_until(lambda: not any(alive(p) for p in pids + list(server)), 15.0,
               "the agents and the fork server to exit")
