"""Every FMU passes fmpy's validation, documents every variable with a unit and records its design."""

import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmus.builder import FMU_SPECS, native_dir
from fmus.builder.design_identity import fmu_design_identity, folder_design_identity
from fmus.builder.model_description import UNIT_EXPONENTS

MODELS = [spec.model_name for spec in FMU_SPECS]


@pytest.mark.parametrize("model", MODELS)
def test_fmpy_validate_reports_no_problem(project_fmus, model):
    problems = validate_fmu(str(project_fmus / f"{model}.fmu"))
    assert problems == [], problems


@pytest.mark.parametrize("model", MODELS)
def test_native_fmus_pass_fmpy_validate_too(project_fmus, model):
    fmu = native_dir(project_fmus) / f"{model}.fmu"
    if not fmu.exists():
        pytest.skip(f"no native {model} (no C compiler or no DAQP sources)")
    problems = validate_fmu(str(fmu))
    assert problems == [], problems


@pytest.mark.parametrize("model", MODELS)
def test_every_fmu_records_the_design_of_its_folder(project_fmus, model):
    held = folder_design_identity(project_fmus)
    assert held is not None and fmu_design_identity(project_fmus / f"{model}.fmu") == held


@pytest.mark.parametrize("model", MODELS)
def test_every_variable_has_a_description_and_every_real_a_defined_unit(project_fmus, model):
    md = read_model_description(str(project_fmus / f"{model}.fmu"))
    units = {u.name for u in md.unitDefinitions}
    assert float(md.defaultExperiment.stepSize) == 0.01
    assert "rmpct-5r" in md.generationTool
    for var in md.modelVariables:
        assert var.description, f"{model}.{var.name} has no description"
        if var.type == "Real":
            assert var.unit in units and var.unit in UNIT_EXPONENTS, f"{model}.{var.name}: unit {var.unit!r}"
