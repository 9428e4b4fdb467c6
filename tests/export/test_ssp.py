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

from fmus.builder import FMU_SPECS
from fmus.builder.model_description import UNIT_EXPONENTS
from orchestrator.master import SimulationError, simulate
from orchestrator.results import read_csv
from orchestrator.scenario import expand_connections, read_model_descriptions, scenario_from_dict
from orchestrator.ssp import ANNOTATION_TYPE, NS, SSD_NAME, SspError, read_ssp, write_ssp
from robot_cosim.system import default_scenario, read_scenario
from tests.export.conftest import ROOT, STOP_TIME, WALL_TIME, run_cli

VARIANTS = ("rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc")
RUNNER = Path(__file__).with_name("libcosim_runner.py")


def q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


@pytest.fixture(scope="module")
def toml_scenario(project_fmus):
    return read_scenario(default_scenario(), project_fmus, STOP_TIME)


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


@pytest.mark.parametrize("variant", VARIANTS)
def test_archive_holds_the_system_exactly_as_the_orchestrator_runs_it(exported, toml_scenario, variant):
    scenario = toml_scenario.with_variant(variant)
    mds, problems = read_model_descriptions(scenario)
    assert not problems
    with zipfile.ZipFile(exported / f"{variant}.ssp") as archive:
        names = set(archive.namelist())
        raw = archive.read(SSD_NAME)
        ssvs = {n: archive.read(n) for n in names if n.endswith(".ssv")}
    assert {f"resources/{c.fmu.name}" for c in scenario.components.values()} <= names
    # libcosim matches the prefixes literally and aborts on SSP 2.0 value types
    assert raw.count(b"<ssd:SystemStructureDescription") == 1 and b"<ssc:Real" in raw
    assert ssvs and all(b"Float64" not in data and (b"<ssv:Real" in data or b"<ssv:Integer" in data)
                        for data in ssvs.values())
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
        assert len(bindings) == (1 if comp.parameters else 0), comp.name
        if comp.parameters:
            pset = ET.fromstring(ssvs[bindings[0].get("source")])
            written = {}
            for p in pset.iter(q("ssv", "Parameter")):
                (value,) = list(p)
                written[p.get("name")] = (value.tag.split("}")[1], value.get("value"))
            types = {v.name: v.type for v in mds[comp.name].modelVariables}
            assert written == {name: (types[name], repr(float(v)) if types[name] == "Real" else str(v))
                               for name, v in comp.parameters.items()}
    connections = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in system.find(q("ssd", "Connections"))]
    # plant → estimator (q, dq), estimator → controller (x̂ and fault_time), reference → controller, controller → plant
    assert connections == expand_connections(scenario, mds) and len(connections) == 4 + (4 + 1) + 24 + 2
    experiment = root.find(q("ssd", "DefaultExperiment"))
    assert float(experiment.get("startTime")) == 0.0 and float(experiment.get("stopTime")) == STOP_TIME
    fixed = experiment.find(f".//{q('osp', 'FixedStepAlgorithm')}")
    assert int(float(fixed.get("baseStepSize")) * 1e9) == 10_000_000  # libcosim truncates to ns
    (ours,) = [a for a in root.iter(q("ssc", "Annotation")) if a.get("type") == ANNOTATION_TYPE]
    master = ours.find(q("orc", "Master"))
    assert master.get("algorithm") == "gauss-seidel" and master.get("order").split() == list(scenario.order)
    assert {c.get("name"): c.get("outputTime") for c in master} == \
        {n: c.output_time for n, c in scenario.components.items()}


@pytest.mark.parametrize("variant", VARIANTS)
def test_read_ssp_gives_back_the_scenario(exported, toml_scenario, tmp_path, variant):
    expected = toml_scenario.with_variant(variant)
    scenario = read_ssp(exported / f"{variant}.ssp", tmp_path)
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
    assert (exported / "design.json").is_file()


# --------------------------------------------------------------------------------------
# runs


def test_run_ssp_reproduces_the_toml_run(exported, project_fmus, tmp_path):
    toml = run_cli("run", "--controller", "rmpct", "--stop-time", str(STOP_TIME), "--fmu-dir",
                   str(project_fmus), "--no-build", "--out", str(tmp_path / "toml"))
    assert toml.returncode == 0, toml.stderr
    ssp = run_cli("run", "--ssp", str(exported / "rmpct.ssp"), "--out", str(tmp_path / "ssp"))
    assert ssp.returncode == 0, ssp.stderr
    a = read_csv(tmp_path / "toml" / "rmpct" / "signals.csv")
    b = read_csv(tmp_path / "ssp" / "rmpct" / "signals.csv")
    assert a.names == b.names and len(a) == len(b) == round(STOP_TIME / 0.01)
    compared = [n for n in a.names if n.rsplit(".", 1)[1] not in WALL_TIME]
    assert len(compared) == len(a.names) - 2
    for name in ["time", *compared]:
        assert np.array_equal(a[name], b[name]), name  # bit for bit
    # the robot-specific summary and report apply to the SSP run too
    assert (tmp_path / "ssp" / "rmpct" / "summary.json").is_file()
    assert (tmp_path / "ssp" / "report.md").is_file() and (tmp_path / "ssp" / "design.json").is_file()


