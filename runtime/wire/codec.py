"""Every message of a distributed run as bytes: a versioned msgpack body sealed with a tag.

A payload is ``body || tag``: the body is a msgpack array ``[version, type, ...]`` and the
tag is keyed BLAKE2b-128 over it, keyed with the run's secret. ``Codec(run_id, secret)``
encodes each message type. Its ``decode`` runs every check and raises ``Rejected`` (a
``CodecError``) whose ``kind`` names the first check that failed (``REJECT_KINDS``). The
layouts, sizes and checks: docs/wire-format.md.
"""

from __future__ import annotations

import hashlib
import hmac
import math
from collections import Counter
from dataclasses import dataclass, field

import msgpack
import numpy as np

from zenform.runtime.errors import CodecError
from zenform.runtime.wire.secret import (  # noqa: F401  # re-exported: callers read them as codec.*
    SECRET_ENV,
    SECRET_SIZE,
    insecure_secret,
    new_secret,
    read_secret_file,
    secret_from_env,
    write_secret_file,
)

SCHEMA_VERSION = 2
MAC_SIZE = 16
#: the longest State header: array head (3) + version, type (2) + run id (1 + 24) + sender,
#: tick, seq (9 each)
_STATE_HEAD_MAX = 3 + 2 + 25 + 27
MAX_CONTROL = 1 << 16      # Grant, Ack, Stop, Fault: a Grant of 10,000 broadcasters fits
MAX_RESULT = 1 << 31       # a Result carries the whole history (300,000 ticks: ~100 MB)
REJECT_KINDS = ("oversized", "truncated", "garbage", "version", "mac", "malformed", "nonfinite",
                "run_id", "sender", "tick", "replay", "unexpected")

T_STATE, T_GRANT, T_ACK, T_STOP, T_FAULT, T_RESULT, T_WAKE, T_HELLO = 1, 2, 3, 4, 5, 6, 7, 8


def max_state(b: int) -> int:
    """The longest sealed ``State`` of a B-vector: anything longer on a state key is foreign."""
    return MAC_SIZE + _STATE_HEAD_MAX + 9 * int(b)


MAX_STATE = max_state(6)   # the paper's law (B = 6): 127 bytes; a State is <= 105


