"""Fixtures of the orchestrator tests: the test FMUs (built once per session) and scenarios.

The FMUs are built with ``python -m pythonfmu build`` in subprocesses, so that the
builder's imports of the slave scripts do not land in this process's ``sys.modules``
(where they would shadow the scripts packed into the FMUs).
"""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest

FIXTURES = Path(__file__).parent / "fixtures"
SLAVES = {
    "OrchTestSource": "orch_test_source.py",
    "OrchTestGain": "orch_test_gain.py",
    "OrchTestIntegrator": "orch_test_integrator.py",
}


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Folder with OrchTestSource.fmu, OrchTestGain.fmu and OrchTestIntegrator.fmu."""
    out = tmp_path_factory.mktemp("orch_fmus")
    procs = [
        (script, subprocess.Popen([sys.executable, "-m", "pythonfmu", "build", "-f",
                                   str(FIXTURES / script), "-d", str(out)],
                                  cwd=out, stdout=subprocess.PIPE, stderr=subprocess.STDOUT))
        for script in SLAVES.values()
    ]
    for script, proc in procs:
        output, _ = proc.communicate(timeout=120)
        if proc.returncode != 0:
            pytest.fail(f"building {script} failed:\n{output.decode(errors='replace')}")
    for model in SLAVES:
        assert (out / f"{model}.fmu").is_file(), model
    return out


# The hand-computed test system:
#   source (step_start):   u = offset + slope * t
#   gain (step_start):     y = k * (u - fb),    u <- source.u, fb <- integrator.x
#   integrator (step_end): x(t + h) = x(t) + h * u,    u <- gain.y
LOOP = {
    "simulation": {
        "step_size": 0.1,
        "stop_time": 0.3,
        "order": ["source", "gain", "integrator"],
    },
    "components": {
        "source": {"fmu": "OrchTestSource.fmu", "output_time": "step_start",
                   "parameters": {"offset": 1.0, "slope": 2.0}},
        "gain": {"fmu": "OrchTestGain.fmu", "output_time": "step_start",
                 "parameters": {"k": 3.0}},
        "integrator": {"fmu": "OrchTestIntegrator.fmu", "parameters": {"x0": 0.5}},
    },
    "connections": [
        {"from": "source.u", "to": "gain.u"},
        {"from": "integrator.x", "to": "gain.fb"},
        {"from": "gain.y", "to": "integrator.u"},
    ],
}


@pytest.fixture
def loop_dict(fmu_dir: Path):
    """``loop_dict(**simulation_overrides)``: a deep copy of LOOP with fmu_dir set."""

    def make(**simulation: object) -> dict:
        d = copy.deepcopy(LOOP)
        d["simulation"]["fmu_dir"] = str(fmu_dir)
        d["simulation"].update(simulation)
        return d

    return make
