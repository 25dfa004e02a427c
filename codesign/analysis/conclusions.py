"""The paper's claims we test, each under every controller that scored the bodies, with a verdict.

:func:`conclusions` reads results folders and, for each claim and controller, gives an estimate,
its 95% interval, the bodies it rests on and whether the interval supports the paper's direction:

- **eta against tracking error, success and cost of transport, per leg count** (a redundancy
  study): Spearman's rho with a bootstrap interval (:func:`~codesign.analysis.stats.correlations`);
  the paper's direction is negative for errors and cost, positive for success.
- **12 -> 20 and 20 -> 32 legs at equal eta, flat ground and leg failure**: the difference of
  the fitted curves ``metric ~ cubic(eta) x C(n_legs)`` (OLS, HC3; :func:`~codesign.analysis.models.leg_effects`)
  at :data:`ETA_FIXED`, the centre of the powered study's quota range, fixed in its spec before
  any planner score existed. The paper's direction: more legs, less error.
- the same effects from ``metric ~ cubic(eta) x C(n_legs) + (1 | body)`` fitted to episode-level
  rows (statsmodels MixedLM), where the rows keep each episode's metrics (``per_episode``) or the
  folder's ``episodes.parquet`` has them (``codesign episodes``);
- the same effects with the study's draw of evaluation episodes counted as random
  (:func:`episode_draw_effect`): every body of a study plays the same held-out episodes (one
  ``eval_seed`` per study), so the rows above hold for those episodes; this row asks whether the
  effect would hold on another draw of them. The effect is fitted once per episode index; the
  spread of the K per-episode effects gives the episode draw's standard error, sd / sqrt(K), added
  to the body-level one (in quadrature; the body x episode part is counted in both, so the interval
  is conservative), with a t interval on Satterthwaite's degrees of freedom;
  for rows on per-body draws (``evaluation.draw: per_body``, or a rescore with ``--draw per_body``)
  this row says :data:`NOT_NEEDED`: each body's episodes are a draw of their own, which the
  body-level interval already counts;
- the leg-count effects on payload and terrain too, where a study has those tasks;
- **the advantage shrinks near the extreme** (flat ground and payload): the change of the same
  effect from :data:`ETA_FIXED` to :data:`ETA_HIGH` (and to :data:`ETA_EXTREME` for
  :data:`EXTREME_PAIRS`) in one fit
  (:func:`~codesign.analysis.models.effect_change`); positive (less gain from the extra legs near
  the extreme) is the paper's direction;
- **terrain** (where a study has terrain and flat rows): the leg-count effect on terrain minus flat
  ground's, fitted to each body's paired difference (positive: leg count matters less on terrain),
  and eta's Spearman with terrain success per leg count;
- **the symmetric trend** (a study of symmetric layouts): Spearman's rho between leg count and
  tracking error on flat ground and, where the study ran them, under leg failure (the paper:
  redundancy stays beneficial) and with payloads (the paper: more legs help, as on flat ground);
  the paper's direction is negative. Where the study ran terrain and flat ground on the same
  layouts, Spearman's rho between leg count and each layout's terrain minus flat tracking error:
  positive (the error falls less with leg count on terrain) is the paper's "leg count matters less
  on terrain".

Controllers are compared on the same bodies: by default (``common``) each study's rows are cut
to the (body, task) pairs that every compared controller scored, so a study re-scored only in part
so far is read on that part under both controllers, not on all its bodies under one.

A verdict is ``supports`` when the interval excludes zero on the paper's side, ``contradicts``
on the other side, else ``inconclusive``; :func:`verdicts` combines controllers: holds under both,
only under one, or neither. Nothing here is tuned on these numbers: the claims, the eta point and
the intervals are fixed in code.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pandas as pd

from codesign.errors import UserError
from codesign.results.schema import LEGACY_CONTROLLER
import json
import warnings

#: The two controllers the conclusion table compares by default: the study's trained policy and the planner.
DEFAULT_CONTROLLERS = (LEGACY_CONTROLLER, "planner")

__all__ = ["ETA_FIXED", "ETA_HIGH", "ETA_EXTREME", "EXTREME_PAIRS", "LEG_TASKS", "NEAR_EXTREME_TASKS", "PAIRS", "common_rows", "conclusions", "verdicts", "markdown", "episode_rows", "mixed_effect",
           "episode_draw_effect"]

#: Where the leg-count effects are read: the centre of the powered study's quota range [0.505, 0.845].
ETA_FIXED = 0.675
#: The tasks of the symmetric trend's rows, where a study has them.
SYMMETRIC_TASKS = ("flat", "leg_failure", "payload")
#: "Near the extreme" for the paper's claim that the advantage of more legs shrinks there: the
#: highest eta inside every leg count's range in both redundancy studies (12-leg bodies reach 0.85
#: at most), fixed before any effect there was computed.
ETA_HIGH = 0.80
#: The paper's own upper end of the mid-range ("0.5 <~ eta <~ 0.9"), read for the pairs whose bodies
#: reach it (:data:`EXTREME_PAIRS`: no 12-leg body does); added after ETA_HIGH's rows were first seen.
ETA_EXTREME = 0.90
EXTREME_PAIRS = ((20, 32),)
#: The verdict of the "episodes as a random draw" row of rows on per-body draws (module docs).
NOT_NEEDED = "not needed (per-body draws)"
#: A mixed model whose fixed effects the bodies do not determine (a singular fit): no estimate.
NOT_ESTIMABLE = "not estimable (singular fit)"
#: Tasks whose leg-count effects at ETA_FIXED the table reads, where a study has them.
LEG_TASKS = ("flat", "leg_failure", "payload", "terrain")
#: Tasks of the paper's "more legs help in the mid-range, less near the extreme" (flat and payload).
NEAR_EXTREME_TASKS = ("flat", "payload")
PAIRS = ((12, 20), (20, 32))
#: The paper's sign for each metric's association with eta (or with leg count).
_SIGN = {"tracking_error_mps": -1, "relative_distance_error": -1, "cot": -1, "success_rate": +1}
_COLUMNS = ["claim", "study", "task", "metric", "controller", "estimate", "lo", "hi", "n", "verdict", "command"]


def _verdict(lo: float, hi: float, sign: int) -> str:
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "no data"
    if sign * lo > 0 and sign * hi > 0:
        return "supports"
    if sign * lo < 0 and sign * hi < 0:
        return "contradicts"
    return "inconclusive"


def episode_rows(evaluations: pd.DataFrame, metric: str = "tracking_error_mps",
                 replayed: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per held-out episode (``trial``, ``task``, ``n_legs``, ``eta``, ``episode``: its index
    in the study's evaluation stream, ``metric``): from the
    ``per_episode`` record of rows that keep one, else from ``replayed`` (``episodes.parquet``:
    the row's controller's stored artefact replayed on the same episodes, ``codesign episodes``)."""

    out = []
    columns = ["trial", "task", "n_legs", "eta", "episode", metric]
    by_key = {}
    if replayed is not None and len(replayed) and metric in replayed:
        for (t, k, c), g in replayed.groupby(["trial", "task", "controller"], sort=False):
            by_key[(int(t), str(k), str(c))] = g.sort_values("episode")[metric].to_numpy(dtype=float, na_value=np.nan)
    for r in evaluations.itertuples():
        text = getattr(r, "controller_record", None)
        values = (json.loads(text).get("per_episode") or {}).get(metric) if isinstance(text, str) else None
        if values is None:
            values = by_key.get((int(r.trial), str(r.task), str(getattr(r, "controller", ""))))
        for i, v in enumerate(values if values is not None else ()):
            if v is not None and np.isfinite(v):
                out.append({"trial": int(r.trial), "task": r.task, "n_legs": int(r.n_legs), "eta": float(r.eta),
                            "episode": i, metric: float(v)})
    return pd.DataFrame(out, columns=columns)


