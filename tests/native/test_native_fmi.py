"""The native FMUs through the FMI interface, as another tool uses them.

fmpy's validation finds no problem; the plant's Model Exchange interface, integrated by
fmpy's CVode, agrees with its Co-Simulation RK4; the FMU state round trips bit for bit
(the failure flag in it: tests/export/test_fmu_state.py); bad parameters fail
initialisation naming them, messages of each block of the generated ``runtime_data.h`` in the
Python's words (the FMU's sources carry the header); calls out of the life cycle are refused.
"""

from __future__ import annotations

import math
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from fmus.builder.native_data import HEADER_NAME, block_messages, c_format, c_string
from fmus.builder.native_fmu import NATIVE_MODELS
from fmus.runtime.plant import MIN_SINGULARITY_MARGIN
from fmus.runtime.reference import MAX_FREQUENCY, MIN_RAMP
from fmus.runtime.reference_table import REFERENCE_TABLE_RESOURCE
from fmus.runtime.robot import ELBOWS_OUT, REAL, inverse_kinematics, singularity_margins
from orchestrator.fmu import FMUError
from orchestrator.fmu_resources import with_resource_files
from tests.conftest import fmu_instance
from tests.export.test_fmu_state import CASES, round_trip, slave

TS = 0.01
STATE_MAGIC = b"rmpct-5r.native-fmu-state/1"


@pytest.mark.parametrize("model", list(NATIVE_MODELS))
def test_fmpy_validation_finds_no_problem(native_fmus, model):
    assert validate_fmu(str(native_fmus / f"{model}.fmu")) == []


@pytest.mark.parametrize("model", list(NATIVE_MODELS))
def test_same_interface_as_the_pythonfmu_fmu(project_fmus, native_fmus, model):
    def interface(fmu):
        md = read_model_description(str(fmu))
        return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.start, v.unit, v.description)
                for v in md.modelVariables if not v.name.startswith("der(")]
    assert interface(native_fmus / f"{model}.fmu") == interface(project_fmus / f"{model}.fmu")

    def structure(fmu):
        md = read_model_description(str(fmu))
        return {u.variable.name: sorted(d.name for d in (u.dependencies or [])) for u in md.outputs}
    python, native = structure(project_fmus / f"{model}.fmu"), structure(native_fmus / f"{model}.fmu")
    assert list(python) == list(native)
    if model == "Plant5R":  # Model Exchange: the outputs are computed from the continuous states
        assert all(deps == [] for deps in python.values())
        assert all(set(deps) <= {"x", "y", "vx", "vy"} and deps for deps in native.values())
    else:
        assert native == python
    md = read_model_description(str(native_fmus / f"{model}.fmu"))
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert (md.modelExchange is not None) == (model == "Plant5R")


def test_the_fmu_carries_its_sources(native_fmus):
    import xml.etree.ElementTree as ET
    import zipfile

    with zipfile.ZipFile(native_fmus / "Plant5R.fmu") as fmu:
        names = set(fmu.namelist())
        root = ET.fromstring(fmu.read("modelDescription.xml"))
    assert {"sources/fmi2_glue.c", "sources/plant5r.c", "sources/robot5r.c", "sources/variables.c",
            "sources/variables.h", "sources/fmi2Functions.h"} <= names
    for interface in ("CoSimulation", "ModelExchange"):  # every compiled file is listed, and is there
        listed = {f"sources/{f.get('name')}" for f in root.findall(f"{interface}/SourceFiles/File")}
        assert listed == {n for n in names if n.startswith("sources/") and n.endswith(".c")}, interface


def held_torque_input(torques: np.ndarray) -> np.ndarray:
    """fmpy input table holding torque k over [k Ts, (k+1) Ts): each change is a duplicated time row."""
    rows = []
    for k, (tau1, tau2) in enumerate(torques):
        rows += [(k * TS, tau1, tau2), ((k + 1) * TS, tau1, tau2)]
    return np.array(rows, dtype=[("time", float), ("tau1", float), ("tau2", float)])


def co_simulation_positions(native_fmus, tmp_path, start: dict, torques: np.ndarray, substeps: int) -> np.ndarray:
    with fmu_instance(native_fmus, "Plant5R", tmp_path, {**start, "substeps": substeps}, name=f"cs{substeps}") as plant:
        rows = [plant.get_real(["x", "y"])]
        for k, tau in enumerate(torques):
            plant.set_real(["tau1", "tau2"], list(tau))
            plant.do_step(k * TS, TS)
            rows.append(plant.get_real(["x", "y"]))
    return np.array(rows)


