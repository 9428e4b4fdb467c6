"""Command line: ``python -m analysis report DIR`` and ``python -m analysis animate DIR``.

``report`` regenerates the figures and ``report.md`` of a run directory from its files
alone, then prints the path of the report and the comparison table. ``animate`` draws the
arm in motion of one or more variants side by side (:mod:`analysis.figures.animation`; a GIF, or an
MP4 when the file name ends in ``.mp4`` and ``ffmpeg`` is on ``PATH``) and prints its path,
frames, size and playing time. Any error is one line ``error: ...`` on stderr with exit
status 1 (no traceback; nothing half-written).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def _one_line(text: str) -> str:
    return " ".join(text.split()) or "unknown error"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m analysis",
                                     description="Figures and reports of RMPC-T / RMPC / CTC runs.")
    sub = parser.add_subparsers(dest="command", required=True)
    report = sub.add_parser("report", help="regenerate the figures and report.md of a run directory")
    report.add_argument("run_dir", type=Path, metavar="DIR",
                        help="run directory: design.json and <controller>/{signals.csv,summary.json}")
    animate = sub.add_parser("animate", help="the arm in motion: a GIF (or MP4) of one or more variants of a run")
    animate.add_argument("run_dir", type=Path, metavar="DIR", help="run directory (as for report)")
    animate.add_argument("--variant", "-v", action="append", metavar="V", dest="variants",
                         help="a variant to draw (repeat for side by side; default: the headline, rmpct)")
    animate.add_argument("--out", "-o", type=Path, metavar="FILE",
                         help="the file (.gif, or .mp4 with ffmpeg; default: DIR/arm.gif, with --variant "
                              "DIR/arm-<variants>.gif)")
    return parser


def _animate(args: argparse.Namespace) -> str:
    """``animate``: write the animation; the line printed."""
    from .figures.animation import ANIMATION_FILE, animate_arm
    from .report import load_run

    design, results, summaries = load_run(args.run_dir)
    out = args.out or (args.run_dir / (ANIMATION_FILE if not args.variants
                                       else f"arm-{'-'.join(args.variants)}.gif"))
    made = animate_arm(out, design, results, args.variants, summaries)
    return (f"{made.path}\n{made.frames} frames, {made.size[0]}x{made.size[1]} px, plays {made.duration_s:.2f} s "
            f"({', '.join(made.variants)})")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 on success, 1 on error (2 for a usage error, from argparse).
    """
    args = _parser().parse_args(argv)
    from .errors import AnalysisError
    from .report import format_comparison_table, load_run, render_report

    try:
        if args.command == "animate":
            print(_animate(args))
            return 0
        design, results, summaries = load_run(args.run_dir)
        path = render_report(args.run_dir, design, results, summaries)
    except AnalysisError as exc:
        print(f"error: {_one_line(str(exc))}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - one line, no traceback, by contract
        print(f"error: {type(exc).__name__}: {_one_line(str(exc))}", file=sys.stderr)
        return 1
    print(path)
    print(format_comparison_table(summaries))
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # Ctrl-C: one line and 130, as python -m orchestrator (each file is written whole)
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
