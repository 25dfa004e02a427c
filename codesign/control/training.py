"""Short CMA-ES training runs of the shared-leg policy, and held-out evaluation.

Each generation draws a fresh set of training episodes (``split="train"``) shared by every
candidate (common random numbers), runs all candidates x episodes as one batch, and tells
CMA-ES the fitness: by default the episode return under the paper's reward (Table S3), or
minus a task metric. Evaluation uses the ``"eval"`` episode stream, which never shares an
episode with training (see :mod:`codesign.sim.tasks`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from codesign.control.policy import SharedLegPolicy, leg_features
from codesign.errors import UserError
from codesign.morphology import Morphology
from codesign.sim.config import RobotConfig
from codesign.sim.tasks import TaskConfig, default_config, sample_episodes

__all__ = ["TrainConfig", "TrainResult", "train", "train_prior", "evaluate", "population_policy", "FITNESS",
           "TASK_FITNESS"]

FITNESS = ("return", "return+success", "tracking_error", "relative_distance_error", "success", "stabilization_distance")
#: Default fitness per task. Leg failure trains on its success criterion: in 90 s runs on the
#: dodecahedron it reached 0.78 and 0.77 held-out success (seeds 0, 1) against 0.61 and 0.67
#: with the return, whose velocity term keeps rewarding a robot stuck on a collapsed leg.
TASK_FITNESS = {"flat": "return", "leg_failure": "success", "payload": "return", "terrain": "return",
                "stabilization": "return"}


@dataclass(frozen=True)
class TrainConfig:
    """CMA-ES settings. Times in seconds.

    Attributes:
      budget_s: wall-clock budget (None: only ``generations`` limits).
      generations: maximum generations (None: only the budget limits).
      population: candidates per generation (CMA-ES lambda).
      episodes: training episodes per candidate per generation (common to all candidates).
      sigma0: initial CMA-ES step size.
      hidden: hidden layer sizes of the shared-leg network.
      fitness: ``"return"`` (Table S3 reward), a metric name from ``FITNESS``, or None for the
        task's default (``TASK_FITNESS``).
      episode_s: training episode length (None: the task's duration).
      seed: seeds CMA-ES and the training episode stream.
      warm_start: start from the packaged prior policy when its architecture matches.
      nthread: simulation threads (None: all CPUs).
    """

    budget_s: float | None = 90.0
    generations: int | None = None
    population: int = 16
    episodes: int = 8
    sigma0: float = 0.2
    hidden: tuple[int, ...] = ()
    fitness: str | None = None
    episode_s: float | None = 4.0
    seed: int = 0
    warm_start: bool = True
    nthread: int | None = None

    def __post_init__(self) -> None:
        if self.budget_s is None and self.generations is None:
            raise UserError("training needs a budget_s or a number of generations")
        if self.budget_s is not None and not (math.isfinite(self.budget_s) and self.budget_s > 0):
            raise UserError(f"budget_s must be a positive number of seconds, got {self.budget_s!r}")
        if self.generations is not None and (not isinstance(self.generations, int) or self.generations < 1):
            raise UserError(f"generations must be a positive integer, got {self.generations!r}")
        if not isinstance(self.population, int) or self.population < 4:
            raise UserError(f"population must be an integer >= 4, got {self.population!r}")
        if not isinstance(self.episodes, int) or self.episodes < 1:
            raise UserError(f"episodes must be a positive integer, got {self.episodes!r}")
        if not (self.sigma0 > 0):
            raise UserError(f"sigma0 must be positive, got {self.sigma0!r}")
        if self.fitness is not None and self.fitness not in FITNESS:
            raise UserError(f"unknown fitness {self.fitness!r}; expected one of {', '.join(FITNESS)}")
        if self.episode_s is not None and not (self.episode_s > 1.0):
            raise UserError(f"episode_s must exceed 1 s, got {self.episode_s!r}")


@dataclass
class TrainResult:
    """A trained policy and how it got there.

    Attributes:
      params: (P,) final parameters (the CMA-ES mean).
      policy: the architecture.
      curve: one row per generation: generation, best, mean, evaluations (episodes so far),
        seconds (since the start).
      train_seed, train_episodes: the training stream (split "train", indices 0..N-1).
      init: ``"prior"``, ``"given"`` or ``"random"``.
    """

    params: np.ndarray
    policy: SharedLegPolicy
    task: TaskConfig
    morphology: Morphology
    config: TrainConfig
    curve: list[dict] = field(default_factory=list)
    train_seed: int = 0
    train_episodes: int = 0
    seconds: float = 0.0
    init: str = "random"

    @property
    def generations(self) -> int:
        return len(self.curve)


def population_policy(arch: SharedLegPolicy, params: np.ndarray, episodes_per_policy: int) -> Callable:
    """A batch policy running ``params`` (K, P) on consecutive blocks of E episodes."""
    params = np.atleast_2d(params)
    k = params.shape[0]

    def policy(obs) -> np.ndarray:
        f = leg_features(obs)
        b, n, nf = f.shape
        if b != k * episodes_per_policy:
            raise UserError(f"batch of {b} episodes does not match {k} policies x {episodes_per_policy} episodes")
        return arch.act(params, f.reshape(k, episodes_per_policy, n, nf)).reshape(b, n)

    return policy


def _fitness(results, name: str, k: int, e: int) -> np.ndarray:
    """Mean fitness (higher is better) of K policies over their E episodes each.

    Diverged episodes and undefined metrics score one below the worst defined episode, so a
    candidate that blows the simulation up never looks better than one that does not.
    """
    if name == "return":
        v = results.returns
    elif name == "return+success":
        v = results.returns + results.success.astype(float)
    elif name == "success":
        v = results.success.astype(float)
    elif name == "tracking_error":
        v = -results.tracking_error_mps
    elif name == "relative_distance_error":
        v = -results.relative_distance_error
    else:
        v = -results.stabilization_distance_m
    ok = np.isfinite(v) & ~results.diverged
    worst = float(v[ok].min()) if ok.any() else 0.0
    return np.where(ok, v, worst - 1.0).reshape(k, e).mean(axis=1)


def _resolve_task(task: str | TaskConfig) -> TaskConfig:
    return default_config(task) if isinstance(task, str) else task


def train(morphology: Morphology, task: str | TaskConfig, config: TrainConfig | None = None, *,
          init_params: np.ndarray | None = None, robot: RobotConfig | None = None,
          progress: Callable[[str], None] | None = None, runner=None) -> TrainResult:
    """Train the shared-leg policy for ``morphology`` on ``task`` with CMA-ES."""
    from codesign.sim.runner import EpisodeRunner

    cfg = config or TrainConfig()
    task_cfg = _resolve_task(task)
    train_task = task_cfg if cfg.episode_s is None else task_cfg.replace(
        duration_s=cfg.episode_s, metric_start_s=min(task_cfg.metric_start_s, cfg.episode_s / 2))
    arch = SharedLegPolicy(tuple(cfg.hidden))
    fitness = cfg.fitness or TASK_FITNESS[task_cfg.name]
    init = "random"
    if init_params is not None:
        x0 = np.asarray(init_params, dtype=float)
        if x0.shape != (arch.n_params,):
            raise UserError(f"init_params must have {arch.n_params} values, got shape {x0.shape}")
        init = "given"
    elif cfg.warm_start:
        from codesign.control.prior import load_prior

        prior = load_prior(arch)
        if prior is not None:
            x0, init = prior, "prior"
        else:
            x0 = arch.init_params(np.random.default_rng(cfg.seed), scale=0.5)
    else:
        x0 = arch.init_params(np.random.default_rng(cfg.seed), scale=0.5)
    runner = runner or EpisodeRunner(morphology, robot, nthread=cfg.nthread)
    result = TrainResult(params=x0.copy(), policy=arch, task=task_cfg, morphology=morphology, config=cfg,
                         train_seed=cfg.seed, init=init)

    def run_population(pop: np.ndarray, gen: int) -> tuple[np.ndarray, dict]:
        k, e = pop.shape[0], cfg.episodes
        episodes = sample_episodes(train_task, morphology.n_legs, cfg.seed, range(gen * e, (gen + 1) * e), "train")
        res = runner.run(episodes.subset(np.tile(np.arange(e), k)), population_policy(arch, pop, e),
                         reward=fitness.startswith("return"))
        return _fitness(res, fitness, k, e), {}

    return _cma_loop(result, x0, run_population, progress)


def _cma_loop(result: TrainResult, x0: np.ndarray, run_population, progress) -> TrainResult:
    """CMA-ES generations until the budget or generation limit of ``result.config``.

    ``run_population(pop, gen)`` evaluates the (K, P) candidates of generation ``gen`` (the last
    row is the current mean, carried along so the curve shows the returned policy's fitness)
    and returns their fitness (K,) and extra curve fields.
    """
    from cmaes import CMA

    cfg = result.config
    cma = CMA(mean=x0.copy(), sigma=cfg.sigma0, population_size=cfg.population, seed=cfg.seed)
    t0 = time.perf_counter()
    gen, last_gen_s, evaluations = 0, 0.0, 0
    while True:
        elapsed = time.perf_counter() - t0
        if cfg.generations is not None and gen >= cfg.generations:
            break
        # Stop before a generation that would overrun the budget (the first always runs).
        if cfg.budget_s is not None and gen > 0 and elapsed + last_gen_s > cfg.budget_s:
            break
        g0 = time.perf_counter()
        cands = np.array([cma.ask() for _ in range(cma.population_size)])
        pop = np.vstack([cands, cma.mean[None]])
        fit, extra = run_population(pop, gen)
        cma.tell([(cands[i], -float(fit[i])) for i in range(len(cands))])
        evaluations += pop.shape[0] * cfg.episodes * max(1, len(extra.get("layouts", ())))
        last_gen_s = time.perf_counter() - g0
        result.curve.append({"generation": gen, "best": float(fit[:-1].max()), "mean": float(fit[:-1].mean()),
                             "policy": float(fit[-1]), "evaluations": evaluations,
                             "seconds": time.perf_counter() - t0, **extra})
        if progress is not None:
            where = f"legs {sorted(extra['layouts'])}  " if "layouts" in extra else ""
            progress(f"gen {gen:3d}  {where}best {fit[:-1].max():+.4f}  mean {fit[:-1].mean():+.4f}  "
                     f"policy {fit[-1]:+.4f}  {time.perf_counter() - t0:6.1f} s")
        gen += 1
    result.params = np.array(cma.mean, dtype=float)
    result.train_episodes = gen * cfg.episodes
    result.seconds = time.perf_counter() - t0
    return result


def evaluate(morphology: Morphology, task: str | TaskConfig, params: np.ndarray, *, episodes: int = 64, seed: int = 0,
             hidden: tuple[int, ...] = (), robot: RobotConfig | None = None, nthread: int | None = None,
             runner=None):
    """Held-out evaluation on episodes ``0..episodes-1`` of the ``"eval"`` stream of ``seed``.

    Returns the :class:`~codesign.sim.runner.EpisodeResults`; ``.summary()`` gives means and
    95% intervals.
    """
    from codesign.sim.runner import EpisodeRunner

    if not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    task_cfg = _resolve_task(task)
    arch = SharedLegPolicy(tuple(hidden))
    runner = runner or EpisodeRunner(morphology, robot, nthread=nthread)
    batch = sample_episodes(task_cfg, morphology.n_legs, seed, range(episodes), "eval")
    return runner.run(batch, population_policy(arch, np.asarray(params, dtype=float)[None], episodes), reward=True)


def train_prior(leg_counts, task: str | TaskConfig, config: TrainConfig, layouts_per_generation: int = 3, *,
                progress: Callable[[str], None] | None = None) -> tuple[TrainResult, list[str]]:
    """Train one policy across Thomson layouts of ``leg_counts`` (the warm-start prior).

    Each generation runs every candidate on the common episodes of ``layouts_per_generation``
    layouts drawn (seeded) from the list; fitness is the mean over layouts.
    """
    from codesign.morphology import thomson
    from codesign.sim.runner import EpisodeRunner

    counts = [int(n) for n in leg_counts]
    if not counts or min(counts) < 4:
        raise UserError(f"leg counts must be integers >= 4, got {list(leg_counts)!r}")
    if not 1 <= layouts_per_generation <= len(counts):
        raise UserError(f"layouts_per_generation must be in 1..{len(counts)}, got {layouts_per_generation}")
    task_cfg = _resolve_task(task)
    train_task = task_cfg if config.episode_s is None else task_cfg.replace(
        duration_s=config.episode_s, metric_start_s=min(task_cfg.metric_start_s, config.episode_s / 2))
    arch = SharedLegPolicy(tuple(config.hidden))
    fitness = config.fitness or TASK_FITNESS[task_cfg.name]
    morphs = [thomson(n) for n in counts]
    runners = [EpisodeRunner(m, nthread=config.nthread) for m in morphs]
    x0 = arch.init_params(np.random.default_rng(config.seed), scale=0.5)
    rng = np.random.default_rng([config.seed, 7])
    result = TrainResult(params=x0.copy(), policy=arch, task=task_cfg, morphology=morphs[0], config=config,
                         train_seed=config.seed, init="random")

    def run_population(pop: np.ndarray, gen: int) -> tuple[np.ndarray, dict]:
        k, e = pop.shape[0], config.episodes
        fit = np.zeros(k)
        picks = rng.choice(len(morphs), size=layouts_per_generation, replace=False)
        for j in picks:
            episodes = sample_episodes(train_task, morphs[j].n_legs, config.seed, range(gen * e, (gen + 1) * e), "train")
            res = runners[j].run(episodes.subset(np.tile(np.arange(e), k)), population_policy(arch, pop, e),
                                 reward=fitness.startswith("return"))
            fit += _fitness(res, fitness, k, e) / len(picks)
        return fit, {"layouts": [counts[j] for j in picks]}

    result = _cma_loop(result, x0, run_population, progress)
    return result, [m.spec for m in morphs]
