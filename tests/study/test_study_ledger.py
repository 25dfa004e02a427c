"""The cost ledger (codesign.study.ledger): what a body will cost before any has finished, from the
evaluation rows of earlier studies. Rows are fed as small tables; nothing is simulated."""

from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from codesign.study.ledger import body_seconds, read_ledger
from codesign.study.spec import load_spec
from study.study_fixtures import write_spec


def _folder(root, name, rows, training=None, overrides=None):
    """A results folder with a spec.yaml and an evaluations table of ``rows``."""
    folder = root / name
    folder.mkdir(parents=True)
    spec = {"name": name, "training": training or {"sim_steps": 500000}, "task_overrides": overrides or {}}
    (folder / "spec.yaml").write_text(yaml.safe_dump(spec))
    pd.DataFrame(rows).to_parquet(folder / "evaluations.parquet")
    return folder


def _row(n_legs, core, task="flat", kind="cmaes", settings=None, episodes=32, train=0.95):
    return {"trial": 0, "task": task, "n_legs": n_legs, "controller_type": kind,
            "controller_settings": None if settings is None else json.dumps(settings),
            "core_seconds": core, "train_seconds": train * core, "eval_seconds": (1 - train) * core,
            "episodes": episodes}


@pytest.fixture
def study(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    root = tmp_path / "results"
    root.mkdir()

    def make(body="tasks: [flat]\ntraining: {sim_steps: 250000}\nevaluation: {episodes: 32}\n"):
        return load_spec(write_spec(tmp_path, body, output="results/new"))
    return root, make


def test_rows_of_other_studies_scale_to_this_studys_budget(study):
    root, make = study
    # Legacy rows (no settings recorded): their folder's training.sim_steps is their budget, 500000.
    _folder(root, "old", [_row(12, 20.0), _row(12, 22.0), _row(12, 24.0), _row(20, 40.0)])
    spec = make()
    ledger = read_ledger(spec.output_dir)
    assert len(ledger) == 4 and ledger.sources == (str(root / "old"),)
    est = body_seconds(ledger, spec)
    # Half the training budget, the same evaluation: 95% of the median (22 s) halved plus its 5%.
    assert est[12] == pytest.approx(22.0 * (0.95 * 0.5 + 0.05))
    assert est[20] == pytest.approx(40.0 * (0.95 * 0.5 + 0.05))


def test_the_evaluation_share_scales_with_episodes_and_episode_length(study):
    root, make = study
    _folder(root, "old", [_row(12, 10.0, episodes=16), _row(20, 10.0, episodes=16)],
            training={"sim_steps": 250000}, overrides={"flat": {"duration_s": 5.0}})
    spec = make("tasks: [flat]\ntraining: {sim_steps: 250000}\nevaluation: {episodes: 64}\n"
                "task_overrides: {flat: {duration_s: 10.0}}\n")
    est = body_seconds(read_ledger(spec.output_dir), spec)
    assert est[12] == pytest.approx(10.0 * (0.95 + 0.05 * 8))  # 4x the episodes, 2x their length


def test_each_task_and_controller_of_a_body_is_summed(study):
    root, make = study
    _folder(root, "old", [_row(n, 10.0, task=t) for n in (12, 20) for t in ("flat", "leg_failure")])
    spec = make("tasks: [flat, leg_failure]\ntraining: {sim_steps: 500000}\nevaluation: {episodes: 32}\n")
    assert body_seconds(read_ledger(spec.output_dir), spec) == {12: pytest.approx(20.0), 20: pytest.approx(20.0)}


def test_rows_with_other_settings_or_leg_counts_are_not_used(study):
    root, make = study
    spec = make()
    from codesign.control.registry import make_controller

    mine = make_controller("cmaes", spec.controllers[0].settings).recorded_settings()
    other = {**mine, "population": mine["population"] * 2}
    _folder(root, "other", [_row(12, 10.0, settings=other), _row(20, 10.0, settings=other)])
    assert body_seconds(read_ledger(spec.output_dir), spec) == {}  # another population: no estimate
    _folder(root, "same", [_row(12, 10.0, settings={**mine, "sim_steps": 500000})])
    est = body_seconds(read_ledger(spec.output_dir), spec)
    assert set(est) == {12}  # no 20-leg row: that leg count is unknown (and so is the mean, Costs)


def test_the_studys_own_rows_come_first(study):
    root, make = study
    spec = make()
    _folder(root, "old", [_row(12, 100.0), _row(20, 100.0)])
    own = _folder(root, "new", [_row(12, 10.0), _row(20, 10.0)], training={"sim_steps": 250000})
    ledger = read_ledger(spec.output_dir)
    assert ledger.sources == (str(own),)
    assert body_seconds(ledger, spec)[12] == pytest.approx(10.0)


def test_a_damaged_folder_is_left_out(study):
    root, make = study
    bad = root / "bad"
    bad.mkdir()
    (bad / "spec.yaml").write_text("name: bad\n")
    (bad / "evaluations.parquet").write_bytes(b"garbage")
    _folder(root, "old", [_row(12, 10.0), _row(20, 10.0)])
    spec = make()
    assert read_ledger(spec.output_dir).sources == (str(root / "old"),)
