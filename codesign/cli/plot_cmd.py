"""``codesign plot ...``: single figures without a results folder."""

from __future__ import annotations

import argparse
from codesign.errors import UserError
from codesign.fileio import check_output_file


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="single figures from morphology specs (acceleration clouds, eta vs legs)")
    psub = p.add_subparsers(dest="figure", metavar="FIGURE", required=True)
    c = psub.add_parser("cloud", help="attainable-acceleration clouds of one or more morphologies",
                        description="3-D scatter of a_max(u) over the direction lattice, one panel per morphology; "
                                    "point radius and colour are the normalised magnitude (the paper's Fig. 2 and 3A).")
    c.add_argument("specs", nargs="+", metavar="SPEC", help="morphology spec (dodecahedron, thomson:32, ...) or file")
    c.add_argument("-o", "--output", required=True, metavar="FILE", help="output file, .png or .pdf")
    c.add_argument("--directions", type=int, default=2048, metavar="K", help="directions (default 2048)")
    c.add_argument("--columns", type=int, default=None, help="panels per row (default up to 4)")
    c.set_defaults(func=run)
    e = psub.add_parser("eta-legs", help="eta of Thomson layouts against leg count, plateau marked (Fig. 3B)",
                        description="eta of the Thomson layout for each leg count, with the plateau onset: the "
                                    "smallest leg count after which every larger one gains less than --slope in eta "
                                    "per added leg.")
    e.add_argument("-o", "--output", required=True, metavar="FILE", help="output file, .png or .pdf")
    e.add_argument("--legs", type=int, nargs=2, default=(6, 40), metavar=("MIN", "MAX"),
                   help="leg counts MIN..MAX in steps of 2 (default 6 40)")
    e.add_argument("--slope", type=float, default=None, help="plateau threshold in eta per leg (default 0.005)")
    e.add_argument("--directions", type=int, default=2048, metavar="K", help="directions (default 2048)")
    e.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from codesign.analysis import figures
    from codesign.analysis.stats import PLATEAU_SLOPE_PER_LEG, plateau_onset, symmetric_isotropy
    from codesign.analysis.style import output_paths

    if args.directions < 2:
        raise UserError(f"--directions must be >= 2, got {args.directions}")
    output_paths(args.output, None)  # reject a bad suffix before any work
    check_output_file(args.output, "-o")  # and a folder that does not exist
    if args.figure == "cloud":
        if args.columns is not None and args.columns < 1:
            raise UserError(f"--columns must be >= 1, got {args.columns}")
        paths = figures.acceleration_clouds(args.specs, args.output, n_directions=args.directions, columns=args.columns)
    else:
        lo, hi = args.legs
        if lo < 4 or hi <= lo:
            raise UserError(f"--legs must satisfy 4 <= MIN < MAX, got {lo} {hi}")
        slope = PLATEAU_SLOPE_PER_LEG if args.slope is None else args.slope
        table = symmetric_isotropy(range(lo, hi + 1, 2), args.directions)
        paths = figures.isotropy_vs_legs(args.output, table, n_directions=args.directions, slope_per_leg=slope)
        onset = plateau_onset(table["n_legs"], table["eta"], slope)
        print(f"plateau onset: {onset if onset is not None else 'none'} legs (gain < {slope:g} eta per added leg)")
    for p in paths:
        print(f"wrote {p}")
    return 0
