"""A law that raises ends both engines alike: exit 4, the error in the manifest, the whole
traceback in ``error.txt``, the record so far in ``partial.npz``, and on stderr the error with
the law's own frames only (its file and line), no frame of zenform's and, under ``run``, no
agent process's traceback through multiprocessing."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import zenform
import zenform_raising_law as law
from zenform.runtime.errors import TRACEBACK_HEAD, AgentFailed, LawError, LockstepTimeout
from zenform.runtime.results import failure

ROOT = Path(__file__).resolve().parents[3]
PROGRAMS = ROOT / "tests" / "programs"
#: a zenform command of a 100-tick run ends in a few seconds; this bounds a hang
TIMEOUT = 180


def _scenario(tmp_path: Path) -> Path:
    text = (ROOT / "scenarios" / "consensus.toml").read_text()
    text = re.sub(r'(?m)^class = .*$', 'class = "zenform_raising_law:RaisingConsensus"', text)
    text = re.sub(r"(?m)^duration = .*$", "duration = 1.0", text)
    path = tmp_path / "raising.toml"
    path.write_text(text)
    return path


def _zenform(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(PROGRAMS), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "zenform", *args], capture_output=True, text=True,
                          timeout=TIMEOUT, cwd=cwd, env=env)


@pytest.fixture(scope="module")
def ended(tmp_path_factory) -> dict[str, tuple[Path, subprocess.CompletedProcess]]:
    """The same raising law under ``sim`` and ``run``: each run directory and its process."""
    tmp = tmp_path_factory.mktemp("law")
    scenario = _scenario(tmp)
    out = {}
    for command in ("sim", "run"):
        run_dir = tmp / command
        out[command] = run_dir, _zenform(command, str(scenario), "--out", str(run_dir), "--no-figures", cwd=tmp)
    return out


@pytest.mark.zenoh
@pytest.mark.parametrize("command", ["sim", "run"])
def test_exit_4_with_the_law_frames_only(ended, command):
    run_dir, proc = ended[command]
    assert proc.returncode == 4, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.startswith("zenform:") or line.startswith("  ")]
    assert lines[0] == (f"zenform: agent {law.FAILING}'s law raised at tick {law.AT_TICK}: "
                        f"ValueError: follower {law.FAILING} refuses tick {law.AT_TICK}")
    frames = re.findall(r'File "([^"]+)", line (\d+), in (\w+)', proc.stderr)
    assert [(Path(f).name, fn) for f, _, fn in frames] == [("zenform_raising_law.py", "step"),
                                                           ("zenform_raising_law.py", "check")]
    assert all(int(n) > 0 for _, n, _ in frames)
    assert "Traceback" not in proc.stderr                 # neither the launcher's nor an agent's
    assert "multiprocessing" not in proc.stderr and "/runtime/" not in proc.stderr
    assert f"the whole traceback is in {run_dir / 'error.txt'}" in proc.stderr


@pytest.mark.zenoh
@pytest.mark.parametrize("command", ["sim", "run"])
def test_the_run_directory_keeps_error_traceback_and_record(ended, command):
    run_dir, _ = ended[command]
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert manifest["complete"] is False
    assert manifest["error"].startswith(f"LawError: agent {law.FAILING}'s law raised at tick {law.AT_TICK}")
    assert manifest["error_file"] == "error.txt"
    text = (run_dir / "error.txt").read_text()
    assert TRACEBACK_HEAD in text and "zenform_raising_law.py" in text and "ValueError" in text
    assert not (run_dir / "timeseries.npz").exists()
    run = zenform.load_run(run_dir)
    assert run.partial and not run.complete
    assert run.last_tick[law.FAILING] == law.AT_TICK           # it raised in that tick
    assert all(k >= law.AT_TICK for k in run.last_tick)
    x = run.result.x
    for i, k in enumerate(run.last_tick):
        assert np.isfinite(x[: k + 1, i]).all() and np.isnan(x[k + 1:, i]).all()


@pytest.mark.zenoh
def test_both_engines_agree_on_the_record_they_share(ended):
    sim, run = (zenform.load_run(ended[c][0]) for c in ("sim", "run"))
    shared = int(min(sim.last_tick.min(), run.last_tick.min())) + 1
    for name in ("x", "u", "error"):
        assert np.array_equal(sim.timeseries[name][:shared], run.timeseries[name][:shared]), name
    # a broadcast at the end of tick k shows in row k + 1: the triggers of the shared rows
    below = [[t[t < shared - 1].tolist() for t in r.result.trigger_ticks] for r in (sim, run)]
    assert below[0] == below[1] and any(below[0])


@pytest.mark.zenoh
def test_show_diff_and_report_say_partial(ended, tmp_path):
    run_dir, _ = ended["run"]
    for command in (["show", str(run_dir)], ["diff", str(ended["sim"][0]), str(run_dir)]):
        proc = _zenform(*command, cwd=tmp_path)
        assert proc.returncode in (0, 1), proc.stderr          # diff: 1, the records differ in length
        assert "partial.npz: 6 followers, up to tick" in proc.stdout, proc.stdout
    proc = _zenform("report", str(run_dir), "--out", str(tmp_path / "r.html"), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "partial.npz: 6 followers, up to tick" in (tmp_path / "r.html").read_text()


# ----------------------------------------------------------------------------- the parts

def _raised(fn):
    try:
        fn()
    except Exception as exc:  # noqa: BLE001 - the exception is what the test looks at
        return exc
    raise AssertionError("did not raise")


def test_fault_reason_splits_back_into_line_frames_and_traceback():
    exc = _raised(lambda: law.check(law.FAILING, law.AT_TICK))
    failed = AgentFailed(3, 50, failure.fault_reason(exc))
    assert failed.reason == f"ValueError: follower 3 refuses tick {law.AT_TICK}"
    assert str(failed) == f"agent 3 failed at tick 50: {failed.reason}"
    assert 'zenform_raising_law.py", line' in failed.frames and ", in check" in failed.frames
    assert failed.traceback.startswith(TRACEBACK_HEAD)
    as_law = failure.as_law_error(failed)
    assert isinstance(as_law, LawError) and as_law.frames == failed.frames and as_law.tick == 50


def test_a_runtime_error_stays_one_line_and_is_not_the_law():
    timeout = LockstepTimeout(sender="agent 1", receiver="agent 2", tick=7, waited=1.0)
    failed = AgentFailed(2, 7, failure.fault_reason(timeout))
    assert failed.frames == "" and failed.traceback == "" and "\n" not in str(failed)
    assert failure.as_law_error(failed) is None


def test_frames_of_zenform_runtime_are_not_the_law():
    from zenform.runtime.results.rundir import partial_summary

    exc = _raised(lambda: partial_summary({"partial": {"last_tick": {"0": "x"}}}))   # raised in runtime/
    assert failure.law_frames(exc.__traceback__) == []
    assert failure.law_error(exc, 0, 0) is None


def test_a_long_traceback_is_cut_to_its_end():
    def deep(n):
        if n == 0:
            raise ValueError("bottom")
        deep(n - 1)

    exc = _raised(lambda: deep(400))
    text = failure.whole_traceback(exc)
    assert len(text) < failure.MAX_TRACEBACK + 200 and text.startswith(TRACEBACK_HEAD)
    assert text.rstrip().endswith("ValueError: bottom")


def test_a_divergence_keeps_its_own_one_line():
    from zenform.agents.errors import DivergenceError

    exc = _raised(lambda: (_ for _ in ()).throw(DivergenceError(1, 5, 0.005, "exploding state")))
    failed = AgentFailed(1, 5, failure.fault_reason(exc))
    assert failed.reason.startswith("DivergenceError: ") and failed.frames == "" and failed.traceback == ""


@pytest.mark.zenoh
@pytest.mark.parametrize("command", ["sim", "run"])
def test_a_constructor_that_raises_exits_4_with_the_law_frames(tmp_path, command):
    scenario = _scenario(tmp_path)
    scenario.write_text(scenario.read_text().replace("RaisingConsensus", "RaisingAtStart"))
    proc = _zenform(command, str(scenario), "--out", str(tmp_path / "run"), "--no-figures", cwd=tmp_path)
    assert proc.returncode == 4, proc.stderr
    assert "Traceback" not in proc.stderr and "/runtime/" not in proc.stderr
    assert re.search(r'zenform_raising_law.py", line \d+, in __init__', proc.stderr), proc.stderr
    assert f"ValueError: follower {law.FAILING} refuses tick {law.AT_TICK}" in proc.stderr
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is False and manifest["error"]
    if command == "sim":
        assert manifest["error"].startswith(f"LawError: agent {law.FAILING}'s law raised before tick 0")



#: the paper's four followers 85 m off their places: its stiff law diverges in tick 0
DIVERGING = ["--set", "followers.positions=[[60,60,0],[-60,60,0],[-60,-60,0],[60,-60,0]]",
             "--set", "time.duration=0.05"]


@pytest.mark.zenoh
@pytest.mark.parametrize("per_process", ["1", "2"])
def test_a_divergence_in_tick_0_names_the_agent_and_tick(tmp_path, per_process):
    """Not a start-up failure ("lost", a traceback): the throwaway warm-up step leaves it to
    the real tick 0, where the run reports it as the agent's, like ``sim``."""
    proc = _zenform("run", str(ROOT / "scenarios" / "paper.toml"), *DIVERGING, "--out", str(tmp_path / "run"),
                    "--no-figures", "--agents-per-process", per_process, cwd=tmp_path)
    assert proc.returncode == 4, proc.stderr
    assert "Traceback" not in proc.stderr and "lost" not in proc.stderr, proc.stderr
    assert re.search(r"agent \d+ failed at tick 0: DivergenceError: integration diverged for follower \d+ at tick 0",
                     proc.stderr), proc.stderr
