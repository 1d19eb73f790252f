"""The wire format: every message of a distributed run, as msgpack, in a versioned envelope.

Every payload is one msgpack array (packed with ``use_bin_type=True``) whose first two items
are the schema version (currently ``1``) and the message type; floats are msgpack float64.

===========  ====  ==========================================================================
message      type  msgpack array
===========  ====  ==========================================================================
``State``     1    ``[1, 1, run_id, sender, tick, seq, x, y, z, vx, vy, vz]``: agent
                   ``sender`` broadcast at the end of tick ``tick``; ``seq`` counts its
                   broadcasts from 1. 84 bytes with a 19-character run id (< 100 with <= 24).
``Grant``     2    ``[1, 2, run_id, tick, [j, ...]]``: compute tick ``tick``; the list is the
                   agents that broadcast at the end of tick ``tick - 1`` (empty for tick 0)
``Ack``       3    ``[1, 3, run_id, sender, tick, broadcast, seq]``: ``sender`` finished tick
                   ``tick``; ``broadcast`` (bool) says whether it sent a ``State``
                   (with sequence number ``seq``; its last seq otherwise)
``Stop``      4    ``[1, 4, run_id, ok, tick, reason]``: the run is over (``ok``) or aborted
``Fault``     5    ``[1, 5, run_id, sender, tick, reason]``: agent ``sender`` failed
``Result``    6    ``[1, 6, run_id, sender, {name: [dtype, [shape...], bytes]},
                   [trigger ticks...], {counter: value}]``
``Wake``      7    ``[1, 7]``: a process-local wake-up of a blocked receive; never on the wire
===========  ====  ==========================================================================

``decode`` validates the whole structure and raises ``CodecError`` for anything malformed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import msgpack
import numpy as np

from zenform.runtime.errors import CodecError

SCHEMA_VERSION = 1

T_STATE, T_GRANT, T_ACK, T_STOP, T_FAULT, T_RESULT, T_WAKE = 1, 2, 3, 4, 5, 6, 7


@dataclass(frozen=True, slots=True)
class State:
    run_id: str
    sender: int
    tick: int
    seq: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]

    def vector(self) -> np.ndarray:
        """The (6,) broadcast: position then velocity."""
        return np.array(self.position + self.velocity, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class Grant:
    run_id: str
    tick: int
    broadcasters: tuple[int, ...]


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


WAKE = Wake()
_pack = msgpack.Packer(use_bin_type=True, use_single_float=False).pack


def state_from_vector(run_id: str, sender: int, tick: int, seq: int, xv) -> State:
    """A ``State`` from a (6,) array: position (3) then velocity (3)."""
    f = [float(a) for a in xv]
    if len(f) != 6:
        raise CodecError(f"a state vector has 6 entries, got {len(f)}")
    return State(run_id, int(sender), int(tick), int(seq), (f[0], f[1], f[2]), (f[3], f[4], f[5]))


def encode(msg) -> bytes:
    """The msgpack payload of one message."""
    t = type(msg)
    if t is State:
        return _pack([SCHEMA_VERSION, T_STATE, msg.run_id, msg.sender, msg.tick, msg.seq,
                      *msg.position, *msg.velocity])
    if t is Ack:
        return _pack([SCHEMA_VERSION, T_ACK, msg.run_id, msg.sender, msg.tick, bool(msg.broadcast),
                      msg.seq])
    if t is Grant:
        return _pack([SCHEMA_VERSION, T_GRANT, msg.run_id, msg.tick, list(msg.broadcasters)])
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
    raise CodecError(f"cannot encode {t.__name__}")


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


def decode(payload: bytes):
    """The message in a payload; ``CodecError`` for anything that is not one."""
    try:
        m = msgpack.unpackb(payload, raw=False, strict_map_key=False, use_list=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise CodecError(f"not msgpack: {exc}") from None
    if type(m) is not list or len(m) < 2:
        raise CodecError("a message is a msgpack array [version, type, ...]")
    if m[0] != SCHEMA_VERSION or type(m[0]) is not int:
        raise CodecError(f"schema version {m[0]!r} is not {SCHEMA_VERSION}")
    t = m[1]
    if t == T_STATE and type(t) is int:
        _len(m, 12, "State")
        fl = m[6:12]
        for v in fl:
            if type(v) is not float:
                raise CodecError(f"State position/velocity entries must be float64, got {v!r}")
        return State(_str(m[2], "run_id"), _int(m[3], "sender"), _int(m[4], "tick"),
                     _int(m[5], "seq"), (fl[0], fl[1], fl[2]), (fl[3], fl[4], fl[5]))
    if t == T_ACK and type(t) is int:
        _len(m, 7, "Ack")
        return Ack(_str(m[2], "run_id"), _int(m[3], "sender"), _int(m[4], "tick"),
                   _bool(m[5], "broadcast"), _int(m[6], "seq"))
    if t == T_GRANT and type(t) is int:
        _len(m, 5, "Grant")
        if type(m[4]) is not list:
            raise CodecError("Grant broadcasters must be an array")
        return Grant(_str(m[2], "run_id"), _int(m[3], "tick"),
                     tuple(_int(j, "broadcaster") for j in m[4]))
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
    raise CodecError(f"unknown message type {t!r}")


def _int_size(v: int) -> int:
    return 1 if v < 128 else 2 if v < 256 else 3 if v < 65536 else 5 if v < 1 << 32 else 9


def _str_size(s: str) -> int:
    n = len(s.encode())
    return n + (1 if n < 32 else 2 if n < 256 else 3)


def state_size(run_id: str, sender: int, tick: int, seq: int) -> int:
    """The exact length of ``encode(State(run_id, sender, tick, seq, ...))``, without packing."""
    return 3 + _str_size(run_id) + _int_size(sender) + _int_size(tick) + _int_size(seq) + 6 * 9
