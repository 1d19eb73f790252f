"""docs/write-your-own-law.md works as written: its law (under 50 lines) and its scenario,
saved as the page says, run with ``zenform sim`` and converge, and ``zenform run`` gives the
same arrays bit for bit."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[3] / "docs" / "write-your-own-law.md"


def blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", DOC.read_text(), flags=re.S)


@pytest.fixture
def project(tmp_path):
    law = blocks("python")[0]
    assert len(law.strip().splitlines()) < 50                  # the page's promise
    (tmp_path / "mylaws").mkdir()
    (tmp_path / "mylaws" / "__init__.py").write_text("")
    (tmp_path / "mylaws" / "consensus.py").write_text(law)
    (tmp_path / "my-consensus.toml").write_text(blocks("toml")[0])
    return tmp_path


def zenform(*args, cwd):
    env = dict(os.environ, PYTHONPATH=".")
    return subprocess.run([sys.executable, "-m", "zenform", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


def test_the_pages_law_converges_under_zenform_sim(project):
    res = zenform("sim", "my-consensus.toml", "--out", "runs/mine-sim", "--no-figures", cwd=project)
    assert res.returncode == 0, res.stderr
    metrics = json.loads((project / "runs" / "mine-sim" / "metrics.json").read_text())
    # c0 = 0: the threshold decays as 0.1 exp(-0.5 t), about 5e-6 at 20 s; the error follows
    assert metrics["convergence_time"] is not None and metrics["final_max_abs_error"] < 1e-4


@pytest.mark.zenoh
def test_the_pages_law_runs_distributed_bit_for_bit(project):
    short = ["--set", "time.duration=1.0", "--no-figures"]
    assert zenform("sim", "my-consensus.toml", "--out", "a", *short, cwd=project).returncode == 0
    res = zenform("run", "my-consensus.toml", "--out", "b", *short, cwd=project)
    assert res.returncode == 0, res.stderr
    with np.load(project / "a" / "timeseries.npz") as a, np.load(project / "b" / "timeseries.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for name in a.files:
            assert np.array_equal(a[name], b[name], equal_nan=True), name
