"""The loop's timing for a master (robot_cosim.loop_timing): steps, delays and the preview's lead."""

import copy
import tomllib

import pytest

from robot_cosim.errors import CommandError
from robot_cosim.loop_timing import configure_loop, divides, loop_delay_of
from robot_cosim.system import default_scenario

PAPER = tomllib.loads(default_scenario().read_text())


def _configured(project_fmus, force=False, **simulation):
    data = copy.deepcopy(PAPER)
    data["simulation"].update(simulation)
    configure_loop(data, project_fmus, default_scenario().parent, 0.01, force=force)
    return data


def _timing(data):
    controller = data["components"]["controller"].get("parameters", {})
    reference = data["components"]["reference"]["parameters"]
    return (data["simulation"]["step_size"], controller.get("measurement_delay"), controller.get("actuation_delay"),
            reference.get("preview_lead"))


def test_jacobi_at_the_sample_period_becomes_the_jacobi_ready_configuration(project_fmus):
    data = _configured(project_fmus, master="jacobi")
    assert _timing(data) == (0.001, 0.001, 0.001, 0.002)
    # each variant's controller (its own FMU) gets the same timing, and keeps its own parameters
    for name, variant in data["variants"].items():
        parameters = variant["components"]["controller"]["parameters"]
        assert (parameters["measurement_delay"], parameters["actuation_delay"]) == (0.001, 0.001), name
    assert data["variants"]["ctc"]["components"]["controller"]["parameters"]["kp"] == 10000.0


def test_jacobi_at_a_finer_step_keeps_it_and_delays_by_it(project_fmus):
    assert _timing(_configured(project_fmus, master="jacobi", step_size=0.002)) == (0.002, 0.002, 0.002, 0.004)


def test_gauss_seidel_has_no_delay_and_a_forced_master_replaces_the_scenario_s_own(project_fmus):
    assert _timing(_configured(project_fmus)) == (0.01, None, None, None)  # the defaults (0), not written
    data = copy.deepcopy(PAPER)
    data["simulation"].update(master="jacobi", step_size=0.001)
    data["components"]["controller"]["parameters"] = {"measurement_delay": 0.001, "actuation_delay": 0.001}
    data["simulation"]["master"] = "gauss-seidel"  # what `--master gauss-seidel` does to it
    configure_loop(data, project_fmus, default_scenario().parent, 0.01, force=True)
    assert _timing(data) == (0.001, 0.0, 0.0, None)  # the reference kept its default lead (0)


@pytest.mark.parametrize("simulation, words", [
    ({"step_size": 0.003}, "the communication step 3 ms does not divide"),
    ({"step_size": 0.02}, "the communication step 20 ms does not divide"),
    ({"start_time": 0.005}, "the start time 0.005 s is not a whole number of communication steps"),
])
def test_a_step_or_start_off_the_sample_grid_is_refused(project_fmus, simulation, words):
    with pytest.raises(CommandError, match=words):
        _configured(project_fmus, **simulation)


def test_a_measurement_delay_off_the_communication_grid_is_refused(project_fmus):
    data = copy.deepcopy(PAPER)
    data["components"]["controller"]["parameters"] = {"measurement_delay": 0.0005}
    with pytest.raises(CommandError, match="measurement_delay = 0.0005 s is not a whole number"):
        configure_loop(data, project_fmus, default_scenario().parent, 0.01)


def test_divides():
    assert divides(0.001, 0.01) and divides(0.01, 0.01) and divides(0.002, 0.01)
    assert not divides(0.003, 0.01) and not divides(0.02, 0.01) and not divides(0.001, 0.0)


def test_loop_delay_of_names_a_negative_delay(project_fmus):
    from orchestrator.scenario import scenario_from_dict
    from robot_cosim.system import read_scenario

    assert loop_delay_of(read_scenario(default_scenario(), project_fmus, master="jacobi")) == pytest.approx(0.002)
    bad = copy.deepcopy(PAPER)
    bad["simulation"]["fmu_dir"] = str(project_fmus)
    bad["components"]["controller"]["parameters"] = {"actuation_delay": -0.001}
    with pytest.raises(CommandError, match="component 'controller': actuation_delay = -0.001 must be a non-negative"):
        loop_delay_of(scenario_from_dict(bad, base_dir=default_scenario().parent))
