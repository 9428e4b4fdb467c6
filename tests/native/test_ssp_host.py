"""Exported systems whose every FMU is native, run by libcosim's C API in a process with no Python.

``export --fmu-kind native`` writes every system of the paper scenario (RMPC-T, RMPC, CTC,
CTC without feedforward, RMPC-T+DC) with reference, estimator, controller and plant all
native; the MPCs solve their QP with DAQP's C library. ``ssp_host.c`` (beside this file), compiled
against the libcosimc that ships in the libcosimpy wheel, runs each for its whole stop time
in a cleared environment: every step succeeds, the loop holds (no row outside X, no torque
over tau_max), and every output equals, bit for bit, libcosimpy's run of the same archive
(the same libcosim) but the wall-time diagnostic.
"""

from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmus.builder.native_fmu import compiler
from fmus.runtime.design_data import load_design
from orchestrator.ssp import read_ssp
from tests.export.conftest import STOP_TIME, WALL_TIME, run_cli
from tests.export.test_ssp import _libcosim

HOST_SOURCE = Path(__file__).with_name("ssp_host.c")
NATIVE_SYSTEMS = ("rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc")


@pytest.fixture(scope="module")
def ssp_host(tmp_path_factory) -> Path:
    import libcosimpy

    libdir = Path(libcosimpy.__file__).parent / "libcosimc"
    assert (libdir / "libcosimc.so").is_file(), f"libcosimpy ships no libcosimc.so in {libdir}"
    out = tmp_path_factory.mktemp("ssp_host") / "ssp_host"
    subprocess.run([compiler(), "-std=c11", "-O2", "-Wall", "-Wextra", "-Werror", str(HOST_SOURCE), "-o", str(out),
                    f"-L{libdir}", "-lcosimc", f"-Wl,-rpath,{libdir}", "-ldl"], check=True)
    return out


@pytest.fixture(scope="module")
def native_export(project_fmus, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("native_export")
    proc = run_cli("export", "--fmu-dir", str(project_fmus), "--no-build", "--fmu-kind", "native", "-c",
                   ",".join(NATIVE_SYSTEMS), "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    return out


def host_run(host: Path, ssp: Path, steps: int) -> tuple[list[str], np.ndarray]:
    proc = subprocess.run([str(host), str(ssp), str(steps)], capture_output=True, text=True, env={}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    header, *rows = proc.stdout.splitlines()
    return header.split(), np.array([[float(v) for v in row.split()] for row in rows])


@pytest.mark.parametrize("variant", NATIVE_SYSTEMS)
def test_a_native_system_runs_its_whole_stop_time_in_a_c_host_without_python(native_export, ssp_host, tmp_path,
                                                                              variant):
    ssp = native_export / f"{variant}.ssp"
    with zipfile.ZipFile(ssp) as archive:
        fmus = [n for n in archive.namelist() if n.endswith(".fmu")]
        archive.extractall(tmp_path / "archive", members=fmus)
    assert len(fmus) == 4
    for fmu in fmus:  # every block native: nothing here needs an interpreter
        assert "native C" in read_model_description(str(tmp_path / "archive" / fmu)).generationTool, fmu
    scenario = read_ssp(ssp, tmp_path / "unpacked", master="jacobi")
    assert scenario.stop_time == STOP_TIME and scenario.n_steps == 6000
    names, rows = host_run(ssp_host, ssp, scenario.n_steps)
    assert rows.shape == (scenario.n_steps, len(names))
    column = {n: rows[:, i] for i, n in enumerate(names)}
    design = load_design(native_export / "design.json")
    X = design.sets["X"]
    state = np.column_stack([column[f"plant.{n}"] for n in ("x", "y", "vx", "vy")])
    outside = np.max(state @ X.H.T - X.h, axis=1) > 1e-9
    torques = np.abs(np.column_stack([column["controller.tau1"], column["controller.tau2"]]))
    assert not np.any(outside) and np.all(torques <= design.tau_max + 1e-9)
    assert np.ptp(column["plant.x"]) > 0.4  # the robot tracked the figure
    theirs = _libcosim(ssp, scenario.n_steps, tmp_path / "libcosimpy.json")  # the same archive from Python
    assert theirs["failed_step"] is None
    compared = 0
    for slave, data in theirs["slaves"].items():
        samples = np.array(data["samples"])
        for j, name in enumerate(data["names"]):
            key = f"{slave}.{name}"
            if key in column and name not in WALL_TIME:
                np.testing.assert_array_equal(column[key], samples[:, j], err_msg=key)
                compared += 1
    assert compared == len([n for n in names if n.rsplit(".", 1)[1] not in WALL_TIME]) > 40