def mixed_effect(episodes: pd.DataFrame, metric: str, a: int, b: int, eta: float = ETA_FIXED,
                 confidence: float = 0.95) -> dict:
    """The ``a -> b`` legs effect at ``eta`` from ``metric ~ cubic(eta) x C(n_legs) + (1 | body)`` on
    episode-level rows (statsmodels MixedLM, REML): estimate, interval (normal), bodies."""

    import patsy
    from scipy.stats import norm
    from statsmodels.regression.mixed_linear_model import MixedLM
    from statsmodels.tools.sm_exceptions import ConvergenceWarning, SingularMatrixWarning

    sub = episodes[episodes.n_legs.isin([a, b])].copy()
    bodies = sub.groupby("n_legs").trial.nunique()
    if len(bodies) < 2 or bodies.min() < 8:
        return {"effect": math.nan, "lo": math.nan, "hi": math.nan, "n": int(sub.trial.nunique())}
    sub["x"] = sub.eta - eta  # centred at the point read, for a well-conditioned cubic
    sub["g"] = sub.n_legs.astype(int)
    sub["y"] = sub[metric]
    y, design = patsy.dmatrices("y ~ (x + I(x ** 2) + I(x ** 3)) * C(g)", sub, return_type="dataframe")
    info = design.design_info
    singular = {"effect": math.nan, "lo": math.nan, "hi": math.nan, "n": int(sub.trial.nunique()), "singular": True}
    if np.linalg.matrix_rank(design.to_numpy()) < design.shape[1]:
        return singular  # the bodies' etas do not pin the cubic (too few distinct values in a leg count)
    with warnings.catch_warnings():
        # A body variance at its boundary (zero) is a fit, not an error: the fixed effects stand.
        warnings.simplefilter("ignore", ConvergenceWarning)
        warnings.simplefilter("ignore", SingularMatrixWarning)
        try:
            res = MixedLM(y.to_numpy()[:, 0], design.to_numpy(), groups=sub["trial"].to_numpy()).fit(reml=True)
        except np.linalg.LinAlgError:  # a full-rank design whose fit still went singular
            return singular
    rows = [np.asarray(patsy.build_design_matrices([info], pd.DataFrame({"x": [0.0], "g": [k]}))[0])[0] for k in (a, b)]
    c = rows[1] - rows[0]
    k = len(c)
    beta = np.asarray(res.fe_params)
    cov = np.asarray(res.cov_params())[:k, :k]
    est, se = float(c @ beta), float(np.sqrt(c @ cov @ c))
    z = float(norm.ppf(0.5 + confidence / 2))
    return {"effect": est, "lo": est - z * se, "hi": est + z * se, "n": int(sub.trial.nunique())}


