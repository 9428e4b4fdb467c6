"""Native vs pythonfmu FMUs, step by step through FMI, on inputs recorded from a closed loop.

Both kinds of a block are instantiated with the same parameters and fed the same inputs at
every communication point of a closed-loop run (the paper's 6 s RMPC-T run for the plant,
the reference and the estimator; the CTC runs for Ctc, under Gauss-Seidel at 10 ms and in
the Jacobi-ready configuration at 1 ms with its 2 ms loop delay), faults injected on top;
every output is compared after every step, and must be equal bit for bit (but the wall-time
diagnostic), and a failed step must fail at the same step. The Python slaves are the
reference the C implementation is held to.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmus.runtime.reference import preview_names
from orchestrator.fmu import FMUError
from orchestrator.scenario import model_description
from robot_cosim.system import default_scenario, read_scenario
from tests.conftest import fmu_instance

TS = 0.01


def outputs_of(fmu) -> list[str]:
    """The output names of ``fmu``: its Real ones, then its Integer ones (the order of :func:`replay`)."""
    outputs = [v for v in model_description(fmu).modelVariables if v.causality == "output"]
    return [v.name for v in outputs if v.type == "Real"] + [v.name for v in outputs if v.type == "Integer"]


def replay(fmu_dir, model, tmp_path, parameters, inputs: dict[str, np.ndarray], name: str,
           step: float = TS) -> np.ndarray:
    """Outputs after initialisation and after every step of ``inputs`` (a column per input).

    Real and Integer outputs, in declaration order (:func:`outputs_of`). A step that fails
    ends the replay: the last row holds the outputs after it and a last column, the failed
    step's index (-1 if none).
    """
    md = model_description(fmu_dir / f"{model}.fmu")
    reals = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    integers = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Integer"]
    steps = len(next(iter(inputs.values()))) if inputs else 600
    failed = -1
    with fmu_instance(fmu_dir, model, tmp_path, parameters, name=name) as inst:
        def outputs():
            return inst.get_real(reals) + [float(v) for v in (inst.get_integer(integers) if integers else [])]
        rows = [outputs()]
        for k in range(steps):
            if inputs:
                inst.set_real(list(inputs), [float(column[k]) for column in inputs.values()])
            try:
                inst.do_step(k * step, step)
            except FMUError:
                failed = k
                rows.append(outputs())
                break
            rows.append(outputs())
    return np.column_stack([np.array(rows), np.full(len(rows), float(failed))])


def paper_parameters(fmu_dir, component):
    return dict(read_scenario(default_scenario(), fmu_dir).components[component].parameters)


def test_plant_is_bit_for_bit_over_the_paper_run(project_fmus, native_fmus, closed_loop, tmp_path):
    torques = {"tau1": closed_loop.column("controller.tau1"), "tau2": closed_loop.column("controller.tau2")}
    assert len(torques["tau1"]) >= 600 and np.ptp(torques["tau1"]) > 1.0, "the recorded torques barely move"
    parameters = paper_parameters(project_fmus, "plant")
    python = replay(project_fmus, "Plant5R", tmp_path, parameters, torques, "python")
    native = replay(native_fmus, "Plant5R", tmp_path, parameters, torques, "native")
    assert np.ptp(python[:, outputs_of(project_fmus / "Plant5R.fmu").index("x")]) > 0.4
    np.testing.assert_array_equal(native, python)


@pytest.mark.parametrize("substeps", [1, 4])
def test_plant_substeps_agree(project_fmus, native_fmus, closed_loop, tmp_path, substeps):
    torques = {"tau1": closed_loop.column("controller.tau1")[:200], "tau2": closed_loop.column("controller.tau2")[:200]}
    parameters = {**paper_parameters(project_fmus, "plant"), "substeps": substeps}
    python = replay(project_fmus, "Plant5R", tmp_path, parameters, torques, f"python{substeps}")
    native = replay(native_fmus, "Plant5R", tmp_path, parameters, torques, f"native{substeps}")
    np.testing.assert_array_equal(native, python)


@pytest.mark.parametrize("lead", [0.0, 0.002, 0.013])
def test_reference_is_exact(project_fmus, native_fmus, tmp_path, lead):
    parameters = {**paper_parameters(project_fmus, "reference"), "preview_lead": lead}
    python = replay(project_fmus, "Reference", tmp_path, parameters, {}, f"python{lead}")
    native = replay(native_fmus, "Reference", tmp_path, parameters, {}, f"native{lead}")
    assert np.ptp(python[:, 0]) > 0.4
    np.testing.assert_array_equal(native, python)


def test_reference_without_ramp_and_other_figure_is_exact(project_fmus, native_fmus, tmp_path):
    parameters = {"amplitude_x": 0.1, "amplitude_y": 0.05, "frequency_x": 0.5, "frequency_y": 3.0,
                  "phase_x": 0.3, "phase_y": -1.0, "ramp_time": 0.0, "preview_step": 0.002}
    python = replay(project_fmus, "Reference", tmp_path, parameters, {}, "python")
    native = replay(native_fmus, "Reference", tmp_path, parameters, {}, "native")
    np.testing.assert_array_equal(native, python)


JOINTS = ("q1", "q2", "dq1", "dq2")


def joint_inputs(run, rows: slice = slice(None)) -> dict[str, np.ndarray]:
    """The estimator's inputs as the plant sent them in ``run``."""
    return {name: run.column(f"plant.{name}")[rows] for name in JOINTS}


