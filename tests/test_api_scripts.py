"""``zenform.simulate(..., engine="distributed")`` from every kind of caller: a plain script
without a ``__main__`` guard, ``python -c``, an interactive session reading stdin and a
Jupyter notebook on a real kernel. The agents must not re-run the caller's ``__main__``; each
run must give the arrays of the reference engine."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import zenform

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "paper.toml"
DURATION = 0.3          # s: 300 ticks, enough for triggers and a few broadcasts per follower
#: a caller waits this long at most: a distributed run of 300 ticks takes a few seconds, the
#: first one on a cold numba cache up to a minute on two loaded cores
TIMEOUT = 240


def _code(out: Path) -> str:
    """The caller's code: no ``if __name__ == "__main__"`` guard, a run directory that a
    second run (an agent re-running it) would refuse, and a line on stdout when it is done."""
    return (f"import zenform\n"
            f"run = zenform.simulate({str(SCENARIO)!r}, engine='distributed', out={str(out)!r}, figures=False,\n"
            f"                       overrides={{'time.duration': {DURATION}}})\n"
            f"print('DONE', run.complete)\n")


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("ref") / "sim"
    return zenform.simulate(SCENARIO, engine="sim", out=out, figures=False,
                            overrides={"time.duration": DURATION}).timeseries


def _same_as_reference(out: Path, reference: dict, proc: subprocess.CompletedProcess) -> None:
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "already holds a run" not in proc.stderr           # no agent re-ran the caller's code
    run = zenform.load_run(out)
    assert run.complete and run.manifest["engine"] == "distributed"
    assert sorted(run.timeseries) == sorted(reference)
    for name, arr in reference.items():
        assert np.array_equal(run.timeseries[name], arr, equal_nan=True), name


def _python(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=TIMEOUT,
                          cwd=kw.pop("cwd"), **kw)


def test_plain_script_without_main_guard(tmp_path, reference):
    script = tmp_path / "study.py"
    script.write_text(_code(tmp_path / "run"))
    proc = _python(str(script), cwd=tmp_path)
    assert "DONE True" in proc.stdout
    _same_as_reference(tmp_path / "run", reference, proc)


def test_python_dash_c(tmp_path, reference):
    proc = _python("-c", _code(tmp_path / "run"), cwd=tmp_path)
    assert "DONE True" in proc.stdout
    _same_as_reference(tmp_path / "run", reference, proc)


def test_interactive_session_on_stdin(tmp_path, reference):
    # -i: the interactive interpreter reading its statements from stdin, as at a prompt
    proc = _python("-i", "-q", input=_code(tmp_path / "run"), cwd=tmp_path)
    assert "DONE True" in proc.stdout
    _same_as_reference(tmp_path / "run", reference, proc)


def test_module_run_with_dash_m(tmp_path, reference):
    # python -m: __main__ is imported by module name (multiprocessing's other way back into it)
    (tmp_path / "study_mod.py").write_text(_code(tmp_path / "run"))
    proc = _python("-m", "study_mod", cwd=tmp_path)
    assert "DONE True" in proc.stdout
    _same_as_reference(tmp_path / "run", reference, proc)


def test_jupyter_notebook(tmp_path, reference):
    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell(_code(tmp_path / "run"))]
    client = nbclient.NotebookClient(nb, timeout=TIMEOUT, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute()
    outputs = nb.cells[0].outputs
    text = "".join(o.get("text", "") for o in outputs if o.get("output_type") == "stream")
    assert "DONE True" in text, json.dumps(outputs)[-3000:]
    proc = subprocess.CompletedProcess([], 0, stdout=text, stderr="")
    _same_as_reference(tmp_path / "run", reference, proc)