def episode_draw_effect(episodes: pd.DataFrame, metric: str, a: int, b: int, *, effect: float, se: float,
                        eta: float = ETA_FIXED, confidence: float = 0.95) -> dict:
    """The ``a -> b`` legs effect at ``eta`` with the draw of evaluation episodes counted as random.

    ``episodes``: :func:`episode_rows` of one task (every body scored on the same K episode
    indices); ``effect``, ``se``: the body-level estimate (the OLS/HC3 fit of the cubic per leg count
    on the bodies' mean scores, whose residual degrees of freedom are the bodies less 4 per leg count)
    and its standard error. Returns ``effect``, ``lo``,
    ``hi`` (t interval, Satterthwaite df), ``n`` bodies, ``k`` episodes, ``per_episode`` (the effect
    fitted on each episode alone, m/s), ``se_episodes`` (their sd / sqrt(K)) and ``df``; NaN where
    fewer than 2 episodes or the bodies were not all scored on the same episodes."""
    from scipy.stats import t as student_t

    from codesign.analysis.models import leg_effects

    pair = episodes[episodes.n_legs.isin([a, b])] if len(episodes) else episodes
    nan = {"effect": math.nan, "lo": math.nan, "hi": math.nan, "n": int(pair.trial.nunique()), "k": 0,
           "per_episode": [], "se_episodes": math.nan, "df": math.nan}
    if episodes.empty or not all(math.isfinite(float(v)) for v in (effect, se)):
        return nan
    df = episodes.trial.nunique() - 4 * episodes.n_legs.nunique()
    per_body = episodes.groupby("trial").episode.agg(lambda e: tuple(sorted(e)))
    if per_body.nunique() != 1 or len(per_body.iloc[0]) < 2:
        return nan
    k = len(per_body.iloc[0])
    theta = []
    for i in per_body.iloc[0]:
        eff = leg_effects(episodes[episodes.episode == i], metric, eta_at=(eta,), smooth="poly3", pairs=[(a, b)],
                          rank=False)
        hit = eff[(eff.group_a == a) & (eff.group_b == b) & eff.eta.notna()]
        if hit.empty:
            return nan
        theta.append(float(hit.effect.iloc[0]))
    se_ep = float(np.std(theta, ddof=1) / math.sqrt(k))
    total = math.hypot(float(se), se_ep)
    dof = total ** 4 / (se_ep ** 4 / (k - 1) + float(se) ** 4 / float(df)) if total > 0 else math.inf
    half = float(student_t.ppf(0.5 + confidence / 2, dof)) * total
    return {"effect": float(effect), "lo": float(effect) - half, "hi": float(effect) + half, "n": nan["n"], "k": k,
            "per_episode": theta, "se_episodes": se_ep, "df": float(dof)}


