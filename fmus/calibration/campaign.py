"""A whole kinematic calibration: measure, identify, widen V, write the design configuration.

:func:`calibrate` runs the campaign on the robot of a design configuration
(:mod:`.measurement`), identifies its geometry (:mod:`.identification`), takes V's widening
from the uncertainty (:mod:`.widening`) and builds the configuration of the calibrated robot
(:mod:`.config_file`), checked by loading it; :meth:`CalibrationRun.write` writes it and
:meth:`CalibrationRun.summary` tells what was found, with V before and after
(:func:`fmus.design.robot_sets.estimation_error_set`, the design's own sampling).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..design.config import DesignConfig, load_design_config
from ..design.robot_sets import estimation_error_set
from ..runtime.robot import GEOMETRY_NAMES
from .config_file import calibrated_config_data, config_header, config_text, write_config
from .identification import Calibration, identify
from .measurement import DEFAULT_POSES, CalibrationError, Measurements, check_options, simulate_measurements
from .poses_file import read_poses_file
from .widening import v_widening

__all__ = ["CalibrationRun", "calibrate"]


@dataclass(frozen=True, eq=False)
class CalibrationRun:
    """A calibration and the design configuration it makes.

    Attributes
    ----------
    base : DesignConfig
        The configuration calibrated (its REAL geometry is the simulation's truth).
    base_path : Path or None
        Its file (None: the default design).
    measurements : Measurements
        The campaign.
    calibration : Calibration
        The identified geometry and its uncertainty.
    k_sigma : float
        Standard deviations of V's widening.
    widening : np.ndarray
        Shape (4,): ``[sets] V_widening`` [m, m, m/s, m/s].
    text : str
        The file's text (a comment header, then the tables).
    config : DesignConfig
        The configuration the file loads as.
    """

    base: DesignConfig
    base_path: Path | None
    measurements: Measurements
    calibration: Calibration
    k_sigma: float
    widening: np.ndarray
    text: str
    config: DesignConfig

    def write(self, path: str | Path) -> Path:
        """Write the configuration atomically to ``path`` (its folder must exist); returns the path.

        Raises
        ------
        CalibrationError
            If it cannot be written (nothing is left behind).
        """
        return write_config(path, self.text)

    def summary(self) -> list[str]:
        """The printed summary: parameters identified / calibrated / real with standard errors, the fit, V.

        Returns
        -------
        list of str
            Lines; V before and after comes from the design's sampling of both configurations (< 1 s).
        """
        c, m = self.calibration, self.measurements
        encoders = "ideal encoders" if m.counts_per_revolution == 0 else f"{m.counts_per_revolution} counts/rev"
        lines = [f"Calibration of {self.base_path or 'the default design'}'s robot: {m.n_poses} poses, tracker "
                 f"sigma {m.sigma:g} m, {encoders}, seed {m.seed}",
                 f"{'':5}{'identified':>12}{'calibrated':>12}{'real':>12}{'std error':>11}"
                 f"{'error before':>14}{'error after':>13}"]
        for name in GEOMETRY_NAMES:
            i = GEOMETRY_NAMES.index(name)
            start, value, real = (getattr(p, name) for p in (c.start, c.geometry, self.base.real))
            lines.append(f"{name:<5}{start:12.6f}{value:12.6f}{real:12.6f}{c.standard_errors[i]:11.2e}"
                         f"{start - real:14.2e}{value - real:13.2e}")
        lines.append(f"residual RMS {c.residual_rms:.3g} m (start {c.start_residual_rms:.3g} m), chi2/dof "
                     f"{c.chi2_per_dof:.3g}, Jacobian rank {c.rank} of {len(GEOMETRY_NAMES)}, condition "
                     f"{c.condition:.3g}")
        if c.rank < len(GEOMETRY_NAMES):
            for direction in c.unobservable:
                lines.append("unobservable direction: " + _direction(direction))
        else:
            lines.append("every parameter identifiable (frame and encoder zeros fixed by convention); the weakest "
                         "direction: " + _direction(c.weakest))
        before = estimation_error_set(self.base).half_widths
        sampled = estimation_error_set(self.config).half_widths - np.array(self.config.V_widening)
        lines += ["V half-widths [x, y, vx, vy] ([m, m, m/s, m/s]):",
                  f"  base design            {_vector(before)}",
                  f"  calibrated, sampled    {_vector(sampled)}",
                  f"  + widening (k = {self.k_sigma:g})     {_vector(self.widening)}",
                  f"  = calibrated design    {_vector(sampled + self.widening)}"]
        return lines


def _vector(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


def _direction(vector: np.ndarray) -> str:
    """A unit direction of θ as its large components (sign fixed: the largest one positive)."""
    v = vector * np.sign(vector[np.argmax(np.abs(vector))])
    return " ".join(f"{x:+.2f} {n}" for n, x in zip(GEOMETRY_NAMES, v) if abs(x) >= 0.05)


def require_full_rank(calibration: Calibration) -> Calibration:
    """``calibration`` if it identifies every geometric parameter.

    Raises
    ------
    CalibrationError
        If the Jacobian's rank is below 8: the hidden directions have no variance, so V could
        not be widened for them, and no design file is made.
    """
    if calibration.rank < len(GEOMETRY_NAMES):
        raise CalibrationError(
            f"the measurements determine {calibration.rank} of the {len(GEOMETRY_NAMES)} geometric parameters "
            f"(unobservable: {'; '.join(_direction(d) for d in calibration.unobservable)}): measure poses spread "
            "over the workspace")
    return calibration


def calibrate(base: str | Path | None = None, n_poses: int | None = None, sigma: float = 2e-5,
              counts_per_revolution: int = 0, seed: int = 0, k_sigma: float = 3.0, poses=None,
              poses_file: str | Path | None = None) -> CalibrationRun:
    """Calibrate the robot of a design configuration and make the configuration of the calibrated robot.

    Parameters
    ----------
    base : str, Path or None
        A design configuration file (overlaid on the default; None: the default design).
        Its REAL geometry is the robot measured, its identified one the start.
    n_poses : int, optional
        Poses of the campaign, drawn over X (at least :data:`~fmus.calibration.measurement.MIN_POSES`;
        default :data:`~fmus.calibration.measurement.DEFAULT_POSES`).
    sigma : float
        Tracker noise per axis [m] (>= 0).
    counts_per_revolution : int
        Encoder resolution (0: ideal, the estimator FMU's default; else at least 2).
    seed : int
        Seed of the poses and the noise.
    k_sigma : float
        V is widened by this many standard deviations (finite, >= 0).
    poses : array_like, optional
        Shape (N, 2): the poses to measure instead of drawing them [m], N at least
        :data:`~fmus.calibration.measurement.MIN_POSES`, each in X (not with ``n_poses``).
    poses_file : str or Path, optional
        Or a CSV of them (:mod:`~fmus.calibration.poses_file`), checked against the base's X.

    Returns
    -------
    CalibrationRun
        Nothing is written yet (:meth:`CalibrationRun.write`).

    Raises
    ------
    CalibrationError
        For a bad option, bad poses or a failed identification.
    DesignError
        For a bad base configuration, or a calibrated one that does not load.
    """
    check_options(DEFAULT_POSES if n_poses is None else n_poses, sigma, counts_per_revolution, seed, k_sigma)
    base_path = Path(base) if base is not None else None
    config = load_design_config(base_path)
    if poses_file is not None:
        if poses is not None:
            raise CalibrationError("give either the poses or a poses file, not both")
        poses = read_poses_file(poses_file, config.polygon)
    measurements = simulate_measurements(config, n_poses, sigma, counts_per_revolution, seed, poses=poses)
    calibration = require_full_rank(identify(measurements, config.identified, config.assembly_mode_sign))
    calibrated = load_design_config(base_path, overrides={
        "robot": {"identified": {n: getattr(calibration.geometry, n) for n in GEOMETRY_NAMES}}})
    widening = v_widening(calibrated, calibration.covariance, k_sigma)
    text, loaded = config_text(config_header(measurements, calibration, widening, k_sigma, base_path),
                               calibrated_config_data(base_path, calibration, widening))
    return CalibrationRun(config, base_path, measurements, calibration, float(k_sigma), widening, text, loaded)
