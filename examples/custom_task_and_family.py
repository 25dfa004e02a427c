"""A custom task and a custom search-space family, registered from outside the package and run
through a study.

- Task ``slow_flat``: flat ground at 0.4 m/s (half the paper's speed) in 4 s episodes. Its seed
  code (1001) is its own, so registering it changes no other task's episodes.
- Family ``rings``: legs on two rings at latitude +-``tilt_rad`` with alternating azimuths, plus
  the two poles; one continuous parameter.
- Generator ``rings``: the same layout as a morphology SPEC, ``rings:N:TILT``, so a body the
  family samples is named by its spec everywhere a SPEC is accepted (``codesign evaluate
  rings:12:0.5 ...``, ``perturbed:rings:12:0.5:0.1``) once this module is imported or a plug-in
  registers it.

Run it (a few seconds; serial executor, tiny training budget)::

    python examples/custom_task_and_family.py OUTPUT_DIR

A Ray worker runs in another process: there, import this module (or yours) before the study's
trials arrive, or the worker answers "task 'slow_flat' not found".
"""

from __future__ import annotations

import math
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from codesign.errors import MorphologyError
from codesign.morphology import Morphology
from codesign.morphology.generators import GeneratorCall, register_generator
from codesign.sim.tasks import TaskDefinition, register_task, task_names
from codesign.study.search_space import Family, Range, register_family

if "slow_flat" not in task_names():
    register_task(TaskDefinition(
        "slow_flat", code=1001,
        defaults={"duration_s": 4.0, "eval_speed_mps": 0.4, "train_command_mps": 0.4},
        description="flat ground at 0.4 m/s"))


@register_family
@dataclass(frozen=True, kw_only=True)
class RingsFamily(Family):
    type: Literal["rings"] = "rings"
    name: str = "rings"
    tilt_rad: Range

    def check(self, path: str, ctx: Any, raw: Any) -> None:
        if not self.tilt_rad.within(0.0, math.pi / 2, low_open=True):
            raise ctx.error(f"{path}.tilt_rad", "radians in (0, pi/2]", raw.get("tilt_rad"))

    def build(self, trial: Any, n_legs: int | None, seed: int) -> Morphology:
        return rings(n_legs, self.tilt_rad.suggest(trial, f"{self.name}_tilt_rad"))


def rings(n_legs: int, tilt: float) -> Morphology:
    """The two poles and two rings of ``(n_legs - 2) / 2`` legs at latitude +-``tilt`` radians."""
    if n_legs < 4 or n_legs % 2:
        # A MorphologyError fails this trial alone; any other exception here would stop the study as a bug.
        raise MorphologyError(f"rings needs an even leg count >= 4, got {n_legs}")
    per_ring = (n_legs - 2) // 2
    rows = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]
    for sign, offset in ((1.0, 0.0), (-1.0, math.pi / per_ring)):
        for k in range(per_ring):
            phi = 2 * math.pi * k / per_ring + offset
            rows.append([math.cos(tilt) * math.cos(phi), math.cos(tilt) * math.sin(phi), sign * math.sin(tilt)])
    return Morphology(np.array(rows), name=f"rings-{n_legs}", generator="rings",
                      params={"spec": f"rings:{n_legs}:{tilt!r}"})


def _rings_spec(call: GeneratorCall) -> Morphology:
    """``rings:N:TILT`` as :func:`codesign.morphology.parse` hands it over."""
    if len(call.args) != 2:
        raise MorphologyError(f"{call.text!r}: expected rings:N:TILT")
    try:
        n_legs, tilt = int(call.args[0]), float(call.args[1])
    except ValueError:
        raise MorphologyError(f"{call.text!r}: rings:N:TILT takes an integer and a number") from None
    if not 0.0 < tilt <= math.pi / 2:
        raise MorphologyError(f"{call.text!r}: TILT is radians in (0, pi/2], got {tilt}")
    return rings(n_legs, tilt)


register_generator("rings", _rings_spec, usage="rings:N:TILT", description="two rings at latitude +-TILT and the poles")


def main(output: str) -> int:
    from codesign.study.driver import run_study
    from codesign.study.evaluators import SimEvaluator
    from codesign.study.spec import load_spec

    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    (out / "space.yaml").write_text(textwrap.dedent("""\
        leg_counts: [8, 12]
        families:
          - type: rings
            tilt_rad: [0.3, 0.9]
        """))
    (out / "study.yaml").write_text(textwrap.dedent("""\
        name: custom-example
        seed: 3
        search_space: space.yaml
        n_trials: 3
        tasks: [slow_flat]
        objectives: [{metric: tracking_error_mps, direction: minimize}]
        training: {sim_steps: 20000, val_episodes: 2, val_every: 1}
        evaluation: {episodes: 4}
        executor: {type: serial}
        """) + f"output: {(out / 'results').resolve()}\n")
    spec = load_spec(out / "study.yaml")
    summary = run_study(spec, SimEvaluator(), progress=False)
    print(f"{summary.counts.complete} complete ({summary.stopped}); results in {summary.output_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1] if len(sys.argv) > 1 else "custom-example"))
