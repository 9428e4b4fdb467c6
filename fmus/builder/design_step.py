"""The design as a build step: ``design.json`` made when its inputs change.

:func:`ensure_design` runs the offline design (:mod:`fmus.design`) in a fresh interpreter
through ``python -m fmus design`` (:func:`main_design`) when the hash of its inputs (the
design code, the robot model it samples, its configuration) differs from the stamp, and
:func:`write_design_json` writes the file atomically.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from orchestrator.files import write_atomic

from .pythonfmu_fmu import hash_files, python_files, run_python_module
from .specs import RUNTIME_DIR, BuildError

if TYPE_CHECKING:  # the design code is imported only where it runs (it pulls in python-control)
    from ..design.pipeline import Design

FMUS_DIR = RUNTIME_DIR.parent
#: Everything the offline design depends on (besides a user configuration file).
DESIGN_INPUTS: tuple[Path, ...] = (
    FMUS_DIR / "design", RUNTIME_DIR / "robot", RUNTIME_DIR / "plant.py", RUNTIME_DIR / "estimator.py",
    RUNTIME_DIR / "errors.py", RUNTIME_DIR / "control" / "design_data.py", RUNTIME_DIR / "control" / "delay.py",
    Path(__file__),
)
DEFAULT_DESIGN_FILE = Path("build") / "design.json"


def design_inputs_hash(config: Path | None = None) -> str:
    """SHA-256 over the design code, its default configuration and ``config``."""
    digest = hashlib.sha256()
    for base in DESIGN_INPUTS:
        files = list(python_files(base)) + (sorted(base.glob("*.toml")) if base.is_dir() else [])
        hash_files(digest, files, FMUS_DIR)
    if config is not None:
        digest.update(Path(config).read_bytes())
    return digest.hexdigest()


def write_design_json(design: Design, path: str | Path) -> Path:
    """Write ``design.json`` (schema of :func:`fmus.design.pipeline.design_document`) atomically.

    Parameters
    ----------
    design : Design
        The result of :func:`fmus.design.pipeline.run_design`.
    path : str or Path
        The file; its folder is created if missing.

    Returns
    -------
    Path
        The written file.
    """
    from ..design.pipeline import design_document

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, json.dumps(design_document(design), indent=1, allow_nan=False) + "\n")


def ensure_design(out_dir: Path, config: Path | None = None, force: bool = False,
                  log: Callable[[str], object] = print) -> Path:
    """Run the offline design into ``out_dir/design.json`` unless it is up to date.

    Parameters
    ----------
    out_dir : Path
        The build folder (created if missing).
    config : Path, optional
        A design configuration TOML overlaid on the defaults.
    force : bool
        Run the design even if it is up to date.
    log : callable
        Receives one progress line.

    Returns
    -------
    Path
        The design file.

    Raises
    ------
    BuildError
        If ``config`` does not exist or the design fails (with the design's message).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / "design.json"
    stamp = out_dir / ".stamps" / "design.sha256"
    if config is not None and not Path(config).is_file():
        raise BuildError(f"design configuration {config} does not exist")
    digest = design_inputs_hash(config)
    if not force and target.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        log(f"  {'design':<13} up to date   {target}")
        return target
    log(f"  {'design':<13} running the offline design (about 45 s) ...")
    run_python_module("fmus", ["design", "--out", str(target), *(["--config", str(config)] if config else [])],
                      "the offline design")
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n")
    log(f"  {'design':<13} written      {target}")
    return target


def main_design(argv: list[str] | None = None) -> int:
    """``python -m fmus design [--config FILE] [--out PATH]``; returns the exit code.

    Runs the design (progress on stderr), prints the summary, writes the design file
    atomically. On a bad configuration or an infeasible design: one ``error: ...`` line on
    stderr, exit code 1, and no output file written.
    """
    from ..design.config import DesignError, load_design_config
    from ..design.pipeline import format_summary, run_design

    parser = argparse.ArgumentParser(prog="python -m fmus design",
                                     description="run the offline robust design and write design.json")
    parser.add_argument("--config", type=Path, default=None, help="TOML file overlaid on the defaults")
    parser.add_argument("--out", type=Path, default=DEFAULT_DESIGN_FILE, help="design file (default: %(default)s)")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        config = load_design_config(args.config)
        design = run_design(config, progress=lambda m: print(f"design: {m} ...", file=sys.stderr, flush=True))
        print(format_summary(design))
        write_design_json(design, args.out)
    except (DesignError, OSError) as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 1
    print(f"wrote {args.out} ({time.perf_counter() - start:.1f} s)")
    return 0
