"""A small study made with the FAKE evaluator (no simulation), for the command-line and report tests.

``make_study(directory)`` runs it in-process (serial executor, a couple of seconds) and returns the
results folder; ``write_policies`` stores a made-up policy per completed trial under the path
convention of :func:`codesign.results.paths.policy_path`, as a study that keeps policies does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

SPACE = """\
leg_counts: [12, 20]
families:
  - type: perturbed
    base: fibonacci
    scale_rad: [0.0, 0.25]
"""

SPEC = """\
name: {name}
search_space: space.yaml
executor: {{type: serial}}
output: {output}
seed: 3
n_trials: {n_trials}
tasks: [flat, payload]
objectives: [{{metric: success_rate, direction: maximize}}]
surrogate: {{prune: {{eta_min: 0.8, min_leg_angle_deg: 8}}}}
evaluation: {{episodes: 4}}
"""


def write_study_spec(directory: Path, name: str = "demo", n_trials: int = 10) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "space.yaml").write_text(SPACE)
    path = directory / f"{name}.yaml"
    path.write_text(SPEC.format(name=name, output=directory / "results" / name, n_trials=n_trials))
    return path


def make_study(directory: Path, name: str = "demo", n_trials: int = 10) -> Path:
    """Run the fake study into ``directory/results/<name>`` and return that folder."""
    from codesign.study.driver import run_study
    from codesign.study.evaluators import FakeEvaluator
    from codesign.study.spec import load_spec

    spec = load_spec(write_study_spec(directory, name, n_trials))
    return run_study(spec, FakeEvaluator(), progress=False).output_dir


def write_policies(results_dir: Path, tasks=("flat",), trials=None) -> list[Path]:
    """A small made-up policy (with the trial's morphology in its meta) per completed trial and task."""
    import pandas as pd

    from codesign.results.reader import morphology_of
    from codesign.control.io import morphology_fingerprint, save_policy
    from codesign.control.policy import SharedLegPolicy
    from codesign.results.paths import policy_path

    df = pd.read_parquet(results_dir / "trials.parquet")
    done = df[df["state"] == "COMPLETE"]
    if trials is not None:
        done = done[done["trial"].isin(trials)]
    arch = SharedLegPolicy(())
    rng = np.random.default_rng(0)
    (results_dir / "policies").mkdir(exist_ok=True)  # as the driver makes it (no writer makes folders)
    out = []
    for row in done.itertuples():
        meta = {"morphology": {"name": row.morphology, "spec": row.morphology, "n_legs": int(row.n_legs),
                               "directions": np.asarray(row.directions).reshape(-1, 3).tolist(),
                               "force_limits": np.asarray(row.force_limits).tolist(),
                               "fingerprint": morphology_fingerprint(morphology_of(row._asdict()))},
                "eval_stream": {"split": "eval", "seed": 0, "episodes": [0, 4]}}
        for task in tasks:
            out.append(save_policy(policy_path(results_dir, row.trial, task), 0.05 * rng.standard_normal(arch.n_params),
                                   (), {**meta, "task": task}))
    return out
