"""The host plane: the keys, messages and errors between ``zenform run --hosts`` and the
``zenform host`` daemons.

The host plane's keys live under ``zenform/_hosts/<name>``, outside every run's prefix. Its
messages (types 32-39) are sealed like a run's, with the host key of ``--secret-file``, and
``HostCodec`` checks them. ``run_secret`` derives each run's secret from the host key and
the ``Assign``'s nonce, so the secret itself never travels. docs/multi-host.md, "The host
plane".
"""

from __future__ import annotations

import hashlib
import hmac
import re
from dataclasses import dataclass, field, fields

import msgpack

from zenform.runtime.errors import TransportError
from zenform.runtime.wire.codec import MAC_SIZE, SCHEMA_VERSION
from zenform.runtime.wire.keys import ROOT

HOSTS_ROOT = f"{ROOT}/_hosts"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,31}$")
MAX_HOST_MESSAGE = 1 << 24     # an Assign carries a resolved scenario (a 10,000-agent one fits)


def check_host_name(name: str) -> str:
    """A host name is one key chunk: 1-32 letters, digits, ``_.-`` (not starting with ``_.-``)."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ValueError(f"host name {name!r} must be 1-32 characters of letters, digits, '_', '.', '-', "
                         "starting with a letter or digit")
    return name


class HostKeys:
    """The key expressions of one daemon (``HostKeys('a').inbox == 'zenform/_hosts/a/in'``)."""

    def __init__(self, name: str):
        self.name = check_host_name(name)
        self.prefix = f"{HOSTS_ROOT}/{name}"
        self.alive = f"{self.prefix}/alive"
        self.inbox = f"{self.prefix}/in"
        self.outbox = f"{self.prefix}/out"
        self.all_leases = f"{self.prefix}/lease/*"

    def lease(self, run_id: str) -> str:
        return f"{self.prefix}/lease/{run_id}"

    def run_of_lease(self, key: str) -> str | None:
        head = f"{self.prefix}/lease/"
        return str(key)[len(head):] if str(key).startswith(head) else None


ALL_ALIVE = f"{HOSTS_ROOT}/*/alive"


def host_of_alive(key: str) -> str | None:
    parts = str(key).split("/")
    return parts[2] if len(parts) == 4 and f"{parts[0]}/{parts[1]}" == HOSTS_ROOT and parts[3] == "alive" else None


# ----------------------------------------------------------------------------- messages

@dataclass(frozen=True)
class Probe:          # launcher -> daemon: who are you? (``nonce`` is echoed)
    host: str
    nonce: bytes


@dataclass(frozen=True)
class Info:           # daemon -> launcher: the answer to a Probe
    host: str
    nonce: bytes
    capacity: int
    version: str
    code_hash: str
    busy: int         # followers it hosts now


@dataclass(frozen=True)
class Assign:         # launcher -> daemon: host these followers of this run
    host: str
    run_id: str
    nonce: bytes
    version: str
    code_hash: str
    scenario: dict    # Scenario.resolved
    indices: list
    options: dict     # agents_per_process, wait_timeout, startup_timeout, sync
    code: dict = field(default_factory=dict)   # the launcher's code hashes (code_hash.CodeHashes)


@dataclass(frozen=True)
class Accepted:       # daemon -> launcher: the processes are started
    host: str
    run_id: str
    pids: dict        # follower index -> pid


@dataclass(frozen=True)
class Refused:        # daemon -> launcher: it will not host the run (``reason``)
    host: str
    run_id: str
    reason: str


@dataclass(frozen=True)
class Exited:         # daemon -> launcher: an agent process ended before the run did
    host: str
    run_id: str
    index: int
    detail: str


@dataclass(frozen=True)
class Kill:           # launcher -> daemon: a crash fault, SIGKILL follower ``index``
    host: str
    run_id: str
    index: int
    tick: int


@dataclass(frozen=True)
class Killed:         # daemon -> launcher: done (``info``: pid, signal, exitcode)
    host: str
    run_id: str
    index: int
    info: dict


TYPES = {32: Probe, 33: Info, 34: Assign, 35: Accepted, 36: Refused, 37: Exited, 38: Kill, 39: Killed}
_CODE = {cls: code for code, cls in TYPES.items()}
_KINDS = {"host": str, "nonce": bytes, "capacity": int, "version": str, "code_hash": str, "busy": int,
          "run_id": str, "scenario": dict, "indices": list, "options": dict, "pids": dict, "reason": str,
          "index": int, "detail": str, "tick": int, "info": dict, "code": dict}


class HostRejected(ValueError):
    """A payload that is not a valid host-plane message for this host (``kind``)."""

    def __init__(self, kind: str, detail: str = ""):
        self.kind = kind
        super().__init__(f"{kind}: {detail}" if detail else kind)


def host_key(secret: bytes | None) -> bytes:
    """The key of the host plane: the shared secret, or (None) a public constant's hash."""
    if secret is not None:
        return bytes(secret)
    return hashlib.blake2b(b"zenform-insecure/hosts", digest_size=32).digest()


