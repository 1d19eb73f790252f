"""A user's Zenoh configuration (``--zenoh-config FILE``), merged under zenform's own settings.

Every process command takes ``--zenoh-config FILE``: a Zenoh JSON5 configuration (the
format of ``zenohd -c``; for instance the mutual-TLS client files ``deploy/secure`` writes).
The merge, in ``transport.make_config``: the session's configuration starts as the user's
file, then zenform inserts its own keys on top, so these always win:

- ``mode`` (router, client or peer, by the command),
- ``listen/endpoints`` and ``connect/endpoints`` (from ``--listen`` / ``--connect``),
- ``scouting/multicast/enabled`` (false), ``scouting/delay`` (a lone router),
  ``scouting/gossip/enabled`` (false in peer mode), ``connect/timeout_ms`` (-1 for a client),
- ``transport/shared_memory/enabled`` (false).

Everything else comes from the file: ``transport/link/tls`` (certificates, mTLS),
``access_control`` (a router's), ``transport/auth``, timeouts, ``id``, ``metadata``, ...
A key of the list above that the file also sets is overridden (``overridden`` names them;
the CLI warns).

The file is read, parsed (``json5``) and checked by Zenoh once, in the command's process;
the result travels to the processes it spawns (agents, a daemon's agents) in the
environment variable ``ZENFORM_ZENOH_CONFIG`` (as JSON), so every session of the run
opens with it. A file that cannot be read, is not JSON5 or that Zenoh refuses raises
``ZenohConfigError`` with one line naming the file.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

ENV = "ZENFORM_ZENOH_CONFIG"

#: the keys zenform sets on every session (``transport.make_config``): they win over the file
OWN_KEYS = ("mode", "listen/endpoints", "connect/endpoints", "connect/timeout_ms",
            "scouting/multicast/enabled", "scouting/delay", "scouting/gossip/enabled",
            "transport/shared_memory/enabled")


class ZenohConfigError(ValueError):
    """A ``--zenoh-config`` file that cannot be used; the message is one line."""


def _one_line(text: str) -> str:
    """A library message without Rust source locations or line breaks."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(text))
    return " ".join(text.split()).strip(" .")


def load(path: str | Path) -> dict:
    """The configuration in ``path`` as a dict (JSON5: comments, trailing commas, bare keys)."""
    import json5

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ZenohConfigError(f"{path}: {exc.strerror or exc}") from None
    try:
        data = json5.loads(text)
    except ValueError as exc:
        raise ZenohConfigError(f"{path}: not JSON5: {_one_line(exc)}") from None
    if not isinstance(data, dict):
        raise ZenohConfigError(f"{path}: a Zenoh configuration is one JSON5 object {{...}}, "
                               f"got {type(data).__name__}")
    return data


def _get(data: dict, dotted: str):
    node = data
    for part in dotted.split("/"):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node


def overridden(data: dict) -> list[str]:
    """Which of zenform's own keys (``OWN_KEYS``) the user's configuration also sets."""
    return [k for k in OWN_KEYS if _get(data, k) is not None]


def check(data: dict, path: str | Path = "zenoh config") -> None:
    """Have Zenoh parse the merged configuration once (a client's, a router's); one line if not."""
    from zenform.runtime.transport import zenoh_transport as transport

    previous = os.environ.get(ENV)
    os.environ[ENV] = json.dumps(data)
    try:
        for mode in ("client", "router"):
            transport.make_config(mode)
    except Exception as exc:  # zenoh.ZError: an unknown key, a bad value
        raise ZenohConfigError(f"{path}: Zenoh refuses it: {_one_line(exc)}") from None
    finally:
        if previous is None:
            os.environ.pop(ENV, None)
        else:
            os.environ[ENV] = previous


def use(path: str | Path) -> dict:
    """Load and check ``path`` and make it the base of every Zenoh session this process and
    the processes it starts open; returns the configuration."""
    data = load(path)
    check(data, path)
    os.environ[ENV] = json.dumps(data)
    return data


def user_json5() -> str:
    """The user's configuration to start a session's from (``transport.make_config``): JSON
    text, ``{}`` when there is none."""
    return os.environ.get(ENV) or "{}"
