"""The results report: one self-contained HTML page per results folder, and across folders.

``crobot-eval`` writes ``report.html`` beside ``metrics.json``; ``crobot-report DIR [DIR ...]``
rebuilds it from the folder's files, or puts several folders' rows on one page:

- ``metrics.json``: the episode records (what the page's numbers are computed from);
- ``run.json``: the run's provenance (command, version, git commit, seeds, backends, engine,
  date, machine, each policy's file, steps and task), written by ``crobot-eval``;
- ``trajectories.json``: the first seed's signals of every row, thinned to at most
  :data:`TRAJECTORY_POINTS` points, for the best and worst rows' trajectories.

The page works offline: no script, style or font from the network; the figures are inline SVG
(matplotlib), the sorting and the scenario filter a few lines of inline JavaScript. Numbers follow
one rule, shared with ``leaderboard.md``: one format per column (:func:`~crobot_gym.evaluation.tables.column_format`), mean and
95% interval over seeds, and a row whose seeds all give the same numbers says "deterministic"
once instead of printing ``± 0`` in every cell.
"""

from __future__ import annotations

import argparse
import html
import io
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from crobot_gym.evaluation.records import REQUIRED, EpisodeRecord
from crobot_gym.evaluation.tables import column_format, force_units, is_deterministic

#: The leaderboard's columns: ``(record key, heading, unit)``; ``None`` for the force unit, which
#: depends on the surface (:func:`crobot_gym.evaluation.tables.force_units`).
COLUMNS = (
    ("cost", "episode cost", ""),
    ("tracking_rms_deg", "tracking error RMS", "deg"),
    ("tracking_max_deg", "tracking error max", "deg"),
    ("force_rms", "force error RMS", None),
    ("force_max", "force error max", None),
    ("torque_rms", "torque RMS", "N m"),
    ("chattering", "chattering", "N m/s"),
    ("compute_us_per_step", "policy time", "µs/step"),
)
#: Metrics drawn as interval plots, per scenario.
INTERVAL_METRICS = ("cost", "tracking_rms_deg", "force_rms")
#: Most points of a stored trajectory (a 5 s episode has 2 500 steps).
TRAJECTORY_POINTS = 500
REPORT = "report.html"


# ----------------------------------------------------------------------------- run files
def provenance(argv, seeds, backends, engine: str, workers: int, policies: dict) -> dict:
    """What ``run.json`` holds: the command, the package version and git commit where known,
    seeds, backends, engine, date, the machine, and each policy's file, steps and task."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        ver = version("crobot-gym")
    except PackageNotFoundError:  # pragma: no cover - a source tree not installed
        ver = None
    rows = {}
    for name, factory in policies.items():
        p = getattr(factory, "provenance", None) or getattr(factory, "shipped", None)  # a file's, or a shipped policy's
        rows[name] = {"kind": "scripted"} if not p else {k: p.get(k) for k in ("kind", "file", "steps", "trained_on")}
    seeds = list(seeds)
    return {
        "command": "crobot-eval " + " ".join(argv),
        "version": ver,
        "git_commit": _git_commit(),
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
        "machine": {"platform": platform.platform(), "python": platform.python_version(), "cpus": os.cpu_count(),
                    "numpy": np.__version__},  # fmt: skip
        "seeds": {"first": seeds[0], "count": len(seeds)} if seeds == list(range(seeds[0], seeds[0] + len(seeds))) else seeds,
        "backends": list(backends),
        "engine": engine,
        "workers": workers,
        "policies": rows,
    }


def _git_commit() -> str | None:
    """The commit of the source tree this package runs from (``+dirty`` with local changes)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / ".git").exists():
        return None
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return None
    return (commit + ("+dirty" if dirty else "")) or None


def trajectories(rollouts: dict) -> dict:
    """``{"controller|scenario|backend": signals}`` of the kept rollouts (one seed each), thinned
    to at most :data:`TRAJECTORY_POINTS` points: time, tracking error [deg], normal force and its
    reference [N], torques [N m]."""
    out = {}
    for (name, scenario, seed, backend), r in rollouts.items():
        step = max(1, math.ceil(len(r.t) / TRAJECTORY_POINTS))
        pick = slice(None, None, step)
        out[f"{name}|{scenario}|{backend}"] = {
            "seed": seed,
            "t": _rounded(r.t[pick]),
            "tracking_error_deg": _rounded(np.degrees(r.tracking_error[pick])),
            "normal_force": _rounded(r.normal_force[pick]),
            "normal_force_d": _rounded(r.normal_force_d[pick]),
            "torques": [_rounded(r.u[pick, j]) for j in range(r.u.shape[1])],
        }
    return out


