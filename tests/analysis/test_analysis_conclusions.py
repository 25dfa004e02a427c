"""Analysis per controller and the conclusion table, on a tiny generated two-controller study."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest

from study_fixtures import write_spec  # noqa: E402

from codesign.analysis.conclusions import ETA_FIXED, conclusions, markdown, verdicts  # noqa: E402
from codesign.cli.main import main  # noqa: E402
from codesign.study.driver import run_study  # noqa: E402
from codesign.study.evaluators import FakeEvaluator  # noqa: E402
from codesign.study.spec import load_spec  # noqa: E402

optuna.logging.set_verbosity(optuna.logging.WARNING)

SPACE = """\
leg_counts: [12, 20]
families:
  - type: perturbed
    base: fibonacci
    scale_rad: [0.0, 0.9]
"""
BODY = """\
seed: 3
n_trials: 40
tasks: [flat, leg_failure]
objectives: [{metric: tracking_error_mps, task: flat, direction: minimize}]
controllers:
  - {type: cmaes, sim_steps: 3000}
  - {type: planner}
surrogate: {prune: {duplicates: false}}
evaluation: {episodes: 8}
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("two")
    spec = load_spec(write_spec(tmp, BODY, space=SPACE))
    run_study(spec, FakeEvaluator(n_directions=256), progress=False)
    return spec.output_dir


def test_analyze_runs_per_controller_with_a_controller_column(study, capsys):
    assert main(["analyze", str(study), "--json", "--no-write", "--boot", "50"]) == 0
    tables = json.loads(capsys.readouterr().out)["tables"]
    corr = pd.DataFrame(tables["correlations"])
    assert set(corr.controller) == {"cmaes", "planner"}
    # The fake planner tracks eta more steeply than the fake cmaes: its correlations are its own.
    a = corr[(corr.controller == "cmaes") & (corr.metric == "tracking_error_mps")].spearman_rho.to_numpy()
    b = corr[(corr.controller == "planner") & (corr.metric == "tracking_error_mps")].spearman_rho.to_numpy()
    assert len(a) == len(b) > 0 and not np.allclose(a, b)
    assert main(["analyze", str(study), "--json", "--no-write", "--boot", "50", "--controller", "planner"]) == 0
    only = pd.DataFrame(json.loads(capsys.readouterr().out)["tables"]["correlations"])
    assert set(only.controller) == {"planner"}
    assert main(["analyze", str(study), "--controller", "planer", "--no-write"]) == 2
    assert "no rows of controller 'planer'" in capsys.readouterr().err


@pytest.mark.slow
def test_figures_run_per_controller_and_draw_controller_free_figures_once(study, tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["figures", str(study), "-o", str(out), "--format", "png", "--directions", "64"]) == 0
    printed = capsys.readouterr().out
    first = {p.name for p in out.glob("*.png")}
    second = {p.name for p in (out / "planner").glob("*.png")}
    assert {"fig3a_acceleration_clouds.png", "fig5_isotropy_vs_metrics.png"} <= first
    assert "fig5_isotropy_vs_metrics.png" in second and "fig3a_acceleration_clouds.png" not in second
    assert "skipped fig3a_acceleration_clouds (planner): the same for every controller" in printed
    # The planner's scores, not the trained policy's: the two fig5 images differ.
    assert (out / "fig5_isotropy_vs_metrics.png").read_bytes() != (out / "planner" / "fig5_isotropy_vs_metrics.png").read_bytes()
    # Asked for one controller alone, its folder gets every figure.
    alone = tmp_path / "alone"
    assert main(["figures", str(study), "-o", str(alone), "--format", "png", "--directions", "64",
                 "--controller", "planner"]) == 0
    assert (alone / "planner" / "fig3a_acceleration_clouds.png").is_file()


def test_power_reads_the_controller_asked_for(study, capsys):
    out = {}
    for name in ("cmaes", "planner"):
        assert main(["power", str(study), "--sims", "50", "--json", "--bins", "2", "--controller", name]) == 0
        out[name] = json.loads(capsys.readouterr().out)
    assert out["cmaes"]["controller"] == "cmaes" and out["planner"]["controller"] == "planner"
    assert [r["rank_biserial"] for r in out["cmaes"]["table"]] != [r["rank_biserial"] for r in out["planner"]["table"]]
    assert main(["power", str(study), "--sims", "50", "--json", "--bins", "2"]) == 0
    assert json.loads(capsys.readouterr().out)["controller"] == "cmaes"  # the study's first


