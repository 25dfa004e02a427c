"""``codesign status DIR``: summarise a study folder, running or finished."""

from __future__ import annotations

import argparse
import json
import math
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from codesign.fileio import strict_json
from codesign.results.schema import INTERRUPTED_MESSAGE, LEGACY_CONTROLLER, TRIAL_STATES, objective_column, objective_key
from codesign.config import Context
from codesign.config import build
from codesign.errors import UserError
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("status", help="summarise a study's results folder",
                       description="Counts per state and leg count, best objectives, quota fill, the simulation "
                                   "time pruning saved and the last update of a results folder (results/<name>); "
                                   "of a codesign robot-eval folder, its units and levels done and the time left.")
    p.add_argument("directory", metavar="DIR", help="results folder of a study, or of a robot evaluation")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _driver_state(directory: Path) -> str:
    from codesign.study.storage import LOCK_FILE, driver_pid

    pid = driver_pid(directory)
    if pid is None:
        return "not running (stale lock)" if (directory / LOCK_FILE).is_file() else "not running"
    return f"running (pid {pid if pid >= 0 else '?'})"


def _time_left(directory: Path) -> dict[str, Any] | None:
    """The running driver's own latest estimate (``progress.json``), aged to now; None when it wrote none."""
    from codesign.study.progress import PROGRESS_FILE
    from codesign.study.storage import driver_pid

    path = directory / PROGRESS_FILE
    if driver_pid(directory) is None or not path.is_file():
        return None
    try:
        est = json.loads(path.read_text(encoding="utf-8"))
        at = datetime.fromisoformat(str(est["updated"])).astimezone(timezone.utc)
    except (OSError, ValueError, KeyError, TypeError):
        return None  # written by rename, so only a foreign file is unreadable: no estimate rather than a wrong one
    if not isinstance(est, dict):
        return None
    age = max((datetime.now(timezone.utc) - at).total_seconds(), 0.0)
    left = est.get("left_s")
    left = max(float(left) - age, 0.0) if isinstance(left, (int, float)) and math.isfinite(left) else None
    return {"seconds": left, "bound": bool(est.get("bound")), "source": est.get("source"),
            "ledger_rows": est.get("ledger_rows"), "estimated_at": at.isoformat(timespec="seconds"),
            "age_s": round(age, 1)}


def _journal_counts(directory: Path, name: str, problems: list[str]) -> dict[str, int] | None:
    """Live counts from the default journal (the tables may be a few seconds behind)."""
    from codesign.results.folder import journal_trials
    from codesign.results.schema import ATTR_INTERRUPTED

    try:
        found = journal_trials(directory, name)
    except UserError as exc:
        problems.append(str(exc))
        return None
    if found is None:
        return None
    counts = {"COMPLETE": 0, "PRUNED": 0, "FAIL": 0, "RUNNING": 0, "WAITING": 0, "interrupted": 0}
    for t in found[0]:
        counts[t.state.name] = counts.get(t.state.name, 0) + 1
        if t.state.name == "FAIL" and t.user_attrs.get(ATTR_INTERRUPTED):
            counts["interrupted"] += 1
    return counts


def _pareto_size(values) -> int:
    from codesign.analysis.pareto import pareto_mask

    return int(pareto_mask(values).sum())


def _quota_fill(df, quotas: Any, ctx) -> dict[str, Any]:
    """Quota slots taken per leg count and bin, counted by the driver's own rules (:class:`Pruning`)
    over the COMPLETE and RUNNING trials, the reference designs left out as the driver leaves them."""
    from codesign.study.pruning import Pruning
    from codesign.study.spec import PruneSpec

    rules = build(PruneSpec, {"quotas": quotas}, "surrogate.prune", ctx)
    q = rules.quotas
    taken = df[df["state"].isin(["COMPLETE", "RUNNING"])]
    if "reference" in taken.columns:
        taken = taken[taken["reference"].isna()]
    groups = [int(g) for g in sorted(df["n_legs"].dropna().unique())]
    pruning = Pruning(rules, 0.0, groups or [0])
    for number, n_legs, value in zip(taken["trial"], taken["n_legs"], taken[q.metric]):
        if value == value:  # NaN: no surrogate, no slot
            pruning.admit(int(number), f"trial {int(number)}", int(n_legs), {q.metric: float(value)})
    counts = pruning.counts()
    cells = groups if q.by == "n_legs" else [None]
    fill = {("all" if g is None else str(g)): [counts.get((g, b), 0) for b in range(q.bins)] for g in cells}
    return {"per_bin": q.per_bin, "range": list(q.range), "metric": q.metric, "bins": fill}


