"""Rerun recordings: replay of a run directory, read back with rerun's own reader."""

import json
import os
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from zenform.cli.main import app

runner = CliRunner()
PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from tests.conftest import short_sim_run

    return short_sim_run(tmp_path_factory, "rec", 0.3)


def read_rrd(path):
    """(recording entries, rows per entity, instances per (entity, component)), temporal data only."""
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    rows, instances = Counter(), Counter()
    for chunk in reader.stream().to_chunks():
        if chunk.is_static:
            continue
        rows[chunk.entity_path] += chunk.num_rows
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" in name:
                lengths = batch.column(name).value_lengths().fill_null(0)
                instances[(chunk.entity_path, name)] += int(lengths.to_numpy(zero_copy_only=False).sum())
    return reader.recordings(), rows, instances


def test_replay_writes_a_recording_that_loads_back(run_dir, tmp_path):
    rrd = tmp_path / "run.rrd"
    r = invoke("replay", run_dir, "--rrd", rrd)
    assert r.exit_code == 0, r.output
    metrics = json.loads((run_dir / "metrics.json").read_text())
    traffic = json.loads((run_dir / "traffic.json").read_text())
    recordings, rows, instances = read_rrd(rrd)

    assert [(e.application_id, e.recording_id) for e in recordings] == [("zenform", "paper-sec5")]
    n, k_total = 4, 301
    expected = {"/world/leader", "/world/formation", "/events/triggers"}
    for i in range(n):
        expected |= {f"/world/followers/{i}", f"/world/followers/{i}/trail", f"/world/desired/{i}",
                     f"/plots/error/{i}", f"/plots/u/{i}", f"/plots/trigger_interval/{i}", f"/world/broadcasts/{i}"}
    assert expected <= set(rows), expected - set(rows)
    # every broadcast is one event, never downsampled
    assert rows["/events/triggers"] == metrics["triggers_total"]
    assert [rows[f"/plots/trigger_interval/{i}"] for i in range(n)] == metrics["triggers_per_agent"]
    # one arrow per delivery: sender to each listener
    arrows = sum(v for (path, comp), v in instances.items()
                 if path.startswith("/world/broadcasts/") and comp == "Arrows3D:vectors")
    assert arrows == traffic["state_messages_offered"]
    # the time series keep every sample; the geometry every 10th (plus the last)
    assert rows["/plots/error/0"] == k_total and rows["/world/followers/0"] == 31


def test_replay_of_the_run_dir_gives_the_metrics_counts(run_dir, tmp_path):
    from zenform.runtime.recording import replay_run

    metrics = json.loads((run_dir / "metrics.json").read_text())
    first = replay_run(run_dir, rrd=tmp_path / "a.rrd")
    second = replay_run(run_dir, rrd=tmp_path / "b.rrd", stride=1)
    assert first["triggers"] == second["triggers"] == metrics["triggers_total"]
    _, rows, _ = read_rrd(tmp_path / "b.rrd")
    assert rows["/events/triggers"] == metrics["triggers_total"]
    assert rows["/world/followers/0"] == 301          # stride 1: every sample


def test_a_swarm_of_16_is_batched_into_one_entity(tmp_path):
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.recording import log_run, open_stream
    from zenform.runtime.results.rundir import load_manifest_and_result
    from zenform.runtime.studies.jobs import simulate_to_dir

    n = 16
    ring = [[1 if j == (i - 1) % n else 0 for j in range(n)] for i in range(n)]
    ang = np.arange(n) * 2 * np.pi / n
    pos = [[round(float(0.6 * np.cos(a)), 3), round(float(0.6 * np.sin(a)), 3), 0.0] for a in ang]
    sets = [f"graph.adjacency={ring}", f"graph.leader={[1] + [0] * (n - 1)}",
            f"formation.phases_deg={[360 * i / n for i in range(n)]}", f"followers.positions={pos}",
            f"followers.velocities={[[0, 0, 0]] * n}", "time.duration=0.05"]
    sc = load_scenario(PAPER, sets)
    path, metrics = simulate_to_dir(scenario=sc, out=tmp_path / "swarm", figures=False)
    _, result = load_manifest_and_result(path)
    stream = open_stream("swarm-test", rrd=tmp_path / "swarm.rrd")
    counts = log_run(stream, sc, result)
    stream.flush()
    stream.disconnect()
    assert counts["swarm"] and counts["triggers"] == metrics["triggers_total"]
    _, rows, instances = read_rrd(tmp_path / "swarm.rrd")
    assert {"/world/swarm", "/world/swarm/trail", "/world/swarm_desired", "/world/broadcasts",
            "/plots/error_norm", "/plots/u_norm", "/events/triggers"} <= set(rows)
    assert not any(p.startswith("/world/followers/") or p.startswith("/plots/error/") for p in rows)
    assert rows["/events/triggers"] == metrics["triggers_total"]
    assert instances[("/world/swarm", "Points3D:positions")] == n * rows["/world/swarm"]


