"""Command line of the FMU package.

``python -m fmus build [--out DIR] [--kind python|native|all] [--force] [--design-config FILE]
[NAME ...]`` builds the FMUs (all by default) into DIR (default ``build/fmus``, or
``build/fmus-<12 hex of the configuration's hash>`` with ``--design-config``: a folder holds
one design; the native ones into DIR/native), running the offline design first when its inputs changed, and
skipping every FMU whose inputs have not changed. ``--kind all`` (the default) builds both
kinds; the native build needs a C compiler (``gcc``, or ``$CC``): without one ``--kind all``
builds the pythonfmu FMUs and says so in one line, ``--kind native`` fails with that line.

``python -m fmus design [--config FILE] [--out PATH]`` runs the offline design alone, prints
its summary and writes ``design.json`` (:func:`fmus.builder.design_step.main_design`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .builder import DEFAULT_BUILD_DIR, FMU_SPECS, KINDS, build_fmus, design_build_dir
from .runtime.errors import FmusError


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["design"]:
        from .builder.design_step import main_design

        return main_design(argv[1:])
    parser = argparse.ArgumentParser(prog="python -m fmus", description="Build the FMUs or run the design.")
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser("design", help="run the offline design and write design.json (see --help there)")
    build = sub.add_parser("build", help="build the FMUs into one folder")
    build.add_argument("names", nargs="*", metavar="NAME",
                       help=f"FMUs to build (default: all of {', '.join(s.model_name for s in FMU_SPECS)})")
    build.add_argument("--out", type=Path, default=None,
                       help=f"build folder (default: {DEFAULT_BUILD_DIR}, or {DEFAULT_BUILD_DIR}-<hash> with "
                            "--design-config)")
    build.add_argument("--kind", choices=KINDS, default="all",
                       help="pythonfmu FMUs, native (C) FMUs into OUT/native, or both (default: %(default)s)")
    build.add_argument("--force", action="store_true", help="rebuild even if up to date")
    build.add_argument("--design-config", type=Path, default=None,
                       help="design configuration TOML overlaid on the defaults")
    args = parser.parse_args(argv)
    try:
        if args.out is None:
            args.out = design_build_dir(args.design_config)
        print(f"Building FMUs into {args.out}")
        build_fmus(args.out, args.names or None, force=args.force, design_config=args.design_config,
                   kind=args.kind)
    except FmusError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except KeyboardInterrupt:  # Ctrl-C: one line and 130, as python -m orchestrator (each file is written whole)
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