def _table_counts(df, live: dict[str, int] | None) -> dict[str, Any]:
    """Trial states (the journal's when it was read, else the table's), per leg count, prune reasons
    and the simulation the pruning saved."""
    out: dict[str, Any] = {}
    interrupted = df["error"].eq(INTERRUPTED_MESSAGE).fillna(False).astype(bool)
    table_counts = {s: int((df["state"] == s).sum()) for s in TRIAL_STATES}
    table_counts["interrupted"] = int(interrupted.sum())
    out["states"] = live or table_counts
    out["states_source"] = "journal" if live else "trials.parquet"
    real = df[~interrupted]
    per = real.groupby("n_legs")["state"].value_counts().unstack(fill_value=0)
    out["per_leg_count"] = {int(n): {s: int(row.get(s, 0)) for s in TRIAL_STATES}
                            for n, row in per.iterrows()}
    pruned = real[real["state"] == "PRUNED"]
    from codesign.study.pruning import reason_kind

    reasons = pruned["prune_reason"].fillna("").map(reason_kind)
    out["prune_reasons"] = {str(k): int(v) for k, v in reasons.value_counts().items()}
    complete = df[df["state"] == "COMPLETE"]
    sim = (complete["train_seconds"].fillna(0) + complete["eval_seconds"].fillna(0))
    mean_sim = float(sim.mean()) if len(complete) and complete["train_seconds"].notna().any() else math.nan
    out["simulation_saved"] = {
        "pruned_trials": int(len(pruned)), "mean_train_eval_seconds": mean_sim,
        "seconds": float(len(pruned) * mean_sim) if math.isfinite(mean_sim) else None,
    }
    return out


def _objectives_summary(spec: dict[str, Any], complete) -> dict[str, Any]:
    """The best trial of each objective and the size of the Pareto front of several."""
    out: dict[str, Any] = {}
    objectives = [o for o in spec.get("objectives") or [] if isinstance(o, dict) and isinstance(o.get("metric"), str)]
    best = []
    for obj in objectives:
        col = objective_column(objective_key(obj))
        if col not in complete or complete[col].isna().all():
            continue
        i = complete[col].idxmax() if obj.get("direction") == "maximize" else complete[col].idxmin()
        best.append({"metric": obj["metric"], "task": obj.get("task"), "direction": obj.get("direction"),
                     "value": float(complete.at[i, col]), "trial": int(complete.at[i, "trial"]),
                     "n_legs": int(complete.at[i, "n_legs"])})
    out["best"] = best
    cols = [objective_column(objective_key(o)) for o in objectives]
    if len(objectives) > 1 and len(complete) and all(c in complete for c in cols):
        signs = [-1.0 if o.get("direction") == "maximize" else 1.0 for o in objectives]
        out["pareto_front_size"] = _pareto_size(complete[cols].to_numpy() * signs)
    return out


def _tables_written(meta: dict[str, Any], trials) -> str | None:
    """When the tables were last written, from the folder's own records (not the file times, which a
    copy resets): the later of meta.json's ``updated`` (written with the tables at the end of each
    part) and the last trial the table holds."""
    if trials is None:
        return None
    times = [t.astimezone(timezone.utc) for t in trials["datetime_complete"].dropna()]
    try:
        times.append(datetime.fromisoformat(str(meta.get("updated"))).astimezone(timezone.utc))
    except ValueError:
        pass  # no meta.json (or no time in it): the trials alone
    return max(times).isoformat(timespec="seconds") if times else None


