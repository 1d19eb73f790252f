"""One daemon per host: ``zenform host`` daemons on loopback (and in network namespaces) run
the followers of a ``zenform run --hosts``; the result equals ``zenform sim`` bit for bit; a
version or code mismatch is refused on both sides; a daemon killed mid-run ends the run
within seconds naming the host and its followers, and no process is left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import PAPER, assert_same_run, short_sim_run

pytestmark = pytest.mark.zenoh
ZF = [sys.executable, "-m", "zenform"]
RUN_S = 0.4          # 400 ticks of the transient: every follower triggers often


class Proc:
    """A started command whose stderr is collected line by line (a reader thread), so a
    test can wait for a line with a timeout instead of sleeping."""

    def __init__(self, reaped, args, **kw):
        self.popen = reaped(subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                             **kw))
        self.lines: list[str] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.popen.stderr:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    @property
    def text(self) -> str:
        with self._cond:
            return "\n".join(self.lines)

    def wait_for(self, needle: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        with self._cond:
            while True:
                for line in self.lines:
                    if needle in line:
                        return line
                left = deadline - time.monotonic()
                if left <= 0 or (self.popen.poll() is not None and not self._cond.wait(0.2)):
                    raise AssertionError(f"{needle!r} not seen within {timeout} s:\n" + "\n".join(self.lines))
                self._cond.wait(min(left, 0.2))


def gone(pid: int, timeout: float) -> bool:
    """Whether ``pid`` is no longer a live process within ``timeout`` (a zombie counts as gone)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return True
        except (FileNotFoundError, ProcessLookupError):
            return True
        time.sleep(0.05)
    return False


