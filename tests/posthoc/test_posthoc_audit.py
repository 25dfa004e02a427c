"""The audit on a tiny real study: a stratified panel, 2x retraining, the MPC reference, resumable rows."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from codesign.posthoc.audit import AUDIT_FILE, AuditConfig, run_audit, select_panel, summarize_audit
from codesign.errors import UserError

SPACE = """\
leg_counts: [6, 12]
families:
  - type: perturbed
    base: fibonacci
    scale_rad: [0.0, 0.3]
constraints: {min_leg_angle_deg: 8}
"""

SPEC = """\
name: tiny
search_space: space.yaml
output: {output}
seed: 3
n_trials: 8
tasks: [flat]
references: [thomson]
task_overrides: {{flat: {{duration_s: 1.5, metric_start_s: 0.5}}}}
objectives: [{{metric: tracking_error_mps, task: flat, direction: minimize}}]
training: {{sim_steps: 2400, population: 4, episodes: 1, episode_s: 1.5, val_episodes: 1, val_every: 1}}
evaluation: {{episodes: 2}}
executor: {{type: serial}}
"""


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    from codesign.study.driver import run_study
    from codesign.study.evaluators import SimEvaluator
    from codesign.study.spec import load_spec

    d = tmp_path_factory.mktemp("audit")
    (d / "space.yaml").write_text(SPACE)
    (d / "tiny.yaml").write_text(textwrap.dedent(SPEC.format(output=d / "out")))
    spec = load_spec(d / "tiny.yaml")
    run_study(spec, SimEvaluator(nthread=2), progress=False)
    return spec.output_dir


def test_the_study_records_equal_budgets_and_keeps_each_trials_policy(tiny_study):
    from codesign.analysis import load
    from codesign.results.paths import policy_path

    _, ev = load(tiny_study)
    assert len(ev) >= 2 and set(ev.n_legs) == {6, 12}
    assert ev.train_sim_steps.nunique() == 1  # same simulated steps for 6 and 12 legs
    assert set(ev.observation) == {"proprio"} and not ev.train_hit_wall_cap.any()
    for t in ev.trial:
        assert policy_path(tiny_study, int(t), "flat").is_file()


def test_audit_of_a_tiny_study(tiny_study, monkeypatch):
    cfg = AuditConfig(size=1, seed=0, budget_factor=2, mpc_episodes=1, mpc_samples=4, mpc_horizon_s=0.2)
    lines = []
    df = run_audit(tiny_study, cfg, progress=lines.append)
    assert sorted(df.n_legs) == [6, 12] and set(df.task) == {"flat"}
    trials = pd.read_parquet(tiny_study / "trials.parquet")
    references = set(trials.loc[trials.reference.notna(), "trial"])
    assert references == {0, 1} and not references & set(df.trial)  # the panel is drawn from sampled bodies
    assert len(lines) == 2 and lines[0].startswith("audit 1/2: trial ")
    assert (df.long_sim_steps >= 2 * df.study_sim_steps).all()
    for prefix in ("study", "long", "reseed", "mpc", "studypol", "prior", "rule"):
        assert np.isfinite(df[f"{prefix}_tracking_error_mps"]).all()
    # Another training seed, the study's own budget: the run-to-run spread of a score.
    ev = pd.read_parquet(tiny_study / "evaluations.parquet").set_index("trial")
    assert (df.reseed_train_seed.to_numpy() == ev.loc[df.trial, "train_seed"].to_numpy() + 1).all()
    assert (df.reseed_sim_steps == df.study_sim_steps).all()
    # The long retrain validates twice as rarely (factor 2): as many checkpoints as the study's run.
    assert (df.long_val_every == 2).all()
    # Each row names the planner of its mpc_* columns.
    assert (df.mpc_samples == 4).all() and (df.mpc_horizon_s == 0.2).all() and (df.mpc_knots == 6).all()
    stored = pd.read_parquet(tiny_study / AUDIT_FILE)
    assert len(stored) == 2
    # Resumes: a second run finds every body done and trains nothing.
    import codesign.control.training as training

    monkeypatch.setattr(training, "train", lambda *a, **k: pytest.fail("retrained a body already audited"))
    again = run_audit(tiny_study, cfg)
    pd.testing.assert_frame_equal(again.reset_index(drop=True), stored.reset_index(drop=True), check_dtype=False)
    summary = summarize_audit(stored)
    assert set(summary.n_legs) == {"6", "12", "all"}
    assert summary.bodies.tolist() == [1, 1, 2]
    assert {"spearman_long_tracking_error_mps", "median_gap_mpc_tracking_error_mps",
            "beaten_by_long_success_rate"} <= set(summary.columns)


def test_rows_from_an_older_audit_get_only_their_missing_or_stale_references_redone(tiny_study, tmp_path,
                                                                                    monkeypatch):
    """Rows written before the reseed reference existed, and with the long retrain validated at the
    study's spacing (as audits did before long_val_every), keep their MPC, prior and rule columns."""
    import shutil

    import codesign.control.training as training

    cfg = AuditConfig(size=1, seed=0, budget_factor=2, mpc_episodes=1, mpc_samples=4, mpc_horizon_s=0.2)
    copy = tmp_path / "old"
    shutil.copytree(tiny_study, copy)
    full = run_audit(copy, cfg)
    old = full.drop(columns=[c for c in full if c.startswith("reseed_")] + ["long_val_every"])
    old["long_tracking_error_mps"] = 9.0  # made otherwise: must be replaced
    old.to_parquet(copy / AUDIT_FILE, index=False)
    seeds = []
    real = training.train

    def spy(morph, task, config, **kw):
        seeds.append(config.seed)
        return real(morph, task, config, **kw)

    monkeypatch.setattr(training, "train", spy)
    lines = []
    filled = run_audit(copy, cfg, progress=lines.append)
    # Only the two retrained references ran: the long one on the study's seed, the other on the next.
    ev = pd.read_parquet(copy / "evaluations.parquet").set_index("trial")
    assert sorted(seeds) == sorted(ev.loc[full.trial, "train_seed"].tolist() + full.reseed_train_seed.tolist())
    assert all("long and reseed reference for an earlier row" in line for line in lines) and len(lines) == 2
    keep = [c for c in full if c not in ("core_seconds", "wall_seconds")]
    pd.testing.assert_frame_equal(filled[keep], full[keep], check_dtype=False)
    # A third run finds nothing to redo.
    monkeypatch.setattr(training, "train", lambda *a, **k: pytest.fail("retrained a reference already made"))
    run_audit(copy, cfg)