def assert_estimators_agree(python: np.ndarray, native: np.ndarray, names: list[str]) -> None:
    """Every output equal bit for bit after every step, and the failed step the same."""
    assert python.shape == native.shape, (python.shape, native.shape)
    differ = [n for i, n in enumerate(names + ["failed step"]) if not np.array_equal(native[:, i], python[:, i])]
    assert not differ, differ


ESTIMATOR_CASES = {
    "paper": {},
    "encoder 2^14": {"counts_per_revolution": 16384},
    "stuck joint 2": {"counts_per_revolution": 65536, "fault_joint": 2, "fault_stuck_after": 2.37},
    "jump": {"fault_jump_at": 1.5, "fault_jump_size": 0.004},
    "noise": {"counts_per_revolution": 16384, "fault_noise_after": 3.0, "fault_noise_std": 0.002,
              "fault_noise_seed": 11},
    "lost every 7th": {"fault_drop_every": 7},
    "monitor off, lost": {"monitor": 0, "fault_drop_every": 5, "counts_per_revolution": 4096},
    "monitor off, stuck": {"monitor": 0, "fault_stuck_after": 1.0},
}


@pytest.mark.parametrize("case", list(ESTIMATOR_CASES))
def test_estimator_is_bit_for_bit_over_the_paper_run(project_fmus, native_fmus, closed_loop, tmp_path, case):
    parameters = {**paper_parameters(project_fmus, "estimator"), **ESTIMATOR_CASES[case]}
    inputs = joint_inputs(closed_loop)
    python = replay(project_fmus, "TcpEstimator", tmp_path, parameters, inputs, "python")
    native = replay(native_fmus, "TcpEstimator", tmp_path, parameters, inputs, "native")
    names = outputs_of(project_fmus / "TcpEstimator.fmu")
    assert python[-1, -1] == -1 and len(python) == 601  # the whole run
    assert_estimators_agree(python, native, names)
    code = python[:, names.index("fault_code")]
    if case.startswith(("stuck", "jump", "noise", "lost")):
        assert code[-1] > 0, "the fault was never detected: nothing of the monitor is compared"
    elif case in ("paper", "encoder 2^14"):
        assert np.all(code == 0)


def non_finite(inputs: dict[str, np.ndarray], name: str, rows: list[int], value: float) -> dict[str, np.ndarray]:
    changed = {n: column.copy() for n, column in inputs.items()}
    changed[name][rows] = value
    return changed


@pytest.mark.parametrize("case", ["nan rate", "inf reading", "both of a joint", "rate after reading"])
def test_estimator_with_non_finite_measurements_agrees(project_fmus, native_fmus, closed_loop, tmp_path, case):
    inputs = joint_inputs(closed_loop, slice(0, 300))
    inputs = {"nan rate": lambda: non_finite(inputs, "dq1", [100, 101, 150], np.nan),
              "inf reading": lambda: non_finite(inputs, "q2", [120], np.inf),
              "both of a joint": lambda: non_finite(non_finite(inputs, "q1", [90], np.nan), "dq1", [90], np.nan),
              "rate after reading": lambda: non_finite(non_finite(inputs, "q1", [80], np.nan), "dq1", [95], np.nan),
              }[case]()
    parameters = paper_parameters(project_fmus, "estimator")
    python = replay(project_fmus, "TcpEstimator", tmp_path, parameters, inputs, "python")
    native = replay(native_fmus, "TcpEstimator", tmp_path, parameters, inputs, "native")
    names = outputs_of(project_fmus / "TcpEstimator.fmu")
    assert_estimators_agree(python, native, names)
    failed = {"both of a joint": 90, "rate after reading": 95}.get(case, -1)  # nothing left to carry it on with
    assert python[-1, -1] == failed
    if failed < 0:
        assert python[-1, names.index("fault_code")] == 2  # non-finite, detected and carried on


