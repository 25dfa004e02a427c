"""Dynamic isotropy of any MuJoCo model (paper, Materials and Methods, "Dynamic symmetry and
dynamic isotropy"): the quasi-static map ``a_c = A(q) tau`` with ``A = J_c M^-1`` at ``q-dot = 0``,
gravity compensated, one column per actuator.

How each piece comes from MuJoCo's public API:

- the torque column of actuator i is its row of ``actuator_moment`` (gear, joint, tendon,
  slider-crank and site transmissions all land there), from ``mj_transmission``;
- ``M`` from ``mj_makeM`` / ``mj_fullM`` (armature included), ``J_c`` from ``mj_jacSubtreeCom`` on
  the robot's root body;
- the base joints (default: every free joint) are held fixed, so ``M`` and ``J_c`` keep only the
  other DoFs. Passive and unactuated DoFs stay in ``M`` with no column. Holding the base is what
  makes a radial leg's column ``d_i / m`` (the legs' masses cancel): on a free-floating body an
  internal force cannot move the centre of mass at all;
- an actuator that pushes on the free base from outside (a rotor or thruster site on the robot,
  any transmission with a net force on the free joint's translational DoFs) is an external force
  ``F``: its column is ``F / m`` with ``m`` the robot's total mass, which is Newton's law for the
  floating robot wherever the force acts;
- effort bounds in the actuator's own units (N or N m): ``gain * input + bias`` over the input's
  range (``ctrlrange``, or ``actrange`` for stateful dynamics) at the configuration's actuator
  length and zero velocity, then clipped to ``forcerange``; a ``dcmotor``'s saturation is its
  ``forcerange``; muscles act over activation ``[0, 1]``. A one-sided range is unilateral: the
  attainable set is the zonotope of :class:`~codesign.isotropy.ActuationModel` with its centre off
  the origin, so nothing else changes.

Accelerations are in m/s^2 per unit actuator effort; ``a_min``/``a_max`` in m/s^2.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codesign.errors import UserError, did_you_mean
from codesign.isotropy.actuation import ActuationModel
from codesign.isotropy.metrics import DEFAULT_DIRECTIONS, direction_lattice
from codesign.isotropy.zonotope import exact_extrema, sampled_extrema
import copy

__all__ = [
    "SHIPPED_MODELS", "ModelIsotropy", "ModelReport", "is_model_source", "load_model", "model_isotropy", "resolve_model",
    "forward_dynamics_columns",
]

#: Models that well-kept packages ship, by short name: package and path inside it.
SHIPPED_MODELS = {
    "dm_control:quadruped": ("dm_control", "suite/quadruped.xml"),
    "dm_control:humanoid": ("dm_control", "suite/humanoid.xml"),
    "gymnasium:ant": ("gymnasium", "envs/mujoco/assets/ant.xml"),
    "gymnasium:humanoid": ("gymnasium", "envs/mujoco/assets/humanoid.xml"),
}
#: ``robot_descriptions:NAME`` loads ``robot_descriptions.NAME.MJCF_PATH`` (it downloads Menagerie).
ROBOT_DESCRIPTIONS_PREFIX = "robot_descriptions:"

# A column counts as external when its net force on the free base exceeds this share of its
# moment row: internal transmissions cancel there only up to rounding (spatial tendons).
_EXTERNAL_TOL = 1e-9
# |column| below this share of |J_c| |M^-1 tau| is rounding left by a cancellation.
_CANCEL_TOL = 1e-12
# Pivot of the held-base mass matrix's Cholesky factor below this share of its diagonal: singular.
_SINGULAR_TOL = 1e-12


def _mj():
    import mujoco

    return mujoco


def model_forms() -> str:
    """The MuJoCo model forms a command that also takes models accepts, for its error messages."""
    return (f"{', '.join(SHIPPED_MODELS)}, {ROBOT_DESCRIPTIONS_PREFIX}NAME (pip install 'codesign[robots]'), "
            "or an MJCF .xml or compiled .mjb file")


def is_model_source(source) -> bool:
    """Whether ``source`` names a MuJoCo model (an MjModel, a .xml/.mjb path or a shipped name)
    rather than a morphology spec."""
    if not isinstance(source, (str, os.PathLike)):
        return type(source).__name__ == "MjModel"
    text = str(source)
    return (text in SHIPPED_MODELS or text.startswith(ROBOT_DESCRIPTIONS_PREFIX)
            or Path(text).suffix.lower() in (".xml", ".mjb"))


def resolve_model(source: str | os.PathLike) -> Path:
    """The file behind ``source``: a path (.xml or .mjb) or a name from :data:`SHIPPED_MODELS`
    or ``robot_descriptions:NAME`` (e.g. ``robot_descriptions:go2_mj_description``)."""
    text = str(source)
    if text in SHIPPED_MODELS:
        package, rel = SHIPPED_MODELS[text]
        found = importlib.util.find_spec(package)
        if found is None or not found.submodule_search_locations:
            raise UserError(f"{text}: needs the {package} package (pip install {package})")
        path = Path(list(found.submodule_search_locations)[0]) / rel
        if not path.is_file():
            raise UserError(f"{text}: {path} is not in this {package} release")
        return path
    if text.startswith(ROBOT_DESCRIPTIONS_PREFIX):
        name = text[len(ROBOT_DESCRIPTIONS_PREFIX):]
        if importlib.util.find_spec("robot_descriptions") is None:
            raise UserError(f"{text}: needs the robots extra (pip install 'codesign[robots]')")
        try:
            module = importlib.import_module(f"robot_descriptions.{name}")
        except ModuleNotFoundError as exc:
            if exc.name and exc.name.startswith("robot_descriptions"):
                raise UserError(f"{text}: robot_descriptions has no description {name!r}") from None
            raise
        except Exception as exc:  # noqa: BLE001 (its import clones Menagerie: git and network errors of any kind)
            raise UserError(f"{text}: robot_descriptions could not fetch it ({type(exc).__name__}: "
                            f"{str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ''})") from None
        path = getattr(module, "MJCF_PATH", None)
        if path is None:
            raise UserError(f"{text}: robot_descriptions.{name} has no MJCF model")
        return Path(path)
    path = Path(text)
    if ":" in text and not path.exists():
        raise UserError(f"unknown model {text!r}; shipped names: {', '.join(SHIPPED_MODELS)} or "
                        f"{ROBOT_DESCRIPTIONS_PREFIX}NAME{did_you_mean(text, SHIPPED_MODELS)}")
    if not path.is_file():
        raise UserError(f"{text}: no such model file")
    if path.suffix.lower() not in (".xml", ".mjb"):
        raise UserError(f"{text}: expected an MJCF .xml or a compiled .mjb file")
    return path


def load_model(source):
    """A ``mujoco.MjModel`` from a file or shipped name (see :func:`resolve_model`), or ``source``
    itself when it is already an ``MjModel``."""
    mujoco = _mj()
    if isinstance(source, mujoco.MjModel):
        return source
    path = resolve_model(source)
    # MuJoCo's warnings go through its C callback (printed as WARNING lines on stdout by default):
    # taken here, they join a load error's one line, and are passed on only when the model loads.
    warnings: list[str] = []
    before = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings.append)
    try:
        if path.suffix.lower() == ".mjb":
            model = mujoco.MjModel.from_binary_path(str(path))
        else:
            model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:  # MuJoCo's compile and load errors, whole: the line number is on a later line
        text = _one_line(str(exc)) or type(exc).__name__
        said = f" (MuJoCo warned: {'; '.join(w.strip() for w in warnings)})" if warnings else ""
        raise UserError(f"{source}: MuJoCo cannot load it: {text}{said}") from None
    finally:
        mujoco.set_mju_user_warning(before)
    for text in warnings:
        if before is not None:
            before(text)
        else:
            print(f"WARNING: {text}", file=sys.stderr)
    return model


def _one_line(text: str) -> str:
    """A multi-line MuJoCo message on one line: ``"XML parse error 6:\\nLine number=4"`` -> ``"XML parse
    error 6: Line number=4"``, other lines joined by ``;``."""
    out = ""
    for line in (part.strip() for part in text.splitlines()):
        if line:
            out = line if not out else f"{out} {line}" if out.endswith(":") else f"{out}; {line}"
    return out


