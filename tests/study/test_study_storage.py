"""The driver's storage edges: results without their journal, a stale journal lock, a torn journal."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import optuna
import pandas as pd
import pytest

from codesign.errors import UserError
from codesign.study.driver import JOURNAL_FILE, RESULT_FILES, run_study
from codesign.study.evaluators import FakeEvaluator
from codesign.study.spec import load_spec

from study_fixtures import write_spec

optuna.logging.set_verbosity(optuna.logging.WARNING)

BODY = "seed: 4\nn_trials: 6\ntasks: []\n"  # surrogate only: no simulation, about a second


def run(directory: Path, body: str = BODY, overrides=(), **kw):
    spec = load_spec(write_spec(directory, body, output="out"), overrides)
    notes = io.StringIO()
    summary = run_study(spec, FakeEvaluator(), progress=False, stream=notes, **kw)
    return spec, summary, notes.getvalue()


def snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


# -- results without the journal that made them ----------------------------------------------

@pytest.mark.parametrize("journal", ["missing", "empty"])
def test_results_without_their_journal_are_refused_and_left_alone(tmp_path, journal):
    spec, _, _ = run(tmp_path)
    path = spec.output_dir / JOURNAL_FILE
    if journal == "missing":
        path.unlink()  # as in a committed results folder: optuna.journal* is git-ignored
    else:
        path.write_bytes(b"")
    before = snapshot(spec.output_dir)
    with pytest.raises(UserError) as err:
        run(tmp_path, overrides=["n_trials=1"])
    why = "no journal" if journal == "missing" else "an empty journal"
    assert str(err.value) == (
        f"{spec.output_dir}: holds results (trials.parquet, evaluations.parquet, learning_curves.parquet, meta.json, "
        f"spec.yaml) but {why} (study 't'), so this run cannot continue them and would overwrite them; to continue, "
        "put back the optuna.journal that made them (committed results folders leave optuna.journal* out), else set "
        "another output")
    assert snapshot(spec.output_dir) == before  # nothing written, not even a journal
    assert len(pd.read_parquet(spec.output_dir / "trials.parquet")) == 6


def test_a_journal_of_another_study_is_refused(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    spec, _, _ = run(tmp_path / "a")
    other, _, _ = run(tmp_path / "b", BODY.replace("seed: 4", "name: other\nseed: 4"))
    shutil.copy(other.output_dir / JOURNAL_FILE, spec.output_dir / JOURNAL_FILE)
    before = snapshot(spec.output_dir)
    with pytest.raises(UserError, match=r"holds results .* but a journal with no record of this study \(study 't'\)"):
        run(tmp_path / "a")
    assert snapshot(spec.output_dir) == before


def test_an_older_journal_of_the_same_study_is_refused(tmp_path):
    # Same spec, but a journal copied from a shorter run: the tables hold trials it does not.
    (tmp_path / "short").mkdir()
    short, _, _ = run(tmp_path / "short", overrides=["n_trials=2"])
    spec, _, _ = run(tmp_path)
    shutil.copy(short.output_dir / JOURNAL_FILE, spec.output_dir / JOURNAL_FILE)
    before = snapshot(spec.output_dir)
    with pytest.raises(UserError) as err:
        run(tmp_path)
    assert str(err.value) == (f"{spec.output_dir / 'trials.parquet'}: has 6 trials but "
                              f"{(spec.output_dir / JOURNAL_FILE).absolute()} only 2: it is not the storage that made "
                              "these results; put that one back, else set another output")
    assert snapshot(spec.output_dir) == before


def test_tables_of_another_spec_beside_this_journal_are_refused(tmp_path):
    (tmp_path / "b").mkdir()
    spec, _, _ = run(tmp_path)
    other, _, _ = run(tmp_path / "b", BODY.replace("seed: 4", "seed: 5"))
    shutil.copy(other.output_dir / "meta.json", spec.output_dir / "meta.json")
    with pytest.raises(UserError, match=r"meta.json: spec_hash: '[0-9a-f]{64}' \(the study in .*optuna.journal\), "
                                        r"got '[0-9a-f]{64}': these results are another study's; set another output"):
        run(tmp_path)


class _ScoredBy(FakeEvaluator):
    """A fake evaluator that reports a controller, as the simulation evaluator does."""

    def __init__(self, prior: str) -> None:
        super().__init__()
        self.prior = prior

    def describe(self):
        return {**super().describe(), "controller": {"feature_version": 4, "priors": {"proprio": self.prior}}}


def test_results_scored_by_another_prior_are_not_continued(tmp_path):
    """Replacing the packaged prior (codesign train-prior -o codesign/data/prior.npz) changes every score
    without changing the spec: a resumed study must not mix the two controllers."""
    spec = load_spec(write_spec(tmp_path, BODY, output="out"), ["n_trials=3"])
    run_study(spec, _ScoredBy("aaaa"), progress=False, stream=io.StringIO())
    again = load_spec(write_spec(tmp_path, BODY, output="out"))
    before = snapshot(spec.output_dir)
    with pytest.raises(UserError, match=r"meta.json: evaluator.controller: .*\"proprio\": \"bbbb\".* \(this installation\), "
                                        r"got .*\"proprio\": \"aaaa\".*: these results were scored with another "
                                        r"packaged prior or feature map"):
        run_study(again, _ScoredBy("bbbb"), progress=False, stream=io.StringIO())
    assert snapshot(spec.output_dir) == before
    summary = run_study(again, _ScoredBy("aaaa"), progress=False, stream=io.StringIO())
    assert summary.told == 3


def test_the_same_study_still_resumes(tmp_path):
    spec, first, _ = run(tmp_path, overrides=["n_trials=3"])
    _, second, notes = run(tmp_path)
    assert (first.told, second.told, notes) == (3, 3, "")
    assert len(pd.read_parquet(spec.output_dir / "trials.parquet")) == 6


def test_result_files_are_the_ones_the_store_writes(tmp_path):
    spec, _, _ = run(tmp_path)
    assert set(RESULT_FILES) <= {p.name for p in spec.output_dir.iterdir()}


# -- a stale journal lock ----------------------------------------------------------------------

_RUN = textwrap.dedent("""\
    import sys
    from codesign.study.driver import run_study
    from codesign.study.evaluators import FakeEvaluator
    from codesign.study.spec import load_spec
    s = run_study(load_spec("t.yaml", sys.argv[1:]), FakeEvaluator(), progress=False)
    print(s.told)
