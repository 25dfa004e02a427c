"""Predictive sampling on a running :class:`~codesign.sim.runner.Session`: one planner, two uses.

In the style of MuJoCo MPC's predictive sampling. Every ``replan_every`` control steps (25 Hz),
from each live episode's true current MuJoCo state, candidate target-extension splines over
``horizon_s`` are rolled out open loop with ``mujoco.rollout``: the nominal plan (the previous
best, shifted), Gaussian perturbations of its knots and, optionally, the plans a policy would
follow (:attr:`PlannerSettings.candidates`: the packaged prior and the rolling rule, each run
closed loop on the planning model from the current state). Each candidate is scored with the
task's velocity-tracking reward (Table S3's linear-velocity term, plus its action term); the
best is followed until the next plan. With ``rounds > 1`` the samples are split into rounds of
shrinking noise around the round's best so far (as MuJoCo MPC's cross-entropy planner refines
its elite).

What the planner knows is :attr:`PlannerSettings.model`:

- ``"episode"`` (the audit's yardstick, ``planner-full``): the episode's own model, with its
  friction, masses, gains, payload and disabled legs;
- ``"nominal"`` (``planner``): the episode's world (ground, terrain blocks) with the nominal
  physics and every leg working, edited by what :attr:`PlannerSettings.estimate` infers from the
  measured states and the targets sent (failed legs, friction, the core's centre of mass, payload;
  :mod:`codesign.control.estimation`); never the episode's own draws.

Both see the true state (no sensor noise or delay; a copy of each episode's MuJoCo state,
:meth:`~codesign.sim.runner.Session.mujoco_state`) and set the actuator targets they plan (the
session inverts the action filter, :meth:`~codesign.sim.runner.Session.targets_to_actions`), so
their metrics are computed exactly as a policy's are. Every physics step they roll out is counted in :attr:`Planner.sim_steps`.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from codesign.control.base import ControllerSettings
from codesign.control.estimation import Estimator, check_estimates
from codesign.errors import UserError
from codesign.control.policy import FeatureMap
from codesign.sim.reward import CONTACT_N
from codesign.sim.tasks import sample_episodes
import dataclasses

__all__ = ["PlannerSettings", "Planner", "PLANNER_MODELS", "POLICY_CANDIDATES"]

PLANNER_MODELS = ("nominal", "episode")
#: Policies whose own closed-loop plan can join the candidates.
POLICY_CANDIDATES = ("prior", "rule")
#: How long a start probe (``probe_m``) lasts, s: the legs' detection deadline.
PROBE_S = 0.1
#: Where a start probe sends a leg (``probe_side``).
PROBE_SIDES = ("plan", "out")


def _positive_int(value, what: str, low: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise UserError(f"planner {what} must be an integer >= {low}, got {value!r}")


def _positive(value, what: str) -> None:
    if isinstance(value, bool) or not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise UserError(f"planner {what} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class PlannerSettings(ControllerSettings):
    """Predictive-sampling settings: the ``planner`` controller's, whose defaults these are (24
    plans over 1.2 s every other control step, in two rounds, on the nominal model with a 10 ms
    step and the legs, friction, centre of mass and payload it estimates (a task without a payload
    range has no payload bank, so there it plans as without the key), legs probed at the start, the
    prior's and the rule's plans among the candidates; chosen on ``val`` episodes, REPRODUCTION.md),
    and ``planner-full``'s, which is a set of other defaults
    (``codesign.control.controllers.FULL_PLANNER_DEFAULTS``).

    Attributes:
      samples: sampled plans per replan, over all rounds (the nominal plan is one of them).
      horizon_s: planning horizon, seconds.
      knots: spline knots over the horizon (linear interpolation between them).
      noise: standard deviation of the knot perturbations, in units of the half stroke.
      replan_every: control steps between plans; in between the last plan is followed.
      rounds: annealing rounds (1: plain predictive sampling).
      shrink: noise factor from one round to the next.
      model: ``"nominal"`` or ``"episode"`` (module docs).
      candidates: policies whose closed-loop plans join the candidates (``POLICY_CANDIDATES``).
      timestep_s: the planning model's physics step (None: the robot's, 5 ms); a divisor of the
        control period. Planning rollouts at 10 ms cost half as many steps as at 5 ms.
      ensemble: with the nominal model, plan on this many models (1: the nominal one only): the
        nominal one and ``ensemble - 1`` physics draws from the task's randomisation ranges (a
        stream of the planner's own seed, never the episode's draws; every leg working). A plan's
        score is its mean over them, so it is chosen to work whatever the episode's physics.
      identify: with the nominal model, identify the episode's physics online by model selection:
        ``identify`` physics draws from the task's randomisation ranges (the planner's own stream)
        and the nominal model are hypotheses; every control step each predicts the last period
        from the state before it with the targets that were sent, and the planner plans on the
        one whose predictions have matched the observed velocities best (errors decay by half
        over about a second). It reads only what it observed; 0: plan on the nominal model.
      estimate: with the nominal model, what to infer online from the measured states and the
        targets sent (:mod:`codesign.control.estimation`: ``legs``, ``friction``, ``com``, ``payload``) and
        plan with; empty: the nominal model throughout.
      legs_fit_ratio: with ``legs`` estimated, a control step is evidence that a leg failed also
        where the disabled-leg prediction's error is below this fraction of the working one's (0:
        only where it is within the noise scales; :class:`~codesign.control.estimation.Estimator`);
        without ``legs`` in ``estimate`` it is 0, whatever is set, and so is ``probe_m`` (and with
        no probe, ``probe_side`` is ``"plan"``).
      legs_threshold: with ``legs`` estimated, the evidence (squared-error gap in noise units,
        fading by :attr:`~codesign.control.estimation.Estimator.DECAY` a step) past which a leg is
        flagged; without ``legs`` in ``estimate`` it is 100, whatever is set.
      probe_m: with ``legs`` estimated, over an episode's first :data:`PROBE_S` every leg's target is
        at least this far (m, within the stroke) from the extension measured, on the side
        ``probe_side`` names: a leg resting at its target looks the same failed or working, one sent
        away that does not move has failed; 0: no probe.
      probe_side: where a probe sends a leg: ``"plan"``, the side the plan moves it to (out where
        the plan keeps it), or ``"out"``, always outward (at least ``probe_m`` beyond the extension
        measured).
      episodes: held-out episodes a body is scored on where the study sets no
        ``evaluation.episodes`` (None: the default of every controller).
      seed: seeds the perturbations (None: the seed the planner is given, a trial's training seed).
        One stream serves a session's episodes, drawn episode by episode at each replan: an episode's
        plans depend on the episodes it shares its session with (how many, and when any retired), and
        the same session gives the same plans.
    """

    samples: int = 24
    horizon_s: float = 1.2
    knots: int = 6
    noise: float = 0.5
    replan_every: int = 2
    rounds: int = 2
    shrink: float = 0.5
    model: str = "nominal"
    candidates: tuple[str, ...] = ("prior", "rule")
    timestep_s: float | None = 0.01
    ensemble: int = 1
    identify: int = 0
    estimate: tuple[str, ...] = ("legs", "friction", "com", "payload")
    legs_fit_ratio: float = 0.02
    legs_threshold: float = 100.0
    probe_m: float = 0.04
    probe_side: str = "plan"
    episodes: int | None = 4
    seed: int | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.candidates, tuple):
            object.__setattr__(self, "candidates", tuple(self.candidates))
        if isinstance(self.estimate, str):
            raise UserError(f"planner estimate must be a list of quantities, got {self.estimate!r}")
        object.__setattr__(self, "estimate", check_estimates(self.estimate))
        if self.estimate and (self.model != "nominal" or self.ensemble > 1 or self.identify):
            raise UserError("planner estimate needs model: nominal, ensemble: 1 and identify: 0 (it edits the one "
                            "model it plans on); set estimate: [] for the planner that plans on the nominal model")
        if isinstance(self.probe_m, bool) or not (isinstance(self.probe_m, (int, float)) and
                                                   math.isfinite(self.probe_m) and self.probe_m >= 0):
            raise UserError(f"planner probe_m must be a number >= 0 (m), got {self.probe_m!r}")
        if self.probe_side not in PROBE_SIDES:
            raise UserError(f"planner probe_side must be one of {', '.join(PROBE_SIDES)}, got {self.probe_side!r}")
        if isinstance(self.legs_fit_ratio, bool) or not (isinstance(self.legs_fit_ratio, (int, float)) and
                                                          0 <= self.legs_fit_ratio < 1):
            raise UserError(f"planner legs_fit_ratio must be a number in [0, 1), got {self.legs_fit_ratio!r}")
        if isinstance(self.legs_threshold, bool) or not (isinstance(self.legs_threshold, (int, float)) and
                                                          math.isfinite(self.legs_threshold) and self.legs_threshold > 0):
            raise UserError(f"planner legs_threshold must be a positive number, got {self.legs_threshold!r}")
        if "legs" not in self.estimate:  # no leg detector: nothing to probe for, to fit or to pass
            object.__setattr__(self, "probe_m", 0.0)
            object.__setattr__(self, "legs_fit_ratio", 0.0)
            object.__setattr__(self, "legs_threshold", 100.0)
        if not self.probe_m:  # no probe, no side
            object.__setattr__(self, "probe_side", "plan")
        if self.episodes is not None and (isinstance(self.episodes, bool) or not isinstance(self.episodes, int)
                                          or self.episodes < 1):
            raise UserError(f"planner episodes must be a positive integer or null, got {self.episodes!r}")
        if self.seed is not None and (isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0):
            raise UserError(f"planner seed must be an integer >= 0 or null, got {self.seed!r}")
        _positive_int(self.samples, "samples", 2)
        _positive_int(self.knots, "knots", 2)
        _positive_int(self.replan_every, "replan_every")
        _positive_int(self.rounds, "rounds")
        _positive(self.horizon_s, "horizon_s")
        _positive(self.noise, "noise")
        _positive(self.shrink, "shrink")
        if self.samples < 2 * self.rounds:
            raise UserError(f"planner samples must be at least 2 per round ({self.rounds} rounds), got {self.samples}")
        if self.model not in PLANNER_MODELS:
            raise UserError(f"planner model must be one of {', '.join(PLANNER_MODELS)}, got {self.model!r}")
        if not isinstance(self.candidates, tuple):
            object.__setattr__(self, "candidates", tuple(self.candidates))
        for c in self.candidates:
            if c not in POLICY_CANDIDATES:
                raise UserError(f"planner candidates must be among {', '.join(POLICY_CANDIDATES)}, got {c!r}")
        if self.timestep_s is not None:
            _positive(self.timestep_s, "timestep_s")
        _positive_int(self.ensemble, "ensemble")
        if isinstance(self.identify, bool) or not isinstance(self.identify, int) or self.identify < 0:
            raise UserError(f"planner identify must be an integer >= 0, got {self.identify!r}")
        if self.identify and (self.model != "nominal" or self.ensemble > 1):
            raise UserError("planner identify needs model: nominal and ensemble: 1 (it picks one model to plan on)")
        if self.ensemble > 1 and self.model != "nominal":
            raise UserError(f"planner ensemble needs model: nominal (the episode's own model is one model), got "
                            f"{self.model!r}")

    def substeps(self, control_dt_s: float, timestep_s: float) -> int:
        """Planning-model physics steps per control period."""
        dt = self.timestep_s or timestep_s
        sub = int(round(control_dt_s / dt))
        if sub < 1 or not math.isclose(sub * dt, control_dt_s, rel_tol=1e-9):
            raise UserError(f"planner timestep_s must divide the control period {control_dt_s:g} s, got {dt!r}")
        return sub

    def physics_steps_per_plan(self, control_dt_s: float, timestep_s: float) -> int:
        """Physics steps one replan simulates for one episode: every sampled plan, and each policy
        candidate twice (run closed loop, then scored with the others)."""
        n_plan = max(2, int(round(self.horizon_s / control_dt_s)))
        scored = (self.samples + len(self.candidates)) * self.ensemble
        return (scored + len(self.candidates)) * n_plan * self.substeps(control_dt_s, timestep_s)

    def physics_steps_per_identification(self, control_dt_s: float, timestep_s: float) -> int:
        """Physics steps one control step's identification simulates for one episode (0: none)."""
        return (self.identify + 1) * self.substeps(control_dt_s, timestep_s) if self.identify else 0


def _interp_matrix(n_ctrl: int, knots: int) -> np.ndarray:
    """(n_ctrl, knots) linear interpolation from knot values to control steps."""
    t = np.linspace(0.0, knots - 1, n_ctrl)
    lo = np.clip(np.floor(t).astype(int), 0, knots - 2)
    frac = t - lo
    w = np.zeros((n_ctrl, knots))
    w[np.arange(n_ctrl), lo] = 1.0 - frac
    w[np.arange(n_ctrl), lo + 1] = frac
    return w


class Planner:
    """Predictive sampling on a running session (loop backend: it reads each episode's ``MjData``).

    Call :meth:`act` once per control step: it returns the actions (B, n) in [-1, 1] that make
    the actuators receive the planned targets. ``policies`` maps a candidate name to
    ``(architecture, params, observation mode)``.
    """

    def __init__(self, session, runner, cfg: PlannerSettings, policies: dict | None = None, *, seed: int = 0,
                 nthread: int | None = None, ranges=None) -> None:
        import mujoco

        if not session.keeps_mujoco_state:
            raise UserError("the planner needs a session on the loop backend (EpisodeRunner(backend='loop'))")
        self._mujoco = mujoco
        if nthread is not None and (isinstance(nthread, bool) or not isinstance(nthread, int) or nthread < 1):
            raise UserError(f"planner nthread must be an integer >= 1, got {nthread!r}")
        self.session, self.cfg = session, cfg
        # The settings' own seed, else the one given (a trial's training seed).
        self.seed = int(cfg.seed if cfg.seed is not None else seed)
        rc = runner.config
        self.n, self.h, self.k_q = runner.n, rc.half_stroke_m, rc.action_scale_m
        self.sub = cfg.substeps(rc.control_dt_s, rc.timestep_s)  # planning-model steps per control period
        self.dt = rc.control_dt_s
        self.alpha_nominal = 0.5 * (rc.filter_alpha[0] + rc.filter_alpha[1])
        self.n_plan = max(2, int(round(cfg.horizon_s / rc.control_dt_s)))
        self.interp = _interp_matrix(self.n_plan, cfg.knots)
        self.nthread = nthread or runner.nthread
        if cfg.model == "episode":
            self.models = [session.episode_model(e) for e in range(session.size)]
        else:
            # Nominal physics in the episode's own world: one compiled model per distinct world.
            self.models = [runner.world_model(session.episodes, e) for e in range(session.size)]
        fine = list(self.models)  # the robot's own physics step: what the estimator predicts with
        if cfg.timestep_s is not None and not math.isclose(cfg.timestep_s, rc.timestep_s):
            coarse: dict[int, object] = {}
            for m in self.models:
                if id(m) not in coarse:
                    c = copy.copy(m)  # the episode's (or the runner's) model stays as it is
                    c.opt.timestep = cfg.timestep_s
                    coarse[id(m)] = c
            self.models = [coarse[id(m)] for m in self.models]
        # models[e]: what episode e's candidates are scored on (several with an ensemble); the first
        # is the nominal one, on which the policy candidates run.
        self.ensembles = [[m] for m in self.models]
        if cfg.ensemble > 1:
            self.ensembles = self._ensembles(runner, session, cfg.ensemble - 1)
        self.hypotheses = self._ensembles(runner, session, cfg.identify) if cfg.identify else None
        self.estimator = (Estimator(self.models, session, cfg.estimate, self.sub, self.dt, predict_models=fine,
                                    predict_sub=rc.substeps, fit_ratio=cfg.legs_fit_ratio,
                                    threshold=cfg.legs_threshold, ranges=ranges)
                          if cfg.estimate else None)
        if self.estimator is not None:
            self.models = [self.estimator.model(e) for e in range(session.size)]
            self.ensembles = [[m] for m in self.models]
        self.fit_error = np.zeros((session.size, cfg.identify + 1))
        self.last_state: list[np.ndarray | None] = [None] * session.size
        # Errors halve over about a second of control steps: old evidence fades as the body turns.
        self.forget = 0.5 ** (rc.control_dt_s / 1.0)
        self.scratch = [mujoco.MjData(self.models[0]) for _ in range(self.nthread)]  # any member: same sizes
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.v0 = 1 + session.episode_model(0).nq  # FULLPHYSICS layout: time, qpos, qvel, ...
        self.rng = np.random.default_rng([self.seed, 5])
        self.nominal = np.zeros((session.size, cfg.knots, self.n))
        self.weights = 1.0 / (1.0 + np.arange(self.n_plan))  # nearer steps count more: they are surer
        self.steps = np.arange(self.n_plan)
        self.current = np.zeros((session.size, self.n_plan, self.n))  # the plan being followed
        self.since = np.full(session.size, cfg.replan_every)  # control steps since that plan was made
        self.policies = dict(policies or {})
        missing = [c for c in cfg.candidates if c not in self.policies]
        if missing:
            raise UserError(f"planner candidate {missing[0]!r} has no policy to run")
        if cfg.candidates:
            archs = {(self.policies[c][0], self.policies[c][2]) for c in cfg.candidates}
            if len(archs) != 1:
                raise UserError("planner candidates must share one policy architecture and observation mode")
        # The candidates' closed-loop data per planning model, with the model it is for (held, so that
        # its id is never a new model's while the entry lives): {id(model): (model, [MjData])}.
        self.shadow = {id(m): (m, [mujoco.MjData(m) for _ in cfg.candidates]) for m in self.models}
        self.sim_steps = 0
        self.plans = 0
        self.made = np.zeros(session.size, dtype=int)  # plans made per episode
        self.picks = {"sampled": 0, **{c: 0 for c in cfg.candidates}}

    def _ensembles(self, runner, session, k: int) -> list[list]:
        """Per episode: its nominal planning model and ``k`` copies with physics drawn from the task's
        randomisation (the planner's own ``train``-stream draws, legs all working)."""

        from codesign.sim.randomization import apply_physics_draws

        mujoco = self._mujoco
        draws = sample_episodes(session.task, self.n, self.seed, range(k), "train")
        draws = dataclasses.replace(draws, disabled=np.zeros_like(draws.disabled))
        made: dict[int, list] = {}
        for m in self.models:
            if id(m) in made:
                continue
            members = [m]
            for j in range(k):
                c = copy.copy(m)
                apply_physics_draws(c, draws, j)
                mujoco.mj_setConst(c, mujoco.MjData(c))
                members.append(c)
            made[id(m)] = members
        return [made[id(m)] for m in self.models]

    # -- candidates ------------------------------------------------------------------------
    def _policy_plans(self, e: int, state: np.ndarray) -> list[np.ndarray]:
        """The (n_plan, n) targets each candidate policy sets, run closed loop on the planning model
        from ``state`` (noise-free observations, the nominal action-filter coefficient). The
        candidates step together, one ``MjData`` each, so the policy is evaluated once per step. The
        data persist per planning model, warm start included: a run's solver starts where that model's
        last run left it (episodes planned on one model share it)."""
        from codesign.sim.robot import quat_to_mat
        from codesign.sim.runner import Observation

        mujoco, session = self._mujoco, self.session
        names = self.cfg.candidates
        c, n = len(names), self.n
        arch, _, observation = self.policies[names[0]]
        params = np.stack([self.policies[k][1] for k in names])
        m = self.models[e]
        if id(m) not in self.shadow:
            # A model planned on for the first time (an estimate moved): fresh data for it, and the data
            # of models no longer planned on go, or a long session would hold two MjData per estimate.
            live = {id(x) for x in self.models}
            if self.hypotheses is not None:
                live |= {id(x) for members in self.hypotheses for x in members}
            self.shadow = {k: v for k, v in self.shadow.items() if k in live}
            self.shadow[id(m)] = (m, [mujoco.MjData(m) for _ in names])
        datas = self.shadow[id(m)][1]
        for d in datas:
            mujoco.mj_setState(m, d, state, self.spec)
            mujoco.mj_forward(m, d)
        features = FeatureMap(observation)
        a_prev = np.repeat(session.previous_action(e)[None], c, axis=0)
        a_filt = np.repeat(session.filtered_action(e)[None], c, axis=0)
        command = np.repeat(session.commands[e:e + 1], c, axis=0)
        dirs = session.dirs
        out = np.zeros((c, self.n_plan, n))
        for j in range(self.n_plan):
            qpos = np.stack([d.qpos for d in datas])
            qvel = np.stack([d.qvel for d in datas])
            touch = np.stack([d.sensordata[:n] for d in datas])
            rot = quat_to_mat(qpos[:, 3:7])
            obs = Observation(time_s=(session.k + j) * self.dt if j else 0.0, rotation=rot, gravity_body=-rot[:, 2, :],
                              lin_vel=qvel[:, :3], ang_vel=np.einsum("bij,bj->bi", rot, qvel[:, 3:6]),
                              leg_axis=np.einsum("bij,nj->bni", rot, dirs), leg_pos=qpos[:, 7:7 + n],
                              leg_vel=qvel[:, 6:6 + n], contact=(touch > CONTACT_N).astype(float), command=command,
                              prev_action=a_prev, leg_dirs=dirs)
            action = arch.act(params, features(obs)[:, None])[:, 0]  # (C, n): candidate k on its own episode
            a_filt = self.alpha_nominal * action + (1.0 - self.alpha_nominal) * a_filt
            out[:, j] = np.clip(self.k_q * a_filt, -self.h, self.h)
            for k, d in enumerate(datas):
                d.ctrl[:] = out[k, j]
                mujoco.mj_step(m, d, self.sub)
            a_prev = action
        self.sim_steps += c * self.n_plan * self.sub
        return list(out)

    def _score(self, e: int, plans: np.ndarray, state: np.ndarray) -> np.ndarray:
        """(S,) predicted reward of plans (S, n_plan, n) from ``state`` (-inf where the rollout blew up)."""
        from mujoco import rollout

        s = plans.shape[0]
        members = self.ensembles[e]
        k = len(members)
        ctrl = np.repeat(plans, self.sub, axis=1)
        if k > 1:
            ctrl = np.repeat(ctrl, k, axis=0)  # plan i on every member: rows i*k .. i*k + k - 1
        states, _ = rollout.rollout(members * s, self.scratch, state[None], ctrl)
        self.sim_steps += s * k * self.n_plan * self.sub
        v = states[:, :, self.v0:self.v0 + 3].reshape(s * k, self.n_plan, self.sub, 3).mean(axis=2)
        cmd = self.session.commands[e]
        err2 = (v[..., 0] - cmd[0]) ** 2 + (v[..., 1] - cmd[1]) ** 2 + 0.1 * v[..., 2] ** 2
        act = plans / self.h
        over = ((act - np.clip(act, -0.5, 0.5)) ** 2).sum(axis=2)
        if k > 1:
            over = np.repeat(over, k, axis=0)
        reward = np.exp(-5.0 * err2) + 0.2 * np.exp(-0.2 * over)
        finite = np.isfinite(reward).all(axis=1)
        total = np.where(finite, reward @ self.weights, -np.inf)
        return total.reshape(s, k).mean(axis=1)

    def _knots_of(self, plan: np.ndarray, shift: int) -> np.ndarray:
        """(knots, n) the knots of ``plan`` (n_plan, n) shifted ``shift`` control steps later (held at the end)."""
        t = np.linspace(0.0, self.n_plan - 1, self.cfg.knots) + shift
        return np.stack([np.interp(t, self.steps, plan[:, j], right=plan[-1, j]) for j in range(self.n)], axis=1)

    def _replan(self, e: int) -> None:
        cfg, h, n = self.cfg, self.h, self.n
        state = self.session.mujoco_state(e)
        extra = self._policy_plans(e, state) if cfg.candidates else []
        if self.made[e] == 0 and extra:
            self.nominal[e] = self._knots_of(extra[0], 0)  # warm start: the first policy's plan
        per_round = cfg.samples // cfg.rounds
        centre, noise = self.nominal[e], cfg.noise
        best_plan, best_score, best_from = None, -np.inf, "sampled"
        for r in range(cfg.rounds):
            count = per_round if r < cfg.rounds - 1 else cfg.samples - per_round * (cfg.rounds - 1)
            knots = centre[None] + noise * h * self.rng.standard_normal((count, cfg.knots, n))
            knots[0] = centre
            knots = np.clip(knots, -h, h)
            plans = np.einsum("tk,skn->stn", self.interp, knots)  # (S, n_plan, n) targets per control step
            if r == 0 and extra:
                plans = np.concatenate([plans, np.stack(extra)], axis=0)
            scores = self._score(e, plans, state)
            k = int(np.argmax(scores))
            if scores[k] > best_score or best_plan is None:
                best_plan, best_score = plans[k], float(scores[k])
                best_from = cfg.candidates[k - count] if (r == 0 and k >= count) else "sampled"
            centre, noise = self._knots_of(best_plan, 0), noise * cfg.shrink
        self.picks[best_from] += 1
        self.plans += 1
        self.current[e] = best_plan
        self.since[e] = 0
        # The winner, shifted to where the next plan starts, warm-starts it.
        self.nominal[e] = self._knots_of(best_plan, cfg.replan_every)

    def _identify(self, e: int) -> None:
        """Score every physics hypothesis on the period just simulated and plan on the best so far."""
        from mujoco import rollout

        state = self.session.mujoco_state(e)
        before = self.last_state[e]
        self.last_state[e] = state
        if before is None:
            return
        members = self.hypotheses[e]
        ctrl = np.repeat(self.session.targets_sent(e)[None, None], self.sub, axis=1)
        ctrl = np.repeat(ctrl, len(members), axis=0)
        pred, _ = rollout.rollout(members, self.scratch, before[None], ctrl)
        self.sim_steps += len(members) * self.sub
        nv = self.session.episode_model(e).nv
        err = ((pred[:, -1, self.v0:self.v0 + nv] - state[self.v0:self.v0 + nv]) ** 2).sum(axis=1)
        self.fit_error[e] = self.forget * self.fit_error[e] + np.where(np.isfinite(err), err, 1e12)
        self.models[e] = members[int(np.argmin(self.fit_error[e]))]
        self.ensembles[e] = [self.models[e]]

    def targets(self) -> np.ndarray:
        """(B, n) target extensions (m) for this control step; zero for retired episodes."""
        session = self.session
        out = np.zeros((session.size, self.n))
        for e in range(session.size):
            if not session.alive[e]:
                continue
            if self.hypotheses is not None:
                self._identify(e)
            if self.estimator is not None:
                before = self.estimator.sim_steps
                if self.estimator.update(e):
                    self.models[e] = self.estimator.model(e)
                    self.ensembles[e] = [self.models[e]]
                self.sim_steps += self.estimator.sim_steps - before
            if self.since[e] >= self.cfg.replan_every:
                self._replan(e)
                self.made[e] += 1
            out[e] = self.current[e, min(self.since[e], self.n_plan - 1)]
            self.since[e] += 1
        if self.cfg.probe_m and session.k * self.dt < PROBE_S - 1e-9:
            out = self._probe(out)
        return out

    def _probe(self, targets: np.ndarray) -> np.ndarray:
        """``targets`` (B, n; m) moved to at least ``probe_m`` from each leg's measured extension (the
        state the estimator read this step: a probe needs ``legs`` estimated)."""
        p = self.cfg.probe_m
        out = targets.copy()
        for e in np.flatnonzero(self.session.alive):
            q = self.estimator.last_state[e][1 + 7:1 + 7 + self.n]  # FULLPHYSICS: time, then qpos
            if self.cfg.probe_side == "out":
                out[e] = np.clip(np.maximum(targets[e], q + p), -self.h, self.h)
                continue
            step = targets[e] - q
            side = np.where(step < 0, -1.0, 1.0)
            out[e] = np.clip(q + side * np.maximum(np.abs(step), p), -self.h, self.h)
        return out

    plan = targets  # the audit planner's older name for the same step

    def action(self, targets: np.ndarray) -> np.ndarray:
        """(B, n) actions in [-1, 1] that make the filtered command reach ``targets`` this step."""
        return self.session.targets_to_actions(targets)

    def act(self) -> np.ndarray:
        return self.action(self.targets())