def test_replay_refuses_what_is_not_a_finished_run(tmp_path):
    r = invoke("replay", tmp_path)
    assert r.exit_code == 2 and "not a run directory" in r.output
    (tmp_path / "manifest.json").write_text(json.dumps({"complete": False, "error": "DivergenceError: boom"}))
    r = invoke("replay", tmp_path)
    assert r.exit_code == 2 and "incomplete" in r.output and "boom" in r.output


def test_polygon_order_follows_the_formation_angle():
    from types import SimpleNamespace

    from zenform.agents.formation import OFFSETS, ROTATING_POLYGON, polygon_order

    # phases beyond 2 pi and negative ones wrap: 350 deg comes last, -90 deg (= 270) before it
    ring = SimpleNamespace(code=ROTATING_POLYGON, phases=np.deg2rad([350.0, 10.0, -90.0, 100.0]), offsets=None)
    assert polygon_order(ring).tolist() == [1, 3, 2, 0]
    square = SimpleNamespace(code=OFFSETS, phases=None,
                             offsets=np.array([[0, -1, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0]], dtype=float))
    assert polygon_order(square).tolist() == [0, 1, 3, 2]       # atan2: -90, 0, 90, 180 deg
    assert polygon_order(SimpleNamespace(formation=square)).tolist() == [0, 1, 3, 2]   # a scenario


SCENARIOS = PAPER.parent
# the example laws: (scenario, plotted series -> components per sample, the width of "x")
LAWS = {"consensus": ({"x": 1, "u": 1, "error": 1}, 1),
        "double_integrator": ({"v": 2, "u": 2, "error": 4}, 2)}


@pytest.fixture(scope="module", params=sorted(LAWS))
def law_run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("law") / request.param
    r = invoke("sim", SCENARIOS / f"{request.param}.toml", "--set", "time.duration=0.3", "--no-figures", "--out", out)
    assert r.exit_code == 0, r.output
    return request.param, out


def positions_of_entity(path, entity):
    """(rows, 3) Points3D positions of ``entity``, temporal rows in time order."""
    import rerun as rr

    rows = []
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        if chunk.entity_path == entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            t = batch.column("sim_time").to_numpy(zero_copy_only=False)
            pos = batch.column("Points3D:positions").to_pylist()
            rows += [(ti, p) for ti, p in zip(t, pos)]
    return np.array([p for _, p in sorted(rows, key=lambda r: r[0])], dtype=float).reshape(len(rows), -1, 3)