def model_exchange_error(native_fmus, start: dict, torques: np.ndarray, cs: np.ndarray, rtol: float) -> float:
    """Largest TCP distance [m] between fmpy's CVode run of the ME plant and ``cs`` at the communication points."""
    me = simulate_fmu(str(native_fmus / "Plant5R.fmu"), fmi_type="ModelExchange", solver="CVode",
                      relative_tolerance=rtol, start_values=start, stop_time=len(torques) * TS, output_interval=TS,
                      input=held_torque_input(torques), output=["x", "y"])
    grid = np.round(me["time"] / TS).astype(int)
    at_points = np.isclose(me["time"], grid * TS, atol=1e-9, rtol=0.0)
    assert grid[at_points].max() == len(torques)
    return float(np.max(np.hypot(me["x"][at_points] - cs[grid[at_points], 0],
                                 me["y"][at_points] - cs[grid[at_points], 1])))


def test_model_exchange_under_cvode_agrees_with_co_simulation(native_fmus, closed_loop, tmp_path):
    """The paper run's torques replayed open loop for 6 s: both interfaces integrate one model.

    The reference is the CS plant with 16 RK4 sub-steps (within about 2e-11 m of its limit:
    4 sub-steps are 5e-9 m from it). The open-loop replay amplifies integration errors: the
    CS plant's default single RK4 step per 10 ms is 1.3e-6 m from it at 6 s, and CVode at
    rtol 1e-10 (absolute tolerance 1e-10 on states of nominal 1) about 2e-7 m.
    """
    torques = np.column_stack([closed_loop.column("controller.tau1"), closed_loop.column("controller.tau2")])[:600]
    start = {"x0": closed_loop.column("plant.x")[0], "y0": closed_loop.column("plant.y")[0]}
    cs = co_simulation_positions(native_fmus, tmp_path, start, torques, substeps=16)
    assert len(torques) == 600 and np.ptp(cs[:, 0]) > 0.4
    assert model_exchange_error(native_fmus, start, torques, cs, rtol=1e-12) <= 1e-8
    assert model_exchange_error(native_fmus, start, torques, cs, rtol=1e-10) <= 5e-7


NATIVE_CASES = [case for case in CASES if case.partition(":")[0] in NATIVE_MODELS]


@pytest.mark.parametrize("case", NATIVE_CASES)
def test_fmu_state_restores_and_deserialises_bit_for_bit(native_fmus, case):
    fmu = native_fmus / f"{case.partition(':')[0]}.fmu"
    trip = round_trip(fmu, case)
    assert trip["again"] == trip["first"] == trip["fresh"] and len(set(trip["first"])) > 1
    assert trip["blob"].startswith(STATE_MAGIC) and trip["md"].guid.encode() in trip["blob"]
    guid = trip["md"].guid.encode()
    other_build = trip["blob"].replace(guid, guid[:-2] + (b"0}" if guid[-2:] != b"0}" else b"1}"))
    with slave(fmu, "c") as (s, _, _):  # a state of another build or FMU, or a truncated one, is refused
        for bad in (other_build, b"x" * len(trip["blob"]), trip["blob"][:-1]):
            with pytest.raises(FMICallException):
                s.deSerializeFMUstate(bad)


@pytest.mark.parametrize("model, parameters, words", [
    ("Plant5R", {"L1": -1.0}, "L1 must be positive"),
    ("Plant5R", {"m_c": -0.5}, "m_c must be non-negative"),
    ("Plant5R", {"substeps": 0}, "substeps must be at least 1"),
    ("Plant5R", {"x0": math.nan}, "x0 = nan is not finite"),
    ("Reference", {"preview_step": 0.0}, "preview_step"),
    ("Reference", {"ramp_time": -1.0}, "ramp_time"),
    ("Reference", {"amplitude_x": math.inf}, "amplitude_x"),
    ("TcpEstimator", {"l2": 0.0}, "robot parameter l2 must be positive"),
    ("TcpEstimator", {"a1x": math.nan}, "parameter a1x = nan is not finite"),
    ("TcpEstimator", {"counts_per_revolution": -4}, "counts_per_revolution must be >= 0"),
    ("TcpEstimator", {"sample_period": 0.0}, "sample_period = 0 must be a positive time"),
])
def test_bad_parameters_fail_initialisation_naming_them(native_fmus, tmp_path, model, parameters, words):
    with pytest.raises(FMUError) as info:
        with fmu_instance(native_fmus, model, tmp_path, parameters):
            pass
    assert info.value.status >= 3 and words in str(info.value), str(info.value)


