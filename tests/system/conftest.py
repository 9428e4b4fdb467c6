"""Fixtures of the system tests: the paper scenario on the session's FMUs, the design, a payload's design."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fmus.runtime.design_data import load_design
from robot_cosim.system import default_scenario, read_scenario
from tests.conftest import cache_lock


def paper_scenario(fmu_dir: Path, stop_time: float | None = None, master: str | None = None):
    """The shipped paper scenario with its FMUs from ``fmu_dir`` (optionally shortened, or for a master)."""
    return read_scenario(default_scenario(), fmu_dir, stop_time, master)


@pytest.fixture(scope="session")
def design(project_fmus):
    """The design the session's controller FMUs embed."""
    return load_design(project_fmus / "design.json")


ROOT = Path(__file__).resolve().parents[2]


def orchestrator(*args):
    """``python -m orchestrator ARGS`` in a subprocess from the project's folder."""
    return subprocess.run([sys.executable, "-m", "orchestrator", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=900)


@pytest.fixture(scope="session")
def payload_run(payload_fmus):
    """``run --design-config examples/payload.toml`` into the payload's folder: ``(folder, results, process)``.

    The command builds the payload design's pythonfmu FMUs (its design made by the
    ``payload_fmus`` fixture); the tests and the payload example reuse the folder.
    """
    folder = payload_fmus
    out = folder.parent / "results"
    with cache_lock("payload"):  # the folder may be the test build cache's, shared by xdist's workers
        proc = orchestrator("run", "--design-config", ROOT / "examples" / "payload.toml", "--fmu-dir", folder,
                            "--controller", "rmpct,ctc", "--stop-time", "2", "--out", out)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return folder, out, proc
