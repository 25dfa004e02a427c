"""``codesign model SPEC``: the MuJoCo robot of a morphology, as MJCF or as a geometry report."""

from __future__ import annotations

import argparse

from codesign.fileio import strict_json
from codesign.errors import UserError
from codesign.fileio import atomic_write_text
from codesign.fileio import check_output_file
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="MuJoCo model of a morphology (MJCF file or geometry report)",
                       description="Write the robot as a self-contained MJCF file (view it with "
                                   "`python -m mujoco.viewer --mjcf FILE.xml`) or print its geometry.")
    p.add_argument("spec", metavar="SPEC", help="morphology spec or file")
    p.add_argument("--output", "-o", metavar="FILE.xml", help="write MJCF here")
    p.add_argument("--json", action="store_true", help="print the geometry report as JSON")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from codesign.morphology import parse
    from codesign.sim.robot import geometry_report, to_xml

    morph = parse(args.spec)
    if args.output:
        out = Path(args.output)
        if out.suffix.lower() != ".xml":
            raise UserError(f"--output: expected a .xml file, got {args.output}")

        check_output_file(out)
        atomic_write_text(out, to_xml(morph))
    report = geometry_report(morph).to_dict()
    if args.json:
        print(strict_json(report))
    elif args.output:
        print(f"wrote {args.output} ({morph.n_legs} legs, {report['mass_kg']:.2f} kg)")
    else:
        r = report
        print(f"{morph.name}: {r['n_legs']} legs, {r['mass_kg']:.2f} kg")
        print(f"  span retracted / home / extended: {r['span_retracted_m']:.3f} / {r['span_home_m']:.3f} / {r['span_extended_m']:.3f} m")
        print(f"  min leg angle {r['min_leg_angle_deg']:.1f} deg; retracted feet touch below {r['feet_touch_angle_deg']:.1f} deg"
              f" -> feet {'clear' if r['feet_clear'] else 'TOUCH'}")
    return 0
