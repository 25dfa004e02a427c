"""One self-contained HTML file about a study: provenance, counts, key tables, figures, audit, videos.

Everything is inside the file (figures as base64 PNG, videos as base64 GIF, inline CSS, no
scripts), so it can be mailed or archived and opens offline. :func:`build_report` gathers it from
a results folder: ``meta.json`` and ``spec.yaml`` (versions, seeds, runs and their wall time), the
tables (:func:`~codesign.results.reader.load`), the analysis tables (``analysis/`` when ``codesign
analyze`` wrote it, else computed), the figures of :func:`~codesign.analysis.figures.write_all`,
``audit.parquet`` where there is one, and the best and worst trials replayed from their stored
policies (:mod:`codesign.posthoc.render`) where the study kept them.
"""

from __future__ import annotations

import base64
import html
import math
import os
import tempfile
from collections.abc import Callable
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from codesign.results.schema import TRIAL_STATES
from codesign.sim.metrics import METRICS
from codesign.errors import UserError
from codesign.results.schema import objective_column, objective_key
from codesign.control.render import opengl_available
from codesign.fileio import atomic_write_text
from codesign.posthoc.render import render_trial

__all__ = ["build_report", "write_report"]

_CSS = """
body { font: 14px/1.45 -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1100px;
       padding: 0 1em; color: #222; background: #fff; }
h1 { font-size: 1.7em; margin-bottom: 0.2em; } h2 { margin-top: 2em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 12.5px; }
th, td { border: 1px solid #ddd; padding: 3px 7px; text-align: right; } th { background: #f3f3f3; }
td:first-child, th:first-child { text-align: left; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { color: #555; font-size: 12.5px; }
.videos { display: flex; flex-wrap: wrap; gap: 1.5em; }
.fake { background: #fff3cd; border: 1px solid #e0c060; padding: 0.6em 1em; }
.note { color: #666; } pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 12px; }
"""

_MAX_ROWS = 25


def _e(text: Any) -> str:
    return html.escape(str(text), quote=True)


def _table(df: pd.DataFrame, max_rows: int = _MAX_ROWS) -> str:
    if df is None or df.empty:
        return '<p class="note">(empty)</p>'
    shown = df.head(max_rows)
    # Lists (directions, force limits) would fill the page; their length says enough.
    shown = shown.apply(lambda col: col.map(lambda v: f"[{len(v)} values]" if isinstance(v, (list, np.ndarray)) else v))
    body = shown.to_html(index=False, border=0, na_rep="–", escape=True,
                         float_format=lambda v: f"{v:.4g}")
    more = f'<p class="note">first {max_rows} of {len(df)} rows</p>' if len(df) > max_rows else ""
    return body + more


def _kv(rows: list[tuple[str, Any]]) -> str:
    cells = "".join(f"<tr><th>{_e(k)}</th><td>{_e(v)}</td></tr>" for k, v in rows if v is not None)
    return f"<table>{cells}</table>"


def _data_uri(path: Path, mime: str) -> str:
    return f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}"


def _duration(seconds: float | None) -> str | None:
    if seconds is None or not math.isfinite(seconds):
        return None
    from codesign.study.progress import format_duration

    return f"{format_duration(seconds)} ({seconds:,.0f} s)"


def _objectives(spec: dict) -> list[dict]:
    return [o for o in (spec.get("objectives") or []) if isinstance(o, dict) and o.get("metric")]