@pytest.fixture(scope="module")
def jacobi_loop(project_fmus):
    """The first second of the Jacobi-ready RMPC-T run: 1 ms steps, the estimator sampling every 10 ms."""
    from orchestrator.master import simulate

    scenario = read_scenario(default_scenario(), project_fmus, stop_time=1.0, master="jacobi")
    assert scenario.step_size == 0.001
    return simulate(scenario, variant="rmpct")


@pytest.mark.parametrize("faults", [{}, {"fault_stuck_after": 0.437, "fault_joint": 1}])
def test_estimator_between_its_samples_agrees(project_fmus, native_fmus, jacobi_loop, tmp_path, faults):
    """The rates of the communication points between two readings (the monitor's composite trapezoid)."""
    parameters = {**paper_parameters(project_fmus, "estimator"), **faults}
    inputs = joint_inputs(jacobi_loop)
    python = replay(project_fmus, "TcpEstimator", tmp_path, parameters, inputs, "python", step=0.001)
    native = replay(native_fmus, "TcpEstimator", tmp_path, parameters, inputs, "native", step=0.001)
    names = outputs_of(project_fmus / "TcpEstimator.fmu")
    assert len(python) == 1001 and python[-1, -1] == -1
    assert_estimators_agree(python, native, names)
    assert python[-1, names.index("fault_code")] == (1 if faults else 0)


def test_estimator_refuses_a_step_across_its_sample_instant_like_the_python_one(project_fmus, native_fmus,
                                                                                closed_loop, tmp_path):
    inputs = joint_inputs(closed_loop, slice(0, 5))
    python = replay(project_fmus, "TcpEstimator", tmp_path, {}, inputs, "python", step=0.015)
    native = replay(native_fmus, "TcpEstimator", tmp_path, {}, inputs, "native", step=0.015)
    assert python[-1, -1] == native[-1, -1] == 0  # the first step, 15 ms from 0, passes the instant at 10 ms


# ---- Ctc: the controllers' shared part (sampling, delay prediction, stop, linearisation) and the law

CONTROLLER_INPUTS = ("x_hat", "y_hat", "vx_hat", "vy_hat", *preview_names(), "fault_time")


@pytest.fixture(scope="module")
def ctc_loops(project_fmus):
    """The paper's CTC run (10 ms, Gauss-Seidel) and the first 2 s of its Jacobi-ready run (1 ms, 2 ms delay)."""
    from orchestrator.master import simulate

    paper = read_scenario(default_scenario(), project_fmus)
    jacobi = read_scenario(default_scenario(), project_fmus, stop_time=2.0, master="jacobi")
    return {"paper": (paper, simulate(paper, variant="ctc", record_inputs=True)),
            "jacobi": (jacobi, simulate(jacobi, variant="ctc", record_inputs=True))}


def controller_inputs_of(run) -> dict[str, np.ndarray]:
    return {name: run.column(f"controller.{name}").copy() for name in CONTROLLER_INPUTS}


def assert_controllers_agree(python: np.ndarray, native: np.ndarray, names: list[str]) -> None:
    """Every output but the wall time equal bit for bit after every step, and the failed step the same."""
    assert python.shape == native.shape, (python.shape, native.shape)
    differ = [n for i, n in enumerate(names + ["failed step"])
              if n not in ("compute_time", "solve_time") and not np.array_equal(native[:, i], python[:, i])]
    assert not differ, differ


CTC_CASES = {
    "paper": ("paper", "ctc", {}, None),
    "no feedforward": ("paper", "ctc-nff", {}, None),
    "saturated": ("paper", "ctc", {"tau_max": 0.6}, None),
    "stop and hold": ("paper", "ctc", {}, (2.37, 2.36)),
    "broken fault signal": ("paper", "ctc", {"hold_after": 0.05}, (4.2, np.nan)),
    "jacobi-ready": ("jacobi", "ctc", {}, None),
    "jacobi-ready stop": ("jacobi", "ctc", {}, (1.303, 1.3)),
}


