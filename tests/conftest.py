"""Session fixtures shared by the test packages: the project's FMUs, built once.

The FMUs are built by the project's own command (``python -m fmus build``) in a subprocess
into a session folder, exactly as a user builds them.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def project_fmus(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder holding every FMU of the project (and the design.json they embed)."""
    out = tmp_path_factory.mktemp("project_fmus")
    proc = subprocess.run([sys.executable, "-m", "fmus", "build", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        pytest.fail(f"python -m fmus build failed:\n{proc.stdout}\n{proc.stderr}")
    return out


@contextlib.contextmanager
def fmu_instance(fmu_dir: Path, model: str, tmp_path: Path, parameters: dict | None = None,
                 initialise: bool = True, name: str | None = None):
    """An initialised instance of ``model`` through the FMI interface (closed on exit)."""
    from orchestrator.fmu import FMUInstance

    inst = FMUInstance(fmu_dir / f"{model}.fmu", name or model.lower(), tmp_path / f"unzip_{name or model}")
    try:
        inst.setup_experiment(0.0)
        if parameters:
            inst.set_parameters(parameters)
        if initialise:
            inst.enter_initialization_mode()
            inst.exit_initialization_mode()
        yield inst
    finally:
        inst.close()
