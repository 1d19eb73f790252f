"""A user's Zenoh configuration (``--zenoh-config FILE``), merged under zenform's own settings.

The file (JSON5, the format of ``zenohd -c``) is read, parsed and checked once, in the
command's process. It reaches the processes that command starts through
``ZENFORM_ZENOH_CONFIG``. zenform's own keys (``OWN_KEYS``: mode, endpoints, scouting,
shared memory) always win, and ``overridden`` names the ones the file also sets. A file
that cannot be used raises ``ZenohConfigError``. docs/multi-host.md, "Secured end to end".
"""

from __future__ import annotations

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


def one_line(text: object) -> str:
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
        raise ZenohConfigError(f"{path}: not JSON5: {one_line(exc)}") from None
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


def user_json5() -> str:
    """The user's configuration to start a session's from (``transport.make_config``): JSON
    text, ``{}`` when there is none."""
    return os.environ.get(ENV) or "{}"
