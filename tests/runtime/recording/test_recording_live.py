"""Live rerun recording of a distributed run: every agent process logs its own part into one
recording (``zenform run ... --rrd FILE``), read back with rerun's own reader."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.runtime.recording.test_recording import read_rrd

pytestmark = pytest.mark.zenoh
PAPER = Path(__file__).resolve().parents[3] / "scenarios" / "paper.toml"
N = 4


def zenform_run(*args, env=None, scenario=PAPER):
    out = subprocess.run([sys.executable, "-m", "zenform", "run", str(scenario), "--set", "time.duration=0.3",
                          "--no-figures", *map(str, args)], capture_output=True, text=True, timeout=180, env=env)
    assert out.returncode == 0, out.stdout + out.stderr
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("live")
    # a fresh home: the agents and the launcher must write rerun's analytics opt-out there
    env = dict(os.environ, HOME=str(tmp / "home"), XDG_CONFIG_HOME=str(tmp / "home" / "cfg"),
               XDG_DATA_HOME=str(tmp / "home" / "data"))
    env.pop("CI", None)
    env.pop("FORCE_RERUN_ANALYTICS", None)
    with_rrd = zenform_run("--out", tmp / "with", "--run-id", "live-rec", "--rrd", tmp / "run.rrd", env=env)
    zenform_run("--out", tmp / "without", "--run-id", "live-rec")
    return tmp, with_rrd


def test_rrd_of_a_live_run_loads_back_with_every_trigger(runs):
    tmp, out = runs
    assert "rerun recording:" in out.stdout
    metrics = json.loads((tmp / "with" / "metrics.json").read_text())
    traffic = json.loads((tmp / "with" / "traffic.json").read_text())
    recordings, rows, instances = read_rrd(tmp / "run.rrd")
    # one recording: every process used the same application and recording ids
    assert [(e.application_id, e.recording_id) for e in recordings] == [("zenform", "live-rec")]
    expected = {"/world/leader", "/world/formation", "/events/triggers"}
    for i in range(N):
        expected |= {f"/world/followers/{i}", f"/world/followers/{i}/trail", f"/world/desired/{i}",
                     f"/plots/error/{i}", f"/plots/u/{i}", f"/plots/trigger_interval/{i}"}
    assert expected <= set(rows), expected - set(rows)
    # every trigger is an event, never downsampled; geometry every 10th tick (+ the last)
    assert rows["/events/triggers"] == metrics["triggers_total"]
    assert [rows[f"/plots/trigger_interval/{i}"] for i in range(N)] == metrics["triggers_per_agent"]
    assert rows["/plots/error/0"] == 301 and rows["/world/followers/0"] == 31 and rows["/world/leader"] == 31
    # one arrow per delivery, logged by the receiver from the sender's broadcast position
    arrows = sum(v for (path, comp), v in instances.items()
                 if path.startswith("/world/broadcasts/") and comp == "Arrows3D:vectors")
    assert arrows == traffic["state_messages_offered"]
    # the parts were merged and removed; nothing was written into the run directory
    assert not [p for p in tmp.iterdir() if p.name.startswith(".zenform-rrd-")]
    config = json.loads((tmp / "home" / "cfg" / "rerun" / "analytics.json").read_text())
    assert config["analytics_enabled"] is False


def test_recording_does_not_change_the_run_directory(runs):
    tmp, _ = runs
    a, b = tmp / "with", tmp / "without"
    assert sorted(p.name for p in a.iterdir()) == sorted(p.name for p in b.iterdir())
    for name in ("timeseries.npz", "metrics.json"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    ta, tb = (json.loads((d / "traffic.json").read_text()) for d in (a, b))
    planes = [t["planes"][p] for t in (ta, tb) for p in ("control", "clock")]
    for t in (ta, tb, ta["rates_per_simulated_second"], tb["rates_per_simulated_second"], *planes):
        for key in [k for k in t if k.startswith("kernel")]:   # loopback socket bytes vary
            t.pop(key)
    assert ta == tb
    ma, mb = (json.loads((d / "manifest.json").read_text()) for d in (a, b))
    assert ma["scenario"] == mb["scenario"] and ma["complete"] is mb["complete"] is True


def test_rrd_of_a_live_plugin_law_run(tmp_path):
    """A law of its own (no leader, no formation, a 1-D state): each agent logs the series its
    history has, the launcher the arrows after the run; every trigger an event."""
    out = zenform_run("--out", tmp_path / "run", "--run-id", "live-law", "--rrd", tmp_path / "run.rrd",
                      scenario=PAPER.parent / "consensus.toml")
    assert "rerun recording:" in out.stdout and "rerun logging failed" not in out.stderr
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    recordings, rows, instances = read_rrd(tmp_path / "run.rrd")
    assert [(e.application_id, e.recording_id) for e in recordings] == [("zenform", "live-law")]
    n = len(metrics["triggers_per_agent"])
    for i in range(n):
        assert rows[f"/world/followers/{i}"] == 4                      # samples 0, 10, 20, 30
        assert {f"/plots/x/{i}", f"/plots/u/{i}", f"/plots/error/{i}"} <= set(rows)
        assert rows[f"/plots/x/{i}"] == 31
    assert not any(p.startswith(("/world/leader", "/world/desired", "/world/formation")) for p in rows)
    assert rows["/events/triggers"] == metrics["triggers_total"]
    arrows = sum(v for (path, comp), v in instances.items()
                 if path.startswith("/world/broadcasts/") and comp == "Arrows3D:vectors")
    assert arrows == traffic["state_messages_offered"]


def test_no_rerun_import_without_a_recording_option():
    code = ("import sys; from zenform.runtime.launch import launcher, agent_process; "
            "import zenform.cli.distributed; print('rerun' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[-1] == "False"
