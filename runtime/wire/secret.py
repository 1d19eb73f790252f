"""The run secret: the key of every message's tag (``runtime/wire/codec.py``), made, stored, read."""

from __future__ import annotations

import hashlib

SECRET_SIZE = 32

SECRET_ENV = "ZENFORM_SECRET"


def new_secret() -> bytes:
    """A fresh per-run secret: 32 bytes from the OS's CSPRNG."""
    import secrets
    return secrets.token_bytes(SECRET_SIZE)


def write_secret_file(path, secret: bytes) -> None:
    """Write ``secret`` as hex to a new file readable only by its owner (mode 0600, O_EXCL)."""
    import os
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w") as fh:
        fh.write(secret.hex() + "\n")


def _parse_secret(text: str, where: str) -> bytes:
    try:
        secret = bytes.fromhex(text.strip())
    except ValueError:
        raise ValueError(f"{where}: a run secret is written in hex (64 hex digits)") from None
    if not 16 <= len(secret) <= 64:
        raise ValueError(f"{where}: a run secret is 16 to 64 bytes, got {len(secret)}")
    return secret


def read_secret_file(path) -> bytes:
    """A secret from a file that only its owner may read (like ssh, refuses a group- or
    world-readable file)."""
    import os
    import stat
    st = os.stat(path)
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise ValueError(f"secret file {path}: mode {stat.S_IMODE(st.st_mode):o} lets others read it; "
                         f"chmod 600 {path}")
    with open(path) as fh:
        return _parse_secret(fh.read(), f"secret file {path}")


def secret_from_env(environ=None) -> bytes | None:
    """The secret in ``$ZENFORM_SECRET`` (hex), or None."""
    import os
    value = (os.environ if environ is None else environ).get(SECRET_ENV)
    return None if not value else _parse_secret(value, f"${SECRET_ENV}")


def insecure_secret(run_id: str) -> bytes:
    """The key used when no secret was given (multi-host commands without ``--secret-file``):
    derived from the public run id, so the tag still rejects garbage and other runs' traffic
    but proves nothing about the sender."""
    return hashlib.blake2b(f"zenform-insecure/{run_id}".encode(), digest_size=SECRET_SIZE).digest()