def summarise(directory: Path) -> dict[str, Any]:
    """The folder's summary; ``problems`` lists one line per damaged file that could not be worked
    around, ``notes`` the ones read from the journal instead (see :mod:`codesign.results.folder`)."""
    from codesign.results.folder import read_meta, read_spec
    from codesign.results.reader import ALL, load
    from codesign.results.store import SPEC_FILE, TRIALS_FILE

    if not directory.is_dir():
        raise UserError(f"{directory}: a results folder, got no such folder")
    if not (directory / SPEC_FILE).exists() and not (directory / TRIALS_FILE).exists():
        raise UserError(f"{directory}: a results folder written by codesign run, got no {SPEC_FILE}")
    problems: list[str] = []
    notes: list[str] = []
    spec_path = directory / SPEC_FILE
    try:
        spec = read_spec(directory)
    except UserError as exc:
        problems.append(str(exc))
        spec = {}
    try:
        meta = read_meta(directory)
    except UserError as exc:
        problems.append(str(exc))
        meta = {}
    name = spec.get("name") or meta.get("study_name")
    name = name if isinstance(name, str) else directory.name
    evaluator = meta.get("evaluator") if isinstance(meta.get("evaluator"), dict) else {}
    out: dict[str, Any] = {
        "name": name, "directory": str(directory), "evaluator": evaluator.get("name", "?"),
        "driver": _driver_state(directory), "time_left": _time_left(directory), "n_trials": spec.get("n_trials"),
        "updated": meta.get("updated"),
        "problems": problems, "notes": notes,
    }
    trials_path = directory / TRIALS_FILE
    live = _journal_counts(directory, name, problems) if spec.get("storage") is None else None
    try:
        df, ev = load(directory, ALL, notes=notes.append)  # every controller's rows: one line each below
    except UserError as exc:
        if trials_path.exists() or live is None:
            problems.append(str(exc))
        df = ev = None
    out["tables_updated"] = _tables_written(meta, df)
    if df is None:
        out["states"] = live or {}
        return out
    complete = df[df["state"] == "COMPLETE"]
    out.update(_table_counts(df, live))
    out.update(_objectives_summary(spec, complete))
    surrogate = spec.get("surrogate") if isinstance(spec.get("surrogate"), dict) else {}
    prune = surrogate.get("prune") if isinstance(surrogate.get("prune"), dict) else {}
    quotas = prune.get("quotas")
    if quotas:
        try:
            out["quota_fill"] = _quota_fill(df, quotas, Context(str(spec_path), directory))
        except UserError as exc:
            problems.append(str(exc))
    last = df["datetime_complete"].dropna()
    out["last_trial_told"] = last.max().isoformat() if len(last) else None
    out["training"] = _training_summary(ev)
    try:
        out["audit"] = _audit_summary(directory)
    except UserError as exc:
        problems.append(str(exc))
        out["audit"] = None
    return out


def _environments(rows) -> dict[str, int]:
    """Rows per numerical environment id (``"unrecorded"``: rows written before workers reported theirs)."""
    if "environment" not in rows:
        return {"unrecorded": int(len(rows))}
    counts = rows["environment"].astype("string").fillna("unrecorded").value_counts(sort=False)
    return {str(k): int(v) for k, v in sorted(counts.items())}


def _training_summary(ev) -> dict[str, Any] | None:
    """Compute per body and task as run: equal simulation budgets, wall-clock caps hit, core-seconds."""
    if ev is None or not len(ev):
        return None
    controllers = None
    if "controller" in ev:
        names = ev["controller"].fillna(LEGACY_CONTROLLER)
        controllers = {str(name): {"rows": int(len(g)), "bodies": int(g["trial"].nunique()),
                                   "core_seconds_median": float(g["core_seconds"].median()),
                                   "core_seconds_max": float(g["core_seconds"].max()),
                                   "sim_steps_median": None if g["sim_steps"].isna().all() else float(g["sim_steps"].median()),
                                   "environments": _environments(g)}
                       for name, g in ev.groupby(names, sort=False)}
        ev = ev[ev["train_sim_steps"].notna()]  # the training summary is the CMA-ES rows'
    if "train_sim_steps" not in ev or ev["train_sim_steps"].isna().all():
        return {"protocol": "wall-clock budget (before sim_steps budgets); compute per body not recorded"}
    steps = ev["train_sim_steps"].dropna()
    capped = ev["train_hit_wall_cap"].fillna(False).astype(bool)
    out = {"observation": sorted(ev["observation"].dropna().unique().tolist()),
           "sim_steps_min": int(steps.min()), "sim_steps_max": int(steps.max()),
           "generations": sorted(int(g) for g in ev["train_generations"].dropna().unique()),
           "wall_cap_hit": int(capped.sum()), "wall_cap_trials": sorted(int(t) for t in ev.loc[capped, "trial"]),
           "core_seconds_median": float(ev["core_seconds"].median()), "core_seconds_max": float(ev["core_seconds"].max())}
    if "train_val" in ev:
        gain = ev["train_val"] - ev["train_init_val"]
        out["val_gain_median"] = float(gain.median())
        out["val_improved_fraction"] = float((gain > 0).mean())
    if controllers is not None:
        out["controllers"] = controllers
    return out