def test_replay_of_a_plugin_law_draws_what_its_history_has(law_run, tmp_path):
    name, run = law_run
    series, width = LAWS[name]
    rrd = tmp_path / "law.rrd"
    r = invoke("replay", run, "--rrd", rrd)
    assert r.exit_code == 0, r.output
    metrics = json.loads((run / "metrics.json").read_text())
    traffic = json.loads((run / "traffic.json").read_text())
    with np.load(run / "timeseries.npz") as z:
        arrays = dict(z)
    recordings, rows, instances = read_rrd(rrd)
    assert [(e.application_id, e.recording_id) for e in recordings] == [("zenform", name)]
    n, k_total = arrays["x"].shape[1], len(arrays["t"])
    expected = {"/events/triggers"}
    for i in range(n):
        expected |= {f"/world/followers/{i}", f"/world/followers/{i}/trail"}
        expected |= {f"/plots/{s}/{i}" for s in series}
    assert expected <= set(rows), expected - set(rows)
    # no leader, no formation in these scenarios: nothing is made up for them
    assert not any(p.startswith(("/world/leader", "/world/desired", "/world/formation")) for p in rows)
    if width > 1:                      # a 2-D x is drawn as points, not plotted
        assert not any(p.startswith("/plots/x/") for p in rows)
    # every sample of every series, each component a value
    for s, comps in series.items():
        assert rows[f"/plots/{s}/0"] == k_total
        assert instances[(f"/plots/{s}/0", "Scalars:scalars")] == comps * k_total
    # the points are the law's x, padded to 3-D with zeros, every 10th sample (+ the last)
    idx = np.append(np.arange(0, k_total, 10), k_total - 1) if (k_total - 1) % 10 else np.arange(0, k_total, 10)
    pts = positions_of_entity(rrd, "/world/followers/1")[:, 0]
    assert pts.shape == (len(idx), 3)
    # float32 on the wire: the positions agree to float32 rounding of values of order 1
    np.testing.assert_allclose(pts[:, :width], arrays["x"][idx, 1], rtol=0, atol=1e-6)
    assert not pts[:, width:].any()
    # every broadcast is one event and one arrow per listener
    assert rows["/events/triggers"] == metrics["triggers_total"] > 0
    assert sum(rows[f"/plots/trigger_interval/{i}"] for i in range(n)) == metrics["triggers_total"]
    arrows = sum(v for (path, comp), v in instances.items()
                 if path.startswith("/world/broadcasts/") and comp == "Arrows3D:vectors")
    assert arrows == traffic["state_messages_offered"]


def drive_recorded(scenario, parts):
    """Every follower of ``scenario`` stepped in this process under the delivery rule (a
    broadcast at the end of tick k is held from tick k+1), each with an ``AgentRecorder``
    writing ``parts[i]`` and called as the agent node calls it. Returns the recorders."""
    from zenform.agents.contract import agent_class_for
    from zenform.agents.graphs import listeners
    from zenform.runtime.recording import AgentRecorder, open_stream

    n = scenario.n_followers
    agents = [agent_class_for(scenario)(scenario, i) for i in range(n)]
    recorders = [AgentRecorder(open_stream("live-law", rrd=parts[i]), scenario, i, flush_ticks=7) for i in range(n)]
    last = [a.initial_broadcast() for a in agents]
    for k in range(scenario.n_ticks):
        held = [np.stack([last[j] for j in scenario.neighbours(i)]) for i in range(n)]
        for i, a in enumerate(agents):
            recorders[i].maybe_flush(a, k)
        fired = [bool(a.step(k, held[i])) for i, a in enumerate(agents)]
        for j in np.flatnonzero(fired):
            last[j] = agents[j].broadcast()
            recorders[j].broadcast(k)
            for listener in listeners(scenario.adjacency, j):
                recorders[listener].received(j, k, last[j][:3], False)
    for rec, a in zip(recorders, agents):
        rec.finish(a, scenario.n_ticks)
    return recorders


