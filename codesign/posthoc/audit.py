"""Audit a study's scores: does the number a body got measure the body, or the controller's budget?

:func:`run_audit` draws a panel of COMPLETE trials stratified by leg count and isotropy (``size``
bodies per leg count, one per equal-width eta bin of that leg count's range, seeded), and for
each body and audited task computes, on the study's own held-out ``eval`` episodes:

- ``study_*``: the score the study recorded;
- ``long_*``: a policy retrained with ``budget_factor`` times the study's simulation budget (same
  protocol, seed and start), validated ``budget_factor`` times less often (``long_val_every``), so
  it chooses among as many checkpoints as the study's run did: the best of many checks on a few
  validation episodes is worse on fresh ones than the best of a few, which would pass for a
  budget effect;
- ``reseed_*``: a policy retrained with the study's own budget and protocol but another training
  seed (``reseed_train_seed``): how much of a body's score is the luck of one training run;
- ``mpc_*``: the predictive-sampling reference (the registered ``planner-full`` controller), on the
  first ``mpc_episodes`` evaluation episodes, with ``studypol_*`` the study's stored policy on those
  same episodes (so "beaten by the reference" compares like with like); each row records the
  planner it used (``mpc_samples``, ``mpc_horizon_s``, ``mpc_knots``; defaults: planner-full's);
- ``prior_*``: the packaged prior with no training (zero shot, the ``prior`` controller), on all
  the study's episodes;
- ``rule_*``: the hand-written rolling rule (the ``rule`` controller), likewise; both are scored
  through the controller registry and ``evaluate_agent``, as the ``mpc_*`` reference is.

Rows are appended to ``audit.parquet`` body by body, so an interrupted audit resumes where it
stopped; rows written before a reference existed get that reference's columns filled in on the
next run (the other references are not recomputed), and so do rows whose ``long_*`` reference was
made with other validation spacing or whose ``mpc_*`` reference was made with another planner.
:func:`summarize_audit` gives, per task and leg count, the Spearman correlation between the
study's score and each reference (for the MPC also on its own episodes,
``spearman_same_episodes_mpc_<metric>``: the study's policy on those, ``studypol_*``), the median
gap and how often the reference beats the study's controller (for the MPC both on its episodes); :func:`audit_figure` draws it. It also asks whether the study's relation
between isotropy and performance is the body's or the controller's: the Spearman correlation of
eta with each score (``eta_spearman_<source>_<metric>``) and its Theil-Sen slope per unit eta
(``eta_slope_<source>_<metric>``), for the study and for every reference; :func:`eta_figure`
draws the study's scores and the MPC reference's against eta.
"""

from __future__ import annotations

import math
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from codesign.control.base import Controller, evaluate_agent
from codesign.control.registry import make_controller
from codesign.errors import UserError
from codesign.posthoc.agreement import spearman, theil_sen
from codesign.control.policy import SharedLegPolicy
from codesign.control.prior import load_prior
from codesign.results.reader import row_draw
import dataclasses
import json

__all__ = ["AUDIT_FILE", "SUMMARY_FILE", "AuditConfig", "select_panel", "run_audit", "summarize_audit", "write_audit"]

AUDIT_FILE = "audit.parquet"
SUMMARY_FILE = "audit_summary.parquet"
#: What a row records of its planner (its ``mpc_*`` columns' settings).
PLANNER_FIELDS = ("mpc_samples", "mpc_horizon_s", "mpc_knots")
#: Knots of rows written before rows recorded their planner (their key gave plans and horizon only).
_LEGACY_KNOTS = 4
#: The controller that makes the ``mpc_*`` reference, and its defaults.
REFERENCE_PLANNER = "planner-full"
_PLANNER = make_controller(REFERENCE_PLANNER).settings
#: Metrics the audit compares, and whether lower is better.
AUDIT_METRICS = {"tracking_error_mps": True, "relative_distance_error": True, "success_rate": False}


