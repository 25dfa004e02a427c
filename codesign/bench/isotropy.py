"""``codesign bench isotropy``: morphologies per second for the batch API on one core; with
``--model MODEL``, configurations per second of a MuJoCo model's A(q) and eta (sampled and exact).

Model baseline: one configuration at a time, the straightforward way: ``mj_forward``, dense M,
moments and J_c, ``J_c M^-1`` with ``np.linalg.inv``, then :func:`codesign.isotropy.isotropy` twice
(sampled and exact). The batched path (:meth:`ModelIsotropy.trajectory`) runs only the position
stages it needs per configuration and does the linear algebra and both eta kernels over the batch.

Morphology baseline: the paper's formula written the straightforward way with numpy einsum,
``a = einsum('bkn,bn->bk', |einsum('kc,bnc->bkn', U, D)|, F)``, on all K directions, in chunks
of 64 morphologies so that its memory stays reasonable. Measured in the same run, on the same
random batch, best of ``--repeat`` runs; the report gives rates and the ratios.
"""

from __future__ import annotations

import argparse
import time

from codesign.fileio import strict_json
from codesign.errors import UserError
import numpy as np


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--legs", type=int, default=20, help="legs per morphology (default 20)")
    p.add_argument("--directions", type=int, default=2048, metavar="K", help="sampled directions (default 2048)")
    p.add_argument("--batch", type=int, default=4000, help="morphologies per timed call (default 4000)")
    p.add_argument("--repeat", type=int, default=3, help="timed repetitions, best kept (default 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--model", metavar="MODEL", default=None,
                   help="bench a MuJoCo model (.xml, .mjb or shipped name such as dm_control:quadruped) instead: "
                        "--batch random configurations (default 2000 with --model)")
    p.add_argument("--keyframe", metavar="NAME", default=None, help="with --model: configurations around this keyframe")
    p.set_defaults(single_thread=True)


def baseline_eta(directions, force_limits, lattice, chunk: int = 64):
    """The paper's eta, straightforwardly: every direction, every leg, einsum."""

    out = np.empty(len(directions))
    for s in range(0, len(directions), chunk):
        c = np.einsum("kc,bnc->bkn", lattice, directions[s:s + chunk])
        a = np.einsum("bkn,bn->bk", np.abs(c), force_limits[s:s + chunk])
        out[s:s + chunk] = a.min(axis=1) / a.max(axis=1)
    return out


def run(args: argparse.Namespace) -> int:

    from codesign.isotropy import direction_lattice, dynamic_isotropy_batch

    if args.model is not None:
        return run_model(args)
    if args.keyframe is not None:
        raise UserError("--keyframe needs --model")
    if args.legs < 4 or args.batch < 1 or args.repeat < 1:
        raise UserError("--legs must be >= 4, --batch and --repeat >= 1")
    rng = np.random.default_rng(args.seed)
    d = rng.standard_normal((args.batch, args.legs, 3))
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    f = np.full((args.batch, args.legs), 375.0)
    lattice = np.asarray(direction_lattice(args.directions))

    def best(fn):
        times, out = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    t_base, eta_base = best(lambda: baseline_eta(d, f, lattice))
    t_samp, eta_samp = best(lambda: dynamic_isotropy_batch(d, "sampled", args.directions, f))
    t_exact, eta_exact = best(lambda: dynamic_isotropy_batch(d, "exact", force_limits=f))
    result = {
        "legs": args.legs,
        "directions": args.directions,
        "batch": args.batch,
        "threads": "1 (OPENBLAS/OMP/MKL_NUM_THREADS=1)",
        "baseline_per_s": args.batch / t_base,
        "sampled_per_s": args.batch / t_samp,
        "exact_per_s": args.batch / t_exact,
        "sampled_speedup": t_base / t_samp,
        "exact_speedup": t_base / t_exact,
        "sampled_max_abs_diff_vs_baseline": float(np.max(np.abs(eta_samp - eta_base))),
        "exact_le_sampled": bool(np.all(eta_exact <= eta_samp + 1e-12)),
        "mean_eta_sampled": float(eta_samp.mean()),
        "mean_eta_exact": float(eta_exact.mean()),
    }
    if args.json:
        print(strict_json(result))
        return 0
    print(f"isotropy batch: {args.batch} random {args.legs}-leg morphologies, K = {args.directions}, one thread, best of {args.repeat}")
    print(f"  baseline einsum   {result['baseline_per_s']:10.0f} /s")
    print(f"  sampled (batch)   {result['sampled_per_s']:10.0f} /s   {result['sampled_speedup']:5.1f}x   "
          f"max |d eta| vs baseline {result['sampled_max_abs_diff_vs_baseline']:.1e}")
    print(f"  exact   (batch)   {result['exact_per_s']:10.0f} /s   {result['exact_speedup']:5.1f}x   "
          f"exact <= sampled: {result['exact_le_sampled']}")
    return 0


