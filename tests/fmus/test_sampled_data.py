"""The sampled-data blocks through FMI: sample instants, hold, delay prediction, lead, ModelStructure.

The estimator and the controllers compute on their sample instants only (the design's Ts)
and hold their outputs in between, so any communication step that divides Ts runs the same
loop; the controllers act on the state predicted over their loop delay; the reference leads
its preview. Each FMU is driven the way another tool drives it.
"""

import math

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.runtime.control.delay import DelayPrediction
from fmus.runtime.design_data import load_design
from fmus.runtime.reference import SinusoidalReference
from fmus.runtime.robot import IDENTIFIED, REAL, inverse_kinematics, joint_rates
from orchestrator.fmu import FMUError
from tests.conftest import fmu_instance

H = 0.001  # the communication step of the Jacobi-ready configuration
JOINTS = ["q1", "q2", "dq1", "dq2"]
ESTIMATE = ["x_hat", "y_hat", "vx_hat", "vy_hat"]
PREDICTED = ["x_pred", "y_pred", "vx_pred", "vy_pred"]


def joints_at(t: float) -> list[float]:
    """Encoder readings of the real robot moving at 0.5 m/s along x from (0, 0.95)."""
    x, y, vx, vy = 0.5 * t, 0.95, 0.5, 0.0
    q = inverse_kinematics(REAL, x, y)
    return [*q, *joint_rates(REAL, x, y, vx, vy, *q)]


def test_the_estimator_computes_on_its_sample_instants_and_holds_in_between(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path) as est:
        changed = []
        previous = est.get_real(ESTIMATE)
        for k in range(35):
            est.set_real(JOINTS, joints_at(k * H))
            est.do_step(k * H, H)
            now = est.get_real(ESTIMATE)
            if now != previous:
                changed.append(k)
            previous = now
        assert changed == [0, 10, 20, 30]
        assert est.get_integer(["fault_code"]) == [0]  # 10 ms between readings, as the monitor expects


def test_a_step_that_passes_a_sample_instant_is_refused_naming_it(fmus_of_each_kind, tmp_path):
    with fmu_instance(fmus_of_each_kind, "TcpEstimator", tmp_path) as est:
        est.set_real(JOINTS, joints_at(0.0))
        est.do_step(0.0, 0.004)
        est.do_step(0.004, 0.004)  # ends on 0.008: no instant inside
        with pytest.raises(FMUError, match=r"passes the sample instant 0\.01 s.*divides sample_period = 0\.01"):
            est.do_step(0.008, 0.004)


def _controller(project_fmus, tmp_path, parameters):
    return fmu_instance(project_fmus, "RmpcT", tmp_path, parameters)


def _feed(ctrl, t: float, state) -> None:
    reference = SinusoidalReference(center_x=0.0, center_y=0.95, amplitude_x=0.25, amplitude_y=0.18,
                                    ramp_time=0.5)
    names = [f"{q}_ref_{j}" for q in ("x", "y", "vx", "vy", "ax", "ay") for j in range(4)]
    ctrl.set_real(["x_hat", "y_hat", "vx_hat", "vy_hat", *names], [*state, *reference.preview(t, 0.01, 3)])


def test_the_controller_samples_after_the_estimate_and_acts_on_the_predicted_state(project_fmus, tmp_path):
    design = load_design(project_fmus / "design.json")
    model = IDENTIFIED.with_values(**{k: v for k, v in design.identified.items() if k in IDENTIFIED.as_dict()})
    prediction = DelayPrediction(model, 0.01, H, H)
    with _controller(project_fmus, tmp_path, {"measurement_delay": H, "actuation_delay": H}) as ctrl:
        assert ctrl.get_real(["loop_delay"]) == [2 * H]
        samples = []
        for k in range(25):
            t = k * H
            state = (0.01 * math.sin(t), 0.95, 0.3, -0.2)
            _feed(ctrl, t, state)
            count_before = ctrl.get_integer(["sample_count"])[0]
            ctrl.do_step(t, H)
            if ctrl.get_integer(["sample_count"])[0] > count_before:
                samples.append(k)
                expected = prediction.predict(state)
                assert ctrl.get_real(PREDICTED) == pytest.approx(expected, abs=1e-13)
                assert ctrl.get_real(["application_time"]) == pytest.approx([t + H], abs=1e-15)
                prediction.record(*ctrl.get_real(["tau1", "tau2"]))
        assert samples == [1, 11, 21]  # offset by the measurement delay
        assert prediction.history[0] != (0.0, 0.0)  # the second and third samples carried a sent torque