def _provenance(results_dir: Path, spec: dict, meta: dict, trials: pd.DataFrame, evaluations: pd.DataFrame) -> str:
    runs = meta.get("runs") or []
    wall = sum(float(r.get("wall_seconds") or 0.0) for r in runs)
    executor = spec.get("executor") or {}
    cpus = float(executor.get("cpus_per_trial") or 1.0) if executor.get("type") == "ray" else 1.0
    worker_s = float(np.nansum(trials["wall_seconds"].to_numpy(dtype=float))) if "wall_seconds" in trials else math.nan
    stated = [float(r["core_seconds"]) for r in runs if isinstance(r.get("core_seconds"), (int, float))]
    core_s = sum(stated) if stated else worker_s * cpus
    core_how = "as the runs recorded" if stated else (
        f"sum of the trials' worker wall time x {cpus:g} CPU(s) per trial ({executor.get('type', '?')} executor)")
    training = spec.get("training") or {}
    evaluation = spec.get("evaluation") or {}
    seeds = [("study seed", spec.get("seed")),
             ("training seed", training.get("seed", "derived per trial") if training.get("seed") is not None
              else "derived per trial from the study seed"),
             ("evaluation seed", evaluation.get("seed") if evaluation.get("seed") is not None
              else "derived from the study seed, the same for every trial")]
    if len(evaluations) and "eval_seed" in evaluations:
        used = sorted(int(s) for s in evaluations["eval_seed"].dropna().unique())
        seeds.append(("eval seeds used", ", ".join(map(str, used[:5])) + (" ..." if len(used) > 5 else "")))
    if len(evaluations) and "train_seed" in evaluations:
        seeds.append(("distinct train seeds used", int(evaluations["train_seed"].nunique())))
    ev = meta.get("evaluator") or {}
    rows = [
        ("study", spec.get("name")), ("results folder", str(results_dir)),
        ("codesign version", meta.get("codesign_version")), ("optuna version", meta.get("optuna_version")),
        ("python", meta.get("python")), ("evaluator", ev.get("name")), ("storage", meta.get("storage")),
        ("spec hash", meta.get("spec_hash")), ("created", meta.get("created")), ("updated", meta.get("updated")),
        ("driver runs", len(runs)), ("wall time (all runs)", _duration(wall) if runs else None),
        ("core-seconds", f"{core_s:,.0f} ({core_how})" if math.isfinite(core_s) else None),
        *seeds,
    ]
    out = _kv(rows)
    if runs:
        out += "<h3>Runs</h3>" + _table(pd.DataFrame(runs))
    return out


def _counts(trials: pd.DataFrame) -> str:
    from codesign.study.pruning import reason_kind

    states = list(TRIAL_STATES)
    per = pd.crosstab(trials["n_legs"], trials["state"].astype(str)).reindex(columns=states, fill_value=0)
    per.columns.name = None
    per = per.reset_index().rename(columns={"n_legs": "legs"})
    out = _table(per, max_rows=100)
    pruned = trials[trials["state"] == "PRUNED"]
    if len(pruned):
        kinds = pruned["prune_reason"].fillna("").map(reason_kind).value_counts()
        out += "<p>pruned by: " + ", ".join(f"{_e(k)} {v}" for k, v in kinds.items()) + "</p>"
    failed = trials[trials["state"] == "FAIL"]["error"].dropna()
    if len(failed):
        out += "<p>failure messages:</p>" + _table(failed.value_counts().rename_axis("error").reset_index(), 10)
    return out


def _ranked(trials: pd.DataFrame, spec: dict) -> tuple[pd.DataFrame, dict | None]:
    """COMPLETE trials best first by the first objective, and that objective."""
    complete = trials[trials["state"] == "COMPLETE"]
    objectives = _objectives(spec)
    for obj in objectives:
        col = objective_column(objective_key(obj))
        if col in complete and complete[col].notna().any():
            asc = obj.get("direction") != "maximize"
            return complete.sort_values(col, ascending=asc, kind="stable", na_position="last"), obj
    return complete, None


def _best_table(trials: pd.DataFrame, spec: dict) -> str:
    ranked, obj = _ranked(trials, spec)
    if obj is None:
        return '<p class="note">no completed trial with an objective value</p>'
    cols = [c for c in ("trial", "n_legs", "morphology", "generator", "eta", "eta_exact") if c in ranked]
    cols += [c for c in ranked.columns if c.startswith("objective_")]
    cols += [c for c in ("train_seconds", "eval_seconds", "wall_seconds") if c in ranked]
    head = f"<p>ranked by {_e(obj['metric'])} ({_e(obj.get('direction', 'minimize'))}); best 10, then worst 5</p>"
    best = ranked[cols].head(10)
    worst = ranked[cols].tail(min(5, max(len(ranked) - 10, 0)))
    return head + _table(pd.concat([best, worst]), max_rows=15)