#: A start pose of the real robot just short of its serial singularity (both chains stretched out),
#: and its serial margin.
SINGULAR_POSE = {"x0": 0.0, "y0": 1.4142135}
SINGULAR_MARGIN = singularity_margins(REAL, 0.0, 1.4142135, *inverse_kinematics(REAL, 0.0, 1.4142135, ELBOWS_OUT))[0]
#: Per block of runtime_data.h the C's parameter checks use: a message, the FMU, one bad parameter (or
#: a table too short) and the message's fields, values that print alike in Python and C.
GENERATED_MESSAGES = [
    ("ESTIMATOR", "counts", "TcpEstimator", {"counts_per_revolution": -4}, {"counts": -4}),
    ("ESTIMATOR", "monitor_switch", "TcpEstimator", {"monitor": 2}, {"monitor": 2}),
    ("SAMPLE", "period_positive", "TcpEstimator", {"sample_period": -0.5}, {"period": -0.5}),
    ("CONTROLLER", "tau_max", "Ctc", {"tau_max": -2.5}, {"tau_max": -2.5}),
    ("CONTROLLER", "stop_non_negative", "Ctc", {"hold_after": -0.5}, {"name": "hold_after", "value": -0.5}),
    ("CTC", "stop_gain", "Ctc", {"stop_kd": -0.5}, {"name": "stop_kd", "value": -0.5}),
    ("ROBOT", "not_positive", "Plant5R", {"L1": -0.5}, {"name": "L1", "value": -0.5}),
    ("TABLE", "too_few_rows", "Reference", "t,x,y\n0,0,0\n1,0,0\n", {"rows": 2, "min_rows": 3}),
    ("REFERENCE", "preview_step", "Reference", {"preview_step": -0.5}, {"step": -0.5}),
    ("REFERENCE", "preview_lead", "Reference", {"preview_lead": -0.5}, {"lead": -0.5}),
    ("REFERENCE", "out_of_range", "Reference", {"frequency_y": 2500.0},
     {"name": "frequency_y", "value": 2500.0, "unit": "Hz", "bound": MAX_FREQUENCY}),
    ("REFERENCE", "ramp_range", "Reference", {"ramp_time": 5e-7}, {"ramp_time": 5e-7, "min_ramp": MIN_RAMP}),
    ("PLANT", "singularity", "Plant5R", SINGULAR_POSE,
     {"x": 0.0, "y": 1.4142135, "kind": "serial", "margin": SINGULAR_MARGIN, "min_margin": MIN_SINGULARITY_MARGIN}),
]


@pytest.mark.parametrize("prefix, key, model, bad, fields", GENERATED_MESSAGES,
                         ids=[f"{prefix}_{key}" for prefix, key, *_ in GENERATED_MESSAGES])
def test_a_bad_parameter_logs_the_generated_message_in_both_kinds(project_fmus, native_fmus, tmp_path, prefix, key,
                                                                  model, bad, fields):
    template = block_messages(prefix)[key]
    expected = template.format(**fields)
    with zipfile.ZipFile(native_fmus / f"{model}.fmu") as fmu:  # the macro the C was built with
        header = fmu.read(f"sources/{HEADER_NAME}").decode()
    assert f"#define {prefix}_MESSAGE_{key.upper()} {c_string(c_format(template)[0])}\n" in header
    for kind, folder in (("python", project_fmus), ("native", native_fmus)):
        fmu, parameters = folder / f"{model}.fmu", bad
        if isinstance(bad, str):  # a table: a copy of the FMU that carries it
            (tmp_path / "table.csv").write_text(bad)
            fmu = with_resource_files(fmu, {REFERENCE_TABLE_RESOURCE: tmp_path / "table.csv"}, tmp_path / kind)
            parameters = {}
        with pytest.raises(FMUError) as info:
            with fmu_instance(fmu.parent, fmu.stem, tmp_path, parameters, name=kind):
                pass
        assert info.value.status == 3, str(info.value)
        assert [line for line in info.value.messages if line.startswith("[ERROR]") and line.endswith(expected)], \
            f"{kind}: {info.value}"


def test_a_fixed_parameter_cannot_be_set_after_initialisation(native_fmus, tmp_path):
    with fmu_instance(native_fmus, "Plant5R", tmp_path) as plant:
        with pytest.raises(FMUError) as info:
            plant.set_parameters({"L1": 0.5})
    assert "L1 cannot be set after initialisation" in str(info.value)


