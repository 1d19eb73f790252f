"""The options of one launch as frozen values, each validated where it is built.

``Credentials`` (which run, its secret), ``Topology`` (where the processes run and meet) and
``Output`` (the run directory and the rerun recording); the clock and the listeners are
``lockstep.options``' ``ClockOptions`` and ``Progress`` (docs/architecture.md, "Options").
"""

from __future__ import annotations

import os
import secrets
import time
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from zenform.agents.scenario.deploy import check_hosts
from zenform.runtime.recording.options import RecordingOptions
from zenform.runtime.results.metrics import DEFAULT_TOL
from zenform.runtime.wire.keys import check_run_id

MODES = ("client", "peer")
HOST_TIMEOUT = 30.0       # how long the host daemons get to be present and answer (s)


class OptionError(ValueError):
    """An option that the scenario or another option rules out, found before anything
    starts; the message names the option as the command line spells it."""


def new_run_id() -> str:
    """A fresh run id: the time and six random hex digits."""
    return time.strftime("r%Y%m%dT%H%M%S") + "-" + secrets.token_hex(3)


@dataclass(frozen=True)
class Credentials:
    """Which run, and the secret its messages are sealed with: ``run_id`` (the key prefix
    ``zenform/<run_id>/``; None: ``new_run_id()``) and ``secret`` (None: a fresh one for a run
    on this machine, the insecure key derived from the run id for a multi-host coordinator
    and its agents, the public host key for a run on host daemons, which derive each run's
    key from the host key)."""

    run_id: str | None = None
    secret: bytes | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.run_id is not None:
            check_run_id(self.run_id)

    def named(self) -> Credentials:
        """These credentials with a run id: their own, else a new one."""
        return self if self.run_id is not None else replace(self, run_id=new_run_id())

    @property
    def id(self) -> str:
        """The run id of named credentials (``named()``); ``ValueError`` while there is none."""
        if self.run_id is None:
            raise ValueError("these credentials name no run yet (Credentials.named gives them a run id)")
        return self.run_id


def _endpoints(option: str, endpoints) -> tuple[str, ...]:
    """``endpoints`` (one string, a list or None) as a tuple; ``ValueError`` for one that is
    not ``PROTOCOL/ADDRESS``."""
    out = (endpoints,) if isinstance(endpoints, str) else tuple(endpoints or ())
    for e in out:
        if "/" not in e:
            raise ValueError(f"{option} {e!r}: a Zenoh endpoint looks like tcp/HOST:PORT")
    return out


