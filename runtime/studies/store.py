"""The results table of a sweep: a Parquet dataset ``OUT/sweep.parquet/``, one row per point
and seed, written as points finish.

Each finished point is one small file ``<key>.parquet``, written to a hidden temporary name
and renamed into place, so a reader never sees half a file and a point that runs twice (a
worker lost mid-point, the same sweep started again) is one file, once. ``compact`` folds
the point files into ``rows.parquet`` when a sweep stops. The folder's identity (scenario,
``--set`` overrides, varied keys, tolerance, engine) is ``_sweep.json`` beside them: Parquet
readers skip names starting with ``_`` and ``.``. pandas reads the folder as one table
(``pd.read_parquet("OUT/sweep.parquet")``); docs/sweeps.md.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from zenform.runtime.studies.tables import METRIC_COLUMNS

TABLE = "sweep.parquet"
IDENTITY = "_sweep.json"
COMPACT = "rows.parquet"
_INTS = {"triggers_total", "state_messages_dropped", "state_messages_delayed"}


def schema(keys: list[str]) -> pa.Schema:
    """The table's columns: the point key, the varied keys (as given on the command line),
    the seed, status, every metric, the late window, and where and how the point ran."""
    fields = [pa.field("key", pa.string()), *(pa.field(k, pa.string()) for k in keys),
              pa.field("seed", pa.int64()), pa.field("status", pa.string())]
    fields += [pa.field(m, pa.int64() if m in _INTS else pa.float64()) for m in METRIC_COLUMNS]
    fields += [pa.field("late_window", pa.list_(pa.float64())), pa.field("max_refine", pa.int64()),
               pa.field("wall_s", pa.float64()), pa.field("run_dir", pa.string()), pa.field("error", pa.string()),
               pa.field("code_hash", pa.string()), pa.field("law_hash", pa.string())]
    return pa.schema(fields)


def point_key(point: dict) -> str:
    """16 hex digits naming a point (its values and seed) within its sweep folder."""
    text = json.dumps({"values": point["values"], "seed": point["seed"]}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def identity_hash(identity: dict) -> str:
    """8 hex digits naming a sweep's identity (task keys on a shared scheduler)."""
    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()[:8]


def table_dir(out: Path) -> Path:
    return out / TABLE


def read_identity(out: Path) -> dict | None:
    """The identity of the sweep ``out`` holds (None: no table)."""
    path = table_dir(out) / IDENTITY
    return json.loads(path.read_text()) if path.exists() else None


def open_table(out: Path, identity: dict) -> None:
    """Create the table folder and record the sweep's identity."""
    folder = table_dir(out)
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / IDENTITY, json.dumps(identity, indent=2, sort_keys=True).encode())


def write_row(out: Path, row: dict, keys: list[str]) -> None:
    """One finished point into the table (replacing an earlier row of the same key)."""
    table = pa.Table.from_pylist([row], schema=schema(keys))
    _write_parquet(table_dir(out) / f"{row['key']}.parquet", table)


def read_rows(out: Path) -> dict[str, dict]:
    """Every row in the table by key (a point file over the compacted table)."""
    folder = table_dir(out)
    if not folder.is_dir():
        return {}
    files = sorted(folder.glob("*.parquet"), key=lambda p: p.name != COMPACT)   # rows.parquet first
    rows: dict[str, dict] = {}
    for path in files:
        for row in pq.read_table(path).to_pylist():
            rows[row["key"]] = row
    return rows


def compact(out: Path, keys: list[str]) -> int:
    """Fold the point files into ``rows.parquet`` (one row per key); return the row count."""
    folder = table_dir(out)
    rows = read_rows(out)
    points = [p for p in folder.glob("*.parquet") if p.name != COMPACT]
    if not points:
        return len(rows)
    _write_parquet(folder / COMPACT, pa.Table.from_pylist(list(rows.values()), schema=schema(keys)))
    for path in points:
        path.unlink(missing_ok=True)
    return len(rows)


def _write_parquet(path: Path, table: pa.Table) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
