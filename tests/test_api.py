"""``robot_cosim.scenario_from_table`` and the API's argument handling (no co-simulation here)."""

import math
import tomllib

import numpy as np
import pytest

import robot_cosim as rc
from fmus.runtime.reference_table import ReferenceTableError
from robot_cosim.errors import CommandError
from robot_cosim.tables import SINUSOID_PARAMETERS


def line(n=101):
    t = np.arange(n) * 0.01
    return np.column_stack([t, 0.1 * np.sin(t), 0.95 + 0.0 * t])


def test_an_array_becomes_a_csv_and_a_scenario_tracking_it(tmp_path):
    scenario = rc.scenario_from_table(line(), tmp_path, name="mine")
    assert scenario == tmp_path / "mine.toml"
    data = tomllib.loads(scenario.read_text())
    reference = data["components"]["reference"]
    assert reference["table"] == str((tmp_path / "mine.csv").resolve())
    assert not set(reference.get("parameters", {})) & set(SINUSOID_PARAMETERS)
    assert math.isclose(data["simulation"]["stop_time"], 1.0)
    assert data["components"]["plant"]["parameters"] == {"x0": 0.0, "y0": 0.95}
    assert set(data["variants"]) == {"rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc"}
    rows = (tmp_path / "mine.csv").read_text().splitlines()
    assert rows[0] == "t,x,y" and len(rows) == 102


def test_a_mapping_with_derivatives_keeps_them(tmp_path):
    t = np.arange(5) * 0.1
    table = {"t": t, "x": t * 0, "y": 0.9 + t * 0, "vx": t * 0, "vy": t * 0, "ax": t * 0, "ay": t * 0}
    rc.scenario_from_table(table, tmp_path)
    assert (tmp_path / "table.csv").read_text().splitlines()[0] == "t,x,y,vx,vy,ax,ay"


def test_a_csv_is_named_where_it_is_and_the_stop_time_rounds_up_to_the_step(tmp_path):
    csv = tmp_path / "path.csv"
    csv.write_text("t,x,y\n0,0,0.95\n0.5,0.01,0.95\n1.234,0,0.95\n")
    data = tomllib.loads(rc.scenario_from_table(csv, tmp_path / "out").read_text())
    assert data["components"]["reference"]["table"] == str(csv.resolve())
    assert math.isclose(data["simulation"]["stop_time"], 1.24)


@pytest.mark.parametrize("table, error, words", [
    (np.zeros((4, 2)), CommandError, "shape (4, 2)"),
    ({"t": [0, 1, 2], "x": [0, 0, 0], "y": [1, 1, 1], "z": [0, 0, 0]}, CommandError, "unknown column(s) z"),
    (np.array([[0, 0, 0.95], [0.01, np.nan, 0.95], [0.02, 0, 0.95]]), ReferenceTableError, "row 3: column x"),
    (np.array([[0, 0, 0.95], [0, 0, 0.95], [0.02, 0, 0.95]]), ReferenceTableError, "is not after"),
])
def test_a_bad_table_is_one_line_and_nothing_is_written(tmp_path, table, error, words):
    folder = tmp_path / "out"
    with pytest.raises(error) as caught:
        rc.scenario_from_table(table, folder)
    assert words in str(caught.value) and "\n" not in str(caught.value)
    assert isinstance(caught.value, rc.ERRORS)  # one except for any of the packages' errors
    assert not any(folder.glob("*.toml")) and not any(folder.glob("*.csv"))


def test_a_base_scenario_without_a_reference_is_refused(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('[simulation]\nstop_time = 1.0\nstep_size = 0.01\n[components.plant]\nfmu = "Plant5R.fmu"\n')
    with pytest.raises(CommandError, match="no component 'reference'"):
        rc.scenario_from_table(line(), tmp_path, base=base)


def test_the_api_is_the_package_s():
    for name in rc.__all__:
        assert callable(getattr(rc, name)) or name == "ERRORS", name
    assert all(issubclass(error, Exception) for error in rc.ERRORS)
    assert {rc.RobotCosimError, rc.FmusError, rc.OrchestratorError, rc.AnalysisError} == set(rc.ERRORS)
    assert rc.run.__doc__ and rc.Study.write.__doc__
    with pytest.raises(AttributeError):
        rc.no_such_name  # noqa: B018
