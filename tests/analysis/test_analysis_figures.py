from __future__ import annotations

import os
import shutil
from pathlib import Path
import subprocess
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from codesign.analysis import figures, load, with_designs
from codesign.analysis.figures import _common, clouds, folder, isotropy, metrics, redundancy, training
from codesign.analysis.style import leg_colors, output_paths, save
from codesign.errors import UserError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _check_file(path):
    assert path.is_file() and path.stat().st_size > 1000, path
    head = path.read_bytes()[:8]
    if path.suffix == ".png":
        assert head == PNG_MAGIC, path
    else:
        assert path.suffix == ".pdf" and head.startswith(b"%PDF-"), path


@pytest.fixture(scope="module")
def all_figures(results_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("figures")
    # PNG only and fewer directions: PDF output and the default resolution are tested elsewhere.
    return out, figures.write_all(results_dir, out, formats=("png",), n_directions=256)


@pytest.mark.slow
def test_write_all_draws_every_figure_the_data_supports(all_figures):
    out, report = all_figures
    assert report.skipped == []
    names = sorted({p.stem for p in report.written})
    assert names == sorted(figures.FIGURES)
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.png" for n in figures.FIGURES)
    for path in report.written:
        _check_file(path)


@pytest.mark.slow
def test_write_all_skips_with_reasons(results_dir, tmp_path):
    root = tmp_path / "study"
    shutil.copytree(results_dir, root)
    (root / "learning_curves.parquet").unlink()
    ev = pq.read_table(root / "evaluations.parquet")
    pq.write_table(ev.slice(0, 0), root / "evaluations.parquet")  # nothing completed yet
    report = figures.write_all(root, formats=("png",), n_directions=128)
    assert sorted(p.name for p in report.written) == ["fig3a_acceleration_clouds.png", "fig3b_isotropy_vs_legs.png",
                                                      "figS2_ranked_configurations.png"]
    assert all(p.parent == root / "figures" for p in report.written)
    assert dict(report.skipped) == {
        "fig4_metrics_vs_legs": "needs evaluated symmetric designs (generator thomson or polyhedron) at two or more "
                                "leg counts, found 0",
        "fig5_isotropy_vs_metrics": "no evaluations (no COMPLETE trials)",
        "figS3_redundancy": "needs finite relative_distance_error at two or more leg counts",
        "learning_curves": f"no learning_curves.parquet in {root}",
        "fig_leg_effects": "needs finite relative_distance_error at two or more leg counts",
        "fig_predictors": "needs finite relative_distance_error at two or more leg counts",
    }
    for p in report.written:
        _check_file(p)


def test_clouds_of_specs_write_the_requested_file(tmp_path):
    written = figures.acceleration_clouds(["octahedron", "dodecahedron"], tmp_path / "c.png", n_directions=256)
    assert written == [tmp_path / "c.png"]
    _check_file(written[0])
    both = figures.acceleration_clouds(["thomson:12"], tmp_path / "stem", n_directions=128)
    assert both == [tmp_path / "stem.png", tmp_path / "stem.pdf"]
    for p in both:
        _check_file(p)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.png", "stem.pdf", "stem.png"]  # no temporary files left


def test_figure_functions_on_tables(results_dir, tmp_path):
    trials, evaluations = load(results_dir)
    ev = with_designs(trials, evaluations)
    table = pd.DataFrame({"n_legs": [6, 8, 10, 12], "eta": [0.58, 0.80, 0.82, 0.85]})
    for paths in (
        figures.isotropy_vs_legs(tmp_path / "b.png", table),
        figures.metrics_vs_legs(ev, tmp_path / "m.pdf", metrics=["cot"]),
        figures.isotropy_vs_metrics(ev[ev.task == "flat"], tmp_path / "e.png", metrics=["success_rate"]),
        figures.redundancy_boxplots(ev, tmp_path / "r.png", bins=5, range=(0.4, 1.0)),
    ):
        assert len(paths) == 1
        _check_file(paths[0])


def test_redundancy_boxplots_with_significant_pairs(tmp_path):
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"n_legs": np.repeat([12, 20, 32], 60), "eta": rng.uniform(0.3, 0.9, 180),
                       "relative_distance_error": rng.normal(0, 0.05, 180) + np.repeat([0.5, 0.5, 0.2], 60)})
    (path,) = figures.redundancy_boxplots(df, tmp_path / "s3.png", bins=3)
    _check_file(path)


