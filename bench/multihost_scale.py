"""A swarm over ``zenform host`` daemons in network namespaces, against ``zenform sim`` bit for bit.

    sudo python bench/multihost_scale.py                            # 1,024 followers, ring, 0.2 s, 2 hosts
    sudo python bench/multihost_scale.py --n 64 --graph k_nearest --duration 0.1
    sudo python bench/multihost_scale.py --n 64 --sync coordinator --faults loss=0.2,delay=2

The scenario is ``bench/scale.py``'s ``build`` (the paper's law on a generated ring or
k_nearest graph), written to a temporary TOML file. A Linux bridge in the root namespace holds
the router (``zenform router``); each of ``--hosts`` network namespaces
(``deploy/netns/run_netns.py`` ``Namespaces``) runs one ``zenform host`` daemon; the launcher
(``zenform run --hosts ... --agents-per-process auto``) runs in the root namespace. Then
``zenform sim`` of the same file and ``zenform diff`` of the two run directories.

Printed: start-up (the coordinator's ``startup_s``: from its start to the first tick), the
ticks' time and rate (the coordinator's ``ticks_s``, ``ticks_per_s``), the wall time of
``zenform run`` (beyond start-up and ticks: reading the scenario, probing the daemons and
assigning them their followers, the daemons' preparation, which compiles the kernels when
their cache is cold, and writing the run directory), where the followers went (the manifest's
``placement`` and processes), the peak memory of each daemon's process tree (the sum of the
VmHWM of the daemon and its agent processes, sampled every 0.2 s) and whether the two runs are
identical. Exit 0 when identical, 1 when not, 2 when a step fails, 77 when network namespaces
cannot be made here (not root). Namespaces, daemons, router and temporary files go at the end,
also on failure, Ctrl-C or SIGTERM (``--keep`` keeps the run directories).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ZF = [sys.executable, "-m", "zenform"]


def _load(name: str, path: Path):
    """A script of this repository (not a package) as a module."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


scale = _load("zenform_bench_scale", ROOT / "bench" / "scale.py")
engine_scale = _load("zenform_bench_engine_scale", ROOT / "bench" / "bench_engine_scale.py")
run_netns = _load("zenform_run_netns", ROOT / "deploy" / "netns" / "run_netns.py")

from zenform.runtime.transport.zenoh_transport import free_port  # noqa: E402
from zenform.runtime.wire.secret import new_secret, write_secret_file  # noqa: E402


class Step(RuntimeError):
    """A step of the bench failed (a process did not come up, or exited non-zero)."""


class Proc:
    """A started command whose stderr is read line by line (a thread), so that the bench can
    wait for a line with a timeout."""

    def __init__(self, args: list[str], label: str):
        self.label = label
        self.popen = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self._cond = threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.popen.stderr is not None
        for line in self.popen.stderr:
            with self._cond:
                self.lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def wait_for(self, needle: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        with self._cond:
            while not any(needle in line for line in self.lines):
                left = deadline - time.monotonic()
                if left <= 0 or self.popen.poll() is not None:
                    raise Step(f"{self.label}: {needle!r} not seen within {timeout:.0f} s "
                               f"(exit {self.popen.poll()}):\n" + "\n".join(self.lines[-20:]))
                self._cond.wait(min(left, 0.2))


def stop(procs: list[Proc], sig: int = signal.SIGTERM, grace: float = 15.0) -> None:
    """``sig`` to each live process, then SIGKILL to any still there after ``grace`` s."""
    for p in procs:
        if p.popen.poll() is None:
            p.popen.send_signal(sig)
    deadline = time.monotonic() + grace
    for p in procs:
        try:
            p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.popen.kill()
            p.popen.wait(timeout=10)


# ----------------------------------------------------------------------------- memory

def _children() -> dict[int, list[int]]:
    """Every live process's children (from /proc/*/stat)."""
    kids: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(entry))
    return kids


def tree(pid: int, kids: dict[int, list[int]]) -> list[int]:
    """``pid`` and all its descendants."""
    out, todo = [], [pid]
    while todo and len(out) < 100_000:
        p = todo.pop()
        out.append(p)
        todo.extend(kids.get(p, []))
    return out