def common_rows(evals: pd.DataFrame, names) -> pd.DataFrame:
    """The rows of controllers ``names`` on the (trial, task) pairs that every one of them scored
    (names without rows are left out of the intersection: their claims read "not scored")."""
    present = [c for c in names if (evals.controller == c).any()]
    mine = evals[evals.controller.isin(present)]
    if len(present) < 2:
        return mine
    keys = mine.groupby(["trial", "task"]).controller.nunique()
    keep = keys[keys == len(present)].index
    return mine[pd.MultiIndex.from_arrays([mine.trial, mine.task]).isin(keep)]


def _leg_row(a: int, b: int, r: dict, *, study: str, task: str, controller: str, command: str,
             how: str = "") -> dict:
    """A conclusion row for ``a -> b`` legs at ETA_FIXED from an estimate ``r`` (effect, lo, hi, n; with
    ``singular``, a fit the bodies could not determine)."""
    verdict = NOT_ESTIMABLE if r.get("singular") else _verdict(r["lo"], r["hi"], -1)
    return {"claim": f"{a} -> {b} legs at equal eta ({ETA_FIXED:g}), {task.replace('_', ' ')}{how}", "study": study,
            "task": task, "metric": "tracking_error_mps", "controller": controller, "estimate": r["effect"],
            "lo": r["lo"], "hi": r["hi"], "n": r["n"], "verdict": verdict, "command": command}


