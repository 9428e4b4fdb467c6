"""Faults and limits, each with the behaviour documented in docs/faults.md.

- sensor faults (TcpEstimator fault injection): the plausibility monitor detects a stuck
  encoder of either joint, a jump, a noisy encoder and a lost measurement; every controller
  brings the robot to a controlled stop inside X within the torque limit, and the run
  completes with the fault in the summary; with the monitor off (the paper's system) a stuck
  encoder drives the robot out of its reach;
- bad fault parameters are refused at initialisation, naming the parameter;
- torque saturation (the controllers' ``tau_max`` below what the reference needs): the
  torque is clipped (``saturation_count`` > 0), never exceeds the limit, the run ends;
- a plant beyond the designed uncertainty (masses and inertias × 1.5 and × 5): the
  realised disturbance leaves W; at × 5 infeasible QPs, tube and X violations are counted.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis import signals as sig
from analysis.faults import REST_SPEED
from analysis.metrics import summarise_run
from fmus.runtime.robot import REAL, inverse_kinematics, joint_rates
from orchestrator.master import CoSimulation, SimulationError
from robot_cosim.campaigns.samples import INERTIA_NAMES, MASS_NAMES, guarantee_checks
from robot_cosim.system import SCENARIO_DIR, read_scenario
from tests.conftest import fmu_instance

from .conftest import paper_scenario

INPUTS = ["q1", "q2", "dq1", "dq2"]
OUTPUTS = ["x_hat", "y_hat", "vx_hat", "vy_hat"]
VARIANTS = ["rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc"]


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


def test_fault_injection_is_off_by_default_and_acts_through_fmi(fmus_of_each_kind, tmp_path):
    raw = {"monitor": 0}  # the injection itself, not what the monitor makes of it
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, raw, name="healthy") as est:
        healthy = _estimates(est)
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, {**raw, "fault_stuck_after": 0.03},
                      name="stuck") as est:
        stuck = _estimates(est)
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, {**raw, "fault_drop_every": 3}, name="drop") as est:
        dropped = _estimates(est)
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, {**raw, "fault_jump_at": 0.03, "fault_joint": 2,
                                                               "fault_jump_size": 0.01}, name="jump") as est:
        jumped = _estimates(est)
    assert np.all(np.diff(healthy[:, 0]) > 0.004)  # x̂ follows the TCP
    np.testing.assert_array_equal(stuck[:3], healthy[:3])  # healthy before 0.03 s
    assert not np.allclose(stuck[4:], healthy[4:], atol=1e-4)  # q1 frozen from t = 0.03 s
    for k in range(8):  # steps 3 and 6 hold the previous estimate, the others are fresh
        np.testing.assert_array_equal(dropped[k], dropped[k - 1] if k in (3, 6) else healthy[k])
    np.testing.assert_array_equal(jumped[:3], healthy[:3])
    assert np.all(np.hypot(*(jumped[3:, :2] - healthy[3:, :2]).T) > 1e-3)  # 0.01 rad on q2: millimetres


@pytest.mark.parametrize("parameter, value", [
    ("fault_stuck_after", -0.5), ("fault_jump_at", -2.0), ("fault_noise_after", float("inf")),
    ("fault_drop_every", 1), ("fault_drop_every", -1), ("fault_joint", 3), ("fault_joint", 0),
    ("fault_noise_std", 0.0), ("fault_jump_size", 0.0), ("monitor_jerk_bound", -1.0), ("monitor", 2)])
def test_estimator_rejects_bad_fault_parameters(fmus_of_each_kind, tmp_path, parameter, value):
    from orchestrator.fmu import FMUError

    with pytest.raises(FMUError, match=parameter):
        with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, {parameter: value}):
            pass


@pytest.mark.parametrize("counts", [0, 2 ** 16])
def test_a_non_finite_reading_is_a_reported_fault_not_an_fmi_error(fmus_of_each_kind, tmp_path, counts):
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path, {"counts_per_revolution": counts}) as est:
        for k in range(3):
            est.set_real(INPUTS, _measurements(k))
            est.do_step(0.01 * k, 0.01)
        est.set_real(INPUTS, [float("nan"), *_measurements(3)[1:]])
        est.do_step(0.03, 0.01)  # succeeds: q1 carried on by its rate
        assert est.get_integer(["fault_code", "fault_joint_detected"]) == [2, 1]
        assert est.get_real(["fault_time"]) == [pytest.approx(0.03)]
        assert all(np.isfinite(est.get_real(OUTPUTS)))
        est.set_real(INPUTS, [float("nan"), _measurements(4)[1], float("nan"), _measurements(4)[3]])
        with pytest.raises(Exception, match="neither its angle"):  # nothing left for joint 1: the step fails
            est.do_step(0.04, 0.01)


@pytest.mark.parametrize("model, parameter, value", [
    ("RmpcT", "stop_deceleration", 0.0), ("Rmpc", "hold_kp", -1.0), ("RmpcTDC", "hold_after", -0.1),
    ("Ctc", "hold_kd", 0.0), ("Ctc", "stop_kp", 0.0), ("Ctc", "stop_kd", -5.0)])
def test_controllers_reject_bad_stop_parameters(project_fmus, tmp_path, model, parameter, value):
    from orchestrator.fmu import FMUError

    with pytest.raises(FMUError, match=parameter):
        with fmu_instance(project_fmus, model, tmp_path, {parameter: value}):
            pass


def _run(project_fmus, design, variant, parameters, stop_time=None, scenario=None):
    """(result, summary, error) of the paper (or another) scenario with ``parameters`` overrides."""
    error = None
    sc = paper_scenario(project_fmus, stop_time) if scenario is None else scenario
    with CoSimulation(sc, variant=variant) as cs:
        for component, values in parameters.items():
            cs.set_parameters(component, values)
        cs.initialise()
        try:
            result = cs.run()
        except SimulationError as exc:
            error, result = exc, exc.result
    summary = summarise_run(result, design, controller=variant, settings={})
    return result, summary, error


def _transient(project_fmus):
    return read_scenario(SCENARIO_DIR / "transient.toml", project_fmus)


# stuck times spread over the run, not on the reference's symmetric points
_STUCK = {"paper": (0.5, 2.37, 4.11, 5.5), "transient": (1.03, 3.31)}


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("scenario", ["paper", "transient"])
def test_stuck_encoder_is_detected_and_the_robot_stopped_inside_X(project_fmus, design, variant, scenario):
    sc = paper_scenario(project_fmus) if scenario == "paper" else _transient(project_fmus)
    worst = {"delay": 0.0, "to_rest": 0.0, "excursion": 0.0}
    for joint in (1, 2):
        for t_fault in _STUCK[scenario]:
            result, summary, error = _run(project_fmus, design, variant,
                                          {"estimator": {"fault_stuck_after": t_fault, "fault_joint": joint}},
                                          scenario=sc)
            f = summary["fault"]
            where = f"{variant} {scenario} joint {joint} stuck at {t_fault} s"
            assert error is None and len(result) == sc.n_steps, where  # the run completes
            assert f["detected"] and f["kind"] == "inconsistent" and f["joint"] == joint, (where, f)
            assert f["injected_time_s"] == pytest.approx(t_fault, abs=0.0051), (where, f)
            assert 0.0 <= f["detection_delay_s"] <= 0.05 + 1e-9, (where, f)
            assert f["stop_time_s"] == pytest.approx(f["detection_time_s"]), (where, f)  # stopped at once
            assert f["time_to_rest_s"] is not None and f["time_to_rest_s"] <= 0.5, (where, f)
            assert f["final_speed"] < REST_SPEED, (where, f)  # and stays at rest
            assert summary["violations"]["state_outside_X"] == 0, (where, summary["violations"])
            assert summary["violations"]["torque_over_limit"] == 0, where
            if summary["mpc"]:
                assert summary["qp_failures"] == 0, where
            worst = {"delay": max(worst["delay"], f["detection_delay_s"]),
                     "to_rest": max(worst["to_rest"], f["time_to_rest_s"]),
                     "excursion": max(worst["excursion"], f["max_excursion_m"])}
    print(f"{variant} {scenario}: stuck encoders detected within {1e3 * worst['delay']:.0f} ms, at rest within "
          f"{1e3 * worst['to_rest']:.0f} ms, travelled at most {1e3 * worst['excursion']:.0f} mm; 0 rows outside X")


@pytest.mark.parametrize("variant", VARIANTS)
def test_under_jacobi_a_stuck_encoder_is_detected_and_the_robot_stopped_inside_X(project_fmus, design, variant):
    """The Jacobi-ready configuration (1 ms steps, the 2 ms loop delay): the same guarantees.

    The monitor takes the rates of the communication points between its 10 ms readings (the
    torque changes 2 ms after each); the controller starts the stop at its first sample after
    the detection, 1 ms later, and the stop acts 1 ms after that.
    """
    sc = paper_scenario(project_fmus, master="jacobi")
    assert sc.step_size == 0.001
    for joint, t_fault in ((1, 0.5), (2, 2.37), (1, 4.11)):
        result, summary, error = _run(project_fmus, design, variant,
                                      {"estimator": {"fault_stuck_after": t_fault, "fault_joint": joint}}, scenario=sc)
        f = summary["fault"]
        where = f"{variant} Jacobi joint {joint} stuck at {t_fault} s"
        assert error is None and len(result) == sc.n_steps, where
        assert f["detected"] and f["kind"] == "inconsistent" and f["joint"] == joint, (where, f)
        assert 0.0 <= f["detection_delay_s"] <= 0.05 + 1e-9, (where, f)
        assert f["stop_time_s"] == pytest.approx(f["detection_time_s"] + 0.002, abs=1e-9), (where, f)
        assert f["time_to_rest_s"] is not None and f["time_to_rest_s"] <= 0.5, (where, f)
        assert f["final_speed"] < REST_SPEED, (where, f)
        assert summary["violations"]["state_outside_X"] == 0 and summary["violations"]["torque_over_limit"] == 0
        if summary["mpc"]:
            assert summary["qp_failures"] == 0, where
    healthy, summary, error = _run(project_fmus, design, variant, {}, scenario=sc)
    assert error is None and not summary["fault"]["detected"], summary["fault"]  # no false alarm


def test_a_stuck_encoder_at_a_turning_point_is_detected_once_observable(project_fmus, design):
    """The hardest case the stuck campaign found: joint 1 frozen as it slows down to turn.

    Each step's motion stays below the monitor's allowance ε = h³J/12 for 60 ms, so no
    reading contradicts its rate; the fault counts as observable once the frozen reading is
    off the true angle by more than ε, and it must be detected within 50 ms of that.
    """
    t_fault = 4.538914871149325
    result, summary, error = _run(project_fmus, design, "rmpct",
                                  {"estimator": {"fault_stuck_after": t_fault, "fault_joint": 1}})
    eps = 0.01 ** 3 * design.monitor_jerk_bound / 12.0
    t, q = result.time, result.column(sig.Q1)
    k0 = int(np.searchsorted(t, t_fault - 1e-9))
    offset = np.abs(q[k0:] - q[k0])
    observable = t[k0 + int(np.argmax(offset > eps))]
    detected = summary["fault"]["detection_time_s"]
    assert error is None and summary["fault"]["joint"] == 1
    assert summary["fault"]["detection_delay_s"] > 0.05  # slower than 50 ms from the injection ...
    assert 0.0 <= detected - observable <= 0.05 + 1e-9, (observable, detected)  # ... not from observability
    assert summary["violations"]["state_outside_X"] == 0


def test_without_the_monitor_a_stuck_encoder_drives_the_robot_out_of_reach(project_fmus, design):
    """The paper's system (no plausibility check): the controllers track a wrong x̂."""
    result, summary, error = _run(project_fmus, design, "rmpct",
                                  {"estimator": {"fault_stuck_after": 1.0, "monitor": 0}})
    assert error is not None and error.component == "plant" and error.function == "fmi2DoStep"
    assert 1.0 < error.time < 2.0 and "out of reach" in str(error)
    assert summary["violations"]["state_outside_X"] > 0 and summary["max_error"] > 0.1
    assert not summary["fault"]["detected"]
    print(f"monitor off: stuck encoder at 1.0 s -> run stopped at t = {error.time:.2f} s; rows outside X "
          f"{summary['violations']['state_outside_X']}, max error {summary['max_error']:.3f} m")


