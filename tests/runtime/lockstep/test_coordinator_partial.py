"""The multi-host coordinator (``standalone.coordinate``: ``zenform coordinator``) keeps the
surviving agents' records when a run is aborted, as ``zenform run`` does
(``outcome.write_partial``): a router, a coordinator and four agents each a process of its
own, agent 2 SIGKILLed mid-run, under either clock. (``zenform run --connect`` without ``--hosts`` is
``run_distributed``, whose partial record test_reliability_distributed.py checks.)"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal

import numpy as np
import pytest

from tests.runtime.launch.test_runtime_distributed import in_process
from zenform.runtime.errors import AgentLost
from zenform.runtime.launch.agent_process import agent_main
from zenform.runtime.launch.options import Credentials, Output, Topology
from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec
from zenform.runtime.launch.standalone import coordinate, run_router
from zenform.runtime.lockstep.options import ClockOptions, Progress, Timeouts
from zenform.runtime.transport import zenoh_transport as transport
from zenform.runtime.wire import codec
from zenform_dummy_agent import DummyAgent, ring

pytestmark = pytest.mark.zenoh
CTX = mp.get_context("spawn")


@pytest.mark.parametrize("sync", ["coordinator", "neighbours"])
def test_multihost_coordinator_writes_the_partial_record(tmp_path, sync):
    scenario = ring(4, 20_000)
    secret = codec.new_secret()
    endpoint = transport.loopback_endpoint()
    router = CTX.Process(target=run_router, args=([endpoint],), daemon=True)
    router.start()
    agents = []
    killed = []
    try:
        for i in range(4):
            spec = ProcessSpec(scenario, [NodeSpec(i, Credentials("mh-partial", secret), DummyAgent, ClockOptions(sync),
                                                   connect=[endpoint])], die_with_parent=True)
            p = CTX.Process(target=agent_main, args=(spec,))
            p.start()
            agents.append(p)

        def progress(d):
            if not killed and d["tick"] > 200:
                os.kill(agents[2].pid, signal.SIGKILL)
                killed.append(d["tick"])

        with pytest.raises(AgentLost, match=r"agent 2 lost at tick \d+"):
            coordinate(scenario, credentials=Credentials("mh-partial", secret), topology=Topology(connect=[endpoint]),
                       clock=ClockOptions(sync, Timeouts(startup=120, wait=10)), progress=Progress(progress),
                       output=Output(tmp_path / "run", figures=False), agent_factory=DummyAgent)
    finally:
        for p in (*agents, router):
            p.join(timeout=10)
            if p.is_alive():
                p.kill()
                p.join()
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is False and "agent 2" in manifest["error"]
    part = manifest["partial"]
    assert part["agents"] == [0, 1, 3] and part["file"] == "partial.npz"
    k = part["coordinator_tick"]
    assert k >= killed[0]
    agents_ref, _ = in_process(ring(4, k))     # the run as far as it went
    with np.load(tmp_path / "run" / "partial.npz") as z:
        for i in (0, 1, 3):
            assert part["last_tick"][str(i)] >= k - 1
            assert np.array_equal(z[f"x.{i}"][: k + 1], agents_ref[i].history()["x"][: k + 1]), i