def _study_rows(root: Path, kind: str, n_boot: int, seed: int, names=None, common: bool = True) -> list[dict]:
    from codesign.results.reader import ALL, controllers, load, load_episodes, row_draw, sampled, with_designs
    from codesign.analysis.models import effect_change, leg_effects
    from codesign.analysis.stats import correlations

    trials, evals = load(root, ALL)
    replayed = load_episodes(root)
    if names is not None:
        evals = common_rows(evals, names) if common else evals[evals.controller.isin(names)]
    study = root.name
    flag = ("" if common else " --all-rows") + (
        "" if names is None or tuple(names) == DEFAULT_CONTROLLERS else f" --controllers {','.join(names)}")
    rows: list[dict] = []
    for controller in controllers(evals):
        mine = with_designs(trials, evals[evals.controller == controller])
        if kind == "symmetric":
            # Flat ground, and leg failure where the study ran it (the paper: redundancy stays beneficial).
            for task in [t for t in SYMMETRIC_TASKS if (mine.task == t).any()]:
                rows_task = mine[mine.task == task]
                corr = correlations(rows_task.assign(legs=rows_task.n_legs.astype(float), one="all"),
                                    "tracking_error_mps", value="legs", by="one", split=None, n_boot=n_boot, seed=seed)
                r = corr[corr.group == "all"].iloc[0]
                words = "flat" if task == "flat" else task.replace("_", "-")
                rows.append({"claim": f"more legs, lower {words} tracking error (symmetric layouts)", "study": study,
                             "task": task, "metric": "tracking_error_mps", "controller": controller,
                             "estimate": r.spearman_rho, "lo": r.spearman_lo, "hi": r.spearman_hi, "n": int(r.n),
                             "verdict": _verdict(r.spearman_lo, r.spearman_hi, -1),
                             "command": f"codesign conclusions --symmetric {root}{flag}"})
            rows += _symmetric_terrain_rows(mine, n_boot=n_boot, seed=seed, study=study, controller=controller,
                                            command=f"codesign conclusions --symmetric {root}{flag}")
            continue
        pop = sampled(mine)
        mine_replayed = None if replayed is None else replayed[replayed.controller == controller]
        flat = pop[pop.task == "flat"]
        for metric in ("tracking_error_mps", "success_rate", "cot"):
            corr = correlations(flat, metric, n_boot=n_boot, seed=seed, split=None)
            for r in corr[corr.group != "all"].itertuples():
                rows.append({"claim": f"higher eta, {'higher' if _SIGN[metric] > 0 else 'lower'} {metric} "
                                      f"({r.group} legs)", "study": study, "task": "flat", "metric": metric,
                             "controller": controller, "estimate": r.spearman_rho, "lo": r.spearman_lo,
                             "hi": r.spearman_hi, "n": int(r.n), "verdict": _verdict(r.spearman_lo, r.spearman_hi,
                                                                                   _SIGN[metric]),
                             "command": f"codesign conclusions --redundancy {root}{flag}"})
        command = f"codesign conclusions --redundancy {root}{flag}"
        for task in LEG_TASKS:
            sub = pop[pop.task == task]
            if sub.empty:
                continue
            where = {"study": study, "task": task, "controller": controller, "command": command}
            # Per-body draws make every body's episodes a draw of their own: the body-level
            # intervals count it already, and episode i of two bodies is not one scenario.
            shared = set(sub.apply(row_draw, axis=1)) == {"shared"}

            eff = leg_effects(sub, "tracking_error_mps", eta_at=(ETA_FIXED,), smooth="poly3", pairs=PAIRS, rank=False)
            episodes = episode_rows(sub, replayed=mine_replayed)  # one set of episode rows for every pair
            for a, b in PAIRS:
                hit = eff[(eff.group_a == a) & (eff.group_b == b) & eff.eta.notna()]
                if hit.empty:
                    r = {"effect": math.nan, "lo": math.nan, "hi": math.nan, "n": 0, "se": math.nan}
                else:
                    h = hit.iloc[0]
                    r = {"effect": h.effect, "lo": h.lo, "hi": h.hi, "n": int(h.n_a + h.n_b), "se": h.se}
                rows.append(_leg_row(a, b, r, **where))
                if len(episodes):
                    rows.append(_leg_row(a, b, mixed_effect(episodes, "tracking_error_mps", a, b), **where,
                                         how=", mixed model on episodes"))
                    draw = episode_draw_effect(episodes, "tracking_error_mps", a, b, effect=r["effect"],
                                               se=r["se"]) if shared else None
                    row = _leg_row(a, b, draw or {"effect": math.nan, "lo": math.nan, "hi": math.nan, "n": r["n"]},
                                   **where, how=", episodes as a random draw")
                    if draw is None:
                        row["verdict"] = NOT_NEEDED
                    rows.append(row)
            if task in NEAR_EXTREME_TASKS:
                for a, b in PAIRS:
                    rows.append(_change_row(a, b, ETA_HIGH, effect_change(sub, "tracking_error_mps", a, b, ETA_FIXED,
                                                                          ETA_HIGH), **where))
                for a, b in EXTREME_PAIRS:
                    rows.append(_change_row(a, b, ETA_EXTREME, effect_change(sub, "tracking_error_mps", a, b,
                                                                             ETA_FIXED, ETA_EXTREME), **where))
        rows += _terrain_rows(pop, n_boot=n_boot, seed=seed, study=study, controller=controller, command=command)
    return rows


def _change_row(a: int, b: int, high: float, r: dict, *, study: str, task: str, controller: str,
                command: str) -> dict:
    """The paper's "the advantage shrinks near the extreme": effect(high) - effect(ETA_FIXED) of
    ``a -> b`` legs on tracking error; positive (the extra legs' error reduction smaller) supports it."""
    beyond = " (extrapolated)" if r["extrapolated"] else ""
    return {"claim": f"{a} -> {b} legs: effect at eta {high:g} minus at {ETA_FIXED:g} (benefit smaller near the "
                     f"extreme), {task.replace('_', ' ')}{beyond}", "study": study, "task": task,
            "metric": "tracking_error_mps", "controller": controller, "estimate": r["change"], "lo": r["lo"],
            "hi": r["hi"], "n": r["n"], "verdict": _verdict(r["lo"], r["hi"], +1), "command": command}