@pytest.fixture(scope="module")
def table(study) -> pd.DataFrame:
    """The study's conclusion table (200 bootstrap draws), computed once for the tests that read it."""
    return conclusions(redundancy=study, n_boot=200)


def test_the_conclusion_table_has_both_controllers_and_a_verdict_per_claim(table):
    assert set(table.controller) == {"cmaes", "planner"}
    claims = set(table.claim)
    assert f"12 -> 20 legs at equal eta ({ETA_FIXED:g}), flat" in claims
    assert "higher eta, lower tracking_error_mps (12 legs)" in claims
    ok = table.dropna(subset=["lo", "hi"])
    assert len(ok) and (ok.lo <= ok.hi).all() and ok.verdict.isin(["supports", "contradicts", "inconclusive"]).all()
    # Fake scores fall with eta under both controllers: the eta claim holds under both.
    v = verdicts(table)
    row = v[v.claim == "higher eta, lower tracking_error_mps (12 legs)"].iloc[0]
    assert row.holds == "under both" and row.cmaes_verdict == row.planner_verdict == "supports"
    text = markdown(table)
    assert text.startswith("| claim | study | cmaes | planner | holds |") and "under both" in text


def test_the_conclusions_command_regenerates_the_table(study, table, tmp_path, capsys):
    out = tmp_path / "table.md"
    assert main(["conclusions", "--redundancy", str(study), "--boot", "200", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert out.read_text() == printed == markdown(table)


def test_controllers_are_compared_on_the_bodies_both_scored(study, tmp_path):
    """A study re-scored only in part: by default both controllers are read on that part."""
    import shutil

    part = tmp_path / "part"
    shutil.copytree(study, part)
    evals = pd.read_parquet(part / "evaluations.parquet")
    planner = sorted(evals[evals.controller == "planner"].trial.unique())
    dropped = set(planner[::2])
    evals = evals[~((evals.controller == "planner") & evals.trial.isin(dropped))]
    evals.to_parquet(part / "evaluations.parquet")
    claim = "higher eta, lower tracking_error_mps (12 legs)"
    same = conclusions(redundancy=part, n_boot=100)
    own = conclusions(redundancy=part, n_boot=100, common=False)
    n = {c: same[(same.claim == claim) & (same.controller == c)].n.iloc[0] for c in ("cmaes", "planner")}
    n_own = {c: own[(own.claim == claim) & (own.controller == c)].n.iloc[0] for c in ("cmaes", "planner")}
    assert n["cmaes"] == n["planner"] == n_own["planner"] < n_own["cmaes"]
    assert same.command.str.endswith(str(part)).all() and own.command.str.endswith("--all-rows").all()
    # One controller only: its rows are all read and the other's claims say "not scored".
    alone = verdicts(conclusions(redundancy=part, n_boot=100, controllers=("cmaes", "nobody")), ("cmaes", "nobody"))
    assert (alone.nobody_verdict == "not scored").all() and (alone.cmaes_n > 0).any()


def test_the_mixed_model_recovers_a_known_leg_effect():
    from codesign.analysis.conclusions import mixed_effect

    # 20 bodies per leg count, 4 episodes each, a per-body offset and episode noise: 20 legs are
    # 0.1 m/s better at every eta.
    rng = np.random.default_rng(0)
    rows = []
    for legs, shift in ((12, 0.0), (20, -0.1)):
        for body in range(20):
            eta, offset = rng.uniform(0.5, 0.85), rng.normal(0.0, 0.05)
            for _ in range(4):
                rows.append({"trial": legs * 100 + body, "task": "flat", "n_legs": legs, "eta": eta,
                             "tracking_error_mps": 0.8 - 0.9 * eta + shift + offset + rng.normal(0.0, 0.05)})
    m = mixed_effect(pd.DataFrame(rows), "tracking_error_mps", 12, 20)
    assert m["lo"] < -0.1 < m["hi"] and abs(m["effect"] + 0.1) < 0.05 and m["n"] == 40
    # Too few bodies per leg count: no estimate rather than a wild one.
    few = pd.DataFrame(rows[: 4 * 5] + rows[80: 80 + 4 * 5])
    assert np.isnan(mixed_effect(few, "tracking_error_mps", 12, 20)["effect"])
    # Bodies whose etas do not pin the cubic (one eta per leg count): a singular fit is no estimate
    # and its row says so, where it once stopped the whole table with a traceback.
    flat = pd.DataFrame(rows).assign(eta=lambda d: np.where(d.n_legs == 12, 0.6, 0.7))
    m = mixed_effect(flat, "tracking_error_mps", 12, 20)
    assert m["singular"] and np.isnan(m["effect"]) and m["n"] == 40
    from codesign.analysis.conclusions import NOT_ESTIMABLE, _leg_row

    row = _leg_row(12, 20, m, study="s", task="flat", controller="c", command="x")
    assert row["verdict"] == NOT_ESTIMABLE


def _episode_study(per_episode_shift, bodies=20, seed=0):
    """Episode rows of 12- and 20-leg bodies on shared episodes: in episode i the 20-leg bodies are
    ``per_episode_shift[i]`` m/s better or worse, with a per-body offset and a little noise."""
    rng = np.random.default_rng(seed)
    rows = []
    for legs in (12, 20):
        for body in range(bodies):
            eta, offset = rng.uniform(0.5, 0.85), rng.normal(0.0, 0.05)
            for i, shift in enumerate(per_episode_shift):
                rows.append({"trial": legs * 100 + body, "task": "flat", "n_legs": legs, "eta": eta, "episode": i,
                             "tracking_error_mps": 0.8 - 0.9 * eta + (shift if legs == 20 else 0.0) + offset
                             + rng.normal(0.0, 0.01)})
    return pd.DataFrame(rows)


def _body_level(episodes):
    from codesign.analysis.models import leg_effects

    means = episodes.groupby(["trial", "task", "n_legs", "eta"], as_index=False).tracking_error_mps.mean()
    eff = leg_effects(means, "tracking_error_mps", eta_at=(0.675,), smooth="poly3", pairs=[(12, 20)], rank=False)
    return eff[eff.eta.notna()].iloc[0]


def test_the_episode_draw_widens_the_interval_by_the_spread_of_per_episode_effects():
    from codesign.analysis.conclusions import episode_draw_effect

    # The same -0.1 in every episode: the draw adds (almost) nothing, the interval stays about the
    # body-level one and excludes zero.
    steady = _episode_study([-0.1, -0.1, -0.1, -0.1])
    h = _body_level(steady)
    d = episode_draw_effect(steady, "tracking_error_mps", 12, 20, effect=h.effect, se=h.se)
    assert d["k"] == 4 and d["n"] == 40 and d["effect"] == h.effect
    # n counts the bodies of the two leg counts compared, as the other leg-count rows do.
    extra = steady.assign(trial=steady.trial + 10_000, n_legs=32)
    both = pd.concat([steady, extra])
    assert episode_draw_effect(both, "tracking_error_mps", 12, 20, effect=h.effect, se=h.se)["n"] == 40
    assert d["hi"] < 0 and d["hi"] - d["lo"] < 1.5 * (h.hi - h.lo)
    # Mean -0.1, but one episode of the four favours 12 legs: the body-level interval still excludes
    # zero; once the episode draw is counted it does not.
    mixed = _episode_study([-0.3, -0.2, -0.2, +0.3])
    h = _body_level(mixed)
    d = episode_draw_effect(mixed, "tracking_error_mps", 12, 20, effect=h.effect, se=h.se)
    assert h.hi < 0 < d["hi"] and d["lo"] < h.lo
    assert abs(d["se_episodes"] - np.std([-0.3, -0.2, -0.2, 0.3], ddof=1) / 2) < 0.02
    assert 2.5 < d["df"] < 6  # dominated by the 4 episodes, not the 40 bodies
    # Bodies scored on different episodes, or one episode only: no estimate rather than a wrong one.
    ragged = mixed[~((mixed.trial == 1200) & (mixed.episode == 3))]
    assert np.isnan(episode_draw_effect(ragged, "tracking_error_mps", 12, 20, effect=h.effect, se=h.se)["lo"])
    one = mixed[mixed.episode == 0]
    assert np.isnan(episode_draw_effect(one, "tracking_error_mps", 12, 20, effect=h.effect, se=h.se)["lo"])


def test_per_body_draws_get_no_episode_draw_row_and_shared_draws_do(tmp_path):
    """With scenarios of each body's own the body-level interval already counts the draw; the
    "episodes as a random draw" row is computed only for a study whose bodies share their episodes."""
    import shutil

    from analysis_results_factory import write_results

    from codesign.analysis.conclusions import NOT_NEEDED

    rng = np.random.default_rng(0)
    tables = {}
    made = write_results(tmp_path / "made", per_count=20)
    for draw in ("per_body", "shared"):
        root = shutil.copytree(made, tmp_path / draw)  # the same bodies under either draw
        evals = pd.read_parquet(root / "evaluations.parquet")
        # Each row keeps 3 episodes (the factory keeps none; the per-episode fits, one per episode,
        # are what costs): its mean plus noise.
        evals["controller_record"] = [json.dumps({"per_episode": {"tracking_error_mps": list(m + rng.normal(0, 0.02, 3))}})
                                      for m in evals.tracking_error_mps]
        evals.assign(eval_draw=draw).to_parquet(root / "evaluations.parquet")
        tables[draw] = conclusions(redundancy=root, n_boot=100, controllers=None)
    for draw, table in tables.items():
        assert table[table.claim.str.contains("mixed model on episodes")].estimate.notna().any()
        rows = table[table.claim.str.contains("episodes as a random draw")]
        assert len(rows) and (rows.verdict == NOT_NEEDED).all() == (draw == "per_body")
        assert rows.estimate.isna().all() == (draw == "per_body")
    v = verdicts(tables["per_body"], ("cmaes", "cmaes"))
    assert set(v[v.claim.str.contains("episodes as a random draw")].holds) == {NOT_NEEDED}


def test_the_near_extreme_and_terrain_claims_read_known_effects(tmp_path):
    """Terrain errors made from flat ones plus a known leg-count shift: the terrain-minus-flat row
    reads that shift exactly (paired bodies), and the near-extreme rows are the change of the flat
    effect between the two eta points of one fit."""
    from analysis_results_factory import write_results

    from codesign.analysis.conclusions import ETA_EXTREME, ETA_HIGH
    from codesign.analysis.models import effect_change

    root = write_results(tmp_path / "r", tasks=("flat", "terrain"))
    evals = pd.read_parquet(root / "evaluations.parquet")
    flat = evals[evals.task == "flat"].set_index("trial").tracking_error_mps
    terrain = evals.task == "terrain"
    evals.loc[terrain, "tracking_error_mps"] = (evals.loc[terrain, "trial"].map(flat).to_numpy()
                                                + evals.loc[terrain, "n_legs"].map({12: 0.0, 20: 0.1, 32: 0.1}).to_numpy())
    evals.to_parquet(root / "evaluations.parquet")
    table = conclusions(redundancy=root, n_boot=100, controllers=None).set_index("claim")
    diff = table.loc[f"12 -> 20 legs at equal eta ({ETA_FIXED:g}): terrain's effect minus flat ground's (leg count "
                     "matters less on terrain)"]
    assert abs(diff.estimate - 0.1) < 1e-9 and diff.verdict == "supports"
    same = table.loc[f"20 -> 32 legs at equal eta ({ETA_FIXED:g}): terrain's effect minus flat ground's (leg count "
                     "matters less on terrain)"]
    assert abs(same.estimate) < 1e-9 and same.verdict == "inconclusive"
    assert table.loc["higher eta, higher success_rate on terrain (32 legs)"].verdict == "supports"
    near = table.loc[f"12 -> 20 legs: effect at eta {ETA_HIGH:g} minus at {ETA_FIXED:g} (benefit smaller near the "
                     "extreme), flat"]
    from codesign.results.reader import ALL, load, sampled, with_designs

    trials, ev = load(root, ALL)
    pop = sampled(with_designs(trials, ev))
    r = effect_change(pop[pop.task == "flat"], "tracking_error_mps", 12, 20, ETA_FIXED, ETA_HIGH)
    assert near.estimate == r["change"] and near.lo < near.estimate < near.hi
    # No 12-leg body reaches the paper's upper end of the mid-range: only 20 -> 32 is read there.
    assert not table.index.str.startswith(f"12 -> 20 legs: effect at eta {ETA_EXTREME:g}").any()
    assert table.index.str.startswith(f"20 -> 32 legs: effect at eta {ETA_EXTREME:g}").any()


def test_the_symmetric_trend_is_read_on_flat_ground_and_under_leg_failure_where_the_study_ran_it(tmp_path):
    """One row per task: leg failure's reads its own errors (here falling with leg count: supports),
    flat ground's its own (here rising: contradicts); a study without leg failure has the flat row only."""
    from analysis_results_factory import write_results

    root = write_results(tmp_path / "r", tasks=("flat", "leg_failure"))
    evals = pd.read_parquet(root / "evaluations.parquet")
    rng = np.random.default_rng(0)
    lf, flat = evals.task == "leg_failure", evals.task == "flat"
    evals.loc[lf, "tracking_error_mps"] = 1.0 - evals.loc[lf, "n_legs"] / 40 + 0.001 * rng.standard_normal(lf.sum())
    evals.loc[flat, "tracking_error_mps"] = evals.loc[flat, "n_legs"] / 40 + 0.001 * rng.standard_normal(flat.sum())
    evals.to_parquet(root / "evaluations.parquet")
    table = conclusions(symmetric=root, n_boot=100, controllers=None).set_index("claim")
    lf_row = table.loc["more legs, lower leg-failure tracking error (symmetric layouts)"]
    flat_row = table.loc["more legs, lower flat tracking error (symmetric layouts)"]
    assert (lf_row.task, lf_row.verdict, flat_row.task, flat_row.verdict) == ("leg_failure", "supports", "flat",
                                                                              "contradicts")
    assert lf_row.estimate < -0.8 < 0.8 < flat_row.estimate
    only_flat = write_results(tmp_path / "f", tasks=("flat",))
    claims = conclusions(symmetric=only_flat, n_boot=100, controllers=None).claim.tolist()
    assert claims == ["more legs, lower flat tracking error (symmetric layouts)"]


def test_symmetric_payload_gets_the_trend_and_terrain_is_read_against_flat_ground_layout_by_layout(tmp_path):
    """Payload: the same trend row as flat ground. Terrain: leg count's Spearman with each layout's
    terrain minus flat error. Here terrain's error falls half as fast as flat's (the difference
    rises with leg count: supports "matters less on terrain"); then terrain falls as fast as flat
    (the difference is noise: not supported); a study without terrain has no such row."""
    from analysis_results_factory import write_results

    root = write_results(tmp_path / "r", tasks=("flat", "payload", "terrain"))
    evals = pd.read_parquet(root / "evaluations.parquet")
    rng = np.random.default_rng(1)
    legs = evals.n_legs / 40
    noise = 0.001 * rng.standard_normal(len(evals))
    for task, slope in (("flat", 1.0), ("payload", 1.0), ("terrain", 0.5)):
        at = evals.task == task
        evals.loc[at, "tracking_error_mps"] = 1.0 - slope * legs[at] + noise[at]
    evals.to_parquet(root / "evaluations.parquet")
    claim = ("more legs, terrain's tracking error minus flat ground's higher (leg count matters less on terrain; "
             "symmetric layouts)")
    table = conclusions(symmetric=root, n_boot=200, controllers=None).set_index("claim")
    payload, terrain = table.loc["more legs, lower payload tracking error (symmetric layouts)"], table.loc[claim]
    assert (payload.task, payload.verdict, terrain.task, terrain.verdict) == ("payload", "supports", "terrain",
                                                                              "supports")
    assert terrain.estimate > 0.8 and terrain.n == (evals.task == "terrain").sum()
    at = evals.task == "terrain"
    evals.loc[at, "tracking_error_mps"] = 1.0 - legs[at] + noise[at]
    evals.to_parquet(root / "evaluations.parquet")
    same = conclusions(symmetric=root, n_boot=200, controllers=None).set_index("claim").loc[claim]
    assert same.verdict != "supports" and same.lo < 0.5
    no_terrain = write_results(tmp_path / "f", tasks=("flat", "payload"))
    assert claim not in conclusions(symmetric=no_terrain, n_boot=100, controllers=None).claim.tolist()