def _rounded(a) -> list:
    return [float(f"{x:.6g}") if math.isfinite(x) else None for x in np.asarray(a, dtype=float)]


@dataclass
class Run:
    """One results folder: its records, provenance and trajectories (either may be missing)."""

    folder: Path
    records: list[EpisodeRecord]
    provenance: dict = field(default_factory=dict)
    trajectories: dict = field(default_factory=dict)
    label: str = ""


def load_run(folder: str | Path) -> Run:
    """A results folder's files; ``ValueError`` naming what is missing or unreadable."""
    folder = Path(folder)
    path = folder / "metrics.json"
    if not path.is_file():
        raise ValueError(f"{folder} has no metrics.json: give a folder crobot-eval wrote (its --out).")
    parts = {}
    for name in ("metrics.json", "run.json", "trajectories.json"):
        f = folder / name
        if not f.is_file():
            continue
        try:
            parts[name] = json.loads(f.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{f} is not valid JSON ({str(exc)[:80]}).") from None
    records = parts["metrics.json"]
    if not isinstance(records, list) or not records or not all(isinstance(r, dict) and set(REQUIRED) <= set(r) for r in records):
        raise ValueError(f"{path} holds no episode records (each needs {', '.join(sorted(REQUIRED))}).")
    records = [EpisodeRecord.from_dict(r, f"{path}, record {i}") for i, r in enumerate(records)]
    return Run(folder, records, parts.get("run.json") or {}, parts.get("trajectories.json") or {}, folder.name)


# ----------------------------------------------------------------------------- figures
def _svg(fig) -> str:
    """A matplotlib figure as inline SVG markup (text kept as text), closed afterwards."""
    import matplotlib.pyplot as plt

    buf = io.StringIO()
    fig.savefig(buf, format="svg", bbox_inches="tight")
    plt.close(fig)
    text = buf.getvalue()
    return text[text.index("<svg"):]


def _figures_context():
    import matplotlib

    from crobot_gym.plotting import _plt

    _plt()
    return matplotlib.rc_context({"svg.fonttype": "none", "text.parse_math": False, "svg.hashsalt": "crobot-gym"})


def interval_svg(rows: list[dict], metric: str, title: str) -> str:
    """Mean and 95% interval of ``metric`` for each row (one scenario), as SVG."""
    import matplotlib.pyplot as plt

    labels = [r["_label"] for r in rows]
    fig, ax = plt.subplots(figsize=(4.2, 0.28 * len(rows) + 0.8))
    y = np.arange(len(rows))
    means = np.array([r[metric] for r in rows])
    ci = np.array([r.get(f"{metric}_ci95", 0.0) for r in rows])
    ax.errorbar(means, y, xerr=ci, fmt="o", color="#1f4e9c", ecolor="#7a93c4", capsize=3)
    ax.set_yticks(y, labels)
    ax.invert_yaxis()
    if np.all(means > 0) and means.max() / max(means.min(), 1e-300) > 100:
        from crobot_gym.plotting import plain_log_axis

        ax.set_xscale("log")
        plain_log_axis(ax.xaxis)
    ax.set_title(title, fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(axis="x", alpha=0.3)
    return _svg(fig)


def trajectory_svg(best: tuple[str, dict], worst: tuple[str, dict] | None, force_unit: str) -> str:
    """Tracking error, normal force against its reference and torques of the best and worst rows."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(7.0, 6.0), sharex=True)
    for (label, tr), style in zip([best, worst] if worst else [best], ("-", "--")):
        t = tr["t"]
        axes[0].plot(t, tr["tracking_error_deg"], style, label=label)
        axes[1].plot(t, tr["normal_force"], style, label=label)
        for j, u in enumerate(tr["torques"]):
            axes[2].plot(t, u, style, label=f"{label}, joint {j + 1}")
    axes[1].plot(best[1]["t"], best[1]["normal_force_d"], ":", color="black", label="reference")
    axes[0].set_ylabel("tracking error [deg]")
    axes[1].set_ylabel("normal force [N]")
    axes[2].set_ylabel("torque [N m]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper right")
    return _svg(fig)


# ----------------------------------------------------------------------------- the page
_STYLE = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0 auto;padding:0 1rem 2rem;max-width:80rem;color:#1b1b1b}
h1{font-size:1.5rem}h2{font-size:1.2rem;margin-top:2rem}h3{font-size:1rem}
.scroll{overflow-x:auto;max-width:100%}
table{border-collapse:collapse;font-size:.85rem}
th,td{padding:.25rem .5rem;border-bottom:1px solid #ddd;text-align:right;white-space:nowrap}
th[data-type=text],td.text{text-align:left}
thead th{cursor:pointer;background:#f3f5f9;position:sticky;top:0}
thead th[aria-sort=ascending]::after{content:" \\25B2"}thead th[aria-sort=descending]::after{content:" \\25BC"}
tr.hidden{display:none}
.note{color:#555;font-size:.85rem}
svg{max-width:100%;height:auto}
figure{margin:.5rem 0}
.figs{display:flex;flex-wrap:wrap;gap:0 1.5rem}
.figs figure{flex:1 1 20rem;max-width:26rem}
dl.prov{display:grid;grid-template-columns:max-content 1fr;gap:.15rem 1rem;font-size:.85rem}
dl.prov dd{margin:0;overflow-wrap:anywhere}
"""

_SCRIPT = """
(function(){
  document.querySelectorAll('table.sortable').forEach(table=>{
   const body=table.tBodies[0];
   table.querySelectorAll('thead th').forEach((th,i)=>{
    th.addEventListener('click',()=>{
      const up=th.getAttribute('aria-sort')!=='ascending';
      table.querySelectorAll('thead th').forEach(h=>h.removeAttribute('aria-sort'));
      th.setAttribute('aria-sort',up?'ascending':'descending');
      const num=th.dataset.type==='number';
      const rows=Array.from(body.rows);
      rows.sort((a,b)=>{
        const x=a.cells[i].dataset.value, y=b.cells[i].dataset.value;
        const c=num?(parseFloat(x)-parseFloat(y)):x.localeCompare(y);
        return up?c:-c;
      });
      rows.forEach(r=>body.appendChild(r));
    });
   });
  });
  const pick=document.getElementById('scenario-filter');
  if(pick) pick.addEventListener('change',()=>{
    Array.from(document.getElementById('leaderboard').tBodies[0].rows).forEach(r=>r.classList.toggle('hidden',pick.value!=='*'&&r.dataset.scenario!==pick.value));
    document.querySelectorAll('section.scenario').forEach(s=>{s.hidden=pick.value!=='*'&&s.dataset.scenario!==pick.value;});
  });
})();
"""


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _slug(*parts) -> str:
    import hashlib

    return "r" + hashlib.sha256("|".join(map(str, parts)).encode()).hexdigest()[:10]


def _provenance_html(run: Run) -> str:
    p = run.provenance
    if not p:
        return f"<p class=note>{_e(run.folder)}: no run.json (a folder from before crobot-eval wrote it): provenance unknown.</p>"
    seeds = p.get("seeds")
    seeds = f"{seeds['count']} ({seeds['first']} to {seeds['first'] + seeds['count'] - 1})" if isinstance(seeds, dict) else seeds
    m = p.get("machine") or {}
    items = [("folder", run.folder), ("command", p.get("command")), ("crobot-gym", p.get("version")),
             ("git commit", p.get("git_commit") or "unknown"), ("date", p.get("date")), ("seeds", seeds),
             ("backends", ", ".join(p.get("backends") or [])), ("engine", f"{p.get('engine')} ({p.get('workers')} worker(s))"),
             ("machine", f"{m.get('platform')}, {m.get('cpus')} CPUs, Python {m.get('python')}, NumPy {m.get('numpy')}")]  # fmt: skip
    for name, pol in (p.get("policies") or {}).items():
        if pol.get("kind") != "scripted":
            steps = "" if pol.get("steps") is None else f", {pol['steps']} steps"
            items.append((name, f"{pol.get('kind')}: {pol.get('file')}{steps}, trained on {pol.get('trained_on')}"))
    body = "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in items)
    return f"<h3>{_e(run.label)}</h3><dl class=prov>{body}</dl>"


def summarize_runs(runs: list[Run]) -> list[dict]:
    """The rows of every run (summaries per run, scenario, controller and backend), labelled."""
    from crobot_gym.evaluation import summarize

    metrics = [c for c, *_ in COLUMNS]
    rows = []
    for run in runs:
        present = [m for m in metrics if all(m in r for r in run.records)]
        for row in summarize(run.records, present):
            row["_run"], row["_records"] = run, [r for r in run.records if (r["scenario"], r["controller"], r["backend"])
                                                  == (row["scenario"], row["controller"], row["backend"])]  # fmt: skip
            tag = " (off task)" if row.get("off_task") else ""
            row["_label"] = (f"{run.label}: " if len(runs) > 1 else "") + row["controller"] + tag
            row["_id"] = _slug(run.label, row["scenario"], row["controller"], row["backend"])
            rows.append(row)
    return rows


def render(runs: list[Run], title: str = "crobot-gym results") -> str:
    """The report page of one or several runs, as one HTML string."""
    rows = summarize_runs(runs)
    funit = force_units(rows)
    cols = [(k, h, funit if u is None else u) for k, h, u in COLUMNS if any(k in r for r in rows)]
    fmts = {k: column_format([r[k] for r in rows if k in r]) for k, *_ in cols}
    multi = len(runs) > 1
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    head = (["run"] if multi else []) + ["scenario", "backend", "controller", "seeds"]
    ths = "".join(f"<th data-type=text scope=col>{_e(h)}</th>" for h in head)
    ths += "".join(f"<th data-type=number scope=col data-key={_e(k)}>{_e(h)}{f' [{_e(u)}]' if u else ''}</th>" for k, h, u in cols)
    ths += "<th data-type=number scope=col data-key=terminated>terminated</th>"
    trs = []
    for r in rows:
        det = is_deterministic(r, [k for k, *_ in cols])
        seeds = f"{r['n']} (deterministic)" if det else str(r["n"])
        cells = ([f"<td class=text data-value='{_e(r['_run'].label)}'>{_e(r['_run'].label)}</td>"] if multi else [])
        cells += [f"<td class=text data-value='{_e(r['scenario'])}'>{_e(r['scenario'])}</td>",
                  f"<td class=text data-value='{_e(r['backend'])}'>{_e(r['backend'])}</td>",
                  f"<td class=text data-value='{_e(r['controller'])}'><a href='#{r['_id']}'>{_e(r['controller'])}</a>"
                  f"{' (off task)' if r.get('off_task') else ''}</td>",
                  f"<td data-value='{r['n']}'>{_e(seeds)}</td>"]  # fmt: skip
        for k, *_ in cols:
            if k not in r:
                cells.append("<td data-value='Infinity'>n/a</td>")
                continue
            f = fmts[k]
            text = f(r[k]) if det or r["n"] < 2 else f"{f(r[k])} ± {f(r[f'{k}_ci95'])}"
            value = repr(r[k]) if math.isfinite(r[k]) else "Infinity"
            cells.append(f"<td data-value='{value}'>{_e(text)}</td>")
        cells.append(f"<td data-value='{r['terminated']}'>{r['terminated']}</td>")
        trs.append(f"<tr data-scenario='{_e(r['scenario'])}' data-row='{r['_id']}'>" + "".join(cells) + "</tr>")
    options = "<option value='*'>all scenarios</option>" + "".join(f"<option value='{_e(s)}'>{_e(s)}</option>" for s in scenarios)
    spread = "mean ± 95% confidence interval over seeds (Student t)"
    parts = [f"<h1>{_e(title)}</h1>",
             f"<p class=note>Each row: one controller or policy on one scenario and backend, {spread}; "
             "<em>deterministic</em>: every seed gave the same numbers, so no interval. Episode cost: minus the "
             "episode's sum of rewards (lower is better). Click a column to sort; each controller links to its "
             "episodes. Policy time is wall time per call on the machine that ran it: compare it within a run.</p>",
             f"<p><label>Scenario <select id=scenario-filter>{options}</select></label></p>",
             f"<div class=scroll><table id=leaderboard class=sortable><thead><tr>{ths}</tr></thead><tbody>{''.join(trs)}</tbody></table></div>"]  # fmt: skip
    with _figures_context():
        for sc in scenarios:
            srows = sorted([r for r in rows if r["scenario"] == sc], key=lambda r: (r["backend"], r["cost"]))
            figs = ["<div class=figs>" + "".join(f"<figure>{interval_svg(srows, m, f'{sc}: {h}' + (f' [{u}]' if u else ''))}</figure>"
                                                 for m, h, u in cols if m in INTERVAL_METRICS) + "</div>"]  # fmt: skip
            kept = [(r, r["_run"].trajectories.get(f"{r['controller']}|{sc}|{r['backend']}")) for r in srows]
            kept = [(r, t) for r, t in kept if t]
            if kept:
                best, worst = kept[0], kept[-1] if len(kept) > 1 else None
                title_ = f"best ({best[0]['_label']}) and worst ({worst[0]['_label']}) by cost" if worst else best[0]["_label"]
                figs.append(f"<h3>Trajectories, seed {best[1]['seed']}: {_e(title_)}</h3><figure>"
                            + trajectory_svg((best[0]["_label"], best[1]), worst and (worst[0]["_label"], worst[1]), funit)
                            + "</figure>")  # fmt: skip
            else:
                figs.append("<p class=note>No trajectories kept for this scenario (crobot-eval --no-figures keeps none).</p>")
            parts.append(f"<section class=scenario data-scenario='{_e(sc)}'><h2>{_e(sc)}</h2>{''.join(figs)}</section>")
    parts.append("<h2 id=episodes>Episodes</h2>")
    ep_cols = ["seed", "cost", "tracking_rms_deg", "force_rms", "torque_rms", "terminated", "termination"]
    for r in rows:
        body = "".join("<tr>" + "".join(f"<td>{_e(_episode_cell(e, c, fmts))}</td>" for c in ep_cols) + "</tr>"
                       for e in r["_records"])  # fmt: skip
        parts.append(f"<details id='{r['_id']}'><summary>{_e(r['_label'])} on {_e(r['scenario'])} ({_e(r['backend'])}): "
                     f"{len(r['_records'])} episodes</summary><div class=scroll><table><thead><tr>"
                     + "".join(f"<th>{_e(c)}</th>" for c in ep_cols) + f"</tr></thead><tbody>{body}</tbody></table></div></details>")  # fmt: skip
    parts.append("<h2>Provenance</h2>" + "".join(_provenance_html(run) for run in runs))
    return ("<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
            "<meta name=viewport content='width=device-width, initial-scale=1'>"
            f"<title>{_e(title)}</title><style>{_STYLE}</style></head><body>" + "".join(parts)
            + f"<script>{_SCRIPT}</script></body></html>\n")  # fmt: skip


def _inline(text: str) -> str:
    """Markdown's inline marks (code, bold, italics, links) in escaped text, as HTML."""
    import re

    out = _e(text)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    out = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)
    out = re.sub(r"(?<![\w*])\*([^*\s][^*]*)\*(?![\w*])", r"<em>\1</em>", out)
    return re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r"<a href='\2'>\1</a>", out)


