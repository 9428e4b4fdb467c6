"""The calibration perturbation of a campaign (``sweep --calibration``): each sample's estimator calibrated."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus.calibration import CalibrationError
from fmus.runtime.design_data import load_design
from fmus.runtime.robot import GEOMETRY_NAMES, REAL
from robot_cosim.campaigns.calibration import DEFAULT_CALIBRATION, CalibrationModel, parse_calibration
from robot_cosim.campaigns.samples import perturbation_for
from robot_cosim.cli import main as orchestrator_main

from .conftest import paper_scenario

ROOT = Path(__file__).resolve().parents[2]


def test_each_sample_calibrates_its_own_plant_and_leaves_the_other_draws_alone(project_fmus):
    scenario, design = paper_scenario(project_fmus), load_design(project_fmus / "design.json")
    plain = perturbation_for(scenario, "design")
    calibrated = perturbation_for(scenario, "design", calibration=DEFAULT_CALIBRATION.bind(design))
    identified = design.robot_parameters("identified")
    geometries = set()
    for sid in range(4):
        p, q = calibrated(sid, 3), plain(sid, 3)
        assert p == calibrated(sid, 3)  # reproducible on its own
        assert p["plant"] == q["plant"] and p["reference"] == q["reference"]  # the other streams unchanged
        assert {k: v for k, v in p["estimator"].items() if k not in GEOMETRY_NAMES} == q["estimator"]
        real = {n: p["plant"].get(n, getattr(REAL, n)) for n in GEOMETRY_NAMES}  # the sample's perturbed lengths
        error = np.array([p["estimator"][n] - real[n] for n in GEOMETRY_NAMES])
        start = np.array([getattr(identified, n) - real[n] for n in GEOMETRY_NAMES])
        assert np.abs(start).max() > 4.5e-3 and np.abs(error).max() < 1e-3, error  # 5 mm off before
        geometries.add(p["estimator"]["a1x"])
    assert len(geometries) == 4
    # a near-exact tracker: the calibration returns the sample's plant, perturbed link lengths included
    exact = perturbation_for(scenario, "design", calibration=parse_calibration("poses=30,sigma=1e-12,counts=0")
                             .bind(design))(1, 3)
    assert all(abs(exact["estimator"][n] - exact["plant"].get(n, getattr(REAL, n))) < 1e-9 for n in GEOMETRY_NAMES)
    assert exact["plant"]["L1"] != REAL.L1


def test_the_option_reads_ranges_over_the_defaults():
    assert parse_calibration("default") == DEFAULT_CALIBRATION == CalibrationModel()
    model = parse_calibration("poses=20:40, counts=0/65536")
    assert model == CalibrationModel(poses=(20, 40), sigma=DEFAULT_CALIBRATION.sigma, encoder_counts=(0, 65536))
    assert parse_calibration("sigma=2e-5").sigma == (2e-5, 2e-5)
    assert model.bounds() == {"poses": [20, 40], "sigma": [5e-6, 1e-4], "encoder_counts": [0, 65536]}


@pytest.mark.parametrize("text, words", [
    ("poses=5:50", "--calibration poses must be an integer of at least 8"),
    ("poses=40:20", "LO <= HI"),
    ("sigma=0:1e-4", "sigma > 0"),
    ("sigma=1e-5:nan", "--calibration sigma (the tracker noise) must be a finite number"),
    ("counts=1", "--calibration counts (the encoder resolution) must be 0 (ideal) or at least 2"),
    ("poses=ten", "--calibration poses: 'ten' is not integers separated by ':'"),
    ("poses=1:2:3", "give LO:HI"),
    ("tracker=1", "cannot read 'tracker=1'"),
])
def test_a_bad_option_is_one_line_before_anything_is_built(tmp_path, capsys, text, words):
    with pytest.raises(CalibrationError, match=words.replace("(", r"\(").replace(")", r"\)")):
        parse_calibration(text)
    code = orchestrator_main(["sweep", "--samples", "1", "--fmu-dir", str(tmp_path / "fmus"), "--out",
                              str(tmp_path / "out"), "--calibration", text])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: ") and words in lines[0], lines
    assert not (tmp_path / "fmus").exists() and not (tmp_path / "out").exists()


def test_a_campaign_with_the_calibrated_estimator_loses_the_estimation_floor(project_fmus, tmp_path):
    out = tmp_path / "campaign"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "sweep", "--no-build", "--fmu-dir", str(project_fmus),
                           "--out", str(out), "--samples", "2", "--controller", "ctc", "--workers", "1",
                           "--stop-time", "1.5", "--perturbation", "nominal", "--calibration",
                           "poses=30:50,sigma=1e-5:2e-5,counts=0"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "and a calibrated estimator" in proc.stdout
    with open(out / "campaign.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    for r in rows:  # the estimator ran on the calibrated geometry: the identified one's 4e-5 m² floor is gone
        assert abs(float(r["estimator.a1x"]) - REAL.a1x) < 1e-3 and float(r["mse"]) < 1e-6, r["mse"]
    assert rows[0]["estimator.a1x"] != rows[1]["estimator.a1x"]
    identity = json.loads((out / "campaign.json").read_text())["identity"]
    assert identity["calibration"] == {"poses": [30, 50], "sigma": [1e-5, 2e-5], "encoder_counts": [0]}