def _audit_summary(directory: Path) -> list[dict[str, Any]] | None:
    import pandas as pd

    from codesign.posthoc.audit import SUMMARY_FILE

    path = directory / SUMMARY_FILE
    if not path.is_file():
        return None
    keep = ("task", "n_legs", "bodies", "spearman_long_tracking_error_mps", "median_gap_long_tracking_error_mps",
            "beaten_by_long_tracking_error_mps", "spearman_reseed_tracking_error_mps", "spearman_mpc_tracking_error_mps",
            "spearman_same_episodes_mpc_tracking_error_mps", "beaten_by_mpc_tracking_error_mps",
            "eta_spearman_study_tracking_error_mps", "eta_spearman_mpc_tracking_error_mps")
    from codesign.results.reader import _read

    df = _read(path)
    return [{k: (None if pd.isna(r[k]) else r[k]) for k in keep if k in r} for r in df.to_dict("records")]


def _print(s: dict[str, Any]) -> None:
    from codesign.study.progress import format_duration, time_left_text

    fake = "  [FAKE evaluator: made-up numbers]" if s["evaluator"] == "fake" else ""
    print(f"{s['name']} ({s['directory']}), evaluator {s['evaluator']}{fake}")
    print(f"  driver: {s['driver']}; tables written {s.get('tables_updated') or '-'}; "
          f"last trial told {s.get('last_trial_told') or '-'}")
    left = s.get("time_left")
    if left is not None:
        text = time_left_text(left["seconds"], left["bound"], left["source"], left.get("ledger_rows"),
                              ("about ", "more than "))
        print(f"  time left: {text}; the driver's estimate at {left['estimated_at']}, {left['age_s']:.0f} s ago")
    st = s.get("states") or {}
    finished = st.get("COMPLETE", 0) + st.get("PRUNED", 0) + st.get("FAIL", 0) - st.get("interrupted", 0)
    print(f"  trials: {finished} finished of n_trials {s.get('n_trials')}: COMPLETE {st.get('COMPLETE', 0)}, "
          f"PRUNED {st.get('PRUNED', 0)}, FAIL {st.get('FAIL', 0) - st.get('interrupted', 0)} "
          f"(+{st.get('interrupted', 0)} interrupted and redone), RUNNING {st.get('RUNNING', 0)}"
          + (f", WAITING {st['WAITING']}" if st.get("WAITING") else ""))
    if st.get("RUNNING") and str(s.get("driver", "")).startswith("not running"):
        print(f"  {st['RUNNING']} trials were in flight when the last run stopped: the next run redoes them")
    if "per_leg_count" not in s:
        print("  no trials table yet")
        return
    print("  n_legs  COMPLETE  PRUNED  FAIL  RUNNING")
    for n, row in s["per_leg_count"].items():
        print(f"  {n:>6}  {row['COMPLETE']:>8}  {row['PRUNED']:>6}  {row['FAIL']:>4}  {row['RUNNING']:>7}")
    if s["prune_reasons"]:
        print("  pruned by: " + ", ".join(f"{k} {v}" for k, v in s["prune_reasons"].items()))
    for b in s["best"]:
        task = f" on {b['task']}" if b["task"] else (" (mean over tasks)" if b["metric"] not in ("eta", "n_legs") else "")
        print(f"  best {b['metric']}{task} ({b['direction']}): {b['value']:.4g} (trial {b['trial']}, {b['n_legs']} legs)")
    if "pareto_front_size" in s:
        print(f"  Pareto front: {s['pareto_front_size']} trials")
    saved = s["simulation_saved"]
    if saved["seconds"] is not None:
        print(f"  pruning saved about {format_duration(saved['seconds'])} of simulation "
              f"({saved['pruned_trials']} pruned x {saved['mean_train_eval_seconds']:.1f} s mean train+eval of completed trials)")
    else:
        print(f"  pruning saved: unknown ({saved['pruned_trials']} pruned, no completed trial to time yet)")
    t = s.get("training")
    if t and "sim_steps_min" in t:
        same = "equal for every body" if t["sim_steps_min"] == t["sim_steps_max"] else "NOT equal"
        print(f"  training ({', '.join(t['observation'])} observations): {t['sim_steps_min']}-{t['sim_steps_max']} "
              f"physics steps per body and task ({same}), generations {t['generations']}; core-seconds per body and "
              f"task median {t['core_seconds_median']:.1f}, max {t['core_seconds_max']:.1f}; validation improved "
              f"in {100 * t.get('val_improved_fraction', float('nan')):.0f}% of runs")
        if t["wall_cap_hit"]:
            print(f"  WARNING: {t['wall_cap_hit']} runs hit the wall-clock safety cap (trials {t['wall_cap_trials']}): "
                  f"they trained less than the others")
    elif t:
        print(f"  training: {t['protocol']}")
    for name, c in ((t or {}).get("controllers") or {}).items():
        steps = f", {c['sim_steps_median']:.0f} physics steps" if c["sim_steps_median"] is not None else ""
        print(f"  controller {name}: {c['rows']} rows over {c['bodies']} bodies; per body and task median "
              f"{c['core_seconds_median']:.1f} core-s (max {c['core_seconds_max']:.1f}){steps}; numerical "
              f"environment {', '.join(f'{k} {n}' for k, n in c['environments'].items())} rows")
    if s.get("audit"):
        print("  audit (study score vs retrained at 10x budget / MPC reference, tracking error):")
        for r in s["audit"]:
            def f(key, r=r):
                v = r.get(key)
                return "-" if v is None else f"{v:.2f}"
            print(f"    {r['task']:>11} {r['n_legs']:>4} legs ({r['bodies']} bodies): Spearman 10x "
                  f"{f('spearman_long_tracking_error_mps')}, median gap {f('median_gap_long_tracking_error_mps')} m/s, "
                  f"beaten by 10x {f('beaten_by_long_tracking_error_mps')}, by MPC {f('beaten_by_mpc_tracking_error_mps')}; "
                  f"Spearman with another training seed {f('spearman_reseed_tracking_error_mps')}; "
                  f"Spearman with eta: study {f('eta_spearman_study_tracking_error_mps')}, "
                  f"MPC {f('eta_spearman_mpc_tracking_error_mps')}")
    q = s.get("quota_fill")
    if q:
        print(f"  quota fill ({q['metric']} bins over [{q['range'][0]:g}, {q['range'][1]:g}], {q['per_bin']} per bin):")
        for g, bins in q["bins"].items():
            print(f"    {g:>4}: " + " ".join(f"{b:>3}" for b in bins))


