"""Every FMU records the design it was built for; the plant and the estimator take their robot from it.

The design's identity is the SHA-256 of its resolved configuration (``config_sha256``):
invariant to how the configuration is written, changed by any value. A build folder keeps
its design. The model description of every FMU carries the identity of the ``design.json``
it embeds (``VendorAnnotations``), and the plant's real robot and the estimator's identified
geometry start at that design's values.
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from xml.etree.ElementTree import fromstring

import pytest
from fmpy import read_model_description

from fmus.builder import FMU_SPECS, build_fmus, native_dir
from fmus.builder.design_identity import (
    TOOL_NAME,
    DesignIdentity,
    design_file_identity,
    fmu_design_identity,
    folder_design_identity,
    model_description_identity,
)
from fmus.builder.design_step import config_identity, ensure_design
from fmus.builder.specs import BuildError
from fmus.design.config import design_config_sha256, load_design_config
from fmus.runtime.design_data import DesignFileError, load_design
from fmus.runtime.robot import GEOMETRY_NAMES, IDENTIFIED, REAL
from orchestrator.fmu import FMUError
from tests.conftest import PAYLOAD_CONFIG, fmu_instance

MODELS = [spec.model_name for spec in FMU_SPECS]
DEFAULT_SHA = design_config_sha256(load_design_config())


def _toml(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------------------
# the configuration's hash


def test_an_empty_configuration_is_the_default(tmp_path):
    empty = _toml(tmp_path, "empty.toml", "# nothing changed\n")
    assert config_identity(None) == (DEFAULT_SHA, "default")
    assert config_identity(empty) == (DEFAULT_SHA, "empty.toml")
    assert len(DEFAULT_SHA) == 64 and set(DEFAULT_SHA) <= set("0123456789abcdef")


def test_the_hash_ignores_how_values_are_written(tmp_path):
    as_int = _toml(tmp_path, "int.toml", "[limits]\ntau_max = 150\n[robot.real]\nm_c = 1\n")
    as_float = _toml(tmp_path, "float.toml", "[robot.real]\nm_c = 1.0\n\n[limits]\n# a comment\ntau_max = 150.0\n")
    assert config_identity(as_int)[0] == config_identity(as_float)[0] != DEFAULT_SHA


def test_the_hash_ignores_the_order_of_keys(tmp_path):
    one = _toml(tmp_path, "one.toml", "[robot.real]\nm_c = 0.7\ng = 9.81\n[cost]\nhorizon = 4\n")
    two = _toml(tmp_path, "two.toml", "[cost]\nhorizon = 4\n[robot.real]\ng = 9.81\nm_c = 0.7\n")
    assert config_identity(one)[0] == config_identity(two)[0]


def test_a_changed_value_changes_the_hash(tmp_path):
    payload = _toml(tmp_path, "payload.toml", "[robot.real]\nm_c = 0.7\n")
    same_as_default = _toml(tmp_path, "same.toml", f"[robot.real]\nm_c = {REAL.m_c!r}\n")
    assert config_identity(payload)[0] != DEFAULT_SHA
    assert config_identity(same_as_default)[0] == DEFAULT_SHA
    assert (design_config_sha256(load_design_config(overrides={"limits.tau_max": 199.0}))
            != design_config_sha256(load_design_config(overrides={"limits.tau_max": 200.0})) == DEFAULT_SHA)


def test_a_missing_or_invalid_configuration_is_a_build_error(tmp_path):
    with pytest.raises(BuildError, match="does not exist"):
        config_identity(tmp_path / "nope.toml")
    with pytest.raises(BuildError, match="robot.real.mass"):
        config_identity(_toml(tmp_path, "bad.toml", "[robot.real]\nmass = 1.0\n"))


# ------------------------------------------------------------------------------------------
# a build folder keeps its design


def test_ensure_design_refuses_a_folder_of_another_design_and_writes_nothing(tmp_path):
    other = "ab" * 32
    folder = tmp_path / "fmus"
    folder.mkdir()
    held = json.dumps({"schema": "rmpct-5r.design/4", "config_sha256": other, "config_source": "payload.toml"})
    (folder / "design.json").write_text(held)
    lines = []
    with pytest.raises(BuildError) as info:
        ensure_design(folder, None, log=lines.append)
    message = str(info.value)
    assert other[:12] in message and DEFAULT_SHA[:12] in message, message
    assert "payload.toml" in message and "default" in message and "\n" not in message
    assert lines == []  # no design run
    assert sorted(p.name for p in folder.iterdir()) == ["design.json"]  # no stamp, nothing written
    assert (folder / "design.json").read_text() == held
    assert folder_design_identity(folder) == DesignIdentity(other, "payload.toml")


def test_ensure_design_refuses_an_unidentifiable_design_file(tmp_path):
    (tmp_path / "design.json").write_text("{not json")
    with pytest.raises(BuildError, match="no design this build can identify"):
        ensure_design(tmp_path, None, log=lambda _: None)
    assert (tmp_path / "design.json").read_text() == "{not json"


def test_a_folder_without_design_has_no_identity(tmp_path):
    assert folder_design_identity(tmp_path) is None


# ------------------------------------------------------------------------------------------
# the reader of the annotation

_XML = ('<?xml version="1.0" encoding="UTF-8"?><fmiModelDescription fmiVersion="2.0" modelName="M" guid="{x}">'
        '<DefaultExperiment stepSize="0.01"/>{annotations}<ModelVariables/></fmiModelDescription>')


def _fmu(tmp_path: Path, annotations: str | None, name: str = "M.fmu") -> Path:
    path = tmp_path / name
    with zipfile.ZipFile(path, "w") as archive:
        if annotations is not None:
            archive.writestr("modelDescription.xml", _XML.format(x="{x}", annotations=annotations))
        archive.writestr("binaries/readme.txt", "nothing")
    return path


def test_the_reader_returns_the_annotation_or_none(tmp_path):
    sha = "0123456789abcdef" * 4
    good = f'<VendorAnnotations><Tool name="{TOOL_NAME}"><Design config_sha256="{sha}" config_source="x.toml"/>' \
           f'</Tool></VendorAnnotations>'
    identity = fmu_design_identity(_fmu(tmp_path, good))
    assert identity == DesignIdentity(sha, "x.toml") and identity.short == sha[:12]
    assert fmu_design_identity(str(_fmu(tmp_path, "", "none.fmu"))) is None
    other_tool = '<VendorAnnotations><Tool name="other"><Anything/></Tool></VendorAnnotations>'
    assert fmu_design_identity(_fmu(tmp_path, other_tool, "other.fmu")) is None


@pytest.mark.parametrize("annotations, words", [
    (f'<VendorAnnotations><Tool name="{TOOL_NAME}"/></VendorAnnotations>', "0 Design elements"),
    (f'<VendorAnnotations><Tool name="{TOOL_NAME}"><Design config_source="d"/></Tool></VendorAnnotations>',
     "not a SHA-256"),
    (f'<VendorAnnotations><Tool name="{TOOL_NAME}"><Design config_sha256="{"A" * 64}" config_source="d"/>'
     f'</Tool></VendorAnnotations>', "not a SHA-256"),
    (f'<VendorAnnotations><Tool name="{TOOL_NAME}"><Design config_sha256="{"a" * 64}"/></Tool>'
     f'</VendorAnnotations>', "config_source"),
])
def test_a_malformed_annotation_is_a_one_line_build_error(tmp_path, annotations, words):
    with pytest.raises(BuildError, match=words) as info:
        fmu_design_identity(_fmu(tmp_path, annotations))
    assert "\n" not in str(info.value)


def test_a_file_that_is_no_fmu_is_a_one_line_build_error(tmp_path):
    (tmp_path / "text.fmu").write_text("not a zip")
    cases = [(tmp_path / "missing.fmu", "not a readable FMU"), (tmp_path / "text.fmu", "not a readable FMU"),
             (_fmu(tmp_path, None, "empty.fmu"), "no modelDescription.xml")]
    for path, words in cases:
        with pytest.raises(BuildError, match=words) as info:
            fmu_design_identity(path)
        assert "\n" not in str(info.value) and path.name in str(info.value)
    with pytest.raises(BuildError, match="not well-formed XML"):
        model_description_identity(b"<fmiModelDescription>")


def test_a_design_file_without_identity_is_a_build_error(tmp_path):
    path = tmp_path / "design.json"
    path.write_text(json.dumps({"schema": "rmpct-5r.design/3"}))
    with pytest.raises(BuildError, match="config_sha256"):
        design_file_identity(path)


# ------------------------------------------------------------------------------------------
# the built FMUs


def _fmu_files(project_fmus: Path) -> list[Path]:
    files = [project_fmus / f"{model}.fmu" for model in MODELS]
    files += sorted(native_dir(project_fmus).glob("*.fmu"))
    return files


def test_every_built_fmu_records_the_design_it_embeds(project_fmus):
    held = folder_design_identity(project_fmus)
    assert held == design_file_identity(project_fmus / "design.json") == DesignIdentity(DEFAULT_SHA, "default")
    files = _fmu_files(project_fmus)
    assert len(files) > len(MODELS), "no native FMU was built"
    for fmu in files:
        assert fmu_design_identity(fmu) == held, fmu
        with zipfile.ZipFile(fmu) as archive:
            embedded = json.loads(archive.read("resources/design.json"))
            root = fromstring(archive.read("modelDescription.xml"))
        assert embedded["config_sha256"] == held.config_sha256, fmu
        children = [child.tag for child in root]
        at = children.index("VendorAnnotations")
        assert children[at - 1] == "DefaultExperiment" and children[at + 1] == "ModelVariables", children
        (tool,) = root.find("VendorAnnotations")
        (design,) = tool
        assert (tool.tag, tool.attrib, design.tag, design.attrib) == (
            "Tool", {"name": "rmpct-5r"}, "Design",
            {"config_sha256": held.config_sha256, "config_source": "default"}), fmu


def _starts(fmu: Path) -> dict[str, float]:
    return {v.name: float(v.start) for v in read_model_description(str(fmu)).modelVariables if v.start is not None}


def test_the_default_design_keeps_the_start_values_of_table_1(project_fmus):
    for folder in (project_fmus, native_dir(project_fmus)):
        plant, estimator = _starts(folder / "Plant5R.fmu"), _starts(folder / "TcpEstimator.fmu")
        assert {name: plant[name] for name in REAL.as_dict()} == REAL.as_dict()
        assert {name: estimator[name] for name in GEOMETRY_NAMES} == {n: getattr(IDENTIFIED, n) for n in GEOMETRY_NAMES}


# ------------------------------------------------------------------------------------------
# the slaves take their robot from the design (instances in this process)


def _design_folder(project_fmus: Path, folder: Path, change) -> Path:
    folder.mkdir()
    data = json.loads((project_fmus / "design.json").read_text())
    change(data)
    (folder / "design.json").write_text(json.dumps(data))
    return folder


def test_the_plant_and_the_estimator_start_at_the_designs_robot(project_fmus, tmp_path):
    from fmus.runtime.slaves.fmu_plant5r import Plant5R
    from fmus.runtime.slaves.fmu_tcp_estimator import TcpEstimator

    def change(data):
        data["real"]["m_c"] = 0.75
        data["real"]["g"] = 9.81
        data["identified"]["L1"] = 0.4975

    folder = _design_folder(project_fmus, tmp_path / "res", change)
    plant = Plant5R(instance_name="plant", resources=str(folder))
    assert plant.design_problem is None and (plant.m_c, plant.g, plant.m_L1) == (0.75, 9.81, REAL.m_L1)
    estimator = TcpEstimator(instance_name="estimator", resources=str(folder))
    assert estimator.design_problem is None and (estimator.L1, estimator.a1x) == (0.4975, IDENTIFIED.a1x)
    default = Plant5R(instance_name="plant", resources=str(project_fmus))
    assert {n: getattr(default, n) for n in REAL.as_dict()} == REAL.as_dict()


@pytest.mark.parametrize("change, words", [
    (lambda data: data.pop("real"), "lacks the robot parameter table 'real'"),
    (lambda data: data["real"].pop("m_c"), "missing: m_c"),
    (lambda data: data["real"].update(l1=-1.0), "l1 must be positive"),
])
def test_a_bad_robot_entry_is_a_design_file_error(project_fmus, tmp_path, change, words):
    folder = _design_folder(project_fmus, tmp_path / "res", change)
    with pytest.raises(DesignFileError, match=words):
        load_design(folder / "design.json").robot_parameters("real")


@pytest.mark.parametrize("model", ["Plant5R", "TcpEstimator"])
@pytest.mark.parametrize("content, words", [(None, "does not exist"), (b"{broken", "not valid JSON"),
                                            (b'{"schema": "rmpct-5r.design/3"}', "schema")])
def test_without_a_readable_design_the_fmu_fails_its_initialisation_naming_it(project_fmus, tmp_path, model,
                                                                            content, words):
    broken = tmp_path / "fmus"
    broken.mkdir()
    with zipfile.ZipFile(project_fmus / f"{model}.fmu") as src, \
            zipfile.ZipFile(broken / f"{model}.fmu", "w") as dst:
        for item in src.infolist():
            if item.filename != "resources/design.json":
                dst.writestr(item, src.read(item.filename))
        if content is not None:
            dst.writestr("resources/design.json", content)
    with pytest.raises(FMUError) as info:
        with fmu_instance(broken, model, tmp_path):
            pass
    message = str(info.value)
    assert "initialization" in message.lower() and "design" in message and words in message, message


# ------------------------------------------------------------------------------------------
# a plant built for another design (runs the offline design once: about a minute)


@pytest.mark.slow
def test_a_plant_built_for_a_payload_starts_with_it(payload_fmus, tmp_path):
    # examples/payload.toml: m_c 0.5 -> 2.5 kg (real and identified)
    out = payload_fmus
    held = folder_design_identity(out)
    assert held == DesignIdentity(config_identity(PAYLOAD_CONFIG)[0], "payload.toml")
    assert held.config_sha256 != DEFAULT_SHA
    for fmu in (out / "Plant5R.fmu", native_dir(out) / "Plant5R.fmu"):
        assert fmu_design_identity(fmu) == held, fmu
        starts = _starts(fmu)
        assert starts["m_c"] == 2.5, fmu
        assert {n: starts[n] for n in REAL.as_dict() if n != "m_c"} == {k: v for k, v in REAL.as_dict().items()
                                                                         if k != "m_c"}
    with fmu_instance(out, "Plant5R", tmp_path, {"x0": 0.0, "y0": 0.95}) as plant:
        assert math.isclose(plant.get_real(["y"])[0], 0.95)
    # the folder keeps its design: the default is refused, naming both
    with pytest.raises(BuildError, match=f"{held.short}.*{DEFAULT_SHA[:12]}"):
        build_fmus(out, names=["Plant5R"], log=lambda _: None)