@pytest.mark.parametrize("variant", ["rmpct", "ctc"])
@pytest.mark.parametrize("fault, kind", [
    ({"fault_drop_every": 123}, "lost"),
    ({"fault_jump_at": 2.0, "fault_jump_size": -0.03, "fault_joint": 2}, "inconsistent"),
    ({"fault_noise_after": 3.0, "fault_noise_std": 0.01, "fault_joint": 1}, "inconsistent")])
def test_dropped_jumping_and_noisy_encoders_end_in_a_controlled_stop(project_fmus, design, variant, fault, kind):
    result, summary, error = _run(project_fmus, design, variant, {"estimator": fault})
    f = summary["fault"]
    assert error is None and len(result) == 600
    assert f["detected"] and f["kind"] == kind, f
    assert f["detection_delay_s"] <= 0.05 + 1e-9, f
    assert f["time_to_rest_s"] is not None and f["time_to_rest_s"] <= 0.5, f
    assert summary["violations"]["state_outside_X"] == 0 and summary["violations"]["torque_over_limit"] == 0
    print(f"{variant} {fault}: detected ({kind}) after {1e3 * f['detection_delay_s']:.0f} ms, at rest after "
          f"{1e3 * f['time_to_rest_s']:.0f} ms, stopping distance {1e3 * f['stopping_distance_m']:.0f} mm")


