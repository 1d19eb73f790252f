"""``--zenoh-config FILE``: a user's Zenoh JSON5 configuration under zenform's own settings."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from zenform.cli.main import app
from zenform.runtime.transport import zenoh_config
from zenform.runtime.transport import zenoh_transport as transport


@pytest.fixture
def clean_env(monkeypatch):
    """No user configuration now, and none left behind for other tests (an empty value counts
    as none; monkeypatch removes the variable again at the end)."""
    monkeypatch.setenv(zenoh_config.ENV, "")


def test_file_is_the_base_and_zenforms_settings_win(tmp_path, clean_env):
    path = tmp_path / "user.json5"
    path.write_text("""// comments, bare keys and trailing commas: JSON5
    { mode: "peer", metadata: { name: "rig-7", }, listen: { endpoints: ["tcp/0.0.0.0:1"] },
      scouting: { multicast: { enabled: true } }, }""")
    data = transport.use_config(path)
    assert zenoh_config.overridden(data) == ["mode", "listen/endpoints", "scouting/multicast/enabled"]
    conf = transport.make_config("client", connect="tcp/127.0.0.1:7447")
    assert json.loads(conf.get_json("mode")) == "client"                     # zenform's
    assert json.loads(conf.get_json("listen/endpoints")) == []               # zenform's
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False  # zenform's
    assert json.loads(conf.get_json("metadata")) == {"name": "rig-7"}        # the file's


def test_without_a_file_the_config_is_zenforms_alone(clean_env):
    conf = transport.make_config("router", listen="tcp/127.0.0.1:7447")
    assert json.loads(conf.get_json("metadata")) is None
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]


@pytest.mark.parametrize("text, reason", [
    ("{ mode: ", "not JSON5"),
    ("[1, 2]", "one JSON5 object"),
    ("{ no_such_key: 1 }", "Zenoh refuses it: unknown field `no_such_key`"),
])
def test_a_bad_file_is_one_line_and_exit_2(tmp_path, clean_env, text, reason):
    path = tmp_path / "bad.json5"
    path.write_text(text)
    for command in (["router", "--listen", "tcp/127.0.0.1:1"], ["host", "--connect", "tcp/127.0.0.1:1", "--name", "a"],
                    ["agent", "scenarios/paper.toml", "--id", "0", "--run-id", "r1", "--connect", "tcp/127.0.0.1:1"],
                    ["coordinator", "scenarios/paper.toml", "--connect", "tcp/127.0.0.1:1"],
                    ["run", "scenarios/paper.toml"]):
        r = CliRunner().invoke(app, [*command, "--zenoh-config", str(path)])
        assert r.exit_code == 2, (command, r.output)
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"zenform: --zenoh-config {path}: ") and reason in lines[0], \
            (command, r.output)


def test_a_missing_file_names_it(tmp_path, clean_env):
    r = CliRunner().invoke(app, ["router", "--zenoh-config", str(tmp_path / "nope.json5")])
    assert r.exit_code == 2 and "nope.json5: No such file or directory" in r.output


def test_loopback_endpoints_are_distinct_by_the_hundred():
    """A peer mesh of N = 256 under neighbour sync listens on 512 ports: drawn one by one at
    random, some two followers got the same one and the run was lost before tick 0."""
    from zenform.runtime.transport.zenoh_transport import loopback_endpoints, port_of

    eps = loopback_endpoints(600, taken={20000})
    ports = [port_of(e) for e in eps]
    assert len(set(ports)) == 600 and 20000 not in ports
