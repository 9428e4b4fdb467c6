"""The design's compiled plant steps as the Python plant does, bit for bit, and fails where it fails."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest

from fmus.builder.native_fmu import NATIVE_DIR
from fmus.design.compiled_plant import (
    PLANT_VARIABLE,
    STATE_NOT_FINITE,
    CompiledPlant,
    design_plant,
    forget_library,
    plant_library,
)
from fmus.design.config import load_design_config
from fmus.design.pipeline.run import design_document, run_design
from fmus.design.robot_sets import SAMPLE_FAILURES
from fmus.runtime.plant import RobotPlant
from fmus.runtime.robot import IDENTIFIED, REAL

from .test_parallel import COARSE


@pytest.fixture
def fresh_library():
    """The module as if no process had asked for the library yet (and again so afterwards)."""
    forget_library()
    yield
    forget_library()


def _outcome(plant, state, tau, dt):
    plant.state = state
    try:
        return plant.step(*tau, dt)
    except SAMPLE_FAILURES as exc:
        return type(exc)


@pytest.mark.parametrize("params", [REAL, IDENTIFIED], ids=["real", "identified"])
@pytest.mark.parametrize("substeps", [1, 4])
def test_the_compiled_step_is_the_python_step_bit_for_bit(params, substeps):
    compiled = design_plant(params, 0.0, 0.95, substeps=substeps)
    assert isinstance(compiled, CompiledPlant), "the C compiler is there: the design must get the compiled plant"
    python = RobotPlant(params, 0.0, 0.95, substeps=substeps)
    rng = np.random.default_rng(substeps)
    outcomes = {"stepped": 0, "failed": 0}
    for _ in range(3000):  # over and beyond the workspace, the design's torques and steps (the jerk's -h too)
        state = (float(rng.uniform(-0.45, 0.45)), float(rng.uniform(0.55, 1.45)),
                 float(rng.uniform(-3.0, 3.0)), float(rng.uniform(-3.0, 3.0)))
        tau = (float(rng.uniform(-400.0, 400.0)), float(rng.uniform(-400.0, 400.0)))
        dt = float(rng.choice([0.01, 0.008, 0.002, 1e-4, -1e-4]))
        expected = _outcome(python, state, tau, dt)  # the new state, or the exception's type
        assert _outcome(compiled, state, tau, dt) == expected, (state, tau, dt)
        outcomes["stepped" if isinstance(expected, tuple) else "failed"] += 1
    assert outcomes["stepped"] > 2000 and outcomes["failed"] > 50  # both kinds of outcome were compared


def test_a_failed_step_leaves_the_state_as_it_was():
    plant = design_plant(REAL, 0.0, 0.95)
    for state, tau in (((5.0, 5.0, 0.0, 0.0), (0.0, 0.0)), ((0.0, 0.95, 0.0, 0.0), (float("nan"), 0.0))):
        plant.state = state  # out of reach; a NaN torque
        with pytest.raises(SAMPLE_FAILURES):
            plant.step(*tau, 0.01)
        assert plant.state == state


def test_a_state_that_overflows_is_a_floating_point_error_in_both():
    state, tau, dt = (0.0, 0.95, 0.0, 0.0), (4e307, 0.0), 1e-300  # the velocity overflows, the position stays
    for plant in (design_plant(REAL, 0.0, 0.95), RobotPlant(REAL, 0.0, 0.95)):
        assert _outcome(plant, state, tau, dt) is FloatingPointError
        assert plant.state == state


def test_the_not_finite_code_is_the_headers():
    header = (NATIVE_DIR / "robot_plant.h").read_text()
    enum = re.search(r"ROBOT_NEAR_SERIAL_SINGULARITY = (\d+),\s*/\*.*?\*/\s*ROBOT_NEAR_PARALLEL_SINGULARITY,"
                     r"\s*/\*.*?\*/\s*ROBOT_STATE_NOT_FINITE", header, re.S)
    assert enum is not None and int(enum.group(1)) + 2 == STATE_NOT_FINITE


def test_the_variable_chooses_the_python_plant(monkeypatch, fresh_library):
    monkeypatch.setenv(PLANT_VARIABLE, "python")
    assert type(design_plant(REAL, 0.0, 0.95)) is RobotPlant


def test_another_working_mode_gets_the_python_plant():
    assert type(design_plant(REAL, 0.0, 0.95, working_mode=(-1, 1))) is RobotPlant


def test_without_a_compiler_the_design_warns_once_and_samples_with_python(monkeypatch, fresh_library, tmp_path):
    monkeypatch.setenv("CC", "no-such-compiler-here")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first, second = design_plant(REAL, 0.0, 0.95), design_plant(REAL, 0.0, 0.95)
    assert type(first) is RobotPlant and type(second) is RobotPlant
    messages = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(messages) == 1 and "Python plant" in messages[0] and "no-such-compiler-here" in messages[0]


@pytest.mark.slow
def test_the_design_file_is_the_one_the_python_plant_makes(monkeypatch):
    config = load_design_config(overrides=COARSE)
    assert plant_library() is not None, "the compiled step must be there for the comparison to mean anything"
    documents = []
    for plant in ("compiled", "python"):
        monkeypatch.setenv(PLANT_VARIABLE, plant)
        document = design_document(run_design(config, workers=1))
        document["info"].pop("timings_s")
        documents.append(json.dumps(document))
    assert documents[0] == documents[1]
