"""Kinematic calibration of the 5R robot: what a robot engineer does with a laser tracker (docs/calibration.md).

:mod:`.measurement` simulates the campaign (the real robot at N poses over the workspace, the
TCP measured with noise, the encoders read; :mod:`.poses_file` reads poses given as a CSV);
:mod:`.identification` identifies the 8 geometric parameters by nonlinear least squares,
with their covariance, the Jacobian's rank and what is identifiable; :mod:`.widening`
propagates the uncertainty to V's widening and measures the TCP error left over X;
:mod:`.config_file` writes the design configuration of the calibrated robot; :mod:`.campaign`
runs it all (``python -m orchestrator calibrate``).
"""

from .campaign import CalibrationRun, calibrate
from .config_file import check_target
from .identification import Calibration, geometry_jacobian, identify
from .measurement import (
    DEFAULT_POSES,
    MIN_POSES,
    CalibrationError,
    Measurements,
    check_options,
    check_poses,
    measure_robot,
    simulate_measurements,
)
from .poses_file import read_poses_file
from .widening import estimate_std, position_errors, v_widening

__all__ = ["DEFAULT_POSES", "MIN_POSES", "Calibration", "CalibrationError", "CalibrationRun", "Measurements",
           "calibrate", "check_options", "check_poses", "check_target", "estimate_std", "geometry_jacobian", "identify",
           "measure_robot", "position_errors", "read_poses_file", "simulate_measurements", "v_widening"]
