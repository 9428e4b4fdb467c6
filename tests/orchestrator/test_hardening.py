"""Input that used to crash the process or pass unchecked: pythonfmu's resource URI, SSP
sources and connector kinds, 32-bit Integer parameters, non-finite design data.

The FMUs are the project's (real pythonfmu and native FMUs through fmpy); nothing is mocked.
"""

from __future__ import annotations

import json
import os
import shutil
import zipfile
from pathlib import Path

import pytest

from fmus.runtime.design_data import DesignFileError, load_design
from orchestrator.fmu import FMUError, FMUInstance
from orchestrator.fmu_resources import (
    is_pythonfmu,
    pythonfmu_decoded_path,
    pythonfmu_extraction_folder,
    pythonfmu_reads_uri_of,
    pythonfmu_resources_problem,
    with_resource_files,
)
from orchestrator.fmu_validation import model_description, parameter_problem
from orchestrator.ssp import SSD_NAME, SspError, read_ssp, write_ssp
from robot_cosim.system import default_scenario, read_scenario

#: Folder names whose escaped file URI pythonfmu 0.7 misreads (a space it decodes).
MISREAD = ["a^b", "a%b", "a%20b", "é", "日本"]
OUTPUTS = ["x_ref_0", "y_ref_0", "vx_ref_0"]


# --------------------------------------------------------------------------------------
# pythonfmu's resource URI


@pytest.mark.parametrize("name", MISREAD)
def test_pythonfmu_misreads_the_escaped_uri_of_a_folder_with_characters_a_uri_escapes(tmp_path, name):
    folder = tmp_path / name
    uri = (folder / "resources").as_uri()
    assert pythonfmu_decoded_path(uri) != (folder / "resources").as_posix()
    assert not pythonfmu_reads_uri_of(folder)


@pytest.mark.parametrize("name", ["plain", "a b", "x-y_z.~1"])
def test_pythonfmu_reads_the_uri_of_a_folder_of_unescaped_characters_and_spaces(tmp_path, name):
    assert pythonfmu_reads_uri_of(tmp_path / name)
    assert pythonfmu_extraction_folder(tmp_path / name) == tmp_path / name


@pytest.mark.parametrize("name", MISREAD)
def test_a_pythonfmu_fmu_is_extracted_where_its_uri_is_read_right(tmp_path, name):
    folder = pythonfmu_extraction_folder(tmp_path / name / "unzip")
    try:
        assert folder.is_dir() and not list(folder.iterdir()) and pythonfmu_reads_uri_of(folder)
        assert folder.name.startswith("orchestrator-fmu-")
    finally:
        folder.rmdir()


@pytest.mark.parametrize("uri", ["", "http://example.org/resources", "file:///nonexistent/resources",
                                 "RESOURCES/../../"])
def test_every_uri_pythonfmu_crashes_on_names_no_slave_module(project_fmus, tmp_path, uri):
    with zipfile.ZipFile(project_fmus / "Reference.fmu") as archive:
        archive.extractall(tmp_path / "fmu")
    uri = uri.replace("RESOURCES", (tmp_path / "fmu" / "resources").as_uri())
    problem = pythonfmu_resources_problem(pythonfmu_decoded_path(uri))
    assert problem is not None and "slavemodule.txt" in problem
    assert pythonfmu_resources_problem(tmp_path / "fmu" / "resources") is None


def _reference_outputs(fmu: Path, unzipdir: Path, steps: int = 5) -> tuple[Path, list[list[float]]]:
    rows = []
    with FMUInstance(fmu, "reference", unzipdir) as inst:
        used = inst.unzipdir
        assert (used / "resources").is_dir()
        inst.setup_experiment(0.0)
        inst.enter_initialization_mode()
        inst.exit_initialization_mode()
        for k in range(steps):
            rows.append(inst.get_real(OUTPUTS))
            inst.do_step(k * 0.01, 0.01)
    assert not used.exists()
    return used, rows


def test_a_pythonfmu_fmu_runs_under_a_folder_pythonfmu_misreads(project_fmus, tmp_path):
    fmu = project_fmus / "Reference.fmu"
    assert is_pythonfmu(fmu) and not is_pythonfmu(project_fmus / "native" / "Reference.fmu")
    plain, expected = _reference_outputs(fmu, tmp_path / "plain" / "reference")
    assert plain == tmp_path / "plain" / "reference"
    for name in ("a^b", "a%b é日本"):
        used, rows = _reference_outputs(fmu, tmp_path / name / "reference")
        assert pythonfmu_reads_uri_of(used) and name not in str(used)
        assert rows == expected  # bit for bit


def test_a_native_fmu_stays_in_the_folder_given_and_a_relative_one_is_made_absolute(project_fmus, tmp_path,
                                                                                    monkeypatch):
    fmu = project_fmus / "native" / "Reference.fmu"
    _, expected = _reference_outputs(fmu, tmp_path / "plain")
    used, rows = _reference_outputs(fmu, tmp_path / "a^b é")
    assert used == tmp_path / "a^b é" and rows == expected
    monkeypatch.chdir(tmp_path)
    used, rows = _reference_outputs(fmu, Path("relative"))
    assert used == tmp_path / "relative" and rows == expected


