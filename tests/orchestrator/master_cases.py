"""The masters, the FMU life cycle and the results, with real FMUs through fmpy.

Run in their own process by test_master.py.
"""

from __future__ import annotations

import math
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator import (
    CoSimulation,
    FMUError,
    FMUInstance,
    ScenarioError,
    SimulationError,
    SimulationResult,
    read_csv,
    scenario_from_dict,
    simulate,
    write_csv,
)

OUTPUTS = ["source.u", "source.diag", "source.ticks", "gain.y", "integrator.x"]


@pytest.fixture
def tmp_tempdir(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Redirect the system temp folder, to see what the master leaves behind."""
    tmp = tmp_path / "systemp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    return tmp


def _no_leftovers(tmp: Path) -> None:
    assert list(tmp.iterdir()) == []
    assert not [p for p in sys.path if p.startswith(str(tmp))]


def test_gauss_seidel_hand_computed(loop_dict, tmp_tempdir):
    sc = scenario_from_dict(loop_dict(), ".")
    r = simulate(sc)
    assert r.names == OUTPUTS
    np.testing.assert_array_equal(r.time, [0.0, 0.1, 0.2])
    # Initialization: source.u = 1; gain exits with y = 3 * (1 - 0.5) = 1.5; x = x0 = 0.5.
    # Step k, in order: source u_k = 1 + 2 t_k; gain y_k = 3 (u_k - x_k) (x_k: the
    # integrator's value at t_k, from its previous step); integrator x_{k+1} = x_k + 0.1 y_k.
    #   k=0: u=1.0, y=3*(1.0-0.5)=1.5,     x_1=0.5+0.15=0.65
    #   k=1: u=1.2, y=3*(1.2-0.65)=1.65,   x_2=0.65+0.165=0.815
    #   k=2: u=1.4, y=3*(1.4-0.815)=1.755, x_3=0.815+0.1755=0.9905 (t_3 is not recorded)
    # The step_end integrator contributes x_k to row k; the step_start blocks their step-k outputs.
    expected = {
        "source.u": [1.0, 1.2, 1.4],
        "gain.y": [1.5, 1.65, 1.755],
        "integrator.x": [0.5, 0.65, 0.815],
        "source.ticks": [1, 2, 3],
        "source.diag": [0.0, 0.0, 0.0],
    }
    for name, values in expected.items():
        np.testing.assert_allclose(r.column(name), values, rtol=0, atol=1e-12, err_msg=name)
    assert r.metadata["master"] == "gauss-seidel"
    assert r.metadata["step_size"] == 0.1 and r.metadata["n_steps"] == 3
    _no_leftovers(tmp_tempdir)


def test_jacobi_hand_computed_shows_the_extra_delay(loop_dict, tmp_tempdir):
    r = simulate(scenario_from_dict(loop_dict(master="jacobi"), "."))
    # Every block reads the bus as it was after the previous macro step (after init for k=0):
    #   after init: u=1.0, y=1.5, x=0.5
    #   k=0: u=1.0, y=3*(1.0-0.5)=1.5  (u, x from init), x_1=0.5+0.1*1.5=0.65  (y from init)
    #   k=1: u=1.2, y=3*(1.0-0.65)=1.05 (u of k=0),      x_2=0.65+0.1*1.5=0.8   (y of k=0)
    #   k=2: u=1.4, y=3*(1.2-0.8)=1.2   (u of k=1),      x_3=0.8+0.1*1.05=0.905
    np.testing.assert_allclose(r.column("source.u"), [1.0, 1.2, 1.4], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.column("gain.y"), [1.5, 1.05, 1.2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r.column("integrator.x"), [0.5, 0.65, 0.8], rtol=0, atol=1e-12)
    assert r.metadata["master"] == "jacobi"
    _no_leftovers(tmp_tempdir)


def test_record_inputs_and_start_time(loop_dict):
    d = loop_dict(start_time=1.0, stop_time=1.2)
    r = simulate(scenario_from_dict(d, "."), record_inputs=True)
    assert r.names == OUTPUTS + ["gain.u", "gain.fb", "integrator.u"]
    np.testing.assert_allclose(r.time, [1.0, 1.1], rtol=0, atol=1e-15)
    # source u = 1 + 2 t: 3.0, 3.2; gain y = 3 (u - x): 7.5, 3 (3.2 - 1.25) = 5.85
    np.testing.assert_allclose(r.column("gain.u"), [3.0, 3.2], atol=1e-12)
    np.testing.assert_allclose(r.column("gain.fb"), [0.5, 1.25], atol=1e-12)
    np.testing.assert_allclose(r.column("integrator.u"), r.column("gain.y"), atol=0)
    np.testing.assert_allclose(r.column("gain.y"), [7.5, 5.85], atol=1e-12)


def test_shorthand_connection_and_progress(loop_dict):
    d = loop_dict(stop_time=50.0)
    d["connections"][0] = {"from": "source", "to": "gain"}  # source.u -> gain.u
    calls = []
    r = simulate(scenario_from_dict(d, "."), progress=lambda k, n: calls.append((k, n)))
    ref = simulate(scenario_from_dict(loop_dict(stop_time=50.0), "."))
    np.testing.assert_array_equal(r.values, ref.values)
    assert len(r) == 500
    assert calls[-1] == (500, 500)
    assert 90 <= len(calls) <= 110
    assert [k for k, _ in calls] == sorted(k for k, _ in calls)


def test_fmu_failure_mid_run_names_component_and_time(loop_dict, tmp_tempdir):
    d = loop_dict()
    d["components"]["gain"]["parameters"]["fail_above"] = 1.3  # source u = 1.4 at t = 0.2
    with pytest.raises(SimulationError) as info:
        simulate(scenario_from_dict(d, "."))
    err = info.value
    text = str(err)
    assert "'gain'" in text and "fmi2DoStep" in text and "discard" in text
    assert "t = 0.2 s" in text and "exceeds fail_above" in text
    assert err.component == "gain" and err.function == "fmi2DoStep"
    assert err.time == pytest.approx(0.2)
    assert len(err.result) == 2  # rows t_0, t_1 recorded before the failure
    _no_leftovers(tmp_tempdir)


def test_python_exception_in_fmu_is_fatal_and_cleaned_up(loop_dict, tmp_tempdir):
    d = loop_dict()
    d["components"]["integrator"]["parameters"]["raise_after"] = 0.1
    with pytest.raises(SimulationError) as info:
        simulate(scenario_from_dict(d, "."))
    text = str(info.value)
    assert "'integrator'" in text and "fatal" in text and "t = 0.1 s" in text
    assert "integrator asked to fail" in text
    _no_leftovers(tmp_tempdir)


def test_nan_guard_on_connected_output(loop_dict, tmp_tempdir):
    d = loop_dict()
    d["components"]["gain"]["parameters"]["nan_after"] = 0.1
    with pytest.raises(SimulationError) as info:
        simulate(scenario_from_dict(d, "."))
    text = str(info.value)
    assert "gain.y" in text and "t = 0.1 s" in text and "integrator.u" in text
    assert info.value.variable == "gain.y"
    _no_leftovers(tmp_tempdir)


def test_unconnected_nan_is_recorded(loop_dict):
    d = loop_dict()
    d["components"]["source"]["parameters"]["diag_value"] = math.nan
    r = simulate(scenario_from_dict(d, "."))
    assert np.isnan(r.column("source.diag")).all()
    assert np.isfinite(r.column("gain.y")).all()


def test_keyboard_interrupt_removes_extracted_files(loop_dict, tmp_tempdir):
    def interrupt(k, n):
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        simulate(scenario_from_dict(loop_dict(stop_time=10.0), "."), progress=interrupt)
    _no_leftovers(tmp_tempdir)


def test_cosimulation_reset_and_parameters(loop_dict, tmp_tempdir):
    sc = scenario_from_dict(loop_dict(stop_time=2.0), ".")
    d2 = loop_dict(stop_time=2.0)
    d2["components"]["gain"]["parameters"]["k"] = 2.0
    d2["components"]["integrator"]["parameters"]["x0"] = -1.0
    ref1 = simulate(sc)
    ref2 = simulate(scenario_from_dict(d2, "."))
    with CoSimulation(sc) as cs:
        cs.initialise()
        with pytest.raises(RuntimeError):
            cs.set_parameters("gain", {"k": 2.0})
        assert cs.step() == pytest.approx(0.1)
        assert cs.value("gain.y") == pytest.approx(1.5)
        r1 = cs.run()
        np.testing.assert_array_equal(r1.values, ref1.values)
        cs.reset(parameters={"gain": {"k": 2.0}, "integrator": {"x0": -1.0}})
        np.testing.assert_array_equal(cs.run().values, ref2.values)
        cs.reset()  # overrides are kept
        np.testing.assert_array_equal(cs.run().values, ref2.values)
        with pytest.raises(RuntimeError):
            cs.step()  # at the stop time
    with CoSimulation(sc) as cs:
        with pytest.raises(ScenarioError, match="'k' is Real"):
            cs.set_parameters("gain", {"k": "big"})
        cs.set_parameters("gain", {"k": 2.0})
        cs.set_parameters("integrator", {"x0": -1.0})
        cs.initialise()
        np.testing.assert_array_equal(cs.run().values, ref2.values)
    _no_leftovers(tmp_tempdir)


def test_reset_after_failure(loop_dict):
    d = loop_dict()
    d["components"]["gain"]["parameters"]["fail_above"] = 1.3
    with CoSimulation(scenario_from_dict(d, ".")) as cs:
        cs.initialise()
        with pytest.raises(SimulationError):
            cs.run()
        with pytest.raises(RuntimeError, match="reset"):
            cs.step()
        cs.reset(parameters={"gain": {"fail_above": 10.0}})
        assert len(cs.run()) == 3


def test_open_rejects_scenario_problems_against_fmus(loop_dict, tmp_tempdir):
    d = loop_dict()
    d["connections"][0]["from"] = "source.nope"
    with pytest.raises(ScenarioError, match="no variable 'nope'"):
        simulate(scenario_from_dict(d, "."))
    _no_leftovers(tmp_tempdir)


def test_fmu_instance_life_cycle(fmu_dir, tmp_path):
    unzip = tmp_path / "gain"
    inst = FMUInstance(fmu_dir / "OrchTestGain.fmu", "g", unzip)
    try:
        assert unzip.is_dir() and any(str(unzip) in p for p in sys.path)
        inst.setup_experiment(0.0, 1.0)
        inst.set_parameters({"k": 2.0, "fail_above": 5.0})
        inst.enter_initialization_mode()
        inst.set_real(["u", "fb"], [3.0, 1.0])
        inst.exit_initialization_mode()
        assert inst.get_real(["y"]) == [4.0]
        inst.do_step(0.0, 0.1)
        inst.set_real(["u"], [6.0])
        with pytest.raises(FMUError, match="discard.*exceeds fail_above"):
            inst.do_step(0.1, 0.1)
        with pytest.raises(KeyError, match="no variable 'zz'"):
            inst.get_real(["zz"])
    finally:
        inst.close()
    inst.close()  # idempotent
    assert not unzip.exists()
    assert not any(str(unzip) in p for p in sys.path)
    with pytest.raises(FMUError, match="closed"):
        inst.get_real(["y"])


def test_fmu_instance_bad_file_cleans_up(tmp_path):
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"not a zip")
    with pytest.raises(FMUError, match="component 'b'"):
        FMUInstance(bad, "b", tmp_path / "unzip")
    assert not (tmp_path / "unzip").exists()


# ------------------------------------------------------------------------------------------
# results


def _result() -> SimulationResult:
    t = np.arange(4) * 0.1
    values = np.array([[1 / 3, -2.5e-300, math.nan], [math.pi, 1e300, math.inf],
                       [0.1, 0.2, 0.30000000000000004], [-0.0, 7.0, -math.inf]])
    return SimulationResult(time=t, names=["a.x", "b.y", "c,d"], values=values,
                            metadata={"master": "jacobi"})


def test_csv_round_trip(tmp_path):
    res = _result()
    path = write_csv(res, tmp_path / "r.csv")
    assert path.read_text().splitlines()[0] == 'time,a.x,b.y,"c,d"'
    back = read_csv(path)
    assert back.names == res.names
    np.testing.assert_array_equal(back.time, res.time)
    np.testing.assert_array_equal(back.values, res.values)  # exact, NaN in the same places
    assert list(tmp_path.iterdir()) == [path]


def test_csv_atomic_write_leaves_nothing_on_error(tmp_path, monkeypatch):
    path = tmp_path / "r.csv"
    path.write_text("old content\n")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savetxt", boom)
    with pytest.raises(OSError, match="disk full"):
        write_csv(_result(), path)
    assert path.read_text() == "old content\n"
    assert list(tmp_path.iterdir()) == [path]


def test_simulation_csv_and_structured(loop_dict, tmp_path):
    r = simulate(scenario_from_dict(loop_dict(), "."))
    path = write_csv(r, tmp_path / "sim.csv")
    back = read_csv(path)
    np.testing.assert_array_equal(back.values, r.values)
    s = r.to_structured()
    assert s.dtype.names == ("time", *OUTPUTS)
    np.testing.assert_array_equal(s["gain.y"], r.column("gain.y"))
    with pytest.raises(KeyError, match="no signal 'nope'"):
        r.column("nope")
