"""The simulated measurement campaign of a kinematic calibration (a laser tracker on the real robot).

The real robot (the REAL geometry of a design configuration) is driven to ``N`` poses spread
over the workspace polygon X: a scrambled Halton sequence (seeded) over the polygon's bounding
box, the points inside kept in order, so any prefix is spread evenly too; or to the poses
given (:func:`check_poses`: at least :data:`MIN_POSES`, each in X). At each pose the
tracker measures the TCP with Gaussian noise σ per axis (in the robot's base frame) and the
encoders read the joint angles quantised at their resolution
(:meth:`fmus.runtime.estimator.TcpStateEstimator.quantise`; 0 counts: ideal encoders, the
estimator FMU's default). One seeded generator draws the poses and the noise.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..design.config import DesignConfig
from ..design.planar import polygon_polytope
from ..runtime.errors import FmusError
from ..runtime.estimator import TcpStateEstimator
from ..runtime.robot import GEOMETRY_NAMES, RobotParameters, inverse_kinematics

__all__ = ["DEFAULT_POSES", "MIN_POSES", "OPTION_NAMES", "CalibrationError", "Measurements", "check_options",
           "check_poses", "measure_robot", "measurement_poses", "simulate_measurements"]

#: Fewest poses: one per geometric parameter (2 N residuals, N left to check the fit).
MIN_POSES = len(GEOMETRY_NAMES)
#: Poses of a campaign when neither their number nor the poses are given.
DEFAULT_POSES = 50


class CalibrationError(FmusError, ValueError):
    """A calibration that cannot be made as asked (bad option, unreachable pose, no convergence)."""


@dataclass(frozen=True, eq=False)
class Measurements:
    """What the calibration campaign recorded.

    Attributes
    ----------
    poses : np.ndarray
        Shape (N, 2): the commanded (true) TCP positions [m].
    tcp : np.ndarray
        Shape (N, 2): the tracker's readings of the TCP [m].
    joints : np.ndarray
        Shape (N, 2): the encoders' readings of (q1, q2) [rad].
    sigma : float
        Standard deviation of the tracker's noise per axis [m].
    counts_per_revolution : int
        Encoder resolution (0: ideal).
    seed : int
        Seed of the generator.
    """

    poses: np.ndarray
    tcp: np.ndarray
    joints: np.ndarray
    sigma: float
    counts_per_revolution: int
    seed: int

    @property
    def n_poses(self) -> int:
        """Number of poses N."""
        return len(self.poses)

    @property
    def joint_noise_std(self) -> float:
        """Standard deviation of the encoders' rounding error, δ/√12 with δ = 2π/counts [rad] (0 if ideal)."""
        return 0.0 if self.counts_per_revolution == 0 else 2.0 * math.pi / self.counts_per_revolution / math.sqrt(12)


#: The options' names in :func:`check_options`' messages (a command line passes its own).
OPTION_NAMES = {"n_poses": "n_poses", "sigma": "sigma", "counts_per_revolution": "counts_per_revolution",
                "seed": "seed", "k_sigma": "k_sigma"}


def _is_integer(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def _is_real(value) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))


