"""Every error path of the CLI ends in one readable line and an exit status, never a
traceback: 2 for bad input (an output path that cannot be written, a malformed --vary),
4 for a runtime failure (a router whose port is taken). Plus --version and help at 80
columns.

The tests run as root, for whom a chmod-ed folder is still writable, so an unwritable
output is a path under a file (``afile/out``: not a directory for anyone) or under /proc.
"""

import errno
import re
import socket
import subprocess
import sys

import pytest
import typer
from typer.testing import CliRunner

from zenform.cli.common import EXIT_INPUT, EXIT_RUNTIME, errors_to_exit, zenoh_message
from zenform.cli.main import app
from zenform.cli.sim import condition_text

runner = CliRunner()


def invoke(*args, env=None):
    return runner.invoke(app, [str(a) for a in args], env=env)


def one_clean_line(r, code: int) -> str:
    """The result exited with ``code``, wrote exactly one line to stderr and no traceback;
    returns that line."""
    assert r.exit_code == code, (r.exit_code, r.output)
    assert "Traceback" not in r.output
    assert r.exception is None or isinstance(r.exception, SystemExit), r.exception
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("zenform: ")
    return lines[0]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    from tests.conftest import short_sim_run

    return short_sim_run(tmp_path_factory, "cli-errors", 0.05)


@pytest.fixture
def afile(tmp_path):
    path = tmp_path / "afile"
    path.write_text("not a folder\n")
    return path


# ----------------------------------------------------------------------------- unwritable outputs

@pytest.mark.parametrize("where", ["under-a-file", "proc"])
def test_sweep_into_an_unwritable_folder(tmp_path, afile, paper_path, where):
    out = afile / "sw" if where == "under-a-file" else "/proc/zenform-x/sw"
    r = invoke("sweep", paper_path, "--set", "time.duration=0.05", "--vary", "trigger.eps_x=0.01", "--out", out)
    line = one_clean_line(r, EXIT_INPUT)
    assert "--out" in line and str(out) in line


@pytest.mark.parametrize("where", ["under-a-file", "proc"])
def test_report_into_an_unwritable_path(run_dir, afile, where):
    out = afile / "r.html" if where == "under-a-file" else "/proc/zenform-x/r.html"
    line = one_clean_line(invoke("report", run_dir, "--out", out), EXIT_INPUT)
    assert "--out" in line and str(out) in line


def test_report_of_a_missing_folder(tmp_path):
    line = one_clean_line(invoke("report", tmp_path / "nothing"), EXIT_INPUT)
    assert "not a folder" in line


@pytest.mark.parametrize("where", ["under-a-file", "proc"])
def test_replay_to_an_unwritable_path(run_dir, afile, where):
    rrd = afile / "x.rrd" if where == "under-a-file" else "/proc/zenform-x.rrd"
    line = one_clean_line(invoke("replay", run_dir, "--rrd", rrd), EXIT_INPUT)
    assert "--rrd" in line and "RuntimeError" not in line


def test_sim_into_a_path_under_a_file(afile, paper_path):
    line = one_clean_line(invoke("sim", paper_path, "--set", "time.duration=0.05", "--out", afile / "run"),
                          EXIT_INPUT)
    assert str(afile / "run") in line


# ----------------------------------------------------------------------------- malformed input

@pytest.mark.parametrize("vary", ["faults.loss", "faults.loss=", "faults.loss=,", "=0.1"])
def test_vary_without_values(tmp_path, paper_path, vary):
    line = one_clean_line(invoke("sweep", paper_path, "--vary", vary, "--out", tmp_path / "sw"), EXIT_INPUT)
    assert "KEY=V1,V2" in line and "0 problem" not in line
    assert not (tmp_path / "sw").exists()          # refused before any work


def test_one_scenario_problem_is_one_line(paper_path):
    line = one_clean_line(invoke("sim", paper_path, "--set", "controller.q=0.5"), EXIT_INPUT)
    assert "controller.q = 0.5" in line and "problem(s)" not in line


# ----------------------------------------------------------------------------- runtime failures