def test_figure_errors(tmp_path):
    with pytest.raises(UserError) as exc:
        output_paths(tmp_path / "f.svg", None)
    assert str(exc.value) == f"{tmp_path / 'f.svg'}: unsupported figure format '.svg'; expected .png or .pdf"
    with pytest.raises(UserError, match="^acceleration_clouds: no morphologies given$"):
        figures.acceleration_clouds([], tmp_path / "x.png")
    with pytest.raises(UserError, match="^redundancy_boxplots: no finite 'relative_distance_error' values$"):
        figures.redundancy_boxplots(pd.DataFrame({"n_legs": [12], "eta": [0.5], "relative_distance_error": [np.nan]}),
                                    tmp_path / "x.png")
    one = pd.DataFrame({"n_legs": [12], "directions": [np.eye(3).ravel().tolist() * 2], "eta": [0.5],
                        "thomson_energy": [10.0]})
    with pytest.raises(UserError, match="^ranked_configurations: needs at least two distinct designs"):
        figures.ranked_configurations(one, tmp_path / "x.png")
    assert not list(tmp_path.iterdir())


def test_figures_render_headless_without_pyplot(tmp_path):
    code = (
        "import sys\n"
        "import codesign, codesign.analysis\n"
        "assert 'matplotlib' not in sys.modules, 'codesign.analysis imported matplotlib'\n"
        "from codesign.analysis import figures\n"
        "figures.acceleration_clouds(['octahedron'], sys.argv[1], n_directions=64)\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'a figure went through pyplot'\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["MPLBACKEND"] = "TkAgg"  # a GUI backend that cannot start here: figures must not depend on it
    target = tmp_path / "o.pdf"
    subprocess.run([sys.executable, "-c", code, str(target)], check=True, env=env, timeout=120)
    _check_file(target)


def test_figures_are_byte_reproducible(tmp_path):
    # Committed figures must regenerate identically from the same tables (no timestamps inside).
    table = pd.DataFrame({"n_legs": [6, 8, 10], "eta": [0.5, 0.8, 0.81]})
    first = figures.isotropy_vs_legs(tmp_path / "a", table)
    second = figures.isotropy_vs_legs(tmp_path / "b", table)
    assert [p.read_bytes() for p in first] == [p.read_bytes() for p in second]


# --- figures show only what they claim ------------------------------------------------

@pytest.fixture
def captured(monkeypatch):
    """The Figure objects the figure functions save (drawn, so text extents are final)."""
    figs = []
    real = save

    def keep(fig, path, formats=None):
        fig.canvas.draw()
        figs.append(fig)
        return real(fig, path, formats)

    for family in (clouds, isotropy, metrics, redundancy, training):  # each family saves through its own name
        monkeypatch.setattr(family, "save", keep)
    return figs


def _labels_fit_their_panels(fig):
    """No axis label is taller than its panel or runs into another panel's label."""
    renderer = fig.canvas.get_renderer()
    boxes = []
    for ax in fig.axes:
        box, panel = ax.yaxis.label.get_window_extent(renderer), ax.get_window_extent(renderer)
        assert box.height <= panel.height + 1.0, ax.get_ylabel()
        boxes.append(box)
    assert not _overlaps(boxes)


def _overlaps(boxes):
    return [(i, j) for i in range(len(boxes)) for j in range(i + 1, len(boxes)) if boxes[i].overlaps(boxes[j])]


def test_acceleration_clouds_pick_only_simulated_trials(results_dir):
    trials, _ = load(results_dir)
    assert (trials["state"] != "COMPLETE").any()
    _, titles = folder._cloud_choice(trials)
    complete = set(trials.loc[trials["state"] == "COMPLETE", "trial"])
    picked = {int(t.split()[1].rstrip(":")) for t in titles}
    assert picked and picked <= complete


def test_redundancy_count_labels_are_readable_with_many_groups(captured, tmp_path):
    # The symmetric study's case: many leg counts, 0-1 robots per box.
    rng = np.random.default_rng(0)
    legs = np.arange(6, 42, 2)
    df = pd.DataFrame({"n_legs": np.repeat(legs, 2), "eta": rng.uniform(0.5, 0.95, 2 * legs.size),
                       "relative_distance_error": rng.uniform(0, 1, 2 * legs.size)})
    figures.redundancy_boxplots(df, tmp_path / "s3.png", bins=4)
    (fig,) = captured
    ax = fig.axes[0]
    renderer = fig.canvas.get_renderer()
    counts = [t for t in ax.texts if t.get_text().isdigit()]
    assert counts and all(1 <= int(t.get_text()) <= df.shape[0] for t in counts)  # no empty boxes labelled
    assert sum(int(t.get_text()) for t in counts) == len(df)
    assert _overlaps([t.get_window_extent(renderer) for t in counts]) == []


def _panel_texts(fig):
    return [t.get_text() for ax in fig.axes for t in ax.texts]


def _legend_texts(fig):
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def test_symmetric_designs_are_marked_without_labels_that_could_overlap(captured, tmp_path):
    # The symmetric study: every design is symmetric, 18 leg counts close together.
    legs = np.arange(6, 42, 2)
    df = pd.DataFrame({"task": "flat", "n_legs": legs, "eta": 0.85 + 0.003 * np.arange(legs.size),
                       "relative_distance_error": 0.2 + 0.002 * np.arange(legs.size), "symmetric": True})
    figures.isotropy_vs_metrics(df, tmp_path / "f5.png", metrics=["relative_distance_error"])
    # A redundancy study: three references among sampled bodies, two of them nearly on top of each other.
    rng = np.random.default_rng(1)
    sampled = pd.DataFrame({"task": "flat", "n_legs": np.repeat([12, 20, 32], 20), "eta": rng.uniform(0.5, 0.85, 60),
                            "relative_distance_error": rng.uniform(0.1, 0.9, 60), "symmetric": False})
    refs = pd.DataFrame({"task": "flat", "n_legs": [12, 20, 32], "eta": [0.853, 0.908, 0.910],
                         "relative_distance_error": [0.35, 0.14, 0.145], "symmetric": True,
                         "morphology": ["thomson:12", "thomson:20", "thomson:32"]})
    figures.isotropy_vs_metrics(pd.concat([sampled.assign(morphology="x"), refs]), tmp_path / "f5b.png",
                                metrics=["relative_distance_error"])
    many, few = captured
    for fig in (many, few):
        assert _panel_texts(fig) == []  # nothing placed in the panels: no overlaps, no "left out" notes
    assert "symmetric (Argus) design, ringed, filled by leg count (18)" in _legend_texts(many)
    assert {"Argus 12", "Argus 20", "Argus 32"} <= set(_legend_texts(few))
    markers = {tuple(np.round(c.get_paths()[0].vertices, 3).ravel()) for c in few.axes[0].collections[-3:]}
    assert len(markers) == 3  # one marker shape per reference design


def test_redundancy_boxplots_show_the_true_bin_edges_and_explain_only_what_is_drawn(captured, tmp_path):
    from codesign.analysis.stats import Binning

    assert figures.edge_labels([0.505, 0.59, 0.675, 0.76, 0.845]) == ["0.505", "0.590", "0.675", "0.760", "0.845"]
    assert figures.edge_labels([0.25, 0.5, 0.75]) == ["0.25", "0.50", "0.75"]
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"task": "flat", "n_legs": np.repeat([12, 20], 40), "eta": rng.uniform(0.505, 0.845, 80),
                       "relative_distance_error": np.r_[rng.normal(0.7, 0.05, 40), rng.normal(0.3, 0.05, 40)]})
    binning = Binning(metric="eta", bins=4, range=(0.505, 0.845), source="quotas")
    figures.redundancy_boxplots(df, tmp_path / "s3.png", binning=binning)
    # One bin whose cells are too small for any pair to reach p < 0.05: it is greyed and explained.
    thin = pd.concat([df[df["eta"] > 0.6], df[df["eta"] <= 0.6].groupby("n_legs").head(2)])
    figures.redundancy_boxplots(thin, tmp_path / "s3b.png", binning=binning)
    full, greyed = captured
    ticks = [t.get_text() for t in full.axes[0].get_xticklabels()]
    assert ticks == ["0.505–0.590", "0.590–0.675", "0.675–0.760", "0.760–0.845"]
    assert "Grey" not in full._suptitle.get_text() and "Grey" in greyed._suptitle.get_text()
    assert "Brackets" in full._suptitle.get_text()
    # Two robots per cell: no pair can differ, so no bracket is drawn and the caption says so.
    figures.redundancy_boxplots(df.groupby(["n_legs", pd.cut(df["eta"], [0.505, 0.59, 0.675, 0.76, 0.845])],
                                           observed=True).head(2), tmp_path / "s3c.png", binning=binning)
    caption = captured[2]._suptitle.get_text()
    assert "Brackets" not in caption and "No pair differs at p<0.05" in caption and "Grey" in caption
    renderer = full.canvas.get_renderer()
    page = full.bbox
    for fig in (full, greyed):
        for text in [fig._suptitle, *(ax.title for ax in fig.axes)]:
            box = text.get_window_extent(renderer)
            assert box.x0 >= page.x0 and box.x1 <= page.x1, text.get_text()  # no title runs off the page


