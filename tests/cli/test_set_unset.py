"""``--set KEY=`` removes a key; the printed summary says only what the run had; the live
rate is a moving one; the pacing's ``worst`` list and the report's matrices read apart."""

import pytest
from typer.testing import CliRunner

from zenform.agents.errors import ScenarioError
from zenform.agents.scenario import load_scenario
from zenform.agents.scenario.load import REMOVE, apply_overrides, parse_override
from zenform.cli.common import MovingRate
from zenform.cli.main import app
from zenform.runtime.results.show import traffic_tables, worst_text
from zenform.runtime.studies.report import _settings_table, is_matrix

from ..conftest import ROOT

RING8 = ROOT / "scenarios" / "ring8.toml"
runner = CliRunner()


def test_an_empty_value_removes_the_key_and_an_empty_string_is_a_string():
    assert parse_override("graph.k=") == (["graph", "k"], REMOVE)
    assert parse_override("graph.k= ") == (["graph", "k"], REMOVE)
    assert parse_override('name=""') == (["name"], "")
    data = {"graph": {"type": "ring", "k": 1}, "name": "x"}
    out = apply_overrides(data, ["graph.k="])
    assert out == {"graph": {"type": "ring"}, "name": "x"} and data["graph"]["k"] == 1   # a copy


def test_overrides_apply_in_order():
    data = {"graph": {"k": 1}}
    assert apply_overrides(data, ["graph.k=", "graph.k=3"]) == {"graph": {"k": 3}}
    assert apply_overrides(data, ["graph.k=3", "graph.k="]) == {"graph": {}}


def test_removing_a_key_that_is_not_there_is_refused():
    with pytest.raises(ScenarioError, match="graph.kk.*nothing to remove"):
        apply_overrides({"graph": {"k": 1}}, ["graph.kk="])


def test_ring8_on_a_random_geometric_graph_once_k_is_removed():
    with pytest.raises(ScenarioError, match="graph.k"):
        load_scenario(RING8, ["graph.type=random_geometric", "graph.radius=0.8"])
    sc = load_scenario(RING8, ["graph.type=random_geometric", "graph.k=", "graph.radius=0.8"])
    assert sc.n_followers == 8


def test_the_cli_removes_a_key():
    sets = ["--set", "graph.type=random_geometric", "--set", "graph.radius=0.8"]
    r = runner.invoke(app, ["check", str(RING8), *sets])
    assert r.exit_code == 2 and "graph.k" in r.output
    r = runner.invoke(app, ["check", str(RING8), *sets, "--set", "graph.k="])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["check", str(RING8), "--set", "graph.kk="])
    assert r.exit_code == 2 and "nothing to remove" in r.output


def test_sim_prints_no_clock_plane_and_no_faults_line_without_faults(tmp_path, paper_path):
    args = ["sim", str(paper_path), "--set", "time.duration=0.05", "--no-figures"]
    r = runner.invoke(app, args + ["--out", str(tmp_path / "plain")])
    assert r.exit_code == 0, r.output
    assert "control plane:" in r.stdout and "clock plane" not in r.stdout and "faults:" not in r.stdout
    r = runner.invoke(app, args + ["--set", "controller.predictor=true", "--out", str(tmp_path / "held")])
    assert r.exit_code == 0, r.output
    assert "faults:" not in r.stdout                 # not the plain scheme, still no fault
    r = runner.invoke(app, args + ["--set", "faults.loss=0.3", "--out", str(tmp_path / "lossy")])
    assert r.exit_code == 0, r.output
    assert "faults: " in r.stdout


def test_the_live_rate_forgets_a_start_up_pause():
    rate = MovingRate(window=2.0)
    assert rate(0.0, 0) == 0.0
    assert rate(3.0, 100) == pytest.approx(100 / 3.0)     # two reports: all there is
    assert rate(3.5, 5100) == pytest.approx(5000 / 0.5)   # the pause before 3.0 s is forgotten
    assert rate(4.0, 10100) == pytest.approx(10000 / 1.0)
    assert rate(7.0, 10100) == 0.0                        # stalled: the last two reports


def test_the_worst_ticks_read_apart_from_their_thousands_separators():
    worst = [[12345, 0.0012, 2], [13000, 0.0009, 1]]
    assert worst_text(worst) == "tick 12,345: 1.2 ms late (agent 2); tick 13,000: 0.9 ms late (agent 1)"
    (table,) = traffic_tables({"pacing": {"rate": 1.0, "worst": worst}})
    assert dict(table.rows)["worst"] == worst_text(worst)


def test_the_report_shows_a_matrix_as_rows():
    adjacency = [[0, 1], [1, 0]]
    assert is_matrix(adjacency) and not is_matrix([1, 2]) and not is_matrix([[1], [2, 3]])
    html = _settings_table({"adjacency": adjacency, "leader": [1, 0]})
    assert html.count("<tr>") == 1 + 1 + 2 + 1          # header, the adjacency's row, its two rows, leader
    assert "<td>1, 0</td>" in html


def test_the_api_removes_a_key_given_none():
    from zenform.api import override_strings, scenario_of

    assert override_strings({"graph.k": None, "graph.radius": 0.8}) == ["graph.k=", "graph.radius=0.8"]
    sc = scenario_of(RING8, {"graph.type": "random_geometric", "graph.k": None, "graph.radius": 0.8})
    assert sc.n_followers == 8