def check_options(n_poses: int, sigma: float, counts_per_revolution: int, seed: int = 0, k_sigma: float = 3.0,
                  names: dict[str, str] | None = None) -> None:
    """Check the calibration's options.

    Parameters
    ----------
    n_poses : int
        Number of poses, at least :data:`MIN_POSES`.
    sigma : float
        Tracker noise [m], finite and >= 0 (0: an exact tracker).
    counts_per_revolution : int
        Encoder resolution: 0 (ideal) or at least 2.
    seed : int
        Seed, >= 0.
    k_sigma : float
        Standard deviations of V's widening, finite and >= 0.
    names : dict of str to str, optional
        The names the messages give the options (default :data:`OPTION_NAMES`).

    Raises
    ------
    CalibrationError
        Naming the first bad option and what it must be.
    """
    name = {**OPTION_NAMES, **(names or {})}
    if not _is_integer(n_poses) or n_poses < MIN_POSES:
        raise CalibrationError(f"{name['n_poses']} must be an integer of at least {MIN_POSES} (a pose per "
                               f"identifiable geometric parameter), got {n_poses!r}")
    if not _is_real(sigma) or not 0.0 <= sigma < math.inf:
        raise CalibrationError(f"{name['sigma']} (the tracker noise) must be a finite number >= 0 [m], got {sigma!r}")
    if not _is_integer(counts_per_revolution) or counts_per_revolution == 1 or counts_per_revolution < 0:
        raise CalibrationError(f"{name['counts_per_revolution']} (the encoder resolution) must be 0 (ideal) or at "
                               f"least 2 counts per revolution, got {counts_per_revolution!r}")
    if not _is_integer(seed) or seed < 0:
        raise CalibrationError(f"{name['seed']} must be a non-negative integer, got {seed!r}")
    if not _is_real(k_sigma) or not 0.0 <= k_sigma < math.inf:
        raise CalibrationError(f"{name['k_sigma']} (V's widening in standard deviations) must be a finite number "
                               f">= 0, got {k_sigma!r}")


def measurement_poses(polygon, n_poses: int, rng: np.random.Generator) -> np.ndarray:
    """``n_poses`` points spread over a convex polygon (scrambled Halton, the points inside in order).

    Parameters
    ----------
    polygon : sequence of (x, y)
        The workspace polygon's vertices, counter-clockwise.
    n_poses : int
        Number of points.
    rng : np.random.Generator
        The generator that scrambles the sequence.

    Returns
    -------
    np.ndarray
        Shape (n_poses, 2) [m].
    """
    P = np.asarray(polygon, dtype=float)
    low, high = P.min(axis=0), P.max(axis=0)
    inside = polygon_polytope(P)
    from scipy.stats import qmc  # here, not at the top: scipy.stats costs every sweep 0.2 s to import

    sequence = qmc.Halton(d=2, scramble=True, seed=rng)
    points = np.empty((0, 2))
    while len(points) < n_poses:  # the polygon fills a fraction of its box: draw until enough fall inside
        candidates = low + (high - low) * sequence.random(max(2 * (n_poses - len(points)), 16))
        points = np.vstack([points, candidates[inside.contains_each(candidates, tol=0.0)]])
    return points[:n_poses]


def check_poses(poses, polygon, rows: Sequence[str] | None = None, source: str = "the poses") -> np.ndarray:
    """Check poses given to be measured: an (N, 2) array of finite numbers, N >= :data:`MIN_POSES`, each in X.

    Parameters
    ----------
    poses : array_like
        Shape (N, 2): TCP positions (x, y) [m].
    polygon : sequence of (x, y)
        The workspace polygon X's vertices, counter-clockwise [m].
    rows : sequence of str, optional
        What the messages call each pose (default ``"pose i"``, 1-based; a file: ``"row n"``).
    source : str
        What the messages call the poses (a file: ``"poses file NAME"``).

    Returns
    -------
    np.ndarray
        The poses, shape (N, 2), float.

    Raises
    ------
    CalibrationError
        One line: a bad shape, the first pose outside X (with what to do), or too few poses.
    """
    try:
        P = np.array(poses, dtype=float)
    except (TypeError, ValueError):
        P = np.empty((0, 0))
    if P.ndim != 2 or P.shape[1:] != (2,) or not np.all(np.isfinite(P)):
        raise CalibrationError(f"{source} must be an array of shape (N, 2) of finite positions (x, y) [m]")
    inside = polygon_polytope(np.asarray(polygon, dtype=float)).contains_each(P, tol=1e-12)
    if not np.all(inside):
        i = int(np.argmin(inside))
        row = rows[i] if rows is not None else f"pose {i + 1}"
        vertices = ", ".join(f"({x:g}, {y:g})" for x, y in np.asarray(polygon, dtype=float).tolist())
        raise CalibrationError(f"{source}: {row}: the pose ({P[i, 0]:.6g}, {P[i, 1]:.6g}) m is outside the "
                               f"workspace polygon X (vertices {vertices} m, the design configuration's "
                               f"[workspace] polygon); give poses inside X")
    if len(P) < MIN_POSES:
        raise CalibrationError(f"{source}: {len(P)} pose{'' if len(P) == 1 else 's'} given; at least {MIN_POSES} "
                               f"are needed (a pose per identifiable geometric parameter): add poses inside the "
                               f"workspace polygon X")
    return P