def test_leg_effects_name_the_metric_say_which_way_is_better_and_mark_thin_data(captured, tmp_path):
    rng = np.random.default_rng(2)
    dense = rng.uniform(0.3, 0.9, 120)
    sparse = np.r_[rng.uniform(0.3, 0.6, 4), rng.uniform(0.6, 0.9, 80)]  # 20 legs: few robots below 0.6
    df = pd.DataFrame({"task": "flat", "n_legs": np.r_[np.full(dense.size, 12), np.full(sparse.size, 20)],
                       "eta": np.r_[dense, sparse]})
    df["relative_distance_error"] = 1.0 - df["eta"] - 0.1 * (df["n_legs"] == 20) + rng.normal(0, 0.03, len(df))
    figures.leg_effect_curves(df, tmp_path / "le.png", metric="relative_distance_error")
    (fig,) = captured
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert all("_" not in y for y in ylabels), ylabels  # no raw column names
    assert "rank fraction of relative distance error (–)" in ylabels[1].replace("\n", " ")
    _labels_fit_their_panels(fig)
    assert all("below 0: more legs better" in [t.get_text() for t in ax.texts] for ax in fig.axes)
    for ax in fig.axes:
        dashed = [ln for ln in ax.lines if ln.get_linestyle() == "--" and np.isfinite(ln.get_ydata()).any()]
        assert dashed, "thin stretch not marked"
        x = np.asarray(dashed[0].get_xdata())[np.isfinite(dashed[0].get_ydata())]
        assert x.max() < 0.65  # only where the 20-leg bodies are few
    assert any(t.startswith("thin: < 5 robots") for t in _legend_texts(fig))


