"""Codec and key layout: the wire contract a third-party Zenoh client relies on."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest

from zenform.runtime import codec
from zenform.runtime.codec import Ack, Fault, Grant, Result, State, Stop, decode, encode
from zenform.runtime.errors import CodecError
from zenform.runtime.keys import Keys, check_run_id

STATE = State("r1", 2, 7, 3, (0.5, -1.0, 2.25), (0.0, 1e-3, -4.0))


def test_pinned_bytes():
    # A change here is a wire-format change: bump SCHEMA_VERSION and update the README.
    assert encode(STATE).hex() == (
        "9c0101a27231020703"
        "cb3fe0000000000000cbbff0000000000000cb4002000000000000"
        "cb0000000000000000cb3f50624dd2f1a9fccbc010000000000000")
    assert encode(Grant("r1", 8, (0, 2))).hex() == "950102a2723108920002"
    assert encode(Ack("r1", 2, 7, True, 3)).hex() == "970103a272310207c303"
    assert encode(Stop("r1", False, 9, "x")).hex() == "960104a27231c209a178"


def test_third_party_decoding_is_plain_msgpack():
    items = msgpack.unpackb(encode(STATE))
    assert items == [1, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0]


@pytest.mark.parametrize("msg", [
    STATE, Grant("r1", 0, ()), Grant("r1", 5, (1, 3, 4)), Ack("r1", 0, 9, False, 0),
    Stop("run-x", True, 100, "complete"), Fault("r1", 3, 12, "LockstepTimeout: ..."), codec.WAKE])
def test_round_trip(msg):
    assert decode(encode(msg)) == msg


def test_result_round_trip_keeps_arrays_exactly():
    h = {"x": np.random.default_rng(0).standard_normal((5, 3)), "k": np.arange(4, dtype=np.int32)}
    r = decode(encode(Result("r1", 1, h, (3, 9), {"state_sent": 2, "delivered_from": {"0": 1}})))
    assert r.sender == 1 and r.trigger_ticks == (3, 9) and r.counters["delivered_from"] == {"0": 1}
    for name, a in h.items():
        assert r.history[name].dtype == a.dtype and np.array_equal(r.history[name], a)


def test_state_payload_under_100_bytes():
    longest = "r" * 24
    s = codec.state_from_vector(longest, 255, 2**32 - 1, 2**32 - 1, np.full(6, np.pi))
    assert len(encode(s)) < 100
    assert codec.state_size(longest, 255, 2**32 - 1, 2**32 - 1) == len(encode(s))


@pytest.mark.parametrize("payload", [
    b"", b"\xc1", msgpack.packb({"a": 1}), msgpack.packb([1]),
    msgpack.packb([2, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0]),   # version 2
    msgpack.packb([1, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3]),         # 5 floats
    msgpack.packb([1, 1, "r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, 4]),      # int, not float
    msgpack.packb([1, 1, "r1", -2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0]),  # negative sender
    msgpack.packb([1, 1, b"r1", 2, 7, 3, 0.5, -1.0, 2.25, 0.0, 1e-3, -4.0], use_bin_type=True),
    msgpack.packb([1, 3, "r1", 2, 7, 1, 3]),                                  # ack flag not bool
    msgpack.packb([1, 2, "r1", 8, [0, True]]),                                # bool broadcaster
    msgpack.packb([1, 99, "r1"]),                                             # unknown type
    msgpack.packb([1, 6, "r1", 0, {"x": ["<f8", [2], b"\0" * 3]}, [], {}], use_bin_type=True),
])
def test_malformed_raises_codec_error(payload):
    with pytest.raises(CodecError):
        decode(payload)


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