def _number(cell: str) -> float | None:
    """The leading number of a table cell (``1.37 [1.31, 1.42]`` -> 1.37), or None."""
    import re

    m = re.match(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?)", cell)
    return float(m.group(1)) if m else None


def markdown_page(title: str, text: str, base: Path, inline_images: bool = True) -> str:
    """A page from the Markdown this project's scripts write (headings, paragraphs, quotes,
    tables, images): every table sortable (a column of numbers sorts as numbers). Every image
    ``![alt](path)`` (relative to ``base``) is inlined as a data URI (one self-contained file), or
    with ``inline_images=False`` linked by its relative path (a page kept beside its figures, as
    docs/rl-study.html is: the repository then holds each figure once). Either works offline."""
    import base64

    parts, lines, i = [], text.splitlines(), 0
    while i < len(lines):
        line = lines[i]
        if line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")), 4)
            parts.append(f"<h{level}>{_inline(line.lstrip('#').strip())}</h{level}>")
        elif line.startswith("|"):
            block = []
            while i < len(lines) and lines[i].startswith("|"):
                block.append([c.strip() for c in lines[i].strip().strip("|").split("|")])
                i += 1
            head, rows = block[0], [r for r in block[2:]]
            numeric = [all(_number(r[j]) is not None for r in rows if j < len(r) and r[j]) and any(j < len(r) and r[j] for r in rows)
                       for j in range(len(head))]  # fmt: skip
            ths = "".join(f"<th data-type={'number' if numeric[j] else 'text'}>{_inline(h)}</th>" for j, h in enumerate(head))
            trs = "".join("<tr>" + "".join(
                f"<td{'' if numeric[j] else ' class=text'} data-value='{_e(_number(c) if numeric[j] else c)}'>{_inline(c)}</td>"
                for j, c in enumerate(r)) + "</tr>" for r in rows)  # fmt: skip
            parts.append(f"<div class=scroll><table class=sortable><thead><tr>{ths}</tr></thead><tbody>{trs}</tbody></table></div>")
            continue
        elif line.startswith("!["):
            alt, _, src = line[2:].partition("](")
            rel = src.rstrip(")").strip()
            if inline_images:
                path = base / rel
                data = base64.b64encode(path.read_bytes()).decode() if path.is_file() else ""
                parts.append(f"<figure><img alt='{_e(alt)}' src='data:image/png;base64,{data}'></figure>")
            else:
                parts.append(f"<figure><img alt='{_e(alt)}' src='{_e(rel)}'></figure>")
        elif line.startswith(">"):
            parts.append(f"<blockquote>{_inline(line.lstrip('> '))}</blockquote>")
        elif line.strip():
            para = [line]
            while i + 1 < len(lines) and lines[i + 1].strip() and not lines[i + 1].startswith(("#", "|", "![", ">")):
                i += 1
                para.append(lines[i])
            parts.append(f"<p>{_inline(' '.join(para))}</p>")
        i += 1
    return ("<!DOCTYPE html><html lang=en><head><meta charset=utf-8>"
            "<meta name=viewport content='width=device-width, initial-scale=1'>"
            f"<title>{_e(title)}</title><style>{_STYLE}img{{max-width:100%;height:auto}}p,blockquote{{overflow-wrap:anywhere}}</style></head><body>"
            + "".join(parts) + f"<script>{_SCRIPT}</script></body></html>\n")  # fmt: skip


