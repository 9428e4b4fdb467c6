"""The design as a build step: ``design.json`` made when its inputs change.

:func:`ensure_design` runs the offline design (:mod:`fmus.design`) in a fresh interpreter
through ``python -m fmus design`` (:func:`main_design`) when the hash of its inputs (the
design code, the robot model it samples, its configuration) differs from the stamp, and
:func:`write_design_json` writes the file atomically. A build folder holds one design: its
``design.json`` records the design's identity (``config_sha256``,
:func:`fmus.design.config.design_config_sha256`), and :func:`ensure_design` refuses to make
another design there (:func:`check_folder_design`). :func:`adopt_design` places a design
computed in the caller's process into a folder the same way (design.json and its stamp).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from orchestrator.files import write_atomic

from .pythonfmu_fmu import hash_files, python_files, run_python_module
from .specs import RUNTIME_DIR, BuildError

if TYPE_CHECKING:  # the design code is imported only where it runs (it pulls in python-control)
    from ..design.pipeline.run import Design

FMUS_DIR = RUNTIME_DIR.parent
#: Everything the offline design depends on (besides a user configuration file).
DESIGN_INPUTS: tuple[Path, ...] = (
    FMUS_DIR / "design", RUNTIME_DIR / "robot", RUNTIME_DIR / "plant.py", RUNTIME_DIR / "estimator.py",
    RUNTIME_DIR / "errors.py", RUNTIME_DIR / "design_data.py", RUNTIME_DIR / "control" / "delay.py",
    Path(__file__),
    # the plant step the design's samples run in C (fmus.design.compiled_plant) and the header it is built with
    *(FMUS_DIR / "native" / name for name in ("robot5r.c", "robot5r.h", "robot_plant.c", "robot_plant.h")),
    Path(__file__).with_name("native_data.py"),
)
DEFAULT_DESIGN_FILE = Path("build") / "design.json"


def design_inputs_hash(config_sha256: str) -> str:
    """SHA-256 over the design code, its default configuration and the resolved configuration's hash."""
    digest = hashlib.sha256()
    for base in DESIGN_INPUTS:
        files = list(python_files(base)) + (sorted(base.glob("*.toml")) if base.is_dir() else [])
        hash_files(digest, files, FMUS_DIR)
    digest.update(config_sha256.encode())
    return digest.hexdigest()


def config_identity(config: Path | None) -> tuple[str, str]:
    """The identity of the design ``config`` asks for, without running the design.

    Parameters
    ----------
    config : Path, optional
        A design configuration TOML overlaid on the defaults (``None``: the defaults).

    Returns
    -------
    (str, str)
        Its ``config_sha256`` (:func:`fmus.design.config.design_config_sha256`) and its
        source (the file's name, or ``"default"``).

    Raises
    ------
    BuildError
        If the file does not exist or the configuration is invalid (the key named).
    """
    from ..design.config import DesignError, design_config_sha256, load_design_config

    if config is not None and not Path(config).is_file():
        raise BuildError(f"design configuration {config} does not exist")
    try:
        loaded = load_design_config(config)
    except DesignError as exc:
        raise BuildError(f"design configuration {config}: {exc}") from None
    return design_config_sha256(loaded), Path(config).name if config is not None else "default"


def folder_design(out_dir: Path) -> tuple[str, str] | None:
    """The identity of the design a build folder holds: ``(config_sha256, config_source)``.

    A ``design.json`` of schema 4 records it; an older one (schema 3) is identified by the
    configuration it echoes (``info.config``, the same resolved data the hash is made of).

    Parameters
    ----------
    out_dir : Path
        The build folder.

    Returns
    -------
    (str, str) or None
        ``None`` when the folder has no ``design.json``.

    Raises
    ------
    BuildError
        If ``design.json`` exists but cannot be identified (not JSON, no identity, no
        configuration): it is not overwritten.
    """
    from ..design.config import config_dict_sha256

    target = Path(out_dir) / "design.json"
    if not target.exists():
        return None
    try:
        data = json.loads(target.read_bytes())
        if "config_sha256" in data:
            return str(data["config_sha256"]), str(data.get("config_source", "unknown"))
        return config_dict_sha256(data["info"]["config"]), "unknown source (an older design.json)"
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise BuildError(f"{target} holds no design this build can identify ({type(exc).__name__}: {exc}); "
                         f"remove it or use another --fmu-dir") from None


def check_folder_design(out_dir: Path, config_sha256: str, source: str) -> None:
    """Refuse a build folder that holds another design than the one asked for.

    The one exception is the project's default design changed by an update of the project
    (both sources ``"default"``): the folder is remade for it, as for a change of the design code.

    Parameters
    ----------
    out_dir : Path
        The build folder.
    config_sha256, source : str
        The design asked for (:func:`config_identity`).

    Raises
    ------
    BuildError
        In one line: the folder, both designs (12 hex digits and source) and what to do.
    """
    held = folder_design(out_dir)
    if held is None or held[0] == config_sha256:
        return
    sha, held_source = held
    if held_source == source == "default":
        return   # the project's default design changed with the project: remade, as for a change of the design code
    if held_source == source:
        hint = f"remove {out_dir} to rebuild it: {source} changed since the folder was built"
    elif held_source == "default":
        hint = "leave out --design-config"
    elif held_source.startswith("unknown"):
        hint = "pass --design-config with the configuration it was built for"
    else:
        hint = f"pass --design-config {held_source}"
    raise BuildError(f"{out_dir} holds the design {sha[:12]} ({held_source}), not the requested "
                     f"{config_sha256[:12]} ({source}): a folder is never rebuilt with another design; "
                     f"use another --fmu-dir (python -m fmus build: --out), or {hint}")