""")


def test_a_dangling_journal_lock_left_by_a_kill_does_not_hang_the_next_run(tmp_path):
    # The reproduction: a relative output folder and a lock symlink that dangles.
    write_spec(tmp_path, BODY, output=None)
    args = [sys.executable, "-c", _RUN, "output=results/lk"]
    first = subprocess.run(args + ["n_trials=2"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr
    lock = tmp_path / "results/lk/optuna.journal.lock"
    os.symlink("results/lk/optuna.journal", lock)  # as `ln -s`: relative to the link's folder, so it dangles
    (tmp_path / "results/lk/optuna.journal.lock0b5e.rename").symlink_to("x")  # a release killed half-way
    second = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=60)  # hung forever before
    assert second.returncode == 0, second.stderr
    assert second.stdout == "4\n"
    assert second.stderr == f"codesign: {tmp_path / 'results/lk/optuna.journal.lock'}: removed the journal lock left " \
                            "by a stopped run\n"
    assert not os.path.lexists(lock) and not list((tmp_path / "results/lk").glob("*.rename"))


def test_a_stale_lock_of_a_killed_driver_resolves(tmp_path):
    # What a killed driver leaves now that the journal path is absolute: a link that resolves.
    spec, _, _ = run(tmp_path, overrides=["n_trials=2"])
    journal = (spec.output_dir / JOURNAL_FILE).absolute()
    os.symlink(journal, str(journal) + ".lock")
    _, summary, notes = run(tmp_path)
    assert summary.told == 4 and "removed the journal lock left by a stopped run" in notes


# -- a torn journal ----------------------------------------------------------------------------

def test_a_torn_journal_tail_is_cut_to_the_last_complete_record_and_the_study_goes_on(tmp_path):
    spec, _, _ = run(tmp_path, overrides=["n_trials=3"])
    journal = spec.output_dir / JOURNAL_FILE
    whole = journal.read_bytes()
    os.truncate(journal, len(whole) - 40)  # the issue's `truncate -s -40`: a power cut mid-append
    last = whole[: len(whole) - 40]
    kept = last[: last.rfind(b"\n") + 1]
    _, summary, notes = run(tmp_path)
    torn = len(last) - len(kept)
    assert notes.startswith(f"codesign: {journal.absolute()}: dropped its torn last record ({torn} bytes: ")
    assert notes.endswith("); interrupted trials are redone\n")
    assert journal.read_bytes().startswith(kept)
    trials = pd.read_parquet(spec.output_dir / "trials.parquet")
    finished = trials[trials["error"].fillna("") != "interrupted: driver stopped"]
    assert len(finished) == 6 and summary.counts.finished == 6
    _, again, notes = run(tmp_path, overrides=["n_trials=7"])  # and every later run reads it too
    assert (again.told, notes) == (1, "")


def test_a_journal_that_lost_only_its_last_newline_keeps_its_last_record(tmp_path):
    spec, _, _ = run(tmp_path, overrides=["n_trials=3"])
    journal = spec.output_dir / JOURNAL_FILE
    whole = journal.read_bytes()
    os.truncate(journal, len(whole) - 1)
    _, summary, notes = run(tmp_path)
    assert notes == f"codesign: {journal.absolute()}: restored the newline of its last record\n"
    assert journal.read_bytes().startswith(whole) and summary.told == 3


def test_damage_inside_the_journal_is_refused_not_cut(tmp_path):
    spec, _, _ = run(tmp_path, overrides=["n_trials=3"])
    journal = spec.output_dir / JOURNAL_FILE
    lines = journal.read_bytes().split(b"\n")
    lines[2] = lines[2][:-5]
    journal.write_bytes(b"\n".join(lines))
    before = snapshot(spec.output_dir)
    with pytest.raises(UserError) as err:
        run(tmp_path)
    n = len(lines) - 1
    assert str(err.value) == (f"{journal.absolute()}: line 3 of {n} is not a journal record (not JSON; damaged, not just a torn "
                              "end); restore the journal from a copy or use another output folder")
    assert snapshot(spec.output_dir) == before
