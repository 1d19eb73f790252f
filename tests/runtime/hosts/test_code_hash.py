"""The code a run executes, hashed (``runtime/results/code_hash.py``): zenform's source and
the ``[agent] class``'s package or file. Every run directory records the hashes, ``zenform
show`` prints them, ``zenform diff`` says when two runs ran different code, and two host
daemons holding different copies of a law (one constant apart) are refused before tick 0
with exit 4 and one line naming the host, the module and both hashes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest
from typer.testing import CliRunner

from tests.runtime.hosts.test_hosts import ZF, Proc, agent_children, router  # noqa: F401 - router: a fixture
from zenform.cli.main import app
from zenform.runtime.results.code_hash import CodeHashes, code_hashes_for, law_hash, mismatch, short, zenform_hash

LAW = '''
"""Each follower moves towards its neighbours' mean at rate GAIN, broadcasting every tick."""
import numpy as np

GAIN = {gain}


class Law:
    needs_leader = False

    def __init__(self, scenario, index):
        self.h = scenario.time.tick
        self.x = np.array([float(index)])
        self.rec = np.full((scenario.n_ticks + 1, 1), np.nan)
        self.rec[0] = self.x

    def initial_broadcast(self):
        return self.x.copy()

    def broadcast(self):
        return self.x.copy()

    def step(self, k, held):
        self.x = self.x + self.h * GAIN * (held.mean(axis=0) - self.x)
        self.rec[k + 1] = self.x
        return True

    def history(self):
        return {{"x": self.rec.copy(), "error": self.rec - 1.0}}
