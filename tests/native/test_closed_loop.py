"""Closed loops with the native FMUs (``fmu_kind="native"``), the others pythonfmu.

The paper's runs do not move: with the native plant, reference and estimator every signal
of the pythonfmu run is reproduced bit for bit, with RMPC-T (its controller pythonfmu) and
with CTC (every block native). A stuck encoder is still detected by the
native estimator's monitor and ends in a controlled stop inside X, with an MPC and with CTC.
"""

from __future__ import annotations

import numpy as np
import pytest

from analysis.metrics import summarise_run
from orchestrator.master import CoSimulation, simulate
from robot_cosim.system import default_scenario, read_scenario
from tests.system.conftest import paper_scenario


def native_scenario(project_fmus, log=None):
    return read_scenario(default_scenario(), project_fmus, log=log, fmu_kind="native")


def test_native_components_are_named_in_the_log(project_fmus):
    lines = []
    scenario = native_scenario(project_fmus, lines.append)
    assert lines[0] == ("native FMUs: Ctc, Plant5R, Reference, TcpEstimator; "
                        "pythonfmu (no native build): Rmpc, RmpcT, RmpcTDC"), lines
    paths = {name: str(c.fmu) for name, c in scenario.components.items()}
    assert paths["plant"].endswith("native/Plant5R.fmu") and paths["reference"].endswith("native/Reference.fmu")
    assert paths["estimator"].endswith("native/TcpEstimator.fmu")
    assert not paths["controller"].endswith("native/RmpcT.fmu")


@pytest.mark.parametrize("variant", ["rmpct", "ctc"])
def test_paper_figures_with_native_fmus_equal_the_pythonfmu_ones(project_fmus, closed_loop, variant):
    """RMPC-T with its controller pythonfmu and the other blocks native; CTC all native."""
    from fmus.runtime.control.design_data import load_design

    design = load_design(project_fmus / "design.json")
    python = closed_loop if variant == "rmpct" else simulate(paper_scenario(project_fmus), variant=variant)
    native = simulate(native_scenario(project_fmus), variant=variant)
    figures = [summarise_run(run, design, controller=variant, settings={}) for run in (python, native)]
    for key in ("mse", "mse_estimated", "max_error", "violations"):
        assert figures[1][key] == figures[0][key], key
    wall = ("compute_time", "solve_time")
    differ = [n for n in python.names if n.rsplit(".", 1)[1] not in wall
              and not np.array_equal(native.column(n), python.column(n))]
    assert not differ, f"the native loop differs from the pythonfmu loop in {differ}"


@pytest.mark.parametrize("variant", ["rmpct", "ctc"])
def test_a_stuck_encoder_with_the_native_blocks_ends_in_a_controlled_stop(project_fmus, variant):
    from analysis.faults import REST_SPEED
    from fmus.runtime.control.design_data import load_design

    scenario = native_scenario(project_fmus)
    assert scenario.n_steps == paper_scenario(project_fmus).n_steps
    with CoSimulation(scenario, variant=variant) as cs:
        cs.set_parameters("estimator", {"fault_stuck_after": 2.37, "fault_joint": 1})
        cs.initialise()
        result = cs.run()
    summary = summarise_run(result, load_design(project_fmus / "design.json"), controller=variant, settings={})
    fault = summary["fault"]
    assert len(result) == scenario.n_steps and fault["detected"] and fault["joint"] == 1, fault
    assert fault["time_to_rest_s"] is not None and fault["time_to_rest_s"] <= 0.5 and fault["final_speed"] < REST_SPEED
    assert summary["violations"]["state_outside_X"] == 0 and summary["violations"]["torque_over_limit"] == 0
