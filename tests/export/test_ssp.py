"""SSP export and import: the archive's content, exact round trips, libcosim, and bad input."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from analysis.metrics import summarise_run
from fmus.builder import FMU_SPECS
from fmus.builder.model_description import UNIT_EXPONENTS
from fmus.builder.native_fmu import NATIVE_MODELS
from fmus.runtime.design_data import load_design
from orchestrator.master import simulate
from orchestrator.results import read_csv
from orchestrator.scenario import expand_connections, read_model_descriptions, scenario_from_dict
from orchestrator.ssp import ANNOTATION_TYPE, NS, SSD_NAME, SspError, read_ssp, write_ssp
from orchestrator.ssp.writer import connected_input_starts
from robot_cosim.system import default_scenario, read_scenario
from tests.export.conftest import ROOT, STOP_TIME, WALL_TIME, run_cli

VARIANTS = ("rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc")
RUNNER = Path(__file__).with_name("libcosim_runner.py")
#: The two systems ``export`` writes per variant: file suffix and master.
CONFIGURATIONS = (("", "jacobi"), ("-gauss-seidel", "gauss-seidel"))
STEP = {"jacobi": 0.001, "gauss-seidel": 0.01}
#: Outputs that amplify the last-bit differences of the time libcosim hands the FMUs beyond
#: 1e-9: the QP's optimal value (weights up to 1e8 on the offset theta - r: measured 1.2e-9
#: relative for RMPC-T+DC over 6 s, every state, torque and plan within 2e-12).
ILL_CONDITIONED = {"qp_cost": 1e-8}


def q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


@pytest.fixture(scope="module")
def toml_scenarios(project_fmus):
    """The paper scenario as ``export`` configures it (its native FMUs by default), by master."""
    return {master: read_scenario(default_scenario(), project_fmus, STOP_TIME, master, fmu_kind="native")
            for _, master in CONFIGURATIONS}


def rewrite(src: Path, dst: Path, *, ssd=None, drop=(), replace=None) -> Path:
    """A copy of the archive ``src`` with the SSD text edited, members dropped or replaced."""
    replace = dict(replace or {})
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            if item.filename in drop:
                continue
            data = replace.pop(item.filename, None)
            if data is None:
                data = zin.read(item.filename)
                if item.filename == SSD_NAME and ssd is not None:
                    data = ssd(data.decode()).encode()
            zout.writestr(item.filename, data)
        for name, data in replace.items():
            zout.writestr(name, data)
    return dst


# --------------------------------------------------------------------------------------
# the archive


@pytest.mark.parametrize("suffix, master", CONFIGURATIONS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_archive_holds_the_system_exactly_as_the_orchestrator_runs_it(exported, toml_scenarios, variant, suffix,
                                                                      master):
    scenario = toml_scenarios[master].with_variant(variant)
    mds, problems = read_model_descriptions(scenario)
    assert not problems
    with zipfile.ZipFile(exported / f"{variant}{suffix}.ssp") as archive:
        names = set(archive.namelist())
        raw = archive.read(SSD_NAME)
        ssvs = {n: archive.read(n) for n in names if n.endswith(".ssv")}
    assert {f"resources/{c.fmu.name}" for c in scenario.components.values()} <= names
    # libcosim matches the prefixes literally and aborts on SSP 2.0 value types
    assert raw.count(b"<ssd:SystemStructureDescription") == 1 and b"<ssc:Real" in raw
    assert ssvs and all(b"Float64" not in data and (b"<ssv:Real" in data or b"<ssv:Integer" in data)
                        for data in ssvs.values())
    system_starts = connected_input_starts(scenario)
    root = ET.fromstring(raw)
    system = root.find(q("ssd", "System"))
    components = system.find(q("ssd", "Elements")).findall(q("ssd", "Component"))
    assert [c.get("name") for c in components] == list(scenario.order)
    for elem in components:
        comp = scenario.components[elem.get("name")]
        assert elem.get("source") == f"resources/{comp.fmu.name}"
        connectors = elem.find(q("ssd", "Connectors")).findall(q("ssd", "Connector"))
        md_io = [v.name for v in mds[comp.name].modelVariables if v.causality in ("input", "output")]
        assert [c.get("name") for c in connectors] == md_io
        assert all(len(list(c)) == 1 and list(c)[0].tag.startswith(f"{{{NS['ssc']}}}") for c in connectors)
        bindings = elem.findall(f"{q('ssd', 'ParameterBindings')}/{q('ssd', 'ParameterBinding')}")
        connected = [inp for _, _, dst, inp in expand_connections(scenario, mds) if dst == comp.name]
        assert len(bindings) == (1 if comp.parameters or connected else 0), comp.name
        if bindings:
            pset = ET.fromstring(ssvs[bindings[0].get("source")])
            written = {}
            for p in pset.iter(q("ssv", "Parameter")):
                (value,) = list(p)
                written[p.get("name")] = (value.tag.split("}")[1], value.get("value"))
            variables = {v.name: v for v in mds[comp.name].modelVariables}
            assert {k: v for k, v in written.items() if k in comp.parameters} == {
                name: (variables[name].type, repr(float(v)) if variables[name].type == "Real" else str(v))
                for name, v in comp.parameters.items()}
            # then every connected input's start: its value after our master's initial exchange
            starts = {k: v for k, v in written.items() if k not in comp.parameters}
            assert starts == {name: ("Real", repr(value)) for name, value in system_starts.get(comp.name, {}).items()}
            assert list(starts) == [inp for inp in connected if inp not in comp.parameters]
    connections = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in system.find(q("ssd", "Connections"))]
    # plant → estimator (q, dq), estimator → controller (x̂ and fault_time), reference → controller, controller → plant
    assert connections == expand_connections(scenario, mds) and len(connections) == 4 + (4 + 1) + 24 + 2
    experiment = root.find(q("ssd", "DefaultExperiment"))
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == STOP_TIME
    fixed = experiment.find(f".//{q('osp', 'FixedStepAlgorithm')}")
    assert int(float(fixed.get("baseStepSize")) * 1e9) == round(STEP[master] * 1e9)  # libcosim truncates to ns
    (ours,) = [a for a in root.iter(q("ssc", "Annotation")) if a.get("type") == ANNOTATION_TYPE]
    settings = ours.find(q("orc", "Master"))
    assert settings.get("algorithm") == master and settings.get("order").split() == list(scenario.order)
    assert {c.get("name"): c.get("outputTime") for c in settings} == \
        {n: c.output_time for n, c in scenario.components.items()}
    # the Jacobi-ready system: the controller computes one step after the estimate and predicts over two
    delays = {"measurement_delay": 0.001, "actuation_delay": 0.001} if master == "jacobi" else {}
    assert {k: v for k, v in scenario.components["controller"].parameters.items() if k.endswith("_delay")} == delays
    assert scenario.components["reference"].parameters.get("preview_lead", 0.0) == (0.002 if delays else 0.0)


@pytest.mark.parametrize("suffix, master", CONFIGURATIONS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_read_ssp_gives_back_the_scenario(exported, toml_scenarios, tmp_path, variant, suffix, master):
    expected = toml_scenarios[master].with_variant(variant)
    scenario = read_ssp(exported / f"{variant}{suffix}.ssp", tmp_path)
    for attr in ("step_size", "stop_time", "start_time", "master", "order"):
        assert getattr(scenario, attr) == getattr(expected, attr), attr
    assert list(scenario.components) == list(expected.order)
    mds_a, _ = read_model_descriptions(scenario)
    mds_b, _ = read_model_descriptions(expected)
    for name, comp in expected.components.items():
        got = scenario.components[name]
        assert got.fmu.name == comp.fmu.name and got.output_time == comp.output_time
        assert got.parameters == comp.parameters
        types = {v.name: v.type for v in mds_b[name].modelVariables}
        assert {k: type(v) for k, v in got.parameters.items()} == \
            {k: float if types[k] == "Real" else int for k in comp.parameters}
    assert expand_connections(scenario, mds_a) == expand_connections(expected, mds_b)


def test_exported_fmus_validate_and_declare_state_support(exported):
    with zipfile.ZipFile(exported / "rmpct.ssp") as archive:
        inside = {n for n in archive.namelist() if n.endswith(".fmu")}
    assert inside == {"resources/Reference.fmu", "resources/TcpEstimator.fmu", "resources/RmpcT.fmu",
                      "resources/Plant5R.fmu"}
    for spec in FMU_SPECS:
        fmu = exported / f"{spec.model_name}.fmu"
        assert validate_fmu(str(fmu)) == [], spec.model_name
        md = read_model_description(str(fmu))
        units = {u.name for u in md.unitDefinitions}
        for var in md.modelVariables:
            assert var.description, f"{spec.model_name}.{var.name} has no description"
            if var.type == "Real":
                assert var.unit in units and var.unit in UNIT_EXPONENTS, f"{spec.model_name}.{var.name}"
        assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
        # native by default where a block has a C implementation (the portable FMUs)
        assert ("native C" in md.generationTool) == (spec.model_name in NATIVE_MODELS), spec.model_name
    assert (exported / "design.json").is_file()


# --------------------------------------------------------------------------------------
# runs


@pytest.mark.parametrize("suffix, master", CONFIGURATIONS)
def test_run_ssp_reproduces_the_toml_run(exported, project_fmus, tmp_path, suffix, master):
    toml = run_cli("run", "--controller", "rmpct", "--master", master, "--fmu-dir", str(project_fmus),
                   "--no-build", "--fmu-kind", "native", "--out", str(tmp_path / "toml"))
    assert toml.returncode == 0, toml.stderr
    ssp = run_cli("run", "--ssp", str(exported / f"rmpct{suffix}.ssp"), "--out", str(tmp_path / "ssp"))
    assert ssp.returncode == 0, ssp.stderr
    a = read_csv(tmp_path / "toml" / "rmpct" / "signals.csv")
    b = read_csv(tmp_path / "ssp" / f"rmpct{suffix}" / "signals.csv")
    assert a.names == b.names and len(a) == len(b) == round(STOP_TIME / STEP[master])
    compared = [n for n in a.names if n.rsplit(".", 1)[1] not in WALL_TIME]
    assert len(compared) == len(a.names) - 2
    for name in ["time", *compared]:
        assert np.array_equal(a[name], b[name]), name  # bit for bit
    # the robot-specific summary and report apply to the SSP run too
    assert (tmp_path / "ssp" / f"rmpct{suffix}" / "summary.json").is_file()
    assert (tmp_path / "ssp" / "report.md").is_file() and (tmp_path / "ssp" / "design.json").is_file()


def _libcosim(ssp: Path, steps: int, out: Path) -> dict:
    proc = subprocess.run([sys.executable, str(RUNNER), str(ssp), str(steps), str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(out.read_text())


def _mse_and_limits(result, design) -> dict:
    summary = summarise_run(result, design, controller="run", settings={})
    return {"mse": summary["mse"], "outside_X": summary["violations"]["state_outside_X"],
            "over_tau": summary["violations"]["torque_over_limit"], "infeasible": summary["infeasible_steps"],
            "shift": summary["shift_step_failures"]}


@pytest.mark.parametrize("which", ["paper", "transient"])
def test_libcosim_runs_each_exported_ssp_to_the_end_like_our_jacobi_master(exported, exported_transient, tmp_path,
                                                                           which):
    """libcosim's fixed_step_algorithm is a Jacobi master: the Jacobi-ready SSPs hold in it, whole runs.

    Each variant's ``<variant>.ssp`` runs the scenario's whole 6 s in libcosim and in our
    Jacobi master; every output (but the wall-time diagnostics) agrees to 1e-9 of its
    magnitude (the QP's optimal value to 1e-8: :data:`ILL_CONDITIONED`), bit for bit until
    libcosim's nanosecond clock first hands the FMUs a step that is not exactly h
    (``to_double_duration``: t_{k+1} - t_k in doubles). The loop holds: no
    state outside X, no torque over tau_max, no infeasible QP, no failed shift step, and the
    true-TCP MSE is within 5 % (MPCs) or 10 % (CTCs) of the Gauss-Seidel run at 10 ms of
    ``<variant>-gauss-seidel.ssp``.

    Alignment: our row k (time t_k) holds, for a ``step_start`` component, the outputs of its
    doStep(t_k), which libcosim's observer shows after step k+1; for a ``step_end`` component
    (the plant) the outputs after doStep(t_{k-1}), i.e. libcosim's sample after step k.
    """
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        pytest.fail("libcosimpy is a test dependency (pyproject.toml [test] extra): pip install -e '.[test]'")
    folder = exported if which == "paper" else exported_transient
    design = load_design(folder / "design.json")
    report = []
    for variant in VARIANTS:
        ssp = folder / f"{variant}.ssp"
        scenario = read_ssp(ssp, tmp_path / variant, master="jacobi")
        assert scenario.step_size == 0.001 and scenario.stop_time == STOP_TIME
        ours = simulate(scenario)  # raises on a failed step
        n = len(ours)
        assert n == scenario.n_steps == 6000
        theirs = _libcosim(ssp, scenario.n_steps, tmp_path / f"{variant}.json")
        assert theirs["failed_step"] is None, variant
        assert theirs["times_ns"] == [1_000_000 * (k + 1) for k in range(n)]
        assert set(theirs["slaves"]) == set(scenario.components)
        t = [k * 1_000_000 / 1e9 for k in range(n + 1)]
        exact = next(k for k in range(n) if t[k + 1] - t[k] != scenario.step_size)
        assert exact >= 2 and all(t[k] == k * scenario.step_size for k in range(exact + 1))
        compared, worst_of_run = 0, (0.0, "")
        for comp, slave in theirs["slaves"].items():
            samples = np.array(slave["samples"])
            step_start = scenario.components[comp].output_time == "step_start"
            for j, name in enumerate(slave["names"]):
                if name in WALL_TIME:
                    continue
                mine = ours[f"{comp}.{name}"]
                other = samples[:n, j] if step_start else samples[:n - 1, j]
                mine = mine if step_start else mine[1:]
                scale = max(1.0, float(np.max(np.abs(mine))))  # the signal's own magnitude
                worst = float(np.max(np.abs(other - mine))) / scale
                limit = ILL_CONDITIONED.get(name, 1e-9)
                assert worst <= limit, f"{variant}: {comp}.{name} differs by {worst:.3g} (relative)"
                rows = exact + 1 if step_start else exact
                assert np.array_equal(other[:rows], mine[:rows]), f"{variant}: {comp}.{name}"
                worst_of_run = max(worst_of_run, (worst, f"{comp}.{name}"))
                compared += 1
        assert compared == len([c for c in ours.names if c.rsplit(".", 1)[1] not in WALL_TIME]) > 40
        jacobi = _mse_and_limits(ours, design)
        gauss_seidel = read_ssp(folder / f"{variant}-gauss-seidel.ssp", tmp_path / f"{variant}-gs")
        reference = _mse_and_limits(simulate(gauss_seidel), design)
        assert jacobi["outside_X"] == jacobi["over_tau"] == jacobi["infeasible"] == 0, (variant, jacobi)
        assert jacobi["shift"] in (0, None), (variant, jacobi)
        tolerance = 0.10 if variant.startswith("ctc") else 0.05
        ratio = jacobi["mse"] / reference["mse"]
        assert abs(ratio - 1.0) <= tolerance, f"{variant}: MSE {jacobi['mse']:.4g} vs {reference['mse']:.4g}"
        report.append(f"{variant} MSE ratio {ratio:.4f}, largest difference {worst_of_run[0]:.3g} ({worst_of_run[1]})")
    print(f"libcosim vs orchestrator (Jacobi, {which}): " + "; ".join(report))


def test_foreign_ssp_runs_with_the_documented_defaults(exported, tmp_path):
    def strip(text: str, start: str, end: str) -> str:
        i = text.index(start)
        return text[:i] + text[text.index(end, i) + len(end):]

    no_ours = rewrite(exported / "ctc.ssp", tmp_path / "foreign.ssp",
                      ssd=lambda t: strip(t, "<ssd:Annotations>\n    <ssc:Annotation type=\"org",
                                          "</ssd:Annotations>"))
    scenario = read_ssp(no_ours, tmp_path / "a")
    assert scenario.master == "jacobi" and scenario.order == ("reference", "estimator", "controller", "plant")
    assert {c.output_time for c in scenario.components.values()} == {"step_end"}
    assert scenario.step_size == 0.001 and scenario.stop_time == STOP_TIME  # libcosim's own annotation
    bare = rewrite(no_ours, tmp_path / "bare.ssp",
                   ssd=lambda t: strip(t, "<ssd:Annotations>", "</ssd:Annotations>")
                   .replace(f' stopTime="{STOP_TIME!r}"', ""))
    assert read_ssp(bare, tmp_path / "b").stop_time == 5.0  # the FMUs' common DefaultExperiment
    scenario = read_ssp(bare, tmp_path / "c", stop_time=0.2)
    assert scenario.step_size == 0.01 and scenario.n_steps == 20  # step from the FMUs' DefaultExperiment


def test_ssp_of_another_system_writes_only_signals(project_fmus, tmp_path):
    data = {"simulation": {"step_size": 0.01, "stop_time": 0.1},
            "components": {"ref": {"fmu": str(project_fmus / "Reference.fmu"),
                                   "parameters": {"amplitude_x": 0.1}}}}
    path = write_ssp(scenario_from_dict(data, tmp_path), tmp_path / "lonely.ssp")
    proc = run_cli("run", "--ssp", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["lonely"]
    assert sorted(p.name for p in (tmp_path / "out" / "lonely").iterdir()) == ["signals.csv"]
    result = read_csv(tmp_path / "out" / "lonely" / "signals.csv")
    assert len(result) == 10 and math.isclose(result["ref.x_ref_0"][0], 0.0)


# --------------------------------------------------------------------------------------
# bad input


def _bad(kind: str, exported: Path, tmp: Path) -> Path:
    src = exported / "rmpct.ssp"
    if kind == "missing-fmu":
        return rewrite(src, tmp / "bad.ssp", drop=("resources/Plant5R.fmu",))
    if kind == "unknown-connector":
        return rewrite(src, tmp / "bad.ssp", ssd=lambda t: t.replace(
            'endElement="estimator" endConnector="q1"', 'endElement="estimator" endConnector="q9"'))
    if kind == "unknown-variable":  # declared as a connector, but the FMU has no such variable
        return rewrite(src, tmp / "bad.ssp", ssd=lambda t: t.replace(
            'endElement="estimator" endConnector="q1"', 'endElement="estimator" endConnector="q9"').replace(
            '<ssd:Connector name="q1" kind="input">', '<ssd:Connector name="q9" kind="input">', 1))
    if kind == "wrong-type":
        with zipfile.ZipFile(src) as z:
            ssv = z.read("resources/plant.ssv").decode()
        return rewrite(src, tmp / "bad.ssp", replace={"resources/plant.ssv": ssv.replace(
            '<ssv:Real value="0.0" />', '<ssv:Integer value="0" />', 1).encode()})
    if kind == "bad-xml":
        return rewrite(src, tmp / "bad.ssp", ssd=lambda t: t[: len(t) // 2])
    if kind == "not-a-zip":
        path = tmp / "bad.ssp"
        path.write_text("this is not an archive")
        return path
    if kind == "no-ssd":
        with zipfile.ZipFile(src) as z:
            ssd = z.read(SSD_NAME)
        return rewrite(src, tmp / "bad.ssp", drop=(SSD_NAME,), replace={"system.ssd": ssd})
    raise AssertionError(kind)


@pytest.mark.parametrize("kind, words", [
    ("missing-fmu", ["ssd:Component 'plant'", "resources/Plant5R.fmu", "not found"]),
    ("unknown-connector", ["ssd:Connection", "plant.q1 -> estimator.q9", "no connector 'q9'"]),
    ("unknown-variable", ["connection plant.q1 -> estimator.q9", "'estimator' has no variable 'q9'"]),
    ("wrong-type", ["resources/plant.ssv", "ssv:Parameter 'x0'", "ssv:Integer", "Real"]),
    ("bad-xml", [SSD_NAME, "malformed XML", "line"]),
    ("not-a-zip", ["not a valid SSP archive"]),
    ("no-ssd", [f"no {SSD_NAME}", "system.ssd"]),
])
def test_bad_ssp_is_a_one_line_error_naming_the_element(exported, tmp_path, kind, words):
    bad = _bad(kind, exported, tmp_path)
    proc = run_cli("run", "--ssp", str(bad), "--out", str(tmp_path / "out"))
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(bad) in lines[0], proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert not (tmp_path / "out" / "rmpct").exists()


@pytest.mark.parametrize("step", [0.01 + 1e-12, 1.5e-9])
def test_a_step_that_is_not_whole_nanoseconds_is_refused(project_fmus, tmp_path, step):
    data = {"simulation": {"step_size": step, "stop_time": 100 * step},
            "components": {"ref": {"fmu": str(project_fmus / "Reference.fmu")}}}
    with pytest.raises(SspError, match="not a whole number of nanoseconds"):
        write_ssp(scenario_from_dict(data, tmp_path), tmp_path / "x.ssp")
    assert not list(tmp_path.iterdir())