def test_a_pythonfmu_fmu_whose_slave_module_is_missing_is_an_error_not_a_crash(project_fmus, tmp_path):
    listing = tmp_path / "slavemodule.txt"
    listing.write_text("no_such_module\n")
    broken = with_resource_files(project_fmus / "Reference.fmu", {"slavemodule.txt": listing}, tmp_path / "copies")
    with pytest.raises(FMUError, match=r"fmi2Instantiate failed \(not called: .*slavemodule.txt names the "
                                       r"module 'no_such_module', which has no \.py file there\)"):
        FMUInstance(broken, "reference", tmp_path / "unzip")
    assert not (tmp_path / "unzip").exists()


# --------------------------------------------------------------------------------------
# SSP sources and connector kinds


@pytest.fixture(scope="module")
def ssp_folder(project_fmus, tmp_path_factory) -> Path:
    """An exported SSP of the RMPC-T system (native FMUs: small), extracted."""
    base = tmp_path_factory.mktemp("ssp")
    archive = base / "rmpct.ssp"
    write_ssp(read_scenario(default_scenario(), project_fmus, 0.2, fmu_kind="native").with_variant("rmpct"),
              archive)
    with zipfile.ZipFile(archive) as zf:
        zf.extractall(base / "extracted")
    return base / "extracted"


def _edited(ssp_folder: Path, tmp_path: Path, old: str, new: str) -> Path:
    folder = tmp_path / "edited"
    shutil.copytree(ssp_folder, folder)
    ssd = (folder / SSD_NAME).read_text()
    assert old in ssd
    (folder / SSD_NAME).write_text(ssd.replace(old, new, 1))
    return folder


def test_the_exported_ssp_reads(ssp_folder, tmp_path):
    assert read_ssp(ssp_folder, tmp_path).components["controller"].fmu.name == "RmpcT.fmu"


@pytest.mark.parametrize("source", ["../outside/Reference.fmu", "ABSOLUTE", "resources/link.fmu"])
def test_a_source_outside_the_archive_is_refused_naming_it(ssp_folder, tmp_path, source):
    outside = tmp_path / "outside"
    outside.mkdir()
    shutil.copy(ssp_folder / "resources" / "Reference.fmu", outside / "Reference.fmu")
    source = source.replace("ABSOLUTE", str(outside / "Reference.fmu"))
    folder = _edited(ssp_folder, tmp_path, 'source="resources/Reference.fmu"', f'source="{source}"')
    if source.endswith("link.fmu"):  # a symbolic link in the archive's folder to a file outside it
        os.symlink(outside / "Reference.fmu", folder / "resources" / "link.fmu")
    with pytest.raises(SspError) as info:
        read_ssp(folder, tmp_path)
    message = str(info.value)
    assert "\n" not in message and "ssd:Component 'reference'" in message
    assert f"source '{source}' is outside the archive's folder" in message


def test_an_ssv_source_outside_the_archive_is_refused(ssp_folder, tmp_path):
    folder = _edited(ssp_folder, tmp_path, 'source="resources/controller.ssv"', 'source="../controller.ssv"')
    shutil.copy(folder / "resources" / "controller.ssv", tmp_path / "controller.ssv")
    with pytest.raises(SspError, match=r"source '\.\./controller\.ssv' is outside the archive's folder"):
        read_ssp(folder, tmp_path)


@pytest.mark.parametrize("kind", ["input", "output", "parameter", "calculatedParameter", "inout"])
def test_every_connector_kind_of_ssp_1_0_is_read(ssp_folder, tmp_path, kind):
    folder = _edited(ssp_folder, tmp_path, '<ssd:Connector name="x_ref_0" kind="output">',
                     f'<ssd:Connector name="x_ref_0" kind="{kind}">')
    read_ssp(folder, tmp_path)


@pytest.mark.parametrize("attribute, words", [
    ('kind="sideways"', "ssd:Component 'reference': ssd:Connector 'x_ref_0': kind 'sideways' is not one of "
                        "SSP's input, output, parameter, calculatedParameter, inout"),
    ('kind="Output"', "kind 'Output' is not one of"),
    ("", "ssd:Component 'reference': ssd:Connector 'x_ref_0': missing attribute 'kind'"),
])
def test_a_connector_of_another_kind_is_refused_naming_it(ssp_folder, tmp_path, attribute, words):
    folder = _edited(ssp_folder, tmp_path, '<ssd:Connector name="x_ref_0" kind="output">',
                     f'<ssd:Connector name="x_ref_0" {attribute}>')
    with pytest.raises(SspError) as info:
        read_ssp(folder, tmp_path)
    assert words in str(info.value) and "\n" not in str(info.value)


