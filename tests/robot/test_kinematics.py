"""Kinematics of the 5R model: IK/FK round trip, Jacobian, singularity measures."""

import math

import numpy as np
import pytest

from fmus.runtime.robot import (
    IDENTIFIED,
    REAL,
    KinematicsError,
    forward_kinematics,
    ik_jacobian,
    inverse_kinematics,
    joint_rates,
    singularity_margins,
    tcp_velocity,
)

WORKSPACE = [(x, y) for x in np.linspace(-0.3, 0.3, 13) for y in np.linspace(0.7, 1.2, 11)]


@pytest.mark.parametrize("params", [REAL, IDENTIFIED], ids=["real", "identified"])
def test_ik_fk_round_trip_over_workspace(params):
    worst = 0.0
    for x, y in WORKSPACE:
        q1, q2 = inverse_kinematics(params, x, y)
        xf, yf = forward_kinematics(params, q1, q2)
        worst = max(worst, math.hypot(xf - x, yf - y))
    assert worst < 1e-12, f"IK/FK round trip error {worst:.3g} m"


def test_other_working_and_assembly_modes_round_trip():
    for mode in [(1, 1), (-1, -1), (-1, 1)]:
        q1, q2 = inverse_kinematics(REAL, 0.1, 0.9, mode)
        x, y = forward_kinematics(REAL, q1, q2, assembly_mode=1)
        assert math.hypot(x - 0.1, y - 0.9) < 1e-12
    # the TCP below the elbows is the other circle intersection
    q1, q2 = inverse_kinematics(REAL, 0.1, 0.9)
    x, y = forward_kinematics(REAL, q1, q2, assembly_mode=-1)
    assert y < 0.9 - 0.1


def test_jacobian_against_finite_differences():
    rng = np.random.default_rng(1)
    for x, y in WORKSPACE[::7]:
        q = inverse_kinematics(REAL, x, y)
        J = np.array(ik_jacobian(REAL, x, y, *q))
        h = 1e-6
        fd = np.column_stack([
            (np.array(inverse_kinematics(REAL, x + h * e[0], y + h * e[1]))
             - np.array(inverse_kinematics(REAL, x - h * e[0], y - h * e[1]))) / (2 * h)
            for e in ((1, 0), (0, 1))])
        assert np.allclose(J, fd, rtol=1e-7, atol=1e-8), (x, y, J, fd)
        v = rng.normal(size=2)
        dq = joint_rates(REAL, x, y, *v, *q)
        assert np.allclose(tcp_velocity(REAL, x, y, *q, *dq), v, atol=1e-12)


def test_design_brief_reference_values():
    q = inverse_kinematics(REAL, 0.0, 1.0)
    assert np.allclose(ik_jacobian(REAL, 0.0, 1.0, *q), [[-1.6, -1.2], [-1.6, 1.2]], atol=1e-12)


def test_singularity_measures_vanish_at_singularities():
    # fully stretched chain 1 (distal along proximal): serial singularity
    x, y = -0.5 + 1.5 * math.cos(1.2), 1.5 * math.sin(1.2)
    q1 = 1.2
    with pytest.raises(KinematicsError):
        inverse_kinematics(REAL, x + 1e-3 * math.cos(1.2), y + 1e-3 * math.sin(1.2))
    q2 = inverse_kinematics(REAL, x, y)[1]
    serial, _ = singularity_margins(REAL, x, y, q1, q2)
    assert serial < 1e-6
    # the margins over the default workspace are about 0.56 (serial) and 0.75 (parallel)
    margins = np.array([singularity_margins(REAL, x, y, *inverse_kinematics(REAL, x, y)) for x, y in WORKSPACE])
    assert 0.5 < margins[:, 0].min() < 0.6 and 0.7 < margins[:, 1].min() < 0.8, margins.min(axis=0)


def test_out_of_reach_names_the_point():
    with pytest.raises(KinematicsError, match=r"\(0, 2\.5\)"):
        inverse_kinematics(REAL, 0.0, 2.5)
