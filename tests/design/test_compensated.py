"""The disturbance-compensated RMPC-T's design: its tube, tightened sets and terminal set,
checked by LP and by sampling independently of how they were computed, and its errors."""

from __future__ import annotations

import dataclasses
import itertools

import control
import numpy as np
import pytest

from fmus.design.config import DesignError, load_design_config
from fmus.design.pipeline.compensated import compensated_design, terminal_and_tube_gains
from fmus.design.sets.invariant_sets import is_robust_positively_invariant
from fmus.design.sets.lp import maximize_linear
from fmus.design.sets.tracking_set import augmented_dynamics, is_invariant_for_tracking
from fmus.runtime.reference import SinusoidalReference


@pytest.fixture(scope="module")
def design(default_design):
    return default_design


def _arguments(design, config):
    c = design.config
    centre = np.mean(np.asarray(c.polygon), axis=0)
    return (design.A, design.B, config, design.X, design.U, design.disturbance.half_widths,
            design.inputs.inner_box_half_widths, design.M_x, design.M_u, c.lam, c.epsilon, centre)


def test_gains_and_terminal_weight(design):
    cd, c = design.compensated, design.config.compensated
    K_lqr, _, _ = control.dlqr(design.A, design.B, np.diag(c.Q), np.diag(c.R))
    np.testing.assert_allclose(cd.K, -K_lqr, rtol=1e-9)
    K_om, _, _ = control.dlqr(design.A, design.B, np.diag(c.Q_Omega), np.diag(c.R_Omega))
    np.testing.assert_allclose(cd.K_Omega, -K_om, rtol=1e-9)
    assert np.max(np.abs(np.linalg.eigvals(design.A + design.B @ cd.K_Omega))) < 1.0
    # P is K_Omega's cost-to-go under the stage weights: the Lyapunov equation holds
    A_om = design.A + design.B @ cd.K_Omega
    residual = A_om.T @ cd.P @ A_om - cd.P + cd.Q + cd.K_Omega.T @ cd.R @ cd.K_Omega
    assert np.max(np.abs(residual)) <= 1e-6 * np.max(np.abs(cd.P))
    # a softer terminal gain than the tube gain: the point of having one of its own
    assert abs(cd.K_Omega[0, 0]) < 0.1 * abs(cd.K[0, 0])


def _variant(design, which: int):
    """The variant's design and its W: without delay (0) or for the 2 ms loop delay (1)."""
    if which == 0:
        return design.compensated, design.disturbance.half_widths
    delay = design.delays[which - 1]
    return delay.tube["compensated"], delay.sampled.disturbance.half_widths


@pytest.mark.parametrize("which", [0, 1])
def test_tube_is_invariant_for_w_plus_b_d(design, which):
    """A_K Φ ⊕ (W ⊕ B·D̄) ⊆ Φ: vertices and random points of Φ under every vertex of W and of D̄."""
    cd, w = _variant(design, which)
    A_K = design.A + design.B @ cd.K
    d = cd.disturbance_bound
    np.testing.assert_allclose(cd.W_compensated, w + np.abs(design.B) @ d)
    invariant, margin = is_robust_positively_invariant(A_K, cd.W_compensated, cd.Phi, tol=1e-12)
    assert invariant, margin
    rng = np.random.default_rng(3)
    G = cd.rpi.zonotope.generators
    points = (G @ rng.choice([-1.0, 1.0], (G.shape[1], 300))).T  # vertices of the zonotope
    tol = 1e-12 * float(np.max(np.abs(cd.Phi.h)))
    assert cd.Phi.contains_all(points, tol=tol)
    for w_vertex in itertools.product(*[(-v, v) for v in w]):
        for d_vertex in itertools.product(*[(-v, v) for v in d]):
            moved = points @ A_K.T + np.asarray(w_vertex) - design.B @ np.asarray(d_vertex)
            assert cd.Phi.contains_all(moved, tol=tol)


