"""The compiled stepping loop against the Python loop: the same rows bit for bit, the same errors, the fallback.

Each case runs one co-simulation with ``RMPCT_STEP_LOOP=python`` (the Python loop) and one
with the compiled loop, on the paper's scenario (every controller, the native FMUs, under
Gauss-Seidel at 10 ms and in the Jacobi-ready configuration at 1 ms; and one pythonfmu run),
recording the inputs too, and compares the rows byte for byte, the progress calls and the
:class:`SimulationError` of an FMU that fails and of an output that turns infinite (a foreign
FMU's, ``overflow_fmu.c``: the project's own never publish one). The
controllers' wall-clock diagnostics (``compute_time``, ``solve_time``) differ between any two
runs and are left out. Without a C compiler the master falls back to the Python loop and
says so once.
"""

from __future__ import annotations

import subprocess
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.builder.native_fmu import compiler, fmi_headers_dir, platform_folder
from orchestrator.master import CoSimulation, SimulationError
from orchestrator.scenario import scenario_from_dict
from orchestrator.stepping import step_loop_build
from orchestrator.stepping.step_loop import fmi_calls_only
from robot_cosim.system import default_scenario, read_scenario

VARIANTS = ("rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc")
MASTERS = (None, "jacobi")  # the scenario's Gauss-Seidel 10 ms, the Jacobi-ready 1 ms configuration
WALL_TIME = ("compute_time", "solve_time")
#: A plant driven out of its workspace: fmi2DoStep returns fmi2Discard mid-run.
FMU_FAILURE = ("ctc", "controller", {"kp": 1e12})
#: A foreign FMU (``overflow_fmu.c``) whose output turns infinite at 0.05 s, driving the plant's torque.
OVERFLOW_SOURCE = Path(__file__).with_name("overflow_fmu.c")
OVERFLOW_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Overflow" guid="{overflow-test-fmu}" variableNamingConvention="flat"
                     numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Overflow" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0.0" stopTime="1.0" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous" initial="calculated">
      <Real/>
    </ScalarVariable>
    <ScalarVariable name="at" valueReference="1" causality="parameter" variability="fixed" initial="exact">
      <Real start="0.05"/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs><Unknown index="1" dependencies=""/></Outputs>
    <InitialUnknowns><Unknown index="1"/></InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


@pytest.fixture
def compiled_available():
    """Skips where the machine has no C compiler; fails where it has one and the loop does not build."""
    if step_loop_build.find_compiler() is None:
        pytest.skip("no C compiler: the compiled loop cannot be built here")
    from orchestrator.stepping.step_loop import compiled_loop_library

    assert compiled_loop_library() is not None, "a C compiler is there but the compiled loop is not available"


@pytest.fixture
def fresh_library():
    """The library looked up anew in the test (its environment) and again after it."""
    step_loop_build.forget_library()
    yield
    step_loop_build.forget_library()


def _run(scenario, loop, monkeypatch, parameters=None):
    """``(result, progress calls, error or None, compiled?)`` of one co-simulation with ``loop``."""
    monkeypatch.setenv(step_loop_build.LOOP_VARIABLE, loop)
    calls = []
    with CoSimulation(scenario, record_inputs=True) as cs:
        compiled = cs._stepper.compiled is not None
        for component, values in (parameters or {}).items():
            cs.set_parameters(component, values)
        cs.initialise()
        try:
            return cs.run(progress=lambda k, n: calls.append((k, n))), calls, None, compiled
        except SimulationError as exc:
            return exc.result, calls, exc, compiled


def _assert_same_rows(a, b):
    assert a.names == b.names and np.array_equal(a.time, b.time)
    keep = [i for i, name in enumerate(a.names) if not name.endswith(WALL_TIME)]
    assert a.values.shape == b.values.shape and len(a) > 0
    assert a.values[:, keep].tobytes() == b.values[:, keep].tobytes()


def _both_loops(scenario, monkeypatch, parameters=None):
    """The errors of the compiled and the Python loop on ``scenario`` (their rows and progress compared)."""
    compiled = _run(scenario, "compiled", monkeypatch, parameters)
    python = _run(scenario, "python", monkeypatch, parameters)
    assert compiled[3] and not python[3]
    _assert_same_rows(compiled[0], python[0])
    assert compiled[1] == python[1]  # the same progress calls
    return compiled[2], python[2]