@dataclass(frozen=True)
class AuditConfig:
    """What to audit. ``tasks`` None: the study's locomotion tasks."""

    size: int = 3
    seed: int = 0
    budget_factor: float = 10.0
    mpc_episodes: int = 4
    mpc_samples: int = _PLANNER.samples
    mpc_horizon_s: float = _PLANNER.horizon_s
    mpc_knots: int = _PLANNER.knots
    tasks: tuple[str, ...] | None = None
    leg_counts: tuple[int, ...] | None = None  # None: every leg count of the study

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, int) or self.size < 1:
            raise UserError(f"audit size must be a positive integer, got {self.size!r}")
        if not (isinstance(self.budget_factor, (int, float)) and math.isfinite(self.budget_factor)
                and self.budget_factor >= 1):
            raise UserError(f"audit budget_factor must be a number >= 1, got {self.budget_factor!r}")
        if isinstance(self.mpc_episodes, bool) or not isinstance(self.mpc_episodes, int) or self.mpc_episodes < 0:
            raise UserError(f"audit mpc_episodes must be an integer >= 0, got {self.mpc_episodes!r}")
        if self.mpc_episodes:
            self.planner()  # the planner's settings check samples, horizon and knots

    @classmethod
    def given(cls, **fields) -> "AuditConfig":
        """From settings where None means "not given": an unset planner setting (or ``mpc_episodes``)
        is the default (the reference planner's own)."""
        unset = {k for k in (*PLANNER_FIELDS, "mpc_episodes") if fields.get(k) is None}
        return cls(**{k: v for k, v in fields.items() if k not in unset})

    @classmethod
    def from_spec(cls, section) -> "AuditConfig":
        """From a study spec's ``audit:`` section (:class:`~codesign.study.spec.AuditSpec`, the same fields)."""

        return cls.given(**dataclasses.asdict(section))

    def planner(self) -> Controller:
        """The reference: :data:`REFERENCE_PLANNER` with these settings, seeded with the audit's seed."""
        return make_controller(REFERENCE_PLANNER, samples=self.mpc_samples, horizon_s=self.mpc_horizon_s,
                               knots=self.mpc_knots, seed=self.seed)

    def planner_columns(self) -> dict:
        """What a row records of the planner that made its ``mpc_*`` columns."""
        return dict(zip(PLANNER_FIELDS, (int(self.mpc_samples), float(self.mpc_horizon_s), int(self.mpc_knots))))


def select_panel(evaluations: pd.DataFrame, size: int, seed: int) -> pd.DataFrame:
    """One trial per (leg count, eta bin): ``size`` equal-width bins over each leg count's eta range.

    Args:
      evaluations: one row per trial (and task) with ``trial``, ``n_legs``, ``eta``.

    Returns the chosen rows' ``trial``, ``n_legs``, ``eta``, ``eta_bin``, sorted by leg count and eta.
    """
    per_trial = evaluations.drop_duplicates("trial")[["trial", "n_legs", "eta"]].dropna()
    rng = np.random.default_rng([int(seed), 17])
    rows = []
    for n, group in per_trial.groupby("n_legs", sort=True):
        lo, hi = float(group.eta.min()), float(group.eta.max())
        edges = np.linspace(lo, hi, size + 1)
        bins = np.clip(np.searchsorted(edges, group.eta.to_numpy(), side="right") - 1, 0, size - 1)
        for b in range(size):
            members = group[bins == b].sort_values("trial")
            if len(members):
                pick = members.iloc[int(rng.integers(len(members)))]
                rows.append({"trial": int(pick.trial), "n_legs": int(n), "eta": float(pick.eta), "eta_bin": b})
    return pd.DataFrame(rows, columns=["trial", "n_legs", "eta", "eta_bin"])


def _metrics(summary: dict, prefix: str) -> dict:
    return {f"{prefix}_{m}": float(summary.get(m, math.nan)) for m in AUDIT_METRICS}


def long_val_every(val_every: int, budget_factor: float) -> int:
    """Generations between the long retrain's validation checks: the study's spacing times the factor."""
    return max(1, int(round(val_every * budget_factor)))


def reseed(train_seed: int) -> int:
    """The training seed of the ``reseed`` reference: the next 31-bit seed after the study's."""
    return (int(train_seed) + 1) % 2**31


def run_audit(results_dir: str | os.PathLike, config: AuditConfig | None = None, *,
              progress: Callable[[str], None] | None = None) -> pd.DataFrame:
    """Audit the study in ``results_dir`` (see the module docs); returns and writes ``audit.parquet``."""
    from codesign.study.storage import folder_lock

    root = Path(results_dir)
    # One writer per folder: the audit reads the study's rows for an hour and rewrites its table per body.
    with folder_lock(root):
        return _run_audit(root, config, progress)