@pytest.mark.parametrize("case", list(CTC_CASES))
def test_ctc_is_bit_for_bit_on_a_closed_loop_s_inputs(project_fmus, native_fmus, ctc_loops, tmp_path, case):
    which, variant, overrides, fault = CTC_CASES[case]
    scenario, run = ctc_loops[which]
    parameters = {**scenario.with_variant(variant).components["controller"].parameters, **overrides}
    inputs = controller_inputs_of(run)
    if fault is not None:  # the estimator reports a fault from then on
        since, value = fault
        inputs["fault_time"][run.time >= since - 1e-9] = value
    step = scenario.step_size
    python = replay(project_fmus, "Ctc", tmp_path, parameters, inputs, "python", step=step)
    native = replay(native_fmus, "Ctc", tmp_path, parameters, inputs, "native", step=step)
    names = outputs_of(project_fmus / "Ctc.fmu")
    assert python[-1, -1] == -1 and len(python) == len(run.time) + 1, "the replay did not run to the end"
    assert_controllers_agree(python, native, names)
    column = {n: python[:, i] for i, n in enumerate(names)}
    if fault is not None:
        assert set(column["stopping"]) == {0, 1, 2}, "the stop did not reach the hold: not all of it is compared"
    if case == "saturated":
        assert column["saturation_count"][-1] > 10
    if which == "jacobi":
        assert column["loop_delay"][-1] == pytest.approx(0.002)
        assert np.any(column["x_pred"][1:] != inputs["x_hat"]), "no prediction over the delay"


@pytest.mark.parametrize("parameters, words", [
    ({"actuation_delay": 0.005}, ["the loop delay 5 ms (measurement_delay + actuation_delay) has no design"]),
    ({"sample_period": 0.02}, ["sample_period = 0.02 s differs from the design's Ts = 0.01 s"]),
    ({"model_l1": -0.1}, ["robot parameter l1 must be positive"]),
    ({"stop_kd": 0.0}, ["stop_kd = 0", "must be > 0 (the stop's gains)"]),
    ({"kp": -1.0}, ["CTC gains must be positive"]),
    ({"hold_kp": -1.0}, ["hold_kp = -1", "must be a finite value >= 0"]),
    ({"tau_max": 0.0}, ["tau_max must be positive"]),
])
def test_ctc_refuses_bad_parameters_like_the_python_one(project_fmus, native_fmus, tmp_path, parameters, words):
    for folder in (project_fmus, native_fmus):
        with pytest.raises(FMUError) as info:
            with fmu_instance(folder, "Ctc", tmp_path, parameters, name=folder.name):
                pass
        assert info.value.status >= 3 and all(w in str(info.value) for w in words), str(info.value)


# ---- RmpcT, Rmpc, RmpcTDC: the condensed QP over DAQP's C library

MPC_MODELS = {"rmpct": "RmpcT", "rmpct-nff": "RmpcT", "rmpc": "Rmpc", "rmpct-dc": "RmpcTDC"}
MPC_COUNTS = ("qp_status", "qp_iterations", "infeasible_steps", "sample_count", "stopping", "saturation_count")
#: Per step, native against pythonfmu, relative to the output's largest magnitude over the run.
MPC_TOLERANCE = 1e-9


@pytest.fixture(scope="module")
def mpc_loops(project_fmus):
    """The paper's runs of the three MPCs (10 ms, Gauss-Seidel) and 2 s of the Jacobi-ready RMPC-T+DC (1 ms)."""
    from orchestrator.master import simulate

    paper = read_scenario(default_scenario(), project_fmus)
    jacobi = read_scenario(default_scenario(), project_fmus, stop_time=2.0, master="jacobi")
    loops = {variant: (paper, simulate(paper, variant=variant, record_inputs=True))
             for variant in ("rmpct", "rmpc", "rmpct-dc")}
    loops["jacobi"] = (jacobi, simulate(jacobi, variant="rmpct-dc", record_inputs=True))
    return loops


def cost_scale(project_fmus, model: str, parameters: dict, inputs: dict[str, np.ndarray]) -> float:
    """The largest constant term p'Cp of the QP cost over the inputs' previews.

    ``qp_cost = z'Hz/2 + f'z + p'Cp`` is the small difference of terms of up to 1e9 (the
    weights are 1e6 and more), so it is compared to the size of those terms.
    """
    from fmus.runtime.control.condensed_qp import CondensedTubeMpc
    from fmus.runtime.design_data import compensated, load_design

    design = load_design(project_fmus / "design.json").for_delay(
        parameters.get("measurement_delay", 0.0) + parameters.get("actuation_delay", 0.0))
    design = compensated(design) if model == "RmpcTDC" else design
    qp = CondensedTubeMpc(design, model != "Rmpc", bool(parameters.get("feedforward", 1)))
    previews = np.column_stack([inputs[name] for name in preview_names()]).reshape(-1, 6, qp.horizon + 1)
    return max(float(qp.preview_vector(p) @ qp.C @ qp.preview_vector(p)) for p in previews)


