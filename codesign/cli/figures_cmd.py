"""``codesign figures DIR``: the paper's figures from a results folder; ``codesign figures
isotropy-gallery MODEL... -o OUT``: the paper's Fig. 2 for any robots."""

from __future__ import annotations

import argparse
from codesign.errors import UserError
from codesign.fileio import check_output_file, check_output_folder, owned_folder
from pathlib import Path
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("figures", help="draw the figures a results folder supports, or an isotropy gallery",
                       description="Draw every figure the results folder's tables support (acceleration clouds, "
                                   "eta against leg count, task metrics, Pareto fronts, redundancy box plots, ranked "
                                   "configurations, learning curves) and list them; the others are skipped with "
                                   "the reason. `codesign figures isotropy-gallery MODEL... -o OUT.png` instead "
                                   "draws one acceleration cloud per robot with its eta (the paper's Fig. 2); MODEL "
                                   "is an .xml/.mjb file or shipped name, optionally MODEL@KEYFRAME, or a "
                                   "morphology spec.")
    p.add_argument("targets", nargs="+", metavar="DIR | isotropy-gallery MODEL...",
                   help="results folder with trials.parquet and evaluations.parquet, or isotropy-gallery and models")
    p.add_argument("--output", "-o", metavar="OUT", default=None,
                   help="output folder (default DIR/figures); for the gallery, the figure file (.png or .pdf)")
    p.add_argument("--columns", type=int, default=None, help="gallery panels per row (default up to 4)")
    p.add_argument("--format", dest="formats", action="append", choices=("png", "pdf"), default=None,
                   help="file format (repeatable; default png and pdf)")
    p.add_argument("--directions", type=int, default=2048, metavar="K",
                   help="directions of the acceleration clouds and eta (default 2048)")
    p.add_argument("--controller", default="all", metavar="NAME",
                   help="whose scores: a controller of the study, or all (default): the study's first controller's "
                        "figures in OUT, each other controller's in OUT/NAME/")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from codesign.analysis.figures import FIGURES, write_all
    from codesign.results.reader import fake_notice
    from codesign.analysis.style import FORMATS

    if args.directions < 2:
        raise UserError(f"--directions must be >= 2, got {args.directions}")
    if args.targets[0] == GALLERY:
        return _gallery(args)
    if len(args.targets) != 1:
        raise UserError(f"expected one results folder, got {len(args.targets)} arguments (or start with {GALLERY})")
    if args.columns is not None:
        raise UserError(f"--columns applies to {GALLERY}")
    args.results_dir = args.targets[0]
    if args.output:  # before any work: a folder may be made only inside an existing one
        check_output_folder(args.output, "-o")
    fake = fake_notice(args.results_dir)
    if fake:
        print(f"codesign figures: warning: {fake}", file=sys.stderr)

    from codesign.results.reader import ALL, controllers, default_controller, load

    first = default_controller(args.results_dir)
    names = controllers(load(args.results_dir, ALL)[1]) if args.controller == ALL else [args.controller]
    out = Path(args.output) if args.output else Path(args.results_dir) / "figures"
    # Made here, so that each further controller's figures go in a folder of their own inside it.
    if args.output:
        out.mkdir(exist_ok=True)
    else:
        owned_folder(out)
    for name in names:
        report = write_all(args.results_dir, out if name == first else out / name, formats=tuple(args.formats or FORMATS),
                           n_directions=args.directions, controller=name,
                           independent=name == first or args.controller != ALL)
        for path in report.written:
            print(f"wrote {path}  ({FIGURES.get(path.stem, path.stem)}; controller {name})")
        for fig, reason in report.skipped:
            print(f"skipped {fig} ({name}): {reason}")
    return 0


GALLERY = "isotropy-gallery"


def _gallery(args: argparse.Namespace) -> int:
    from codesign.analysis.figures import GalleryEntry, isotropy_gallery
    from codesign.sim.model_isotropy import is_model_source

    models = args.targets[1:]
    if not models:
        raise UserError(f"{GALLERY}: give at least one MODEL")
    if args.output is None:
        raise UserError(f"{GALLERY}: -o OUT.png (or .pdf, or a stem for both) is required")
    if args.columns is not None and args.columns < 1:
        raise UserError(f"--columns must be >= 1, got {args.columns}")
    check_output_file(args.output, "-o")
    entries = []
    for text in models:
        source, sep, key = text.rpartition("@")
        if sep and is_model_source(source):
            if not key:
                raise UserError(f"{text}: empty keyframe after '@'")
            entries.append(GalleryEntry(source, key))
        else:
            entries.append(GalleryEntry(text))
    paths = isotropy_gallery(entries, args.output, n_directions=args.directions, columns=args.columns,
                             formats=args.formats)
    for p in paths:
        print(f"wrote {p}")
    return 0