def _run_audit(results_dir: Path, config: AuditConfig | None, progress: Callable[[str], None] | None) -> pd.DataFrame:
    from codesign.results.reader import load, sampled, with_designs
    from codesign.study.spec import load_spec

    cfg = config or AuditConfig()
    root = Path(results_dir)
    spec_file = root / "spec.yaml"
    if not spec_file.is_file():
        raise UserError(f"{root}: not a results folder (no spec.yaml)")
    spec = load_spec(spec_file)
    _check_controller(root)
    trials, evaluations = load(root)
    # The panel is drawn from the sampled bodies: reference designs (references:) are not the study's population.
    evaluations = sampled(with_designs(trials, evaluations))[evaluations.columns]
    if evaluations.empty:
        raise UserError(f"{root}: no completed trials to audit")
    tasks = cfg.tasks or tuple(t for t in spec.tasks if t != "stabilization")
    missing = [t for t in tasks if t not in set(evaluations.task.astype(str))]
    if missing:
        raise UserError(f"{root}: the study has no results for task {missing[0]!r}")
    if cfg.leg_counts is not None:
        evaluations = evaluations[evaluations.n_legs.isin(cfg.leg_counts)]
        if evaluations.empty:
            raise UserError(f"{root}: no completed trial has {', '.join(map(str, cfg.leg_counts))} legs")
    panel = select_panel(evaluations, cfg.size, cfg.seed)
    out_path = root / AUDIT_FILE
    done = pd.read_parquet(out_path) if out_path.is_file() else pd.DataFrame()
    key = _config_key(cfg)
    if len(done) and "config" in done:
        done = _upgrade_rows(done)
        done = done[done.config == key]
    rows = done.to_dict("records") if len(done) else []
    have = {(int(r["trial"]), str(r["task"])) for r in rows}
    on_panel = [(p, t) for p in panel.itertuples() for t in tasks]
    todo = [(p, t) for p, t in on_panel if (int(p.trial), t) not in have]
    audit = _Audit(root, cfg, spec, trials, evaluations, out_path, progress)
    audit.refresh(rows, {(int(p.trial), t) for p, t in on_panel})
    audit.run(rows, todo, key)
    df = pd.DataFrame(rows)
    if not todo and not len(df):
        raise UserError(f"{root}: the audit panel is empty")
    return df


