"""The whole secured path in network namespaces (issue 13, section 2): a router with mutual
TLS and access control in the root namespace, two ``zenform host`` daemons in namespaces of
their own, each with its own certificate, the launcher with the coordinator's; the result
equals ``zenform sim`` bit for bit while, from a third namespace, a client without a
certificate and one with a certificate of another CA are refused, valid certificates that
put on keys not theirs are dropped by the router, and states sealed with another run's key
are rejected (and counted) by the receivers. Skipped where network namespaces cannot be
made (not root, no iproute2), as the other netns tests."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.conftest import assert_same_run, short_sim_run
from tests.runtime.hosts.test_hosts import RUN_S, ZF, Proc, _netns, run_args

pytestmark = pytest.mark.zenoh
ROOT = Path(__file__).resolve().parents[2]
ROGUE = Path(__file__).resolve().parents[2] / "tests" / "programs" / "zenform_secure_rogue.py"
HOSTS = ["h0", "h1"]


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory):
    from zenform.runtime.results.rundir import load_manifest_and_result

    return load_manifest_and_result(short_sim_run(tmp_path_factory, "secure-sim", RUN_S))[1]


@pytest.fixture
def nets():
    """Three namespaces (h0, h1, the attacker's) on one bridge, torn down however the test ends."""
    run_netns = _netns()
    reason = run_netns.available()
    if reason is not None:
        pytest.skip(f"netns: {reason}")
    if shutil.which("openssl") is None:
        pytest.skip("needs the openssl command")
    with run_netns.Namespaces(3) as n:
        yield n
    assert not n.exists()


def make_certs(d: Path, router_ip: str, port: int) -> None:
    """The run's CA and certificates (router SAN: the bridge address), the router's mTLS +
    access-control configuration and each client's."""
    subprocess.run(["bash", str(ROOT / "deploy/secure/make_certs.sh"), str(d), "2", router_ip, ",".join(HOSTS)],
                   check=True, capture_output=True, timeout=120)
    subprocess.run([sys.executable, str(ROOT / "deploy/secure/make_router_config.py"), str(d), "2",
                    "--hosts", ",".join(HOSTS), "--listen", f"tls/{router_ip}:{port}",
                    "--connect", f"tls/{router_ip}:{port}"], check=True, capture_output=True, timeout=60)


class Observer:
    """A coordinator-certificate session in the root namespace that counts, by a callback
    (no queue to fill), every sample under ``zenform/**`` whose payload starts with one of
    the attacker's markers."""

    def __init__(self, conf: Path):
        import zenoh

        self.counts = {b"FORBIDDEN": 0, b"ALLOWED agent-1": 0, b"ALLOWED host-h0": 0}
        self._lock = threading.Lock()
        self.session = zenoh.open(zenoh.Config.from_file(str(conf)))
        self.sub = self.session.declare_subscriber("zenform/**", self._on)

    def _on(self, sample) -> None:
        head = sample.payload.to_bytes()[:16]
        for marker in self.counts:
            if head.startswith(marker):
                with self._lock:
                    self.counts[marker] += 1

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def test_secured_run_in_namespaces_equals_sim_and_refuses_strangers(tmp_path, reaped, nets, sim_run):
    from zenform.runtime.results.rundir import load_manifest_and_result
    from zenform.runtime.transport.zenoh_transport import free_port
    from zenform.runtime.wire.secret import new_secret, write_secret_file

    port = free_port(nets.router_ip)
    endpoint = f"tls/{nets.router_ip}:{port}"
    certs, stranger = tmp_path / "certs", tmp_path / "stranger"
    make_certs(certs, nets.router_ip, port)
    subprocess.run(["bash", str(ROOT / "deploy/secure/make_certs.sh"), str(stranger), "0", nets.router_ip, "h0"],
                   check=True, capture_output=True, timeout=120)       # another CA, the same common names
    secret = tmp_path / "hosts.secret"
    write_secret_file(secret, new_secret())
    run_id, stop_file = "secure1", tmp_path / "stop"

    router = Proc(reaped, [*ZF, "router", "--listen", endpoint, "--zenoh-config", str(certs / "router.json5")])
    router.wait_for("listening", 60)
    daemons, observer, rogue = [], None, None
    try:
        for ns, name in zip(nets.names, HOSTS):
            daemons.append(Proc(reaped, ["ip", "netns", "exec", ns, *ZF, "host", "--connect", endpoint,
                                         "--name", name, "--zenoh-config", str(certs / f"host-{name}.json5"),
                                         "--secret-file", str(secret)]))
        for d in daemons:
            d.wait_for("waiting for runs", 60)
        observer = Observer(certs / "coordinator.json5")
        rogue = reaped(subprocess.Popen(["ip", "netns", "exec", nets.names[2], sys.executable, str(ROGUE),
                                         str(certs), str(stranger), endpoint, run_id, str(stop_file), "200"],
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        ready = stop_file.with_name("rogue-ready")       # its refusals tried, its sessions open
        for _ in range(1200):
            if ready.exists() or rogue.poll() is not None:
                break
            time.sleep(0.05)
        assert ready.exists(), rogue.communicate(timeout=30)
        r = subprocess.run(run_args(endpoint, tmp_path / "run", HOSTS, secret_file=secret)
                           + ["--run-id", run_id, "--zenoh-config", str(certs / "coordinator.json5")],
                           capture_output=True, text=True, timeout=300)
        rogue_alive = rogue.poll() is None
        stop_file.touch()
        out, err = rogue.communicate(timeout=30)
        assert r.returncode == 0, r.stderr
        assert rogue.returncode == 0 and rogue_alive, err     # it attacked through the whole run
        attack = json.loads(out.strip().splitlines()[-1])
    finally:
        stop_file.touch()
        if observer is not None:
            seen = dict(observer.counts)
            observer.close()
        for d in daemons:                                  # SIGTERM: each reaps its agents, exits 0
            d.popen.send_signal(signal.SIGTERM)
        for d in daemons:
            assert d.popen.wait(timeout=15) == 0, d.text
        router.popen.send_signal(signal.SIGINT)
        router.popen.wait(timeout=15)

    # (a) no certificate, or one the run's CA did not sign: no session at all (from the namespace
    # where the attacker's valid certificates then open theirs)
    assert attack["no_cert"] is not None and attack["other_ca"] is not None, attack
    # (b) valid certificates on keys not theirs: the router drops every such put; the markers
    # they put on keys they may use arrive, so the dropped puts did leave the attacker
    assert attack["puts"]["forbidden"] > 0, attack
    assert seen[b"ALLOWED agent-1"] > 0 and seen[b"ALLOWED host-h0"] > 0, seen
    assert seen[b"FORBIDDEN"] == 0, seen
    # the result is the reference's, bit for bit
    manifest, dist = load_manifest_and_result(tmp_path / "run")
    assert manifest["complete"] is True and manifest["placement"] == {"h0": [0, 2], "h1": [1, 3]}
    assert_same_run(dist, sim_run)
    # (c) states sealed with another run's key: rejected by the followers, counted as "mac"; no
    # other kind (none of the forbidden garbage reached a receiver)
    traffic = json.loads((tmp_path / "run" / "traffic.json").read_text())
    assert traffic["rejected"].get("mac", 0) > 0, traffic["rejected"]
    assert set(traffic["rejected"]) == {"mac"}, traffic["rejected"]
    assert traffic["rejected"]["mac"] <= attack["puts"]["mac"] * 4      # fan-out: at most every follower