def test_learning_curves_start_at_the_starts_score(captured, results_dir, tmp_path):
    from codesign.analysis import load_learning_curves

    trials, evaluations = load(results_dir)
    curves = load_learning_curves(results_dir)
    new = curves.assign(policy=curves["best"], val=-curves["best"].abs(), sim_steps=1000 * (curves["generation"] + 1))
    start = evaluations[["trial", "task"]].assign(train_init_val=-1.5 - 0.001 * evaluations["trial"])
    figures.learning_curves(new, tmp_path / "lc.png", trials=trials, start=start)
    (fig,) = captured
    top = fig.axes[0]  # flat, validation score against physics steps
    at_zero = {round(float(y), 6) for ln in top.lines for x, y in zip(ln.get_xdata(), ln.get_ydata()) if x == 0.0}
    done = set(trials.loc[trials["state"] == "COMPLETE", "trial"])
    wanted = {round(-1.5 - 0.001 * t, 6) for t in start.loc[start["task"] == "flat", "trial"] if t in done}
    assert wanted and wanted <= at_zero


def test_acceleration_clouds_never_show_one_body_twice():
    assert [p for _, p in folder._cloud_positions(1)] == [0]
    assert [p for _, p in folder._cloud_positions(2)] == [0, 1]
    assert [p for _, p in folder._cloud_positions(7)] == [0, 3, 6]
    trials = pd.DataFrame({"trial": [10, 11, 12, 13], "state": "COMPLETE", "n_legs": [20, 20, 32, 12],
                           "eta": [0.3, 0.6, 0.5, 0.7], "generator": "random", "morphology": "m",
                           "directions": [np.eye(3).ravel().tolist() * 2] * 4})
    _, titles = folder._cloud_choice(trials.assign(directions=[None] * 4).assign(
        directions=lambda d: [_common._as_morphology(f"thomson:{n}").directions.ravel().tolist() for n in d["n_legs"]]))
    numbers = [t.split()[1] for t in titles]
    assert len(numbers) == len(set(numbers)) == 4
    assert "trial 10 (lower η of 2)" in titles and "trial 13 (only body)" in titles