def test_live_recorder_of_a_plugin_law(law_run, tmp_path):
    from zenform.agents.scenario import scenario_from_dict
    from zenform.runtime.recording import log_shared, merge_rrd, open_stream
    from zenform.runtime.results.rundir import load_manifest_and_result

    name, run = law_run
    series, width = LAWS[name]
    manifest, result = load_manifest_and_result(run)
    scenario = scenario_from_dict(manifest["scenario"])
    metrics = json.loads((run / "metrics.json").read_text())
    traffic = json.loads((run / "traffic.json").read_text())
    n, k_total = scenario.n_followers, scenario.n_ticks + 1
    parts = [tmp_path / f"agent-{i}.rrd" for i in range(n)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")             # strict in tests: a logging failure fails
        recorders = drive_recorded(scenario, parts)
        launcher = open_stream("live-law", rrd=tmp_path / "launcher.rrd")
        log_shared(launcher, scenario)
        log_shared(launcher, scenario, result)
        launcher.disconnect()
    assert all(r.ok for r in recorders)
    merge_rrd([*parts, tmp_path / "launcher.rrd"], tmp_path / "run.rrd")
    recordings, rows, instances = read_rrd(tmp_path / "run.rrd")
    assert [(e.application_id, e.recording_id) for e in recordings] == [("zenform", "live-law")]
    for i in range(n):
        assert rows[f"/world/followers/{i}"] == 4                    # samples 0, 10, 20, 30
        for s, comps in series.items():
            assert instances[(f"/plots/{s}/{i}", "Scalars:scalars")] == comps * k_total
    assert not any(p.startswith(("/world/leader", "/world/desired", "/world/formation")) for p in rows)
    # the in-process drive is the reference engine's schedule: the same broadcasts as the run
    assert rows["/events/triggers"] == sum(r.triggers_logged for r in recorders) == metrics["triggers_total"]
    # the launcher draws a plug-in's arrows from the result: one per delivery
    arrows = sum(v for (path, comp), v in instances.items()
                 if path.startswith("/world/broadcasts/") and comp == "Arrows3D:vectors")
    assert arrows == traffic["state_messages_offered"]


ANALYTICS_PROBE = r"""
import json, os, sys
import zenform.runtime.recording.stream
from zenform.runtime.recording.analytics import _analytics_paths
config_path = _analytics_paths()[0]   # importing the module ran analytics_off before rerun
assert "rerun" in sys.modules
print(json.dumps({"config": json.loads(config_path.read_text()), "path": str(config_path),
                  "force": os.environ.get("FORCE_RERUN_ANALYTICS"), "ci": os.environ.get("CI")}))
"""

BEFORE_IMPORT = r"""
import importlib.abc, json, os, sys
seen = {}
class Probe(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name in ("rerun", "rerun_bindings") and name not in seen:
            p = os.path.join(os.environ["XDG_CONFIG_HOME"], "rerun", "analytics.json")
            seen[name] = os.path.exists(p) and json.load(open(p))["analytics_enabled"] is False
        return None
sys.meta_path.insert(0, Probe())
import zenform.runtime.recording.stream
print(json.dumps(seen))
"""


def test_analytics_are_off_before_rerun_is_imported(tmp_path):
    env = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path / "cfg"),
               XDG_DATA_HOME=str(tmp_path / "data"), FORCE_RERUN_ANALYTICS="1")
    env.pop("CI", None)
    out = subprocess.run([sys.executable, "-c", BEFORE_IMPORT], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"rerun": True, "rerun_bindings": True}

    out = subprocess.run([sys.executable, "-c", ANALYTICS_PROBE], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    assert probe["config"]["analytics_enabled"] is False
    assert probe["path"] == str(tmp_path / "cfg" / "rerun" / "analytics.json")
    assert probe["force"] is None            # a forced opt-in is not passed on to children
    assert probe["ci"] is None               # the config file did it; no CI fallback needed

    # rerun's own command line reads the same file: disabled, and no first-run announcement
    env.pop("FORCE_RERUN_ANALYTICS")
    cli = subprocess.run([sys.executable, "-m", "rerun_cli", "analytics", "config"], env=env,
                         capture_output=True, text=True, timeout=60)
    assert cli.returncode == 0, cli.stderr
    assert json.loads(cli.stdout[cli.stdout.index("{"): cli.stdout.rindex("}") + 1])["analytics_enabled"] is False
    assert "Welcome to Rerun" not in cli.stdout + cli.stderr


def test_analytics_off_falls_back_to_ci_where_the_config_cannot_be_written(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    env = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(blocker))
    env.pop("CI", None)
    code = "import os, zenform.runtime.recording as r; print(r.analytics_off(), os.environ.get('CI'))"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["None", "1"]
