#!/usr/bin/env python3
"""A multi-host run on one machine: every agent in its own network namespace.

    sudo python deploy/netns/run_netns.py scenarios/paper.toml --set time.duration=2.0 --out runs/netns
    sudo python deploy/netns/run_netns.py scenarios/paper.toml --set time.duration=1.0 --rate 2mbit

Topology: a Linux bridge in the root namespace holds the router's address (10.A.B.1/24);
namespace ``zf<tag>-<i>`` holds agent i behind a veth pair (10.A.B.(10+i)/24) whose other end
is on the bridge. ``zenform router`` listens on the bridge address, ``zenform coordinator``
runs in the root namespace as a client of it, and ``zenform agent --id i`` runs inside
namespace i (``ip netns exec``). ``--rate`` adds a ``tc ... tbf`` rate limit on every
agent's link. The namespaces, veths and bridge are created with a random tag and subnet
and deleted at the end, even on failure or Ctrl-C. Needs root and iproute2.
"""

from __future__ import annotations

import argparse
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path


class NetnsUnavailable(RuntimeError):
    """``ip netns`` cannot be used here (not root, no iproute2, or not permitted)."""


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check, timeout=10)


def available() -> str | None:
    """None if network namespaces can be made here, else the reason they cannot."""
    if shutil.which("ip") is None:
        return "iproute2 ('ip') is not installed"
    if os.geteuid() != 0:
        return "creating network namespaces needs root"
    probe = f"zfprobe{secrets.token_hex(3)}"
    r = _ip("netns", "add", probe, check=False)
    if r.returncode != 0:
        return f"'ip netns add' is not permitted: {r.stderr.strip()}"
    _ip("netns", "del", probe, check=False)
    return None


class Namespaces:
    """``n`` namespaces on one bridge; a context manager that always tears everything down."""

    def __init__(self, n: int, rate: str | None = None):
        self.n, self.rate = n, rate
        self.tag = secrets.token_hex(2)
        a, b = 200 + secrets.randbelow(50), secrets.randbelow(250)
        self.subnet = f"10.{a}.{b}"
        self.bridge = f"zfbr{self.tag}"
        self.router_ip = f"{self.subnet}.1"
        self.names = [f"zf{self.tag}-{i}" for i in range(n)]
        self.ips = [f"{self.subnet}.{10 + i}" for i in range(n)]
        self._made_bridge = False
        self._made: list[str] = []

    def __enter__(self) -> Namespaces:
        try:
            _ip("link", "add", self.bridge, "type", "bridge")
            self._made_bridge = True
            _ip("addr", "add", f"{self.router_ip}/24", "dev", self.bridge)
            _ip("link", "set", self.bridge, "up")
            for i, (ns, addr) in enumerate(zip(self.names, self.ips)):
                _ip("netns", "add", ns)
                self._made.append(ns)
                host, inner = f"zfv{self.tag}{i}", f"zfp{self.tag}{i}"
                _ip("link", "add", host, "type", "veth", "peer", "name", inner)
                _ip("link", "set", inner, "netns", ns)
                _ip("link", "set", host, "master", self.bridge)
                _ip("link", "set", host, "up")
                _ip("-n", ns, "link", "set", "lo", "up")
                _ip("-n", ns, "link", "set", inner, "name", "eth0")
                _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", "eth0")
                _ip("-n", ns, "link", "set", "eth0", "up")
                if self.rate:
                    subprocess.run(["ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", "eth0", "root",
                                    "tbf", "rate", self.rate, "burst", "32kbit", "latency", "50ms"],
                                   check=True, capture_output=True, timeout=10)
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        for ns in self._made:
            _ip("netns", "del", ns, check=False)   # takes the veth pair with it
        self._made = []
        if self._made_bridge:
            _ip("link", "del", self.bridge, check=False)
            self._made_bridge = False

    def exists(self) -> bool:
        listed = _ip("netns", "list", check=False).stdout
        return any(ns in listed.split() for ns in self.names) or \
            _ip("link", "show", self.bridge, check=False).returncode == 0


def _free_port(host: str) -> int:
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _reap(procs: list[subprocess.Popen], timeout: float = 5.0) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def run(scenario: str, sets: list[str], out: str, *, n: int | None = None, rate: str | None = None,
        timeout: float = 300.0, python: str = sys.executable) -> dict:
    """Router and coordinator in the root namespace, agent i in namespace i; returns what happened
    (exit codes, output, namespaces used). Raises ``NetnsUnavailable`` where it cannot run."""
    reason = available()
    if reason:
        raise NetnsUnavailable(reason)
    if n is None:
        sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
        from zenform.agents.scenario import load_scenario
        n = load_scenario(scenario, sets).n_followers
    zf = [python, "-m", "zenform"]
    set_args = [a for s in sets for a in ("--set", s)]
    run_id = "netns-" + secrets.token_hex(3)
    secret_dir = tempfile.mkdtemp(prefix="zenform-netns-")        # 0700
    secret = os.path.join(secret_dir, "secret")
    fd = os.open(secret, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:                                # the run's MAC key, never on argv
        fh.write(secrets.token_hex(32))
    try:
        return _run_in(scenario, sets, out, n, rate, timeout, zf, set_args, run_id, secret)
    finally:
        shutil.rmtree(secret_dir, ignore_errors=True)


def _run_in(scenario, sets, out, n, rate, timeout, zf, set_args, run_id, secret) -> dict:
    with Namespaces(n, rate) as nets:
        port = _free_port(nets.router_ip)
        endpoint = f"tcp/{nets.router_ip}:{port}"
        procs: list[subprocess.Popen] = []
        try:
            router = subprocess.Popen([*zf, "router", "--listen", endpoint],
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            procs.append(router)
            coord = subprocess.Popen([*zf, "coordinator", scenario, *set_args, "--connect", endpoint,
                                      "--run-id", run_id, "--out", out, "--no-figures", "--overwrite",
                                      "--startup-timeout", "120", "--secret-file", secret],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            procs.append(coord)
            agents = [subprocess.Popen(["ip", "netns", "exec", ns, *zf, "agent", scenario, *set_args,
                                        "--id", str(i), "--run-id", run_id, "--connect", endpoint,
                                        "--startup-timeout", "120", "--secret-file", secret],
                                       stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                      for i, ns in enumerate(nets.names)]
            procs.extend(agents)
            c_out, c_err = coord.communicate(timeout=timeout)
            a_out = []
            for a in agents:
                o, e = a.communicate(timeout=30)
                a_out.append((a.returncode, o, e))
            return {"run_id": run_id, "endpoint": endpoint, "namespaces": list(nets.names),
                    "agent_ips": list(nets.ips), "coordinator": (coord.returncode, c_out, c_err),
                    "agents": a_out, "rate": rate}
        finally:
            _reap(procs)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario")
    ap.add_argument("--set", action="append", default=[])
    ap.add_argument("--out", default="runs/netns")
    ap.add_argument("--rate", help="tc tbf rate on every agent's link, e.g. 2mbit")
    a = ap.parse_args(argv)
    try:
        r = run(a.scenario, a.set, a.out, rate=a.rate)
    except NetnsUnavailable as exc:
        print(f"run_netns: {exc}", file=sys.stderr)
        return 77
    code, out, err = r["coordinator"]
    sys.stderr.write(err)
    print(out, end="")
    for i, (c, o, e) in enumerate(r["agents"]):
        print(f"agent {i} in {r['namespaces'][i]} ({r['agent_ips'][i]}): exit {c}: {o.strip() or e.strip()}")
    return code


if __name__ == "__main__":
    sys.exit(main())
