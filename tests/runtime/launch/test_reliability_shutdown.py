"""SIGINT or SIGTERM to ``zenform run`` mid-run: every child gone within 5 s, no orphan (not
even an unrecorded one), no shared memory left in /dev/shm, nothing listening on the router's
port, and the run directory marked incomplete with the reason."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tests.runtime.launch.test_runtime_distributed import alive, wait_until
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire.keys import Keys

pytestmark = pytest.mark.zenoh
PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"


def marked(marker: str) -> list[int]:
    """Every live process whose environment carries ``marker`` (the launcher's children
    inherit it, recorded in the manifest or not)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if marker.encode() in (d / "environ").read_bytes() and alive(int(d.name)):
                    out.append(int(d.name))
            except OSError:
                pass
    return out


def shm_files(pids) -> set[str]:
    found = set()
    for pid in pids:
        try:
            for line in Path(f"/proc/{pid}/maps").read_text().splitlines():
                path = line.split()[-1] if len(line.split()) >= 6 else ""
                if path.startswith("/dev/shm/"):
                    found.add(path)
        except OSError:
            pass
    return found


def listening(port: int) -> str:
    return subprocess.run(["ss", "-tlnH", f"( sport = :{port} )"], capture_output=True, text=True,
                          timeout=5).stdout.strip()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_to_zenform_run_leaves_nothing_behind(tmp_path, sig, reaped):
    marker = f"ZENFORM_TEST_MARK={uuid.uuid4().hex}"
    key, _, value = marker.partition("=")
    out = tmp_path / "run"
    proc = reaped(subprocess.Popen([sys.executable, "-m", "zenform", "run", str(PAPER), "--set", "time.duration=300",
                                    "--out", str(out), "--no-figures", "--sync", "coordinator"],
                                   env={**os.environ, key: value},
                                   stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))

    def manifest():
        try:
            m = json.loads((out / "manifest.json").read_text())
        except (OSError, ValueError):
            return None
        return m if any(p["role"] == "agent" for p in m.get("processes", [])) else None

    wait_until(lambda: manifest() is not None or proc.poll() is not None, 90.0, "the agents to start")
    m = manifest()
    assert m is not None, proc.stderr.read()
    endpoint, keys = m["router_endpoint"], Keys(m["run_id"])
    with transport.open_client(endpoint) as s:       # ticks are running: grants flow
        sub = transport.subscriber(s, keys.grant)
        wait_until(lambda: sub.try_recv() is not None, 90.0, "the first grant")
    pids = [p["pid"] for p in m["processes"]]
    children = marked(value)
    shm = shm_files(children)
    assert set(pids) <= set(children) | {proc.pid}
    proc.send_signal(sig)
    t0 = time.monotonic()
    proc.wait(timeout=10)
    assert time.monotonic() - t0 < 5.0
    assert proc.returncode != 0
    stderr = proc.stderr.read()
    wait_until(lambda: not any(alive(p) for p in pids) and not marked(value), 5.0,
               "every process of the run to exit")
    # Zenoh's shared-memory transport is off (runtime/transport/zenoh_transport.py): nothing is mapped from
    # /dev/shm, so nothing can be left there
    assert shm == set() and not [f for f in shm if os.path.exists(f)], shm
    assert listening(transport.port_of(endpoint)) == ""            # no socket left on the port
    final = json.loads((out / "manifest.json").read_text())
    assert final["complete"] is False and final["error"], stderr