def test_rows_made_with_another_planner_get_only_the_planner_redone(tiny_study, tmp_path, monkeypatch):
    """A stronger planner is a new yardstick, not a new audit: the retrains, the prior and the rule are
    kept. Rows from before rows recorded their planner (the config key held it) are read as such."""
    import shutil

    import codesign.control.training as training
    import codesign.posthoc.audit as audit

    old_cfg = AuditConfig(size=1, seed=0, budget_factor=2, mpc_episodes=1, mpc_samples=4, mpc_horizon_s=0.2,
                          mpc_knots=4)
    copy = tmp_path / "planner"
    shutil.copytree(tiny_study, copy)
    first = run_audit(copy, old_cfg)
    legacy = first.drop(columns=["mpc_samples", "mpc_horizon_s", "mpc_knots"])
    legacy["config"] = "size=1,seed=0,factor=2,mpc=1x4@0.2,legs=all"  # the key as audits wrote it before
    legacy.to_parquet(copy / AUDIT_FILE, index=False)
    monkeypatch.setattr(training, "train", lambda *a, **k: pytest.fail("retrained a reference already made"))
    # The same planner: nothing to redo.
    same = run_audit(copy, old_cfg)
    assert (same.mpc_knots == 4).all() and (same.mpc_samples == 4).all()
    # Another planner: only the planner runs, once per row.
    plans = []
    real = audit.evaluate_agent

    def spy(agent, *a, **k):
        plans.append((agent.settings.samples, agent.settings.horizon_s, agent.settings.knots))
        return real(agent, *a, **k)

    monkeypatch.setattr(audit, "evaluate_agent", spy)
    new_cfg = AuditConfig(size=1, seed=0, budget_factor=2, mpc_episodes=1, mpc_samples=6, mpc_horizon_s=0.24,
                          mpc_knots=3)
    lines = []
    redone = run_audit(copy, new_cfg, progress=lines.append)
    assert plans == [(6, 0.24, 3)] * len(first) and len(lines) == len(first)
    assert all("mpc reference for an earlier row" in line for line in lines)
    assert (redone.mpc_samples == 6).all() and (redone.mpc_knots == 3).all()
    kept = [c for c in first if not c.startswith(("mpc_", "studypol_")) and c not in ("config", "core_seconds",
                                                                                   "wall_seconds")]
    pd.testing.assert_frame_equal(redone[kept], first[kept], check_dtype=False)
    assert redone.config.eq("size=1,seed=0,factor=2,mpc=1,legs=all").all()


