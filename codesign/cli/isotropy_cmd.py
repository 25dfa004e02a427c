"""``codesign isotropy SPEC|MODEL``: the surrogate metrics of one morphology, or the dynamic isotropy
of any MuJoCo model (.xml, .mjb or a shipped name) at a configuration or along a trajectory."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from codesign.fileio import strict_json
from codesign.control.render import record_episode
from codesign.errors import MorphologyError, UserError, did_you_mean
from codesign.fileio import check_output_file
from codesign.limits import check_count
from codesign.limits import check_limit
import numpy as np
import sys
import time


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("isotropy", help="dynamic isotropy of a morphology or of any MuJoCo model",
                       description="Dynamic isotropy and ellipsoid metrics of a morphology, or the quasi-static "
                                   "dynamic isotropy A(q) = J_c M^-1 of a MuJoCo model. SPEC is a generator name "
                                   "(dodecahedron, thomson:20, random:12:7, perturbed:thomson:20:0.3:1, ...) or a "
                                   ".json/.npy/.csv file; MODEL is an MJCF .xml, a compiled .mjb, a shipped name ("
                                   + ", ".join(_shipped()) + ") or robot_descriptions:NAME.")
    p.add_argument("spec", metavar="SPEC|MODEL")
    p.add_argument("--directions", type=int, default=2048, metavar="K", help="sampled directions (default 2048)")
    p.add_argument("--kind", choices=("bilateral", "cable", "rotor"), default=None,
                   help="actuator model of a morphology (default bilateral; a MuJoCo model's come from its actuators)")
    p.add_argument("--no-mvee", action="store_true", help="skip the Loewner-John ellipsoid (cvxpy)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    m = p.add_argument_group("MuJoCo models")
    m.add_argument("--keyframe", metavar="NAME", help="configuration from this keyframe (default qpos0)")
    m.add_argument("--qpos", metavar="FILE.npy", help="configuration from an (nq,) array")
    m.add_argument("--base", metavar="JOINT", action="append", default=None,
                   help="joint held fixed as the base (repeatable; default every free joint; 'none' holds nothing; "
                        "a planar robot names its root joints, e.g. --base rootx --base rootz --base rooty)")
    m.add_argument("--check", action="store_true",
                   help="also compare every column of A with a forward-dynamics reference (mj_forward, unit effort)")
    m.add_argument("--trajectory", metavar="QPOS.npy", help="eta along a (T, nq) trajectory, written as Parquet")
    m.add_argument("--timestep", type=float, default=None, metavar="S",
                   help="seconds between trajectory rows (default: the model's timestep)")
    m.add_argument("--output", "-o", metavar="OUT.parquet", help="trajectory table (default QPOS.isotropy.parquet)")
    m.add_argument("--figure", metavar="FIG.png", help="trajectory figure: clouds at a few instants and eta over time")
    m.add_argument("--instants", type=int, default=4, metavar="N", help="clouds in the trajectory figure (default 4)")
    e = p.add_argument_group("an episode of our own robot (SPEC) under a controller, as the trajectory")
    e.add_argument("--episode", type=int, default=None, metavar="N", help="episode N of the eval stream")
    e.add_argument("--policy", metavar="P.npz", default=None,
                   help="policy file or 'prior' (the packaged prior; default: the passive robot)")
    e.add_argument("--task", default="flat", help="flat, leg_failure, payload, terrain or stabilization (default flat)")
    e.add_argument("--seed", type=int, default=0, help="eval-stream seed (default 0)")
    p.set_defaults(func=run)


def _shipped() -> list[str]:
    # The names only: importing codesign.sim.model_isotropy stays cheap (MuJoCo loads on use).
    from codesign.sim.model_isotropy import SHIPPED_MODELS

    return list(SHIPPED_MODELS)


def run(args: argparse.Namespace) -> int:
    from codesign.isotropy import surrogate_report
    from codesign.morphology import parse
    from codesign.sim.model_isotropy import SHIPPED_MODELS, is_model_source, model_forms

    if args.directions < 2:
        raise UserError(f"--directions must be >= 2, got {args.directions}")

    check_limit("directions", args.directions, "--directions")
    model_only = [flag for flag, v in (("--keyframe", args.keyframe), ("--qpos", args.qpos), ("--base", args.base),
                                       ("--trajectory", args.trajectory), ("--output", args.output),
                                       ("--figure", args.figure), ("--timestep", args.timestep),
                                       ("--check", args.check or None)) if v is not None]
    if is_model_source(args.spec):
        if args.episode is not None or args.policy is not None:
            raise UserError("--episode and --policy run our own robot: give a morphology SPEC, not a MuJoCo model")
        if args.kind is not None:
            raise UserError("--kind applies to morphology specs; a MuJoCo model's actuators say what they are")
        return _run_model(args)
    if args.episode is not None:
        return _run_episode(args, model_only)
    if args.policy is not None:
        raise UserError("--policy needs --episode")
    if model_only:
        raise UserError(f"{model_only[0]} applies to MuJoCo models (.xml, .mjb or a shipped name), not to {args.spec!r}")
    kind = args.kind or "bilateral"
    args.kind = kind
    try:
        morph = parse(args.spec)
    except MorphologyError as exc:
        if not str(exc).startswith("unknown morphology"):
            raise
        # This command takes MuJoCo models too: a mistyped model name is told the model forms.
        raise UserError(f"{exc}; or a MuJoCo model: {model_forms()}"
                        f"{did_you_mean(str(args.spec).lower(), SHIPPED_MODELS)}") from None
    report = surrogate_report(morph, n_directions=args.directions, mvee=not args.no_mvee, kind=kind)
    if args.json:
        print(strict_json(report))
        return 0
    r = report
    lines = [
        f"{r['name']}: {r['n_legs']} legs ({args.kind}), min leg angle {r['min_leg_angle_deg']:.1f} deg",
        f"  dynamic isotropy   eta = {r['eta']:.4f} (K = {r['n_directions']} directions), exact {r['eta_exact']:.6f}",
        f"  a_max(u) x mass    min {r['a_min_exact']:.1f} N, max {r['a_max_exact']:.1f} N over the sphere "
        f"({r['a_min_exact_mps2']:.1f}-{r['a_max_exact_mps2']:.1f} m/s^2 at the Argus mass {r['robot_mass_kg']:.2f} kg)",
        f"  analytic ellipsoid eta ~ {r['eta_ellipsoid']:.4f}   eigenvalues {', '.join(f'{v:.4g}' for v in r['ellipsoid_eigenvalues'])}",
    ]
    if "eta_mvee" in r:
        lines.append(f"  Loewner-John       eta ~ {r['eta_mvee']:.4f}   eigenvalues {', '.join(f'{v:.4g}' for v in r['mvee_eigenvalues'])}")
    lines += [
        f"  worst-direction disturbance bound {r['disturbance_bound_n']:.1f} N",
        f"  Thomson energy {r['thomson_energy']:.6f}",
    ]
    print("\n".join(lines))
    return 0


def _vec(v) -> str:
    """A unit direction, or "undefined" where there is none (a rank-deficient model: its weakest
    acceleration is 0 along a whole subspace, reported as the zero vector)."""
    if not any(x != 0 for x in v):
        return "undefined (rank-deficient: no acceleration along a whole subspace)"
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def _undefined_directions(doc: dict) -> dict:
    """``doc`` with each zero direction vector as null (JSON's "undefined")."""
    return {k: (None if k.startswith("u_") and isinstance(v, list) and not any(x != 0 for x in v) else v)
            for k, v in doc.items()}


def _load_npy(path: str, flag: str):


    try:
        array = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise UserError(f"{flag} {path}: cannot read a .npy array ({exc})") from None
    if not isinstance(array, np.ndarray) or not (np.issubdtype(array.dtype, np.floating)
                                                 or np.issubdtype(array.dtype, np.integer)):
        # A complex array would lose its imaginary part in the float conversion, without a word.
        dtype = getattr(array, "dtype", type(array).__name__)
        raise UserError(f"{flag} {path}: a real-valued (float or integer) array, got dtype {dtype}")
    return array


def _run_model(args: argparse.Namespace) -> int:
    from codesign.sim.model_isotropy import ModelIsotropy

    base = None if args.base is None else ([] if args.base == ["none"] else args.base)
    mi = ModelIsotropy(args.spec, base=base, label=args.spec)
    if args.trajectory is not None:
        if args.keyframe is not None or args.qpos is not None:
            raise UserError("--trajectory gives every configuration; drop --keyframe and --qpos")
        q = mi.check_qpos(_load_npy(args.trajectory, "--trajectory"))
        dt = float(mi.model.opt.timestep) if args.timestep is None else args.timestep
        return _run_trajectory(args, mi, q, dt, Path(args.output) if args.output else
                               Path(args.trajectory).with_suffix(".isotropy.parquet"))
    for flag, v in (("--output", args.output), ("--figure", args.figure), ("--timestep", args.timestep)):
        if v is not None:
            raise UserError(f"{flag} needs --trajectory")
    qpos = None if args.qpos is None else _load_npy(args.qpos, "--qpos")
    if qpos is not None and qpos.ndim != 1:
        raise UserError(f"--qpos {args.qpos}: expected one configuration of shape ({mi.model.nq},), got {qpos.shape}"
                        " (use --trajectory for several)")
    q = mi.configuration(args.keyframe, qpos)
    r = mi.report(q, args.directions)
    doc = {"model": args.spec, "keyframe": args.keyframe, **r.to_dict()}
    if args.check:

        from codesign.sim.model_isotropy import forward_dynamics_columns

        ref = forward_dynamics_columns(mi.model, q, base=base)
        norms = np.linalg.norm(ref, axis=0)
        diff = np.linalg.norm(r.actuation.A - ref, axis=0)
        # Columns the reference finds (nearly) zero, with no lever arm here, count in absolute terms.
        live = norms > 1e-10 * norms.max() if norms.max() > 0 else np.zeros_like(norms, dtype=bool)
        doc["forward_dynamics_max_rel_error"] = float((diff[live] / norms[live]).max()) if live.any() else 0.0
        doc["forward_dynamics_max_abs_error_mps2"] = float(diff.max())
    if args.json:
        print(strict_json(_undefined_directions(doc)))
        return 0
    where = f"keyframe {args.keyframe}" if args.keyframe else (f"qpos {args.qpos}" if args.qpos else "qpos0")
    held = ", ".join(r.base_joints) if r.base_joints else "none"
    print("\n".join([
        f"{args.spec} at {where}: {doc['n_actuators']} actuators ({doc['n_unilateral']} unilateral, "
        f"{doc['n_external']} external forces), {r.mass_kg:.3f} kg, base held: {held}",
        f"  dynamic isotropy   eta = {r.eta:.4f} (K = {r.n_directions} directions), exact {r.eta_exact:.6f}",
        f"  a_max(u)           min {r.a_min_exact:.4g} m/s^2 along {_vec(r.u_min_exact)}, "
        f"max {r.a_max_exact:.4g} m/s^2 along {_vec(r.u_max_exact)} over the sphere",
        f"  sampled            min {r.a_min:.4g} m/s^2 along {_vec(r.u_min)}, max {r.a_max:.4g} m/s^2 along {_vec(r.u_max)}",
    ]))
    if args.check:
        print(f"  forward dynamics   max relative column error {doc['forward_dynamics_max_rel_error']:.1e}, absolute "
              f"{doc['forward_dynamics_max_abs_error_mps2']:.1e} m/s^2 (mj_forward, unit effort, q-dot = 0, gravity off)")
    return 0


def _check_outputs(args: argparse.Namespace, out: Path) -> None:

    check_count("--instants", args.instants, "frames")
    # The table's and the figure's folders must exist: a command creates no folder the user did not name.
    check_output_file(out, "--output")
    if args.figure is not None:
        check_output_file(args.figure, "--figure")
    if args.timestep is not None and not (math.isfinite(args.timestep) and args.timestep > 0):
        raise UserError(f"--timestep must be a positive number of seconds, got {args.timestep}")
    if out.suffix.lower() != ".parquet":
        raise UserError(f"--output: expected a .parquet file, got {out}")
    if args.figure is not None:
        from codesign.analysis.style import output_paths

        output_paths(args.figure, None)  # a bad suffix fails before any work


def _run_episode(args: argparse.Namespace, model_only: list[str]) -> int:

    from codesign.sim.model_isotropy import ModelIsotropy

    stray = [f for f in model_only if f not in ("--output", "--figure", "--timestep")]
    if stray:
        raise UserError(f"{stray[0]} applies to MuJoCo models; --episode records its own trajectory")
    if args.timestep is not None:
        raise UserError("--timestep: an episode's rows are its control steps")
    if args.output is None:
        raise UserError("--episode needs -o OUT.parquet")
    out = Path(args.output)
    _check_outputs(args, out)
    rec = record_episode(args.spec, policy_path=args.policy, task=args.task, seed=args.seed, episode=args.episode,
                         warn=lambda msg: print(f"codesign isotropy: note: {msg}", file=sys.stderr, flush=True))
    label = f"{args.spec} ({args.task} episode {args.episode}, seed {args.seed}, {args.policy or 'passive'})"
    return _run_trajectory(args, ModelIsotropy(rec.model, label=label), rec.qpos, rec.dt_s, out)


def _run_trajectory(args: argparse.Namespace, mi, q, dt: float, out: Path) -> int:
    """eta along configurations q (T, nq) taken every dt seconds: Parquet at ``out``, optional figure."""

    import pyarrow as pa

    from codesign.isotropy import direction_lattice
    from codesign.results.store import write_table

    _check_outputs(args, out)
    t0 = time.perf_counter()
    res = mi.trajectory(q, args.directions)
    seconds = time.perf_counter() - t0
    columns = {"step": np.arange(len(q)), "time_s": np.arange(len(q)) * dt, "eta": res["eta"],
               "a_min_mps2": res["a_min"], "a_max_mps2": res["a_max"], "eta_exact": res["eta_exact"],
               "a_min_exact_mps2": res["a_min_exact"], "a_max_exact_mps2": res["a_max_exact"]}
    table = pa.table(columns).replace_schema_metadata({"model": mi.label, "n_directions": str(args.directions),
                                                      "base_joints": ",".join(mi.base_joints)})
    write_table(table, out)
    written = [out]
    if args.figure is not None:
        import pandas as pd

        from codesign.analysis.figures import isotropy_over_time

        u = direction_lattice(args.directions)
        picks = np.unique(np.linspace(0, len(q) - 1, min(args.instants, len(q))).round().astype(int))
        clouds = [(float(columns["time_s"][k]), mi.actuation(q[k]).support(u)) for k in picks]
        written += isotropy_over_time(args.figure, pd.DataFrame(columns), clouds, u, title=mi.label)
    summary = {"model": mi.label, "configurations": len(q), "seconds": seconds,
               "configurations_per_s": len(q) / seconds if seconds > 0 else None,
               "eta_mean": float(res["eta"].mean()), "eta_min": float(res["eta"].min()), "eta_max": float(res["eta"].max()),
               "eta_exact_mean": float(res["eta_exact"].mean()), "written": [str(w) for w in written]}
    if args.json:
        print(strict_json(summary))
        return 0
    print(f"{mi.label}: {len(q)} configurations in {seconds:.3f} s; eta {summary['eta_min']:.4f}..{summary['eta_max']:.4f} "
          f"(mean {summary['eta_mean']:.4f}, exact mean {summary['eta_exact_mean']:.4f})")
    for w in written:
        print(f"wrote {w}")
    return 0
