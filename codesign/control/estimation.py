"""What the sensing planner infers of an episode from what the robot observed (``estimate:``).

Every control step, from the state measured one control period earlier and the targets that were
sent over that period, each hypothesis predicts the state measured now on the planning model;
nothing else is read (never the episode's draws). What is estimated (:data:`ESTIMATES`):

- ``legs``: a leg that does not follow its targets. Two predictions per step: the current estimate
  (flagged legs disabled) and the same model with every unflagged leg disabled. A step counts as
  evidence that a leg failed where the "disabled" prediction explains its measured extension and
  speed well (squared error, in units of :attr:`Estimator.Q_SCALE_M` and
  :attr:`Estimator.QD_SCALE_MPS`, below :attr:`Estimator.FIT`, or below ``fit_ratio`` times the
  "working" prediction's error) and better than the "working" one;
  the evidence is the gap between the two errors, fading by :attr:`Estimator.DECAY` a step (a
  working leg that stalls for a moment against the ground is not a failed one), and a leg whose
  evidence passes the threshold is flagged and planned as disabled from then on (flags are never
  withdrawn: a failed actuator does not come back). Predictions use the robot's own physics step,
  whatever step the planner plans with.
- ``friction``: the ground's sliding friction, from a bank of candidate values over the task's
  randomisation range (the nominal value among them); the candidate whose predictions of the
  core's velocity have matched best (errors halve over about a second) is planned on.
- ``com``: where the core's centre of mass sits (m, core frame), by recursive least squares on the
  core's velocity: three predictions with the estimate moved :attr:`Estimator.COM_STEP_M` along each
  axis give the prediction's sensitivity to it, the measured-minus-predicted velocity the
  innovation; the prior is the task's randomisation box (centred on the nominal model, a uniform's
  spread), weighed against the running residual's size, and the estimate stays in the box. The
  planning models move only when the estimate moved by :attr:`Estimator.COM_STEP_M` (each move
  rebuilds them).
- ``payload``: the mass added to the core, from a bank over the task's payload range, the same way
  as friction.

Estimates are kept per episode (:meth:`Estimator.record`) so their errors against the episode's
truth can be measured. The banks and the box span :class:`PlanningRanges`: those of the task the
planner learnt on (a study's own task; a robot evaluation's training task), not of the episode.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np

from codesign.errors import UserError

__all__ = ["ESTIMATES", "Estimator", "PlanningRanges"]

ESTIMATES = ("legs", "friction", "com", "payload")
_CORE = 1  # body 0 is the world

#: Candidates in each physics bank (friction, payload).
BANK_SIZE = 8


def check_estimates(values) -> tuple[str, ...]:
    """``values`` as a tuple of known estimates (a UserError naming the first unknown one)."""
    out = tuple(values)
    for v in out:
        if v not in ESTIMATES:
            raise UserError(f"planner estimate must be among {', '.join(ESTIMATES)}, got {v!r}")
    if len(set(out)) != len(out):
        raise UserError(f"planner estimate lists a quantity twice: {list(out)}")
    return out


@dataclass(frozen=True)
class PlanningRanges:
    """The ranges the estimator's banks and box span: those of the task the controller learnt on
    (what it may know before an episode), not those of the episode it is scored on. Scored on the
    task it learnt on, they are that task's; scored at a fixed payload mass after learning on a
    range, the bank spans the range and does not hold the episode's mass for free.

    ``friction``: the ground's sliding friction range (None: friction is not randomised);
    ``core_com_m``: half-width of the core's centre-of-mass box (m); ``payload_kg``: the payload
    mass range; ``payload_offset_m``: how far a payload may sit off centre (m).
    """

    friction: tuple[float, float] | None
    core_com_m: float
    payload_kg: tuple[float, float]
    payload_offset_m: float

    @classmethod
    def of(cls, task) -> "PlanningRanges":
        """The ranges of a task config."""
        dr = task.randomization
        return cls(friction=(float(dr.friction[0]), float(dr.friction[1])) if dr.enabled else None,
                   core_com_m=float(dr.core_com_m) if dr.enabled else 0.0,
                   payload_kg=(float(task.payload_kg[0]), float(task.payload_kg[1])),
                   payload_offset_m=float(task.payload_offset_m))

    def to_dict(self) -> dict:
        return {"friction": None if self.friction is None else list(self.friction), "core_com_m": self.core_com_m,
                "payload_kg": list(self.payload_kg), "payload_offset_m": self.payload_offset_m}

    @classmethod
    def from_dict(cls, data: dict) -> "PlanningRanges":
        f = data.get("friction")
        return cls(friction=None if f is None else (float(f[0]), float(f[1])), core_com_m=float(data["core_com_m"]),
                   payload_kg=(float(data["payload_kg"][0]), float(data["payload_kg"][1])),
                   payload_offset_m=float(data["payload_offset_m"]))


class Estimator:
    """Per-episode estimates of a running session, applied to the episode's planning model.

    Args:
      models: (B,) each episode's nominal planning model (the estimator edits private copies).
      session: the running :class:`~codesign.sim.runner.Session` (loop backend).
      estimate: what to estimate (:data:`ESTIMATES`).
      sub: planning-model physics steps per control period.
      control_dt_s: the control period, s.
      predict_models, predict_sub: the models (and their physics steps per control period) the
        hypotheses predict with: the robot's own physics step where the planner plans with a
        coarser one (None: ``models`` and ``sub``).
      threshold: evidence (squared-error gap, in units of the noise scales, fading by
        :attr:`DECAY` a step) that flags a leg; chosen on ``val`` episodes (REPRODUCTION.md).
      fit_ratio: a step is evidence also where the "disabled" prediction's error is below this
        fraction of the "working" one's (0: only below :attr:`FIT`): a failed leg that moves fast
        (one that gives way under the core) is not predicted within :attr:`FIT` either.
      forget_per_step: what a bank's and the centre of mass's evidence keeps from one control step
        to the next.
      ranges: the ranges the banks and the box span (None: those of the session's task).
    """

    #: Scales of a leg's prediction error (m, m/s) below which it is noise, not evidence.
    Q_SCALE_M = 2e-3
    QD_SCALE_MPS = 5e-2
    #: A step is evidence of failure only where the "disabled" prediction fits the leg within this.
    FIT = 2.0
    #: Evidence kept from one control step to the next.
    DECAY = 0.2
    #: The centre of mass's finite-difference step and the move that rebuilds the planning models, m.
    COM_STEP_M = 5e-3

    def __init__(self, models: list, session, estimate: tuple[str, ...], sub: int, control_dt_s: float, *,
                 predict_models: list | None = None, predict_sub: int | None = None, threshold: float = 100.0,
                 fit_ratio: float = 0.0,
                 forget_per_step: float = 0.5 ** (0.04 / 1.0), ranges: PlanningRanges | None = None) -> None:
        import mujoco

        self._mujoco = mujoco
        self.session, self.estimate, self.sub, self.dt = session, estimate, sub, float(control_dt_s)
        self.threshold, self.forget, self.fit_ratio = float(threshold), float(forget_per_step), float(fit_ratio)
        self.size, self.n = session.size, session.n
        m0 = models[0]
        self.nq, self.nv = m0.nq, m0.nv
        self.v0 = 1 + m0.nq  # FULLPHYSICS layout: time, qpos, qvel, ...
        self.base = [copy.copy(m) for m in models]  # nominal physics, every leg working: what is planned on
        self.fine = [copy.copy(m) for m in (predict_models or models)]  # ... and what predicts
        self.psub = int(predict_sub or sub)
        self._banks: dict[tuple, list] = {}
        self.ranges = r = ranges if ranges is not None else PlanningRanges.of(session.task)
        nominal_mu = float(m0.geom_friction[0, 0])
        if "friction" in estimate and r.friction is not None and r.friction[1] > r.friction[0]:
            bank = np.linspace(r.friction[0], r.friction[1], BANK_SIZE - 1)
            self.frictions = np.unique(np.append(bank, nominal_mu))
        else:
            self.frictions = np.array([nominal_mu])
        lo, hi = r.payload_kg
        if "payload" in estimate and hi > 0:
            self.payloads = np.unique(np.append(np.linspace(lo, hi, BANK_SIZE - 1), 0.0))
        else:
            self.payloads = np.array([0.0])
        # The centre of mass: the box it is drawn in (with a payload, the payload's offset widens it).
        box = r.core_com_m + (r.payload_offset_m if hi > 0 else 0.0)
        self.com_box_m = float(box) if "com" in estimate else 0.0
        self.com = np.zeros((self.size, 3))  # what the planning models use
        self.com_fit = np.zeros((self.size, 3))  # the least-squares estimate
        self.com_info = np.zeros((self.size, 3, 3))  # sum of J'J, faded
        self.com_rhs = np.zeros((self.size, 3))  # sum of J'z, faded
        self.com_noise = np.zeros((self.size, 2))  # faded sum of squared residuals per component, weight
        self.flagged = np.zeros((self.size, self.n), dtype=bool)
        self.flagged_at_s = np.full((self.size, self.n), math.nan)
        self.evidence = np.zeros((self.size, self.n))
        self.mu_error = np.zeros((self.size, len(self.frictions)))
        self.pay_error = np.zeros((self.size, len(self.payloads)))
        self.mu_index = np.full(self.size, int(np.argmin(np.abs(self.frictions - nominal_mu))))
        self.pay_index = np.full(self.size, int(np.argmin(np.abs(self.payloads))))
        self.last_state: list[np.ndarray | None] = [None] * self.size
        self.current = [self._model(e, self.flagged[e], *self._physics(e)) for e in range(self.size)]
        self.scratch = mujoco.MjData(self.fine[0])
        self.sim_steps = 0

    # -- models ----------------------------------------------------------------------------
    def _physics(self, e: int) -> tuple[float, float, np.ndarray]:
        """Episode ``e``'s current estimates: friction, payload (kg) and centre-of-mass offset (m)."""
        return float(self.frictions[self.mu_index[e]]), float(self.payloads[self.pay_index[e]]), self.com[e]

    def _model(self, e: int, disabled: np.ndarray, mu: float, payload_kg: float, com_m: np.ndarray, *,
               predict: bool = False):
        """Episode ``e``'s planning model (``predict``: its predicting one) with ``disabled`` legs, ground
        friction ``mu``, ``payload_kg`` and the core's centre of mass moved by ``com_m``."""
        m = copy.copy((self.fine if predict else self.base)[e])
        m.actuator_forcerange[disabled] = 0.0
        m.geom_friction[:, 0] = mu
        if payload_kg or np.any(com_m):
            m.body_mass[_CORE] += payload_kg
            m.body_ipos[_CORE] = m.body_ipos[_CORE] + com_m
            # Masses or their place changed: the derived constants must follow (without it the edit
            # does nothing).
            self._mujoco.mj_setConst(m, self._mujoco.MjData(m))
        return m

    def model(self, e: int):
        """The model episode ``e`` is planned on now."""
        return self.current[e]

    # -- one control step ------------------------------------------------------------------
    def update(self, e: int) -> bool:
        """Read episode ``e``'s new measured state; True when its planning model changed."""
        from mujoco import rollout

        state = self.session.mujoco_state(e)
        before, self.last_state[e] = self.last_state[e], state
        if before is None:
            return False
        free = ~self.flagged[e]
        legs = "legs" in self.estimate and free.any()
        hyps = self._cached(e, "hypotheses", legs)
        mu_models = self._cached(e, "friction")
        pay_models = self._cached(e, "payload")
        com_models = self._cached(e, "com")
        members = hyps + mu_models + pay_models + com_models
        ctrl = np.repeat(self.session.targets_sent(e)[None, None], self.psub, axis=1)
        ctrl = np.repeat(ctrl, len(members), axis=0)
        pred, _ = rollout.rollout(members, [self.scratch], before[None], ctrl)
        self.sim_steps += len(members) * self.psub
        last = pred[:, -1]
        changed = False
        if legs:
            changed |= self._legs(e, state, last[0], last[1], free)
        k = len(hyps)
        if mu_models:
            changed |= self._bank(e, state, last[k:k + len(mu_models)], "friction")
        k += len(mu_models)
        if pay_models:
            changed |= self._bank(e, state, last[k:k + len(pay_models)], "payload")
        k += len(pay_models)
        if com_models:
            changed |= self._com(e, state, last[0], last[k:k + len(com_models)])
        if changed:
            self.current[e] = self._model(e, self.flagged[e], *self._physics(e))
        return changed

    def _legs(self, e: int, state, working, failed, free) -> bool:
        """Accumulate each free leg's evidence that it is disabled; flag those past the threshold."""
        q, qd = slice(1 + 7, 1 + 7 + self.n), slice(self.v0 + 6, self.v0 + 6 + self.n)

        def err(pred):
            return ((pred[q] - state[q]) / self.Q_SCALE_M) ** 2 + ((pred[qd] - state[qd]) / self.QD_SCALE_MPS) ** 2

        e_work, e_fail = err(working), err(failed)
        if not (np.all(np.isfinite(e_work)) and np.all(np.isfinite(e_fail))):
            return False
        # A leg at rest at its target says nothing (the two predictions agree: no gap); a step the
        # "disabled" prediction does not fit either only counts against failure.
        gap = e_work - e_fail
        fits = (e_fail < self.FIT) | (e_fail < self.fit_ratio * e_work)
        advantage = np.where(free, np.where(fits, gap, np.minimum(gap, 0.0)), 0.0)
        self.evidence[e] = np.maximum(0.0, self.DECAY * self.evidence[e] + advantage)
        new = free & (self.evidence[e] > self.threshold)
        if not new.any():
            return False
        self.flagged[e] |= new
        self.flagged_at_s[e, new] = self.session.k * self.dt
        return True

    def _cached(self, e: int, what: str, legs: bool = False) -> list:
        """The predicting models of episode ``e`` for ``what`` (``hypotheses``: the current estimate and,
        with ``legs``, every free leg disabled; ``friction`` or ``payload``: that bank; ``com``: the
        centre of mass moved along each axis), rebuilt only when the estimate they rest on changed."""
        mu, pay, com = self._physics(e)
        key = (e, what, legs, self.flagged[e].tobytes(), mu, pay, com.tobytes())
        if key in self._banks:
            return self._banks[key]
        self._banks = {k: v for k, v in self._banks.items() if k[:2] != (e, what)}  # the old estimate's
        if what == "hypotheses":
            out = [self._model(e, self.flagged[e], mu, pay, com, predict=True)]
            if legs:
                out.append(self._model(e, np.ones(self.n, bool), mu, pay, com, predict=True))
        elif what == "com":
            out = [] if not self.com_box_m else [
                self._model(e, self.flagged[e], mu, pay, com + self.COM_STEP_M * axis, predict=True)
                for axis in np.eye(3)]
        else:
            values = self.frictions if what == "friction" else self.payloads
            out = [] if len(values) < 2 else [
                self._model(e, self.flagged[e], v, pay, com, predict=True) if what == "friction" else
                self._model(e, self.flagged[e], mu, v, com, predict=True) for v in values]
        self._banks[key] = out
        return out

    def _bank(self, e: int, state, preds, what: str) -> bool:
        """Score a bank's predictions of the core's velocity; True when the best candidate changed."""
        v = slice(self.v0, self.v0 + 6)
        err = ((preds[:, v] - state[v]) ** 2).sum(axis=1)
        err = np.where(np.isfinite(err), err, 1e12)
        errors = self.mu_error if what == "friction" else self.pay_error
        index = self.mu_index if what == "friction" else self.pay_index
        errors[e] = self.forget * errors[e] + err
        best = int(np.argmin(errors[e]))
        if best == index[e]:
            return False
        index[e] = best
        return True

    def _com(self, e: int, state, pred, moved) -> bool:
        """One least-squares step of the centre of mass from the core's velocity; True when the
        planning models move (the estimate left the one they use by :attr:`COM_STEP_M`)."""
        v = slice(self.v0, self.v0 + 6)
        jac = (moved[:, v] - pred[v]).T / self.COM_STEP_M  # (6, 3): velocity per metre of offset
        innovation = state[v] - pred[v]
        if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(innovation))):
            return False
        used = self.com[e]
        # Linearised about the offset in use: measured velocity ~ pred + J (com - used).
        residual = innovation - jac @ (self.com_fit[e] - used)
        f = self.forget
        self.com_info[e] = f * self.com_info[e] + jac.T @ jac
        self.com_rhs[e] = f * self.com_rhs[e] + jac.T @ (innovation + jac @ used)
        self.com_noise[e] = f * self.com_noise[e] + (float(residual @ residual) / len(residual), 1.0)
        noise_var = max(self.com_noise[e, 0] / self.com_noise[e, 1], 1e-12)  # never a singular solve
        prior_var = self.com_box_m ** 2 / 3.0  # a uniform on [-box, box] per axis
        ridge = noise_var / prior_var * np.eye(3)
        self.com_fit[e] = np.clip(np.linalg.solve(self.com_info[e] + ridge, self.com_rhs[e]),
                                  -self.com_box_m, self.com_box_m)
        if np.max(np.abs(self.com_fit[e] - used)) < self.COM_STEP_M:
            return False
        self.com[e] = self.com_fit[e].copy()
        return True

    # -- what was estimated ----------------------------------------------------------------
    def record(self) -> dict[str, list]:
        """Per episode: the legs flagged (indices) and when (s), the friction and payload planned on and
        the centre of mass's last estimate (m)."""
        out: dict[str, list] = {"flagged_legs": [[int(i) for i in np.flatnonzero(f)] for f in self.flagged],
                                "flagged_at_s": [[float(t) for t in row[f]] for row, f in
                                                 zip(self.flagged_at_s, self.flagged)]}
        if "friction" in self.estimate:
            out["estimated_friction"] = [float(self.frictions[i]) for i in self.mu_index]
        if "com" in self.estimate:
            out["estimated_com_m"] = [[float(x) for x in row] for row in self.com_fit]
        if "payload" in self.estimate:
            out["estimated_payload_kg"] = [float(self.payloads[i]) for i in self.pay_index]
        return out