def test_a_specs_audit_section_leaves_the_planner_to_its_defaults_unless_it_sets_it():
    from codesign.control.registry import make_controller
    from codesign.study.spec import AuditSpec

    cfg = AuditConfig.from_spec(AuditSpec(size=2, tasks=("flat",)))
    assert (cfg.size, cfg.tasks) == (2, ("flat",))
    assert cfg.planner().name == "planner-full"
    assert cfg.planner().settings == make_controller("planner-full", seed=cfg.seed).settings
    assert (AuditConfig.from_spec(AuditSpec(mpc_knots=5, mpc_samples=8)).planner().settings
            == make_controller("planner-full", samples=8, knots=5).settings)
    with pytest.raises(UserError, match="planner knots must be an integer >= 2"):
        AuditConfig(mpc_knots=1)


def test_panel_is_stratified_by_leg_count_and_eta():
    ev = pd.DataFrame({"trial": range(12), "n_legs": [12] * 6 + [20] * 6,
                       "eta": [0.3, 0.35, 0.5, 0.55, 0.8, 0.82, 0.4, 0.45, 0.6, 0.62, 0.9, 0.91]})
    panel = select_panel(ev, size=3, seed=1)
    assert panel.groupby("n_legs").eta_bin.apply(sorted).tolist() == [[0, 1, 2], [0, 1, 2]]
    assert panel.equals(select_panel(ev, size=3, seed=1))


def test_the_study_records_its_controller_and_the_audit_refuses_another(tiny_study, tmp_path):
    """The audit retrains with this installation's prior: on a study scored by another prior it would
    compare two controllers, so it refuses (and leaves the folder alone)."""
    import json
    import shutil

    from codesign.study.evaluators import controller_fingerprint

    meta = json.loads((tiny_study / "meta.json").read_text())
    assert meta["evaluator"]["controller"] == controller_fingerprint()
    assert meta["evaluator"]["controller"]["priors"]["proprio"] is not None
    copy = tmp_path / "copy"
    shutil.copytree(tiny_study, copy)
    meta["evaluator"]["controller"]["priors"]["proprio"] = "0123456789abcdef"
    (copy / "meta.json").write_text(json.dumps(meta))
    before = {f.name: f.read_bytes() for f in copy.iterdir() if f.is_file()}
    with pytest.raises(UserError, match=r"meta.json: evaluator.controller: .* \(this installation\), got "
                                        r".*0123456789abcdef.*: the study was scored with another packaged prior"):
        run_audit(copy, AuditConfig(size=1))
    assert {f.name: f.read_bytes() for f in copy.iterdir() if f.is_file()} == before


def test_audit_refuses_folders_it_cannot_read(tmp_path):
    with pytest.raises(UserError, match="not a results folder \\(no spec.yaml\\)"):
        run_audit(tmp_path)
    with pytest.raises(UserError, match="audit size must be a positive integer, got 0"):
        AuditConfig(size=0)