class TreeMemory(threading.Thread):
    """The peak RSS (VmHWM) of every process in each root's tree, sampled every 0.2 s."""

    def __init__(self, roots: dict[str, int]):
        super().__init__(daemon=True)
        self.roots = roots
        self.peak: dict[str, dict[int, int]] = {name: {} for name in roots}
        self.halt = threading.Event()

    def run(self) -> None:
        while not self.halt.wait(0.2):
            self.sample()

    def sample(self) -> None:
        kids = _children()
        for name, root in self.roots.items():
            seen = self.peak[name]
            for pid in tree(root, kids):
                seen[pid] = max(seen.get(pid, 0), scale.peak_rss_kib(pid))

    def mib(self) -> dict[str, dict]:
        return {name: {"processes": len(p), "peak_rss_mib": sum(p.values()) / 1024} for name, p in self.peak.items()}


# ----------------------------------------------------------------------------- the run

def write_inputs(folder: Path, a) -> tuple[Path, Path]:
    """The scenario as TOML and a fresh host secret (0600) in ``folder``."""
    data = scale.build_data(a.n, a.graph, a.duration, faults=a.faults)
    toml = folder / f"{a.graph}{a.n}.toml"
    toml.write_text(engine_scale.to_toml(data))
    secret = folder / "secret"
    write_secret_file(secret, new_secret())
    return toml, secret


def run_on_hosts(nets, toml: Path, secret: Path, out: Path, a) -> dict:
    """Router, daemons (one per namespace) and ``zenform run --hosts``; what it took."""
    endpoint = f"tcp/{nets.router_ip}:{free_port(nets.router_ip)}"
    router = Proc([*ZF, "router", "--listen", endpoint], "router")
    daemons: list[Proc] = []
    try:
        router.wait_for("listening", 60)
        names = [f"h{i}" for i in range(len(nets.names))]
        for ns, name in zip(nets.names, names):
            daemons.append(Proc(["ip", "netns", "exec", ns, *ZF, "host", "--connect", endpoint, "--name", name,
                                 "--capacity", str(a.n), "--secret-file", str(secret)], f"host {name}"))
        for d in daemons:
            d.wait_for("waiting for runs", 120)
        memory = TreeMemory({d.label.split()[1]: d.popen.pid for d in daemons})
        memory.start()
        args = [*ZF, "run", str(toml), "--connect", endpoint, "--hosts", ",".join(names),
                "--agents-per-process", a.agents_per_process, "--sync", a.sync, "--no-figures",
                "--out", str(out), "--secret-file", str(secret)]
        t0 = time.perf_counter()
        try:
            r = run_launcher(args, a.timeout)
        finally:
            memory.halt.set()
            memory.join(timeout=5)
        wall = time.perf_counter() - t0
        if r.returncode != 0:
            raise Step(f"zenform run exited {r.returncode}:\n{r.stderr[-3000:]}")
        return {"endpoint": endpoint, "wall_s": wall, "memory": memory.mib(), "namespaces": list(nets.names)}
    finally:
        stop(daemons)                              # SIGTERM: each daemon stops its agents, exits 0
        stop([router], signal.SIGINT)


