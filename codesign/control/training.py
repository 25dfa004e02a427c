"""Per-body CMA-ES training of the shared-leg policy at a fixed simulation budget, and evaluation.

Protocol (what a study's score rests on):

- **Equal compute.** The budget is ``sim_steps``: physics steps (5 ms each) spent on training
  rollouts, the same for every body of a study whatever its leg count or layout. A generation
  costs ``(population + 1) x episodes x steps per episode`` (the ``+ 1`` is the current mean,
  run alongside so the curve shows the returned policy), so the number of generations follows
  from the budget alone. Validation checks cost ``val_episodes`` episodes each, the same for every
  body too, and are counted in ``TrainResult.sim_steps``. Wall clock is only a safety cap
  (``max_wall_s``); a run that hits it says so (``hit_wall_cap``).
- **Three episode streams** (:mod:`codesign.sim.tasks`): each generation draws fresh ``train``
  episodes shared by every candidate (common random numbers); the current mean is scored on a
  fixed set of ``val`` episodes (drawn like evaluation episodes) every ``val_every`` generations
  and at the start; the returned policy is the checkpoint with the best validation score, so
  training never returns a policy that validates worse than where it started. ``eval``
  episodes are only for :func:`evaluate`.
- **Observations**: the paper's proprioceptive actor by default (:mod:`codesign.control.policy`).

The search runs either over all parameters (``adapt="full"``) or over a few gains of the
starting policy (``adapt="gains"``: one scale per global modulator and per own-state input,
plus the bias), which a small budget can fit on one body; ``adapt="gains+rule"`` (the default)
adds one more direction, the weights of the hand-written rolling rule (:func:`rule_params`), so a
body the prior cannot roll can add the rule's push to it. The default was chosen on the ``val``
stream with ``codesign bench protocol``; what it measured is in REPRODUCTION.md, "Controller protocol".
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Callable, Sequence

import numpy as np

from codesign.control.policy import N_HARMONICS, N_MODULATORS, N_OWN, OBSERVATIONS, FeatureMap, SharedLegPolicy
from codesign.errors import UserError, did_you_mean
from codesign.morphology import Morphology
from codesign.sim.config import RobotConfig
from codesign.sim.tasks import EVAL_DRAWS, TaskConfig, body_stream, default_config, sample_episodes, task_definition
from codesign.control.prior import load_prior

__all__ = ["TrainConfig", "TrainResult", "train", "train_prior", "evaluate", "population_policy", "FITNESS",
           "ADAPT", "score", "rule_params", "start_params", "steps_per_generation",
           "planned_generations"]

FITNESS = ("return", "return+success", "tracking_error", "relative_distance_error", "success", "stabilization_distance")
# A task's default training fitness and validation score are its registered TaskDefinition's
# (codesign.sim.tasks). Locomotion trains on the relative distance error (the redundancy studies'
# objective): on the ``val`` stream it beat the Table S3 return, which rewards a timid robot that
# does not roll (REPRODUCTION.md, "Controller protocol").
ADAPT = ("full", "gains", "gains+rule")
TRAIN_COMMANDS = ("box", "eval")


@dataclass(frozen=True)
class TrainConfig:
    """CMA-ES settings and the training protocol. Times in seconds.

    Attributes:
      sim_steps: budget of physics steps (5 ms) for training rollouts; the generation count is
        ``floor(sim_steps / steps_per_generation)`` (at least 1). None: only ``generations``.
      generations: an explicit number of generations (overrides ``sim_steps``).
      max_wall_s: wall-clock safety cap (None: none); hitting it is recorded.
      population: candidates per generation (CMA-ES lambda).
      episodes: training episodes per candidate per generation (common to all candidates).
      episode_s: training episode length (None: the task's duration).
      train_commands: ``"box"`` (commands uniform in [-v, v]^2, the paper's training) or
        ``"eval"`` (the evaluation speed in a random heading).
      sigma0: initial CMA-ES step size.
      adapt: ``"full"`` (every parameter), ``"gains"`` (a few gains of the start policy) or
        ``"gains+rule"`` (those gains and a blend towards the rolling rule).
      hidden: hidden layer sizes of the shared-leg network.
      branch: tanh units of the policy's nonlinear branch (:mod:`codesign.control.policy`; 0:
        none); it needs ``adapt="full"``, and from a branchless prior it starts silent.
      observation: ``"proprio"`` (the paper's actor) or ``"privileged"``.
      fitness: training fitness (``FITNESS``; None: the task's registered fitness).
      val_episodes: fixed validation episodes per check (0: no validation, return the mean).
      val_every: generations between validation checks (the last generation is always checked).
      val_metric: validation score (``FITNESS`` name; None: the task's registered score).
      confirm_episodes: a second, disjoint set of ``val`` episodes (indices after the checkpoint
        set) on which the chosen checkpoint must beat the start, else the start is returned: the
        best of several checkpoints on one small set is biased upwards (0: no confirmation).
      seed: seeds CMA-ES and the train and val streams.
      warm_start: start from the packaged prior policy when its architecture matches.
      nthread: simulation threads (None: all CPUs).
    """

    sim_steps: int | None = 500_000
    generations: int | None = None
    max_wall_s: float | None = 600.0
    population: int = 8
    episodes: int = 4
    episode_s: float | None = 4.0
    train_commands: str = "eval"
    sigma0: float = 0.2
    adapt: str = "gains+rule"
    hidden: tuple[int, ...] = ()
    branch: int = 0
    observation: str = "proprio"
    fitness: str | None = None
    val_episodes: int = 12
    val_every: int = 3
    val_metric: str | None = None
    confirm_episodes: int = 0
    seed: int = 0
    warm_start: bool = True
    nthread: int | None = None

    def __post_init__(self) -> None:
        if self.sim_steps is None and self.generations is None:
            raise UserError("training needs a sim_steps budget or a number of generations")
        if self.sim_steps is not None and (isinstance(self.sim_steps, bool) or not isinstance(self.sim_steps, int)
                                           or self.sim_steps < 1):
            raise UserError(f"sim_steps must be a positive integer, got {self.sim_steps!r}")
        if self.generations is not None and (isinstance(self.generations, bool) or not isinstance(self.generations, int)
                                             or self.generations < 1):
            raise UserError(f"generations must be a positive integer, got {self.generations!r}")
        if self.max_wall_s is not None and not (isinstance(self.max_wall_s, (int, float)) and math.isfinite(self.max_wall_s)
                                                and self.max_wall_s > 0):
            raise UserError(f"max_wall_s must be a positive number of seconds, got {self.max_wall_s!r}")
        if isinstance(self.population, bool) or not isinstance(self.population, int) or self.population < 4:
            raise UserError(f"population must be an integer >= 4, got {self.population!r}")
        if isinstance(self.episodes, bool) or not isinstance(self.episodes, int) or self.episodes < 1:
            raise UserError(f"episodes must be a positive integer, got {self.episodes!r}")
        if not (isinstance(self.sigma0, (int, float)) and math.isfinite(self.sigma0) and self.sigma0 > 0):
            raise UserError(f"sigma0 must be positive, got {self.sigma0!r}")
        for key, allowed in (("fitness", FITNESS), ("val_metric", FITNESS)):
            value = getattr(self, key)
            if value is not None and value not in allowed:
                raise UserError(f"unknown {key} {value!r}; expected one of {', '.join(allowed)}")
        for key, allowed in (("adapt", ADAPT), ("observation", OBSERVATIONS), ("train_commands", TRAIN_COMMANDS)):
            if getattr(self, key) not in allowed:
                raise UserError(f"unknown {key} {getattr(self, key)!r}; expected one of {', '.join(allowed)}")
        if self.episode_s is not None and not (isinstance(self.episode_s, (int, float)) and self.episode_s > 1.0):
            raise UserError(f"episode_s must exceed 1 s, got {self.episode_s!r}")
        if isinstance(self.val_episodes, bool) or not isinstance(self.val_episodes, int) or self.val_episodes < 0:
            raise UserError(f"val_episodes must be an integer >= 0, got {self.val_episodes!r}")
        if isinstance(self.confirm_episodes, bool) or not isinstance(self.confirm_episodes, int) or self.confirm_episodes < 0:
            raise UserError(f"confirm_episodes must be an integer >= 0, got {self.confirm_episodes!r}")
        if isinstance(self.val_every, bool) or not isinstance(self.val_every, int) or self.val_every < 1:
            raise UserError(f"val_every must be a positive integer, got {self.val_every!r}")
        if not isinstance(self.hidden, tuple):
            object.__setattr__(self, "hidden", tuple(self.hidden))
        if isinstance(self.branch, bool) or not isinstance(self.branch, int) or self.branch < 0:
            raise UserError(f"branch must be an integer >= 0 (tanh units), got {self.branch!r}")
        if self.branch and self.adapt != "full":
            raise UserError(f'branch={self.branch} needs adapt="full" (the gains searches adapt a linear policy), '
                            f"got adapt={self.adapt!r}")

    @property
    def architecture(self) -> SharedLegPolicy:
        """The shared-leg network these settings train."""
        return SharedLegPolicy(tuple(self.hidden), self.branch)

    def replace(self, **changes) -> "TrainConfig":
        names = {f.name for f in fields(self)}
        bad = sorted(set(changes) - names)
        if bad:
            raise UserError(f"unknown training key {bad[0]!r}{did_you_mean(bad[0], sorted(names))}")
        return replace(self, **changes)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["hidden"] = list(self.hidden)
        return d


def _train_task(task: TaskConfig, cfg: TrainConfig) -> TaskConfig:
    if cfg.episode_s is None:
        return task
    at = task.metric_at_s
    return task.replace(duration_s=float(cfg.episode_s), metric_start_s=min(task.metric_start_s, cfg.episode_s / 2),
                        metric_at_s=None if at is None else min(at, float(cfg.episode_s)))


def steps_per_generation(task: str | TaskConfig, config: TrainConfig, robot: RobotConfig | None = None) -> int:
    """Physics steps one generation spends on training rollouts (the same for every body)."""
    rc = robot or RobotConfig()
    t = _train_task(_resolve_task(task), config)
    n_ctrl = int(round(t.duration_s / rc.control_dt_s))
    return (config.population + 1) * config.episodes * n_ctrl * rc.substeps


def planned_generations(task: str | TaskConfig, config: TrainConfig, robot: RobotConfig | None = None) -> int:
    if config.generations is not None:
        return config.generations
    return max(1, config.sim_steps // steps_per_generation(task, config, robot))


@dataclass
class TrainResult:
    """A trained policy and how it got there.

    Attributes:
      params: (P,) the returned parameters: the best checkpoint on the ``val`` stream (or the
        final CMA-ES mean when ``val_episodes`` is 0).
      curve: one row per generation: generation, best, mean, policy (train fitness of the
        candidates and of the mean), val (validation score of the mean; NaN where not
        checked), sim_steps (cumulative, training and validation), seconds.
      init: ``"prior"``, ``"given"`` or ``"random"``; ``init_val``: validation score of the
        start; ``val``: of the returned policy; ``chosen_generation``: which checkpoint (-1:
        the start); ``confirm``: (start, checkpoint) scores on the confirmation episodes, when run.
      sim_steps: physics steps simulated (training and validation); ``planned_sim_steps``
        what the budget allowed; ``core_seconds``: CPU time of this process (all threads).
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
    core_seconds: float = 0.0
    sim_steps: int = 0
    planned_sim_steps: int = 0
    hit_wall_cap: bool = False
    init: str = "random"
    init_val: float = math.nan
    val: float = math.nan
    chosen_generation: int = -1
    val_metric: str = ""
    confirm: tuple[float, float] | None = None

    @property
    def generations(self) -> int:
        return len(self.curve)

    def record(self) -> dict:
        """What a results table keeps about this run."""
        return {"train_generations": self.generations, "train_sim_steps": int(self.sim_steps),
                "train_planned_sim_steps": int(self.planned_sim_steps), "train_core_seconds": float(self.core_seconds),
                "train_hit_wall_cap": bool(self.hit_wall_cap), "train_init": self.init,
                "train_init_val": float(self.init_val), "train_val": float(self.val),
                "train_chosen_generation": int(self.chosen_generation), "train_val_metric": self.val_metric,
                "observation": self.config.observation}


def population_policy(arch: SharedLegPolicy, params: np.ndarray, episodes_per_policy: int,
                      observation: str = "proprio") -> Callable:
    """A batch policy running ``params`` (K, P) on consecutive blocks of E episodes (stateful: one batch)."""
    params = np.atleast_2d(params)
    k = params.shape[0]
    features = FeatureMap(observation)

    def policy(obs) -> np.ndarray:
        f = features(obs)
        b, n, nf = f.shape
        if b != k * episodes_per_policy:
            raise UserError(f"batch of {b} episodes does not match {k} policies x {episodes_per_policy} episodes")
        return arch.act(params, f.reshape(k, episodes_per_policy, n, nf)).reshape(b, n)

    return policy


def score(results, name: str) -> np.ndarray:
    """(B,) per-episode fitness, higher is better; diverged or undefined episodes score below the worst."""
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
    return np.where(ok, v, worst - 1.0)


def _fitness(results, name: str, k: int, e: int) -> np.ndarray:
    """Mean fitness (higher is better) of K policies over their E episodes each."""
    return score(results, name).reshape(k, e).mean(axis=1)


def _resolve_task(task: str | TaskConfig) -> TaskConfig:
    return default_config(task) if isinstance(task, str) else task


def rule_params(arch: SharedLegPolicy | None = None) -> np.ndarray:
    """A linear policy that rolls with no learning: push with the legs that point down and back.

    Each leg's action is ``tanh(3 d b + 2 b)`` with ``d = -a3`` how much it points down and
    ``b = -a1`` how much it points against the command, i.e. weight -2 on the harmonic ``a1``
    and 3 on ``a1 a3`` (constant modulator). The random-init fallback when no prior ships.
    """
    arch = arch or SharedLegPolicy(())
    if arch.hidden or arch.branch:
        raise UserError("the rule is a linear policy (hidden=(), no branch)")
    p = np.zeros(arch.n_params)
    p[1], p[5] = -2.0, 3.0
    return p


def _gain_basis(arch: SharedLegPolicy, x0: np.ndarray, rule: bool = False) -> np.ndarray:
    """(P, G) directions of the ``"gains"`` search: scale each modulator block and own input, shift the
    bias; with ``rule``, one more column: the weights of :func:`rule_params`, added on top of ``x0``."""
    if arch.hidden:
        raise UserError('adapt="gains" and "gains+rule" need a linear policy (hidden=())')
    cols = []
    for m in range(N_MODULATORS):
        c = np.zeros(arch.n_params)
        c[m * N_HARMONICS:(m + 1) * N_HARMONICS] = x0[m * N_HARMONICS:(m + 1) * N_HARMONICS]
        cols.append(c)
    base = N_MODULATORS * N_HARMONICS
    for j in range(N_OWN):
        c = np.zeros(arch.n_params)
        # Own inputs the start does not use get a unit direction, so the search can switch them on.
        c[base + j] = x0[base + j] if abs(x0[base + j]) > 1e-3 else 1.0
        cols.append(c)
    c = np.zeros(arch.n_params)
    c[-1] = 1.0
    cols.append(c)
    if rule:
        cols.append(rule_params(arch))
    return np.stack(cols, axis=1)


def start_params(arch: SharedLegPolicy, cfg: TrainConfig, init_params=None) -> tuple[np.ndarray, str]:
    """Where training starts: ``init_params``, else the packaged prior (``warm_start``), else the rule
    (linear policies) or random parameters; with its name (``"given"``, ``"prior"``, ``"rule"``, ``"random"``)."""
    if init_params is not None:
        x0 = np.asarray(init_params, dtype=float)
        if x0.shape != (arch.n_params,):
            raise UserError(f"init_params must have {arch.n_params} values, got shape {x0.shape}")
        return x0.copy(), "given"
    # A branch starts silent, with input weights drawn from the training seed.
    branch_rng = np.random.default_rng(cfg.seed)
    if cfg.warm_start:

        prior = load_prior(arch, cfg.observation, rng=branch_rng)
        if prior is not None:
            return prior, "prior"
    if not arch.hidden:
        return arch.with_branch(rule_params(SharedLegPolicy(())), branch_rng), "rule"
    return arch.init_params(np.random.default_rng(cfg.seed), scale=0.5), "random"


def train(morphology: Morphology, task: str | TaskConfig, config: TrainConfig | None = None, *,
          init_params: np.ndarray | None = None, robot: RobotConfig | None = None,
          progress: Callable[[str], None] | None = None, runner=None) -> TrainResult:
    """Train the shared-leg policy for ``morphology`` on ``task`` with CMA-ES (module docs: the protocol)."""
    from codesign.sim.runner import EpisodeRunner

    cfg = config or TrainConfig()
    task_cfg = _resolve_task(task)
    arch = cfg.architecture
    x0, init = start_params(arch, cfg, init_params)
    runner = runner or EpisodeRunner(morphology, robot, nthread=cfg.nthread)
    result = TrainResult(params=x0.copy(), policy=arch, task=task_cfg, morphology=morphology, config=cfg,
                         train_seed=cfg.seed, init=init)
    fitness = cfg.fitness or task_definition(task_cfg.name).fitness
    train_task = _train_task(task_cfg, cfg)
    basis = _gain_basis(arch, x0, rule=cfg.adapt == "gains+rule") if cfg.adapt != "full" else None
    to_params = (lambda z: x0 + z @ basis.T) if basis is not None else (lambda z: z)
    z0 = np.zeros(basis.shape[1]) if basis is not None else x0
    val_batch = (sample_episodes(task_cfg, morphology.n_legs, cfg.seed, range(cfg.val_episodes), "val")
                 if cfg.val_episodes else None)
    confirm_batch = (sample_episodes(task_cfg, morphology.n_legs, cfg.seed,
                                     range(cfg.val_episodes, cfg.val_episodes + cfg.confirm_episodes), "val")
                     if cfg.val_episodes and cfg.confirm_episodes else None)

    def run_population(pop_z: np.ndarray, gen: int) -> tuple[np.ndarray, int]:
        pop = np.array([to_params(z) for z in pop_z])
        k, e = pop.shape[0], cfg.episodes
        episodes = _train_episodes(train_task, morphology.n_legs, cfg.seed, range(gen * e, (gen + 1) * e),
                                   cfg.train_commands)
        res = runner.run(episodes.subset(np.tile(np.arange(e), k)), population_policy(arch, pop, e, cfg.observation),
                         reward=fitness.startswith("return"))
        return _fitness(res, fitness, k, e), res.sim_steps

    def validate(z: np.ndarray, batch=None) -> tuple[float, int]:
        batch = val_batch if batch is None else batch
        res = runner.run(batch, population_policy(arch, to_params(z)[None], batch.size, cfg.observation),
                         reward=result.val_metric.startswith("return"))
        return float(score(res, result.val_metric).mean()), res.sim_steps

    def confirm(z_start: np.ndarray, z_best: np.ndarray) -> tuple[float, float, int]:
        a, used_a = validate(z_start, confirm_batch)
        b, used_b = validate(z_best, confirm_batch)
        return a, b, used_a + used_b

    result.val_metric = cfg.val_metric or task_definition(task_cfg.name).score
    n_gen = planned_generations(task_cfg, cfg, runner.config)
    result.planned_sim_steps = n_gen * steps_per_generation(task_cfg, cfg, runner.config)
    return _cma_loop(result, n_gen, z0, to_params, run_population, validate if val_batch is not None else None,
                     progress, confirm if confirm_batch is not None else None)


def _train_episodes(task: TaskConfig, n_legs: int, seed: int, indices, commands: str):
    """Training episodes; with ``commands="eval"`` each gets the evaluation speed in a random heading."""
    batch = sample_episodes(task, n_legs, seed, indices, "train")
    if commands == "eval" and task.is_locomotion:
        heading = np.arctan2(batch.command_mps[:, 1], batch.command_mps[:, 0])
        cmd = task.eval_speed_mps * np.stack([np.cos(heading), np.sin(heading)], axis=1)
        batch = dataclasses.replace(batch, command_mps=cmd)
    return batch


def _cma_loop(result: TrainResult, n_gen: int, z0: np.ndarray, to_params, run_population, validate,
              progress, confirm=None) -> TrainResult:
    """CMA-ES generations within the budget of ``result.config``, with validation checkpoints.

    ``run_population(pop, gen)`` evaluates the (K, D) search points of generation ``gen`` (the
    last row is the current mean) and returns their fitness (K,) and the physics steps used;
    ``validate(z)`` scores one search point on the fixed validation episodes; ``confirm(start,
    best)`` scores both on the confirmation episodes (start score, best score, steps).
    """
    from cmaes import CMA

    cfg = result.config
    cma = CMA(mean=z0.copy(), sigma=cfg.sigma0, population_size=cfg.population, seed=cfg.seed)
    t0, c0 = time.perf_counter(), time.process_time()
    steps = 0
    best_z, best_val, chosen = z0.copy(), math.nan, -1
    if validate is not None:
        best_val, used = validate(z0)
        steps += used
        result.init_val = best_val
    for gen in range(n_gen):
        if cfg.max_wall_s is not None and gen > 0 and time.perf_counter() - t0 > cfg.max_wall_s:
            result.hit_wall_cap = True
            break
        cands = np.array([cma.ask() for _ in range(cma.population_size)])
        pop = np.vstack([cands, cma.mean[None]])
        fit, used = run_population(pop, gen)
        steps += used
        cma.tell([(cands[i], -float(fit[i])) for i in range(len(cands))])
        val = math.nan
        if validate is not None and ((gen + 1) % cfg.val_every == 0 or gen == n_gen - 1):
            mean = np.array(cma.mean, dtype=float)
            val, used = validate(mean)
            steps += used
            if val > best_val:
                best_z, best_val, chosen = mean, val, gen
        result.curve.append({"generation": gen, "best": float(fit[:-1].max()), "mean": float(fit[:-1].mean()),
                             "policy": float(fit[-1]), "val": val, "sim_steps": int(steps),
                             "seconds": time.perf_counter() - t0})
        if progress is not None:
            vtxt = f"  val {val:+.4f}" if math.isfinite(val) else ""
            progress(f"gen {gen:3d}/{n_gen}  best {fit[:-1].max():+.4f}  mean {fit[:-1].mean():+.4f}  "
                     f"policy {fit[-1]:+.4f}{vtxt}  {time.perf_counter() - t0:6.1f} s")
    if validate is None:
        best_z = np.array(cma.mean, dtype=float)
        chosen = len(result.curve) - 1
    elif confirm is not None and chosen >= 0:
        start_score, best_score, used = confirm(z0, best_z)
        steps += used
        result.confirm = (start_score, best_score)
        if not best_score > start_score:
            best_z, best_val, chosen = z0.copy(), result.init_val, -1
    result.params = np.asarray(to_params(best_z), dtype=float)
    result.val, result.chosen_generation = best_val, chosen
    result.train_episodes = len(result.curve) * cfg.episodes
    result.sim_steps = steps
    result.seconds = time.perf_counter() - t0
    result.core_seconds = time.process_time() - c0
    return result


def evaluate(morphology: Morphology, task: str | TaskConfig, params: np.ndarray, *, episodes: int = 32, seed: int = 0,
             hidden: tuple[int, ...] = (), observation: str = "proprio", robot: RobotConfig | None = None,
             nthread: int | None = None, runner=None, split: str = "eval", branch: int = 0, draw: str = "shared"):
    """Evaluation on episodes ``0..episodes-1`` of the ``split`` stream of ``seed`` (``"eval"``: held out),
    the stream every body shares or, with ``draw="per_body"``, the body's own.

    Returns the :class:`~codesign.sim.runner.EpisodeResults`; ``.summary()`` gives means and
    95% intervals.
    """
    from codesign.sim.runner import EpisodeRunner

    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise UserError(f"episodes must be a positive integer, got {episodes!r}")
    task_cfg = _resolve_task(task)
    arch = SharedLegPolicy(tuple(hidden), branch)
    if draw not in EVAL_DRAWS:
        raise UserError(f"draw must be one of {', '.join(EVAL_DRAWS)}, got {draw!r}")
    runner = runner or EpisodeRunner(morphology, robot, nthread=nthread)
    body = body_stream(morphology) if draw == "per_body" else ()
    batch = sample_episodes(task_cfg, morphology.n_legs, seed, range(episodes), split, body)
    return runner.run(batch, population_policy(arch, np.asarray(params, dtype=float)[None], episodes, observation),
                      reward=True)


def train_prior(morphologies: Sequence[Morphology], task: str | TaskConfig, config: TrainConfig,
                layouts_per_generation: int = 4, *, val_morphologies: Sequence[Morphology] = (),
                init_params: np.ndarray | None = None,
                progress: Callable[[str], None] | None = None) -> TrainResult:
    """Train one policy across many bodies (the warm-start prior); every parameter is searched.

    Each generation runs every candidate on the common ``train`` episodes of
    ``layouts_per_generation`` bodies drawn (seeded) from ``morphologies``; fitness is the mean
    over bodies. Validation (``val_every``) scores the mean on the ``val`` episodes of
    ``val_morphologies`` (bodies held out of training), and the best checkpoint is returned.
    """
    from codesign.sim.runner import EpisodeRunner

    morphs = list(morphologies)
    if not morphs:
        raise UserError("train_prior needs at least one morphology")
    if not 1 <= layouts_per_generation <= len(morphs):
        raise UserError(f"layouts_per_generation must be in 1..{len(morphs)}, got {layouts_per_generation}")
    cfg = config.replace(adapt="full")
    task_cfg = _resolve_task(task)
    arch = cfg.architecture
    if init_params is not None:
        x0, init = start_params(arch, cfg, init_params)
    else:
        x0, init = start_params(arch, cfg.replace(warm_start=False))
    fitness = cfg.fitness or task_definition(task_cfg.name).fitness
    train_task = _train_task(task_cfg, cfg)
    rng = np.random.default_rng([cfg.seed, 7])
    runners: dict[int, object] = {}

    def runner_for(morph: Morphology) -> object:
        if id(morph) not in runners:
            runners[id(morph)] = EpisodeRunner(morph, nthread=cfg.nthread)
        return runners[id(morph)]

    result = TrainResult(params=x0.copy(), policy=arch, task=task_cfg, morphology=morphs[0], config=cfg,
                         train_seed=cfg.seed, init=init)
    result.val_metric = cfg.val_metric or task_definition(task_cfg.name).score
    vals = list(val_morphologies)

    def run_population(pop: np.ndarray, gen: int) -> tuple[np.ndarray, int]:
        k, e = pop.shape[0], cfg.episodes
        fit, used = np.zeros(k), 0
        picks = rng.choice(len(morphs), size=layouts_per_generation, replace=False)
        for j in picks:
            episodes = _train_episodes(train_task, morphs[j].n_legs, cfg.seed, range(gen * e, (gen + 1) * e),
                                       cfg.train_commands)
            res = runner_for(morphs[j]).run(episodes.subset(np.tile(np.arange(e), k)),
                                            population_policy(arch, pop, e, cfg.observation),
                                            reward=fitness.startswith("return"))
            fit += _fitness(res, fitness, k, e) / len(picks)
            used += res.sim_steps
        return fit, used

    def validate(z: np.ndarray) -> tuple[float, int]:
        total, used = 0.0, 0
        for m in vals:
            batch = sample_episodes(task_cfg, m.n_legs, cfg.seed, range(cfg.val_episodes), "val")
            res = runner_for(m).run(batch, population_policy(arch, z[None], batch.size, cfg.observation),
                                    reward=result.val_metric.startswith("return"))
            total += float(score(res, result.val_metric).mean()) / len(vals)
            used += res.sim_steps
        return total, used

    use_val = bool(vals) and cfg.val_episodes > 0
    n_gen = planned_generations(task_cfg, cfg)
    result.planned_sim_steps = n_gen * steps_per_generation(task_cfg, cfg) * layouts_per_generation
    return _cma_loop(result, n_gen, x0, lambda z: z, run_population, validate if use_val else None, progress)