def _name(mujoco, model, objtype, i: int, fallback: str) -> str:
    return mujoco.mj_id2name(model, objtype, i) or f"{fallback}{i}"


@dataclass(frozen=True, eq=False)
class ModelReport:
    """Isotropy of a model at one configuration (accelerations in m/s^2).

    Attributes:
      eta, a_min, a_max, u_min, u_max: sampled over ``n_directions`` lattice directions;
      eta_exact, a_min_exact, a_max_exact, u_min_exact, u_max_exact: over the whole sphere;
      actuation: the ActuationModel behind them (A in m/s^2 per unit effort, bounds in N or N m);
      actuators, external, unilateral: per actuator name, whether it is an external force and
        whether its effort range is one-sided;
      mass_kg: the robot's mass; base_joints: the joints held fixed; qpos: the configuration.
    """

    eta: float
    a_min: float
    a_max: float
    u_min: np.ndarray
    u_max: np.ndarray
    eta_exact: float
    a_min_exact: float
    a_max_exact: float
    u_min_exact: np.ndarray
    u_max_exact: np.ndarray
    n_directions: int
    actuation: ActuationModel
    actuators: tuple[str, ...]
    external: np.ndarray
    unilateral: np.ndarray
    mass_kg: float
    base_joints: tuple[str, ...]
    qpos: np.ndarray

    def to_dict(self) -> dict:
        a = self.actuation
        return {
            "eta": self.eta, "eta_exact": self.eta_exact, "a_min_mps2": self.a_min, "a_max_mps2": self.a_max,
            "a_min_exact_mps2": self.a_min_exact, "a_max_exact_mps2": self.a_max_exact,
            "u_min": self.u_min.tolist(), "u_max": self.u_max.tolist(),
            "u_min_exact": self.u_min_exact.tolist(), "u_max_exact": self.u_max_exact.tolist(),
            "n_directions": self.n_directions, "n_actuators": a.n, "actuators": list(self.actuators),
            "external": [bool(v) for v in self.external], "unilateral": [bool(v) for v in self.unilateral],
            "n_unilateral": int(self.unilateral.sum()), "n_external": int(self.external.sum()),
            "mass_kg": self.mass_kg, "base_joints": list(self.base_joints),
            "A_mps2_per_effort": a.A.tolist(), "effort_lower": a.lower.tolist(), "effort_upper": a.upper.tolist(),
            "qpos": self.qpos.tolist(),
        }


