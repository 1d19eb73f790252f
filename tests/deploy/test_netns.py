"""Multi-host on one machine: each agent in its own network namespace, the router on a bridge
in the root namespace, run with ``zenform router`` / ``coordinator`` / ``agent``; the result
equals the in-process reference engine. Skips where ``ip netns`` is not permitted."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("run_netns", ROOT / "deploy" / "netns" / "run_netns.py")
run_netns = importlib.util.module_from_spec(spec)
spec.loader.exec_module(run_netns)

REASON = run_netns.available()
pytestmark = [pytest.mark.zenoh, pytest.mark.skipif(REASON is not None, reason=f"netns: {REASON}")]
PAPER = str(ROOT / "scenarios" / "paper.toml")


def test_namespaces_are_torn_down_even_on_failure():
    with pytest.raises(ZeroDivisionError):
        with run_netns.Namespaces(2) as nets:
            assert nets.exists()
            1 / 0  # noqa: B018  # the failure inside the block
    assert not nets.exists()


def test_agents_in_namespaces_equal_in_process(tmp_path):
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.engine.reference import run_reference
    from zenform.runtime.results.rundir import load_manifest_and_result

    sets = ["time.duration=0.3"]   # 300 ticks of the transient, where agents trigger often
    r = run_netns.run(PAPER, sets, str(tmp_path / "run"), timeout=240)
    code, out, err = r["coordinator"]
    assert code == 0, err
    assert all(c == 0 for c, _, _ in r["agents"]), r["agents"]
    assert all(ip.startswith("10.") for ip in r["agent_ips"]) and r["endpoint"].startswith("tcp/10.")
    ref = run_reference(load_scenario(PAPER, sets))
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert manifest["complete"] is True and manifest["router_endpoint"] == r["endpoint"]
    for series in ("x", "v", "u", "w_hat", "w", "error"):
        # bit-identical: the same agent code on the same float64 inputs in the same order
        assert np.array_equal(getattr(dist, series), getattr(ref, series), equal_nan=True), series
    for i in range(ref.n_followers):
        assert np.array_equal(dist.trigger_ticks[i], ref.trigger_ticks[i])
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    assert traffic["state_messages_sent"] == sum(len(k) for k in ref.trigger_ticks)
    # the namespaces are gone: nothing named after this run's tag is left
    import subprocess
    assert not any(ns in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
                   for ns in r["namespaces"])
