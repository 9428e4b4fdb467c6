"""The design configuration a calibration writes: the base's, with the calibrated geometry and V's widening.

The file is an overlay on ``fmus/design/default_design.toml`` like any design configuration:
the base configuration file's own tables and keys (the real robot's and the inertial
overrides among them), ``[robot.identified]``'s eight geometric parameters set to the
calibrated values, and ``[sets] V_widening``. A comment header says how it was made. It is
checked by loading it (:func:`fmus.design.config.load_design_config`) before it is written,
and written atomically (:func:`orchestrator.files.write_atomic`).
"""

from __future__ import annotations

import copy
import tempfile
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from orchestrator.files import write_atomic

from ..design.config import DesignConfig, load_design_config
from ..runtime.robot import GEOMETRY_NAMES
from .identification import Calibration
from .measurement import CalibrationError, Measurements

__all__ = ["calibrated_config_data", "check_target", "config_header", "config_text", "write_config"]


def _base_data(base: str | Path | None) -> dict[str, Any]:
    """The base configuration file's tables as they are written (empty for the default design)."""
    if base is None:
        return {}
    with open(base, "rb") as stream:  # load_design_config has read it: it is readable TOML
        return tomllib.load(stream)


def calibrated_config_data(base: str | Path | None, calibration: Calibration,
                           widening: np.ndarray) -> dict[str, Any]:
    """The overlay's data: the base file's, with the calibrated geometry and ``[sets] V_widening``.

    Parameters
    ----------
    base : str, Path or None
        The base design configuration file (None: the default design).
    calibration : Calibration
        Its ``geometry`` gives the eight ``[robot.identified]`` values.
    widening : np.ndarray
        Shape (4,): ``[sets] V_widening``.

    Returns
    -------
    dict
        TOML-ready nested data.
    """
    data = copy.deepcopy(_base_data(base))
    robot = data.setdefault("robot", {})
    identified = robot.setdefault("identified", {})
    identified.update({name: float(getattr(calibration.geometry, name)) for name in GEOMETRY_NAMES})
    data.setdefault("sets", {})["V_widening"] = [float(v) for v in widening]
    return data


def config_header(measurements: Measurements, calibration: Calibration, widening: np.ndarray, k_sigma: float,
                  base: str | Path | None) -> str:
    """The comment header of the written file: how it was made and what the calibration found.

    Parameters
    ----------
    measurements, calibration, widening, k_sigma, base
        The campaign, its result, V's widening and its k, the base configuration file.

    Returns
    -------
    str
        Comment lines, each starting with ``#``, ending with a blank line.
    """
    m, c = measurements, calibration
    encoders = "ideal encoders" if m.counts_per_revolution == 0 else \
        f"encoders of {m.counts_per_revolution} counts per revolution"
    source = f"the design configuration {Path(base).name}" if base is not None else "the default design"
    errors = [f"{name} {se:.3g}" for name, se in zip(GEOMETRY_NAMES, c.standard_errors)]
    lines = [
        "Design configuration of a kinematically calibrated robot (python -m orchestrator calibrate;",
        f"docs/calibration.md): {source} with the calibrated [robot.identified] geometry",
        "and V widened by the calibration's uncertainty.",
        "",
        f"Campaign: {m.n_poses} poses in the workspace polygon, tracker noise sigma = {m.sigma:g} m per axis,",
        f"{encoders}, seed {m.seed}.",
        f"Residual RMS {c.residual_rms:.3g} m (start {c.start_residual_rms:.3g} m), chi2/dof {c.chi2_per_dof:.3g}, "
        f"Jacobian rank {c.rank} of {len(GEOMETRY_NAMES)}",
        f"(condition {c.condition:.3g}{'' if c.rank == len(GEOMETRY_NAMES) else ', rank-deficient'}).",
        f"Standard errors [m]: {', '.join(errors[:4])},",
        f"{', '.join(errors[4:])}.",
        f"V_widening = {k_sigma:g} standard deviations of the estimate over X [m, m, m/s, m/s]:",
        ", ".join(f"{v:.3g}" for v in widening) + ".",
    ]
    return "".join(f"# {line}".rstrip() + "\n" for line in lines) + "\n"


def config_text(header: str, data: Mapping[str, Any]) -> tuple[str, DesignConfig]:
    """The file's text, ``header`` + the TOML of ``data``, and the configuration it loads as.

    Parameters
    ----------
    header : str
        Comment lines (:func:`config_header`).
    data : mapping
        The overlay (:func:`calibrated_config_data`).

    Returns
    -------
    (str, DesignConfig)

    Raises
    ------
    DesignError
        If the text does not load as a design configuration.
    """
    text = header + tomli_w.dumps(dict(data))
    return text, load_design_config(overrides=tomllib.loads(text))


def check_target(path: str | Path, what: str = "the file") -> Path:
    """Check that ``path`` can be written as a file: not a folder, in a folder that exists and takes files.

    Parameters
    ----------
    path : str or Path
        The file to write.
    what : str
        Its name in the messages (a command line's option).

    Returns
    -------
    Path
        ``path``; the check (a temporary file in its folder) leaves nothing behind.

    Raises
    ------
    CalibrationError
        Saying what is wrong with it.
    """
    path = Path(path)
    if path.is_dir():
        raise CalibrationError(f"{what} {path} is a folder; give the design configuration file to write")
    if not path.parent.is_dir():
        raise CalibrationError(f"{what} {path}: the folder {path.parent} does not exist")
    try:
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as exc:
        raise CalibrationError(f"{what} {path}: the folder {path.parent} cannot be written "
                               f"({exc.strerror or exc})") from None
    return path


def write_config(path: str | Path, text: str) -> Path:
    """Write ``text`` atomically to ``path`` (:func:`orchestrator.files.write_atomic`).

    Parameters
    ----------
    path : str or Path
        The file; its folder must exist.
    text : str
        The configuration (:func:`config_text`).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    CalibrationError
        If the file cannot be written (nothing is left behind).
    """
    path = Path(path)
    try:
        return write_atomic(path, text)
    except OSError as exc:
        raise CalibrationError(f"cannot write {path}: {exc.strerror or exc}") from None
