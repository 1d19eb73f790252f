"""The Zenoh transport, the only module that imports ``zenoh``: sessions, routers, byte counts.

``ZenohTransport`` is ``bus.Transport`` on one session, and ``open_planes`` opens a
participant's two sessions, as a router's clients or as peers on their own endpoints.
Multicast scouting and shared memory are off. Subscribers are FIFO channels, and
``bus.Watchdog`` bounds their waits with a process-local ``Wake``. A ``feed`` is a direct
callback into a ``bus.Inbox``. ``tcp_bytes_by_plane`` counts each plane's TCP bytes.
docs/runtime.md, "Sessions, waits and wake-ups".
"""

from __future__ import annotations

import json
import os
import random
import re
import socket
import subprocess
from collections.abc import Collection, Sequence
from pathlib import Path

import zenoh

from zenform.runtime.errors import TransportError
from zenform.runtime.transport import zenoh_config
from zenform.runtime.transport.bus import CLOCK, CONTROL, Planes

CHANNEL_CAPACITY = 1 << 16
#: a presence channel's capacity: every token of a run (a thousand followers, a token or two
#: each) fits, so that the receive thread never waits on one (a full channel blocks it)
PRESENCE_CAPACITY = 1 << 14

#: Zenoh's runtime threads, unless the user set ``ZENOH_RUNTIME``: one receive worker instead
#: of Zenoh's two, for small and few messages (docs/performance.md, "Transport")
ZENOH_RUNTIME = "(rx: (worker_threads: 1))"


def configure_runtime() -> None:
    """Set ``ZENOH_RUNTIME`` (read once, when a process opens its first session) to
    ``ZENOH_RUNTIME`` unless it is set already; spawned processes inherit it. An empty
    value would make Zenoh panic at open, so it counts as unset."""
    if not os.environ.get("ZENOH_RUNTIME"):
        os.environ["ZENOH_RUNTIME"] = ZENOH_RUNTIME


def _ephemeral_range() -> tuple[int, int]:
    """The kernel's range for outgoing connections' local ports (Linux; else IANA's)."""
    try:
        lo, hi = (int(v) for v in open("/proc/sys/net/ipv4/ip_local_port_range").read().split())
        return lo, hi
    except (OSError, ValueError):
        return 49152, 65535


def free_port(host: str = "127.0.0.1", taken: Collection[int] = ()) -> int:
    """A TCP port that was free a moment ago, outside the ephemeral range.

    A port the OS hands out for ``bind(0)`` lies in the ephemeral range, where every
    outgoing connection also takes its local port: between choosing a listening port and
    the process that binds it, a Zenoh session connecting elsewhere could take it (seen
    here: "Address already in use" at a peer's start-up). Ports below the range are never
    taken that way; one is picked at random (not one of ``taken``) and checked by binding it.
    """
    lo, hi = _ephemeral_range()
    span = (10000, lo - 1) if lo > 12000 else (hi + 1, 65535)
    for _ in range(64):
        port = random.randint(*span)
        if port in taken:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            try:
                s.bind((host, port))
            except OSError:
                continue
            return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def loopback_endpoint(port: int | None = None) -> str:
    return f"tcp/127.0.0.1:{free_port() if port is None else port}"


def loopback_endpoints(n: int, taken: Collection[int] = ()) -> list[str]:
    """``n`` loopback endpoints on distinct ports (none of ``taken``): ports drawn at random
    for a few hundred listeners repeat unless each draw avoids the earlier ones."""
    ports = set(taken)
    out = []
    for _ in range(n):
        port = free_port(taken=ports)
        ports.add(port)
        out.append(loopback_endpoint(port))
    return out


def _endpoints(value: str | Sequence[str] | None) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return [value]
    return list(value)