def test_summary_asks_whether_the_eta_trend_is_the_bodies_or_the_controllers(tmp_path):
    """A reference that improves with eta as the study does gets the same sign of correlation; a
    flat reference does not: the summary tells the two apart, and the eta figure is drawn."""
    import numpy as np
    import pandas as pd

    from codesign.analysis.audit_figures import eta_figure

    eta = np.linspace(0.3, 0.9, 6)
    rows = pd.DataFrame({"trial": range(6), "task": "flat", "n_legs": 12, "eta": eta,
                         "study_tracking_error_mps": 0.9 - 0.8 * eta, "mpc_tracking_error_mps": 0.7 - 0.8 * eta,
                         "studypol_tracking_error_mps": 0.9 - 0.8 * eta, "long_tracking_error_mps": np.full(6, 0.5)})
    row = summarize_audit(rows).iloc[0]
    assert row["eta_spearman_study_tracking_error_mps"] == -1.0 and row["eta_spearman_mpc_tracking_error_mps"] == -1.0
    assert abs(row["eta_slope_mpc_tracking_error_mps"] - (-0.8)) < 1e-9
    assert np.isnan(row["eta_spearman_long_tracking_error_mps"])  # constant: no rank correlation
    assert row["spearman_same_episodes_mpc_tracking_error_mps"] == 1.0
    assert eta_figure(rows, tmp_path / "eta.png").stat().st_size > 1000


def test_the_mpc_is_ranked_against_the_study_on_its_own_episodes_too():
    """The MPC plays the first few episodes: spearman_mpc_* ranks the study's all-episode score against
    it, spearman_same_episodes_mpc_* the study's policy on those same episodes (studypol_*), which the
    median gap uses too."""
    import numpy as np
    import pandas as pd

    eta = np.linspace(0.3, 0.9, 4)
    rows = pd.DataFrame({"trial": range(4), "task": "flat", "n_legs": 12, "eta": eta,
                         "study_tracking_error_mps": [0.8, 0.7, 0.6, 0.5],
                         "studypol_tracking_error_mps": [0.5, 0.6, 0.7, 0.8],
                         "mpc_tracking_error_mps": [0.4, 0.5, 0.6, 0.7]})
    row = summarize_audit(rows).iloc[0]
    assert row["spearman_mpc_tracking_error_mps"] == -1.0
    assert row["spearman_same_episodes_mpc_tracking_error_mps"] == 1.0
    assert abs(row["median_gap_mpc_tracking_error_mps"] - 0.1) < 1e-12
    assert "spearman_same_episodes_long_tracking_error_mps" not in row


def test_audit_figures_say_how_many_episodes_and_join_no_bodies(tmp_path, monkeypatch):
    """The study-wide references are on all eval episodes, the MPC on its first few: every axis and
    legend says which; one legend serves all panels; the eta figure draws markers, not lines."""
    import numpy as np
    import pandas as pd

    import codesign.analysis.audit_figures as audit_figures

    drawn = []
    real = audit_figures._save
    monkeypatch.setattr(audit_figures, "_save", lambda fig, path, **kw: (drawn.append(fig), real(fig, path, **kw))[1])
    eta = np.linspace(0.3, 0.9, 6)
    rows = pd.DataFrame({"trial": range(6), "task": "flat", "n_legs": [12, 12, 20, 20, 32, 32], "eta": eta,
                         "eval_episodes": 32, "config": "size=2,seed=0,factor=10,mpc=4x16@0.6,legs=all",
                         "study_tracking_error_mps": 0.9 - 0.8 * eta, "mpc_tracking_error_mps": 0.7 - 0.8 * eta,
                         "studypol_tracking_error_mps": 0.9 - 0.8 * eta, "long_tracking_error_mps": 0.88 - 0.8 * eta})
    audit_figures.audit_figure(rows, tmp_path / "a.png")
    audit_figures.eta_figure(rows, tmp_path / "e.png")
    panels, eta_fig = drawn
    long_ax, mpc_ax = panels.axes
    # One x for every panel: the study's controller on all its episodes; the MPC's y on its own 4.
    assert long_ax.get_xlabel().endswith("on 32 episodes") and long_ax.get_ylabel().endswith("32 episodes")
    assert mpc_ax.get_xlabel() == long_ax.get_xlabel() and mpc_ax.get_ylabel().endswith("4 episodes")
    assert mpc_ax.get_title() == "MPC reference (16 plans, 0.6 s)"
    # ... and the study's controller on those same 4 episodes, a cross above or below each MPC dot.
    crosses = [c for c in mpc_ax.collections if c.get_offsets().shape[0] and c.get_paths()
               and len(c.get_paths()[0].vertices) == 4]
    assert sorted(np.concatenate([c.get_offsets()[:, 1] for c in crosses]).round(6)) == sorted(
        rows.studypol_tracking_error_mps.round(6))
    assert any("study's controller on the MPC's 4 episodes" in t.get_text() for t in panels.legends[0].get_texts())
    assert all(ax.get_legend() is None for ax in panels.axes) and len(panels.legends) == 1
    assert [t.get_text() for t in panels.legends[0].get_texts()][:3] == ["12 legs", "20 legs", "32 legs"]
    names = [t.get_text() for t in eta_fig.legends[0].get_texts()]
    assert "study's controller, 32 episodes" in names and "MPC (16 plans, 0.6 s), 4 episodes" in names
    assert all(line.get_linestyle() == "None" for line in eta_fig.axes[0].lines)  # bodies are not joined


