"""A run report: one self-contained HTML page for a run directory, a compare or a sweep folder.

The page holds everything it shows: figures are embedded as base64 PNG ``data:`` URIs, the
style sheet is inline, and there is no script, web font, link or remote image of any kind,
so it opens the same offline, from a mail attachment or an archive. Standard library only
(``html.escape``); no template engine.

What it shows, where the folder has it:

- a run directory (``manifest.json``): the resolved scenario, the metrics beside the paper's
  Table 4 (the run's ``controller.law`` picks the column), every other metric, the traffic
  table, and ``figures/*.png`` (redrawn with ``write_figures`` when the folder has none);
- a compare folder (``zenform compare``: ``table4.md``, ``fig7_comparison.png`` and one run
  directory per law): the table, Figure 7 and both runs;
- a sweep folder (``zenform sweep``: ``sweep.md``, ``sweep.csv``, ``sweep.png``): the summary
  table, the plot and every row.
"""

from __future__ import annotations

import base64
import csv
import json
import os
from datetime import datetime, timezone
from html import escape
from pathlib import Path

from zenform.runtime.rundir import RunDirError, atomic_write_bytes

FIGURE_CAPTIONS = {
    "fig2_trajectories.png": "Figure 2: paths of the leader and the followers, the formation at three instants",
    "fig3_errors.png": "Figure 3: formation errors x_i - x_0 - sigma_i per axis",
    "fig4_disturbance_errors.png": "Figure 4: lumped-disturbance estimation errors W - W_hat",
    "fig5_control.png": "Figure 5: control inputs u_i",
    "fig6_triggers.png": "Figure 6: event-triggering instants and intervals",
    "fig7_comparison.png": "Figure 7: formation-error norms, fixed-time law against the finite-time comparator",
    "sweep.png": "The sweep's metrics over the grid",
}

STYLE = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em auto;
       max-width: 1100px; padding: 0 1em; color: #1d1d1f; line-height: 1.4; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; } h2 { margin-top: 1.8em; border-bottom: 1px solid #ccc; }