def test_without_delay_the_controller_acts_on_the_estimate_itself(project_fmus, tmp_path):
    with _controller(project_fmus, tmp_path, {}) as ctrl:
        state = (0.01, 0.95, 0.3, -0.2)
        _feed(ctrl, 0.0, state)
        ctrl.do_step(0.0, 0.01)
        assert ctrl.get_real(PREDICTED) == list(state) and ctrl.get_real(["loop_delay"]) == [0.0]


@pytest.mark.parametrize("parameters, words", [
    ({"measurement_delay": 0.003}, r"loop delay 3 ms .*no design: design\.json is made for 0 ms, 2 ms"),
    ({"actuation_delay": -0.001}, r"actuation_delay = -0\.001 must be a non-negative time"),
    ({"sample_period": 0.005}, r"sample_period = 0\.005 s differs from the design's Ts = 0\.01 s"),
])
def test_a_controller_refuses_a_timing_its_design_was_not_made_for(project_fmus, tmp_path, parameters, words):
    with pytest.raises(FMUError, match=f"fmi2ExitInitializationMode.*{words}"):
        with _controller(project_fmus, tmp_path, parameters):
            pass


def test_the_reference_leads_its_preview(project_fmus, tmp_path):
    with fmu_instance(project_fmus, "Reference", tmp_path, {"preview_lead": 0.002}) as ref:
        ref.do_step(0.5, H)
        x0, t0 = ref.get_real(["x_ref_0", "preview_time"])
    assert t0 == pytest.approx(0.502) and x0 == pytest.approx(SinusoidalReference().sample(0.502)[0], abs=1e-15)


def test_model_structure_lists_what_each_output_depends_on(project_fmus):
    def dependencies(model):
        md = read_model_description(str(project_fmus / f"{model}.fmu"))
        inputs = {v.name for v in md.modelVariables if v.causality == "input"}
        return inputs, {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}

    _, plant = dependencies("Plant5R")
    assert plant and all(deps == set() for deps in plant.values())  # the state: no feedthrough of tau
    inputs, estimator = dependencies("TcpEstimator")
    assert estimator["x_hat"] == set(inputs) == set(JOINTS) and estimator["fault_injected_time"] == set()
    inputs, controller = dependencies("RmpcT")
    assert controller["tau1"] == set(inputs) and len(inputs) == 4 + 24 + 1
    assert controller["loop_delay"] == controller["sample_count"] == set()
    _, reference = dependencies("Reference")
    assert all(deps == set() for deps in reference.values())


def test_gauss_seidel_at_1_ms_computes_every_tenth_step(project_fmus):
    """The whole loop at 1 ms under Gauss-Seidel (no delay): one control sample per 10 steps."""
    import tomllib

    from orchestrator.master import simulate
    from orchestrator.scenario import scenario_from_dict
    from robot_cosim.system import default_scenario

    data = tomllib.loads(default_scenario().read_text())
    data["simulation"].update(step_size=H, stop_time=0.2, fmu_dir=str(project_fmus))
    scenario = scenario_from_dict(data, base_dir=default_scenario().parent)
    result = simulate(scenario.with_variant("rmpct"))
    counts = np.round(result.column("controller.sample_count"))
    steps = np.flatnonzero(np.diff(np.concatenate([[0.0], counts])))
    assert counts[-1] == 20 and list(steps) == list(range(0, 200, 10))
