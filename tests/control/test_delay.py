"""The delay prediction: the torques in effect over the delay, integrated with the identified model."""

import pytest

from fmus.runtime.control.delay import DelayPrediction, delay_samples
from fmus.runtime.plant import RobotPlant
from fmus.runtime.robot import IDENTIFIED

STATE = (0.05, 0.9, 0.8, -0.4)


def test_no_delay_is_the_estimate_itself():
    p = DelayPrediction(IDENTIFIED, 0.01, 0.0, 0.0)
    assert p.predict(STATE) == STATE and p.history == [] and delay_samples(0.0, 0.01) == 0


def test_a_delay_within_one_period_holds_the_last_torque():
    p = DelayPrediction(IDENTIFIED, 0.01, 0.001, 0.001)
    p.record(3.0, -2.0)
    plant = RobotPlant(IDENTIFIED, STATE[0], STATE[1])
    plant.state = STATE
    assert p.predict(STATE) == plant.step(3.0, -2.0, 0.002)


def test_a_delay_over_two_periods_uses_each_torque_over_its_own_interval():
    # d = 0.015 with T = 0.01: tau_{k-2} acts over [0, 0.005), tau_{k-1} over [0.005, 0.015)
    p = DelayPrediction(IDENTIFIED, 0.01, 0.01, 0.005)
    assert p.segments == [(pytest.approx(0.005), 0), (pytest.approx(0.01), 1)]
    p.record(1.0, 1.0)
    p.record(-4.0, 2.0)
    plant = RobotPlant(IDENTIFIED, STATE[0], STATE[1])
    plant.state = STATE
    plant.step(1.0, 1.0, 0.005)
    assert p.predict(STATE) == pytest.approx(plant.step(-4.0, 2.0, 0.01), abs=1e-15)


def test_the_history_round_trips_and_is_checked():
    p = DelayPrediction(IDENTIFIED, 0.01, 0.001, 0.001)
    p.record(5.0, 6.0)
    q = DelayPrediction(IDENTIFIED, 0.01, 0.001, 0.001)
    q.set_state(p.get_state())
    assert q.predict(STATE) == p.predict(STATE)
    with pytest.raises(ValueError, match="holds 2 past torques; a loop delay of 0.002 s needs 1"):
        q.set_state({"torques": [[0, 0], [1, 1]]})


@pytest.mark.parametrize("name", ["measurement_delay", "actuation_delay"])
def test_a_negative_delay_is_refused(name):
    with pytest.raises(ValueError, match=f"{name} = -0.001 must be a non-negative time"):
        DelayPrediction(IDENTIFIED, 0.01, **{"measurement_delay": 0.0, "actuation_delay": 0.0, name: -0.001})
