"""``codesign isotropy SPEC``: the surrogate metrics of one morphology."""

from __future__ import annotations

import argparse
import json


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("isotropy", help="dynamic isotropy and ellipsoid metrics of a morphology",
                       description="Dynamic isotropy and ellipsoid metrics of a morphology. SPEC is a generator "
                                   "name (dodecahedron, thomson:20, random:12:7, perturbed:thomson:20:0.3:1, ...) or a "
                                   ".json/.npy/.csv file.")
    p.add_argument("spec", metavar="SPEC")
    p.add_argument("--directions", type=int, default=2048, metavar="K", help="sampled directions (default 2048)")
    p.add_argument("--kind", choices=("bilateral", "cable", "rotor"), default="bilateral", help="actuator model")
    p.add_argument("--no-mvee", action="store_true", help="skip the Loewner-John ellipsoid (cvxpy)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from codesign.errors import UserError
    from codesign.isotropy import surrogate_report
    from codesign.morphology import parse

    if args.directions < 2:
        raise UserError(f"--directions must be >= 2, got {args.directions}")
    from codesign.limits import check_limit

    check_limit("directions", args.directions, "--directions")
    report = surrogate_report(parse(args.spec), n_directions=args.directions, mvee=not args.no_mvee, kind=args.kind)
    if args.json:
        print(json.dumps(report))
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