def write_design_json(design: Design, path: str | Path, source: str = "default") -> Path:
    """Write ``design.json`` (schema of :func:`fmus.design.pipeline.run.design_document`) atomically.

    Parameters
    ----------
    design : Design
        The result of :func:`fmus.design.pipeline.run.run_design`.
    path : str or Path
        The file; its folder is created if missing.
    source : str
        Where the configuration came from (``config_source``): the file's name, or ``"default"``.

    Returns
    -------
    Path
        The written file.
    """
    from ..design.pipeline.run import design_document

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, json.dumps(design_document(design, source), indent=1, allow_nan=False) + "\n")


def ensure_design(out_dir: Path, config: Path | None = None, force: bool = False,
                  log: Callable[[str], object] = print) -> Path:
    """Run the offline design into ``out_dir/design.json`` unless it is up to date.

    The folder keeps its design: if it holds a ``design.json`` of another configuration
    (another ``config_sha256``), nothing is run or written and a :class:`BuildError` says
    so (but for the default design changed by an update of the project,
    :func:`check_folder_design`). For the same configuration, changed design code runs the
    design again.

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
        If ``config`` does not exist or is invalid, ``out_dir`` holds another design
        (:func:`check_folder_design`), or the design fails (with the design's message).
    """
    out_dir = Path(out_dir)
    requested, source = config_identity(config)  # cheap: the configuration is loaded, not designed
    check_folder_design(out_dir, requested, source)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / "design.json"
    stamp = out_dir / ".stamps" / "design.sha256"
    digest = design_inputs_hash(requested)
    if not force and target.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        log(f"  {'design':<13} up to date   {target}")
        return target
    log(f"  {'design':<13} running the offline design (its progress: python -m fmus design) ...")
    fresh = out_dir / ".design.json.new"  # checked before it replaces design.json
    run_python_module("fmus", ["design", "--out", str(fresh), *(["--config", str(config)] if config else [])],
                      "the offline design")
    made = json.loads(fresh.read_bytes()).get("config_sha256", "")
    if made != requested:  # the configuration file changed while the design ran
        fresh.unlink()
        raise BuildError(f"the offline design made the design {made[:12]}, not the requested {requested[:12]} "
                         f"({source}): did {config} change meanwhile? run the build again")
    os.replace(fresh, target)
    stamp.parent.mkdir(exist_ok=True)
    stamp.write_text(digest + "\n")
    log(f"  {'design':<13} written      {target}")
    return target


def adopt_design(out_dir: Path, design: Design, source: str = "default") -> Path:
    """Place a design computed in this process into a build folder, as :func:`ensure_design` would.

    Writes ``out_dir/design.json`` and the stamp that makes the next build take it as up to
    date for the current design code, so a design run once (in a notebook, a test session)
    serves a build without a second run; a folder whose design is up to date is left as it
    is. The folder keeps its design: one of another configuration is refused.

    Parameters
    ----------
    out_dir : Path
        The build folder (created if missing).
    design : Design
        A result of :func:`fmus.design.pipeline.run.run_design` made by the current design code.
    source : str
        Where the configuration came from (``config_source``): the file's name, or ``"default"``.

    Returns
    -------
    Path
        The design file.

    Raises
    ------
    BuildError
        If ``out_dir`` holds a design of another configuration (:func:`check_folder_design`).
    """
    from ..design.config import design_config_sha256

    out_dir = Path(out_dir)
    identity = design_config_sha256(design.config)
    check_folder_design(out_dir, identity, source)
    target, stamp = out_dir / "design.json", out_dir / ".stamps" / "design.sha256"
    digest = design_inputs_hash(identity)
    if target.exists() and stamp.exists() and stamp.read_text().strip() == digest:
        return target  # up to date: rewriting it (other timings) would rebuild every FMU
    write_design_json(design, target, source)
    stamp.parent.mkdir(exist_ok=True)
    write_atomic(stamp, digest + "\n")
    return target


def main_design(argv: list[str] | None = None) -> int:
    """``python -m fmus design [--config FILE] [--out PATH]``; returns the exit code.

    Runs the design (progress on stderr), prints the summary, writes the design file
    atomically. On a bad configuration or an infeasible design: one ``error: ...`` line on
    stderr, exit code 1, and no output file written.
    """
    from ..design.config import DesignError, load_design_config
    from ..design.pipeline.run import format_summary, run_design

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
        write_design_json(design, args.out, args.config.name if args.config is not None else "default")
    except (DesignError, OSError) as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 1
    print(f"wrote {args.out} ({time.perf_counter() - start:.1f} s)")
    return 0