def test_router_on_a_taken_port(reaped):
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        proc = reaped(subprocess.Popen([sys.executable, "-m", "zenform", "router", "--listen", f"tcp/127.0.0.1:{port}"],
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_RUNTIME, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0] == f"zenform: cannot run a router on tcp/127.0.0.1:{port}: Address already in use"
    assert "listening" not in err and ".rs:" not in err and "Traceback" not in err


class ZError(Exception):
    """Stands in for zenoh.ZError (same module name), whose messages carry Rust source paths."""


ZError.__module__ = "zenoh"


@pytest.mark.parametrize("exc, code, text", [
    (NotADirectoryError(errno.ENOTDIR, "Not a directory", "a/b"), EXIT_INPUT, "zenform: a/b: Not a directory"),
    (OSError(errno.ENOSPC, "No space left on device", "a/b"), EXIT_RUNTIME, "zenform: a/b: No space left"),
    (RuntimeError("Failed to create file: x"), EXIT_RUNTIME, "zenform: Failed to create file: x"),
    (ZError("bad endpoint at /root/.cargo/x/src/lib.rs:62."), EXIT_RUNTIME, "zenform: Zenoh: bad endpoint"),
])
def test_errors_to_exit_maps_to_one_line(capsys, exc, code, text):
    with pytest.raises(typer.Exit) as info:
        with errors_to_exit():
            raise exc
    assert info.value.exit_code == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and text in err
    assert "RuntimeError:" not in err and ".rs:" not in err


def test_errors_to_exit_leaves_a_bug_alone():
    with pytest.raises(ZeroDivisionError):
        with errors_to_exit():
            _ = 1 / 0


def test_zenoh_message_keeps_the_os_reason():
    raw = ("Can not create a new TCP listener bound to tcp/127.0.0.1:4: [127.0.0.1:4: Address already in use "
           "(os error 98) at /root/.cargo/git/zenoh/io/zenoh-link-commons/src/tcp.rs:61.] at "
           "/root/.cargo/git/zenoh/io/zenoh-links/zenoh-link-tcp/src/unicast.rs:338.")
    assert zenoh_message(Exception(raw)) == "Address already in use"


# ----------------------------------------------------------------------------- check wording

def test_check_says_what_a_condition_needs_and_the_value(paper_path):
    r = invoke("check", paper_path)
    assert r.exit_code == 0
    lines = [ln for ln in r.output.splitlines() if "(29) follower 0" in ln]
    assert len(lines) == 1
    m = re.search(r"FAILS\s+\(29\) follower 0: needs (.+) > 0; here it is (-[\d.]+)$", lines[0])
    assert m, lines[0]
    assert float(m[2]) < 0                    # it fails, and the line says so without contradiction
    assert not re.search(r"= -[\d.]+ > 0", r.output)


@pytest.mark.parametrize("detail, text", [
    ("lmin(k4) = 40 >= 3.001", "needs lmin(k4) >= 3.001; here it is 40"),
    ("1/T_f - l(d+b)/2 = -3.5 > 0", "needs 1/T_f - l(d+b)/2 > 0; here it is -3.5"),
    ("lmin(k3) = 0.1 against Omega >= 10.5 (Sec. 3.1)", "lmin(k3) = 0.1 against Omega >= 10.5 (Sec. 3.1)"),
])
def test_condition_text(detail, text):
    assert condition_text(detail) == text


# ----------------------------------------------------------------------------- version and help

def test_version():
    from zenform import __version__

    r = invoke("--version")
    assert r.exit_code == 0 and r.output.strip() == f"zenform {__version__}"


@pytest.mark.parametrize("command", [[], ["run"], ["sim"], ["sweep"], ["replay"], ["report"], ["compare"]])
def test_help_fits_80_columns_uncut(command):
    r = invoke(*command, "--help", env={"COLUMNS": "80"})
    assert r.exit_code == 0
    for line in r.output.splitlines():
        assert len(line) <= 80, line
        if not line.startswith("Usage:"):                          # "[ARGS]..." is click's syntax
            assert "…" not in line and "..." not in line, line
    if command == ["run"]:
        assert "controller.law=finite_time" in r.output          # the example, whole


def test_replay_help_names_run_directories_only():
    r = invoke("replay", "--help", env={"COLUMNS": "80"})
    assert "compare" not in r.output and "sweep folder" not in r.output
    assert "compare or sweep folder" in invoke("report", "--help", env={"COLUMNS": "80"}).output