def _symmetric_terrain_rows(mine: pd.DataFrame, *, n_boot: int, seed: int, study: str, controller: str,
                            command: str) -> list[dict]:
    """The paper's "leg count matters less on terrain" on symmetric layouts: Spearman's rho of leg count
    with each layout's terrain minus flat tracking error (the same layout's two rows paired; positive:
    the error falls less with leg count on terrain); none without both tasks' rows."""
    from codesign.analysis.stats import correlations

    terrain, flat = mine[mine.task == "terrain"], mine[mine.task == "flat"]
    both = terrain.merge(flat[["trial", "tracking_error_mps"]], on="trial", suffixes=("", "_flat"))
    if both.empty:
        return []
    both = both.assign(legs=both.n_legs.astype(float), one="all",
                       terrain_minus_flat_mps=both.tracking_error_mps - both.tracking_error_mps_flat)
    corr = correlations(both, "terrain_minus_flat_mps", value="legs", by="one", split=None, n_boot=n_boot, seed=seed)
    r = corr[corr.group == "all"].iloc[0]
    return [{"claim": "more legs, terrain's tracking error minus flat ground's higher (leg count matters less on "
                      "terrain; symmetric layouts)", "study": study, "task": "terrain",
             "metric": "tracking_error_mps", "controller": controller, "estimate": r.spearman_rho,
             "lo": r.spearman_lo, "hi": r.spearman_hi, "n": int(r.n), "verdict": _verdict(r.spearman_lo, r.spearman_hi, 1),
             "command": command}]


def _terrain_rows(pop: pd.DataFrame, *, n_boot: int, seed: int, study: str, controller: str, command: str) -> list[dict]:
    """The paper's terrain claims, where a study has terrain and flat rows of the same bodies: the
    leg-count effect on terrain against flat ground's (the effect fitted to each body's terrain minus
    flat error: OLS is linear in the response, so this is the difference of the two effects, with the
    bodies' pairing counted; positive = leg count matters less on terrain), and eta's Spearman with
    terrain success per leg count."""
    from codesign.analysis.models import leg_effects
    from codesign.analysis.stats import correlations

    terrain, flat = pop[pop.task == "terrain"], pop[pop.task == "flat"]
    if terrain.empty:
        return []
    rows = []
    where = {"study": study, "task": "terrain", "controller": controller, "command": command}
    both = terrain.merge(flat[["trial", "tracking_error_mps"]], on="trial", suffixes=("", "_flat"))
    if len(both):
        diff = both.assign(tracking_error_mps=both.tracking_error_mps - both.tracking_error_mps_flat)
        eff = leg_effects(diff, "tracking_error_mps", eta_at=(ETA_FIXED,), smooth="poly3", pairs=PAIRS, rank=False)
        for a, b in PAIRS:
            hit = eff[(eff.group_a == a) & (eff.group_b == b) & eff.eta.notna()]
            est, lo, hi = (math.nan,) * 3 if hit.empty else (hit.effect.iloc[0], hit.lo.iloc[0], hit.hi.iloc[0])
            n = 0 if hit.empty else int(hit.n_a.iloc[0] + hit.n_b.iloc[0])
            rows.append({**where, "claim": f"{a} -> {b} legs at equal eta ({ETA_FIXED:g}): terrain's effect minus flat "
                                           "ground's (leg count matters less on terrain)",
                         "metric": "tracking_error_mps", "estimate": est, "lo": lo, "hi": hi, "n": n,
                         "verdict": _verdict(lo, hi, +1)})
    corr = correlations(terrain, "success_rate", n_boot=n_boot, seed=seed, split=None)
    for r in corr[corr.group != "all"].itertuples():
        rows.append({**where, "claim": f"higher eta, higher success_rate on terrain ({r.group} legs)",
                     "metric": "success_rate", "estimate": r.spearman_rho, "lo": r.spearman_lo, "hi": r.spearman_hi,
                     "n": int(r.n), "verdict": _verdict(r.spearman_lo, r.spearman_hi, +1)})
    return rows