def test_learning_curves_say_what_the_fitness_is(captured, results_dir, tmp_path):
    from codesign.analysis import load_learning_curves

    trials, _ = load(results_dir)
    curves = load_learning_curves(results_dir)
    figures.learning_curves(curves, tmp_path / "old.png", trials=trials,
                            fitness={"flat": "return", "leg_failure": "success"})
    ylabels = [ax.get_ylabel() for ax in captured[0].axes]
    assert "best training fitness:\nsuccess fraction (–)" in ylabels
    assert "best training fitness:\nepisode return (Table S3 reward)" in ylabels
    new = curves.assign(policy=curves["best"], val=-curves["best"].abs(), sim_steps=1000 * (curves["generation"] + 1))
    figures.learning_curves(new, tmp_path / "new.png", trials=trials,
                            val_metric={"flat": "relative_distance_error", "leg_failure": "relative_distance_error"})
    top = captured[1].axes[0]
    assert top.get_ylabel() == "validation score:\n−relative distance error (–)"
    assert top.get_xlabel().startswith("physics steps")
    # Only COMPLETE trials are drawn: a FAIL trial's curve is left out.
    failed = int(trials.loc[trials["state"] == "FAIL", "trial"].iloc[0])
    with_fail = pd.concat([curves, curves[curves["trial"] == curves["trial"].iloc[0]].assign(trial=failed)])
    figures.learning_curves(with_fail, tmp_path / "f.png", trials=trials)
    per_trial = len(captured[2].axes[0].lines) - curves.loc[curves["task"] == "flat", "trial"].nunique()
    assert per_trial == len(leg_colors(trials["n_legs"]))  # the medians, and no line for the FAIL trial


@pytest.mark.slow
def test_write_all_draws_from_complete_trials_only(results_dir, tmp_path, monkeypatch):
    seen = {}
    real = figures.ranked_configurations

    def spy(trials, path, **kw):
        seen["states"] = set(trials["state"])
        return real(trials, path, **kw)

    monkeypatch.setattr(folder, "ranked_configurations", spy)
    report = figures.write_all(results_dir, tmp_path / "f", formats=("png",), n_directions=64)
    assert seen["states"] == {"COMPLETE"}
    assert {"fig_leg_effects", "fig_predictors"} <= {p.stem for p in report.written}


def test_leg_colours_are_distinct_however_many_leg_counts():
    for counts in (range(4, 14, 2), range(6, 42, 2)):
        colours = leg_colors(counts)
        assert len(set(colours.values())) == len(colours) == len(counts)


