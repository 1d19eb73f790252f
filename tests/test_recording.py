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
PAPER = Path(__file__).resolve().parent.parent / "scenarios" / "paper.toml"


def invoke(*args):
    return runner.invoke(app, [str(a) for a in args])


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec") / "run"
    r = invoke("sim", PAPER, "--set", "time.duration=0.3", "--no-figures", "--out", out)
    assert r.exit_code == 0, r.output
    return out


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
                instances[(chunk.entity_path, name)] += int(batch.column(name).value_lengths().fill_null(0).to_numpy(zero_copy_only=False).sum())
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
    assert arrows == traffic["state_messages_delivered"]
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
    from zenform.runtime.jobs import simulate
    from zenform.runtime.recording import open_stream, log_run
    from zenform.runtime.rundir import load_run

    n = 16
    ring = [[1 if j == (i - 1) % n else 0 for j in range(n)] for i in range(n)]
    ang = np.arange(n) * 2 * np.pi / n
    pos = [[round(float(0.6 * np.cos(a)), 3), round(float(0.6 * np.sin(a)), 3), 0.0] for a in ang]
    sets = [f"graph.adjacency={ring}", f"graph.leader={[1] + [0] * (n - 1)}",
            f"formation.phases_deg={[360 * i / n for i in range(n)]}", f"followers.positions={pos}",
            f"followers.velocities={[[0, 0, 0]] * n}", "time.duration=0.05"]
    sc = load_scenario(PAPER, sets)
    path, metrics = simulate(scenario=sc, out=tmp_path / "swarm", figures=False)
    _, result = load_run(path)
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


def test_log_agent_tick_logs_and_never_raises(tmp_path):
    import rerun as rr

    from zenform.runtime.recording import log_agent_tick, new_trail, open_stream

    stream = open_stream("live-test", rrd=tmp_path / "live.rrd")
    trail = new_trail(tick=0.001)
    x = np.zeros(3)
    for k in range(1, 31):
        x = x + 0.01
        log_agent_tick(stream, 0, k, x, x + 0.1, triggered=(k % 5 == 0), dt=0.001, error=x, u=-x,
                       receivers={1: x + 1.0, 2: x - 1.0}, dropped=(2,), interval=0.005, trail=trail, n=4)
    stream.flush()
    stream.disconnect()
    _, rows, _ = read_rrd(tmp_path / "live.rrd")
    assert rows["/events/triggers"] == 6 and rows["/plots/error/0"] == 30 and rows["/world/followers/0"] == 3

    class Broken:
        def set_time(self, *a, **k):
            raise RuntimeError("viewer went away")

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log_agent_tick(Broken(), 3, 1, x, x, True, dt=0.001)
        log_agent_tick(Broken(), 3, 2, x, x, True, dt=0.001)
    assert len([w for w in caught if "rerun logging failed" in str(w.message)]) == 1   # warned once
    assert rr is not None


ANALYTICS_PROBE = r"""
import json, os, sys
from zenform.runtime.recording import _analytics_paths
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
import zenform.runtime.recording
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