'''
SCENARIO = '''
name = "hashed"
seed = 0
[time]
duration = 0.05
tick = 0.01
[graph]
adjacency = [[0, 1, 1], [1, 0, 1], [1, 1, 0]]
[agent]
class = "{module}:Law"
'''


def law_copy(folder, module: str, gain: str, *, package: bool = False):
    """``folder`` holding ``module`` (a file, or a package with the law in ``law.py``)."""
    folder.mkdir(parents=True, exist_ok=True)
    if package:
        (folder / module).mkdir()
        (folder / module / "__init__.py").write_text("")
        (folder / module / "law.py").write_text(textwrap.dedent(LAW.format(gain=gain)))
    else:
        (folder / f"{module}.py").write_text(textwrap.dedent(LAW.format(gain=gain)))
    return folder


def hashed_in(folder, module: str) -> tuple[str, str | None]:
    """``law_hash`` as a process with ``folder`` on its path sees it."""
    code = (f"import sys; sys.path.insert(0, {str(folder)!r}); from zenform.runtime.results.code_hash import law_hash;"
            f" print(repr(law_hash({module!r})))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    return eval(out)    # noqa: S307 - our own repr of a (str, str) tuple


def test_one_constant_changes_the_laws_hash_file_and_package(tmp_path):
    a = hashed_in(law_copy(tmp_path / "a", "zf_hash_law", "1.5"), "zf_hash_law")
    b = hashed_in(law_copy(tmp_path / "b", "zf_hash_law", "1.5000001"), "zf_hash_law")
    again = hashed_in(law_copy(tmp_path / "c", "zf_hash_law", "1.5"), "zf_hash_law")
    assert a[0].startswith("file ") and a[0].endswith("zf_hash_law.py")
    assert a[1] != b[1] and a[1] == again[1]               # the file's name and bytes, not its folder
    pa = hashed_in(law_copy(tmp_path / "pa", "zf_hash_pkg", "2.0", package=True), "zf_hash_pkg.law")
    pb = hashed_in(law_copy(tmp_path / "pb", "zf_hash_pkg", "2.01", package=True), "zf_hash_pkg.law")
    assert pa[0].startswith("package zf_hash_pkg (") and pa[1] != pb[1]
    assert law_hash("zf_no_such_law_module") == ("not found", None)


def test_a_law_of_zenform_is_zenforms_hash_and_a_mismatch_is_one_line():
    own = zenform_hash()
    assert len(own) == 64 and own == zenform_hash()
    paper = code_hashes_for("zenform.agents.agent:FollowerAgent")
    assert paper.zenform == own and paper.law == own and paper.law_source == "zenform"
    assert code_hashes_for("consensus").law_module == "zenform.agents.laws.consensus"    # an entry point
    mine = CodeHashes(own, "mylaw", "file /x/mylaw.py", "a" * 64)
    theirs = CodeHashes(own, "mylaw", "file /y/mylaw.py", "b" * 64)
    assert mismatch(mine, mine, me="here", them="host h2") is None
    why = mismatch(mine, theirs, me="the launcher", them="host h2")
    assert "\n" not in why and "host h2" in why and "module mylaw" in why
    assert short("a" * 64) in why and short("b" * 64) in why
    other = mismatch(mine, CodeHashes("c" * 64, "mylaw", "", "a" * 64), me="here", them="host h2")
    assert "zenform's code on host h2" in other and short("c" * 64) in other
    assert CodeHashes.from_dict(mine.as_dict()) == mine and CodeHashes.from_dict(None) is None


def test_an_agent_process_refuses_other_code():
    from tests.conftest import PAPER
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.launch.agent_process import code_refusal
    from zenform.runtime.launch.options import Credentials
    from zenform.runtime.launch.spawn import NodeSpec, ProcessSpec

    sc = load_scenario(PAPER, ["time.duration=0.01"])
    right = code_hashes_for("zenform.agents.agent:FollowerAgent")
    spec = lambda code: ProcessSpec(sc, [NodeSpec(0, Credentials("r1", None), code=code)])  # noqa: E731
    assert code_refusal(spec(None)) is None and code_refusal(spec(right)) is None
    why = code_refusal(spec(CodeHashes("0" * 64, right.law_module, right.law_source, right.law)))
    assert why is not None and "zenform's code on host" in why and "000000000000" in why


def test_run_dirs_record_show_and_diff_the_code(tmp_path, monkeypatch):
    law_copy(tmp_path / "v1", "zf_hash_cli_law", "1.5")
    monkeypatch.syspath_prepend(str(tmp_path / "v1"))
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO.format(module="zf_hash_cli_law"))
    runner = CliRunner()
    for out in ("a", "b"):
        r = runner.invoke(app, ["sim", str(scenario), "--out", str(tmp_path / out), "--no-figures"])
        assert r.exit_code == 0, r.output
    code = json.loads((tmp_path / "a" / "manifest.json").read_text())["code"]
    assert code["law_module"] == "zf_hash_cli_law" and code["zenform"] == zenform_hash()
    show = runner.invoke(app, ["show", str(tmp_path / "a")])
    assert f"sha256 {code['zenform'][:12]}" in show.output and f"sha256 {code['law'][:12]}" in show.output
    same = runner.invoke(app, ["diff", str(tmp_path / "a"), str(tmp_path / "b")])
    assert same.exit_code == 0 and "code:" not in same.output
    manifest = json.loads((tmp_path / "b" / "manifest.json").read_text())
    manifest["code"]["law"] = "f" * 64                     # as if B had run another copy of the law
    (tmp_path / "b" / "manifest.json").write_text(json.dumps(manifest))
    other = runner.invoke(app, ["diff", str(tmp_path / "a"), str(tmp_path / "b")])
    assert f"code: different code of the law zf_hash_cli_law: sha256 {code['law'][:12]} in A, ffffffffffff in B" \
        in other.output, other.output


@pytest.mark.zenoh
def test_two_daemons_with_different_copies_of_a_law_are_refused(tmp_path, reaped, router):  # noqa: F811
    v1 = law_copy(tmp_path / "v1", "zf_hash_host_law", "1.5")
    v2 = law_copy(tmp_path / "v2", "zf_hash_host_law", "1.5000001")      # one constant apart
    scenario = tmp_path / "s.toml"
    scenario.write_text(SCENARIO.format(module="zf_hash_host_law"))

    def env(folder):
        return {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), os.environ.get("PYTHONPATH", "")])}

    hosts = {name: Proc(reaped, [*ZF, "host", "--connect", router, "--name", name], env=env(folder))
             for name, folder in (("h1", v1), ("h2", v2))}
    for p in hosts.values():
        p.wait_for("waiting for runs", 60)
    r = subprocess.run([*ZF, "run", str(scenario), "--connect", router, "--hosts", "h1,h2", "--no-figures",
                        "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=240, env=env(v1))
    assert r.returncode == 4, r.stderr
    errors = [line for line in r.stderr.splitlines() if line.startswith("zenform: ")
              and "warning" not in line]
    assert len(errors) == 1, r.stderr
    line = errors[0]
    ours, theirs = hashed_in(v1, "zf_hash_host_law")[1], hashed_in(v2, "zf_hash_host_law")[1]
    assert "host h2" in line and "module zf_hash_host_law" in line, line
    assert short(ours) in line and short(theirs) in line, line
    hosts["h2"].wait_for("refused run", 10)
    assert agent_children(hosts["h2"].popen.pid) == []
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is False and "HostRefused" in (manifest.get("error") or "")
    assert manifest["code"]["law"] == ours


def test_an_agent_started_by_hand_refuses_other_code_before_it_connects(tmp_path):
    from tests.conftest import PAPER
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.results.code_hash import code_hashes, token, token_mismatch

    mine = code_hashes(load_scenario(PAPER))
    assert token_mismatch(token(mine), mine, me="host x", them="the coordinator") is None
    other = "0" * 12 + "." + "0" * 12
    args = ["agent", str(PAPER), "--id", "0", "--run-id", "handmade1", "--connect", "tcp/127.0.0.1:9",
            "--code-hash", other]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 4, r.output
    assert "zenform's code on host" in r.output and short(mine.zenform) in r.output and "000000000000" in r.output
