"""Fixtures of the system tests: the paper scenario on the session's FMUs, and the design."""

from __future__ import annotations

from pathlib import Path

import pytest

from fmus.runtime.control.design_data import load_design
from robot_cosim.system import default_scenario, read_scenario


def paper_scenario(fmu_dir: Path, stop_time: float | None = None, master: str | None = None):
    """The shipped paper scenario with its FMUs from ``fmu_dir`` (optionally shortened, or for a master)."""
    return read_scenario(default_scenario(), fmu_dir, stop_time, master)


@pytest.fixture(scope="session")
def design(project_fmus):
    """The design the session's controller FMUs embed."""
    return load_design(project_fmus / "design.json")
