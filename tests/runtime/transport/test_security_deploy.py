"""deploy/secure: a router with mutual TLS and access control, certificates made here.

A client with a certificate of the run's CA connects; one without (self-signed, same common
name) is refused; an agent cannot publish another agent's state.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

zenoh = pytest.importorskip("zenoh")

from zenform.runtime.transport.zenoh_transport import free_port  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="needs the openssl command")


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("certs")
    subprocess.run(["bash", str(ROOT / "deploy/secure/make_certs.sh"), str(d), "2"], check=True,
                   capture_output=True, timeout=60)
    # a rogue certificate: self-signed, claiming to be agent 0
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1",
                    "-nodes", "-keyout", str(d / "rogue.key"), "-out", str(d / "rogue.pem"), "-days", "1",
                    "-subj", "/CN=agent-0"], check=True, capture_output=True, timeout=60)
    return d


@pytest.fixture
def router(certs):
    port = free_port()
    subprocess.run([sys.executable, str(ROOT / "deploy/secure/make_router_config.py"), str(certs), "2",
                    "--listen", f"tls/127.0.0.1:{port}", "--connect", f"tls/localhost:{port}"],
                   check=True, capture_output=True, timeout=60)
    with zenoh.open(zenoh.Config.from_file(str(certs / "router.json5"))) as session:
        yield port, session


def client(certs, name, port, cert=None):
    conf = json.loads((certs / f"{name}.json5").read_text())
    if cert is not None:
        conf["transport"]["link"]["tls"]["connect_certificate"] = str(certs / f"{cert}.pem")
        conf["transport"]["link"]["tls"]["connect_private_key"] = str(certs / f"{cert}.key")
    conf["connect"]["timeout_ms"] = 3000
    conf["connect"]["exit_on_failure"] = True
    path = certs / f"{name}-{cert or 'own'}-test.json5"
    path.write_text(json.dumps(conf))
    return zenoh.Config.from_file(str(path))


def drain(sub, expect, timeout=5.0):
    """Collect samples until ``expect`` arrived or the timeout passed (no fixed sleeps)."""
    import time

    got, deadline = [], time.monotonic() + timeout
    while time.monotonic() < deadline and len(got) < expect:
        s = sub.try_recv()
        if s is None:
            time.sleep(0.01)
            continue
        got.append((str(s.key_expr), s.payload.to_bytes()))
    return got


def test_client_without_a_valid_certificate_is_refused(certs, router):
    port, _ = router
    with zenoh.open(client(certs, "agent-0", port)) as ok:
        assert list(ok.info.routers_zid())
    with pytest.raises(zenoh.ZError):
        zenoh.open(client(certs, "agent-0", port, cert="rogue"))


def test_agent_may_publish_only_its_own_keys(certs, router):
    port, _ = router
    with zenoh.open(client(certs, "coordinator", port)) as coord, \
            zenoh.open(client(certs, "agent-0", port)) as a0, \
            zenoh.open(client(certs, "agent-1", port)) as a1:
        sub = coord.declare_subscriber("zenform/r1/agent/*/state")
        # wait until the subscription has reached the router: agent 1's own put arrives
        for _ in range(100):
            a1.put("zenform/r1/agent/1/state", b"warm-up")
            if drain(sub, 1, timeout=0.1):
                break
        a0.put("zenform/r1/agent/1/state", b"spoofed by 0")
        a0.put("zenform/r1/agent/0/state", b"own")
        a1.put("zenform/r1/agent/1/state", b"marker")
        got = drain(sub, 2)
        assert ("zenform/r1/agent/0/state", b"own") in got
        assert ("zenform/r1/agent/1/state", b"marker") in got
        assert all(payload != b"spoofed by 0" for _, payload in got + drain(sub, 1, timeout=0.3))