def raw_slave(native_fmus, tmp_path, model: str = "Plant5R", guid: str | None = None, name: str = "raw"):
    """A not yet instantiated ``FMU2Slave`` of a native FMU and its model description.

    fmpy's ``freeInstance`` also unloads the library: one slave object per instance.
    """
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    fmu = native_fmus / f"{model}.fmu"
    md = read_model_description(str(fmu))
    s = FMU2Slave(guid=guid or md.guid, unzipDirectory=extract(str(fmu), str(tmp_path / f"{name}_{model}")),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    return s, md


def test_calls_out_of_the_life_cycle_are_errors(native_fmus, tmp_path):
    s, md = raw_slave(native_fmus, tmp_path, name="early")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    s.instantiate(loggingOn=False)
    try:
        with pytest.raises(FMICallException):  # no step before initialisation
            s.doStep(0.0, TS)
    finally:
        s.freeInstance()
    s, _ = raw_slave(native_fmus, tmp_path, name="running")
    s.instantiate(loggingOn=False)
    try:
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        s.exitInitializationMode()
        with pytest.raises(FMICallException):  # an output is not settable
            s.setReal([vr["x"]], [1.0])
        with pytest.raises(FMICallException):  # no variable has this value reference
            s.getReal([10_000])
        with pytest.raises(FMICallException):  # a Real is not an Integer
            s.getInteger([vr["x"]])
        with pytest.raises(FMICallException):  # a step must be positive
            s.doStep(0.0, 0.0)
    finally:
        s.freeInstance()


def test_a_wrong_guid_or_an_unsupported_interface_is_refused_at_instantiation(native_fmus, tmp_path):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model

    s, _ = raw_slave(native_fmus, tmp_path, guid="{00000000-0000-0000-0000-000000000000}")
    with pytest.raises(Exception, match="Failed to instantiate"):
        s.instantiate()
    md = read_model_description(str(native_fmus / "Reference.fmu"))  # Co-Simulation only
    model = FMU2Model(guid=md.guid, unzipDirectory=extract(str(native_fmus / "Reference.fmu"), str(tmp_path / "me")),
                      modelIdentifier=md.coSimulation.modelIdentifier, instanceName="me")
    with pytest.raises(Exception, match="Failed to instantiate"):
        model.instantiate()


def with_qp_data(native_fmus: Path, folder: Path, model: str, data: bytes | None) -> Path:
    """A copy of ``model``'s native FMU in ``folder`` with its QP data replaced (``None``: removed)."""
    folder.mkdir()
    with zipfile.ZipFile(native_fmus / f"{model}.fmu") as source, \
            zipfile.ZipFile(folder / f"{model}.fmu", "w") as target:
        for item in source.infolist():
            if item.filename != "resources/tube_mpc_qp.bin":
                target.writestr(item, source.read(item))
            elif data is not None:
                target.writestr(item, data)
    return folder


def qp_data_of(native_fmus: Path, model: str) -> bytes:
    with zipfile.ZipFile(native_fmus / f"{model}.fmu") as archive:
        return archive.read("resources/tube_mpc_qp.bin")


@pytest.mark.parametrize("model", ["RmpcT", "Rmpc", "RmpcTDC"])
def test_the_mpcs_embed_the_qp_the_python_code_builds_from_their_design(native_fmus, model):
    from fmus.builder.native_mpc_data import tube_mpc_qp_data
    from fmus.runtime.design_data import load_design

    with zipfile.ZipFile(native_fmus / f"{model}.fmu") as archive:
        embedded = archive.read("resources/design.json")
    assert embedded == (native_fmus.parent / "design.json").read_bytes()
    design = load_design(native_fmus.parent / "design.json")
    assert qp_data_of(native_fmus, model) == tube_mpc_qp_data(design, model != "Rmpc", model == "RmpcTDC")


@pytest.mark.parametrize("change, words", [
    ("missing", "cannot open"),
    ("truncated", "its size does not match its counts"),
    ("rows overstated", "its size does not match its counts"),
    ("not ours", "is not a QP data file of this build"),
    ("other variant", "the QP data are another controller's (a horizon of 3 steps, 2 feedforward variants, "
                      "compensated 1; this FMU's: 3, 2, 0)"),
])
def test_unusable_qp_data_fail_initialisation_naming_them(native_fmus, tmp_path, change, words):
    real = qp_data_of(native_fmus, "RmpcT")
    # the first design's row count (after the 32-byte magic, the 7 header values and its loop delay)
    overstated = real[:96] + struct.pack("<d", 4096.0) + real[104:]
    data = {"missing": None, "truncated": real[:-8], "rows overstated": overstated,
            "not ours": b"\0" * 4096, "other variant": qp_data_of(native_fmus, "RmpcTDC")}[change]
    folder = with_qp_data(native_fmus, tmp_path / "fmus", "RmpcT", data)
    with pytest.raises(FMUError) as info:
        with fmu_instance(folder, "RmpcT", tmp_path):
            pass
    assert info.value.status >= 3 and words in str(info.value), str(info.value)