def test_predictor_bars_label_each_panel_within_its_height(captured, results_dir, tmp_path):
    trials, evaluations = load(results_dir)
    ev = with_designs(trials, evaluations).merge(trials[["trial", "eta_ellipsoid"]], on="trial")
    figures.predictor_comparison(ev, tmp_path / "pred.png")
    (fig,) = captured
    assert [ax.get_ylabel() for ax in fig.axes][:2] == ["|Spearman ρ|\nwith the metric (–)",
                                                       "cross-validated R²\nof a monotone fit (–)"]
    _labels_fit_their_panels(fig)


def test_isotropy_against_legs_starts_its_y_axis_at_zero(captured, tmp_path):
    """Fig. 3B's eta runs 0.58-0.97: an axis cut at the lowest value would exaggerate the plateau."""
    table = pd.DataFrame({"n_legs": [6, 8, 10, 12, 14], "eta": [0.58, 0.80, 0.82, 0.85, 0.86]})
    figures.isotropy_vs_legs(tmp_path / "b.png", table)
    (fig,) = captured
    assert fig.axes[0].get_ylim() == (0.0, 1.0)


def test_metrics_against_legs_name_only_what_they_draw_and_leave_out_bars_on_few_episodes(captured, tmp_path):
    """Fig. 4 of the symmetric study: one design per leg count. On 64 episodes each point has its
    stored 95% interval and the caption says only that; on the planner's 4 the intervals would cover
    the panels, so no bar is drawn and each panel's title gives their sizes."""
    legs = np.arange(6, 20, 2)
    base = pd.DataFrame({"task": "flat", "n_legs": legs, "tracking_error_mps": 0.8 - 0.04 * (legs - 6)})
    wide = base.assign(tracking_error_mps_lo=base.tracking_error_mps - 0.4, tracking_error_mps_hi=base.tracking_error_mps + 0.4)
    figures.metrics_vs_legs(wide.assign(episodes=64), tmp_path / "m64.png", metrics=["tracking_error_mps"])
    figures.metrics_vs_legs(wide.assign(episodes=4), tmp_path / "m4.png", metrics=["tracking_error_mps"])
    many, few = captured
    for fig in (many, few):
        assert "several" not in fig._suptitle.get_text() and "IQR" not in fig._suptitle.get_text()
    assert "stored 95% interval" in many._suptitle.get_text() and many.axes[0].get_title() == ""
    assert "no bar" in few._suptitle.get_text()
    assert few.axes[0].get_title().replace("\n", " ") == "95% intervals not drawn; half-widths: median 0.4, largest 0.4"

    def bar_heights(fig):
        segs = [s for c in fig.axes[0].collections for s in c.get_segments()]
        return [abs(s[1][1] - s[0][1]) for s in segs]

    assert max(bar_heights(few), default=0.0) == 0.0 and min(bar_heights(many)) > 0.5
    # Several designs at a leg count: median and IQR, and the caption says that instead.
    figures.metrics_vs_legs(pd.concat([base, base.assign(tracking_error_mps=base.tracking_error_mps + 0.1)]),
                            tmp_path / "m2.png", metrics=["tracking_error_mps"])
    assert captured[2]._suptitle.get_text().startswith("several designs per point: their median and IQR")


