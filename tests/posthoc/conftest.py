"""The posthoc tests' shared study: one tiny trained study that keeps its policies, built once per
session (per xdist worker) and read by the replay tests of test_posthoc_episodes and
test_posthoc_rescore (read-only: tests that write copy it first, see their ``folder`` and
``saved_study`` fixtures)."""

from __future__ import annotations

import pytest

# Short episodes through the study's task overrides (a replay that ignored them would not match),
# on the shared draw (rescore's replay on "their own draw" reads it; per-body replays are asked
# for explicitly). Training is one CMA-ES generation of the smallest population on one short
# episode: the replays check that a saved policy reproduces its rows, not how good it is.
TRAINED = """\
seed: 11
n_trials: 3
tasks: [flat, leg_failure]
objectives: [{metric: tracking_error_mps, task: flat, direction: minimize}]
training: {sim_steps: 1500, population: 4, episodes: 1, episode_s: 1.5, val_episodes: 1, val_every: 1}
evaluation: {episodes: 3, draw: shared}
task_overrides: {flat: {duration_s: 1.5, metric_start_s: 0.5}, leg_failure: {duration_s: 1.5, metric_start_s: 0.5}}
"""


@pytest.fixture(scope="session")
def trained_study(tmp_path_factory):
    """The output folder of a 3-trial SimEvaluator study of TRAINED (its policies saved)."""
    from codesign.study.driver import run_study
    from codesign.study.evaluators import SimEvaluator
    from codesign.study.spec import load_spec

    from study_fixtures import write_spec

    spec = load_spec(write_spec(tmp_path_factory.mktemp("trained"), TRAINED))
    run_study(spec, SimEvaluator(nthread=1), progress=False)
    return spec.output_dir
