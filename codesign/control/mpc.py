"""The audit's reference of what a body can do: predictive sampling on each episode's own model.

At every control step (25 Hz), from the episode's true current MuJoCo state (the same physics
draws as the policy's episode), ``samples`` candidate target-extension splines over
``horizon_s`` are rolled out and the best one's first step is applied
(:mod:`codesign.control.planner`, ``model="episode"``; the ``planner-full`` controller). The
planner sees everything (true state, model, command), so it is a yardstick for the body, not a
deployable controller; it is slow (``samples x horizon`` physics steps per control step, all
counted in the results' ``sim_steps``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from codesign.control.planner import Planner, PlannerConfig
from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim.config import RobotConfig
from codesign.sim.tasks import TaskConfig, default_config, sample_episodes

__all__ = ["MPCConfig", "Planner", "run_mpc"]


@dataclass(frozen=True)
class MPCConfig:
    """Predictive sampling settings.

    The defaults are the audit's yardstick. The planner has to look far enough ahead to see a push
    tip the body over an edge: on five bodies the prior cannot roll, 64 plans over 1.2 s tracked
    0.11-0.23 m/s better than 16 plans over 0.6 s (the defaults before), for about 9 times the
    physics; 128 plans added nothing and a 2 s horizon 0.03 m/s on the one body tried
    (``experiments/mpc_strength.py``). It is a lower bound on what a body can do, not a ceiling.
    It also plans on the episode's own model (its friction, masses and gains), which no policy
    observes: planning on the nominal model, its median gain over the prior on five such bodies
    fell from 0.28 to 0.21 m/s, and on one body below zero (``mpc_strength.py --nominal``), so
    its lead over a policy overstates what a better policy could gain.

    Attributes:
      samples: candidate plans per control step (the nominal plan is one of them).
      horizon_s: planning horizon, seconds.
      knots: spline knots over the horizon (linear interpolation between them).
      noise: standard deviation of the knot perturbations, in units of the half stroke.
      seed: seeds the perturbations.
      nthread: rollout threads (None: all CPUs).
    """

    samples: int = 64
    horizon_s: float = 1.2
    knots: int = 6
    noise: float = 0.5
    seed: int = 0
    nthread: int | None = None

    def planner(self) -> PlannerConfig:
        """These settings as the general planner's (every control step, on the episode's model)."""
        return PlannerConfig(samples=self.samples, horizon_s=self.horizon_s, knots=self.knots, noise=self.noise,
                             replan_every=1, rounds=1, model="episode", candidates=(), seed=self.seed,
                             nthread=self.nthread)

    def __post_init__(self) -> None:
        if isinstance(self.samples, bool) or not isinstance(self.samples, int) or self.samples < 2:
            raise UserError(f"mpc samples must be an integer >= 2, got {self.samples!r}")
        if isinstance(self.knots, bool) or not isinstance(self.knots, int) or self.knots < 2:
            raise UserError(f"mpc knots must be an integer >= 2, got {self.knots!r}")
        if not (isinstance(self.horizon_s, (int, float)) and math.isfinite(self.horizon_s) and self.horizon_s > 0):
            raise UserError(f"mpc horizon_s must be a positive number of seconds, got {self.horizon_s!r}")
        if not (isinstance(self.noise, (int, float)) and math.isfinite(self.noise) and self.noise > 0):
            raise UserError(f"mpc noise must be positive, got {self.noise!r}")


def run_mpc(morphology: Morphology, task: str | TaskConfig, *, episodes: int = 4, seed: int = 0, split: str = "eval",
            config: MPCConfig | None = None, robot: RobotConfig | None = None,
            progress: Callable[[str], None] | None = None):
    """Run the predictive-sampling reference on episodes ``0..episodes-1`` of ``(task, split, seed)``.

    Returns :class:`~codesign.sim.runner.EpisodeResults`, comparable with a policy's on the same
    episodes.
    """
    from codesign.sim.runner import EpisodeRunner

    cfg = config or MPCConfig()
    task_cfg = default_config(task) if isinstance(task, str) else task
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    runner = EpisodeRunner(morphology, robot, nthread=cfg.nthread, backend="loop")
    batch = sample_episodes(task_cfg, morphology.n_legs, seed, range(episodes), split)
    session = runner.start(batch, reward=True)
    planner = Planner(session, runner, cfg.planner())
    while not session.done:
        k = session.k
        session.step(planner.act())
        if progress is not None and (k + 1) % 25 == 0:
            progress(f"mpc: {(k + 1) * runner.config.control_dt_s:.1f} / {task_cfg.duration_s:g} s simulated")
    results = session.results()
    results.planning_sim_steps = int(planner.sim_steps)
    results.sim_steps += results.planning_sim_steps
    return results
