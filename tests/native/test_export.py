"""``export --fmu-kind native``: the SSPs carry the native FMUs, and hold.

The exported Jacobi-ready RMPC-T system, every block native, runs its whole 6 s in
libcosim and matches our Jacobi master's run of the same archive; the loop holds.
"""

from __future__ import annotations

import zipfile

import numpy as np
from fmpy import read_model_description

from fmus.runtime.design_data import load_design
from orchestrator.master import simulate
from orchestrator.ssp import read_ssp
from tests.export.conftest import run_cli
from tests.export.test_ssp import _libcosim, _mse_and_limits


def test_native_export_runs_its_whole_stop_time_in_libcosim(project_fmus, tmp_path):
    out = tmp_path / "export"
    proc = run_cli("export", "--fmu-dir", str(project_fmus), "--no-build", "--fmu-kind", "native", "-c", "rmpct",
                   "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "native FMUs: Ctc, Plant5R, Reference, Rmpc, RmpcT, RmpcTDC, TcpEstimator\n" in proc.stdout
    blocks = ("Plant5R", "Reference", "TcpEstimator", "RmpcT")
    with zipfile.ZipFile(out / "rmpct.ssp") as ssp:
        for name in blocks:
            ssp.extract(f"resources/{name}.fmu", tmp_path / "inside")
    for name in blocks:
        for fmu in (out / f"{name}.fmu", tmp_path / "inside" / "resources" / f"{name}.fmu"):
            assert "native C" in read_model_description(str(fmu)).generationTool, fmu
    scenario = read_ssp(out / "rmpct.ssp", tmp_path / "unpacked", master="jacobi")
    ours = simulate(scenario)
    theirs = _libcosim(out / "rmpct.ssp", scenario.n_steps, tmp_path / "libcosim.json")
    assert theirs["failed_step"] is None and len(theirs["times_ns"]) == scenario.n_steps == 6000
    plant = theirs["slaves"]["plant"]
    x = np.array(plant["samples"])[:, plant["names"].index("x")]
    assert np.max(np.abs(x[:-1] - ours["plant.x"][1:])) <= 1e-9  # the plant's outputs come at the step's end
    limits = _mse_and_limits(ours, load_design(out / "design.json"))
    assert limits["outside_X"] == limits["over_tau"] == limits["infeasible"] == 0, limits
