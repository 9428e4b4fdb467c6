"""Command line: ``python -m analysis report DIR``.

Regenerates the figures and ``report.md`` of a run directory from its files alone, then
prints the path of the report and the comparison table. Any error is one line
``error: ...`` on stderr with exit status 1 (no traceback; nothing half-written).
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
    return parser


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
    sys.exit(main())
