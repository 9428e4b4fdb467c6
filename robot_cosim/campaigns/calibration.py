"""The calibration perturbation of a campaign (``sweep --calibration``): each sample's estimator calibrated.

Per sample, from the sixth stream of its seed (:mod:`.samples`): the poses N uniformly in
``poses`` (integers, both ends included), the tracker noise σ log-uniformly in ``sigma`` [m]
and the encoder resolution of the campaign uniformly from ``encoder_counts``; then the
simulated laser-tracker calibration (:func:`fmus.calibration.measure_robot` and
:func:`fmus.calibration.identify`, seeded from the same stream) of the sample's REAL robot
(the plant's geometry, its link lengths as the sample perturbs them), started from the
design's identified geometry. The estimator FMU's geometry parameters (a1x, a1y, a2x, a2y,
L1, L2, l1, l2) are set to the calibrated values. The controllers keep the design's model.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from fmus.calibration import CalibrationError, check_options, identify, measure_robot
from fmus.runtime.design_data import ControllerDesign
from fmus.runtime.robot import GEOMETRY_NAMES, REAL, RobotParameters

__all__ = ["DEFAULT_CALIBRATION", "BoundCalibration", "CalibrationModel", "parse_calibration"]


@dataclass(frozen=True)
class CalibrationModel:
    """The ranges a sample's calibration campaign is drawn from (the module docstring says how).

    Attributes
    ----------
    poses : (int, int)
        Fewest and most poses, at least :data:`fmus.calibration.MIN_POSES`.
    sigma : (float, float)
        Smallest and largest tracker noise per axis [m], > 0.
    encoder_counts : tuple of int
        Encoder resolutions of the calibration, counts per revolution (0: ideal).
    """

    poses: tuple[int, int] = (10, 100)
    sigma: tuple[float, float] = (5e-6, 1e-4)
    encoder_counts: tuple[int, ...] = (0, 2 ** 14, 2 ** 16, 2 ** 18)

    def __post_init__(self) -> None:
        (n_lo, n_hi), (s_lo, s_hi) = self.poses, self.sigma
        for n, s in ((n_lo, s_lo), (n_hi, s_hi)):
            for counts in self.encoder_counts:
                check_options(n, s, counts, names={"n_poses": "--calibration poses", "sigma": "--calibration sigma",
                                                   "counts_per_revolution": "--calibration counts"})
        if not (n_lo <= n_hi and 0.0 < s_lo <= s_hi and self.encoder_counts):
            raise CalibrationError(f"--calibration: poses and sigma are ranges LO:HI with LO <= HI and sigma > 0 [m], "
                                   f"counts one resolution or more; got poses {n_lo}:{n_hi}, sigma {s_lo:g}:{s_hi:g}")

    def bounds(self) -> dict[str, Any]:
        """The ranges as plain data (for campaign.json)."""
        return {k: list(v) for k, v in dataclasses.asdict(self).items()}

    def bind(self, design: ControllerDesign) -> BoundCalibration:
        """The model on the design the FMUs embed: its workspace, working and assembly modes, identified geometry.

        Parameters
        ----------
        design : ControllerDesign
            The campaign's ``design.json``.

        Returns
        -------
        BoundCalibration
        """
        raw = design.raw
        return BoundCalibration(self, tuple(tuple(float(c) for c in v) for v in raw["workspace"]["polygon"]),
                                (int(raw["working_mode"][0]), int(raw["working_mode"][1])),
                                int(raw["assembly_mode"]), design.robot_parameters("identified"))


#: ``--calibration default``.
DEFAULT_CALIBRATION = CalibrationModel()


@dataclass(frozen=True)
class BoundCalibration:
    """A :class:`CalibrationModel` bound to a design: draws a sample's calibrated estimator geometry."""

    model: CalibrationModel
    polygon: tuple[tuple[float, float], ...]
    working_mode_signs: tuple[int, int]
    assembly_mode: int
    identified: RobotParameters

    def bounds(self) -> dict[str, Any]:
        """The model's ranges (for campaign.json)."""
        return self.model.bounds()

    def draw(self, rng: np.random.Generator, plant: Mapping[str, float]) -> dict[str, float]:
        """The estimator's calibrated geometry parameters for a sample.

        Parameters
        ----------
        rng : np.random.Generator
            The sample's calibration stream.
        plant : mapping
            The sample's plant parameters (its geometry among them; missing names: the real robot's).

        Returns
        -------
        dict of str to float
            ``{a1x: ..., ..., l2: ...}`` [m].

        Raises
        ------
        CalibrationError
            If the calibration fails.
        """
        m = self.model
        n_poses = int(rng.integers(m.poses[0], m.poses[1] + 1))
        sigma = float(math.exp(rng.uniform(math.log(m.sigma[0]), math.log(m.sigma[1]))))
        counts = int(m.encoder_counts[int(rng.integers(len(m.encoder_counts)))])
        real = REAL.with_values(**{n: float(plant.get(n, getattr(REAL, n))) for n in GEOMETRY_NAMES})
        data = measure_robot(real, self.polygon, self.working_mode_signs, n_poses, sigma, counts,
                             seed=int(rng.integers(2 ** 63)))
        calibration = identify(data, self.identified, self.assembly_mode)
        return {n: float(getattr(calibration.geometry, n)) for n in GEOMETRY_NAMES}


def parse_calibration(text: str) -> CalibrationModel:
    """The model of ``sweep --calibration``: ``default``, or ``KEY=VALUE`` pairs over the defaults.

    ``poses=LO:HI`` (integers), ``sigma=LO:HI`` [m], ``counts=C1/C2/...``, comma-separated;
    a single value is a range of one (``poses=30``).

    Parameters
    ----------
    text : str
        The option's value.

    Returns
    -------
    CalibrationModel

    Raises
    ------
    CalibrationError
        Naming what cannot be read or is out of range.
    """
    values: dict[str, Any] = {}
    kinds = {"poses": ("poses", int, ":"), "sigma": ("sigma", float, ":"), "counts": ("encoder_counts", int, "/")}
    for item in (part.strip() for part in text.split(",") if part.strip() and part.strip() != "default"):
        key, _, value = item.partition("=")
        if key.strip() not in kinds or not value.strip():
            raise CalibrationError(f"--calibration: cannot read {item!r}: give 'default' or KEY=VALUE pairs "
                                         "poses=LO:HI, sigma=LO:HI [m], counts=C1/C2/... (comma-separated)")
        field, kind, separator = kinds[key.strip()]
        try:
            parsed = tuple(kind(v) for v in value.split(separator))
        except ValueError:
            raise CalibrationError(f"--calibration {key.strip()}: {value.strip()!r} is not "
                                         f"{'integers' if kind is int else 'numbers'} separated by "
                                         f"'{separator}'") from None
        if separator == ":":
            if len(parsed) > 2:
                raise CalibrationError(f"--calibration {key.strip()}: give LO:HI, got {value.strip()!r}")
            parsed = (parsed[0], parsed[-1])
        values[field] = parsed
    return CalibrationModel(**values)