def test_an_audit_made_with_another_planner_than_todays_says_so(tmp_path, monkeypatch):
    """A kept audit whose MPC columns came from an earlier planner (the powered study's part 1: 16
    plans over 0.6 s) names it and today's planner-full in the panel title and the eta legend."""
    import numpy as np
    import pandas as pd

    import codesign.analysis.audit_figures as audit_figures

    drawn = []
    real = audit_figures._save
    monkeypatch.setattr(audit_figures, "_save", lambda fig, path, **kw: (drawn.append(fig), real(fig, path, **kw))[1])
    eta = np.linspace(0.3, 0.9, 4)
    rows = pd.DataFrame({"trial": range(4), "task": "flat", "n_legs": 12, "eta": eta, "eval_episodes": 32,
                         "config": "size=4,seed=0,factor=10,mpc=4x16@0.6,legs=all",
                         "study_tracking_error_mps": 0.9 - 0.8 * eta, "mpc_tracking_error_mps": 0.7 - 0.8 * eta,
                         "studypol_tracking_error_mps": 0.9 - 0.8 * eta})
    audit_figures.write_audit_figures(rows, tmp_path, planner=(64, 1.2))
    panels, eta_fig = drawn
    title = panels.axes[0].get_title().replace("\n", " ")
    assert title.startswith("MPC reference (16 plans, 0.6 s): the planner of the audit's time")
    assert "not this version's planner-full (64 plans, 1.2 s)" in title
    assert any("planner-full (64 plans, 1.2 s)" in t.get_text() for t in eta_fig.legends[0].get_texts())
    drawn.clear()
    audit_figures.write_audit_figures(rows, tmp_path, planner=(16, 0.6))
    assert drawn[0].axes[0].get_title() == "MPC reference (16 plans, 0.6 s)"


def test_an_audit_refuses_a_folder_another_process_writes(tiny_study):
    from codesign.study.storage import DriverLock

    before = (tiny_study / AUDIT_FILE).read_bytes() if (tiny_study / AUDIT_FILE).exists() else None
    with DriverLock(tiny_study):
        with pytest.raises(UserError, match="is writing this results folder"):
            run_audit(tiny_study, AuditConfig(size=1))
    after = (tiny_study / AUDIT_FILE).read_bytes() if (tiny_study / AUDIT_FILE).exists() else None
    assert after == before


def test_the_calibration_figure_tells_its_own_run_from_the_studys_rows(tmp_path, monkeypatch):
    """The calibration re-runs the controller: its dots are that run; the study's own rows of the same
    settings and episodes are another run, drawn as crosses and named so; without them the title says
    none are drawn."""
    import numpy as np
    import pandas as pd

    import matplotlib.figure

    import codesign.analysis.audit_figures as audit_figures

    drawn = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: (drawn.append(fig), real(fig, *a, **k))[1])
    eta = np.linspace(0.3, 0.9, 4)
    bodies = pd.DataFrame({"trial": range(4), "task": "flat", "n_legs": [12, 12, 20, 20], "eta": eta, "episodes": 4,
                           "controller": "planner", "tracking_error_mps": 0.8 - 0.5 * eta,
                           "full_tracking_error_mps": 0.6 - 0.5 * eta, "prior_tracking_error_mps": 0.85 - 0.5 * eta})
    study = pd.DataFrame({"trial": [0, 1, 3], "tracking_error_mps": [0.7, 0.6, 0.3]})
    audit_figures.calibration_figure(bodies, tmp_path / "c.png", "planner", study)
    fig = drawn[-1]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "planner, the study's rows (another run)" in labels and "planner (nominal model), calibration run" in labels
    crosses = [line for ax in fig.axes for line in ax.lines if line.get_marker() == "x"]
    assert sorted(np.concatenate([line.get_ydata() for line in crosses])) == [0.3, 0.6, 0.7]
    assert "crosses: the study's rows" in fig._suptitle.get_text()
    audit_figures.calibration_figure(bodies, tmp_path / "c.png", "planner-rounds1", None)
    fig = drawn[-1]
    assert "the study has no planner rows of these settings" in fig._suptitle.get_text()
    assert not [line for ax in fig.axes for line in ax.lines if line.get_marker() == "x"]