def _libcosim(ssp: Path, steps: int, out: Path) -> dict:
    proc = subprocess.run([sys.executable, str(RUNNER), str(ssp), str(steps), str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(out.read_text())


def test_libcosim_runs_the_exported_ssp_like_our_jacobi_master(exported, tmp_path):
    """libcosim's fixed_step_algorithm is a Jacobi master: compare with ours, every output.

    Every output (but the wall-time diagnostics) agrees to 1e-9 of its magnitude, and bit for
    bit until libcosim's nanosecond clock first hands the FMUs a step that is not exactly h
    (``to_double_duration``: t_{k+1} - t_k in doubles; 0.03 - 0.02 != 0.01).

    Alignment: our row k (time t_k) holds, for a ``step_start`` component, the outputs of its
    doStep(t_k), which libcosim's observer shows after step k+1; for a ``step_end`` component
    (the plant) the outputs after doStep(t_{k-1}), i.e. libcosim's sample after step k.
    """
    try:
        import libcosimpy  # noqa: F401
    except ImportError:
        pytest.fail("libcosimpy is a test dependency (pyproject.toml [test] extra): pip install -e '.[test]'")
    outcomes = {}
    per_variant = {}
    for variant in VARIANTS:
        ssp = exported / f"{variant}.ssp"
        scenario = read_ssp(ssp, tmp_path / variant, master="jacobi")
        try:
            ours, failed = simulate(scenario), None
        except SimulationError as exc:  # CTC's gains do not stand the Jacobi delays
            ours, failed = exc.result, round((exc.time - scenario.start_time) / scenario.step_size)
        n = len(ours)
        theirs = _libcosim(ssp, scenario.n_steps, tmp_path / f"{variant}.json")
        # the same step fails in both (libcosim counts steps from 1), or none
        assert theirs["failed_step"] == (None if failed is None else failed + 1), variant
        assert n >= 10 and theirs["times_ns"][:n] == [10_000_000 * (k + 1) for k in range(n)]
        assert set(theirs["slaves"]) == set(scenario.components)
        # libcosim counts time in ns and hands the FMUs t_k = k ns / 1e9 and the step
        # t_{k+1} - t_k (both doubles); we hand t_k = start + k h and h. They first part at:
        t = [k * 10_000_000 / 1e9 for k in range(n + 1)]
        exact = next(k for k in range(n) if t[k + 1] - t[k] != scenario.step_size)
        assert exact >= 2 and all(t[k] == k * scenario.step_size for k in range(exact + 1))
        compared = 0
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
                assert worst <= 1e-9, f"{variant}: {comp}.{name} differs by {worst:.3g} (relative)"
                # bit for bit up to the first step whose libcosim step size is not h
                rows = exact + 1 if step_start else exact
                assert np.array_equal(other[:rows], mine[:rows]), f"{variant}: {comp}.{name}"
                if worst >= per_variant.get(variant, (0.0, ""))[0]:
                    per_variant[variant] = (worst, f"{comp}.{name}")
                compared += 1
        # every output but the wall times
        assert compared == len([c for c in ours.names if c.rsplit(".", 1)[1] not in WALL_TIME]) > 40
        outcomes[variant] = "ran" if failed is None else f"failed at step {failed}"
    assert "ran" in outcomes.values(), outcomes  # at least one whole run compared
    print("libcosim vs orchestrator (Jacobi), largest difference relative to max(1, max |signal|): "
          + ", ".join(f"{v} {w:.3g} ({n}; {outcomes[v]})" for v, (w, n) in per_variant.items()))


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
    assert scenario.step_size == 0.01 and scenario.stop_time == STOP_TIME
    bare = rewrite(no_ours, tmp_path / "bare.ssp",
                   ssd=lambda t: strip(t, "<ssd:Annotations>", "</ssd:Annotations>")
                   .replace(f' stopTime="{STOP_TIME!r}"', ""))
    with pytest.raises(SspError, match="no stop time"):
        read_ssp(bare, tmp_path / "b")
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


@pytest.mark.parametrize("step", [0.01 + 1e-12, 2.5e-10])
def test_a_step_that_is_not_whole_nanoseconds_is_refused(project_fmus, tmp_path, step):
    data = {"simulation": {"step_size": step, "stop_time": 100 * step},
            "components": {"ref": {"fmu": str(project_fmus / "Reference.fmu")}}}
    with pytest.raises(SspError, match="not a whole number of nanoseconds"):
        write_ssp(scenario_from_dict(data, tmp_path), tmp_path / "x.ssp")
    assert not list(tmp_path.iterdir())