def children_of(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def agent_children(pid: int) -> list[int]:
    """A daemon's agent processes (its children but multiprocessing's resource tracker)."""
    out = []
    for c in children_of(pid):
        try:
            if "resource_tracker" not in open(f"/proc/{c}/cmdline").read():
                out.append(c)
        except FileNotFoundError:
            pass
    return out


@pytest.fixture
def router(reaped):
    from zenform.runtime.transport.zenoh_transport import loopback_endpoint

    endpoint = loopback_endpoint()
    Proc(reaped, [*ZF, "router", "--listen", endpoint]).wait_for("listening", 60)
    return endpoint


@pytest.fixture
def secret_file(tmp_path):
    from zenform.runtime.wire.secret import new_secret, write_secret_file

    path = tmp_path / "secret"
    write_secret_file(path, new_secret())
    return path


def start_hosts(reaped, endpoint, names, secret_file=None, extra=()):
    hosts = {}
    for name in names:
        args = [*ZF, "host", "--connect", endpoint, "--name", name, *extra]
        if secret_file is not None:
            args += ["--secret-file", str(secret_file)]
        hosts[name] = Proc(reaped, args)
    for p in hosts.values():
        p.wait_for("waiting for runs", 60)
    return hosts


def run_args(endpoint, out, hosts, duration=RUN_S, secret_file=None):
    args = [*ZF, "run", str(PAPER), "--set", f"time.duration={duration}", "--connect", endpoint,
            "--hosts", ",".join(hosts), "--no-figures", "--out", str(out)]
    return args + (["--secret-file", str(secret_file)] if secret_file is not None else [])


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    from zenform.runtime.results.rundir import load_manifest_and_result

    return load_manifest_and_result(short_sim_run(tmp_path_factory, "hosts-sim", RUN_S))[1]


def test_two_daemons_equal_sim(tmp_path, reaped, router, secret_file, sim_run):
    from zenform.runtime.results.rundir import load_manifest_and_result

    hosts = start_hosts(reaped, router, ["a", "b"], secret_file)
    r = subprocess.run(run_args(router, tmp_path / "run", ["a", "b"], secret_file=secret_file),
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert manifest["complete"] is True and manifest["hosts"] == ["a", "b"]
    assert manifest["placement"] == {"a": [0, 2], "b": [1, 3]}          # round robin
    agents = [p for p in manifest["processes"] if p["role"] == "agent"]
    assert [(p["index"], p["host"]) for p in agents] == [(0, "a"), (1, "b"), (2, "a"), (3, "b")]
    assert_same_run(dist, sim_run)
    # the agents were the daemons' children, and they are gone; the daemons stay up
    for p in agents:
        assert gone(p["pid"], 10), p
    for h in hosts.values():
        h.wait_for("ended here", 10)
        assert h.popen.poll() is None


def test_daemon_refuses_other_code_and_launcher_refuses_other_daemon(reaped, router):
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.hosts.identity import Identity, identity
    from zenform.runtime.hosts.launch import HostPlane, run_hosted
    from zenform.runtime.hosts.plane import Assign, HostRefused, Refused, host_key
    from zenform.runtime.launch.options import Hosts, Topology
    from zenform.runtime.transport.zenoh_transport import ZenohTransport, open_client

    hosts = start_hosts(reaped, router, ["a"])
    sc = load_scenario(PAPER, [f"time.duration={RUN_S}"])
    other = Identity(identity().version, "0" * 64)
    # the launcher's side: it probes the daemon, sees another agents/ hash and refuses
    with pytest.raises(HostRefused, match=r"host a: zenform's code on host a .* is not the one on this machine"):
        run_hosted(sc, topology=Topology(connect=router, hosts=Hosts(["a"], timeout=30)), identity=other)
    # the daemon's side: an Assign from a launcher with other code is refused, and logged
    with open_client(router) as session:
        plane = HostPlane(ZenohTransport(session), ["a"], host_key(None))
        try:
            plane.probe(30)
            plane.send("a", Assign("a", "mismatch1", os.urandom(16), "9.9.9", other.code_hash, sc.resolved,
                                   [0, 1, 2, 3], {}))
            got = plane.take(lambda h, m: isinstance(m, Refused), time.monotonic() + 30)
        finally:
            plane.close()
    assert got is not None and "zenform version 9.9.9 on the launcher is not" in got[1].reason
    hosts["a"].wait_for("refused run mismatch1: zenform version 9.9.9", 10)
    assert agent_children(hosts["a"].popen.pid) == []


def test_missing_host_is_named_within_the_bounded_wait(router):
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.hosts.launch import run_hosted
    from zenform.runtime.hosts.plane import HostsMissing
    from zenform.runtime.launch.options import Hosts, Topology

    sc = load_scenario(PAPER, [f"time.duration={RUN_S}"])
    t0 = time.monotonic()
    with pytest.raises(HostsMissing, match=r"host\(s\) nowhere not present"):
        run_hosted(sc, topology=Topology(connect=router, hosts=Hosts(["nowhere"], timeout=1.0)))
    assert time.monotonic() - t0 < 10        # 1 s wait, plus opening and closing a session


def test_daemon_killed_mid_run_ends_the_run_naming_it(tmp_path, reaped, router):
    import json

    hosts = start_hosts(reaped, router, ["a", "b"])
    run = Proc(reaped, run_args(router, tmp_path / "run", ["a", "b"], duration=30.0))
    run.wait_for("run t =", 180)                     # ticking: the first progress line
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    agents = {p["index"]: p for p in manifest["processes"] if p["role"] == "agent"}
    b_pid = hosts["b"].popen.pid
    b_agents = agent_children(b_pid)
    assert sorted(agents[i]["pid"] for i in (1, 3)) == sorted(b_agents)
    t_kill = time.monotonic()
    os.kill(b_pid, signal.SIGKILL)
    code = run.popen.wait(timeout=30)
    took = time.monotonic() - t_kill
    assert code == 4, run.text
    assert took < 8.0, took        # the router's liveliness news, plus the coordinator's abort (<= 2 s)
    err = run.wait_for("zenform: HostLost", 5)
    assert "host b lost at tick" in err and "follower(s) 1, 3" in err, err
    # every process is gone: b's agents (their parent died: PR_SET_PDEATHSIG), a's (reaped by
    # daemon a when the launcher's lease went); daemon a itself stays up
    for p in agents.values():
        assert gone(p["pid"], 10), p
    assert all(gone(c, 10) for c in b_agents)
    hosts["a"].wait_for("ended here", 10)
    assert hosts["a"].popen.poll() is None
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    assert manifest["complete"] is False and "HostLost" in manifest["error"]
    # the survivors' records, as a local run keeps them (only host a's followers can have one;
    # whether each survivor hands its record over before the coordinator's token goes is the
    # agents' abort protocol, not the host plane's)
    assert (tmp_path / "run" / "partial.npz").exists()
    assert manifest["partial"]["agents"] and set(manifest["partial"]["agents"]) <= {0, 2}, manifest["partial"]


def test_sigterm_on_a_daemon_kills_its_agents_and_exits_0(tmp_path, reaped, router):
    hosts = start_hosts(reaped, router, ["a"])
    run = Proc(reaped, run_args(router, tmp_path / "run", ["a"], duration=30.0))
    hosts["a"].wait_for("hosting follower(s) 0, 1, 2, 3", 180)
    kids = agent_children(hosts["a"].popen.pid)
    assert len(kids) == 4
    hosts["a"].popen.send_signal(signal.SIGTERM)
    assert hosts["a"].popen.wait(timeout=15) == 0, hosts["a"].text
    assert all(gone(c, 5) for c in kids)
    assert run.popen.wait(timeout=30) == 4
    assert "host a lost" in run.text or "agent" in run.text, run.text


def test_ctrl_c_on_the_launcher_ends_the_run_on_every_host(tmp_path, reaped, router):
    hosts = start_hosts(reaped, router, ["a", "b"])
    run = Proc(reaped, run_args(router, tmp_path / "run", ["a", "b"], duration=30.0))
    run.wait_for("run t =", 180)
    kids = {h: agent_children(p.popen.pid) for h, p in hosts.items()}
    assert sorted(len(k) for k in kids.values()) == [2, 2]
    run.popen.send_signal(signal.SIGINT)
    assert run.popen.wait(timeout=30) == 130, run.text
    for h, p in hosts.items():                # the lease went: each daemon reaps its agents, stays up
        p.wait_for("ended here", 15)
        assert all(gone(c, 10) for c in kids[h])
        assert p.popen.poll() is None


def test_host_messages_are_sealed_and_addressed():
    from zenform.runtime.hosts.plane import HostCodec, HostRejected, Probe, host_key, run_secret

    key = host_key(b"k" * 32)
    a = HostCodec(key, "a")
    wire = a.encode(Probe("a", b"n" * 16))
    assert a.decode(wire) == Probe("a", b"n" * 16)
    for payload, kind, codec in [(wire[:-1] + bytes([wire[-1] ^ 1]), "mac", a),      # altered
                                 (wire, "host", HostCodec(key, "b")),                  # for another host
                                 (wire, "mac", HostCodec(host_key(None), "a")),        # another key
                                 (b"\xc1" * 40, "garbage", a)]:
        with pytest.raises(HostRejected) as e:
            codec.decode(payload)
        assert e.value.kind == kind
    # the run key: fresh per nonce and per run id, never the host key itself
    assert len({run_secret(key, "r1", b"x" * 16), run_secret(key, "r1", b"y" * 16),
                run_secret(key, "r2", b"x" * 16), key}) == 4


def test_scale_mode_on_daemons_equals_sim(tmp_path, reaped, router, sim_run):
    from zenform.runtime.results.rundir import load_manifest_and_result

    start_hosts(reaped, router, ["a", "b"])
    r = subprocess.run(run_args(router, tmp_path / "run", ["a", "b"]) + ["--agents-per-process", "2"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    groups = sorted((p["host"], p["indices"]) for p in manifest["processes"] if p["role"] == "agents")
    assert groups == [("a", [0, 2]), ("b", [1, 3])]
    assert_same_run(dist, sim_run)


# ----------------------------------------------------------------------------- network namespaces

ROOT = Path(__file__).resolve().parents[3]


def _netns():
    import importlib.util

    spec = importlib.util.spec_from_file_location("run_netns", ROOT / "deploy" / "netns" / "run_netns.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_daemons_in_network_namespaces_equal_sim(tmp_path, reaped, sim_run):
    run_netns = _netns()
    reason = run_netns.available()
    if reason is not None:
        pytest.skip(f"netns: {reason}")
    from zenform.runtime.results.rundir import load_manifest_and_result
    from zenform.runtime.transport.zenoh_transport import free_port

    names = ["h0", "h1", "h2"]
    with run_netns.Namespaces(len(names)) as nets:
        endpoint = f"tcp/{nets.router_ip}:{free_port(nets.router_ip)}"
        procs = [Proc(reaped, [*ZF, "router", "--listen", endpoint])]
        procs[0].wait_for("listening", 60)
        try:
            for ns, name in zip(nets.names, names):
                procs.append(Proc(reaped, ["ip", "netns", "exec", ns, *ZF, "host", "--connect", endpoint,
                                           "--name", name]))
            for p in procs[1:]:
                p.wait_for("waiting for runs", 60)
            r = subprocess.run(run_args(endpoint, tmp_path / "run", names), capture_output=True, text=True,
                               timeout=240)
            assert r.returncode == 0, r.stderr
        finally:
            for p in procs[1:]:                       # the daemons: SIGTERM, exit 0
                p.popen.send_signal(signal.SIGTERM)
            for p in procs[1:]:
                assert p.popen.wait(timeout=15) == 0, p.text
            procs[0].popen.send_signal(signal.SIGINT)  # the router: Ctrl-C
    assert not nets.exists()
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert manifest["placement"] == {"h0": [0, 3], "h1": [1], "h2": [2]}
    assert_same_run(dist, sim_run)


def test_crash_fault_is_a_sigkill_by_the_daemon_and_equals_sim(tmp_path, reaped, router):
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.engine.reference import run_reference
    from zenform.runtime.results.rundir import load_manifest_and_result

    crash = "faults.crash=[{agent=1, time=0.1}]"
    start_hosts(reaped, router, ["a", "b"])
    r = subprocess.run(run_args(router, tmp_path / "run", ["a", "b"]) + ["--set", crash],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert_same_run(dist, run_reference(load_scenario(PAPER, [f"time.duration={RUN_S}", crash])))
    import json
    crashed = json.loads((tmp_path / "run" / "traffic.json").read_text())["crashed"]
    assert [(c["agent"], c["tick"], c["signal"]) for c in crashed] == [(1, 100, "SIGKILL")]


def test_forged_assign_is_ignored(reaped, router, secret_file):
    """A process without the daemons' secret cannot make them start anything: its Assign
    does not verify, gets no answer, and nothing is spawned."""
    from zenform.agents.scenario import load_scenario
    from zenform.runtime.hosts.identity import identity
    from zenform.runtime.hosts.launch import HostPlane
    from zenform.runtime.hosts.plane import Assign, host_key
    from zenform.runtime.transport.zenoh_transport import ZenohTransport, open_client
    from zenform.runtime.wire.secret import new_secret

    hosts = start_hosts(reaped, router, ["a"], secret_file)
    me = identity()
    sc = load_scenario(PAPER, [f"time.duration={RUN_S}"])
    with open_client(router) as session:
        plane = HostPlane(ZenohTransport(session), ["a"], host_key(new_secret()))   # a wrong key
        try:
            deadline = time.monotonic() + 30
            while "a" not in plane.present and time.monotonic() < deadline:
                time.sleep(0.05)
            for k in range(5):
                plane.send("a", Assign("a", f"forged{k}", os.urandom(16), me.version, me.code_hash,
                                       sc.resolved, [0, 1, 2, 3], {}))
            assert plane.take(lambda h, m: True, time.monotonic() + 2.0) is None    # no answer at all
            assert all(n == 0 for n in plane.codecs["a"].rejected.values())
        finally:
            plane.close()
    assert "hosting" not in hosts["a"].text and "refused" not in hosts["a"].text
    assert agent_children(hosts["a"].popen.pid) == []


def test_placement_round_robin_explicit_and_capacity():
    from zenform.agents.errors import ScenarioError
    from zenform.runtime.hosts.placement import place

    assert place(5, ["a", "b"]) == {"a": [0, 2, 4], "b": [1, 3]}
    assert place(5, ["a", "b"], {"a": 1, "b": 9}) == {"a": [0], "b": [1, 2, 3, 4]}   # a is full after one
    assert place(4, ["a", "b"], None, {"a": [3], "b": [0, 1, 2]}) == {"a": [3], "b": [0, 1, 2]}
    with pytest.raises(ScenarioError, match=r"5 followers but the hosts take 3 \(a: 1, b: 2\)"):
        place(5, ["a", "b"], {"a": 1, "b": 2})
    with pytest.raises(ScenarioError) as e:
        place(4, ["a", "b"], {"a": 1}, {"a": [0, 1], "c": [2], "b": [1]})
    text = str(e.value)
    assert "deploy.place.c = [2]: unknown host" in text
    assert "follower 1 is placed twice (also on a)" in text
    assert "follower(s) 2, 3 placed on no host" in text
    assert "2 followers on host a, whose capacity is 1" in text


def test_deploy_table_is_checked_with_the_scenario(tmp_path):
    from typer.testing import CliRunner

    from zenform.cli.main import app

    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text() + '\n[deploy]\nhosts = ["a", "a"]\nplace = { a = [0] }\n')
    r = CliRunner().invoke(app, ["check", str(bad)])
    assert r.exit_code == 2 and "deploy.hosts" in r.output and "listed twice" in r.output, r.output
    bad.write_text(PAPER.read_text() + '\n[deploy]\nhosts = ["a", "b"]\nplace = { a = [0, 1], z = [2, 3] }\n')
    r = CliRunner().invoke(app, ["check", str(bad)])
    assert r.exit_code == 2 and "deploy.place.z" in r.output and "unknown host" in r.output, r.output
    assert "follower(s) 2, 3 placed on no host" in r.output


def test_deploy_table_places_the_followers(tmp_path, reaped, router, sim_run):
    from zenform.runtime.results.rundir import load_manifest_and_result

    sc = tmp_path / "deployed.toml"
    sc.write_text(PAPER.read_text() + '\n[deploy]\nhosts = ["a", "b"]\nplace = { a = [3], b = [0, 1, 2] }\n')
    start_hosts(reaped, router, ["a", "b"])
    r = subprocess.run([*ZF, "run", str(sc), "--set", f"time.duration={RUN_S}", "--connect", router,
                        "--no-figures", "--out", str(tmp_path / "run")], capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert manifest["placement"] == {"a": [3], "b": [0, 1, 2]}
    assert_same_run(dist, sim_run)


# ----------------------------------------------------------------------------- mutual TLS + access control

@pytest.fixture(scope="module")
def host_certs(tmp_path_factory):
    import shutil

    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command")
    d = tmp_path_factory.mktemp("host-certs")
    subprocess.run(["bash", str(ROOT / "deploy/secure/make_certs.sh"), str(d), "0", "localhost", "a,b"],
                   check=True, capture_output=True, timeout=120)
    return d


def test_secured_run_on_daemons_equals_sim(tmp_path, reaped, host_certs, secret_file, sim_run):
    """zenform's own processes over the deploy/secure router (mTLS + access control): the
    router, the daemons and the launcher each with its --zenoh-config and certificate."""
    from zenform.runtime.results.rundir import load_manifest_and_result
    from zenform.runtime.transport.zenoh_transport import free_port

    port = free_port()
    subprocess.run([sys.executable, str(ROOT / "deploy/secure/make_router_config.py"), str(host_certs), "0",
                    "--hosts", "a,b", "--listen", f"tls/127.0.0.1:{port}", "--connect", f"tls/localhost:{port}"],
                   check=True, capture_output=True, timeout=60)
    endpoint = f"tls/localhost:{port}"
    Proc(reaped, [*ZF, "router", "--listen", f"tls/127.0.0.1:{port}", "--zenoh-config",
                  str(host_certs / "router.json5")]).wait_for("listening", 60)
    for name in ("a", "b"):
        start_hosts(reaped, endpoint, [name], secret_file, ["--zenoh-config", str(host_certs / f"host-{name}.json5")])
    r = subprocess.run(run_args(endpoint, tmp_path / "run", ["a", "b"], secret_file=secret_file)
                       + ["--zenoh-config", str(host_certs / "coordinator.json5")],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    assert_same_run(load_manifest_and_result(tmp_path / "run")[1], sim_run)


def test_host_certificate_may_not_speak_for_another_host_or_the_coordinator(reaped, host_certs):
    import zenoh

    from zenform.runtime.transport.zenoh_transport import free_port

    port = free_port()
    subprocess.run([sys.executable, str(ROOT / "deploy/secure/make_router_config.py"), str(host_certs), "0",
                    "--hosts", "a,b", "--listen", f"tls/127.0.0.1:{port}", "--connect", f"tls/localhost:{port}"],
                   check=True, capture_output=True, timeout=60)
    Proc(reaped, [*ZF, "router", "--listen", f"tls/127.0.0.1:{port}", "--zenoh-config",
                  str(host_certs / "router.json5")]).wait_for("listening", 60)

    def session(name):
        return zenoh.open(zenoh.Config.from_file(str(host_certs / f"{name}.json5")))

    with session("coordinator") as coord, session("host-a") as a, session("host-b") as b:
        sub = coord.declare_subscriber("zenform/**")
        deadline, warm = time.monotonic() + 10, set()
        while warm != {"a", "b"} and time.monotonic() < deadline:   # until both know the subscription
            a.put("zenform/_hosts/a/out", b"warm-up")
            b.put("zenform/_hosts/b/out", b"warm-up")
            time.sleep(0.05)
            while (s := sub.try_recv()) is not None:
                warm.add(str(s.key_expr).split("/")[2])
        a.put("zenform/_hosts/b/out", b"a as b")
        a.put("zenform/r1/clock/grant", b"a as the coordinator")
        a.put("zenform/r1/agent/2/state", b"a's follower")
        b.put("zenform/_hosts/b/out", b"marker")
        got, deadline = [], time.monotonic() + 5
        while time.monotonic() < deadline and (not got or got[-1] != b"marker"):
            s = sub.try_recv()
            if s is None:
                time.sleep(0.01)
            elif s.payload.to_bytes() != b"warm-up":
                got.append(s.payload.to_bytes())
    assert got == [b"a's follower", b"marker"]


def test_ctrl_c_on_a_daemon_still_joining_its_router_exits_0(reaped):
    from zenform.runtime.transport.zenoh_transport import loopback_endpoint

    p = Proc(reaped, [*ZF, "host", "--connect", loopback_endpoint(), "--name", "a"])   # nobody listens
    p.wait_for("joining", 60)
    p.popen.send_signal(signal.SIGINT)
    assert p.popen.wait(timeout=10) == 0, p.text


@pytest.mark.parametrize("args, message", [
    (["--hosts", "a,b"], "--hosts: give --connect ROUTER_ENDPOINT"),
    (["--hosts", "a,_b", "--connect", "tcp/127.0.0.1:1"], "--hosts 'a,_b': a host name is 1-32"),
    (["--hosts", "a,a", "--connect", "tcp/127.0.0.1:1"], "host(s) a listed twice"),
    (["--hosts", "a", "--connect", "tcp/127.0.0.1:1", "--rrd", "x.rrd"], "does not record to rerun yet"),
])
def test_run_hosts_bad_input_exits_2(args, message):
    from typer.testing import CliRunner

    from zenform.cli.main import app

    r = CliRunner().invoke(app, ["run", str(PAPER), *args])
    assert r.exit_code == 2 and message in r.output, r.output