class _Audit:
    """One audit's references of the panel's bodies: the ``long`` and ``reseed`` retrains, the prior
    and rule zero-shot, and the planner with the study's stored policy on the planner's episodes."""

    def __init__(self, root: Path, cfg: AuditConfig, spec, trials: pd.DataFrame, evaluations: pd.DataFrame,
                 out_path: Path, progress: Callable[[str], None] | None) -> None:
        self.root, self.cfg, self.spec, self.trials, self.evaluations = root, cfg, spec, trials, evaluations
        self.out_path, self.progress = out_path, progress
        self.base = base = spec.training.train_config(0)
        self.long_steps = int(round(base.sim_steps * cfg.budget_factor))
        self.every = long_val_every(base.val_every, cfg.budget_factor)
        # The zero-shot row is the packaged prior as it ships (a branch would start silent anyway), where
        # one ships for the study's policy; the prior and the rule are their registered controllers.
        arch = SharedLegPolicy(tuple(base.hidden))
        shipped = base.warm_start and load_prior(arch, base.observation) is not None
        self.prior = make_controller("prior", observation=base.observation) if shipped else None
        self.rule = make_controller("rule")

    def _write(self, rows: list[dict]) -> None:
        from codesign.results.store import write_table

        write_table(_to_arrow(pd.DataFrame(rows)), self.out_path)

    @staticmethod
    def zero_shot(controller: Controller, morph, tcfg, episodes: int, eval_seed: int, runner, draw: str) -> dict:
        """A controller that learns nothing, scored on the study's first ``episodes`` episodes (drawn as
        the study row's were: ``draw``)."""
        agent = controller.learn(morph, tcfg, seed=0).agent
        return evaluate_agent(agent, morph, tcfg, episodes=episodes, seed=eval_seed, runner=runner,
                              draw=draw).summary()

    def setting(self, trial: int, task: str):
        """The body, the task's config and the study's row for (trial, task)."""
        from codesign.control.pipeline import task_config
        from codesign.results.reader import morphology_of

        morph = morphology_of(self.trials[self.trials.trial == trial].iloc[0])
        ev_row = self.evaluations[(self.evaluations.trial == trial) & (self.evaluations.task == task)].iloc[0]
        return morph, task_config(task, (self.spec.task_overrides or {}).get(task)), ev_row

    def retrain(self, name: str, morph, tcfg, ev_row, runner) -> dict:
        """The ``long`` (10x budget, study seed) or ``reseed`` (study budget, next seed) reference."""
        from codesign.control.training import evaluate, train

        base = self.base
        if name == "long":
            run_cfg = base.replace(sim_steps=self.long_steps, generations=None, seed=int(ev_row.train_seed),
                                   max_wall_s=None, val_every=self.every)
        else:
            run_cfg = base.replace(seed=reseed(int(ev_row.train_seed)))
        result = train(morph, tcfg, run_cfg, runner=runner)
        summary = evaluate(morph, tcfg, result.params, episodes=int(ev_row.episodes), seed=int(ev_row.eval_seed),
                           draw=row_draw(ev_row), hidden=base.hidden, branch=base.branch, observation=base.observation,
                           runner=runner).summary()
        out = {**_metrics(summary, name), f"{name}_sim_steps": int(result.sim_steps)}
        if name == "long":
            return {**out, "long_generations": result.generations, "long_val_every": self.every}
        return {**out, "reseed_train_seed": run_cfg.seed}

    def mpc_reference(self, trial: int, task: str, morph, tcfg, eval_seed: int, runner, draw: str) -> dict:
        """The planner's scores and the study's stored policy's on the same first ``mpc_episodes`` episodes."""
        from codesign.control.io import load_policy
        from codesign.control.training import evaluate
        from codesign.results.paths import policy_path

        cfg = self.cfg
        agent = cfg.planner().learn(morph, tcfg, seed=cfg.seed).agent
        mpc = evaluate_agent(agent, morph, tcfg, episodes=cfg.mpc_episodes, seed=eval_seed, split="eval", draw=draw)
        out = {**_metrics(mpc.summary(), "mpc"), **cfg.planner_columns()}
        pol_file = policy_path(self.root, trial, task)
        if pol_file.is_file():
            saved = load_policy(pol_file)
            out.update(_metrics(evaluate(morph, tcfg, saved.params, episodes=cfg.mpc_episodes, seed=eval_seed, draw=draw,
                                         hidden=saved.hidden, branch=saved.branch, observation=saved.observation,
                                         runner=runner).summary(), "studypol"))
        else:
            out.update({f"studypol_{m}": math.nan for m in AUDIT_METRICS})
        return out

    def stale_references(self, r: dict) -> list[str]:
        """References an earlier audit's row lacks, or made with other settings."""
        refs = []
        spacing = r.get("long_val_every")
        if spacing is None or not np.isfinite(float(spacing)) or int(spacing) != self.every:
            refs.append("long")
        if not np.isfinite(float(r.get("reseed_tracking_error_mps", math.nan))):
            refs.append("reseed")
        if self.cfg.mpc_episodes and any(_differs(r.get(k), v) for k, v in self.cfg.planner_columns().items()):
            refs.append("mpc")
        return refs

    def refresh(self, rows: list[dict], panel_keys: set[tuple[int, str]]) -> None:
        """Rows from an earlier audit: fill in references they lack or made otherwise; keep the rest."""
        from codesign.sim.runner import EpisodeRunner

        stale = [(r, refs) for r in rows if (int(r["trial"]), str(r["task"])) in panel_keys
                 for refs in [self.stale_references(r)] if refs]
        for k, (r, refs) in enumerate(stale):
            t0 = time.perf_counter()
            morph, tcfg, ev_row = self.setting(int(r["trial"]), str(r["task"]))
            runner = EpisodeRunner(morph)
            for name in refs:
                r.update(self.mpc_reference(int(r["trial"]), str(r["task"]), morph, tcfg, int(r["eval_seed"]), runner,
                                            row_draw(ev_row))
                         if name == "mpc" else self.retrain(name, morph, tcfg, ev_row, runner))
            self._write(rows)
            if self.progress is not None:
                self.progress(f"audit: {' and '.join(refs)} reference for an earlier row {k + 1}/{len(stale)}: trial "
                              f"{r['trial']} {r['task']}: tracking error study {r['study_tracking_error_mps']:.3f}, "
                              + ", ".join(f"{name} {r[f'{name}_tracking_error_mps']:.3f}" for name in refs)
                              + f" m/s ({time.perf_counter() - t0:.0f} s)")

    def run(self, rows: list[dict], todo: list, key: str) -> None:
        """Every reference of each (body, task) still to audit, one row each, written as it finishes."""
        from codesign.sim.runner import EpisodeRunner

        cfg = self.cfg
        t_start = time.perf_counter()
        for k, (p, task) in enumerate(todo):
            t0, c0 = time.perf_counter(), time.process_time()
            morph, tcfg, ev_row = self.setting(int(p.trial), task)
            episodes, eval_seed, draw = int(ev_row.episodes), int(ev_row.eval_seed), row_draw(ev_row)
            runner = EpisodeRunner(morph)
            row = {"trial": int(p.trial), "task": task, "n_legs": int(p.n_legs), "eta": float(p.eta),
                   "eta_bin": int(p.eta_bin), "config": key, "eval_seed": eval_seed, "eval_draw": draw, "eval_episodes": episodes,
                   "study_sim_steps": int(ev_row.get("train_sim_steps", -1)) if pd.notna(ev_row.get("train_sim_steps"))
                   else None}
            row.update({f"study_{m}": float(ev_row[m]) for m in AUDIT_METRICS})
            row.update(self.retrain("long", morph, tcfg, ev_row, runner))
            row.update(self.retrain("reseed", morph, tcfg, ev_row, runner))
            if self.prior is not None:
                row.update(_metrics(self.zero_shot(self.prior, morph, tcfg, episodes, eval_seed, runner, draw), "prior"))
            else:
                row.update({f"prior_{m}": math.nan for m in AUDIT_METRICS})
            row.update(_metrics(self.zero_shot(self.rule, morph, tcfg, episodes, eval_seed, runner, draw), "rule"))
            if cfg.mpc_episodes:
                row.update(self.mpc_reference(int(p.trial), task, morph, tcfg, eval_seed, runner, draw))
            row.update(core_seconds=time.process_time() - c0, wall_seconds=time.perf_counter() - t0)
            rows.append(row)
            self._write(rows)
            if self.progress is not None:
                left = (time.perf_counter() - t_start) / (k + 1) * (len(todo) - k - 1)
                self.progress(f"audit {k + 1}/{len(todo)}: trial {p.trial} ({p.n_legs} legs, eta {p.eta:.2f}) {task}: "
                              f"tracking error study {row['study_tracking_error_mps']:.3f}, {cfg.budget_factor:g}x "
                              f"{row['long_tracking_error_mps']:.3f}, mpc {row.get('mpc_tracking_error_mps', math.nan):.3f} m/s "
                              f"({row['wall_seconds']:.0f} s; about {left / 60:.0f} min left)")


