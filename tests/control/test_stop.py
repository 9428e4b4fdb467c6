"""The controlled stop's braking reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmus.runtime.control.stop import ControlledStop

HOLD = {"hold_kp": 100.0, "hold_kd": 65.5, "hold_after": 0.1}


def test_braking_reference_decelerates_along_the_velocity_and_holds_its_end_point():
    stop = ControlledStop(40.0, **HOLD)
    assert not stop.active
    stop.start(1.0, (0.1, 0.9, 1.2, -1.6))  # 2 m/s
    stop.start(2.0, (0.0, 0.0, 0.0, 0.0))  # latched: a second start is ignored
    assert stop.active and stop.start_time == 1.0
    assert stop.braking_time == pytest.approx(2.0 / 40.0)
    x_end, y_end = stop.stop_point
    assert math.hypot(x_end - 0.1, y_end - 0.9) == pytest.approx(2.0 ** 2 / (2 * 40.0))  # v²/2a
    t = np.linspace(1.0, 1.2, 2001)
    ref = np.array([stop.sample(ti) for ti in t])
    speed = np.hypot(ref[:, 2], ref[:, 3])
    assert np.all(np.diff(speed) <= 1e-12) and speed[-1] == 0.0  # monotone to rest
    np.testing.assert_allclose(np.hypot(ref[:, 4], ref[:, 5])[t < 1.049], 40.0)
    np.testing.assert_allclose(ref[-1, :2], stop.stop_point)
    # the reference is consistent: its position is the integral of its velocity
    np.testing.assert_allclose(np.diff(ref[:, 0]), 0.5 * np.diff(t) * (ref[1:, 2] + ref[:-1, 2]), atol=1e-9)
    # heading along the initial velocity (no sideways motion)
    cross = (ref[:, 0] - 0.1) * -1.6 - (ref[:, 1] - 0.9) * 1.2
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)


def test_preview_and_state_round_trip():
    stop = ControlledStop(30.0, **HOLD)
    stop.start(0.5, (0.0, 0.95, 0.0, 0.0))
    preview = stop.preview(0.6, 0.01, 3)
    assert preview.shape == (6, 4)
    np.testing.assert_array_equal(preview[:2], [[0.0] * 4, [0.95] * 4])  # at rest: hold the point
    other = ControlledStop(30.0, **HOLD)
    other.set_state(stop.get_state())
    np.testing.assert_array_equal(other.preview(0.6, 0.01, 3), preview)


@pytest.mark.parametrize("value", [0.0, -1.0, math.nan, math.inf])
def test_a_bad_deceleration_is_refused(value):
    with pytest.raises(ValueError, match="stop_deceleration"):
        ControlledStop(value, **HOLD)


def test_standstill_hold_starts_after_the_braking_and_holds_the_point():
    stop = ControlledStop(40.0, **HOLD)
    stop.start(1.0, (0.0, 0.95, 2.0, 0.0))  # t_b = 0.05 s
    assert not stop.holding(1.149) and stop.holding(1.15)
    ux, uy = stop.hold_input((0.05, 0.951, 0.001, 0.0))  # fixes the hold point here
    assert stop.hold_point == (0.05, 0.951)
    assert (ux, uy) == pytest.approx((-65.5 * 0.001, 0.0))
    ux, uy = stop.hold_input((0.0501, 0.951, 0.0, 0.0))  # a count away: a soft pull back
    assert ux == pytest.approx(-100.0 * 1e-4) and uy == 0.0
    other = ControlledStop(40.0, **HOLD)
    other.set_state(stop.get_state())
    assert other.hold_point == stop.hold_point


@pytest.mark.parametrize("kwargs, name", [({"hold_kp": -1.0}, "hold_kp"), ({"hold_kd": 0.0}, "hold_kd"),
                                          ({"hold_after": math.nan}, "hold_after")])
def test_bad_hold_parameters_are_refused(kwargs, name):
    with pytest.raises(ValueError, match=name):
        ControlledStop(40.0, **{**HOLD, **kwargs})
