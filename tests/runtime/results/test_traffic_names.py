"""``state_messages_offered`` is the one name of the States handed to the receivers (the fault
layer's drops included): a new traffic.json has no ``state_messages_delivered``, and an older
file's ``state_messages_delivered`` is read, shown and loaded as ``state_messages_offered``."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from tests.conftest import PAPER
from zenform.cli.main import app
from zenform.runtime.results.traffic import build_traffic, read_traffic
from zenform.runtime.results.traffic_model import periodic_baseline

OLD = {"traffic_version": 2, "state_messages_sent": 57, "state_messages_offered": 912,
       "state_messages_accepted": 622, "state_messages_delivered": 912,
       "per_agent": {"0": {"state_messages_offered": 5, "state_messages_delivered": 5}},
       "rates_per_simulated_second": {"state_messages_delivered": 3.5}}
VERSION_1 = {"state_messages_sent": 57, "state_messages_delivered": 912,
             "per_agent": {"0": {"state_messages_delivered": 5}}}


def test_new_traffic_has_only_the_offered_name():
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.results.traffic import AgentCounters

    sc = load_scenario(PAPER, ["time.duration=0.01"])
    counters = {i: AgentCounters.for_neighbours(sc.neighbours(i), pid=1, host="h").as_dict()
                for i in range(sc.n_followers)}
    t = build_traffic(sc, "r1", counters, {}, None)
    text = json.dumps(t)
    assert "state_messages_delivered" not in text and t["traffic_version"] == 3
    assert "state_messages_offered" in t and "state_messages_offered" in t["per_agent"]["0"]
    model = periodic_baseline(sc, [[] for _ in range(sc.n_followers)])
    assert "state_messages_delivered" not in model and model["traffic_version"] == 3


def test_old_names_read_as_offered():
    new = read_traffic(OLD)
    assert "state_messages_delivered" not in json.dumps(new)
    assert new["state_messages_offered"] == 912 and new["state_messages_accepted"] == 622
    assert new["per_agent"]["0"] == {"state_messages_offered": 5}
    assert new["rates_per_simulated_second"] == {"state_messages_offered": 3.5}
    v1 = read_traffic(VERSION_1)
    assert v1["state_messages_offered"] == 912 and v1["per_agent"]["0"] == {"state_messages_offered": 5}
    assert read_traffic(None) is None


def test_show_prints_an_old_run_dirs_count_as_offered(tmp_path):
    run = tmp_path / "old"
    run.mkdir()
    (run / "manifest.json").write_text(json.dumps({"complete": True, "engine": "run", "scenario": {}}))
    (run / "traffic.json").write_text(json.dumps(VERSION_1))
    r = CliRunner().invoke(app, ["show", str(run)])
    assert r.exit_code == 0, r.output
    assert "state_messages_offered" in r.output and "912" in r.output
    assert "delivered" not in r.output