def random_configurations(mi, n: int, seed: int, keyframe: str | None = None):
    """(n, nq) configurations: each limited hinge or slide joint uniform in its range, unlimited
    ones within +-0.5 (rad or m) of the start; the base and ball joints stay at the start."""
    import mujoco

    m = mi.model
    start = mi.configuration(keyframe)
    q = np.tile(start, (n, 1))
    rng = np.random.default_rng(seed)
    held = set(mi.base_joints)
    for j in range(m.njnt):
        if int(m.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint{j}") in held:
            continue
        adr = int(m.jnt_qposadr[j])
        if m.jnt_limited[j]:
            lo, hi = m.jnt_range[j]
        else:
            lo, hi = start[adr] - 0.5, start[adr] + 0.5
        q[:, adr] = rng.uniform(lo, hi, n)
    return q


def baseline_model_eta(mi, qs, n_directions: int):
    """eta (sampled, exact) one configuration at a time, written the straightforward way."""
    import mujoco

    from codesign.isotropy import ActuationModel, isotropy

    m = mi.model
    d = mujoco.MjData(m)
    keep = mi.keep
    full = np.zeros((m.nv, m.nv))
    moment = np.zeros((m.nu, m.nv))
    jac = np.zeros((3, m.nv))
    out = np.empty((len(qs), 2))
    for k, q in enumerate(qs):
        d.qpos[:] = q
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mj_fullM(m, d, full)
        mujoco.mju_sparse2dense(moment, d.actuator_moment, d.moment_rownnz, d.moment_rowadr, d.moment_colind)
        mujoco.mj_jacSubtreeCom(m, d, jac, mi.root)
        a = jac[:, keep] @ np.linalg.inv(full[np.ix_(keep, keep)]) @ moment[:, keep].T
        if mi.trans is not None:
            for i in range(m.nu):
                f = moment[i, mi.trans]
                if np.linalg.norm(f) > 1e-9 * np.abs(moment[i]).max():
                    a[:, i] = f / mi.mass_kg
        lo, hi = mi._bounds(np.array(d.actuator_length)[None])
        model = ActuationModel(a, lo[0], hi[0])
        out[k] = isotropy(model, "sampled", n_directions).eta, isotropy(model, "exact").eta
    return out


def run_model(args: argparse.Namespace) -> int:

    from codesign.sim.model_isotropy import ModelIsotropy

    if args.repeat < 1:
        raise UserError("--repeat must be >= 1")
    n = 2000 if args.batch == 4000 else args.batch  # 4000 is the morphology default
    if n < 1:
        raise UserError("--batch must be >= 1")
    mi = ModelIsotropy(args.model, label=args.model)
    qs = random_configurations(mi, n, args.seed, args.keyframe)

    def best(fn):
        times, out = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    n_base = min(n, 200)  # the baseline's rate does not depend on the batch; keep it short
    t_base, base = best(lambda: baseline_model_eta(mi, qs[:n_base], args.directions))
    t_fast, res = best(lambda: mi.trajectory(qs, args.directions))
    result = {
        "model": args.model, "actuators": mi.model.nu, "dofs": mi.model.nv, "directions": args.directions,
        "configurations": n, "baseline_configurations": n_base, "threads": "1 (OPENBLAS/OMP/MKL_NUM_THREADS=1)",
        "baseline_per_s": n_base / t_base, "batched_per_s": n / t_fast, "speedup": (n / t_fast) / (n_base / t_base),
        "max_abs_diff_eta_vs_baseline": float(np.max(np.abs(res["eta"][:n_base] - base[:, 0]))),
        "max_abs_diff_eta_exact_vs_baseline": float(np.max(np.abs(res["eta_exact"][:n_base] - base[:, 1]))),
        "mean_eta": float(res["eta"].mean()), "mean_eta_exact": float(res["eta_exact"].mean()),
    }
    if args.json:
        print(strict_json(result))
        return 0
    print(f"isotropy of {args.model}: {mi.model.nu} actuators, {mi.model.nv} DoFs, {n} random configurations, "
          f"K = {args.directions}, sampled and exact eta, one thread, best of {args.repeat}")
    print(f"  baseline (one at a time)   {result['baseline_per_s']:10.0f} configurations/s")
    print(f"  batched                    {result['batched_per_s']:10.0f} configurations/s   {result['speedup']:5.1f}x   "
          f"max |d eta| vs baseline {result['max_abs_diff_eta_vs_baseline']:.1e} (exact "
          f"{result['max_abs_diff_eta_exact_vs_baseline']:.1e})")
    return 0