def simulate_measurements(config: DesignConfig, n_poses: int | None = None, sigma: float = 2e-5,
                          counts_per_revolution: int = 0, seed: int = 0, poses=None) -> Measurements:
    """The campaign on the real robot of ``config`` (see the module docstring).

    Parameters
    ----------
    config : DesignConfig
        Supplies the REAL geometry (the truth), the polygon and the working mode.
    n_poses : int, optional
        Number of poses N drawn (at least :data:`MIN_POSES`; default :data:`DEFAULT_POSES`).
    sigma : float
        Tracker noise per axis [m] (>= 0).
    counts_per_revolution : int
        Encoder resolution (0: ideal, or at least 2).
    seed : int
        Seed of the poses and the noise (>= 0).
    poses : array_like, optional
        Shape (N, 2): the poses to measure instead [m] (:func:`check_poses`); not with ``n_poses``.

    Returns
    -------
    Measurements

    Raises
    ------
    CalibrationError
        For a bad option, bad poses, or a pose the real robot cannot reach.
    """
    return measure_robot(config.real, config.polygon, config.working_mode_signs, n_poses, sigma,
                         counts_per_revolution, seed, poses)


def measure_robot(real: RobotParameters, polygon, working_mode_signs: tuple[int, int] = (1, -1),
                  n_poses: int | None = None, sigma: float = 2e-5, counts_per_revolution: int = 0, seed: int = 0,
                  poses=None) -> Measurements:
    """The campaign on a robot given by its geometry (:func:`simulate_measurements` without a configuration).

    Parameters
    ----------
    real : RobotParameters
        The robot measured (the truth).
    polygon : sequence of (x, y)
        The workspace polygon X, counter-clockwise [m].
    working_mode_signs : (int, int)
        Of its inverse kinematics (a configuration's ``working_mode_signs``).
    n_poses, sigma, counts_per_revolution, seed, poses
        As for :func:`simulate_measurements`.

    Returns
    -------
    Measurements

    Raises
    ------
    CalibrationError
        For a bad option, bad poses, or a pose the robot cannot reach.
    """
    if poses is not None and n_poses is not None:
        raise CalibrationError("give either the number of poses or the poses, not both")
    given = None if poses is None else check_poses(poses, polygon)
    n_poses = (DEFAULT_POSES if n_poses is None else n_poses) if given is None else len(given)
    check_options(n_poses, sigma, counts_per_revolution, seed)
    rng = np.random.default_rng(seed)
    poses = measurement_poses(polygon, int(n_poses), rng) if given is None else given
    encoder = TcpStateEstimator(real, int(counts_per_revolution))
    joints = []
    for x, y in poses.tolist():
        try:
            q1, q2 = inverse_kinematics(real, x, y, working_mode_signs)
        except ValueError as exc:
            raise CalibrationError(f"the real robot cannot reach the pose ({x:.4g}, {y:.4g}) m: {exc}") from None
        joints.append((encoder.quantise(q1), encoder.quantise(q2)))
    tcp = poses + sigma * rng.standard_normal(poses.shape)
    return Measurements(poses, tcp, np.array(joints), float(sigma), int(counts_per_revolution), int(seed))
