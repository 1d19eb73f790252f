"""Rerun's usage analytics, turned off before rerun is imported (``analytics_off``).

rerun's viewer and SDK send usage analytics unless their config file says no, which is what
``rerun analytics disable`` writes. ``stream``, the module of this room that imports rerun
first, calls ``analytics_off`` before ``import rerun``. So every process of ours that
records, and every viewer it spawns, stays off the network. This module never imports rerun.
"""

from __future__ import annotations

import json
import os
import sys
import uuid
from pathlib import Path


def _analytics_paths() -> tuple[Path, Path]:
    """Where rerun (Rust ``directories::ProjectDirs::from("", "", "rerun")``) keeps its
    analytics config file and pending-event folder."""
    home = Path.home()
    if sys.platform == "darwin":
        base = home / "Library" / "Application Support" / "rerun"
        return base / "analytics.json", base / "analytics"
    if sys.platform == "win32":
        roaming = Path(os.environ.get("APPDATA", home / "AppData" / "Roaming"))
        local = Path(os.environ.get("LOCALAPPDATA", home / "AppData" / "Local"))
        return roaming / "rerun" / "config" / "analytics.json", local / "rerun" / "data" / "analytics"

    def xdg(var: str, default: Path) -> Path:
        value = os.environ.get(var, "")
        return Path(value) if value and os.path.isabs(value) else default

    config = xdg("XDG_CONFIG_HOME", home / ".config") / "rerun" / "analytics.json"
    data = xdg("XDG_DATA_HOME", home / ".local" / "share") / "rerun" / "analytics"
    return config, data


def analytics_off() -> Path | None:
    """Turn rerun's usage analytics off for this process and every process it starts.

    rerun 0.41 has no environment variable that disables analytics (``FORCE_RERUN_ANALYTICS``
    only forces them on, ``CI`` turns them off as a side effect). Its opt-out is the config
    file ``rerun analytics disable`` writes, ``{"analytics_enabled": false, ...}``, read by
    the SDK and the viewer alike; this writes the same file (keeping an existing id) unless
    it already says disabled, and drops ``FORCE_RERUN_ANALYTICS`` from the environment.
    Where the file cannot be written (a read-only home), ``CI=1`` is set instead, which the
    analytics pipeline also honours. Never raises; returns the config path, or None.
    """
    os.environ.pop("FORCE_RERUN_ANALYTICS", None)
    try:
        config_path, data_path = _analytics_paths()
        config: dict = {}
        if config_path.exists():
            try:
                config = json.loads(config_path.read_text())
            except (OSError, ValueError):
                config = {}
            if config.get("analytics_enabled") is False:
                return config_path
        config = {
            "analytics_enabled": False,
            "analytics_id": config.get("analytics_id") or uuid.uuid4().hex,
            "metadata": config.get("metadata") or {},
            "config_file_path": str(config_path),
            "data_dir_path": str(data_path),
        }
        config_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = config_path.with_name(f".{config_path.name}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(config))
        os.replace(tmp, config_path)
        return config_path
    except (OSError, RuntimeError):        # RuntimeError: Path.home() without a home
        os.environ["CI"] = os.environ.get("CI") or "1"
        return None
