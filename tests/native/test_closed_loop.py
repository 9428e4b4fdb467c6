"""Closed loops with every block native (``fmu_kind="native"``).

The paper's table does not move: with the native FMUs every printed figure of every
controller is the pythonfmu one. The CTC loops are reproduced bit for bit; the MPC loops
within rounding (their QP data products are summed in another order than numpy's), with the
same QP statuses, iterations and fallbacks at every step. A stuck encoder is still detected
by the native estimator's monitor and ends in a controlled stop inside X, with an MPC and
with CTC.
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
    assert lines[0] == "native FMUs: Ctc, Plant5R, Reference, Rmpc, RmpcT, RmpcTDC, TcpEstimator", lines
    paths = {name: str(c.fmu) for name, c in scenario.components.items()}
    assert paths["plant"].endswith("native/Plant5R.fmu") and paths["reference"].endswith("native/Reference.fmu")
    assert paths["estimator"].endswith("native/TcpEstimator.fmu")
    assert paths["controller"].endswith("native/RmpcT.fmu")


WALL_TIME = ("compute_time", "solve_time")
MPC_COUNTS = ("qp_status", "qp_iterations", "infeasible_steps", "stopping", "saturation_count")


@pytest.fixture(scope="module")
def paper_runs(project_fmus):
    """Every controller of the paper scenario on the pythonfmu FMUs and on the native ones."""
    variants = paper_scenario(project_fmus).variants
    return {kind: {v: simulate(scenario, variant=v) for v in variants}
            for kind, scenario in (("python", paper_scenario(project_fmus)), ("native", native_scenario(project_fmus)))}


def test_the_paper_table_with_native_fmus_is_the_pythonfmu_one(project_fmus, paper_runs):
    """Every printed cell but the wall-time ones (the QP solve times)."""
    from analysis.report import _HEADER, _table_cells
    from fmus.runtime.design_data import load_design

    design = load_design(project_fmus / "design.json")
    tables = {kind: _table_cells({v: summarise_run(run, design, controller=v, settings={}) for v, run in runs.items()})
              for kind, runs in paper_runs.items()}
    wall = [j for j, title in enumerate(_HEADER) if "solve" in title.lower()]
    assert len(wall) == 2 and len(tables["python"]) == 5
    for python, native in zip(tables["python"], tables["native"]):
        assert [c for j, c in enumerate(native) if j not in wall] == [c for j, c in enumerate(python) if j not in wall]


@pytest.mark.parametrize("variant", ["ctc", "ctc-nff"])
def test_the_ctc_loops_are_bit_for_bit(paper_runs, variant):
    python, native = paper_runs["python"][variant], paper_runs["native"][variant]
    differ = [n for n in python.names if n.rsplit(".", 1)[1] not in WALL_TIME
              and not np.array_equal(native.column(n), python.column(n))]
    assert not differ, f"the native loop differs from the pythonfmu loop in {differ}"


@pytest.mark.parametrize("variant", ["rmpct", "rmpc", "rmpct-dc"])
def test_the_mpc_loops_agree_within_rounding(paper_runs, variant):
    """The same QP statuses, iterations and fallbacks at every step; the paths within 1e-12 m."""
    python, native = paper_runs["python"][variant], paper_runs["native"][variant]
    for name in MPC_COUNTS:
        assert np.array_equal(native.column(f"controller.{name}"), python.column(f"controller.{name}")), name
    for name in ("plant.x", "plant.y"):
        assert np.max(np.abs(native.column(name) - python.column(name))) <= 1e-12, name
    tau = np.abs(native.column("controller.tau1") - python.column("controller.tau1"))
    assert np.max(tau) <= 1e-9 * np.max(np.abs(python.column("controller.tau1")))


@pytest.mark.parametrize("variant", ["rmpct", "ctc"])
def test_a_stuck_encoder_with_the_native_blocks_ends_in_a_controlled_stop(project_fmus, variant):
    from analysis.faults import REST_SPEED
    from fmus.runtime.design_data import load_design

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
