"""Bad input and bad bytes: the decoder lets only ``CodecError`` out whatever it is fed
(hypothesis), secrets are only read from files nobody else can read, and a rejected command
writes nothing."""

from __future__ import annotations

import math
import os
import stat

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from zenform.cli.main import app
from zenform.runtime.errors import CodecError
from zenform.runtime.wire import codec

SECRET = bytes(range(32))
CODEC = codec.Codec("r1", SECRET)
GENUINE = [CODEC.encode(m) for m in (
    codec.State("r1", 2, 7, 3, (0.5, -1.0, 2.25, 0.0, 1e-3, -4.0)), codec.Grant("r1", 8, (0, 2)),
    codec.Ack("r1", 2, 7, True, 3), codec.Stop("r1", False, 9, "x"), codec.Fault("r1", 1, 2, "y"))]
runner = CliRunner()

msgpack_values = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=30)
    | st.binary(max_size=40),
    lambda inner: st.lists(inner, max_size=14)
    | st.dictionaries(st.text(max_size=8) | st.integers(-2**63, 2**64 - 1), inner, max_size=5),
    max_leaves=30)


def _decode(payload: bytes, limit: int = codec.MAX_CONTROL):
    try:
        return CODEC.decode(payload, limit)
    except codec.Rejected as exc:     # the only exception that may escape
        assert isinstance(exc, CodecError) and exc.kind in codec.REJECT_KINDS
        return None


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_are_rejected(payload):
    assert _decode(payload) is None          # a random 16-byte tag never verifies (2**-128)


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(GENUINE), st.data())
def test_mutated_genuine_messages_are_rejected(payload, data):
    kind = data.draw(st.sampled_from(["flip", "cut", "extend", "splice"]))
    b = bytearray(payload)
    if kind == "flip":
        i = data.draw(st.integers(0, len(b) - 1))
        b[i] ^= data.draw(st.integers(1, 255))
    elif kind == "cut":
        b = b[: data.draw(st.integers(0, len(b) - 1))]
    elif kind == "extend":
        b += data.draw(st.binary(min_size=1, max_size=50))
    else:
        i = data.draw(st.integers(0, len(b)))
        b[i:i] = data.draw(st.binary(min_size=1, max_size=8))
    assert _decode(bytes(b)) is None


@settings(max_examples=400, deadline=None)
@given(msgpack_values)
def test_sealed_structures_decode_or_are_rejected(value):
    """Even with a valid tag (a key holder gone wrong), any msgpack structure is either a
    well-formed message of this run with finite values, or rejected."""
    body = msgpack.packb(value, use_bin_type=True)
    for payload in (body + CODEC.tag(body), body):
        msg = _decode(payload, codec.MAX_RESULT)
        if type(msg) is codec.State:
            assert msg.run_id == "r1" and all(math.isfinite(v) for v in msg.values)


@settings(max_examples=200, deadline=None)
@given(st.lists(msgpack_values, min_size=0, max_size=12))
def test_sealed_lists_shaped_like_messages(items):
    value = [codec.SCHEMA_VERSION, items[0] if items else 1, "r1", *items[1:]]
    body = msgpack.packb(value, use_bin_type=True)
    _decode(body + CODEC.tag(body), codec.MAX_RESULT)


def test_secret_file_must_be_private(tmp_path):
    path = tmp_path / "secret"
    codec.write_secret_file(path, SECRET)
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert codec.read_secret_file(path) == SECRET
    with pytest.raises(FileExistsError):              # never overwrites an existing secret
        codec.write_secret_file(path, SECRET)
    os.chmod(path, 0o644)
    with pytest.raises(ValueError, match="chmod 600"):
        codec.read_secret_file(path)
    assert codec.secret_from_env({"ZENFORM_SECRET": SECRET.hex()}) == SECRET
    assert codec.secret_from_env({}) is None
    with pytest.raises(ValueError, match="hex"):
        codec.secret_from_env({"ZENFORM_SECRET": "not hex"})
    with pytest.raises(ValueError):
        codec.Codec("r1", b"short")


def test_cli_refuses_a_readable_secret_file(tmp_path, paper_path):
    path = tmp_path / "secret"
    path.write_text(SECRET.hex())
    os.chmod(path, 0o644)
    r = runner.invoke(app, ["agent", str(paper_path), "--id", "0", "--run-id", "r1", "--connect",
                            "tcp/127.0.0.1:1", "--secret-file", str(path)])
    assert r.exit_code == 2 and "chmod 600" in r.output


@pytest.mark.parametrize("sets", [["controller.k1=-1"], ["no_such.key=1"], ["time.tick=0.0007"],
                                  ["controller.k1=-1", "graph.leader=[0,0,0,0]", "time.duration=-1"]])
@pytest.mark.parametrize("command", ["run", "sim"])
def test_bad_scenario_input_writes_nothing(tmp_path, paper_path, command, sets):
    out = tmp_path / "out"
    args = [command, str(paper_path), "--out", str(out)]
    for s in sets:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert not out.exists()
    if len(sets) > 1:   # every problem at once, each with its key
        for key in ("k1", "leader", "duration"):
            assert key in r.output, r.output
