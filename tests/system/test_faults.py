"""Faults and limits, each with the behaviour documented in docs/faults.md.

- a stuck encoder (TcpEstimator ``fault_stuck_after``): not detected by the controllers;
  the true TCP runs away while x̂ looks fine, and the plant stops the run at the edge of its
  reach (SimulationError naming the plant and the time; the partial result is summarised);
- a dropped sample (``fault_drop_every``): the estimate is held one step; the realised
  disturbance leaves W (outside the design), the MPC runs stay feasible and in X;
- torque saturation (the controllers' ``tau_max`` below what the reference needs): the
  torque is clipped (``saturation_count`` > 0), never exceeds the limit, the run ends;
- a plant beyond the designed uncertainty (masses and inertias × 1.5 and × 5): the
  realised disturbance leaves W; at × 5 infeasible QPs, tube and X violations are counted.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis import signals as sig
from analysis.metrics import summarise_run
from fmus.runtime.robot import REAL, inverse_kinematics, joint_rates
from orchestrator.master import CoSimulation, SimulationError
from robot_cosim.campaign import INERTIA_NAMES, MASS_NAMES, guarantee_checks
from tests.conftest import fmu_instance

from .conftest import paper_scenario

INPUTS = ["q1", "q2", "dq1", "dq2"]
OUTPUTS = ["x_hat", "y_hat", "vx_hat", "vy_hat"]


def _measurements(k):
    """Joint measurements of a TCP moving along x at 0.5 m/s, at step k."""
    x, y = -0.1 + 0.005 * k, 0.95
    q = inverse_kinematics(REAL, x, y)
    return [*q, *joint_rates(REAL, x, y, 0.5, 0.0, *q)]


def _estimates(inst, steps=8):
    out = []
    for k in range(steps):
        inst.set_real(INPUTS, _measurements(k))
        inst.do_step(0.01 * k, 0.01)
        out.append(inst.get_real(OUTPUTS))
    return np.array(out)


def test_estimator_faults_are_off_by_default_and_act_through_fmi(project_fmus, tmp_path):
    with fmu_instance(project_fmus, "TcpEstimator", tmp_path, name="healthy") as est:
        healthy = _estimates(est)
    with fmu_instance(project_fmus, "TcpEstimator", tmp_path, {"fault_stuck_after": 0.03}, name="stuck") as est:
        stuck = _estimates(est)
    with fmu_instance(project_fmus, "TcpEstimator", tmp_path, {"fault_drop_every": 3}, name="drop") as est:
        dropped = _estimates(est)
    assert np.all(np.diff(healthy[:, 0]) > 0.004)  # x̂ follows the TCP
    np.testing.assert_array_equal(stuck[:3], healthy[:3])  # healthy before 0.03 s
    assert not np.allclose(stuck[4:], healthy[4:], atol=1e-4)  # q1 frozen from t = 0.03 s
    for k in range(8):  # steps 3 and 6 hold the previous estimate, the others are fresh
        np.testing.assert_array_equal(dropped[k], dropped[k - 1] if k in (3, 6) else healthy[k])


def test_estimator_rejects_bad_fault_parameters(project_fmus, tmp_path):
    from orchestrator.fmu import FMUError

    with pytest.raises(FMUError, match="fault_drop_every"):
        with fmu_instance(project_fmus, "TcpEstimator", tmp_path, {"fault_drop_every": -1}):
            pass


def _run(project_fmus, design, variant, parameters, stop_time=None):
    """(result, summary, error) of the paper scenario with ``parameters`` overrides."""
    error = None
    with CoSimulation(paper_scenario(project_fmus, stop_time), variant=variant) as cs:
        for component, values in parameters.items():
            cs.set_parameters(component, values)
        cs.initialise()
        try:
            result = cs.run()
        except SimulationError as exc:
            error, result = exc, exc.result
    summary = summarise_run(result, design, controller=variant, settings={})
    return result, summary, error


@pytest.mark.parametrize("variant", ["rmpct", "rmpc"])
def test_stuck_encoder_is_not_detected_and_the_plant_stops_the_run(project_fmus, design, variant):
    result, summary, error = _run(project_fmus, design, variant, {"estimator": {"fault_stuck_after": 1.0}})
    assert error is not None, "the run was expected to stop when the robot leaves its reach"
    assert error.component == "plant" and error.function == "fmi2DoStep"
    assert 1.0 < error.time < 2.0, error.time
    assert "out of reach" in str(error)
    # the controllers keep believing x̂ (nothing flags the frozen q1); the true TCP leaves X
    assert summary["violations"]["state_outside_X"] > 0
    assert summary["max_error"] > 0.1
    print(f"{variant}: stuck encoder at 1.0 s -> run stopped at t = {error.time:.2f} s; rows outside X "
          f"{summary['violations']['state_outside_X']}, max error {summary['max_error']:.3f} m, "
          f"infeasible {summary['infeasible_steps']}")


@pytest.mark.parametrize("variant", ["rmpct", "rmpc"])
def test_dropped_samples_leave_the_design_but_the_mpc_copes(project_fmus, design, variant):
    result, summary, error = _run(project_fmus, design, variant, {"estimator": {"fault_drop_every": 5}})
    checks = guarantee_checks(result, design)
    assert error is None and len(result) == 600
    assert checks["w_gauge_max"] > 1.0  # a stale x̂ is a disturbance the design did not plan for
    assert not checks["within_design"]
    assert summary["violations"]["state_outside_X"] == 0 and summary["violations"]["torque_over_limit"] == 0
    assert summary["infeasible_steps"] == 0 and summary["qp_failures"] == 0
    print(f"{variant}: every 5th sample dropped -> w gauge {checks['w_gauge_max']:.1f}, MSE {summary['mse']:.3g}, "
          f"0 violations, 0 infeasible")


@pytest.mark.parametrize("variant", ["rmpct", "ctc"])
def test_torque_saturation_clips_and_the_run_ends(project_fmus, design, variant):
    tau_max = 25.0  # the paper reference needs about 31 N.m (MPC) and 55 N.m (CTC) at its peaks
    result, summary, error = _run(project_fmus, design, variant, {"controller": {"tau_max": tau_max}})
    taus = np.abs(np.column_stack([result.column(n) for n in sig.TAUS]))
    assert error is None and len(result) == 600
    assert summary["saturation_steps"] > 0
    assert taus.max() <= tau_max + 1e-9
    print(f"{variant}: tau_max {tau_max} N.m -> {summary['saturation_steps']} clipped steps, MSE {summary['mse']:.3g}, "
          f"rows outside X {summary['violations']['state_outside_X']}, infeasible {summary['infeasible_steps']}")


def test_torque_far_too_low_is_counted_not_hidden(project_fmus, design):
    """RMPC at 15 N.m: the clipped torque cannot follow; infeasible QPs and X violations are counted."""
    result, summary, error = _run(project_fmus, design, "rmpc", {"controller": {"tau_max": 15.0}})
    status = result.column(sig.QP_STATUS)
    assert summary["saturation_steps"] > 0
    assert summary["infeasible_steps"] > 0
    assert summary["qp_failures"] == int(np.count_nonzero(np.round(status) != sig.QP_SOLVED))
    assert summary["violations"]["state_outside_X"] > 0
    print(f"rmpc at 15 N.m: {'stopped: ' + str(error)[:80] if error else 'ran to the end'}; clipped "
          f"{summary['saturation_steps']}, infeasible {summary['infeasible_steps']}, rows outside X "
          f"{summary['violations']['state_outside_X']}")


def _scaled_plant(factor):
    real = REAL.as_dict()
    return {"plant": {n: real[n] * factor for n in (*MASS_NAMES, *INERTIA_NAMES)}}


@pytest.mark.parametrize("variant", ["rmpct", "rmpc"])
def test_plant_beyond_the_designed_uncertainty(project_fmus, design, variant):
    # × 1.5: the realised disturbance leaves W (the guarantee's hypothesis fails) ...
    r15, s15, e15 = _run(project_fmus, design, variant, _scaled_plant(1.5))
    c15 = guarantee_checks(r15, design)
    assert e15 is None and c15["w_gauge_max"] > 1.0 and c15["w_outside_W"] > 0
    # ... × 5: and the consequences are counted
    r5, s5, e5 = _run(project_fmus, design, variant, _scaled_plant(5.0))
    c5 = guarantee_checks(r5, design)
    status = r5.column(sig.QP_STATUS)
    assert s5["infeasible_steps"] > 0
    assert s5["qp_failures"] == int(np.count_nonzero(np.round(status) != sig.QP_SOLVED)) > 0
    assert s5["tube_violations"] > 0 and s5["violations"]["state_outside_X"] > 0
    assert c5["w_gauge_max"] > c15["w_gauge_max"]
    print(f"{variant}: masses x1.5 -> w gauge {c15['w_gauge_max']:.2f}, rows outside X "
          f"{s15['violations']['state_outside_X']}, infeasible {s15['infeasible_steps']}; x5 -> w gauge "
          f"{c5['w_gauge_max']:.1f}, infeasible {s5['infeasible_steps']}, tube {s5['tube_violations']}, "
          f"outside X {s5['violations']['state_outside_X']}" + (f", stopped: {e5}" if e5 else ""))