def _robot_eval(directory: Path, as_json: bool) -> int:
    """A ``codesign robot-eval`` folder: its units, levels done, core-seconds and time left."""
    from codesign.posthoc.robot_eval import robot_eval_progress

    s = robot_eval_progress(directory)
    if as_json:
        print(strict_json(s, default=str))
        return 0
    print(f"robot evaluation {s['folder']}: {s['episodes']} episodes a level, seed {s['seed']}")
    for u in s["units"]:
        print(f"  {u['body']}  {u['controller']}  {u['protocol']}: {u['state']} ({u['levels_done']} of {u['levels']} "
              f"levels, {u['core_seconds']:,.0f} core-s)")
    left = s["core_seconds_left"]
    if s["done"] == len(s["units"]):
        tail = "nothing left"
    elif left is None:
        tail = "time left unknown: no level of " + ("its" if s["units_without_estimate"] == 1 else "their") + \
            " controller scored yet"
    else:
        tail = f"about {left / 3600:.1f} core-hours left (each level at the mean core-s of its controller's levels so far, on its protocol where there are any)"
    print(f"{len(s['units'])} units asked: {s['done']} done, {s['in_progress']} in progress, {s['not_started']} not "
          f"started; {s['core_seconds']:,.0f} core-s so far; {tail}")
    return 0


def run(args: argparse.Namespace) -> int:
    from codesign.posthoc.robot_eval import SETTINGS_FILE
    from codesign.results.store import SPEC_FILE, TRIALS_FILE

    directory = Path(args.directory)
    if (directory / SETTINGS_FILE).is_file() and not any((directory / f).exists() for f in (SPEC_FILE, TRIALS_FILE)):
        return _robot_eval(directory, args.json)
    summary = summarise(directory)
    if args.json:
        print(strict_json(summary, default=str))
    else:
        _print(summary)
    for line in summary["notes"]:
        print(f"codesign status: note: {line}", file=sys.stderr)
    for line in summary["problems"]:
        print(f"codesign status: error: {line}", file=sys.stderr)
    # What could be read is shown; a damaged file that nothing could stand in for is still an error.
    return 2 if summary["problems"] else 0
