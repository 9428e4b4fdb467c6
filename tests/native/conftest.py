"""Fixtures of the native FMU tests: the session's native FMUs and a recorded closed loop."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmus.builder import native_dir
from fmus.builder.native_fmu import NATIVE_MODELS


@pytest.fixture(scope="session")
def native_fmus(project_fmus) -> Path:
    """The folder of the native FMUs ``python -m fmus build`` wrote beside the pythonfmu ones."""
    folder = native_dir(project_fmus)
    missing = [name for name in NATIVE_MODELS if not (folder / f"{name}.fmu").is_file()]
    assert not missing, f"python -m fmus build wrote no native {', '.join(missing)} into {folder}"
    return folder


@pytest.fixture(scope="session")
def closed_loop(project_fmus):
    """The paper's RMPC-T run on the pythonfmu FMUs: the inputs the differential tests replay."""
    from orchestrator.master import simulate
    from robot_cosim.system import default_scenario, read_scenario

    return simulate(read_scenario(default_scenario(), project_fmus), variant="rmpct")
