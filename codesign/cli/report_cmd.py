"""``codesign report RESULTS_DIR -o report.html``: the study in one self-contained HTML file."""

from __future__ import annotations

import argparse
import sys
from codesign.cli.render_cmd import _size
from codesign.errors import UserError
from codesign.fileio import check_output_file
from pathlib import Path


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="one self-contained HTML file: figures, tables, audit, videos, provenance",
                       description="Write one HTML file with everything inside (figures and videos embedded, no "
                                   "external references): provenance (versions, seeds, wall time, core-seconds), "
                                   "trial counts, the best and worst trials and their bodies moving (from the "
                                   "policies the study stored), task metrics, the analysis tables, the figures, the "
                                   "audit where there is one, and the spec.")
    p.add_argument("directory", metavar="RESULTS_DIR", help="results folder of a study")
    p.add_argument("--output", "-o", required=True, metavar="REPORT.html")
    p.add_argument("--no-videos", action="store_true", help="skip rendering the best and worst trials")
    p.add_argument("--fps", type=int, default=10, help="frames per second of the embedded GIFs (default 10)")
    p.add_argument("--size", default="320x240", metavar="WxH", help="GIF frame size (default 320x240)")
    p.add_argument("--n-directions", type=int, default=2048, help="directions for the acceleration clouds")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:

    from codesign.analysis.report import write_report

    if Path(args.output).suffix.lower() not in (".html", ".htm"):
        raise UserError(f"--output: expected an .html file, got {args.output}")

    check_output_file(args.output)
    if args.n_directions < 2:
        raise UserError(f"--n-directions: expected an integer >= 2, got {args.n_directions}")

    def progress(msg: str) -> None:
        if not args.quiet:
            print(f"codesign report: {msg}", file=sys.stderr, flush=True)

    path = write_report(args.directory, args.output, videos=not args.no_videos, video_fps=args.fps,
                        video_size=_size(args.size), n_directions=args.n_directions, progress=progress)
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0
