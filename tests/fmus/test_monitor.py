"""The plausibility monitor and the fault injection as plain code (the FMI side: tests/system/test_faults.py).

Healthy joint signals come from the real plant (``RobotPlant``) under held torques that
vary from step to step, quantised as an encoder of each resolution the campaigns draw.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.runtime.control.linearisation import FeedbackLinearisation
from fmus.runtime.monitor import (
    FAULT_INCONSISTENT,
    FAULT_LOST,
    FAULT_NON_FINITE,
    FAULT_NONE,
    PlausibilityMonitor,
)
from fmus.runtime.plant import RobotPlant
from fmus.runtime.robot import REAL
from fmus.runtime.sensor_faults import MeasurementFaults, standard_normal

TS = 0.01
JERK = 4.0e4  # the order of the default design's bound


def _plant_run(steps=300, seed=0):
    """(q, dq) of the real plant following a figure at up to ~1.5 m/s, with random accelerations."""
    rng = np.random.default_rng(seed)
    plant = RobotPlant(REAL, 0.0, 0.95)
    linearisation = FeedbackLinearisation(REAL, 200.0)
    q, dq = [], []
    for k in range(steps):
        m = plant.joint_measurements()
        q.append(m[:2])
        dq.append(m[2:])
        x, y, vx, vy = plant.state
        t = k * TS
        rx, ry = 0.15 * math.sin(2 * math.pi * 1.5 * t), 0.95 + 0.1 * math.sin(2 * math.pi * 2.0 * t)
        ux, uy = 900.0 * np.array([rx - x, ry - y]) - 60.0 * np.array([vx, vy]) + 20.0 * rng.uniform(-1, 1, 2)
        tau1, tau2, _ = linearisation.torque(x, y, vx, vy, ux, uy)
        plant.step(tau1, tau2, TS)
    return np.array(q), np.array(dq)


def _quantise(q, counts):
    if counts == 0:
        return q
    delta = 2 * math.pi / counts
    return delta * np.round(q / delta)


@pytest.fixture(scope="module")
def healthy():
    return _plant_run()


@pytest.mark.parametrize("counts", [0, 2 ** 14, 2 ** 16, 2 ** 18])
def test_a_healthy_encoder_never_raises_an_alarm(healthy, counts):
    q, dq = healthy
    assert np.max(np.abs(dq)) > 1.0, "the motion is too slow to test anything"
    monitor = PlausibilityMonitor(0.0 if counts == 0 else 2 * math.pi / counts, JERK)
    readings = _quantise(q, counts)
    for k in range(len(q)):
        out = monitor.update(k * TS, tuple(readings[k]), tuple(dq[k]))
        assert out == (*readings[k], *dq[k])  # healthy: passed through unchanged
    assert monitor.status.code == FAULT_NONE and monitor.angle_bound == 0.0


@pytest.mark.parametrize("joint", [1, 2])
def test_a_stuck_encoder_is_detected_and_the_angle_carried_on_within_its_bound(healthy, joint):
    q, dq = healthy
    counts = 2 ** 16
    monitor = PlausibilityMonitor(2 * math.pi / counts, JERK)
    faults = MeasurementFaults(stuck_after=1.0, joint=joint)
    readings, detected_at = _quantise(q, counts), None
    for k in range(len(q)):
        reading = faults.measure(k * TS, tuple(readings[k]))
        reading = tuple(_quantise(np.array(reading), counts))
        out = monitor.update(k * TS, reading, tuple(dq[k]))
        if monitor.status.code and detected_at is None:
            detected_at = k * TS
        if detected_at is not None:  # the degraded angle stays within its stated bound of the truth
            assert abs(out[joint - 1] - q[k, joint - 1]) <= monitor.angle_bound + 1e-12
    assert monitor.status.code == FAULT_INCONSISTENT and monitor.status.joint == joint
    assert 1.0 <= detected_at <= 1.05, detected_at
    assert faults.first_fault_time == pytest.approx(1.0)


def test_a_jump_beyond_the_allowance_is_detected_at_once(healthy):
    q, dq = healthy
    monitor = PlausibilityMonitor(0.0, JERK)
    allowance = monitor.allowance(TS)
    for k in range(len(q)):
        reading = (q[k, 0] + (3 * allowance if k >= 100 else 0.0), q[k, 1])
        monitor.update(k * TS, reading, tuple(dq[k]))
        if k == 99:
            assert monitor.status.code == FAULT_NONE
    assert monitor.status.time == pytest.approx(1.0) and monitor.status.joint == 1


def test_lost_and_non_finite_measurements(healthy):
    q, dq = healthy
    monitor = PlausibilityMonitor(0.0, JERK)
    for k in range(10):
        monitor.update(k * TS, tuple(q[k]), tuple(dq[k]))
    predicted = monitor.update(10 * TS, None, (math.nan, math.nan))
    assert monitor.status.code == FAULT_LOST and monitor.status.joint == 0
    np.testing.assert_allclose(predicted[:2], q[9] + TS * dq[9])  # advanced with the last rates
    monitor = PlausibilityMonitor(0.0, JERK)
    for k in range(10):
        monitor.update(k * TS, tuple(q[k]), tuple(dq[k]))
    out = monitor.update(10 * TS, (math.nan, q[10, 1]), tuple(dq[10]))
    assert monitor.status.code == FAULT_NON_FINITE and monitor.status.joint == 1
    assert abs(out[0] - q[10, 0]) <= monitor.angle_bound and math.isfinite(out[0])
    with pytest.raises(ValueError, match="joint 2"):
        monitor.update(11 * TS, (q[11, 0], math.nan), (dq[11, 0], math.nan))


def test_disabled_monitor_passes_readings_and_holds_on_a_loss(healthy):
    q, dq = healthy
    monitor = PlausibilityMonitor(0.0, JERK, enabled=False)
    assert monitor.update(0.0, (q[0, 0] + 1.0, q[0, 1]), tuple(dq[0])) == (q[0, 0] + 1.0, q[0, 1], *dq[0])
    assert monitor.update(TS, None, tuple(dq[1])) is None
    with pytest.raises(ValueError, match="not finite"):
        monitor.update(2 * TS, (math.nan, 0.0), (0.0, 0.0))
    assert monitor.status.code == FAULT_NONE


def test_monitor_state_round_trip(healthy):
    q, dq = healthy
    a = PlausibilityMonitor(2 * math.pi / 2 ** 14, JERK)
    faults = MeasurementFaults(stuck_after=0.5, joint=2)
    for k in range(80):
        a.update(k * TS, faults.measure(k * TS, tuple(q[k])), tuple(dq[k]))
    b = PlausibilityMonitor(2 * math.pi / 2 ** 14, JERK)
    b.set_state(a.get_state())
    for k in range(80, 120):
        reading = faults.measure(k * TS, tuple(q[k]))
        assert a.update(k * TS, reading, tuple(dq[k])) == b.update(k * TS, reading, tuple(dq[k]))
    assert a.get_state() == b.get_state()


def test_noise_stream_is_deterministic_and_standard_normal():
    draws = np.array([standard_normal(7, k) for k in range(20000)])
    assert draws.tolist() == [standard_normal(7, k) for k in range(20000)]
    assert abs(draws.mean()) < 0.03 and abs(draws.std() - 1.0) < 0.03
    assert standard_normal(8, 0) != standard_normal(7, 0)


@pytest.mark.parametrize("kwargs, name", [
    ({"stuck_after": -0.5}, "fault_stuck_after"), ({"jump_at": math.nan}, "fault_jump_at"),
    ({"drop_every": 1}, "fault_drop_every"), ({"joint": 3}, "fault_joint"),
    ({"noise_std": -1.0}, "fault_noise_std"), ({"jump_size": math.inf}, "fault_jump_size")])
def test_fault_parameters_out_of_range_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=name):
        MeasurementFaults(**kwargs)


def test_a_degraded_joint_whose_rate_fails_too_is_an_error_not_a_nan(healthy):
    q, dq = healthy
    monitor = PlausibilityMonitor(0.0, JERK)
    for k in range(5):
        monitor.update(k * TS, tuple(q[k]), tuple(dq[k]))
    monitor.update(5 * TS, (math.nan, q[5, 1]), tuple(dq[5]))  # joint 1 carried on by its rate
    with pytest.raises(ValueError, match="joint 1"):
        monitor.update(6 * TS, (q[6, 0], q[6, 1]), (math.nan, dq[6, 1]))


def test_nothing_made_up_a_non_finite_first_reading_and_time_going_back_are_errors(healthy):
    q, dq = healthy
    with pytest.raises(ValueError, match="no finite reading yet"):
        PlausibilityMonitor(0.0, JERK).update(0.0, (math.nan, q[0, 1]), tuple(dq[0]))
    monitor = PlausibilityMonitor(0.0, JERK)
    monitor.update(0.02, tuple(q[0]), tuple(dq[0]))
    with pytest.raises(ValueError, match="before the previous one"):
        monitor.update(0.01, tuple(q[1]), tuple(dq[1]))


def _jacobi_run(steps=150, seed=3):
    """(t, q, dq) of the real plant at 1 ms whose torque changes 2 ms after every 10 ms reading.

    Under a Jacobi master the torque a controller computed from the reading at k Ts acts from
    k Ts + 2 ms: between two readings the torque jumps.
    """
    rng = np.random.default_rng(seed)
    plant = RobotPlant(REAL, 0.0, 0.95)
    linearisation = FeedbackLinearisation(REAL, 200.0)
    t, q, dq, tau = [], [], [], (0.0, 0.0)
    for k in range(steps * 10):
        if k % 10 == 2:  # a figure tracked with alternating accelerations of about 120 m/s² on top
            x, y, vx, vy = plant.state
            s = k * 0.001
            rx, ry = 0.15 * math.sin(2 * math.pi * 1.5 * s), 0.95 + 0.1 * math.sin(2 * math.pi * 2.0 * s)
            kick = (-1.0) ** (k // 10) * rng.uniform(100.0, 140.0, 2)
            ux, uy = 900.0 * np.array([rx - x, ry - y]) - 60.0 * np.array([vx, vy]) + kick
            tau = linearisation.torque(x, y, vx, vy, ux, uy)[:2]
        m = plant.joint_measurements()
        t.append(k * 0.001)
        q.append(m[:2])
        dq.append(m[2:])
        plant.step(*tau, 0.001)
    return t, q, dq


def test_rates_between_readings_keep_a_torque_change_from_alarming():
    t, q, dq = _jacobi_run()
    coarse, fine = PlausibilityMonitor(0.0, JERK), PlausibilityMonitor(0.0, JERK)
    for k in range(len(t)):
        if k % 10 == 0:
            coarse.update(t[k], q[k], dq[k])
            fine.update(t[k], q[k], dq[k])
        else:
            fine.rate_sample(t[k], dq[k])
    # the two-point trapezoid over 10 ms does not cover a torque jump inside the step ...
    assert coarse.status.code == FAULT_INCONSISTENT
    # ... the composite one over the 1 ms communication steps does, with an allowance 100 times smaller
    assert fine.status.code == FAULT_NONE
    assert 10 * fine.allowance(0.001) == pytest.approx(fine.allowance(0.01) / 100)


def test_with_rates_between_readings_a_stuck_encoder_is_caught_sooner():
    t, q, dq = _jacobi_run(steps=60, seed=4)
    monitor, frozen = PlausibilityMonitor(2 * math.pi / 2 ** 16, JERK), None
    for k in range(len(t)):
        if k % 10:
            monitor.rate_sample(t[k], dq[k])
            continue
        if k == 300:
            frozen = q[k]
        reading = (frozen[0], q[k][1]) if frozen is not None else q[k]
        monitor.update(t[k], reading, dq[k])
        if monitor.status.code:
            break
    assert monitor.status.code == FAULT_INCONSISTENT and monitor.status.joint == 1
    assert monitor.status.time - 0.3 <= 0.02 + 1e-12
    # the partial trapezoid is part of the state
    state = monitor.get_state()
    other = PlausibilityMonitor(2 * math.pi / 2 ** 16, JERK)
    other.set_state(state)
    assert other.get_state() == state


def test_a_non_finite_rate_between_readings_is_a_fault():
    monitor = PlausibilityMonitor(0.0, JERK)
    monitor.update(0.0, (0.1, 0.2), (0.5, -0.5))
    monitor.rate_sample(0.001, (0.5, -0.5))
    monitor.rate_sample(0.002, (0.5, math.nan))
    assert (monitor.status.code, monitor.status.joint, monitor.status.time) == (FAULT_NON_FINITE, 2, 0.002)