#: ``agents_per_process="auto"``: K chosen from the followers and the cores (``auto_per_process``)
AUTO = "auto"
#: auto: one process per follower while there are at most this many followers per core
AUTO_ALONE_PER_CORE = 4
#: auto: beyond that, this many processes per core, the followers shared out evenly
AUTO_PROCESSES_PER_CORE = 2


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity; else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def auto_per_process(n: int, cores: int) -> int:
    """K for ``n`` followers on ``cores`` cores: 1 (a process each) for up to
    ``AUTO_ALONE_PER_CORE`` followers per core, else the followers shared evenly among
    ``AUTO_PROCESSES_PER_CORE`` processes per core."""
    n, cores = max(1, int(n)), max(1, int(cores))
    if n <= AUTO_ALONE_PER_CORE * cores:
        return 1
    return -(-n // (AUTO_PROCESSES_PER_CORE * cores))


def agents_per_process(k) -> int | str:
    """``k`` as an int >= 1 (None: 1; a string of digits is read as one) or ``AUTO``;
    ``ValueError`` otherwise."""
    if isinstance(k, str):
        if k.strip().lower() == AUTO:
            return AUTO
        if not k.strip().isdigit():
            raise ValueError(f"agents_per_process {k!r}: give a whole number >= 1 or 'auto'")
        k = int(k)
    per = 1 if k is None else int(k)
    if per < 1 or (k is not None and per != k):
        raise ValueError(f"agents_per_process {k!r}: give a whole number >= 1 or 'auto'")
    return per


@dataclass(frozen=True)
class Hosts:
    """The host daemons (``zenform host``) that run the followers: ``names``, ``place``
    ``{host: [followers]}`` (None: round robin) and ``timeout``, how long (s) they get to be
    present and answer."""

    names: tuple[str, ...]
    place: Mapping[str, list[int]] | None = None
    timeout: float = HOST_TIMEOUT

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", tuple(self.names))

    @classmethod
    def parse(cls, text: str) -> Hosts:
        """``--hosts a,b``; ``ValueError`` naming the first bad or repeated name."""
        names = [h.strip() for h in text.split(",") if h.strip()]
        problems = check_hosts(names, "--hosts")
        if problems:
            raise ValueError(f"--hosts {text!r}: {problems[0].reason}")
        return cls(tuple(names))


@dataclass(frozen=True)
class Topology:
    """Where a run's processes run and how they meet. ``mode``: ``"client"`` (every process
    talks through a router: hosted here, or ``connect``'s) or ``"peer"`` (every process
    listens on its own loopback port: states take one hop). ``listen``: be the router,
    listening there (a multi-host coordinator). ``agents_per_process`` K: scale mode for
    K > 1 (K followers per OS process, each still its own participant; ``"auto"``: K from
    the followers and the cores, ``auto_per_process``). ``hosts``: the
    followers on host daemons (needs ``connect``); None: on this machine."""

    mode: str = "client"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    agents_per_process: int | str = 1
    hosts: Hosts | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode {self.mode!r} is neither 'peer' nor 'client'")
        if self.mode == "peer" and self.connect:
            raise ValueError("--mode peer starts its own mesh on this machine; with --connect use --mode client")
        object.__setattr__(self, "connect", _endpoints("--connect", self.connect))
        object.__setattr__(self, "listen", _endpoints("--listen", self.listen))
        object.__setattr__(self, "agents_per_process", agents_per_process(self.agents_per_process))
        if self.hosts is not None and not self.connect:
            raise ValueError("--hosts: give --connect ROUTER_ENDPOINT, the router the host daemons joined")

    def on(self, scenario, hosts: Hosts | None = None) -> Topology:
        """This topology for ``scenario``: the followers on ``hosts``, else (with ``connect``)
        on the scenario's ``[deploy] hosts`` if it names any; placed as its ``[deploy] place``
        says (round robin without one)."""
        deploy = dict(scenario.resolved.get("deploy") or {})
        if hosts is None:
            names = deploy.get("hosts") if self.connect else None
            hosts = Hosts(tuple(names)) if names else None
        if hosts is not None and hosts.place is None and deploy.get("place") is not None:
            hosts = replace(hosts, place=deploy["place"])
        return replace(self, hosts=hosts)


@dataclass(frozen=True)
class Output:
    """What a run leaves behind: the run directory ``out_dir`` (None: none; one that holds a
    run is refused unless ``overwrite``), its PNG figures (``figures``), the tolerance (m) its
    metrics' convergence uses (``tol``; None: ``metrics.DEFAULT_TOL``) and a rerun recording
    (``recording``; None: none)."""

    out_dir: Path | None = None
    overwrite: bool = False
    figures: bool = True
    tol: float = DEFAULT_TOL
    recording: RecordingOptions | None = None

    def __post_init__(self) -> None:
        if self.out_dir is not None:
            object.__setattr__(self, "out_dir", Path(self.out_dir))
        object.__setattr__(self, "tol", DEFAULT_TOL if self.tol is None else float(self.tol))

    def check(self) -> None:
        """``OptionError`` for an ``.rrd`` inside the run directory."""
        rrd = self.recording.rrd if self.recording is not None else None
        if rrd is not None and self.out_dir is not None and self.out_dir.resolve() in Path(rrd).resolve().parents:
            raise OptionError("--rrd: put the recording outside the run directory")


#: the launch functions' defaults (frozen values: one instance serves every call)
NEW_RUN = Credentials()           # a new run id and, on this machine, a fresh secret
THIS_MACHINE = Topology()         # client mode through routers hosted here, one process per follower
NO_RUN_DIR = Output()             # no run directory, no recording