def test_redundancy_boxplots_draw_no_tests_on_a_few_shared_episodes_and_say_why(captured, tmp_path):
    """The planner's Fig. S3: every body played the same 4 episodes, so its bodies are not independent
    samples: no brackets, no grey bins, and the caption says why. On 32 shared episodes the brackets
    stay and the caption says that the bodies share them; on episodes of every body's own it says
    nothing of the kind."""
    rng = np.random.default_rng(0)
    df = pd.DataFrame({"task": "flat", "n_legs": np.repeat([12, 20], 40), "eta": rng.uniform(0.5, 0.8, 80),
                       "relative_distance_error": np.r_[rng.normal(0.7, 0.05, 40), rng.normal(0.3, 0.05, 40)],
                       "eval_seed": 7})
    figures.redundancy_boxplots(df.assign(episodes=4), tmp_path / "p.png", bins=2)
    figures.redundancy_boxplots(df.assign(episodes=32), tmp_path / "c.png", bins=2)
    figures.redundancy_boxplots(df.assign(episodes=4, eval_draw="per_body"), tmp_path / "b.png", bins=2)
    planner, cmaes, own = captured
    caption = planner._suptitle.get_text().replace("\n", " ")
    assert "No tests drawn: every body played the same 4 held-out episodes" in caption and "Brackets" not in caption
    assert not [t for t in planner.axes[0].texts if "*" in t.get_text()]
    assert "Brackets" in cmaes._suptitle.get_text() and [t for t in cmaes.axes[0].texts if "*" in t.get_text()]
    assert "share their 32 held-out episodes" in cmaes._suptitle.get_text().replace("\n", " ")
    assert "share" not in own._suptitle.get_text() and "Brackets" in own._suptitle.get_text()


def test_leg_effects_read_like_the_conclusion_table_and_key_only_what_they_draw(captured, tmp_path):
    """By default the figure fits the conclusion table's model (tracking error, cubic in eta, OLS/HC3)
    and marks its eta point; with every eta well covered no thin or extrapolated stretch is drawn and
    the legend has no key for them; on a shared draw the caption says the bands count bodies only."""
    from codesign.analysis.conclusions import ETA_FIXED
    from codesign.analysis.models import leg_effects

    rng = np.random.default_rng(3)
    n = 150
    df = pd.DataFrame({"task": "flat", "n_legs": np.repeat([12, 20], n), "eta": np.tile(np.linspace(0.4, 0.9, n), 2),
                       "episodes": 4, "eval_seed": 5})
    df["tracking_error_mps"] = 0.9 - 0.6 * df["eta"] - 0.05 * (df["n_legs"] == 20) + rng.normal(0, 0.02, len(df))
    figures.leg_effect_curves(df, tmp_path / "le.png")
    (fig,) = captured
    keys = _legend_texts(fig)
    assert not any(k.startswith("thin") or k.startswith("extrapolated") for k in keys), keys
    assert f"η {ETA_FIXED:g}: the conclusion table's point" in keys
    caption = fig._suptitle.get_text().replace("\n", " ")
    assert caption.startswith("tracking error ~ cubic(η)") and "bands count the robots only" in caption
    # The drawn OLS curve is the conclusion table's estimate at its eta.
    line = next(ln for ln in fig.axes[0].lines if ln.get_label() == "20 vs 12 legs")
    x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
    want = leg_effects(df, "tracking_error_mps", eta_at=(ETA_FIXED,), smooth="poly3", pairs=[(12, 20)], rank=False)
    assert abs(np.interp(ETA_FIXED, x, y) - float(want.effect.iloc[0])) < 2e-3


@pytest.mark.parametrize("protocols, panels", [(("legs_off",), 1), (("legs_off", "payload"), 2),
                                               (("legs_off", "payload", "push"), 3), (("flat",), 0)])
def test_the_robot_eval_figure_draws_the_panels_of_the_protocols_run(monkeypatch, tmp_path, protocols, panels):
    """A folder of one protocol draws one panel, not three empty ones beside it."""
    from codesign.analysis.figures import robot_eval as fig_mod

    drawn = []
    monkeypatch.setattr(fig_mod, "save", lambda fig, path, formats=None: drawn.append(fig) or [Path(path)])
    rows = [{"protocol": p, "controller": "cmaes", "n_legs": n, "level": float(level), "figure": 0.5,
             "figure_low": 0.4, "figure_high": 0.6, "paper": float("nan")}
            for p in protocols for n in (12, 20) for level in ((0,) if p == "push" else (0, 1, 2))]
    written = fig_mod.robot_eval_figure(pd.DataFrame(rows), tmp_path / "f")
    assert len(written) == (1 if panels else 0)
    if panels:
        visible = [ax for ax in drawn[0].axes if ax.get_visible()]
        assert len(visible) == panels
        assert all(ax.get_title(loc="left") for ax in visible)
