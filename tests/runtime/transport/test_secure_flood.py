"""The replay flood on a shared (plain) router, bounded: the rogue of ``zenform_rogue.py``
with no pause between rounds, from a process without the secret. On this 2-core machine it
defeats the run in some trials (docs/multi-host.md, "Floods on a shared router"), so what
is tested is what must hold in every trial: the run either equals the reference bit for bit
or ends with a named error of its own (a lock-step timeout, an inbox overflow, a lost
agent) well within the probe's bound; it never hangs and never gives a wrong result."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.zenoh
PROBE = Path(__file__).resolve().parents[3] / "tests" / "programs" / "zenform_flood_probe.py"
BOUND_S = 150
NAMED = ("LockstepTimeout", "InboxOverflow", "AgentFailed", "AgentLost", "NeighbourLost")


def test_replay_flood_on_a_shared_router_ends_bounded_and_never_wrong():
    r = subprocess.run([sys.executable, str(PROBE), "--ticks", "1000", "--max-s", str(BOUND_S)],
                       capture_output=True, text=True, timeout=BOUND_S + 60)
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["rogue_puts"] > 100_000, out                  # it flooded at full speed
    if out["outcome"] == "ok":
        assert out["equal_to_reference"] is True, out
        assert sum(out["rejected"].values()) > 0, out
    else:
        # the run's own error: a session's close timing out behind the flood (Zenoh's ZError)
        # no longer replaces it (launcher ``Sessions.__exit__``)
        assert out["outcome"].split(":")[0] in NAMED, out    # not the probe's alarm, not a hang
        assert out["wall_s"] < BOUND_S, out