#: Every fault case above on the paper scenario: stuck encoders of both joints at the spread times,
#: a lost measurement, a jump and noise.
_FAULT_CASES = ([{"fault_stuck_after": t, "fault_joint": j} for j in (1, 2) for t in _STUCK["paper"]]
                + [{"fault_drop_every": 123}, {"fault_jump_at": 2.0, "fault_jump_size": -0.03, "fault_joint": 2},
                   {"fault_noise_after": 3.0, "fault_noise_std": 0.01, "fault_joint": 1}])


#: Signals of the MPC loops compared exactly with the native FMUs: the counts and events.
_EXACT_SIGNALS = ("stopping", "qp_status", "qp_iterations", "infeasible_steps", "fault_code", "fault_joint_detected",
                  "fault_time", "stop_time", "sample_count", "saturation_count")


@pytest.mark.parametrize("variant", ["ctc", "ctc-nff", "rmpct", "rmpct-dc"])
def test_with_the_native_fmus_every_fault_run_is_the_same(project_fmus, design, variant):
    """The fault runs with ``fmu_kind="native"`` (every block native) give the pythonfmu runs' detections, stops
    and limits: for the CTCs every signal but the wall time bit for bit; for the MPCs (whose QP data products
    round otherwise, docs/results.md 'Without Python') the same events, counts and QP statuses at every step, the other
    signals and figures within 1e-9 of their magnitude."""
    native = read_scenario(SCENARIO_DIR / "paper.toml", project_fmus, fmu_kind="native")
    assert str(native.components["controller"].fmu).endswith("native/RmpcT.fmu")
    for fault in _FAULT_CASES:
        python_run, python_summary, python_error = _run(project_fmus, design, variant, {"estimator": fault})
        native_run, native_summary, native_error = _run(project_fmus, design, variant, {"estimator": fault},
                                                        scenario=native)
        assert python_error is None and native_error is None, fault
        assert native_summary["fault"]["detected"] and native_summary["violations"] == python_summary["violations"]
        signals = [n for n in python_run.names if not n.endswith(("compute_time", "solve_time"))]
        if variant.startswith("ctc"):
            assert native_summary["fault"] == python_summary["fault"], fault
            differ = [n for n in signals if not np.array_equal(native_run.column(n), python_run.column(n))]
            assert not differ, (fault, differ)
            continue
        for key, value in python_summary["fault"].items():
            other = native_summary["fault"][key]
            if isinstance(value, float) and isinstance(other, float):
                assert other == pytest.approx(value, rel=1e-9, abs=1e-12), (fault, key)
            else:
                assert other == value, (fault, key)
        for name in signals:
            ours, theirs = native_run.column(name), python_run.column(name)
            if name.endswith(_EXACT_SIGNALS):
                assert np.array_equal(ours, theirs), (fault, name)
            else:
                assert np.max(np.abs(ours - theirs)) <= 1e-9 * max(np.max(np.abs(theirs)), 1e-3), (fault, name)


@pytest.mark.parametrize("variant", VARIANTS)
def test_no_false_alarm_on_the_shipped_scenarios(project_fmus, design, variant):
    for sc in (paper_scenario(project_fmus), _transient(project_fmus)):
        result, summary, error = _run(project_fmus, design, variant, {}, scenario=sc)
        assert error is None and not summary["fault"]["detected"], summary["fault"]
        assert summary["fault"]["stop_time_s"] is None
        assert np.all(result.column(sig.STOPPING) == 0)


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
