"""What a run directory holds, as plain tables: the scenario in brief, the metrics, the traffic, the faults.

``zenform show`` prints these tables and the HTML report (``runtime/studies/report.py``) renders the same
ones, so the two never disagree. Every cell is a scalar or a short string: nested parts of
``traffic.json`` (per agent, per link, by plane) become tables of their own, never a dict string.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from zenform.runtime.results.code_hash import CodeHashes, short
from zenform.runtime.results.rundir import RunDirError, partial_summary
from zenform.runtime.results.traffic import read_traffic

# The fault totals in traffic.json (runtime/network/faults.py: summary); with a
# fault record present they are shown apart from the message accounting.
FAULT_KEYS = ("state_messages_dropped", "state_messages_lost", "state_messages_outage",
              "state_messages_delayed", "state_messages_superseded", "state_messages_undelivered",
              "crashed", "faults_per_link")
FAULT_RECORD_KEYS = ("crashed", "faults_per_link")
# Two names for one number in traffic.json: the report and show give it once.
PLAIN_KEYS = frozenset({"port", "ports", "pid", "pids", "run_id", "endpoint"})
DUPLICATE_KEYS = {"ratio_to_periodic": "event_to_periodic_ratio"}


@dataclass(frozen=True)
class Table:
    """A titled table; cells are None, bool, int, float or str."""

    title: str
    header: tuple[str, ...]
    rows: tuple[tuple, ...]


@dataclass(frozen=True)
class Overview:
    """A run directory at a glance (``zenform show``)."""

    path: Path
    complete: bool
    error: str | None
    summary: Table
    metrics: Table | None
    traffic: list[Table] = field(default_factory=list)
    faults: list[Table] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def oriented(table: Table, max_columns: int = 6) -> Table:
    """The table turned a quarter when it is much wider than long (per agent: fields as rows)."""
    n_cols, n_rows = len(table.header), len(table.rows)
    if n_cols <= max_columns or n_cols <= n_rows + 1:
        return table
    cols = list(zip(table.header, *table.rows))
    return Table(table.title, tuple(str(c) for c in cols[0]), tuple(cols[1:]))


def fmt_value(v) -> str:
    """One cell as text: thousands separators on ints, 6 significant digits on floats."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        big = abs(v) >= 1e6 or (abs(v) >= 1e3 and v.is_integer())   # 2,393,155 rather than 2.39316e+06
        return f"{v:,.0f}" if big and abs(v) < 1e15 else f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return ", ".join(fmt_value(x) for x in v) if v else "none"
    if isinstance(v, dict):
        return ", ".join(f"{k} {fmt_value(x)}" for k, x in v.items()) if v else "none"
    return str(v)


def worst_text(worst: list) -> str:
    """The pacing block's ``worst`` ([tick, late s, agent] each) as ``tick 12,345: 1.2 ms late
    (agent 2); ...``: a list of its own, so its numbers' separators read apart from it."""
    return "; ".join(f"tick {fmt_value(int(k))}: {late * 1e3:.3g} ms late (agent {who})"
                     for k, late, who in worst) or "none"


def _cell(v, key: str = ""):
    if key == "worst" and isinstance(v, list) and all(isinstance(w, list) and len(w) == 3 for w in v):
        return worst_text(v)
    if key in PLAIN_KEYS:                     # a port or a pid reads badly as "32,537"
        return ", ".join(map(str, v)) if isinstance(v, (list, tuple)) else None if v is None else str(v)
    return v if v is None or isinstance(v, (bool, int, float, str)) else fmt_value(v)