class ModelIsotropy:
    """A(q) and the effort bounds of one MuJoCo model, for one configuration or a batch.

    Args:
      model: a ``mujoco.MjModel``, a model file or a shipped name.
      base: joint names held fixed; ``None`` holds every free joint, ``()`` none.
    """

    def __init__(self, model, base=None, label: str | None = None) -> None:
        mujoco = _mj()
        self.label = label or (str(model) if not isinstance(model, mujoco.MjModel) else "model")
        m = load_model(model)
        self.model = m
        self.data = mujoco.MjData(m)
        if m.nu == 0:
            raise UserError(f"{self.label}: no actuators, so nothing accelerates the centre of mass")
        joints = [_name(mujoco, m, mujoco.mjtObj.mjOBJ_JOINT, j, "joint") for j in range(m.njnt)]
        free = int(mujoco.mjtJoint.mjJNT_FREE)
        if base is None:
            base_ids = [j for j in range(m.njnt) if m.jnt_type[j] == free]
        else:
            base_ids = []
            for name in base:
                if name not in joints:
                    raise UserError(f"{self.label}: no joint {name!r} to hold as the base{did_you_mean(name, joints)}")
                base_ids.append(joints.index(name))
        self.base_joints = tuple(joints[j] for j in base_ids)
        ndof = {int(mujoco.mjtJoint.mjJNT_FREE): 6, int(mujoco.mjtJoint.mjJNT_BALL): 3,
                int(mujoco.mjtJoint.mjJNT_SLIDE): 1, int(mujoco.mjtJoint.mjJNT_HINGE): 1}
        held = np.zeros(m.nv, dtype=bool)
        for j in base_ids:
            adr = int(m.jnt_dofadr[j])
            held[adr:adr + ndof[int(m.jnt_type[j])]] = True
        self.keep = np.flatnonzero(~held)
        # The robot is the tree of the first base joint (a second free body, a ball say, is not it).
        self.root = int(m.body_rootid[m.jnt_bodyid[base_ids[0]]]) if base_ids else 0
        # From body_mass rather than body_subtreemass, which is fixed at compile time.
        self.bodies = np.flatnonzero(m.body_rootid == self.root) if self.root else np.arange(m.nbody)
        self.mass_kg = float(m.body_mass[self.bodies].sum())
        if not self.mass_kg > 0:
            raise UserError(f"{self.label}: the robot has no mass")
        free_base = [j for j in base_ids if m.jnt_type[j] == free and int(m.body_rootid[m.jnt_bodyid[j]]) == self.root]
        self.trans = np.arange(3) + int(m.jnt_dofadr[free_base[0]]) if free_base else None
        self.actuators = tuple(_name(mujoco, m, mujoco.mjtObj.mjOBJ_ACTUATOR, i, "actuator") for i in range(m.nu))
        self._rules = [self._bound_rule(i) for i in range(m.nu)]
        self._joint_clip = [self._joint_force_clip(i) for i in range(m.nu)]

    # --- configurations ------------------------------------------------------------------------

    def configuration(self, keyframe: str | None = None, qpos=None) -> np.ndarray:
        """``qpos`` (nq,) from a keyframe name, an array or ``None`` (the model's ``qpos0``)."""
        mujoco = _mj()
        m = self.model
        if keyframe is not None and qpos is not None:
            raise UserError("give a keyframe or a qpos, not both")
        if keyframe is not None:
            names = [_name(mujoco, m, mujoco.mjtObj.mjOBJ_KEY, k, "key") for k in range(m.nkey)]
            if keyframe not in names:
                have = f"its keyframes are {', '.join(names)}" if names else "it has no keyframes"
                raise UserError(f"{self.label}: no keyframe {keyframe!r}; {have}{did_you_mean(keyframe, names)}")
            return np.array(m.key_qpos[names.index(keyframe)], dtype=np.float64)
        if qpos is None:
            return np.array(m.qpos0, dtype=np.float64)
        return self.check_qpos(qpos)[0]

    def check_qpos(self, qpos) -> np.ndarray:
        """(T, nq) float64 from (nq,) or (T, nq), else UserError."""
        try:
            q = np.asarray(qpos, dtype=np.float64)
        except (TypeError, ValueError):
            raise UserError(f"{self.label}: qpos must be numbers") from None
        if q.ndim == 1:
            q = q[None]
        nq = self.model.nq
        if q.ndim != 2 or q.shape[1] != nq or q.shape[0] == 0:
            raise UserError(f"{self.label}: qpos must have shape ({nq},) or (T, {nq}), got {np.shape(qpos)}")
        if not np.isfinite(q).all():
            raise UserError(f"{self.label}: qpos must be finite")
        return q

    # --- effort bounds -------------------------------------------------------------------------

    def _bound_rule(self, i: int):
        mujoco = _mj()
        m = self.model
        gain, bias, dyn = int(m.actuator_gaintype[i]), int(m.actuator_biastype[i]), int(m.actuator_dyntype[i])
        g = mujoco.mjtGain
        b = mujoco.mjtBias
        dy = mujoco.mjtDyn
        ctrl = tuple(m.actuator_ctrlrange[i]) if m.actuator_ctrllimited[i] else (-np.inf, np.inf)
        act = tuple(m.actuator_actrange[i]) if m.actuator_actlimited[i] else None
        if gain == int(g.mjGAIN_MUSCLE) and bias in (int(b.mjBIAS_MUSCLE), int(b.mjBIAS_NONE)):
            return ("muscle", act or (0.0, 1.0))
        if gain in (int(g.mjGAIN_FIXED), int(g.mjGAIN_AFFINE)) and bias in (int(b.mjBIAS_NONE), int(b.mjBIAS_AFFINE)):
            if dyn == int(dy.mjDYN_NONE):
                rng = ctrl
            elif dyn in (int(dy.mjDYN_FILTER), int(dy.mjDYN_FILTEREXACT)):
                rng = act or ctrl  # the filter's state follows ctrl
            elif dyn == int(dy.mjDYN_INTEGRATOR):
                rng = act or (-np.inf, np.inf)
            elif dyn == int(dy.mjDYN_MUSCLE):
                rng = act or (0.0, 1.0)
            else:
                rng = None
            if rng is not None:
                return ("affine", rng)
        return ("forcerange", None)

    def _joint_force_clip(self, i: int):
        """(lo, hi) effort limits from the joint's ``actuatorfrcrange`` (it clips the gear-scaled
        force at the joint), or None. With several actuators on one such joint each is clipped on
        its own, an outer bound of the jointly clipped set."""
        mujoco = _mj()
        m = self.model
        if int(m.actuator_trntype[i]) not in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            return None
        j = int(m.actuator_trnid[i, 0])
        gear = float(m.actuator_gear[i, 0])
        if not m.jnt_actfrclimited[j] or gear == 0:
            return None
        ends = sorted(float(v) / gear for v in m.jnt_actfrcrange[j])
        return ends[0], ends[1]

    def _bounds(self, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Effort bounds (T, nu) at actuator lengths (T, nu) and zero velocity."""
        mujoco = _mj()
        m = self.model
        t = lengths.shape[0]
        lo = np.full((t, m.nu), -np.inf)
        hi = np.full((t, m.nu), np.inf)
        for i, (kind, rng) in enumerate(self._rules):
            ln = lengths[:, i]
            if kind == "affine":
                gp, bp = m.actuator_gainprm[i], m.actuator_biasprm[i]
                gainv = gp[0] + (gp[1] * ln if int(m.actuator_gaintype[i]) == int(mujoco.mjtGain.mjGAIN_AFFINE) else 0.0)
                biasv = bp[0] + bp[1] * ln if int(m.actuator_biastype[i]) == int(mujoco.mjtBias.mjBIAS_AFFINE) else np.zeros(t)
                gainv = np.broadcast_to(gainv, (t,))
                with np.errstate(invalid="ignore"):
                    ends = np.stack([np.where(gainv == 0, 0.0, gainv * rng[0]), np.where(gainv == 0, 0.0, gainv * rng[1])]) + biasv
                lo[:, i], hi[:, i] = ends.min(axis=0), ends.max(axis=0)
            elif kind == "muscle":
                prm = np.ascontiguousarray(m.actuator_gainprm[i, :9])
                bprm = np.ascontiguousarray(m.actuator_biasprm[i, :9])
                lr = np.ascontiguousarray(m.actuator_lengthrange[i])
                acc0 = float(m.actuator_acc0[i])
                for k in range(t):
                    gv = mujoco.mju_muscleGain(float(ln[k]), 0.0, lr, acc0, prm)
                    bv = mujoco.mju_muscleBias(float(ln[k]), lr, acc0, bprm) if m.actuator_biastype[i] else 0.0
                    ends = (gv * rng[0] + bv, gv * rng[1] + bv)
                    lo[k, i], hi[k, i] = min(ends), max(ends)
            if m.actuator_forcelimited[i]:
                flo, fhi = m.actuator_forcerange[i]
                lo[:, i] = np.clip(lo[:, i], flo, fhi)
                hi[:, i] = np.clip(hi[:, i], flo, fhi)
            if self._joint_clip[i] is not None:
                lo[:, i] = np.clip(lo[:, i], *self._joint_clip[i])
                hi[:, i] = np.clip(hi[:, i], *self._joint_clip[i])
        bad = ~(np.isfinite(lo) & np.isfinite(hi)).all(axis=0)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            kind = self._rules[i][0]
            why = ("its gain type has no effort range we can read without a forcerange" if kind == "forcerange"
                   else "no ctrlrange, actrange or forcerange bounds it")
            raise UserError(f"{self.label}: actuator {self.actuators[i]!r} has an unbounded effort: {why}")
        return lo, hi

    # --- A(q) ----------------------------------------------------------------------------------

    def _position_terms(self, q: np.ndarray):
        """Per configuration: dense M, actuator moments, CoM Jacobian and actuator lengths."""
        mujoco = _mj()
        m, d = self.model, self.data
        t = q.shape[0]
        full_m = np.zeros((t, m.nv, m.nv))
        moment = np.zeros((t, m.nu, m.nv))
        jac = np.zeros((t, 3, m.nv))
        lengths = np.zeros((t, m.nu))
        d.qvel[:] = 0.0
        for k in range(t):
            d.qpos[:] = q[k]
            # mj_fwdPosition minus collision and constraints: what M, J_c and the moments need.
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_tendon(m, d)
            mujoco.mj_transmission(m, d)
            mujoco.mj_makeM(m, d)
            mujoco.mj_fullM(m, d, full_m[k])
            mujoco.mju_sparse2dense(moment[k], d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
            mujoco.mj_jacSubtreeCom(m, d, jac[k], self.root)
            lengths[k] = d.actuator_length
        return full_m, moment, jac, lengths

    def columns(self, qpos) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """A (T, 3, nu) in m/s^2 per unit effort, bounds (T, nu) each, external (T, nu) bool."""
        q = self.check_qpos(qpos)
        full_m, moment, jac, lengths = self._position_terms(q)
        keep = self.keep
        a = np.zeros((q.shape[0], 3, self.model.nu))
        if keep.size:
            m_rr = full_m[:, keep][:, :, keep]
            chol = self._cholesky(m_rr)
            rhs = moment[:, :, keep].transpose(0, 2, 1)  # (T, r, nu)
            x = np.linalg.solve(chol.transpose(0, 2, 1), np.linalg.solve(chol, rhs))
            jk = jac[:, :, keep]
            a = jk @ x
            # A column far below |J_c| |M^-1 tau| is cancellation: an internal force on a robot
            # with nothing held, whose CoM it cannot move. Keep it exactly zero, not rounding noise.
            bound = np.linalg.norm(jk, axis=(1, 2))[:, None] * np.linalg.norm(x, axis=1)
            a = np.where((np.linalg.norm(a, axis=1) <= _CANCEL_TOL * bound)[:, None, :], 0.0, a)
        if self.trans is not None:
            force = moment[:, :, self.trans]  # (T, nu, 3): net world force on the free base
            scale = np.abs(moment).max(axis=2)
            external = np.linalg.norm(force, axis=2) > _EXTERNAL_TOL * scale
            a = np.where(external[:, None, :], force.transpose(0, 2, 1) / self.mass_kg, a)
        else:
            external = np.zeros((q.shape[0], self.model.nu), dtype=bool)
        lo, hi = self._bounds(lengths)
        return a, lo, hi, external

    def _cholesky(self, m_rr: np.ndarray) -> np.ndarray:
        diag = np.einsum("tii->ti", m_rr)
        try:
            chol = np.linalg.cholesky(m_rr)
        except np.linalg.LinAlgError:
            chol = None
        if chol is not None:
            piv = np.einsum("tii->ti", chol) ** 2
            bad = piv <= _SINGULAR_TOL * np.maximum(diag.max(axis=1, keepdims=True), 1e-300)
            if not bad.any():
                return chol
        # Name the first DoF that has no inertia of its own once the base is held.
        w = np.linalg.eigvalsh(m_rr)
        t = int(np.argmin(w[:, 0] / np.maximum(w[:, -1], 1e-300)))
        dof = int(self.keep[int(np.argmin(diag[t]))])
        mujoco = _mj()
        joint = _name(mujoco, self.model, mujoco.mjtObj.mjOBJ_JOINT, int(self.model.dof_jntid[dof]), "joint")
        raise UserError(f"{self.label}: singular mass matrix with the base held (smallest eigenvalue "
                        f"{w[t, 0]:.3g} against {w[t, -1]:.3g}; look at joint {joint!r})")

    def actuation(self, qpos) -> ActuationModel:
        """The :class:`ActuationModel` at one configuration (nq,)."""
        a, lo, hi, _ = self.columns(qpos)
        return ActuationModel(a[0], lo[0], hi[0])

    # --- isotropy ------------------------------------------------------------------------------

    def report(self, qpos, n_directions: int = DEFAULT_DIRECTIONS) -> ModelReport:
        """Sampled and exact isotropy at one configuration (nq,)."""
        from codesign.isotropy.metrics import isotropy

        q = self.check_qpos(qpos)
        if q.shape[0] != 1:
            raise UserError(f"{self.label}: report takes one configuration, got {q.shape[0]}")
        a, lo, hi, ext = self.columns(q)
        model = ActuationModel(a[0], lo[0], hi[0])
        s = isotropy(model, "sampled", n_directions)
        e = isotropy(model, "exact")
        unilateral = (lo[0] >= 0) | (hi[0] <= 0)
        return ModelReport(s.eta, s.a_min, s.a_max, s.u_min, s.u_max, e.eta, e.a_min, e.a_max, e.u_min, e.u_max,
                           int(n_directions), model, self.actuators, ext[0], unilateral, self.mass_kg,
                           self.base_joints, q[0].copy())

    def trajectory(self, qpos, n_directions: int = DEFAULT_DIRECTIONS, exact: bool = True) -> dict[str, np.ndarray]:
        """eta(t), a_min(t), a_max(t) (m/s^2) along (T, nq) configurations, sampled and exact."""
        a, lo, hi, _ = self.columns(qpos)
        centres = np.einsum("tcn,tn->tc", a, (lo + hi) / 2.0)
        gens = (a * ((hi - lo) / 2.0)[:, None, :]).transpose(0, 2, 1)
        s_lo, s_hi, _, _ = sampled_extrema(centres, gens, direction_lattice(n_directions))
        s_lo = np.maximum(s_lo, 0.0)
        out = {"eta": np.divide(s_lo, s_hi, out=np.zeros_like(s_hi), where=s_hi > 0), "a_min": s_lo, "a_max": s_hi}
        if exact:
            e_lo, e_hi = exact_extrema(centres, gens)
            out.update(eta_exact=np.divide(e_lo, e_hi, out=np.zeros_like(e_hi), where=e_hi > 0),
                       a_min_exact=e_lo, a_max_exact=e_hi)
        return out


def model_isotropy(model, keyframe: str | None = None, qpos=None, base=None,
                   n_directions: int = DEFAULT_DIRECTIONS) -> ModelReport:
    """Isotropy of a ``mujoco.MjModel`` (or model file, or shipped name) at a keyframe, a qpos or
    ``qpos0``, with the base joints held (default: the free joints)."""
    mi = ModelIsotropy(model, base)
    return mi.report(mi.configuration(keyframe, qpos), n_directions)


def forward_dynamics_columns(model, qpos, base=None) -> np.ndarray:
    """Reference columns (3, nu) of A from ``mj_forward``; of :class:`ModelIsotropy` it takes only which
    DoFs are the base, the root body and the mass, none of the dynamics.

    For each actuator in turn: every actuator made a plain unit-gain force actuator (no dynamics,
    bias, clamping or delay), ``ctrl = e_i`` (a unit effort), ``q-dot = 0``, gravity, contacts,
    limits, equality constraints and passive forces off. Internal actuators see the base held by
    an armature of 1e30 on its DoFs (the residual base acceleration is ~1e-30 of the rest); an
    external one sees the free robot. The CoM acceleration is the mass-weighted mean of
    ``mj_objectAcceleration`` over the robot's bodies after ``mj_rnePostConstraint``.
    """
    mujoco = _mj()
    probe = ModelIsotropy(model, base)  # only for which DoFs are the base and which body is the root
    q = probe.check_qpos(qpos)[0]
    src = probe.model
    out = np.zeros((3, src.nu))
    bodies = [int(b) for b in probe.bodies]
    held = np.setdiff1d(np.arange(src.nv), probe.keep)
    for floating in (False, True):
        m = _copy_model(src)
        m.opt.gravity[:] = 0.0
        off = mujoco.mjtDisableBit
        m.opt.disableflags |= int(off.mjDSBL_CONSTRAINT | off.mjDSBL_SPRING | off.mjDSBL_DAMPER | off.mjDSBL_GRAVITY)
        m.actuator_dyntype[:] = int(mujoco.mjtDyn.mjDYN_NONE)
        m.actuator_gaintype[:] = int(mujoco.mjtGain.mjGAIN_FIXED)
        m.actuator_biastype[:] = int(mujoco.mjtBias.mjBIAS_NONE)
        m.actuator_gainprm[:] = 0.0
        m.actuator_gainprm[:, 0] = 1.0
        m.actuator_forcelimited[:] = 0
        m.actuator_ctrllimited[:] = 0
        m.jnt_actfrclimited[:] = 0
        m.actuator_delay[:] = 0.0
        if not floating:
            m.dof_armature[held] += 1e30
        d = mujoco.MjData(m)
        for i in range(src.nu):
            mujoco.mj_resetData(m, d)
            d.qpos[:] = q
            d.ctrl[:] = 0.0
            d.ctrl[i] = 1.0
            if m.actuator_actadr[i] >= 0:  # a stateful actuator's force reads its last act slot
                d.act[m.actuator_actadr[i] + m.actuator_actnum[i] - 1] = 1.0
            mujoco.mj_forward(m, d)
            mujoco.mj_rnePostConstraint(m, d)
            acc = np.zeros(6)
            total = np.zeros(3)
            for body in bodies:
                mujoco.mj_objectAcceleration(m, d, int(mujoco.mjtObj.mjOBJ_BODY), body, acc, 0)
                total += m.body_mass[body] * acc[3:]
            col = total / probe.mass_kg
            is_external = probe.trans is not None and bool(np.linalg.norm(_moment_on(m, d, i, probe.trans)) >
                                                             _EXTERNAL_TOL * max(np.abs(_moment_row(m, d, i)).max(), 1e-300))
            if is_external == floating:
                out[:, i] = col
    return out


def _moment_row(m, d, i: int) -> np.ndarray:
    mujoco = _mj()
    dense = np.zeros((m.nu, m.nv))
    mujoco.mju_sparse2dense(dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
    return dense[i]


def _moment_on(m, d, i: int, dofs: np.ndarray) -> np.ndarray:
    return _moment_row(m, d, i)[dofs]


def _copy_model(model):

    return copy.deepcopy(model)
