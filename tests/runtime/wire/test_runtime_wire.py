"""Codec and key layout: the wire contract a third-party Zenoh client relies on."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from zenform.runtime.errors import CodecError
from zenform.runtime.wire import codec
from zenform.runtime.wire.codec import Ack, Codec, Fault, Grant, Rejected, Result, State, Stop, encode_body
from zenform.runtime.wire.keys import Keys, check_run_id

STATE = State("r1", 2, 7, 3, (0.5, -1.0, 2.25, 0.0, 1e-3, -4.0))
SECRET = bytes(range(32))
PINNED_GRANT_TAG = "b077c8a13387e29e6ff031fc9d7c0902"   # keyed BLAKE2b-128 of the Grant body
CODEC = Codec("r1", SECRET)
encode, decode = CODEC.encode, CODEC.decode


def seal(body: bytes) -> bytes:
    """A body sealed with the test key, to reach the checks behind the tag."""
    return body + CODEC.tag(body)


def test_pinned_bytes():
    # A change here is a wire-format change: bump SCHEMA_VERSION and update the README.
    # Version 2 (was 1): the body is unchanged but for the version byte, and a 16-byte
    # keyed-BLAKE2b tag follows it.
    assert encode_body(STATE).hex() == (
        "9c0201a27231020703"
        "cb3fe0000000000000cbbff0000000000000cb4002000000000000"
        "cb0000000000000000cb3f50624dd2f1a9fccbc010000000000000")
    assert encode_body(Grant("r1", 8, (0, 2))).hex() == "950202a2723108920002"
    assert encode_body(Ack("r1", 2, 7, True, 3)).hex() == "970203a272310207c303"
    assert encode_body(Stop("r1", False, 9, "x")).hex() == "960204a27231c209a178"
    # the tag with the test key 00 01 .. 1f
    assert encode(Grant("r1", 8, (0, 2))).hex() == "950202a2723108920002" + PINNED_GRANT_TAG
    import hashlib
    body = encode_body(STATE)
    assert encode(STATE) == body + hashlib.blake2b(body, key=SECRET, digest_size=16).digest()


def test_third_party_decoding_is_plain_msgpack():
    payload = encode(STATE)
    items = msgpack.unpackb(payload[:-16])
    assert items == [2, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0]


@pytest.mark.parametrize("msg", [
    STATE, Grant("r1", 0, ()), Grant("r1", 5, (1, 3, 4)), Ack("r1", 0, 9, False, 0),
    Stop("r1", True, 100, "complete"), Fault("r1", 3, 12, "LockstepTimeout: ..."), codec.WAKE])
def test_round_trip(msg):
    assert decode(encode(msg)) == msg


def test_result_round_trip_keeps_arrays_exactly():
    h = {"x": np.random.default_rng(0).standard_normal((5, 3)), "k": np.arange(4, dtype=np.int32)}
    r = decode(encode(Result("r1", 1, h, (3, 9), {"state_sent": 2, "delivered_from": {"0": 1}})))
    assert r.sender == 1 and r.trigger_ticks == (3, 9) and r.counters["delivered_from"] == {"0": 1}
    for name, a in h.items():
        assert r.history[name].dtype == a.dtype and np.array_equal(r.history[name], a)


@pytest.mark.parametrize("b", [1, 2, 6, 9, 10, 40])
def test_state_of_any_broadcast_length(b):
    # a plug-in law broadcasts B floats: the same flat tail (B = 6 keeps the pinned bytes)
    s = codec.state_from_vector("r1", 2, 7, 3, np.arange(b) / 3.0)
    payload = encode(s)
    back = decode(payload, codec.max_state(b))
    assert back == s and np.array_equal(back.vector(), np.arange(b) / 3.0)
    assert len(payload) == codec.state_size("r1", 2, 7, 3, b) <= codec.max_state(b)
    longest = codec.state_from_vector("r" * 24, 2**32, 2**33, 2**34, np.full(b, np.pi))
    assert len(Codec("r" * 24, SECRET).encode(longest)) <= codec.max_state(b)


def test_state_payload_size_with_the_tag():
    # 100 bytes with a generated (19-character) run id and 4 followers; at most 114 with the
    # longest run id and tick and seq past 65,535 (MAX_STATE = 128 leaves room)
    s = codec.state_from_vector("r20250101T000000-ab", 3, 29_999, 20_000, np.full(6, np.pi))
    c = Codec("r20250101T000000-ab", SECRET)
    assert len(c.encode(s)) == 100 == codec.state_size(s.run_id, 3, 29_999, 20_000)
    longest = "r" * 24
    s = codec.state_from_vector(longest, 255, 2**32 - 1, 2**32 - 1, np.full(6, np.pi))
    c = Codec(longest, SECRET)
    assert len(c.encode(s)) <= 114 < codec.MAX_STATE
    assert codec.state_size(longest, 255, 2**32 - 1, 2**32 - 1) == len(c.encode(s))


@pytest.mark.parametrize("payload, kind", [
    (b"", "truncated"), (b"\xc1", "truncated"), (b"\xc1" * 40, "garbage"),
    (encode(STATE)[:-20], "truncated"),
    (encode(STATE)[:-1], "truncated"),
    (encode(STATE) + b"\0" * 100, "oversized"),
    (msgpack.packb([1, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0]), "version"),  # v1, no tag
    (seal(msgpack.packb([3, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0])), "version"),
    (encode_body(STATE) + b"\0" * 16, "mac"),                                 # right layout, no key
    (Codec("r1", b"k" * 32).encode(STATE), "mac"),                           # another key
    (encode(STATE)[:40] + bytes([encode(STATE)[40] ^ 1]) + encode(STATE)[41:], "mac"),  # 1 bit flipped
    (seal(msgpack.packb({"a": 1})), "malformed"), (seal(msgpack.packb([2, 1])), "malformed"),
    (seal(msgpack.packb([2, 1, "r1", 2, 7, 3])), "malformed"),                  # no vector (B = 0)
    (seal(msgpack.packb([2, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, 4])), "malformed"),
    (seal(msgpack.packb([2, 1, "r1", -2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0])), "malformed"),
    (seal(msgpack.packb([2, 1, b"r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0],
                        use_bin_type=True)), "malformed"),
    (seal(msgpack.packb([2, 3, "r1", 2, 7, 1, 3])), "malformed"),              # ack flag not bool
    (seal(msgpack.packb([2, 2, "r1", 8, [0, True]])), "malformed"),            # bool broadcaster
    (seal(msgpack.packb([2, 99, "r1"])), "malformed"),                         # unknown type
    (seal(msgpack.packb([2, 6, "r1", 0, {"x": ["<f8", [2], b"\0" * 3]}, [], {}],
                        use_bin_type=True)), "malformed"),
    (seal(msgpack.packb([2, 1, "r1", 2, 7, 3, float("nan"), -1.0, 2.25, 0.0, 1e-3, -4.0])), "nonfinite"),
    (seal(msgpack.packb([2, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, float("inf"), 1e-3, -4.0])), "nonfinite"),
    (seal(msgpack.packb([2, 1, "r2", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0])), "run_id"),
])
def test_bad_payloads_are_rejected_by_kind(payload, kind):
    with pytest.raises(Rejected) as info:
        decode(payload, codec.MAX_STATE)
    assert info.value.kind == kind and isinstance(info.value, CodecError)


def test_key_layout():
    k = Keys("r1")
    assert k.prefix == "zenform/r1"
    assert k.state(3) == "zenform/r1/agent/3/state"
    assert k.ack(3) == "zenform/r1/agent/3/ack"
    assert k.result(3) == "zenform/r1/agent/3/result"
    assert k.grant == "zenform/r1/clock/grant"
    assert k.alive_coordinator == "zenform/r1/alive/coordinator"
    assert k.alive_agent(3) == "zenform/r1/alive/agent/3"
    assert (k.all_acks, k.all_results, k.all_alive_agents) == (
        "zenform/r1/agent/*/ack", "zenform/r1/agent/*/result", "zenform/r1/alive/agent/*")
    assert k.agent_of("zenform/r1/agent/12/ack") == 12
    assert k.agent_of("zenform/r1/alive/agent/4") == 4
    with pytest.raises(ValueError):
        k.agent_of("zenform/r2/agent/1/ack")


def test_every_key_is_under_the_run_prefix():
    k = Keys("r1")
    keys = [k.state(0), k.ack(0), k.result(0), k.grant, k.alive_coordinator, k.alive_agent(0),
            k.all_acks, k.all_results, k.all_alive_agents, k.all_states]
    assert all(key.startswith("zenform/r1/") for key in keys)


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "$x", "r" * 25, "-x", "a b", "a#b", "a?b"])
def test_run_id_is_one_safe_chunk(bad):
    with pytest.raises(ValueError):
        check_run_id(bad)
