"""The Monte-Carlo campaign: perturbations, the result file, Dask workers killed mid-way, bad input."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from analysis.campaign import summarise_campaign
from fmus.runtime.robot import REAL
from orchestrator.campaigns import sweep
from orchestrator.campaigns.result_file import lock_folder
from robot_cosim.campaigns.faults import FaultModel, injected_fault
from robot_cosim.campaigns.samples import (
    INERTIA_NAMES,
    LENGTH_NAMES,
    MASS_NAMES,
    MODELS,
    PerturbationModel,
    SampleMetrics,
    perturbation_for,
)
from robot_cosim.cli import main as orchestrator_main

from .conftest import paper_scenario

ROOT = Path(__file__).resolve().parents[2]


# --------------------------------------------------------------------------------------
# perturbations


def test_design_perturbation_is_reproducible_bounded_and_per_group(project_fmus):
    scenario = paper_scenario(project_fmus)
    perturb = perturbation_for(scenario, "design")
    real = REAL.as_dict()
    seen = set()
    for sid in range(60):
        p = perturb(sid, 7)
        assert p == perturb(sid, 7)  # a sample is reproducible on its own
        plant = p["plant"]
        for name in (*MASS_NAMES, *INERTIA_NAMES):
            assert abs(plant[name] / real[name] - 1.0) <= 0.10 + 1e-12, name
        for name in LENGTH_NAMES:
            assert abs(plant[name] - real[name]) <= 0.25e-3 + 1e-12, name
        assert abs(plant["x0"] - 0.0) <= 5e-3 and abs(plant["y0"] - 0.95) <= 5e-3
        assert p["estimator"]["counts_per_revolution"] in (0, 2 ** 14, 2 ** 16, 2 ** 18)
        ref = p["reference"]  # a time shift of the 1 Hz / 2 Hz figure: phase_y = 2 phase_x
        assert math.isclose(math.cos(ref["phase_y"]), math.cos(2 * ref["phase_x"]), abs_tol=1e-9)
        seen.add(plant["m_c"])
    assert len(seen) == 60
    assert perturb(3, 7) != perturb(3, 8)
    # the groups draw from their own streams: other length bounds leave the masses alone
    wider = perturbation_for(scenario, PerturbationModel("wide", "test", length_abs=(-1e-3, 1e-3)))
    assert wider(5, 7)["plant"]["m_c"] == perturb(5, 7)["plant"]["m_c"]
    assert wider(5, 7)["plant"]["L1"] != perturb(5, 7)["plant"]["L1"]
    assert wider(5, 7)["estimator"] == perturb(5, 7)["estimator"]


def test_fault_family_draws_one_fault_per_sample_without_moving_the_other_draws(project_fmus):
    scenario = paper_scenario(project_fmus)
    plain, faulty = perturbation_for(scenario, "design"), perturbation_for(scenario, "design", FaultModel())
    kinds = set()
    for sid in range(80):
        p, q = plain(sid, 3), faulty(sid, 3)
        assert q["plant"] == p["plant"] and q["reference"] == p["reference"]  # the fault has its own stream
        assert q["estimator"]["counts_per_revolution"] == p["estimator"]["counts_per_revolution"]
        est = q["estimator"]
        assert set(est) == {"counts_per_revolution", "fault_joint", "fault_stuck_after", "fault_drop_every",
                            "fault_noise_after", "fault_noise_std", "fault_noise_seed", "fault_jump_at",
                            "fault_jump_size"}  # every sample the same columns
        kind, joint = injected_fault(est)
        kinds.add(kind)
        times = [est[k] for k in ("fault_stuck_after", "fault_noise_after", "fault_jump_at") if est[k] >= 0]
        if kind == "drop":
            assert times == [] and 0.5 <= 0.01 * est["fault_drop_every"] <= 5.5 and joint == 0
        else:
            assert len(times) == 1 and 0.5 <= times[0] <= 5.5 and joint in (1, 2)
        if kind == "noise":
            assert 1e-3 <= est["fault_noise_std"] <= 3e-2
        if kind == "jump":
            assert 0.01 <= abs(est["fault_jump_size"]) <= 0.1
    assert kinds == {"stuck", "drop", "noise", "jump"}
    stuck_only = perturbation_for(scenario, "nominal", FaultModel(kinds=("stuck",)))
    assert {injected_fault(stuck_only(s, 0)["estimator"])[0] for s in range(20)} == {"stuck"}
    short = perturbation_for(paper_scenario(project_fmus, stop_time=2.0), "design", FaultModel())
    assert all(max(v for k, v in short(s, 0)["estimator"].items() if k.endswith(("_after", "_at")))
               <= 1.5 for s in range(40))  # capped 0.5 s before the stop time
    with pytest.raises(ValueError, match="stuk"):
        FaultModel(kinds=("stuk",))


def test_sweep_with_faults_reports_them(project_fmus, tmp_path):
    out = tmp_path / "faults"
    cmd = _command(project_fmus, out, "--samples", "4", "--controller", "rmpct", "--workers", "1",
                   "--stop-time", "1.5", "--faults", "stuck,jump")
    proc = _run(cmd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _raw_rows(out / sweep.CSV_NAME)
    assert {r["fault_injected"] for r in rows} <= {"stuck", "jump"}
    for r in rows:  # each fault acts before the (shortened) end and is detected
        assert r["fault.detected"] == "1" and r["violations.state_outside_X"] == "0", r
    f = json.loads((out / "summary.json").read_text())["controllers"]["rmpct"]["faults"]
    assert f["injected"] == f["detected"] == 4 and f["false_alarms"] == 0 and f["missed"] == 0
    assert "false alarms" in proc.stdout and "sensor faults" in proc.stdout
    assert json.loads((out / "campaign.json").read_text())["identity"]["faults"]["kinds"] == ["stuck", "jump"]


def test_beyond_perturbation_scales_every_mass_together(project_fmus):
    perturb = perturbation_for(paper_scenario(project_fmus), "beyond")
    real = REAL.as_dict()
    for sid in range(20):
        plant = perturb(sid, 0)["plant"]
        ratios = np.array([plant[n] / real[n] for n in (*MASS_NAMES, *INERTIA_NAMES)])
        assert 1.0 * 0.98 - 1e-12 <= ratios.min() and ratios.max() <= 5.0 * 1.02 + 1e-12
        assert ratios.max() / ratios.min() <= 1.02 / 0.98 + 1e-12
    assert MODELS["beyond"].common_scale == (1.0, 5.0)


# --------------------------------------------------------------------------------------
# the worker side, in this process


def _switching_perturbation(sample_id, seed):
    """Sample 0 sets parameters that sample 1 does not: the worker must restore them."""
    if sample_id == 0:
        return {"estimator": {"fault_drop_every": 3}, "plant": {"m_c": 0.7}, "controller": {"tau_max": 150.0}}
    return {"plant": {"m_c": 0.55}}


def test_reset_between_samples_equals_a_fresh_run(project_fmus):
    scenario = paper_scenario(project_fmus, stop_time=1.0)
    metrics = SampleMetrics(str(project_fmus / "design.json"))
    first = sweep.run_sample(scenario, "rmpct", 0, 0, _switching_perturbation, metrics)
    second = sweep.run_sample(scenario, "rmpct", 1, 0, _switching_perturbation, metrics)
    fresh, error = sweep.rerun_sample(scenario, "rmpct", 1, 0, _switching_perturbation)
    assert error is None and first["status"] == second["status"] == "ok"
    expected = metrics(fresh, {"variant": "rmpct", "parameters": _switching_perturbation(1, 0),
                               "scenario": scenario.with_variant("rmpct")})
    assert first["mse"] != second["mse"]
    for key in ("mse", "mse_estimated", "max_error", "w_gauge_max", "v_gauge_max", "max_abs_tau"):
        assert second[key] == expected[key], key


def test_result_file_tolerates_a_truncated_last_line(tmp_path):
    path = tmp_path / sweep.CSV_NAME
    header = ",".join((*sweep.FIXED_COLUMNS, "mse")) + "\n"
    rows = ["0,rmpct,1,ok,,0.1,1e-5\n", "1,rmpct,1,ok,,0.1,2e-5\n"]
    path.write_text(header + "".join(rows) + "2,rmpct,1,o")
    head, complete, valid = sweep.read_rows(path)
    assert [r["sample_id"] for r in complete] == ["0", "1"] and valid == len(header + "".join(rows))
    path.write_text(header + "".join(rows) + "2,rmpct,1,ok,,0.1\n")  # a full line, too few fields
    assert [r["sample_id"] for r in sweep.read_rows(path)[1]] == ["0", "1"]
    path.write_text(header + rows[0] + "1,rmpct\n" + rows[1])  # damage in the middle is an error
    with pytest.raises(sweep.CampaignError, match="line 3"):
        sweep.read_rows(path)
    path.write_text("a,b\n1,2\n")
    with pytest.raises(sweep.CampaignError, match="not a campaign file"):
        sweep.read_rows(path)


def _bad_names(sample_id, seed):
    return {"plant": {"no_such_parameter": 1.0}}


def test_a_perturbation_naming_an_unknown_parameter_is_refused(project_fmus, tmp_path):
    scenario = paper_scenario(project_fmus, stop_time=0.1)
    campaign = sweep.Campaign(scenario, ("rmpct",), 2, 0, _bad_names, SampleMetrics("unused"))
    with pytest.raises(sweep.CampaignError, match="no_such_parameter"):
        sweep.validate_campaign(campaign)


def test_an_unreachable_scheduler_is_a_clear_error():
    with pytest.raises(sweep.CampaignError, match="cannot connect to the Dask scheduler at tcp://127.0.0.1:1"):
        with sweep.open_client(scheduler="tcp://127.0.0.1:1", timeout=1.0):
            pass


# --------------------------------------------------------------------------------------
# the command


def _command(project_fmus, out, *extra):
    return [sys.executable, "-m", "orchestrator", "sweep", "--no-build", "--fmu-dir", str(project_fmus),
            "--out", str(out), *extra]


def _raw_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _run(cmd, timeout=180):
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def test_sweep_command_writes_the_campaign_and_resumes(project_fmus, tmp_path):
    out = tmp_path / "campaign"
    cmd = _command(project_fmus, out, "--samples", "3", "--controller", "rmpct,ctc-nff", "--workers", "1",
                   "--stop-time", "0.3", "--seed", "5")
    proc = _run(cmd)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = _raw_rows(out / sweep.CSV_NAME)
    assert sorted((r["variant"], r["sample_id"]) for r in rows) == sorted(
        (c, str(s)) for c in ("rmpct", "ctc-nff") for s in range(3))
    for r in rows:  # perturbed values and metrics are in the row
        assert r["seed"] == "5" and r["status"] == "ok" and float(r["plant.m_c"]) > 0
        assert r["mse"] and r["violations.torque_over_limit"] == "0"
        if r["variant"] == "rmpct":  # (the high-gain CTC may overshoot X from the offset start)
            assert r["violations.state_outside_X"] == "0" and r["within_design"] == "1"
            assert r["infeasible_steps"] == "0" and r["tube_violations"] == "0"
    summary = json.loads((out / "summary.json").read_text())
    rmpct = summary["controllers"]["rmpct"]
    assert rmpct["samples"] == 3 and rmpct["violation_rate"] == 0 and rmpct["feasibility_rate"] == 1
    assert summary["controllers"]["ctc-nff"]["feasibility_rate"] is None
    assert set(rmpct["mse"]) >= {"p5", "p50", "p95", "mean"}
    # the summary comes from the columns the command read back; the same as from every column of every row
    full = json.loads(json.dumps(summarise_campaign(sweep.read_rows(out / sweep.CSV_NAME)[1])))
    assert summary["controllers"] == full["controllers"]
    timing = summary["settings"]["timing"]  # the phases the benchmark's throughput comes from
    assert timing["cluster_start_s"] > 0 and timing["warmup_s"] > 0 and timing["samples_s"] > 0
    assert 50 < timing["client_peak_rss_mib"] < 2000 and "client peak memory" in proc.stdout
    assert math.isclose(timing["samples_per_s"], 6 / timing["samples_s"])
    assert summary["settings"]["wall_time_s"] > timing["cluster_start_s"] + timing["samples_s"]
    for name in ("mse_distribution.png", "worst_rmpct.png", "worst_ctc-nff.png", "campaign.json"):
        assert (out / name).stat().st_size > 0, name
    assert "violations" in proc.stdout and "RMPC-T" in proc.stdout
    before = (out / sweep.CSV_NAME).read_bytes()

    again = _run(cmd)  # resumes: nothing left to do
    assert again.returncode == 0, again.stderr[-3000:]
    assert "6 already done" in again.stderr + again.stdout
    timing = json.loads((out / "summary.json").read_text())["settings"]["timing"]
    assert timing["samples_per_s"] is None and timing["warmup_s"] == 0.0  # nothing to run, no warm-up
    assert (out / sweep.CSV_NAME).read_bytes() == before

    other = _run(cmd[:-2] + ["--seed", "6"])  # another campaign in the same folder: refused
    assert other.returncode == 1
    assert other.stderr.strip().splitlines()[-1].startswith("error: ") and "seed" in other.stderr
    assert (out / sweep.CSV_NAME).read_bytes() == before


def test_killed_worker_loses_no_sample_and_a_rerun_completes(project_fmus, tmp_path):
    """Two workers; one is killed after the first row is on disk; the same command again
    (and once more after cutting the file short mid-row) leaves every sample exactly once."""
    import logging

    from distributed import Client, LocalCluster

    samples = 12
    out = tmp_path / "campaign"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        cmd = _command(project_fmus, out, "--samples", str(samples), "--controller", "rmpct",
                       "--scheduler", cluster.scheduler_address, "--stop-time", "2.0")
        proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        csv_path = out / sweep.CSV_NAME
        killed, rows_at_kill, deadline = None, None, time.monotonic() + 120
        while proc.poll() is None and time.monotonic() < deadline:
            if csv_path.exists() and csv_path.read_bytes().count(b"\n") >= 2:  # header + one row
                busy = [w for w, keys in client.processing().items() if keys]
                if busy:
                    rows_at_kill = csv_path.read_bytes().count(b"\n") - 1
                    killed = busy[0]
                    try:
                        client.run(os._exit, 1, workers=[killed])
                    except Exception:  # noqa: BLE001 - the worker dies before it answers
                        pass
                    break
            time.sleep(0.002)
        stdout, stderr = proc.communicate(timeout=180)
        assert killed is not None, f"no worker was busy after the first row (exit {proc.returncode}): {stderr[-2000:]}"
        assert rows_at_kill < samples
        print(f"killed {killed} with {rows_at_kill} of {samples} rows on disk; first run exit {proc.returncode}")
        # the first run either recovered (Dask re-ran the lost task) or reports what it could not run
        assert proc.returncode in (0, 1), stderr[-3000:]
        if proc.returncode == 1:
            assert "re-run the same command" in stderr.strip().splitlines()[-1]

        rerun = _run(cmd)
        assert rerun.returncode == 0, rerun.stderr[-3000:]
        rows = _raw_rows(csv_path)
        assert sorted(int(r["sample_id"]) for r in rows) == list(range(samples))  # each exactly once
        assert all(r["status"] == "ok" for r in rows)
        by_id = {r["sample_id"]: r for r in rows}

        # a crash while writing: the last two rows gone and half a row left behind
        lines = csv_path.read_bytes().split(b"\n")
        kept = b"\n".join(lines[:-3]) + b"\n"
        csv_path.write_bytes(kept + lines[-3][: len(lines[-3]) // 2])
        again = _run(cmd)
        assert again.returncode == 0, again.stderr[-3000:]
        rows = _raw_rows(csv_path)
        assert sorted(int(r["sample_id"]) for r in rows) == list(range(samples))
        for r in rows:  # the re-run samples reproduce their first results exactly
            assert r["mse"] == by_id[r["sample_id"]]["mse"]
    summary = summarise_campaign(rows)
    assert summary["controllers"]["rmpct"]["samples"] == samples


# --------------------------------------------------------------------------------------
# bad input: one line on stderr, exit 1, nothing written


@pytest.mark.parametrize("args, message", [
    (["--samples", "0"], "--samples must be at least 1"),
    (["--samples", "2", "--workers", "0"], "--workers must be at least 1"),
    (["--samples", "2", "--seed", "-1"], "--seed must be a non-negative integer"),
    (["--samples", "2", "--stop-time", "-1"], "--stop-time must be a positive"),
    (["--samples", "2", "--stop-time", "nan"], "--stop-time must be a positive"),
    (["--samples", "2", "--controller", "nope"], "unknown controller/variant nope"),
    (["missing.toml", "--samples", "2"], "does not exist"),
    (["--samples", "2", "--stop-time", "0.005"], "stop_time"),
    (["--samples", "2", "--scheduler", "not-an-address"], "cannot connect to the Dask scheduler"),
    (["--samples", "2", "--faults", "stuck,wobble"], "--faults: unknown fault kind(s) wobble"),
])
def test_bad_input_is_one_line_and_writes_nothing(project_fmus, tmp_path, capsys, args, message):
    out = tmp_path / "campaign"
    code = orchestrator_main(["sweep", "--no-build", "--fmu-dir", str(project_fmus), "--out", str(out), *args])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1
    assert len(err) == 1 and err[0].startswith("error: ") and message in err[0], err
    assert not out.exists()


def test_out_being_a_file_is_refused(project_fmus, tmp_path, capsys):
    out = tmp_path / "a-file"
    out.write_text("keep me")
    code = orchestrator_main(["sweep", "--no-build", "--fmu-dir", str(project_fmus), "--out", str(out),
                              "--samples", "2"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and "is a file" in err[0]
    assert out.read_text() == "keep me"


def test_unknown_perturbation_model_is_an_argument_error(project_fmus, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        orchestrator_main(["sweep", "--samples", "2", "--perturbation", "huge", "--out", str(tmp_path / "c")])
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_a_second_sweep_on_the_same_folder_is_refused(project_fmus, tmp_path):
    scenario = paper_scenario(project_fmus, stop_time=0.1)
    campaign = sweep.Campaign(scenario, ("rmpct",), 2, 0, perturbation_for(scenario),
                              SampleMetrics(str(project_fmus / "design.json")))
    out = tmp_path / "campaign"
    out.mkdir()
    held = lock_folder(out)  # what a running sweep holds
    try:
        with pytest.raises(sweep.CampaignError, match="another sweep is writing"):
            sweep.run_campaign(campaign, out, client=None)
    finally:
        held.close()
    assert not (out / sweep.CSV_NAME).exists() and not (out / sweep.META_NAME).exists()