# --------------------------------------------------------------------------------------
# Integer parameters


@pytest.mark.parametrize("model, name, value, fits", [
    ("Plant5R", "substeps", 2**32 + 1, False),
    ("TcpEstimator", "counts_per_revolution", 2**32 + 16384, False),
    ("TcpEstimator", "counts_per_revolution", 2**31, False),
    ("TcpEstimator", "counts_per_revolution", -(2**31) - 1, False),
    ("TcpEstimator", "counts_per_revolution", 2**31 - 1, True),
    ("TcpEstimator", "fault_noise_seed", -(2**31), True),
])
def test_an_integer_parameter_beyond_32_bits_is_refused_naming_it(project_fmus, model, name, value, fits):
    variables = {v.name: v for v in model_description(project_fmus / f"{model}.fmu").modelVariables}
    problem = parameter_problem("c", variables, name, value, f"{model}.fmu")
    if fits:
        assert problem is None
    else:
        assert problem == (f"component 'c': parameter '{name}' is Integer, a 32-bit fmi2Integer, so its value "
                           f"must be in [-2147483648, 2147483647], not {value}")


def test_an_ssv_integer_beyond_32_bits_is_refused(ssp_folder, tmp_path):
    folder = _edited(ssp_folder, tmp_path, 'source="resources/plant.ssv"', 'source="resources/plant.ssv"')
    ssv = folder / "resources" / "plant.ssv"
    text = ssv.read_text()
    assert text.count("</ssv:Parameters>") == 1
    ssv.write_text(text.replace("</ssv:Parameters>", '<ssv:Parameter name="substeps"><ssv:Integer value="'
                                f'{2**32 + 1}" /></ssv:Parameter></ssv:Parameters>'))
    with pytest.raises(SspError, match=r"parameter 'substeps' is Integer, a 32-bit fmi2Integer, so its value "
                                       r"must be in \[-2147483648, 2147483647\], not 4294967297"):
        read_ssp(folder, tmp_path)


# --------------------------------------------------------------------------------------
# design data


def _design_with(project_fmus: Path, tmp_path: Path, edit) -> Path:
    data = json.loads((project_fmus / "design.json").read_text())
    edit(data)
    path = tmp_path / "design.json"
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("edit, words", [
    (lambda d: d.update(tau_max="NaN"), "design file's 'tau_max' is 'NaN', not a positive finite number"),
    (lambda d: d.update(tau_max=float("inf")), "design file's 'tau_max' is inf, not a positive finite number"),
    (lambda d: d.update(tau_max=-1.0), "design file's 'tau_max' is -1.0, not a positive finite number"),
    (lambda d: d.update(Ts="abc"), "design file's 'Ts' is 'abc', not a positive finite number"),
    (lambda d: d.update(horizon=2.5), "design file's 'horizon' is 2.5, not a positive integer"),
    (lambda d: d["monitor"].update(hold_kp=float("nan")), "design file's 'monitor.hold_kp' is nan, not a finite"),
    (lambda d: d["K"][0].__setitem__(0, "NaN"), "design file's 'K' has a value that is not a finite number"),
    (lambda d: d["sets"]["X"]["h"].__setitem__(0, float("inf")),
     "design file's 'sets.X.h' has a value that is not a finite number"),
])
def test_a_design_file_with_a_number_that_is_not_finite_is_refused_naming_it(project_fmus, tmp_path, edit, words):
    with pytest.raises(DesignFileError) as info:
        load_design(_design_with(project_fmus, tmp_path, edit))
    assert words in str(info.value)


def test_non_finite_numbers_of_the_compensated_and_delay_designs_are_refused(project_fmus, tmp_path):
    from fmus.runtime.design_data import compensated

    design = load_design(_design_with(project_fmus, tmp_path, lambda d: d["compensated"]["P"][0].__setitem__(
        0, float("nan"))))
    with pytest.raises(DesignFileError, match="'compensated.P' has a value that is not a finite number"):
        compensated(design)
    (tmp_path / "delay").mkdir()
    design = load_design(_design_with(project_fmus, tmp_path / "delay", lambda d: d["delay_designs"][0]["sets"]["V"]
                                      ["h"].__setitem__(0, float("nan"))))
    with pytest.raises(DesignFileError, match="'delay_designs.sets.V.h' has a value that is not a finite number"):
        design.for_delay(design.loop_delays[1])


def test_an_instance_closed_in_initialization_mode_is_freed_without_a_terminate(project_fmus, tmp_path):
    """FMI 2.0 allows fmi2Terminate only after the initialisation: a master that stops there frees directly."""
    inst = FMUInstance(project_fmus / "native" / "Reference.fmu", "reference", tmp_path / "unzip")
    with inst:
        inst.setup_experiment(0.0)
        inst.enter_initialization_mode()  # another FMU fails here: the master closes every instance
    assert inst.state == "closed" and not [m for m in inst.messages if m.startswith("[ERROR]")], inst.messages