def test_the_calibration_figure_gives_each_task_its_own_row_and_draws_the_seed_range(tmp_path, monkeypatch):
    """Flat and leg-failure rows of a body are different runs: they go to panels of their own (one row
    per task), and with several seeds a body is one dot at the seeds' mean with a bar over their range."""
    import numpy as np
    import pandas as pd

    import matplotlib.figure

    import codesign.analysis.audit_figures as audit_figures

    drawn = []
    real = matplotlib.figure.Figure.savefig
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda fig, *a, **k: (drawn.append(fig), real(fig, *a, **k))[1])
    rows = [{"trial": t, "task": task, "n_legs": 12 if t < 2 else 20, "eta": 0.3 + 0.1 * t, "episodes": 4,
             "controller": "planner", "controller_seed": seed,
             "tracking_error_mps": base + 0.01 * seed + (0.2 if task == "leg_failure" else 0.0),
             "full_tracking_error_mps": 0.3, "prior_tracking_error_mps": 0.8}
            for t, base in enumerate([0.5, 0.45, 0.4, 0.35]) for task in ("flat", "leg_failure") for seed in (0, 1, 2)]
    study = pd.DataFrame({"trial": [0, 0], "task": ["flat", "leg_failure"], "tracking_error_mps": [0.51, 0.71]})
    audit_figures.calibration_figure(pd.DataFrame(rows), tmp_path / "c.png", "planner", study)
    fig = drawn[-1]
    titles = sorted(ax.get_title() for ax in fig.axes)
    assert titles == ["flat, 12 legs (2 bodies, up to 3 seeds each)", "flat, 20 legs (2 bodies, up to 3 seeds each)",
                      "leg failure, 12 legs (2 bodies, up to 3 seeds each)",
                      "leg failure, 20 legs (2 bodies, up to 3 seeds each)"]
    by_title = {ax.get_title(): ax for ax in fig.axes}
    lf = by_title["leg failure, 12 legs (2 bodies, up to 3 seeds each)"]
    dots = [line for line in lf.lines if line.get_marker() == "o"]
    assert len(dots) == 1 and np.allclose(dots[0].get_ydata(), [0.71, 0.66])  # seed means, leg failure's own
    bars = lf.collections[0].get_segments()
    assert np.allclose(sorted(seg[1][1] - seg[0][1] for seg in bars), [0.02, 0.02])  # seeds 0..2 span 0.02 m/s
    crosses = [line for line in lf.lines if line.get_marker() == "x"]
    assert np.allclose(crosses[0].get_ydata(), [0.71])  # the study's leg-failure row, not its flat one
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(labels) == len(set(labels)) == 4


@pytest.mark.skipif(not (Path(__file__).parents[2] / "results" / "redundancy-small-v2"
                         / "calibration_planner_bodies.parquet").is_file(), reason="no v2 calibration")
def test_the_v2_calibration_finds_the_studys_planner_rows_of_its_settings_only():
    """The study's planner rows match the calibration's settings and episodes on all 24 panel bodies;
    the one-round calibration's settings match none of them."""
    import pandas as pd

    from codesign.cli.calibrate_cmd import study_rows

    root = Path(__file__).parents[2] / "results" / "redundancy-small-v2"
    rows = study_rows(root, pd.read_parquet(root / "calibration_planner_bodies.parquet"))
    assert len(rows) == 24
    assert study_rows(root, pd.read_parquet(root / "calibration_planner-rounds1_bodies.parquet")).empty
