"""Command line of the FMU package: ``python -m fmus build``.

``build [--out DIR] [--force] [NAME ...]`` builds the FMUs (all by default) into DIR
(default ``build/fmus``), skipping those whose inputs have not changed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .build import DEFAULT_BUILD_DIR, FMU_SPECS, BuildError, build_fmus


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = argparse.ArgumentParser(prog="python -m fmus", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    build = sub.add_parser("build", help="build the FMUs into one folder")
    build.add_argument("names", nargs="*", metavar="NAME",
                       help=f"FMUs to build (default: all of {', '.join(s.model_name for s in FMU_SPECS)})")
    build.add_argument("--out", type=Path, default=DEFAULT_BUILD_DIR, help="build folder (default: %(default)s)")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    args = parser.parse_args(argv)
    try:
        if args.command == "build":
            print(f"Building FMUs into {args.out}")
            build_fmus(args.out, args.names or None, force=args.force)
    except (BuildError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
