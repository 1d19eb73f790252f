"""The Python API (``zenform.simulate``, ``zenform.load_run``) writes and reads the same run
directories as the CLI: the same arrays, metrics and traffic, for the paper's law and a
plug-in, in-process and distributed; ``import zenform`` stays cheap."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import zenform
from zenform.api import override_strings, toml_value
from zenform.cli.main import app

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "scenarios" / "paper.toml"
CONSENSUS = ROOT / "scenarios" / "consensus.toml"


def cli(*args):
    res = CliRunner().invoke(app, [str(a) for a in args])
    assert res.exit_code == 0, res.output
    return res


def same_run(api_run, path: Path):
    """The API's Run equals the run directory the CLI wrote at ``path``."""
    with np.load(path / "timeseries.npz") as data:
        assert sorted(api_run.timeseries) == sorted(data.files)
        for name in data.files:
            assert np.array_equal(api_run.timeseries[name], data[name], equal_nan=True), name
    assert api_run.metrics == json.loads((path / "metrics.json").read_text())
    assert api_run.traffic == json.loads((path / "traffic.json").read_text())


def test_simulate_equals_zenform_sim_for_the_paper(tmp_path):
    run = zenform.simulate(PAPER, out=tmp_path / "api", figures=False,
                           overrides={"time.duration": 0.2, "controller.law": "finite_time"})
    cli("sim", PAPER, "--set", "time.duration=0.2", "--set", "controller.law=finite_time",
        "--out", tmp_path / "cli", "--no-figures")
    same_run(run, tmp_path / "cli")
    assert run.path == tmp_path / "api" and run.complete and run.manifest["engine"] == "sim"
    assert run.manifest["scenario"]["controller"]["law"] == "finite_time"
    assert run.timeseries["error"].shape == (201, 4, 3) and run.result.x is run.result.series["x"]


def test_simulate_equals_zenform_sim_for_a_plugin_under_faults(tmp_path):
    sets = ["time.duration=2.0", "faults.loss=0.3", "agent.params.c1=0.05"]
    run = zenform.simulate(str(CONSENSUS), out=tmp_path / "api", overrides=sets, figures=False)
    cli("sim", CONSENSUS, *[a for s in sets for a in ("--set", s)], "--out", tmp_path / "cli", "--no-figures")
    same_run(run, tmp_path / "cli")
    assert run.traffic["state_messages_dropped"] > 0 and (run.path / "faults.npz").exists()


def test_load_run_reads_any_run_directory_back(tmp_path):
    cli("sim", CONSENSUS, "--set", "time.duration=1.0", "--out", tmp_path / "cli", "--no-figures")
    run = zenform.load_run(tmp_path / "cli")
    same_run(run, tmp_path / "cli")
    assert list(run.result.series) == ["x", "u", "error"] and run.result.n_followers == 6
    assert run.metrics["late_window"] == [0.5, 1.0]


def test_a_scenario_object_and_its_overrides(tmp_path):
    from zenform.agents.scenario import load_scenario

    sc = load_scenario(CONSENSUS, ["time.duration=0.5"])
    a = zenform.simulate(sc, out=tmp_path / "a", figures=False, overrides={"agent.params.sigma": 0.05})
    b = zenform.simulate(CONSENSUS, out=tmp_path / "b", figures=False,
                         overrides=["time.duration=0.5", "agent.params.sigma=0.05"])
    same_run(a, b.path)
    assert a.manifest["scenario"]["agent"]["params"]["sigma"] == 0.05


def test_overrides_become_toml_values():
    assert override_strings({"a.b": True, "c": 2, "d": 0.5, "e": "finite_time", "f": [[0, 1], [1, 0]],
                             "g": {"agent": 1, "time": 0.1}}) == [
        "a.b=true", "c=2", "d=0.5", 'e="finite_time"', "f=[[0, 1], [1, 0]]", 'g={"agent" = 1, "time" = 0.1}']
    assert toml_value(np.float64(1e-3)) == "0.001" and toml_value(float("inf")) == "inf"
    assert override_strings(["x=1"]) == ["x=1"] and override_strings(None) == []


def test_bad_engine_and_options_are_refused(tmp_path):
    with pytest.raises(ValueError, match="engine"):
        zenform.simulate(PAPER, engine="gpu", out=tmp_path / "x")
    with pytest.raises(TypeError, match="mode"):
        zenform.simulate(PAPER, out=tmp_path / "y", overrides={"time.duration": 0.01}, mode="peer")


def test_import_zenform_is_cheap():
    code = ("import sys, zenform; "
            "print(sorted(m for m in ('numpy', 'zenform.api', 'zenform.runtime') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
    assert callable(zenform.simulate) and "load_run" in dir(zenform)


@pytest.mark.zenoh
def test_distributed_api_equals_zenform_sim(tmp_path):
    sets = ["time.duration=0.5"]
    run = zenform.simulate(CONSENSUS, engine="distributed", out=tmp_path / "api", overrides=sets, figures=False)
    cli("sim", CONSENSUS, "--set", sets[0], "--out", tmp_path / "cli", "--no-figures")
    with np.load(tmp_path / "cli" / "timeseries.npz") as data:
        for name in data.files:
            assert np.array_equal(run.timeseries[name], data[name], equal_nan=True), name
    assert run.manifest["engine"] == "distributed" and run.traffic["state_messages_sent"] > 0