def conclusions(redundancy=None, symmetric: str | os.PathLike | None = None, *,
                n_boot: int = 2000, seed: int = 0, controllers=DEFAULT_CONTROLLERS, common: bool = True) -> pd.DataFrame:
    """One row per claim, study and controller (module docs); columns ``_COLUMNS``. ``redundancy``:
    one results folder or several. ``controllers``: those compared (None: every one in the folder);
    ``common``: each on the (body, task) pairs all of them scored, else each on all its own rows."""
    rows: list[dict] = []
    if isinstance(redundancy, (str, os.PathLike)):
        redundancy = [redundancy]
    redundancy = list(redundancy or [])
    if not redundancy and symmetric is None:
        raise UserError("conclusions need a redundancy study, a symmetric study or both")
    for path in redundancy:
        rows += _study_rows(Path(path), "redundancy", n_boot, seed, controllers, common)
    if symmetric is not None:
        rows += _study_rows(Path(symmetric), "symmetric", n_boot, seed, controllers, common)
    return pd.DataFrame(rows, columns=_COLUMNS)


def verdicts(table: pd.DataFrame, controllers: tuple[str, str] = DEFAULT_CONTROLLERS) -> pd.DataFrame:
    """One row per claim and study: each controller's estimate, interval and verdict side by side,
    and whether the claim holds under both, only one, or neither."""
    a, b = controllers
    out = []
    for (claim, study), g in table.groupby(["claim", "study"], sort=False):
        row = {"claim": claim, "study": study}
        for c in controllers:
            hit = g[g.controller == c]
            if hit.empty:
                row.update({f"{c}_estimate": math.nan, f"{c}_lo": math.nan, f"{c}_hi": math.nan, f"{c}_n": 0,
                            f"{c}_verdict": "not scored"})
            else:
                h = hit.iloc[0]
                row.update({f"{c}_estimate": h.estimate, f"{c}_lo": h.lo, f"{c}_hi": h.hi, f"{c}_n": int(h.n),
                            f"{c}_verdict": h.verdict})
        va, vb = row[f"{a}_verdict"], row[f"{b}_verdict"]
        missing = ("not scored", "no data", NOT_NEEDED, NOT_ESTIMABLE)
        if va == vb == NOT_NEEDED:
            row["holds"] = NOT_NEEDED
        elif va in missing and vb in missing:
            row["holds"] = "not scored"
        elif va in missing or vb in missing:
            row["holds"] = f"only {a} scored" if vb in missing else f"only {b} scored"
        elif va == vb == "supports":
            row["holds"] = "under both"
        elif va == "supports":
            row["holds"] = f"only under {a}"
        elif vb == "supports":
            row["holds"] = f"only under {b}"
        else:
            row["holds"] = "under neither"
        row["command"] = g.command.iloc[0]
        out.append(row)
    return pd.DataFrame(out)


def markdown(table: pd.DataFrame, controllers: tuple[str, str] = DEFAULT_CONTROLLERS) -> str:
    """:func:`verdicts` as a Markdown table (estimate [interval], n, verdict per controller)."""
    v = verdicts(table, controllers)

    def cell(r, c: str) -> str:
        est, lo, hi, n = r[f"{c}_estimate"], r[f"{c}_lo"], r[f"{c}_hi"], r[f"{c}_n"]
        if not np.isfinite(est):
            return f"{r[f'{c}_verdict']}"
        return f"{est:+.3f} [{lo:+.3f}, {hi:+.3f}], n {n}: {r[f'{c}_verdict']}"

    head = f"| claim | study | {controllers[0]} | {controllers[1]} | holds | command |\n|---|---|---|---|---|---|\n"
    return head + "".join(f"| {r['claim']} | {r['study']} | {cell(r, controllers[0])} | {cell(r, controllers[1])} | "
                          f"{r['holds']} | `{r['command']}` |\n" for _, r in v.iterrows())
