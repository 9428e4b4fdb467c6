"""Plant5R through the FMI interface: accuracy, energy balance, rest, and bad input.

Every test runs on both kinds of the FMU: the pythonfmu one and the native (C) one.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.runtime.robot import REAL, forward_dynamics, inverse_kinematics, kinetic_energy
from orchestrator.fmu import FMUError
from tests.conftest import fmu_instance

TS = 0.01
OUTPUTS = ["q1", "q2", "dq1", "dq2", "x", "y", "vx", "vy"]


def torque_profile(t):
    return (1.2 * math.sin(7 * t), 1.0 * math.sin(9 * t + 1.0))


def run_plant(inst, steps, torque=torque_profile):
    rows = [inst.get_real(OUTPUTS)]
    taus = []
    for k in range(steps):
        tau = torque(k * TS)
        taus.append(tau)
        inst.set_real(["tau1", "tau2"], tau)
        inst.do_step(k * TS, TS)
        rows.append(inst.get_real(OUTPUTS))
    return np.array(rows), np.array(taus)


def reference_solution(steps, x0=0.05, y0=0.95, torque=torque_profile):
    """The same model, integrated by solve_ivp at rtol 1e-10 with the torque held per step."""
    state = np.array([x0, y0, 0.0, 0.0])
    out = [state]
    for k in range(steps):
        tau = torque(k * TS)

        def rhs(t, s, tau=tau):
            q = inverse_kinematics(REAL, s[0], s[1])
            return [s[2], s[3], *forward_dynamics(REAL, *s, *tau, *q)]
        sol = solve_ivp(rhs, (k * TS, (k + 1) * TS), state, method="DOP853", rtol=1e-10, atol=1e-12)
        state = sol.y[:, -1]
        out.append(state)
    return np.array(out)


def test_plant_matches_solve_ivp_over_1_5_s(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "Plant5R", tmp_path, {"x0": 0.05, "y0": 0.95}) as plant:
        rows, _ = run_plant(plant, 150)
    ref = reference_solution(150)
    err = np.max(np.hypot(rows[:, 4] - ref[:, 0], rows[:, 5] - ref[:, 1]))
    assert np.ptp(rows[:, 4]) > 0.05, "the torque profile barely moves the robot"
    assert err < 1e-6, f"position error against solve_ivp {err:.3g} m"


def test_work_of_held_torques_equals_kinetic_energy_change(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "Plant5R", tmp_path, {"x0": 0.05, "y0": 0.95}) as plant:
        rows, taus = run_plant(plant, 150)
    # a torque held over a step does work tau . (q(t+h) - q(t)) exactly
    work = float(np.sum(taus * np.diff(rows[:, 0:2], axis=0)))
    x, y, vx, vy = rows[-1, 4:8]
    energy = kinetic_energy(REAL, x, y, vx, vy)
    assert work > 0.05
    assert abs(work - energy) <= 1e-6 * abs(work), (work, energy)


def test_zero_torque_from_rest_stays_at_rest(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "Plant5R", tmp_path, {"x0": -0.1, "y0": 1.05}) as plant:
        rows, _ = run_plant(plant, 150, torque=lambda t: (0.0, 0.0))
    assert np.all(rows[:, 4:6] == [-0.1, 1.05]) and np.all(rows[:, [2, 3, 6, 7]] == 0.0)


def test_outputs_match_kinematics_at_initialisation(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "Plant5R", tmp_path, {"x0": 0.2, "y0": 0.8}) as plant:
        q1, q2, *_ = plant.get_real(OUTPUTS)
    assert np.allclose((q1, q2), inverse_kinematics(REAL, 0.2, 0.8), atol=1e-15)


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_torque_is_an_fmi_error_and_outputs_stay_finite(fmus_of_each_kind, tmp_path, bad):
    with fmu_instance(fmus_of_each_kind, "Plant5R", tmp_path) as plant:
        plant.set_real(["tau1", "tau2"], [1.0, 0.0])
        plant.do_step(0.0, TS)
        plant.set_real(["tau1", "tau2"], [bad, 0.0])
        with pytest.raises(FMUError) as info:
            plant.do_step(TS, TS)
        assert info.value.status >= 2  # discard or worse
        assert "tau1" in str(info.value) and "not finite" in str(info.value)
        assert all(math.isfinite(v) for v in plant.get_real(OUTPUTS))
        with pytest.raises(FMUError):  # the instance stays failed
            plant.do_step(2 * TS, TS)


@pytest.mark.parametrize("x0, y0, words", [(0.0, 2.0, "out of reach"), (0.0, 0.0, "singularity"),
                                           (0.0, 1.41421356, "singularity")])
def test_bad_initial_position_fails_initialisation_naming_it(fmus_of_each_kind, tmp_path, x0, y0, words):
    with pytest.raises(FMUError) as info:
        with fmu_instance(fmus_of_each_kind, "Plant5R", tmp_path, {"x0": x0, "y0": y0}):
            pass
    message = str(info.value)
    assert words in message and f"{y0:g}" in message, message