def run_launcher(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    """``args`` to its end; on Ctrl-C, SIGTERM or the timeout the launcher gets SIGINT (it ends
    its run and the daemons their agents) and, 15 s later, SIGKILL."""
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        out, err = p.communicate(timeout=timeout)
    except BaseException:
        p.send_signal(signal.SIGINT)
        try:
            p.communicate(timeout=15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.communicate(timeout=10)
        raise
    return subprocess.CompletedProcess(args, p.returncode, out, err)


def zenform(*args: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([*ZF, *args], capture_output=True, text=True, timeout=timeout)


def placement(manifest: dict) -> dict[str, dict]:
    """Per host: how many followers, which (first, last), in how many processes of how many each."""
    groups: dict[str, list[int]] = {}
    for p in manifest.get("processes", []):
        if p.get("role") in ("agent", "agents") and p.get("host") is not None:
            groups.setdefault(p["host"], []).append(len(p.get("indices", [p.get("index")])))
    out = {}
    for host, idx in sorted(manifest.get("placement", {}).items()):
        sizes = groups.get(host, [])
        out[host] = {"followers": len(idx), "first": idx[:3], "last": idx[-1] if idx else None,
                     "processes": len(sizes), "per_process": sorted(set(sizes))}
    return out


def same_faults(run_dir: Path, sim_dir: Path) -> str | None:
    """None when both runs' fault records (``faults.npz``) hold the same events (or neither has
    one), else what differs (``zenform diff`` compares the series, the triggers and the metrics)."""
    a, b = run_dir / "faults.npz", sim_dir / "faults.npz"
    if not a.exists() and not b.exists():
        return None
    if not (a.exists() and b.exists()):
        return f"faults.npz only in {'the distributed run' if a.exists() else 'sim'}"
    with np.load(a) as fa, np.load(b) as fb:
        for name in sorted(set(fa.files) | set(fb.files)):
            if name not in fa.files or name not in fb.files or not np.array_equal(fa[name], fb[name]):
                return f"faults.npz: {name} differs"
    return None


def summary(run_dir: Path, sim_dir: Path, hosted: dict, diff: subprocess.CompletedProcess, sim_wall: float,
            a) -> dict:
    manifest = json.loads((run_dir / "manifest.json").read_text())
    traffic = json.loads((run_dir / "traffic.json").read_text())
    faults = same_faults(run_dir, sim_dir)
    said = verdict(diff) + ([faults] if faults else [])
    if (run_dir / "faults.npz").exists() and faults is None:
        with np.load(run_dir / "faults.npz") as fa:
            said.append(f"faults.npz equal ({len(fa['tick'])} fault events)")
    timing = manifest.get("info", {}).get("timing", {})
    return {"n": a.n, "graph": a.graph, "duration": a.duration, "sync": a.sync, "faults": a.faults,
            "hosts": a.hosts, "agents_per_process": a.agents_per_process,
            "startup_s": timing.get("startup_s"), "ticks_s": timing.get("ticks_s"), "run_wall_s": hosted["wall_s"],
            "manifest_wall_s": manifest.get("wall_time"), "ticks_per_s": timing.get("ticks_per_s"),
            "placement": placement(manifest), "daemons": hosted["memory"], "sim_wall_s": sim_wall,
            "state_messages": {k: traffic.get(k) for k in ("state_messages_sent", "state_messages_offered",
                                                           "state_messages_in_process", "state_messages_over_socket")},
            "identical": diff.returncode == 0 and faults is None, "diff": said}


def verdict(diff: subprocess.CompletedProcess) -> list[str]:
    """``zenform diff``'s verdict ("identical: ..." or "different: ...") and the rows that differ."""
    lines = [ln.strip() for ln in (diff.stdout or diff.stderr).splitlines() if ln.strip()]
    said = [ln for ln in lines if ln.startswith(("identical", "different"))]
    return said + [ln for ln in lines if "DIFFERS" in ln.split()][:10]


def report(s: dict) -> str:
    def f(v, spec):
        return "-" if v is None else format(v, spec)
    ks = sorted({k for p in s["placement"].values() for k in p["per_process"]})
    lines = [f"{s['n']} followers ({s['graph']}, {s['duration']} s, {s['sync']} clock"
             f"{', faults ' + json.dumps(s['faults']) if s['faults'] else ''}) on {s['hosts']} hosts, "
             f"K = {'/'.join(map(str, ks)) or '?'} per process",
             f"  start-up {f(s['startup_s'], '.1f')} s, ticks {f(s['ticks_s'], '.1f')} s "
             f"({f(s['ticks_per_s'], '.1f')} ticks/s), zenform run {f(s['run_wall_s'], '.1f')} s wall; "
             f"zenform sim {f(s['sim_wall_s'], '.1f')} s wall"]
    m = s["state_messages"]
    lines.append(f"  state messages: {f(m['state_messages_sent'], ',')} sent, {f(m['state_messages_offered'], ',')} "
                 f"offered: {f(m['state_messages_in_process'], ',')} in-process, "
                 f"{f(m['state_messages_over_socket'], ',')} over a socket")
    for host, p in s["placement"].items():
        mem = s["daemons"].get(host, {})
        lines.append(f"  {host}: {p['followers']} followers ({', '.join(map(str, p['first']))}, ..., {p['last']}) "
                     f"in {p['processes']} process(es) of {'/'.join(map(str, p['per_process']))}; "
                     f"daemon tree peak {f(mem.get('peak_rss_mib'), '.0f')} MiB over {mem.get('processes', 0)} "
                     f"processes")
    lines.append("  " + ("" if s["identical"] else "NOT identical: ") + " | ".join(s["diff"][:4]))
    return "\n".join(lines)


def bench(a, folder: Path) -> dict:
    toml, secret = write_inputs(folder, a)
    run_dir, sim_dir = folder / "run", folder / "sim"
    with run_netns.Namespaces(a.hosts) as nets:
        hosted = run_on_hosts(nets, toml, secret, run_dir, a)
    if nets.exists():
        raise Step(f"namespaces {nets.names} or bridge {nets.bridge} still there")
    t0 = time.perf_counter()
    sim = zenform("sim", str(toml), "--no-figures", "--out", str(sim_dir), timeout=a.timeout)
    sim_wall = time.perf_counter() - t0
    if sim.returncode != 0:
        raise Step(f"zenform sim exited {sim.returncode}:\n{sim.stderr[-3000:]}")
    diff = zenform("diff", str(run_dir), str(sim_dir), timeout=600)
    if diff.returncode not in (0, 1):
        raise Step(f"zenform diff exited {diff.returncode}:\n{diff.stderr[-3000:]}")
    return summary(run_dir, sim_dir, hosted, diff, sim_wall, a)


def _terminated(signum, frame) -> None:
    """Ctrl-C or SIGTERM, once: the clean-up runs, and is not itself interrupted by a second one."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    raise KeyboardInterrupt


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1024)
    ap.add_argument("--graph", choices=["ring", "k_nearest"], default="ring")
    ap.add_argument("--duration", type=float, default=0.2, help="simulated seconds")
    ap.add_argument("--hosts", type=int, default=2, help="daemons, each in its own network namespace")
    ap.add_argument("--agents-per-process", default="auto", help="K or auto")
    ap.add_argument("--sync", choices=["coordinator", "neighbours"], default="neighbours")
    ap.add_argument("--faults", type=scale.parse_faults, default={}, help="e.g. loss=0.2,delay=2")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds each of zenform run and sim may take")
    ap.add_argument("--keep", action="store_true", help="keep the scenario and both run directories")
    ap.add_argument("--json", default=str(ROOT / "bench" / "results" / "multihost_scale.json"), help="'-': none")
    a = ap.parse_args(argv)
    reason = run_netns.available()
    if reason is not None:
        print(f"multihost_scale: {reason}", file=sys.stderr)
        return 77
    signal.signal(signal.SIGINT, _terminated)
    signal.signal(signal.SIGTERM, _terminated)
    folder = Path(tempfile.mkdtemp(prefix="zenform-multihost-"))
    try:
        s = bench(a, folder)
    except (Step, subprocess.TimeoutExpired) as exc:
        print(f"multihost_scale: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("multihost_scale: interrupted; router, daemons and namespaces stopped", file=sys.stderr)
        return 130
    finally:
        if a.keep:
            print(f"kept: {folder}", file=sys.stderr)
        else:
            shutil.rmtree(folder, ignore_errors=True)
    print(report(s), flush=True)
    if a.json != "-":
        Path(a.json).parent.mkdir(parents=True, exist_ok=True)
        doc = {"machine": {"cpus": os.cpu_count(), "python": sys.version.split()[0]},
               "command": "python bench/multihost_scale.py " + " ".join(sys.argv[1:] if argv is None else argv), **s}
        Path(a.json).write_text(json.dumps(doc, indent=2) + "\n")
    return 0 if s["identical"] else 1


if __name__ == "__main__":
    sys.exit(main())