def make_config(mode: str, *, listen: str | Sequence[str] | None = None,
                connect: str | Sequence[str] | None = None) -> zenoh.Config:
    """A Zenoh configuration: ``mode`` is ``router``, ``client`` or ``peer``; explicit endpoints only."""
    if mode not in ("router", "client", "peer"):
        raise ValueError(f"Zenoh mode {mode!r} is not router, client or peer")
    conf = zenoh.Config.from_json5(zenoh_config.user_json5())   # --zenoh-config: ours win
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    # No shared-memory transport: our payloads are small, runs span hosts, and a process
    # killed by a signal would leave its /dev/shm/*.zenoh segments behind.
    conf.insert_json5("transport/shared_memory/enabled", "false")
    conf.insert_json5("listen/endpoints", json.dumps(_endpoints(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(_endpoints(connect)))
    if mode == "router" and not connect:
        # Nothing to scout or connect to: open at once instead of waiting scouting's 500 ms.
        conf.insert_json5("scouting/delay", "0")
    if mode == "client":
        # A client with an unreachable router keeps retrying rather than failing at open.
        conf.insert_json5("connect/timeout_ms", "-1")
    if mode == "peer":
        # Only the links we name: no gossip-discovered extra connections. A peer's connect
        # is retried in the background, so the processes of a run may start in any order.
        conf.insert_json5("scouting/gossip/enabled", "false")
    return conf


def check_config(data: dict, path: str | Path = "zenoh config") -> None:
    """Have Zenoh parse ``data`` merged under zenform's settings once (a client's, a router's);
    ``zenoh_config.ZenohConfigError`` with one line if it refuses."""
    previous = os.environ.get(zenoh_config.ENV)
    os.environ[zenoh_config.ENV] = json.dumps(data)
    try:
        for mode in ("client", "router"):
            make_config(mode)
    except Exception as exc:  # zenoh.ZError: an unknown key, a bad value
        raise zenoh_config.ZenohConfigError(f"{path}: Zenoh refuses it: {zenoh_config.one_line(exc)}") from None
    finally:
        if previous is None:
            os.environ.pop(zenoh_config.ENV, None)
        else:
            os.environ[zenoh_config.ENV] = previous


def use_config(path: str | Path) -> dict:
    """Load and check the ``--zenoh-config`` file ``path`` and make it the base of every Zenoh
    session this process and the processes it starts open; returns the configuration."""
    data = zenoh_config.load(path)
    check_config(data, path)
    os.environ[zenoh_config.ENV] = json.dumps(data)
    return data


def open_router(listen: str | Sequence[str]) -> zenoh.Session:
    """Open a router session listening on ``listen``; use it in a ``with`` block."""
    configure_runtime()
    return zenoh.open(make_config("router", listen=listen))


def open_client(connect: str | Sequence[str]) -> zenoh.Session:
    """Open a client session connected to the router at ``connect``; use it in a ``with`` block."""
    configure_runtime()
    return zenoh.open(make_config("client", connect=connect))


def open_session(mode: str, *, listen=None, connect=None) -> zenoh.Session:
    """Open a ``client`` (connect to a router) or ``peer`` (listen and connect) session."""
    if mode == "client":
        return open_client(connect)
    if mode == "peer":
        configure_runtime()
        return zenoh.open(make_config("peer", listen=listen, connect=connect))
    if mode == "router":
        return open_router(listen)
    raise ValueError(f"Zenoh mode {mode!r} is not client, peer or router")


def open_planes(mode: str, *, listen=None, connect=None):
    """A participant's ``bus.Planes``: one ``ZenohTransport`` per plane, entered together.

    ``listen`` / ``connect``: a ``{"control": endpoints, "clock": endpoints}`` dict (what
    the launcher gives), or endpoints both planes share: in client mode two sessions to the
    same router(s); in peer mode (one endpoint cannot be listened on twice) one session
    carries both planes."""
    per_plane = isinstance(listen, dict) or isinstance(connect, dict)
    if not per_plane and mode == "peer" and listen:
        one = ZenohTransport.open(mode, listen=listen, connect=connect)
        return Planes(one, one)

    def plane(value, name):
        return value.get(name) if isinstance(value, dict) else value

    control = ZenohTransport.open(mode, listen=plane(listen, CONTROL), connect=plane(connect, CONTROL))
    try:
        clock = ZenohTransport.open(mode, listen=plane(listen, CLOCK), connect=plane(connect, CLOCK))
    except BaseException:
        control.session.close()
        raise
    return Planes(control, clock)


def port_of(endpoint: str) -> int | None:
    """The TCP port of ``tcp/HOST:PORT`` (None for other endpoint kinds)."""
    m = re.match(r"^tcp/.*:(\d+)$", endpoint.split("#")[0])
    return int(m.group(1)) if m else None


def publisher(session: zenoh.Session, key: str) -> zenoh.Publisher:
    """A reliable publisher that blocks rather than drops when its queue is full."""
    return session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                     reliability=zenoh.Reliability.RELIABLE)


def subscriber(session: zenoh.Session, key: str):
    return session.declare_subscriber(key, zenoh.handlers.FifoChannel(CHANNEL_CAPACITY))


def feed(session: zenoh.Session, key: str, put) -> None:
    """``put(sample)`` for every sample on ``key``, on Zenoh's receive thread (the subscriber
    runs in the background until the session closes)."""
    session.declare_subscriber(key, zenoh.handlers.Callback(put, indirect=False))


class _Subscriber:
    """A FIFO subscriber giving payload bytes (``bus.Subscriber``)."""

    __slots__ = ("_sub", "recv", "try_recv")

    def __init__(self, sub):
        self._sub = sub
        recv, try_recv = sub.recv, sub.try_recv

        def _recv() -> bytes:
            return recv().payload.to_bytes()

        def _try_recv() -> bytes | None:
            sample = try_recv()
            return None if sample is None else sample.payload.to_bytes()

        self.recv, self.try_recv = _recv, _try_recv

    def undeclare(self) -> None:
        self._sub.undeclare()


class _Presence:
    """A liveliness subscriber (history on) giving ``(key, alive)`` events (``bus.Presence``)."""

    __slots__ = ("_sub",)

    def __init__(self, sub):
        self._sub = sub

    def try_recv(self) -> tuple[str, bool] | None:
        sample = self._sub.try_recv()
        if sample is None:
            return None
        return str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT

    def undeclare(self) -> None:
        self._sub.undeclare()


class ZenohTransport:
    """``bus.Transport`` on one Zenoh session (opened here, or an open one to wrap: then
    closing is its owner's business)."""

    def __init__(self, session: zenoh.Session, *, owned: bool = False):
        self.session = session
        self._owned = owned

    @classmethod
    def open(cls, mode: str, *, listen=None, connect=None) -> ZenohTransport:
        return cls(open_session(mode, listen=listen, connect=connect), owned=True)

    def __enter__(self) -> ZenohTransport:
        return self

    def __exit__(self, *exc) -> None:
        if self._owned:
            self.session.close()

    def subscriber(self, key: str) -> _Subscriber:
        return _Subscriber(subscriber(self.session, key))

    def feed(self, key: str, put) -> None:
        feed(self.session, key, put)

    def publisher(self, key: str) -> zenoh.Publisher:
        return publisher(self.session, key)

    def token(self, key: str):
        return self.session.liveliness().declare_token(key)

    def presence(self, key: str) -> _Presence:
        return _Presence(self.session.liveliness().declare_subscriber(
            key, zenoh.handlers.FifoChannel(PRESENCE_CAPACITY), history=True))

    def wake(self, key: str, payload: bytes) -> None:
        self.session.put(key, payload, allowed_destination=zenoh.Locality.SESSION_LOCAL)

    def connected(self) -> bool:
        return router_connected(self.session)


def as_transport(session) -> ZenohTransport:
    """A ``bus.Transport`` for ``session``: itself if it is one, else a Zenoh session wrapped."""
    return session if hasattr(session, "presence") else ZenohTransport(session)


def tcp_bytes_by_plane(ports: dict) -> dict | None:
    """``tcp_bytes_on_ports`` for each plane's ports (``{plane: [port, ...]}``) and their sum
    (the combined counts, as one dict, plus ``planes``); None if any count is unavailable."""
    planes = {name: tcp_bytes_on_ports(p) for name, p in ports.items()}
    counts = [v for v in planes.values() if v is not None]
    if not planes or len(counts) < len(planes):
        return None
    out: dict = {"ports": [p for v in counts for p in v["ports"]]}
    for k in ("sockets", "listener_sent", "listener_received", "total"):
        out[k] = sum(v[k] for v in counts)
    out["planes"] = planes
    return out


def tcp_bytes_on_ports(ports) -> dict | None:
    """``tcp_bytes_on_port`` summed over several listening ports (a peer mesh: every TCP
    connection is counted once, on the side that accepted it)."""
    parts = [tcp_bytes_on_port(p) for p in ports]
    counts = [p for p in parts if p is not None]
    if not parts or len(counts) < len(parts):
        return None
    out: dict = {"ports": [p["port"] for p in counts]}
    for k in ("sockets", "router_sent", "router_received", "total"):
        out[k] = sum(p[k] for p in counts)
    out["listener_sent"], out["listener_received"] = out.pop("router_sent"), out.pop("router_received")
    return out


def tcp_bytes_on_port(port: int) -> dict | None:
    """Bytes the kernel moved on the TCP sockets whose local port is ``port`` (the router's).

    Parses ``ss -tinH state established '( sport = :PORT )'``: for each socket,
    ``bytes_acked`` (sent by the router and acknowledged by the peer) plus ``bytes_received``.
    Payload only (TCP/IP headers are not counted). None where ``ss`` is unavailable.
    """
    try:
        out = subprocess.run(["ss", "-tinH", "state", "established", f"( sport = :{port} )"],
                             capture_output=True, text=True, timeout=5).stdout
    except (OSError, subprocess.SubprocessError):
        return None
    sent = sum(int(v) for v in re.findall(r"\bbytes_acked:(\d+)", out))
    received = sum(int(v) for v in re.findall(r"\bbytes_received:(\d+)", out))
    sockets = len(re.findall(r"^\S", out, flags=re.M))
    return {"port": port, "sockets": int(sockets), "router_sent": sent, "router_received": received,
            "total": sent + received}


def router_connected(session: zenoh.Session) -> bool:
    """Whether a client session still has its router (a peer or router session: True)."""
    try:
        return bool(list(session.info.routers_zid())) or session.info.zid() is None
    except Exception:
        return False


def open_listening(mode: str, attempts: int = 5):
    """A session of ``mode`` listening on a free loopback port: ``(session, endpoint)``. The
    free port can be taken between choosing and binding it, so a few are tried."""
    last = None
    for _ in range(attempts):
        endpoint = loopback_endpoint()
        try:
            return open_session(mode, listen=endpoint), endpoint
        except Exception as exc:  # the free port was taken in between: try another
            last = exc
    raise TransportError(f"could not open a Zenoh {mode} session on loopback: {last}")
