"""The Zenoh transport (the only module that imports ``zenoh``): configurations, the
router, ``ZenohTransport`` (``bus.Transport`` on a session) and TCP byte counters.

Every participant of a run opens two Zenoh sessions, one per traffic plane
(``bus.Planes``: ``control`` for the States, ``clock`` for everything else; ``open_planes``),
each in a ``with`` block; the launcher hosts one router per plane (client mode) or every
process listens on one endpoint per plane (peer mode), so the kernel's TCP byte count
(``tcp_bytes_by_plane``) is taken per plane. Two topologies: a star (``client`` mode: a
router listening on a TCP endpoint, every other process a client connected to it) and a
peer mesh (``peer`` mode: every process listens on
its own endpoint and connects to the processes it exchanges messages with, so a state
message takes one hop instead of two). Multicast scouting is off, so a run only ever talks
to the endpoints it is given; so is Zenoh's shared-memory transport (nothing in /dev/shm).

Receiving: subscribers use FIFO channels read from the main loop. A channel's ``recv()`` has
no timeout, so ``bus.Watchdog`` gives it one: a background Python thread that, when a wait
passes its deadline or a membership event arrives (a liveliness token went), publishes a
process-local ``Wake`` on the key being waited on (``ZenohTransport.wake``:
``allowed_destination=SESSION_LOCAL``; it never leaves the process). A FIFO channel belongs
to one subscriber of one session, so a wait for "a State on the control session or a tick
note on the clock session" cannot block on one; those keys are ``feed``s instead: a direct
callback (``zenoh.handlers.Callback(indirect=False)``, run on Zenoh's receive thread, no
extra thread hop) that is the node's ``bus.Inbox``'s own ``put`` (``queue.SimpleQueue``, C:
no Python frame per sample; measured as cheap in CPU as a FIFO channel's ``recv``, where a
Python function as the callback cost about 25 us more per message here).
"""

from __future__ import annotations

import json
import re
import socket
import subprocess
from collections.abc import Sequence

import zenoh

from zenform.runtime.transport import zenoh_config

CHANNEL_CAPACITY = 1 << 16

#: Zenoh's runtime threads, unless the user set ``ZENOH_RUNTIME``: one receive worker (its
#: default is two; one measured 4-10% faster here, the messages being small and few)
ZENOH_RUNTIME = "(rx: (worker_threads: 1))"


def configure_runtime() -> None:
    """Set ``ZENOH_RUNTIME`` (read once, when a process opens its first session) to
    ``ZENOH_RUNTIME`` unless it is set already; spawned processes inherit it. An empty
    value would make Zenoh panic at open, so it counts as unset."""
    import os
    if not os.environ.get("ZENOH_RUNTIME"):
        os.environ["ZENOH_RUNTIME"] = ZENOH_RUNTIME


def _ephemeral_range() -> tuple[int, int]:
    """The kernel's range for outgoing connections' local ports (Linux; else IANA's)."""
    try:
        lo, hi = (int(v) for v in open("/proc/sys/net/ipv4/ip_local_port_range").read().split())
        return lo, hi
    except (OSError, ValueError):
        return 49152, 65535


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free a moment ago, outside the ephemeral range.

    A port the OS hands out for ``bind(0)`` lies in the ephemeral range, where every
    outgoing connection also takes its local port: between choosing a listening port and
    the process that binds it, a Zenoh session connecting elsewhere could take it (seen
    here: "Address already in use" at a peer's start-up). Ports below the range are never
    taken that way; one is picked at random and checked by binding it.
    """
    import random

    lo, hi = _ephemeral_range()
    span = (10000, lo - 1) if lo > 12000 else (hi + 1, 65535)
    for _ in range(64):
        port = random.randint(*span)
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
    from zenform.runtime.transport.bus import CLOCK, CONTROL, Planes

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
            key, zenoh.handlers.FifoChannel(1024), history=True))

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
    if not planes or any(v is None for v in planes.values()):
        return None
    out = {"ports": [p for v in planes.values() for p in v["ports"]]}
    for k in ("sockets", "listener_sent", "listener_received", "total"):
        out[k] = sum(v[k] for v in planes.values())
    out["planes"] = planes
    return out


def tcp_bytes_on_ports(ports) -> dict | None:
    """``tcp_bytes_on_port`` summed over several listening ports (a peer mesh: every TCP
    connection is counted once, on the side that accepted it)."""
    parts = [tcp_bytes_on_port(p) for p in ports]
    if not parts or any(p is None for p in parts):
        return None
    out = {"ports": [p["port"] for p in parts]}
    for k in ("sockets", "router_sent", "router_received", "total"):
        out[k] = sum(p[k] for p in parts)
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
    from zenform.runtime.errors import TransportError

    last = None
    for _ in range(attempts):
        endpoint = loopback_endpoint()
        try:
            return open_session(mode, listen=endpoint), endpoint
        except Exception as exc:  # the free port was taken in between: try another
            last = exc
    raise TransportError(f"could not open a Zenoh {mode} session on loopback: {last}")