def write_audit(results_dir: str | os.PathLike, config: AuditConfig | None = None, *,
                progress: Callable[[str], None] | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`run_audit`, then its summary (``audit_summary.parquet``); returns (audit, summary).
    The figures are :func:`codesign.analysis.audit_figures.write_audit_figures`'s."""
    from codesign.results.store import write_table

    root = Path(results_dir)
    df = run_audit(root, config, progress=progress)
    summary = summarize_audit(df)
    write_table(_to_arrow(summary), root / SUMMARY_FILE)
    return df, summary


def _check_controller(root: Path) -> None:
    """The audit retrains and re-runs the prior with this installation's controller; it must be the
    one that scored the study (folders from before the record are taken as they are)."""

    from codesign.results.folder import read_meta
    from codesign.study.evaluators import controller_fingerprint

    recorded = (read_meta(root).get("evaluator") or {}).get("controller")
    current = controller_fingerprint()
    if recorded is not None and recorded != current:
        raise UserError(f"{root / 'meta.json'}: evaluator.controller: {json.dumps(current, sort_keys=True)} (this "
                        f"installation), got {json.dumps(recorded, sort_keys=True)}: the study was scored with another "
                        "packaged prior or feature map, so its audit would compare two controllers")


def _config_key(cfg: AuditConfig) -> str:
    """What makes a row's panel and retraining: rows of another key are dropped. The planner is not in
    it: a row made with another planner keeps its retrains and gets only its ``mpc_*`` redone."""
    legs = "all" if cfg.leg_counts is None else "-".join(map(str, sorted(cfg.leg_counts)))
    return f"size={cfg.size},seed={cfg.seed},factor={cfg.budget_factor:g},mpc={cfg.mpc_episodes},legs={legs}"


_OLD_MPC_KEY = re.compile(r",mpc=(\d+)x(\d+)@([0-9.eE+-]+),")


def _upgrade_rows(done: pd.DataFrame) -> pd.DataFrame:
    """Rows written when the key held the planner (``mpc=4x16@0.6``): the key as now, and the planner
    (the only knots then, 4) in the row's own columns."""
    done = done.copy()
    old = done.config.astype(str).map(lambda c: _OLD_MPC_KEY.search(c) is not None).astype(bool)
    if not old.any():
        return done
    for col in PLANNER_FIELDS:
        if col not in done:
            done[col] = np.nan
    parts = done.loc[old, "config"].astype(str).str.extract(_OLD_MPC_KEY)
    done.loc[old, "mpc_samples"] = parts[1].astype(float).to_numpy()
    done.loc[old, "mpc_horizon_s"] = parts[2].astype(float).to_numpy()
    done.loc[old, "mpc_knots"] = float(_LEGACY_KNOTS)
    done.loc[old, "config"] = [_OLD_MPC_KEY.sub(f",mpc={e},", c) for c, e in zip(done.loc[old, "config"], parts[0])]
    return done


def _differs(recorded, wanted) -> bool:
    try:
        return not math.isclose(float(recorded), float(wanted))
    except (TypeError, ValueError):
        return True


def _to_arrow(df: pd.DataFrame):
    import pyarrow as pa

    return pa.Table.from_pandas(df, preserve_index=False)


def summarize_audit(audit: pd.DataFrame) -> pd.DataFrame:
    """Per task and leg count (and ``all``): Spearman between the study's score and each reference,
    median gap (study minus reference; positive: the reference is better for errors) and how
    often the reference beats the study's controller, for every audited metric."""
    rows = []
    groups = [(t, n, g) for (t, n), g in audit.groupby(["task", "n_legs"], sort=True)]
    groups += [(t, "all", g) for t, g in audit.groupby("task", sort=True)]
    for task, n, g in groups:
        row = {"task": task, "n_legs": str(n), "bodies": int(g.trial.nunique())}
        for m, lower in AUDIT_METRICS.items():
            if f"study_{m}" not in g:
                continue
            study = g[f"study_{m}"].to_numpy(float)
            for ref, base in (("long", "study"), ("reseed", "study"), ("mpc", "studypol"), ("prior", "study"),
                              ("rule", "study")):
                col = f"{ref}_{m}"
                if col not in g:
                    continue
                r = g[col].to_numpy(float)
                s = g[f"{base}_{m}"].to_numpy(float) if f"{base}_{m}" in g else study
                row[f"spearman_{ref}_{m}"] = spearman(study, r)
                if base != "study" and f"{base}_{m}" in g:
                    # The MPC plays only the first few episodes: spearman_mpc_* ranks the study's score on
                    # all its episodes against it, this one the study's policy on the MPC's own episodes.
                    row[f"spearman_same_episodes_{ref}_{m}"] = spearman(s, r)
                gap = (s - r) if lower else (r - s)
                ok = np.isfinite(gap)
                row[f"median_gap_{ref}_{m}"] = float(np.median(gap[ok])) if ok.any() else math.nan
                row[f"beaten_by_{ref}_{m}"] = float((gap[ok] > 0).mean()) if ok.any() else math.nan
            eta = g["eta"].to_numpy(float)
            for src in ("study", "long", "reseed", "mpc", "prior", "rule"):
                if f"{src}_{m}" in g:
                    v = g[f"{src}_{m}"].to_numpy(float)
                    row[f"eta_spearman_{src}_{m}"] = spearman(eta, v)
                    row[f"eta_slope_{src}_{m}"] = theil_sen(eta, v)
        rows.append(row)
    return pd.DataFrame(rows)


