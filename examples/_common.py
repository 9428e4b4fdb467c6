"""What the examples share: their command line (``--out``, ``--fmu-dir``, ``--fmu-kind``)."""

from __future__ import annotations

import argparse
from pathlib import Path

HERE = Path(__file__).resolve().parent


def arguments(description: str, out: str, kind: str = "native") -> argparse.Namespace:
    """The examples' arguments: where results go, which FMUs they use."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", type=Path, default=Path("examples_out") / out,
                        help="results folder (default: %(default)s)")
    parser.add_argument("--fmu-dir", default=None, help="build folder of the FMUs (default: the project's)")
    parser.add_argument("--fmu-kind", choices=("python", "native"), default=kind,
                        help="native (C) FMUs, or the pythonfmu ones (default: %(default)s)")
    return parser.parse_args()