def _episode_cell(e: dict, c: str, fmts: dict) -> str:
    v = e.get(c)
    if c in fmts and isinstance(v, int | float) and not isinstance(v, bool):
        return fmts[c](float(v))
    return "" if v is None else str(v)


def write_report(folder: str | Path, out: str | Path | None = None) -> Path:
    """Build ``report.html`` of one results folder (into ``out``, default the folder)."""
    run = load_run(folder)
    path = Path(out) if out else Path(folder) / REPORT
    path.write_text(render([run], f"crobot-gym results: {run.label}"))
    return path


def _check_comparable(runs: list[Run]) -> str | None:
    """Why these runs' rows should not share a page (different scenarios or seeds), or None."""
    def key(run):
        return sorted({r["scenario"] for r in run.records}), sorted({r["seed"] for r in run.records})

    first = key(runs[0])
    for run in runs[1:]:
        sc, seeds = key(run)
        if sc != first[0]:
            return f"{run.folder} ran scenarios {', '.join(sc)[:120]}, {runs[0].folder} ran {', '.join(first[0])[:120]}"
        if seeds != first[1]:
            return f"{run.folder} ran seeds {seeds[:10]}, {runs[0].folder} ran {first[1][:10]}"
    return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="crobot-report", description="Build the HTML results page of crobot-eval results "
                                "folders: one folder (report.html in it, or --out), or several side by side (--out).")
    p.add_argument("folders", nargs="+", metavar="DIR", help="results folders (each holds metrics.json)")
    p.add_argument("--out", help="the page to write (default: DIR/report.html for one folder; needed for several)")
    p.add_argument("--title", help="the page's title")
    p.add_argument("--allow-different", action="store_true",
                   help="put folders whose scenarios or seeds differ on one page (refused without it: their rows would not compare)")
    args = p.parse_args(argv)
    try:
        runs = [load_run(f) for f in args.folders]
        if len(runs) > 1 and not args.out:
            raise ValueError("several folders make one page: give it a name with --out PAGE.html")
        labels = [r.folder.name for r in runs]
        for r in runs:  # two folders of one name get their parent's too
            r.label = f"{r.folder.parent.name}/{r.folder.name}" if labels.count(r.folder.name) > 1 else r.folder.name
        problem = _check_comparable(runs) if len(runs) > 1 else None
        if problem and not args.allow_different:
            raise ValueError(f"{problem}: their rows would not compare; pass --allow-different to show them together anyway.")
        out = Path(args.out) if args.out else runs[0].folder / REPORT
        title = args.title or ("crobot-gym results: " + ", ".join(r.label for r in runs))
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(render(runs, title))
    except (ValueError, OSError) as exc:
        print(f"crobot-report: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} kB): {sum(len(r.records) for r in runs)} episodes of {len(runs)} run(s)")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