h3 { margin-top: 1.4em; } .sub { color: #555; margin-top: 0; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.92em; }
th, td { border: 1px solid #d0d0d0; padding: 0.25em 0.6em; text-align: left; vertical-align: top; }
th { background: #f0f2f5; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.hl td { background: #fff8e0; }
code, .mono { font-family: ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; font-size: 0.9em; }
figure { margin: 1em 0 2em; } figure img { max-width: 100%; border: 1px solid #e0e0e0; }
figcaption { color: #444; font-size: 0.9em; margin-top: 0.3em; }
.badge { display: inline-block; padding: 0.05em 0.5em; border-radius: 0.6em; font-size: 0.85em; }
.ok { background: #dff3e3; color: #17692c; } .bad { background: #fbe3e3; color: #8a1c1c; }
nav ul { columns: 2; } .grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(300px, 1fr)); gap: 0 2em; }
details { margin: 0.5em 0 1em; } summary { cursor: pointer; color: #0b57a3; }
"""


# ----------------------------------------------------------------------------- small pieces

def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return json.dumps(v)
    return str(v)


def _cell(v) -> str:
    num = isinstance(v, (int, float)) and not isinstance(v, bool)
    return f'<td class="num">{escape(_fmt(v))}</td>' if num else f"<td>{escape(_fmt(v))}</td>"


def _table(header: list[str], rows: list[list], highlight: set[int] = frozenset()) -> str:
    head = "".join(f"<th>{escape(str(h))}</th>" for h in header)
    body = "".join(f'<tr{" class=hl" if r in highlight else ""}>' + "".join(_cell(v) for v in row) + "</tr>"
                   for r, row in enumerate(rows))
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _kv_table(d: dict) -> str:
    return _table(["key", "value"], [[k, v] for k, v in d.items()])


def _png(path: Path, caption: str | None = None) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    caption = caption or FIGURE_CAPTIONS.get(path.name, path.name)
    return (f'<figure><img alt="{escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{escape(caption)}</figcaption></figure>")


def markdown_table(text: str) -> tuple[list[str], list[list[str]]]:
    """The first pipe table of a markdown text: (header, rows)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip().startswith("|")]
    cells = [[c.strip().replace("\\|", "|") for c in ln.strip("|").split("|")] for ln in lines]
    cells = [c for c in cells if not all(set(x) <= set("-: ") for x in c)]
    return (cells[0], cells[1:]) if cells else ([], [])


def _md_table_html(path: Path) -> str:
    header, rows = markdown_table(path.read_text())
    return _table(header, rows) if header else f"<pre>{escape(path.read_text())}</pre>"


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _anchor(prefix: str, name: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in f"{prefix}-{name}").strip("-").lower()


# ----------------------------------------------------------------------------- sections

def _scenario_html(resolved: dict) -> str:
    top = {k: v for k, v in resolved.items() if not isinstance(v, dict)}
    parts = [_kv_table(top)] if top else []
    tables = [f"<div><h4>[{escape(name)}]</h4>{_kv_table(section)}</div>"
              for name, section in resolved.items() if isinstance(section, dict)]
    parts.append(f'<div class="grid">{"".join(tables)}</div>')
    return "".join(parts)


def _law(manifest: dict) -> str:
    return ((manifest.get("scenario") or {}).get("controller") or {}).get("law") or "fixed_time"


def _table4_html(metrics: dict, law: str) -> str:
    from zenform.cli.sim import PAPER_TABLE4, ROW_NAMES

    col = 1 if law == "finite_time" else 0
    label = "finite-time comparator" if col else "fixed-time law"
    rows = []
    for key, name in ROW_NAMES.items():
        ours, paper = metrics.get(key), PAPER_TABLE4[key][col]
        ratio = ours / paper if isinstance(ours, (int, float)) and paper else None
        rows.append([name, ours, paper, None if ratio is None else float(ratio)])
    return (f"<p>The paper's Table 4, column <b>{escape(label)}</b> (the run's "
            f"<code>controller.law = {escape(law)}</code>).</p>"
            + _table(["metric", "this run", "paper (Table 4)", "this run / paper"], rows))


def _figures(run_dir: Path, manifest: dict) -> tuple[list[Path], str]:
    """The run's figures; redrawn with ``write_figures`` if it has none."""
    folder = run_dir / "figures"
    pngs = sorted(folder.glob("*.png")) if folder.is_dir() else []
    if pngs:
        return pngs, ""
    if not (run_dir / "timeseries.npz").exists():
        return [], "no figures and no timeseries.npz to draw them from"
    from zenform.agents.scenario import scenario_from_dict
    from zenform.runtime.figures import write_figures
    from zenform.runtime.rundir import load_run

    _, result = load_run(run_dir)
    scenario = scenario_from_dict(manifest["scenario"], source=str(run_dir / "manifest.json"))
    try:
        return write_figures(folder, scenario, result), "figures redrawn for this report"
    except OSError:
        import tempfile

        return write_figures(Path(tempfile.mkdtemp(prefix="zenform-figures-")), scenario, result), \
            "figures redrawn for this report (run directory not writable)"


def run_section(run_dir: Path, *, level: int = 2, title: str | None = None) -> tuple[str, list[tuple[str, str]]]:
    """The HTML of one run directory and its table-of-contents entries (anchor, text)."""
    manifest = _read_json(run_dir / "manifest.json")
    if manifest is None:
        raise RunDirError(f"{run_dir}: no readable manifest.json (not a run directory)")
    name = manifest.get("name", run_dir.name)
    a = _anchor("run", run_dir.name)
    h, hs = f"h{level}", f"h{level + 1}"
    toc = [(a, title or f"Run {name} ({manifest.get('engine', '?')})")]
    status = ('<span class="badge ok">complete</span>' if manifest.get("complete")
              else '<span class="badge bad">incomplete</span>')
    info = {"run directory": str(run_dir), "engine": manifest.get("engine"), "seed": manifest.get("seed"),
            "run id": manifest.get("run_id"), "started": manifest.get("started"),
            "finished": manifest.get("finished"), "wall time (s)": manifest.get("wall_time"),
            "command": " ".join(manifest.get("command") or []) or None, "error": manifest.get("error")}
    versions = manifest.get("versions") or {}
    out = [f'<section id="{a}"><{h}>{escape(toc[0][1])} {status}</{h}>',
           _kv_table({k: v for k, v in info.items() if v is not None})]
    if versions:
        out.append("<details><summary>versions</summary>" + _kv_table(versions) + "</details>")

    out.append(f'<{hs} id="{a}-scenario">Scenario (resolved)</{hs}>')
    out.append(_scenario_html(manifest.get("scenario") or {}))

    metrics = _read_json(run_dir / "metrics.json")
    if metrics is not None:
        out.append(f'<{hs} id="{a}-metrics">Metrics beside the paper\'s Table 4</{hs}>')
        out.append(_table4_html(metrics, _law(manifest)))
        out.append("<details><summary>all metrics</summary>" + _kv_table(metrics) + "</details>")
        toc.append((f"{a}-metrics", "metrics"))

    traffic = _read_json(run_dir / "traffic.json")
    if traffic is not None:
        out.append(f'<{hs} id="{a}-traffic">Traffic</{hs}>')
        flat = {k: v for k, v in traffic.items() if not isinstance(v, dict)}
        out.append(_kv_table(flat))
        for key, sub in traffic.items():
            if isinstance(sub, dict):
                out.append(f"<p><b>{escape(key)}</b></p>" + _kv_table(sub))
        toc.append((f"{a}-traffic", "traffic"))

    if manifest.get("complete"):
        pngs, note = _figures(run_dir, manifest)
        out.append(f'<{hs} id="{a}-figures">Figures</{hs}>')
        if note:
            out.append(f"<p>{escape(note)}</p>")
        out.extend(_png(p) for p in pngs)
        toc.append((f"{a}-figures", "figures"))
    out.append("</section>")
    return "".join(out), toc


def compare_section(folder: Path) -> tuple[str, list[tuple[str, str]]]:
    out = ['<section id="compare"><h2>Comparison: fixed-time law against the finite-time comparator</h2>']
    toc = [("compare", "comparison (Table 4, Figure 7)")]
    if (folder / "table4.md").exists():
        out.append("<h3>Table 4, ours beside the paper's</h3>" + _md_table_html(folder / "table4.md"))
    if (folder / "fig7_comparison.png").exists():
        out.append(_png(folder / "fig7_comparison.png"))
    out.append("</section>")
    for sub in _run_dirs(folder):
        html, sub_toc = run_section(sub, title=f"Run {sub.name}")
        out.append(html)
        toc.extend(sub_toc[:1])
    return "".join(out), toc


def sweep_section(folder: Path) -> tuple[str, list[tuple[str, str]]]:
    out = ['<section id="sweep"><h2>Sweep</h2>']
    spec = _read_json(folder / "sweep.json")
    if isinstance(spec, dict):
        out.append(_kv_table({k: spec.get(k) for k in ("scenario", "overrides", "vary", "seeds") if k in spec}))
    if (folder / "sweep.md").exists():
        out.append("<h3>Summary (mean ± spread over seeds)</h3>" + _md_table_html(folder / "sweep.md"))
    if (folder / "sweep.png").exists():
        out.append(_png(folder / "sweep.png"))
    if (folder / "sweep.csv").exists():
        with open(folder / "sweep.csv", newline="") as fh:
            rows = list(csv.reader(fh))
        if rows:
            out.append(f"<details><summary>every run ({len(rows) - 1} rows of sweep.csv)</summary>"
                       + _table(rows[0], rows[1:]) + "</details>")
    out.append("</section>")
    return "".join(out), [("sweep", "sweep")]


def _run_dirs(folder: Path) -> list[Path]:
    runs = [p for p in folder.iterdir() if p.is_dir() and (p / "manifest.json").exists()]
    return sorted(runs, key=lambda p: (p.name != "fixed_time", p.name))      # the proposed law first


# ----------------------------------------------------------------------------- the page

def build_report(folder: str | Path) -> str:
    """The HTML page for a run directory, a compare folder or a sweep folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunDirError(f"{folder}: no such directory")
    is_run = (folder / "manifest.json").exists()
    is_compare = (folder / "table4.md").exists() or (folder / "fig7_comparison.png").exists()
    is_sweep = any((folder / f).exists() for f in ("sweep.md", "sweep.csv", "sweep.png"))
    if not (is_run or is_compare or is_sweep):
        subs = _run_dirs(folder)
        if not subs:
            raise RunDirError(f"{folder}: not a run directory, compare or sweep folder "
                              "(no manifest.json, table4.md or sweep.csv)")
    sections, toc = [], []
    if is_run:
        html, t = run_section(folder)
        sections.append(html)
        toc += t
    if is_compare:
        html, t = compare_section(folder)
        sections.append(html)
        toc += t
    if is_sweep:
        html, t = sweep_section(folder)
        sections.append(html)
        toc += t
    if not (is_run or is_compare or is_sweep):
        for sub in _run_dirs(folder):
            html, t = run_section(sub)
            sections.append(html)
            toc += t[:1]
    kind = "run" if is_run else "comparison" if is_compare else "sweep" if is_sweep else "runs"
    title = f"zenform {kind} report: {folder.name}"
    stamp = datetime.now(timezone.utc).isoformat(timespec="seconds")
    nav = "<nav><ul>" + "".join(f'<li><a href="#{a}">{escape(text)}</a></li>' for a, text in toc) + "</ul></nav>"
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
            f"<title>{escape(title)}</title><style>{STYLE}</style></head><body>"
            f"<h1>{escape(title)}</h1><p class=\"sub\">Distributed event-triggered fixed-time formation "
            f"control (Yue et al., Mathematics 2026, 14(4), 588). Written {escape(stamp)}.</p>"
            + nav + "".join(sections) + "</body></html>\n")


def write_report(folder: str | Path, out: str | Path | None = None) -> Path:
    """Write the page (default ``FOLDER/report.html``) and return its path."""
    folder = Path(folder)
    out = Path(out) if out is not None else folder / "report.html"
    page = build_report(folder)
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out, page.encode("utf-8"))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(out, 0o666 & ~umask)          # a page to share, not a private temp file
    return out
