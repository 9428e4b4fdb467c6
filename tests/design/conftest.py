"""The default offline design, run once for the design tests (about 55 s)."""

import pytest

from fmus.design.config import load_design_config
from fmus.design.pipeline import run_design


@pytest.fixture(scope="session")
def default_design():
    """:func:`run_design` of the default configuration."""
    return run_design(load_design_config())
