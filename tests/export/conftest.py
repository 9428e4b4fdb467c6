"""Fixtures of the export tests: the paper and the transient scenario exported as SSP archives (6 s)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
STOP_TIME = 6.0
#: Outputs that measure wall time: they differ between any two runs.
WALL_TIME = ("compute_time", "solve_time")


def run_cli(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python -m orchestrator ARGS`` in a subprocess (FMUs load into its interpreter)."""
    return subprocess.run([sys.executable, "-m", "orchestrator", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def _export(project_fmus, out: Path, *scenario: str) -> Path:
    proc = run_cli("export", *scenario, "--fmu-dir", str(project_fmus), "--no-build", "--out", str(out))
    if proc.returncode != 0:
        pytest.fail(f"python -m orchestrator export failed:\n{proc.stdout}\n{proc.stderr}")
    return out


@pytest.fixture(scope="session")
def exported(project_fmus, tmp_path_factory) -> Path:
    """``python -m orchestrator export`` of the paper scenario (every variant, both masters)."""
    return _export(project_fmus, tmp_path_factory.mktemp("export"))


@pytest.fixture(scope="session")
def exported_transient(project_fmus, tmp_path_factory) -> Path:
    """``python -m orchestrator export`` of the transient scenario."""
    return _export(project_fmus, tmp_path_factory.mktemp("export_transient"),
                   str(ROOT / "robot_cosim" / "scenarios" / "transient.toml"))