def _task_summary(evaluations: pd.DataFrame) -> str:
    if evaluations.empty:
        return '<p class="note">no evaluations (no completed trials)</p>'
    metrics = [m for m in METRICS if m in evaluations and evaluations[m].notna().any()]
    agg = evaluations.groupby("task")[metrics].agg(["median", "min", "max"])
    agg.columns = [f"{m} {s}" for m, s in agg.columns]
    agg.insert(0, "trials", evaluations.groupby("task")["trial"].nunique())
    return _table(agg.reset_index())


def _analysis_tables(results_dir: Path, trials: pd.DataFrame, evaluations: pd.DataFrame, notes: list[str]) -> str:
    from codesign.analysis.tables import ANALYSIS_DIR, TABLES, analyze

    folder = results_dir / ANALYSIS_DIR
    tables: dict[str, pd.DataFrame] = {}
    if all((folder / f"{n}.parquet").is_file() for n in TABLES):
        tables = {n: pd.read_parquet(folder / f"{n}.parquet") for n in TABLES}
        source = f"from {ANALYSIS_DIR}/ (codesign analyze)"
    else:
        try:
            result = analyze(trials, evaluations, n_boot=200)
        except UserError as exc:
            return f'<p class="note">analysis not available: {_e(exc)}</p>'
        tables, source = result.tables, "computed for this report (200 bootstrap resamples)"
        notes += result.notes
    out = f'<p class="note">{_e(source)}</p>'
    for name in TABLES:
        out += f"<h3>{_e(name.replace('_', ' '))}</h3>" + _table(tables.get(name))
    return out


def _figures(results_dir: Path, tmp: Path, n_directions: int) -> str:
    from codesign.analysis.figures import FIGURES, write_all

    report = write_all(results_dir, tmp / "figures", formats=("png",), n_directions=n_directions)
    out = ""
    for path in report.written:
        caption = FIGURES.get(path.stem, path.stem)
        out += (f'<figure><img alt="{_e(path.stem)}" src="{_data_uri(path, "image/png")}">'
                f"<figcaption>{_e(caption)}</figcaption></figure>")
    if report.skipped:
        out += "<p class='note'>not drawn: " + "; ".join(f"{_e(n)} ({_e(r)})" for n, r in report.skipped) + "</p>"
    return out or '<p class="note">no figures</p>'


def _audit(results_dir: Path) -> str | None:
    from codesign.posthoc.audit import AUDIT_FILE

    path = results_dir / AUDIT_FILE
    if not path.is_file():
        return None
    audit = pd.read_parquet(path)
    out = ""
    summary_path = results_dir / "audit_summary.parquet"
    if summary_path.is_file():
        out += "<h3>summary</h3>" + _table(pd.read_parquet(summary_path), 40)
    else:
        try:
            from codesign.posthoc.audit import summarize_audit

            out += "<h3>summary</h3>" + _table(summarize_audit(audit), 40)
        except (UserError, KeyError, ValueError) as exc:
            out += f'<p class="note">no audit summary: {_e(exc)}</p>'
    for fig in sorted((results_dir / "figures").glob("audit_*.png")):
        out += f'<figure><img alt="{_e(fig.stem)}" src="{_data_uri(fig, "image/png")}"><figcaption>{_e(fig.stem)}</figcaption></figure>'
    out += f"<h3>{_e(AUDIT_FILE)}</h3>" + _table(audit, 40)
    return out