@pytest.mark.parametrize("master", MASTERS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_native_paper_run_is_bit_for_bit_the_python_loop(project_fmus, compiled_available, monkeypatch, variant,
                                                         master):
    scenario = read_scenario(default_scenario(), project_fmus, None, master, fmu_kind="native")
    errors = _both_loops(scenario.with_variant(variant), monkeypatch)
    assert errors == (None, None)


def test_pythonfmu_run_is_bit_for_bit_the_python_loop(project_fmus, compiled_available, monkeypatch):
    for master, stop_time in ((None, 0.3), ("jacobi", 0.05)):
        scenario = read_scenario(default_scenario(), project_fmus, stop_time, master).with_variant("rmpct")
        assert _both_loops(scenario, monkeypatch) == (None, None)


def _assert_same_error(compiled, python):
    assert compiled is not None and python is not None
    assert str(compiled) == str(python)
    for attribute in ("component", "function", "time", "status", "messages", "variable"):
        assert getattr(compiled, attribute) == getattr(python, attribute), attribute


@pytest.mark.parametrize("master", MASTERS)
def test_failing_fmu_raises_the_same_error(project_fmus, compiled_available, monkeypatch, master):
    variant, component, values = FMU_FAILURE
    scenario = read_scenario(default_scenario(), project_fmus, 1.0, master, fmu_kind="native").with_variant(variant)
    compiled, python = _both_loops(scenario, monkeypatch, {component: values})
    _assert_same_error(compiled, python)
    assert compiled.component == "plant" and compiled.function == "fmi2DoStep" and compiled.status == 2
    assert 0.0 < compiled.time < 1.0 and "discard" in str(compiled) and "out of reach" in str(compiled)


@pytest.fixture(scope="module")
def overflow_fmu(tmp_path_factory) -> Path:
    """``Overflow.fmu``: ``overflow_fmu.c`` compiled for this machine, with its model description."""
    folder = tmp_path_factory.mktemp("overflow")
    binary = folder / "Overflow.so"
    subprocess.run([compiler(), "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", "-fPIC", "-shared", "-I",
                    str(fmi_headers_dir()), str(OVERFLOW_SOURCE), "-o", str(binary), "-lm"], check=True)
    fmu = folder / "Overflow.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", OVERFLOW_DESCRIPTION)
        archive.write(binary, f"binaries/{platform_folder()}/Overflow.so")
    return fmu


@pytest.mark.parametrize("master", ["gauss-seidel", "jacobi"])
def test_infinite_output_raises_the_same_nan_guard_error(project_fmus, overflow_fmu, compiled_available, monkeypatch,
                                                         master):
    from fmus.builder import native_dir

    scenario = scenario_from_dict({
        "simulation": {"step_size": 0.01, "stop_time": 1.0, "master": master, "order": ["source", "plant"]},
        "components": {"source": {"fmu": str(overflow_fmu)}, "plant": {"fmu": str(native_dir(project_fmus) /
                                                                                   "Plant5R.fmu")}},
        "connections": [{"from": "source.y", "to": "plant.tau1"}]})
    compiled, python = _both_loops(scenario, monkeypatch)
    _assert_same_error(compiled, python)
    assert compiled.component == "source" and compiled.function is None
    assert compiled.variable == "source.y" and "after fmi2DoStep" in str(compiled)
    assert 0.0 < compiled.time < 0.1 and "inf is not finite" in str(compiled)


def test_fresh_cache_builds_one_library_and_the_same_rows(project_fmus, compiled_available, fresh_library,
                                                          monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    scenario = read_scenario(default_scenario(), project_fmus, 0.5, fmu_kind="native").with_variant("rmpct")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # neither the build nor the run warns
        errors = _both_loops(scenario, monkeypatch)
    assert errors == (None, None)
    built = list((tmp_path / "rmpct-5r" / "step_loop").iterdir())
    assert len(built) == 1 and built[0].name.startswith("step_loop-") and built[0].suffix == ".so"


@pytest.mark.parametrize("compiler", ["/nonexistent/cc", "false"])
def test_without_a_working_compiler_the_python_loop_steps_and_says_so_once(project_fmus, fresh_library, monkeypatch,
                                                                            tmp_path, compiler):
    monkeypatch.setenv("CC", compiler)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.delenv(step_loop_build.LOOP_VARIABLE, raising=False)
    scenario = read_scenario(default_scenario(), project_fmus, 0.2, fmu_kind="native").with_variant("ctc")
    with pytest.warns(RuntimeWarning, match="Python loop") as caught:
        with CoSimulation(scenario) as first:
            assert first._stepper.compiled is None
            first.initialise()
            result = first.run()
        with CoSimulation(scenario) as second:  # no second warning
            assert second._stepper.compiled is None
    assert len(caught) == 1
    assert ("no C compiler" if compiler.startswith("/") else "false failed") in str(caught[0].message)
    assert len(result) == 20 and np.isfinite(result.values).all()
    assert not list(tmp_path.rglob("*.partial"))


@pytest.mark.parametrize("master", MASTERS)
def test_the_c_loop_of_the_calls_alone_ends_where_the_master_does(project_fmus, compiled_available, monkeypatch,
                                                                   master):
    monkeypatch.delenv(step_loop_build.LOOP_VARIABLE, raising=False)
    scenario = read_scenario(default_scenario(), project_fmus, 0.3, master, fmu_kind="native").with_variant("rmpct")
    with CoSimulation(scenario) as cs:
        cs.initialise()
        cs.run()
        finals = {name: cs.value(name) for name in cs.names}
    with CoSimulation(scenario) as cs:
        cs.initialise()
        run = fmi_calls_only(cs)
        assert cs.state == "initialised"
        assert run() == scenario.n_steps
        assert cs.state == "failed"  # its records do not match its FMUs: it cannot step on
        with pytest.raises(RuntimeError, match="a C loop of the FMI calls alone"):
            cs.step()
        for tables in cs._stepper.layout.components:  # the FMUs' outputs now: those the master's run ended with
            names = [n for n in tables.out_names if not n.endswith(WALL_TIME)]
            assert tables.inst.get_real(names) == [finals[f"{tables.name}.{n}"] for n in names], tables.name
