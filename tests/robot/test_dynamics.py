"""Task-space dynamics against an independent closed-chain Lagrangian, and energy balance."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmus.runtime.robot import (
    IDENTIFIED,
    REAL,
    forward_dynamics,
    inverse_dynamics,
    inverse_kinematics,
    joint_rates,
    kinetic_energy,
    potential_energy,
    task_space_dynamics,
)

from .closed_chain_lagrangian import torques_closed_chain


def _random_states(rng, n):
    for _ in range(n):
        c = np.array([rng.uniform(-0.3, 0.3), rng.uniform(0.7, 1.2)])
        yield c, rng.uniform(-3, 3, size=2), rng.uniform(-50, 50, size=2)


@pytest.mark.parametrize("params", [REAL, IDENTIFIED, REAL.with_values(g=9.81)],
                         ids=["real", "identified", "real-with-gravity"])
def test_task_space_dynamics_match_closed_chain_lagrangian(params):
    rng = np.random.default_rng(7)
    worst = 0.0
    for c, dc, ddc in _random_states(rng, 200):
        tau = np.array(inverse_dynamics(params, *c, *dc, *ddc))
        reference = torques_closed_chain(params, c, dc, ddc)
        worst = max(worst, np.max(np.abs(tau - reference)))
    assert worst < 1e-9, f"largest torque difference {worst:.3g} N.m"


def test_forward_dynamics_inverts_inverse_dynamics_and_matrices_agree():
    rng = np.random.default_rng(3)
    for c, dc, ddc in _random_states(rng, 50):
        q = inverse_kinematics(REAL, *c)
        tau = inverse_dynamics(REAL, *c, *dc, *ddc)
        assert np.allclose(forward_dynamics(REAL, *c, *dc, *tau, *q), ddc, atol=1e-9)
        D, H = task_space_dynamics(REAL, *c, *dc)
        assert np.allclose(D @ ddc + H, tau, atol=1e-10)


def test_task_space_mass_matrix_matches_design_brief():
    D, H = task_space_dynamics(REAL, 0.0, 1.0, 0.0, 0.0)
    q = inverse_kinematics(REAL, 0.0, 1.0)
    from fmus.runtime.robot import ik_jacobian
    M = np.array(ik_jacobian(REAL, 0.0, 1.0, *q)).T @ D
    assert np.allclose(np.diag(M), [1.97, 1.57], atol=0.01) and np.allclose(H, 0.0)


def _energy_run(params, torque, t_end=1.5):
    """Integrate the dynamics with the work of the torques as a fifth state."""
    def rhs(t, s):
        x, y, vx, vy, _ = s
        q = inverse_kinematics(params, x, y)
        tau = torque(t, x, y)
        ax, ay = forward_dynamics(params, x, y, vx, vy, *tau, *q)
        dq = joint_rates(params, x, y, vx, vy, *q)
        return [vx, vy, ax, ay, tau[0] * dq[0] + tau[1] * dq[1]]
    return solve_ivp(rhs, (0, t_end), [0.05, 0.95, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("params", [REAL, REAL.with_values(g=9.81)], ids=["horizontal", "vertical"])
def test_work_of_torques_equals_energy_change(params):
    def torque(t, x, y):
        # a rich profile on top of static gravity compensation, which keeps the robot inside
        # the workspace when the plane is vertical (its work counts like any other)
        hold = np.array(inverse_dynamics(params, x, y, 0, 0, 0, 0))
        return hold + np.array([1.2 * np.sin(7 * t), 1.0 * np.sin(9 * t + 1.0)])
    sol = _energy_run(params, torque)
    assert sol.success
    x, y, vx, vy, work = sol.y[:, -1]
    assert 0.65 < y < 1.25 and abs(x) < 0.35, "the run left the workspace"
    energy_change = (kinetic_energy(params, x, y, vx, vy) + potential_energy(params, x, y)
                     - potential_energy(params, 0.05, 0.95))
    assert abs(work) > 0.05, "the torque profile does too little work to test anything"
    assert abs(work - energy_change) <= 1e-6 * abs(work), (work, energy_change)