def read_json(path: Path):
    """A JSON file, or None when it is missing or unreadable."""
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def read_manifest(run_dir: str | Path) -> dict:
    """The manifest of a run directory; RunDirError for anything else."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunDirError(f"{run_dir}: not a run directory (no such directory)")
    manifest = read_json(run_dir / "manifest.json")
    if not isinstance(manifest, dict):
        what = "unreadable" if (run_dir / "manifest.json").exists() else "no"
        raise RunDirError(f"{run_dir}: not a run directory ({what} manifest.json)")
    return manifest


# ----------------------------------------------------------------------------- the summary

def _graph_text(resolved: dict) -> str | None:
    graph = resolved.get("graph") or {}
    parts = [str(graph["type"])] if graph.get("type") else []
    adjacency = graph.get("adjacency")
    if isinstance(adjacency, list):
        links = sum(1 for row in adjacency for a in row if a)
        parts.append(f"{links} directed link{'s' * (links != 1)}")
    leader = graph.get("leader")
    if isinstance(leader, list):
        heard = [i for i, b in enumerate(leader) if b]
        parts.append("leader heard by " + (", ".join(map(str, heard)) or "nobody"))
    return "; ".join(parts) or None


def n_followers(manifest: dict) -> int | None:
    resolved = manifest.get("scenario") or {}
    for section, key in (("graph", "adjacency"), ("followers", "positions"), ("graph", "leader")):
        value = (resolved.get(section) or {}).get(key)
        if isinstance(value, list):
            return len(value)
    n = (resolved.get("graph") or {}).get("n")
    return n if isinstance(n, int) else None


def _time_text(resolved: dict) -> str | None:
    t = resolved.get("time") or {}
    duration, tick = t.get("duration"), t.get("tick")
    if not isinstance(duration, (int, float)) or not isinstance(tick, (int, float)) or tick <= 0:
        return None
    return f"{duration:g} s, tick {tick:g} s ({round(duration / tick):,} ticks)"


def _law_text(resolved: dict) -> str | None:
    c = resolved.get("controller") or {}
    if not c.get("law"):
        return None
    return f"{c['law']} (observer {c['observer']})" if c.get("observer") else str(c["law"])


def _code_rows(code) -> list[tuple[str, str]]:
    """The code hashes a manifest recorded (``code_hash.CodeHashes``), short; none for an older run."""
    c = CodeHashes.from_dict(code)
    if c is None:
        return []
    law = "part of zenform's code" if c.law_source == "zenform" else f"sha256 {short(c.law)}, {c.law_source}"
    return [("zenform code", f"sha256 {short(c.zenform)}"), ("law code", f"{c.law_module} ({law})")]


def summary_table(manifest: dict, run_dir: Path | None = None) -> Table:
    """Name, engine, followers, graph, duration and tick, law, complete or not, wall time."""
    resolved = manifest.get("scenario") or {}
    wall = manifest.get("wall_time")
    complete = bool(manifest.get("complete"))
    rows = [("run directory", str(run_dir) if run_dir is not None else None),
            ("name", manifest.get("name", resolved.get("name"))),
            ("engine", manifest.get("engine")),
            ("seed", manifest.get("seed", resolved.get("seed"))),
            ("followers", n_followers(manifest)),
            ("graph", _graph_text(resolved)),
            ("duration", _time_text(resolved)),
            ("law", _law_text(resolved)),
            *_code_rows(manifest.get("code")),
            ("complete", "yes" if complete else "no (the run did not finish)"),
            ("error", manifest.get("error")),
            ("partial record", partial_summary(manifest)),
            ("wall time", f"{wall:.2f} s" if isinstance(wall, (int, float)) else None)]
    return Table("run", ("field", "value"), tuple((k, v) for k, v in rows if v is not None))


def metrics_table(metrics: dict) -> Table:
    return Table("metrics", ("metric", "value"), tuple((k, _cell(v)) for k, v in metrics.items()))


# ----------------------------------------------------------------------------- traffic and faults

def _row_label(key: str) -> str:
    """What the rows of a nested part are: ``per_agent`` -> agent, ``rejected_by_receiver`` -> receiver."""
    if key == "planes":
        return "plane"
    m = re.search(r"(?:^|_)(?:per|by)_([a-z]+)$", key)
    return m.group(1) if m else ""


def _nested_table(title: str, value) -> Table | None:
    """A dict of dicts (rows by key) or a list of dicts as a table; None if it has no cells."""
    items: list[tuple[str | None, Any]]
    if isinstance(value, dict):
        items = [(str(k), v) for k, v in value.items()]
        label = _row_label(title)
    else:
        items = [(None, v) for v in value]
        label = None
    columns = list(dict.fromkeys(c for _, sub in items for c in sub))
    if not columns:
        return None
    header = ((label,) if label is not None else ()) + tuple(columns)
    rows = tuple(((k,) if label is not None else ()) + tuple(_cell(sub.get(c), c) for c in columns)
                 for k, sub in items)
    return Table(title.replace("_", " "), header, rows)


def _tables(d: dict, title: str) -> list[Table]:
    """Scalars (and lists of scalars) as one key/value table first, then one table per nested part."""
    flat, nested = [], []
    for key, value in d.items():
        rows_of_dicts = (isinstance(value, dict) and value and all(isinstance(v, dict) for v in value.values())
                         or isinstance(value, list) and value and all(isinstance(v, dict) for v in value))
        if rows_of_dicts:
            table = _nested_table(key, value)
            if table is None:
                flat.append((key, "none"))
            else:
                nested.append(table)
        elif isinstance(value, dict) and value:
            nested.append(Table(key.replace("_", " "), ("key", "value"),
                                tuple((str(k), _cell(v, str(k))) for k, v in value.items())))
        else:
            flat.append((key, _cell(value, key)))
    head = [Table(title, ("key", "value"), tuple(flat))] if flat else []
    return head + nested


def _deduplicated(traffic: dict) -> dict:
    return {k: v for k, v in traffic.items()
            if not (k in DUPLICATE_KEYS and DUPLICATE_KEYS[k] in traffic and traffic[DUPLICATE_KEYS[k]] == v)}


def has_fault_record(traffic: dict) -> bool:
    return any(k in traffic for k in FAULT_RECORD_KEYS)


def traffic_tables(traffic: dict) -> list[Table]:
    """traffic.json as tables: by plane first when it has ``planes``, then the totals, then the parts
    (an older file's counts under today's names, ``traffic.read_traffic``)."""
    traffic = _deduplicated(read_traffic(traffic) or {})
    if has_fault_record(traffic):
        traffic = {k: v for k, v in traffic.items() if k not in FAULT_KEYS}
    planes = traffic.pop("planes", None)
    head = []
    if isinstance(planes, dict) and planes:
        table = _nested_table("planes", planes) if all(isinstance(v, dict) for v in planes.values()) else None
        head = [table] if table else _tables(planes, "planes")
    return head + _tables(traffic, "totals")


def fault_tables(traffic: dict) -> list[Table]:
    """The fault totals (drops, delays, crashes, per link) when the run has a fault record."""
    if not has_fault_record(traffic):
        return []
    return _tables({k: traffic[k] for k in FAULT_KEYS if k in traffic}, "totals")


def describe_pacing(p: dict) -> str:
    """The ``pacing`` block of traffic.json (``lockstep.pacing.summarise``) in one line, for
    the CLI summary and ``zenform show``."""
    head = f"pace {p['rate']:g}x ({p['period_s'] * 1e3:.3g} ms a tick, tolerance {p['tolerance_s'] * 1e3:.3g} ms)"
    if not p["late_ticks"]:
        return f"{head}: no late tick of {p['ticks']}"
    more = "+" if p.get("truncated") else ""
    return (f"{head}: {p['late_ticks']}{more} of {p['ticks']} ticks late, largest "
            f"{p['max_late_s'] * 1e3:.3g} ms, mean {p['mean_late_s'] * 1e3:.3g} ms, "
            f"critical agent {p['critical_agent']} (last in tick {p['worst_tick']})")


# ----------------------------------------------------------------------------- the whole directory

def overview(run_dir: str | Path) -> Overview:
    """Everything ``zenform show`` prints, read from a (possibly incomplete) run directory."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    complete = bool(manifest.get("complete"))
    notes = [] if complete else ["the run is incomplete: its results may be missing or partial"]
    metrics = read_json(run_dir / "metrics.json")
    traffic = read_json(run_dir / "traffic.json")
    if not isinstance(metrics, dict):
        notes.append("no metrics.json")
    if not isinstance(traffic, dict):
        notes.append("no traffic.json")
        traffic = {}
    if isinstance(traffic.get("pacing"), dict):         # --pace: the late ticks, never hidden
        notes.append(describe_pacing(traffic["pacing"]))
    return Overview(path=run_dir, complete=complete, error=manifest.get("error"),
                    summary=summary_table(manifest, run_dir),
                    metrics=metrics_table(metrics) if isinstance(metrics, dict) else None,
                    traffic=traffic_tables(traffic), faults=fault_tables(traffic), notes=notes)