def run_secret(key: bytes, run_id: str, nonce: bytes) -> bytes:
    """The run's secret, derived on both sides from the host key, run id and nonce."""
    return hashlib.blake2b(b"zenform-run/" + run_id.encode() + b"/" + bytes(nonce), key=key,
                           digest_size=32).digest()


class HostCodec:
    """Seal and open host-plane messages about ``host`` with the host key."""

    def __init__(self, key: bytes, host: str):
        self._mac = hashlib.blake2b(key=bytes(key), digest_size=MAC_SIZE)
        self.host = host
        self.rejected: dict[str, int] = {}

    def _tag(self, body: bytes) -> bytes:
        h = self._mac.copy()
        h.update(body)
        return h.digest()

    def encode(self, msg) -> bytes:
        body = msgpack.packb([SCHEMA_VERSION, _CODE[type(msg)], *(getattr(msg, f.name) for f in fields(msg))],
                             use_bin_type=True)
        return body + self._tag(body)

    def decode(self, payload: bytes):
        """The message, or ``HostRejected`` (oversized, truncated, garbage, version, mac,
        malformed, host)."""
        if len(payload) > MAX_HOST_MESSAGE:
            raise HostRejected("oversized", f"{len(payload)} bytes")
        if len(payload) < MAC_SIZE + 3:
            raise HostRejected("truncated", f"{len(payload)} bytes")
        body, tag = payload[:-MAC_SIZE], payload[-MAC_SIZE:]
        try:
            m = msgpack.unpackb(body, raw=False, strict_map_key=False)
        except Exception:  # msgpack raises several unrelated types
            raise HostRejected("garbage", "not msgpack") from None
        if type(m) is not list or len(m) < 3:
            raise HostRejected("malformed", "a message is [version, type, host, ...]")
        if m[0] != SCHEMA_VERSION:
            raise HostRejected("version", f"schema version {m[0]!r} is not {SCHEMA_VERSION}")
        if not hmac.compare_digest(self._tag(body), tag):
            raise HostRejected("mac", "the tag does not verify with this host key (the same --secret-file "
                                      "on the launcher and the daemon?)")
        cls = TYPES.get(m[1]) if type(m[1]) is int else None
        names = [f.name for f in fields(cls)] if cls is not None else []
        if cls is None or len(m) != 2 + len(names):
            raise HostRejected("malformed", f"message type {m[1]!r} with {len(m) - 2} fields")
        for name, value in zip(names, m[2:]):
            if type(value) is not _KINDS[name]:
                raise HostRejected("malformed", f"{cls.__name__}.{name} is a {type(value).__name__}")
        msg = cls(*m[2:])
        if msg.host != self.host:
            raise HostRejected("host", f"about host {msg.host!r}, not {self.host!r}")
        return msg

    def reject(self, kind: str) -> None:
        self.rejected[kind] = self.rejected.get(kind, 0) + 1


# ----------------------------------------------------------------------------- errors

class HostError(TransportError):
    """Something between the launcher and the host daemons went wrong."""


class HostsMissing(HostError):
    """Hosts that did not announce themselves (or answer) within the bounded wait."""

    def __init__(self, missing: list[str], waited: float, endpoint=None, what: str = "not present"):
        self.missing = list(missing)
        where = f" on {', '.join(endpoint) if isinstance(endpoint, list) else endpoint}" if endpoint else ""
        super().__init__(f"host(s) {', '.join(self.missing)} {what}{where} after {waited:.3g} s "
                         f"(is `zenform host --name NAME --connect ...` running there, with the same "
                         f"secret?)")


class HostRefused(HostError):
    """A daemon refused the run, or the launcher refused a daemon (version, code, capacity)."""

    def __init__(self, host: str, reason: str):
        self.host, self.reason = host, reason
        super().__init__(f"host {host}: {reason}")


class HostLost(HostError):
    """A daemon vanished mid-run, with the followers it held."""

    def __init__(self, host: str, indices: list[int], tick: int | None, detail: str = "its daemon is gone"):
        self.host, self.indices, self.tick = host, list(indices), tick
        when = "before tick 0" if tick is None else f"at tick {tick}"
        held = ", ".join(map(str, self.indices))
        super().__init__(f"host {host} lost {when} ({detail}); it held follower(s) {held}")