def _videos(results_dir: Path, trials: pd.DataFrame, spec: dict, tmp: Path, fps: int, size: tuple[int, int],
            progress: Callable[[str], None] | None) -> str:
    from codesign.results.paths import policy_path

    ranked, obj = _ranked(trials, spec)
    if obj is None or ranked.empty:
        return '<p class="note">no completed trial to show</p>'
    tasks = [str(t) for t in (spec.get("tasks") or ["flat"])]
    task = obj.get("task") or tasks[0]
    picks = [("best", ranked.iloc[0])] + ([("worst", ranked.iloc[-1])] if len(ranked) > 1 else [])
    gl = opengl_available()
    out = ""
    for tag, row in picks:
        trial = int(row["trial"])
        value = row[objective_column(objective_key(obj))]
        title = f"{tag}: trial {trial}, {int(row['n_legs'])} legs, {obj['metric']} {value:.4g}, on {task}"
        policy = policy_path(results_dir, trial, task)
        if not policy.is_file():
            out += f'<div><p><b>{_e(title)}</b></p><p class="note">no stored policy ({_e(policy)})</p></div>'
            continue
        if not gl:
            out += f'<div><p><b>{_e(title)}</b></p><p class="note">no OpenGL backend here to render it</p></div>'
            continue
        if progress:
            progress(f"rendering trial {trial} ({tag}) on {task}")
        gif = tmp / f"trial-{trial}.gif"
        shown = render_trial(results_dir, trial, gif, task=task, fps=fps, size=size)
        out += (f'<figure><img alt="trial {trial}" src="{_data_uri(gif, "image/gif")}">'
                f"<figcaption>{_e(title)}; held-out episode 0 of eval seed {shown.seed}</figcaption></figure>")
    return f'<div class="videos">{out}</div>'


def build_report(results_dir: str | os.PathLike, *, videos: bool = True, video_fps: int = 10,
                 video_size: tuple[int, int] = (320, 240), n_directions: int = 2048,
                 progress: Callable[[str], None] | None = None) -> str:
    """The HTML text of the report on the study in ``results_dir`` (see the module docs)."""

    from codesign.results.reader import fake_notice, load
    from codesign.results.folder import read_meta
    from codesign.results.store import SPEC_FILE

    results_dir = Path(results_dir)
    trials, evaluations = load(results_dir)
    spec_path = results_dir / SPEC_FILE
    if not spec_path.is_file():
        raise UserError(f"{results_dir}: a results folder written by codesign run, got no {SPEC_FILE}")
    from codesign.results.folder import read_spec

    spec = read_spec(results_dir)
    spec_text = spec_path.read_text(encoding="utf-8")
    meta = read_meta(results_dir)
    name = spec.get("name") or results_dir.name
    notes: list[str] = []
    with tempfile.TemporaryDirectory(prefix="codesign-report-") as tmp_name:
        tmp = Path(tmp_name)
        if progress:
            progress("drawing the figures")
        figures = _figures(results_dir, tmp, n_directions)
        sections = [
            ("Provenance", _provenance(results_dir, spec, meta, trials, evaluations)),
            ("Trials", _counts(trials)),
            ("Best and worst trials", _best_table(trials, spec)),
            ("Task metrics", _task_summary(evaluations)),
            ("Best and worst bodies, moving",
             _videos(results_dir, trials, spec, tmp, video_fps, video_size, progress) if videos
             else '<p class="note">videos not rendered (--no-videos)</p>'),
            ("Analysis", _analysis_tables(results_dir, trials, evaluations, notes)),
            ("Figures", figures),
        ]
        audit = _audit(results_dir)
        if audit is not None:
            sections.append(("Audit", audit))
    sections.append(("Spec", f"<pre>{_e(spec_text)}</pre>"))
    fake = fake_notice(results_dir)
    made = datetime.now(timezone.utc).isoformat(timespec="seconds")
    body = [f"<h1>{_e(name)}</h1>", f'<p class="note">codesign report, made {_e(made)}</p>']
    if fake:
        body.append(f'<p class="fake">{_e(fake)}</p>')
    links = " · ".join(f'<a href="#{_anchor(t)}">{_e(t)}</a>' for t, _ in sections)
    body.append(f"<nav>{links}</nav>")
    for title, content in sections:
        body.append(f'<h2 id="{_anchor(title)}">{_e(title)}</h2>{content}')
    if notes:
        body.append("<h2>Notes</h2><ul>" + "".join(f"<li>{_e(n)}</li>" for n in notes) + "</ul>")
    return (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{_e(name)}: codesign report</title>'
            f"<style>{_CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def _anchor(title: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in title.lower())


def write_report(results_dir: str | os.PathLike, output: str | os.PathLike, **options) -> Path:
    """Write :func:`build_report` to ``output`` (``.html``) atomically."""

    out = Path(output)
    if out.suffix.lower() not in (".html", ".htm"):
        raise UserError(f"--output: expected an .html file, got {output}")
    text = build_report(results_dir, **options)
    return atomic_write_text(out, text)
