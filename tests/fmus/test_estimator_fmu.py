"""TcpEstimator through the FMI interface: exactness with the real geometry, bound otherwise.

The states here are random poses, not a motion, so the plausibility monitor (which checks
each reading against the rates of a motion) is off (``monitor = 0``): these tests are of the
kinematic map; tests/fmus/test_monitor.py tests the monitor. Every test runs on both kinds of
the FMU (pythonfmu and native).
"""

import math

import numpy as np
import pytest

from fmus.runtime.robot import GEOMETRY_NAMES, REAL, inverse_kinematics, joint_rates
from orchestrator.fmu import FMUError
from tests.conftest import fmu_instance

INPUTS = ["q1", "q2", "dq1", "dq2"]
OUTPUTS = ["x_hat", "y_hat", "vx_hat", "vy_hat"]


STATIC = {"monitor": 0}


def sweep(inst, rng, n=400, speed=3.0):
    """Estimation errors (x - x_hat) over random workspace states."""
    errors = []
    for k in range(n):
        x, y = rng.uniform(-0.3, 0.3), rng.uniform(0.7, 1.2)
        v = rng.uniform(-speed, speed, size=2)
        q = inverse_kinematics(REAL, x, y)
        dq = joint_rates(REAL, x, y, *v, *q)
        inst.set_real(INPUTS, [*q, *dq])
        inst.do_step(0.01 * k, 0.01)
        errors.append(np.array([x, y, *v]) - inst.get_real(OUTPUTS))
    return np.array(errors)


def test_real_geometry_reproduces_the_true_tcp(fmus_of_each_kind, tmp_path):
    real_geometry = {n: getattr(REAL, n) for n in GEOMETRY_NAMES}
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, {**real_geometry, **STATIC}) as est:
        errors = sweep(est, np.random.default_rng(0))
    assert np.max(np.abs(errors[:, :2])) < 1e-12
    assert np.max(np.abs(errors[:, 2:])) < 1e-11


def test_identified_geometry_error_is_bounded(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, STATIC) as est:
        errors = sweep(est, np.random.default_rng(1))
    bound = np.max(np.abs(errors), axis=0)
    print("estimation error bound over the workspace, |v| <= 3 m/s:", bound)
    # expected: x within ±2.3 mm, y bias up to 10.6 mm, velocities up to 0.04/0.095 m/s
    assert 1e-3 < bound[0] < 3e-3 and 5e-3 < bound[1] < 11e-3, bound
    assert bound[2] < 0.06 and bound[3] < 0.12, bound


def test_encoder_quantisation_rounds_the_angles(fmus_of_each_kind, tmp_path):
    counts = 4096
    real_geometry = {n: getattr(REAL, n) for n in GEOMETRY_NAMES}
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path,
                      {**real_geometry, **STATIC, "counts_per_revolution": counts}) as est:
        errors = sweep(est, np.random.default_rng(2), n=200)
    # half a count of 2 pi / 4096 on each joint moves the TCP by about |J^-1| * 7.7e-4 rad
    position = np.hypot(errors[:, 0], errors[:, 1])
    assert 1e-5 < position.max() < 2e-3 and position.mean() > 1e-5, position.max()


def test_nan_joint_measurement_is_refused_without_the_monitor(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, STATIC) as est:
        est.set_real(INPUTS, [math.nan, 1.0, 0.0, 0.0])
        with pytest.raises(FMUError, match="not finite"):
            est.do_step(0.0, 0.01)