def assert_mpcs_agree(python: np.ndarray, native: np.ndarray, names: list[str], scale: float) -> None:
    """Counts, QP statuses, iterations and the failed step equal; every Real output within
    :data:`MPC_TOLERANCE` of its largest magnitude (the cost: also 1e-15 of ``scale``)."""
    assert python.shape == native.shape, (python.shape, native.shape)
    column = dict(zip(names + ["failed step"], zip(python.T, native.T)))
    differ = [n for n in (*MPC_COUNTS, "failed step") if not np.array_equal(*column[n])]
    assert not differ, differ
    off = {}
    for name, (a, b) in column.items():
        if name in (*MPC_COUNTS, "failed step", "compute_time", "solve_time", "feedforward"):
            continue
        bound = MPC_TOLERANCE * np.max(np.abs(a)) + (1e-15 * scale if name == "qp_cost" else 0.0)
        if np.max(np.abs(b - a)) > bound:
            off[name] = float(np.max(np.abs(b - a)))
    assert not off, off


MPC_CASES = {
    "rmpct": ("rmpct", "rmpct", {}, None, None),
    "rmpct without feedforward": ("rmpct", "rmpct-nff", {"feedforward": 0}, None, None),
    "rmpc": ("rmpc", "rmpc", {}, None, None),
    "rmpct-dc": ("rmpct-dc", "rmpct-dc", {}, None, None),
    "rmpct stop and hold": ("rmpct", "rmpct", {}, (2.37, 2.36), None),
    "rmpct-dc stop and hold": ("rmpct-dc", "rmpct-dc", {}, (3.1, 3.09), None),
    "rmpct-dc infeasible": ("rmpct-dc", "rmpct-dc", {}, None, [0, 150, 151, 152, 400]),
    "rmpc infeasible": ("rmpc", "rmpc", {}, None, [0, 1, 220, 221]),
    "rmpct-dc jacobi-ready": ("jacobi", "rmpct-dc", {}, None, None),
}


@pytest.mark.parametrize("case", list(MPC_CASES))
def test_mpcs_agree_on_a_closed_loop_s_inputs(project_fmus, native_fmus, mpc_loops, tmp_path, case):
    which, variant, overrides, fault, displaced = MPC_CASES[case]
    scenario, run = mpc_loops[which]
    model = MPC_MODELS[variant]
    parameters = {**scenario.with_variant(which if which != "jacobi" else variant).components["controller"].parameters,
                  **overrides}
    inputs = controller_inputs_of(run)
    if fault is not None:
        since, value = fault
        inputs["fault_time"][run.time >= since - 1e-9] = value
    if displaced is not None:  # a speed estimate far outside X: no x(0) with x_hat - x(0) in Phi, the QP fails
        inputs["vx_hat"][displaced] += 20.0
    step = scenario.step_size
    python = replay(project_fmus, model, tmp_path, parameters, inputs, "python", step=step)
    native = replay(native_fmus, model, tmp_path, parameters, inputs, "native", step=step)
    names = outputs_of(project_fmus / f"{model}.fmu")
    assert python[-1, -1] == -1 and len(python) == len(run.time) + 1, "the replay did not run to the end"
    assert_mpcs_agree(python, native, names, cost_scale(project_fmus, model, parameters, inputs))
    column = {n: python[:, i] for i, n in enumerate(names)}
    assert np.sum(column["qp_iterations"] > 1) >= 3, "the working set never changed: little of DAQP is compared"
    if displaced is not None:
        statuses = set(column["qp_status"])
        assert {-2, -1} <= statuses and column["infeasible_steps"][-1] == len(displaced), statuses
    else:
        assert column["infeasible_steps"][-1] == 0
    if fault is not None:
        assert set(column["stopping"]) == {0, 1, 2}, "the stop did not reach the hold: not all of it is compared"
    if which == "jacobi":
        assert column["loop_delay"][-1] == pytest.approx(0.002)
    if model == "RmpcTDC":
        assert np.max(np.abs(column["dhat_x"])) > 0.01, "no disturbance estimate to compare"