@dataclass(frozen=True, slots=True)
class State:
    run_id: str
    sender: int
    tick: int
    seq: int
    values: tuple[float, ...]

    def vector(self) -> np.ndarray:
        """The (B,) broadcast (the paper's law: position then velocity)."""
        return np.array(self.values, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class Grant:
    run_id: str
    tick: int
    broadcasters: tuple[int, ...]
    #: Grant(0) of a paced neighbour-sync run only: (t0_ns, period_ns, tolerance_ns),
    #: ``runtime/lockstep/pacing.py``; absent from the wire when None (the pinned bytes stand)
    pace: tuple[int, int, int] | None = None


@dataclass(frozen=True, slots=True)
class Ack:
    run_id: str
    sender: int
    tick: int
    broadcast: bool
    seq: int


@dataclass(frozen=True, slots=True)
class Stop:
    run_id: str
    ok: bool
    tick: int
    reason: str


@dataclass(frozen=True, slots=True)
class Fault:
    run_id: str
    sender: int
    tick: int
    reason: str


@dataclass(frozen=True, slots=True)
class Result:
    run_id: str
    sender: int
    history: dict[str, np.ndarray] = field(repr=False)
    trigger_ticks: tuple[int, ...] = field(repr=False)
    counters: dict = field(repr=False)


@dataclass(frozen=True, slots=True)
class Wake:
    pass


@dataclass(frozen=True, slots=True)
class Hello:
    """Agent ``sender`` is ready: what admits it to the run (a token is only a hint)."""

    run_id: str
    sender: int


WAKE = Wake()
_pack = msgpack.Packer(use_bin_type=True, use_single_float=False).pack


def state_from_vector(run_id: str, sender: int, tick: int, seq: int, xv) -> State:
    """A ``State`` from a (B,) array, B >= 1."""
    f = tuple(map(float, np.ravel(xv).tolist()))
    if not f:
        raise CodecError("a state vector has at least one entry")
    return State(run_id, int(sender), int(tick), int(seq), f)


def encode_body(msg) -> bytes:
    """The msgpack body of one message (without the tag): what the pinned-bytes test fixes."""
    t = type(msg)
    if t is State:
        return _pack([SCHEMA_VERSION, T_STATE, msg.run_id, msg.sender, msg.tick, msg.seq,
                      *msg.values])
    if t is Ack:
        return _pack([SCHEMA_VERSION, T_ACK, msg.run_id, msg.sender, msg.tick, bool(msg.broadcast),
                      msg.seq])
    if t is Grant:
        pace = () if msg.pace is None else (list(msg.pace),)
        return _pack([SCHEMA_VERSION, T_GRANT, msg.run_id, msg.tick, list(msg.broadcasters), *pace])
    if t is Stop:
        return _pack([SCHEMA_VERSION, T_STOP, msg.run_id, bool(msg.ok), msg.tick, msg.reason])
    if t is Fault:
        return _pack([SCHEMA_VERSION, T_FAULT, msg.run_id, msg.sender, msg.tick, msg.reason])
    if t is Result:
        arrays = {}
        for name, a in msg.history.items():
            a = np.ascontiguousarray(a)
            if a.dtype.hasobject:
                raise CodecError(f"history field {name!r} has dtype object; only plain arrays travel")
            arrays[str(name)] = [a.dtype.str, list(a.shape), a.tobytes()]
        return _pack([SCHEMA_VERSION, T_RESULT, msg.run_id, msg.sender, arrays,
                      [int(k) for k in msg.trigger_ticks], dict(msg.counters)])
    if t is Wake:
        return _pack([SCHEMA_VERSION, T_WAKE])
    if t is Hello:
        return _pack([SCHEMA_VERSION, T_HELLO, msg.run_id, msg.sender])
    raise CodecError(f"cannot encode {t.__name__}")


class Rejected(CodecError):
    """A payload that is not a valid message of this run; ``kind`` is one of ``REJECT_KINDS``."""

    def __init__(self, kind: str, detail: str = ""):
        self.kind = kind
        super().__init__(f"{kind}: {detail}" if detail else kind)


def _int(v, what: str) -> int:
    if type(v) is not int or v < 0:
        raise CodecError(f"{what} must be a non-negative integer, got {v!r}")
    return v


def _str(v, what: str) -> str:
    if type(v) is not str:
        raise CodecError(f"{what} must be a string, got {v!r}")
    return v


def _bool(v, what: str) -> bool:
    if type(v) is not bool:
        raise CodecError(f"{what} must be a boolean, got {v!r}")
    return v


def _len(m: list, n: int, name: str) -> None:
    if len(m) != n:
        raise CodecError(f"a {name} message has {n} items, got {len(m)}")


def _unpack(body: bytes):
    return msgpack.unpackb(body, raw=False, strict_map_key=False, use_list=True)


def _classify_unparsable(payload: bytes) -> Rejected:
    """Why ``body`` did not unpack: an unsealed or other-version message, truncation, garbage."""
    u = msgpack.Unpacker(raw=False, strict_map_key=False, max_buffer_size=len(payload) + 1)
    u.feed(payload)
    try:
        m = u.unpack()
    except msgpack.OutOfData:
        return Rejected("truncated", "msgpack ran out of input")
    except Exception as exc:  # msgpack raises several unrelated types
        return Rejected("garbage", f"not msgpack: {type(exc).__name__}")
    if type(m) is list and m and m[0] != SCHEMA_VERSION:
        return Rejected("version", f"schema version {m[0]!r} is not {SCHEMA_VERSION}")
    if len(payload) - u.tell() < MAC_SIZE:
        return Rejected("truncated", f"{len(payload) - u.tell()} bytes of tag")
    return Rejected("garbage", "not a sealed message")


_FLOAT = {float}


def _bad_values(fl: tuple) -> None:
    """Raise for the first State value that is not a finite float64."""
    for v in fl:
        if type(v) is not float:
            raise CodecError(f"State vector entries must be float64, got {v!r}")
        if not math.isfinite(v):
            raise Rejected("nonfinite", f"State value {v!r} is not finite")


def decode_body(m):
    """The message in an unpacked, authenticated body; ``Rejected('malformed')`` otherwise."""
    if type(m) is not list or len(m) < 2:
        raise Rejected("malformed", "a message is a msgpack array [version, type, ...]")
    t = m[1]
    if t == T_STATE and type(t) is int:
        if len(m) < 7:
            raise CodecError(f"a State message has at least 7 items, got {len(m)}")
        fl = tuple(m[6:])
        if not (set(map(type, fl)) <= _FLOAT and all(map(math.isfinite, fl))):
            _bad_values(fl)
        return State(_str(m[2], "run_id"), _int(m[3], "sender"), _int(m[4], "tick"),
                     _int(m[5], "seq"), fl)
    if t == T_ACK and type(t) is int:
        _len(m, 7, "Ack")
        return Ack(_str(m[2], "run_id"), _int(m[3], "sender"), _int(m[4], "tick"),
                   _bool(m[5], "broadcast"), _int(m[6], "seq"))
    if t == T_GRANT and type(t) is int:
        if len(m) not in (5, 6):
            _len(m, 5, "Grant")
        if type(m[4]) is not list:
            raise CodecError("Grant broadcasters must be an array")
        pace = None
        if len(m) == 6:
            if type(m[5]) is not list or len(m[5]) != 3:
                raise CodecError("a Grant's pace is [t0_ns, period_ns, tolerance_ns]")
            t0, period, tolerance = (_int(v, "pace") for v in m[5])
            pace = (t0, period, tolerance)
        return Grant(_str(m[2], "run_id"), _int(m[3], "tick"),
                     tuple(_int(j, "broadcaster") for j in m[4]), pace)
    if t == T_STOP and type(t) is int:
        _len(m, 6, "Stop")
        return Stop(_str(m[2], "run_id"), _bool(m[3], "ok"), _int(m[4], "tick"), _str(m[5], "reason"))
    if t == T_FAULT and type(t) is int:
        _len(m, 6, "Fault")
        return Fault(_str(m[2], "run_id"), _int(m[3], "sender"), _int(m[4], "tick"),
                     _str(m[5], "reason"))
    if t == T_RESULT and type(t) is int:
        _len(m, 7, "Result")
        if type(m[4]) is not dict or type(m[5]) is not list or type(m[6]) is not dict:
            raise CodecError("Result is [.., sender, {arrays}, [trigger ticks], {counters}]")
        history = {}
        for name, spec in m[4].items():
            try:
                dtype, shape, raw = spec
                a = np.frombuffer(raw, dtype=np.dtype(dtype)).reshape(shape).copy()
            except Exception as exc:
                raise CodecError(f"Result history field {name!r} is malformed: {exc}") from None
            history[_str(name, "history field name")] = a
        return Result(_str(m[2], "run_id"), _int(m[3], "sender"), history,
                      tuple(_int(k, "trigger tick") for k in m[5]), m[6])
    if t == T_WAKE and type(t) is int:
        _len(m, 2, "Wake")
        return WAKE
    if t == T_HELLO and type(t) is int:
        _len(m, 4, "Hello")
        return Hello(_str(m[2], "run_id"), _int(m[3], "sender"))
    raise CodecError(f"unknown message type {t!r}")


class Codec:
    """Seal and open the messages of one run: ``encode`` appends the tag, ``decode`` checks
    everything (see the module docstring) and raises ``Rejected``; ``reject(kind)`` counts."""

    __slots__ = ("run_id", "_mac", "rejected")

    def __init__(self, run_id: str, secret: bytes):
        if not isinstance(secret, (bytes, bytearray)) or not 16 <= len(secret) <= 64:
            raise ValueError("a run secret is 16 to 64 bytes (the launcher makes 32)")
        self.run_id = run_id
        self._mac = hashlib.blake2b(key=bytes(secret), digest_size=MAC_SIZE)
        self.rejected: Counter = Counter()

    def tag(self, body: bytes) -> bytes:
        h = self._mac.copy()
        h.update(body)
        return h.digest()

    def encode(self, msg) -> bytes:
        body = encode_body(msg)
        return body + self.tag(body)

    def decode(self, payload, limit: int = MAX_CONTROL):
        """The message in ``payload``, or ``Rejected(kind)``; nothing else escapes."""
        n = len(payload)
        if n > limit:
            raise Rejected("oversized", f"{n} bytes, more than {limit}")
        if n < MAC_SIZE + 3:
            raise Rejected("truncated", f"{n} bytes")
        body = payload[:-MAC_SIZE]
        try:
            m = _unpack(body)
        except Exception:  # msgpack raises several unrelated types
            raise _classify_unparsable(payload) from None
        if type(m) is not list or len(m) < 2:
            raise Rejected("malformed", "a message is a msgpack array [version, type, ...]")
        if m[0] != SCHEMA_VERSION or type(m[0]) is not int:
            raise Rejected("version", f"schema version {m[0]!r} is not {SCHEMA_VERSION}")
        if not hmac.compare_digest(self.tag(body), payload[-MAC_SIZE:]):
            raise Rejected("mac", "the tag does not verify with this run's secret")
        try:
            msg = decode_body(m)
        except Rejected:
            raise
        except CodecError as exc:
            raise Rejected("malformed", str(exc)) from None
        if msg is not WAKE and msg.run_id != self.run_id:
            raise Rejected("run_id", f"run id {msg.run_id!r} is not {self.run_id!r}")
        return msg

    def reject(self, kind: str) -> None:
        self.rejected[kind] += 1

    def counts(self) -> dict:
        return {k: int(v) for k, v in sorted(self.rejected.items())}


def _int_size(v: int) -> int:
    return 1 if v < 128 else 2 if v < 256 else 3 if v < 65536 else 5 if v < 1 << 32 else 9


def _str_size(s: str) -> int:
    n = len(s.encode())
    return n + (1 if n < 32 else 2 if n < 256 else 3)


def state_size(run_id: str, sender: int, tick: int, seq: int, b: int = 6) -> int:
    """The exact length of a sealed ``State(run_id, sender, tick, seq, (B floats))``, without
    packing (msgpack: a fixarray head up to 15 items, then array16)."""
    head = 1 if 6 + b < 16 else 3 if 6 + b < 65536 else 5
    return (MAC_SIZE + head + 2 + _str_size(run_id) + _int_size(sender) + _int_size(tick)
            + _int_size(seq) + 9 * b)