def test_tightened_sets_leave_room_for_the_tube_and_the_estimate(design):
    """X̄ ⊕ Φ ⊆ X and Ū ⊕ KΦ ⊕ D̄ ⊆ U, row by row by LP over X̄ and Ū."""
    cd = design.compensated
    KPhi = cd.rpi.zonotope.linear_map(cd.K)
    for row, bound in zip(design.X.H, design.X.h):
        status, value, _ = maximize_linear(row, cd.Xbar.H, cd.Xbar.h)
        assert status == "optimal" and value + cd.rpi.zonotope.support(row) <= bound + 1e-9
    for row, bound in zip(design.U.H, design.U.h):
        status, value, _ = maximize_linear(row, cd.Ubar.H, cd.Ubar.h)
        used = value + KPhi.support(row) + np.abs(row) @ cd.disturbance_bound
        assert status == "optimal" and used <= bound + 1e-9 * max(1.0, abs(bound))


@pytest.mark.parametrize("which", [0, 1])
def test_terminal_set_is_admissible_and_invariant_for_its_own_gain(design, which):
    cd, _ = _variant(design, which)
    A_aug = augmented_dynamics(design.A, design.B, cd.K_Omega, design.M_x, design.M_u)
    input_map = np.hstack([cd.K_Omega, design.M_u - cd.K_Omega @ design.M_x])
    rows = [(np.hstack([row, np.zeros(2)]), h) for row, h in zip(cd.Xbar.H, cd.Xbar.h)]
    rows += [(row @ input_map, h) for row, h in zip(cd.Ubar.H, cd.Ubar.h)]
    for row, bound in rows:
        status, value, _ = maximize_linear(row, cd.Omega.H, cd.Omega.h)
        assert status == "optimal" and value <= bound + 1e-9 * max(1.0, abs(bound))
    invariant, margin = is_invariant_for_tracking(A_aug, cd.Omega, tol=1e-9)
    assert invariant, margin


def test_default_reference_fits_the_variants_sets(design):
    cd = design.compensated
    samples = np.array([SinusoidalReference().sample(t) for t in np.linspace(0.0, 2.0, 401)])
    assert cd.Xbar.contains_all(samples[:, :4], tol=0.0)
    assert cd.Ubar.contains_all(samples[:, 4:], tol=0.0)
    steady = np.hstack([samples[:, :2], np.zeros((len(samples), 2)), samples[:, :2]])
    assert cd.Omega.contains_all(steady, tol=0.0)


def test_disturbance_bound_must_be_positive():
    for bad in ([0.0, 2.0], [-1.0, -1.0], [2.0], "2"):
        with pytest.raises(DesignError, match=r"'compensated\.disturbance_bound'.*B D the tube absorbs"):
            load_design_config(overrides={"compensated.disturbance_bound": bad})


def test_a_terminal_gain_that_does_not_stabilise_is_refused(design):
    config = load_design_config(overrides={"compensated.K_Omega": [100.0, 1.0]}).compensated
    with pytest.raises(DesignError, match=r"'compensated\.K_Omega'.*not Schur stable.*Omega"):
        compensated_design(*_arguments(design, config))
    with pytest.raises(DesignError, match=r"'compensated\.K_Omega' must be"):
        load_design_config(overrides={"compensated.K_Omega": [1.0]})


def test_weights_that_leave_ubar_empty_name_the_parameter_and_the_set(design):
    stiff = dataclasses.replace(design.config.compensated, Q=(1e9, 1e9, 1.0, 1.0))  # K Phi ~ 355 m/s^2
    with pytest.raises(DesignError, match=r"compensated.*compensated\.Q.*Ubar = U - \(K Phi \+ D\) is empty"):
        compensated_design(*_arguments(design, stiff))


def test_a_given_terminal_gain_is_used(design):
    config = load_design_config(overrides={"compensated.K_Omega": [-276.2, -25.08]}).compensated
    _, K_Omega, _ = terminal_and_tube_gains(design.A, design.B, config)
    np.testing.assert_array_equal(K_Omega[0], [-276.2, 0.0, -25.08, 0.0])
    np.testing.assert_array_equal(K_Omega[1], [0.0, -276.2, 0.0, -25.08])
