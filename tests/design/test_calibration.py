"""The kinematic calibration (fmus.calibration), the design's ``[sets] V_widening`` and ``orchestrator calibrate``."""

import dataclasses
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from fmus.calibration import (
    MIN_POSES,
    CalibrationError,
    calibrate,
    check_poses,
    estimate_std,
    geometry_jacobian,
    identify,
    position_errors,
    simulate_measurements,
    v_widening,
)
from fmus.calibration.widening import DIFFERENCE_STEP, _estimators
from fmus.design.config import DesignError, design_config_sha256, load_design_config
from fmus.design.robot_sets import estimation_error_set
from fmus.runtime.robot import GEOMETRY_NAMES, forward_kinematics, inverse_kinematics, joint_rates
from robot_cosim.cli import main

ROOT = Path(__file__).resolve().parents[2]
PAYLOAD_CONFIG = ROOT / "examples" / "payload.toml"


@pytest.fixture(scope="module")
def config():
    return load_design_config()


def geometry(p) -> np.ndarray:
    return np.array([getattr(p, n) for n in GEOMETRY_NAMES])


def test_the_geometry_jacobian_is_the_derivative_of_the_forward_kinematics(config):
    p, h = config.identified, 1e-6
    q1, q2 = inverse_kinematics(p, 0.12, 0.85)
    tcp, d_theta, d_q = geometry_jacobian(p, q1, q2)
    assert np.allclose(tcp, forward_kinematics(p, q1, q2), rtol=0, atol=1e-15)
    for k, name in enumerate(GEOMETRY_NAMES):
        up, down = (forward_kinematics(p.with_values(**{name: getattr(p, name) + s}), q1, q2) for s in (h, -h))
        assert np.allclose(d_theta[:, k], np.subtract(up, down) / (2 * h), rtol=0, atol=1e-8), name
    for k, dq in enumerate(((h, 0.0), (0.0, h))):
        up = forward_kinematics(p, q1 + dq[0], q2 + dq[1])
        down = forward_kinematics(p, q1 - dq[0], q2 - dq[1])
        assert np.allclose(d_q[:, k], np.subtract(up, down) / (2 * h), rtol=0, atol=1e-8)


def test_noise_free_measurements_with_fine_encoders_recover_the_real_geometry(config):
    data = simulate_measurements(config, 30, sigma=0.0, counts_per_revolution=2**40, seed=2)
    calibration = identify(data, config.identified, config.assembly_mode_sign)
    start_error = np.abs(geometry(config.identified) - geometry(config.real)).max()
    assert start_error == pytest.approx(5e-3)
    assert np.abs(calibration.values - geometry(config.real)).max() <= 1e-9 * np.abs(geometry(config.real)).max()
    assert calibration.rank == len(GEOMETRY_NAMES) and calibration.unobservable.shape == (0, 8)
    assert calibration.residual_rms < 1e-10 < 1e-3 < calibration.start_residual_rms
    assert calibration.geometry.m_c == config.identified.m_c  # the inertial parameters are the start's


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_a_20_um_tracker_the_estimate_is_within_a_few_standard_errors(config, seed):
    data = simulate_measurements(config, 50, sigma=2e-5, seed=seed)
    calibration = identify(data, config.identified, config.assembly_mode_sign)
    error = calibration.values - geometry(config.real)
    assert np.all(np.abs(error) <= 4 * calibration.standard_errors), error / calibration.standard_errors
    assert error @ np.linalg.solve(calibration.covariance, error) < 26.1  # chi2(8) at 0.999
    assert 0.6 < calibration.chi2_per_dof < 1.5
    assert 1e-5 < calibration.residual_rms < 3e-5  # the tracker's 20 um per axis
    assert np.all(calibration.standard_errors < 1e-3)  # 0.2 mm at most, against the 5 mm of the start


def test_standard_errors_shrink_as_one_over_the_root_of_the_poses(config):
    small, large = (identify(simulate_measurements(config, n, sigma=2e-5, seed=4), config.identified).standard_errors
                    for n in (25, 100))
    ratio = small / large
    assert np.all((1.6 < ratio) & (ratio < 2.5)), ratio
    assert 1.8 < np.median(ratio) < 2.2


@pytest.mark.parametrize("counts", [0, 2**12])
def test_the_covariance_predicts_the_spread_of_the_estimates_over_campaigns(config, counts):
    # ideal encoders: the tracker's noise alone; 2^12 counts: the encoders' rounding dominates
    runs = [identify(simulate_measurements(config, 20, sigma=2e-5, counts_per_revolution=counts, seed=seed),
                     config.identified) for seed in range(30)]
    spread = np.std([r.values for r in runs], axis=0, ddof=1)
    predicted = np.sqrt(np.mean([r.standard_errors ** 2 for r in runs], axis=0))
    assert np.all((0.65 < spread / predicted) & (spread / predicted < 1.5)), spread / predicted


def test_a_campaign_that_cannot_see_every_parameter_reports_the_rank_and_the_hidden_directions(config):
    data = simulate_measurements(config, 10, sigma=2e-5, seed=0)
    two_poses = dataclasses.replace(data, **{name: np.repeat(getattr(data, name)[:2], 5, axis=0)
                                             for name in ("poses", "tcp", "joints")})
    calibration = identify(two_poses, config.identified)
    assert calibration.rank == 4 and calibration.unobservable.shape == (4, 8)
    # the covariance lives on the identifiable subspace: nothing along the hidden directions
    assert np.abs(calibration.covariance @ calibration.unobservable.T).max() < 1e-20
    assert np.all(np.isfinite(calibration.standard_errors))


def test_calibrate_refuses_a_campaign_that_cannot_see_every_parameter(config):
    """Its hidden directions have no variance, so V could not be widened for them: no design file is made."""
    from fmus.calibration.campaign import require_full_rank

    data = simulate_measurements(config, 10, sigma=2e-5, seed=0)
    two_poses = dataclasses.replace(data, **{name: np.repeat(getattr(data, name)[:2], 5, axis=0)
                                             for name in ("poses", "tcp", "joints")})
    with pytest.raises(CalibrationError, match=r"determine 4 of the 8 geometric parameters \(unobservable: "):
        require_full_rank(identify(two_poses, config.identified))
    full = identify(data, config.identified)
    assert require_full_rank(full) is full


def test_the_widening_is_k_standard_deviations_of_the_estimate_over_x(config):
    calibration = identify(simulate_measurements(config, 30, sigma=2e-5, seed=1), config.identified)
    calibrated = load_design_config(overrides={"robot.identified": {n: getattr(calibration.geometry, n)
                                                                    for n in GEOMETRY_NAMES}})
    std = estimate_std(calibrated, calibration.covariance)
    assert std.shape[1] == 4 and len(std) == 4 * estimation_error_set(calibrated).n_samples // 9  # 4 speed corners
    w3 = v_widening(calibrated, calibration.covariance, 3.0)
    assert np.array_equal(w3, 3.0 * std.max(axis=0)) and np.all(w3 > 0)
    assert np.allclose(v_widening(calibrated, calibration.covariance, 1.5), w3 / 2, rtol=1e-15, atol=0)
    assert np.all(v_widening(calibrated, np.zeros((8, 8))) == 0.0)
    # the position rows agree with the exact Jacobian of the forward kinematics (the differences' check)
    x, y = calibrated.polygon[0]
    q1, q2 = inverse_kinematics(calibrated.identified, x, y)
    G = geometry_jacobian(calibrated.identified, q1, q2)[1]
    exact = np.sqrt(np.einsum("jk,kl,jl->j", G, calibration.covariance, G))
    assert np.any(np.all(np.isclose(std[:, :2], exact, rtol=1e-6, atol=0), axis=1))
    # the velocity rows (from the two unit velocities) agree with the differences at a corner of the speed box
    v = calibrated.speed_max
    dq = joint_rates(calibrated.identified, x, y, v, -v, q1, q2)
    S = np.array([np.subtract(up.state_from_joints(q1, q2, *dq), down.state_from_joints(q1, q2, *dq))
                  for up, down in _estimators(calibrated.identified, calibrated.assembly_mode_sign)]).T
    direct = np.sqrt(np.einsum("jk,kl,jl->j", S, calibration.covariance, S)) / (2 * DIFFERENCE_STEP)
    assert np.any(np.all(np.isclose(std, direct, rtol=1e-6, atol=0), axis=1))


def test_the_widening_alone_covers_the_true_estimation_error_left_after_calibration():
    # |S_j (θ̂ − θ)| <= √(S_j C S_jᵀ) √((θ̂ − θ)ᵀ C⁻¹ (θ̂ − θ)) at every sample, and the last factor is below
    # √χ²₈(0.999) = 5.11 with probability 0.999: k = 5.11 bounds the true error over all of X at once
    coarse = {"sampling.estimation_grid": [11, 9]}
    for seed in range(5):
        config = load_design_config(overrides=coarse)
        calibration = identify(simulate_measurements(config, 20, sigma=2e-5, seed=seed), config.identified)
        calibrated = load_design_config(overrides={**coarse, "robot.identified": {
            n: getattr(calibration.geometry, n) for n in GEOMETRY_NAMES}})
        true_error = estimation_error_set(calibrated).half_widths  # the real geometry is the simulation's truth
        assert np.all(true_error <= v_widening(calibrated, calibration.covariance, 5.11)), seed
        assert np.all(true_error < estimation_error_set(config).half_widths / 20)


def test_v_widening_defaults_to_zero_and_adds_to_v(config):
    assert config.V_widening == (0.0, 0.0, 0.0, 0.0) and config.to_dict()["sets"]["V_widening"] == [0.0] * 4
    widened = load_design_config(overrides={"sets.V_widening": [1e-4, 2e-4, 3e-3, 0]})
    assert design_config_sha256(widened) != design_config_sha256(config)
    assert widened.to_dict()["sets"]["V_widening"] == [1e-4, 2e-4, 3e-3, 0.0]
    plain, wide = estimation_error_set(config), estimation_error_set(widened)
    assert np.array_equal(wide.half_widths, plain.half_widths + [1e-4, 2e-4, 3e-3, 0])
    assert np.array_equal(wide.lower, plain.lower) and np.array_equal(wide.upper, plain.upper)
    assert np.array_equal(wide.V.h, np.concatenate([wide.half_widths, wide.half_widths]))


@pytest.mark.parametrize("value", [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0, -1e-3], [0.0, float("nan"), 0.0, 0.0],
                                   [0.0, 0.0, float("inf"), 0.0], [True, 0.0, 0.0, 0.0], "0", 0.0])
def test_v_widening_must_be_four_finite_non_negative_numbers(value):
    with pytest.raises(DesignError, match=r"'sets\.V_widening' must be a list of 4 finite non-negative numbers"):
        load_design_config(overrides={"sets.V_widening": value})


def test_the_written_configuration_carries_the_calibration_and_the_base(tmp_path):
    run = calibrate(PAYLOAD_CONFIG, n_poses=20, sigma=2e-5, seed=7, k_sigma=2.0)
    path = run.write(tmp_path / "calibrated.toml")
    loaded = load_design_config(path)
    assert np.array_equal(geometry(loaded.identified), run.calibration.values)
    assert loaded.V_widening == tuple(run.widening) and all(v > 0 for v in loaded.V_widening)
    assert loaded.identified.m_c == loaded.real.m_c == 2.5  # the payload's overrides, real and identified
    assert loaded.delay.loop_delays == () and loaded.real == run.base.real
    assert design_config_sha256(loaded) == design_config_sha256(run.config)
    text = path.read_text()
    for words in ("20 poses", "sigma = 2e-05 m", "ideal encoders", "seed 7", "rank 8 of 8", "Standard errors [m]: a1x",
                  "V_widening = 2 standard deviations", "payload.toml"):
        assert words in text, words
    assert tomllib.loads(text)["sets"]["V_widening"] == list(run.widening)
    assert not [p for p in tmp_path.iterdir() if p.name != "calibrated.toml"]  # no temporary file left
    summary = "\n".join(run.summary())
    assert "rank 8 of 8" in summary and "+ widening (k = 2)" in summary and "a1x" in summary


def test_calibrate_options_are_checked_before_anything_is_measured():
    for options, words in (({"n_poses": MIN_POSES - 1}, "n_poses must be an integer of at least 8"),
                           ({"sigma": -1e-6}, "sigma (the tracker noise)"), ({"counts_per_revolution": 1}, "0 (ideal)"),
                           ({"seed": -2}, "seed"), ({"k_sigma": float("nan")}, "k_sigma")):
        with pytest.raises(CalibrationError, match=words.replace("(", r"\(").replace(")", r"\)")):
            calibrate(**options)


def test_the_command_calibrates_and_writes_a_configuration_that_loads(tmp_path):
    out = tmp_path / "calibrated.toml"
    proc = subprocess.run([sys.executable, "-m", "orchestrator", "calibrate", "--out", str(out), "--poses", "12",
                           "--seed", "3", "--encoder-counts", "16384"], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "Jacobian rank 8 of 8" in proc.stdout and f"wrote {out}" in proc.stdout and not proc.stderr
    for name in GEOMETRY_NAMES:
        assert f"\n{name} " in proc.stdout, name
    loaded = load_design_config(out)
    assert np.abs(geometry(loaded.identified) - geometry(loaded.real)).max() < 2e-3  # from 5 mm, 12 poses, 2^14
    assert "16384 counts per revolution" in out.read_text()


@pytest.mark.parametrize("arguments, words", [
    (["--poses", "7"], "--poses must be an integer of at least 8 (a pose per identifiable geometric parameter)"),
    (["--poses", "0"], "--poses must be an integer of at least 8"),
    (["--sigma", "0"], "--sigma must be a positive number"),
    (["--sigma=-2e-5"], "--sigma must be a positive number"),
    (["--sigma", "nan"], "--sigma must be a positive number"),
    (["--sigma", "inf"], "--sigma must be a positive number"),
    (["--encoder-counts", "1"], "--encoder-counts (the encoder resolution) must be 0 (ideal) or at least 2"),
    (["--encoder-counts", "-8"], "--encoder-counts"),
    (["--seed", "-1"], "--seed must be a non-negative integer"),
    (["--k-sigma", "-1"], "--k-sigma"),
    (["--design-config", "missing.toml"], "missing.toml does not exist"),
    ([], None),  # --out: a missing folder, a folder
])
def test_bad_options_give_one_error_line_and_write_nothing(tmp_path, capsys, arguments, words):
    targets = [(tmp_path / "calibrated.toml", words)] if words else \
        [(tmp_path / "no" / "calibrated.toml", "the folder"), (tmp_path, "is a folder")]
    for out, expected in targets:
        code = main(["calibrate", "--out", str(out), *arguments])
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert code == 1 and len(lines) == 1 and lines[0].startswith("error: "), captured.err
        assert expected in lines[0] and not captured.out, lines[0]
    assert not list(tmp_path.iterdir())


#: Nine poses inside the default design's polygon X (a hexagon in x in [-0.3, 0.3], y in [0.7, 1.2]).
POSES = [(-0.2, 0.8), (0.2, 0.8), (0.0, 0.95), (-0.25, 1.05), (0.25, 1.05), (0.1, 1.15), (-0.1, 1.15), (0.0, 0.75),
         (0.15, 0.9)]


def poses_csv(path: Path, poses, header: str = "x,y") -> Path:
    path.write_text("# poses of the tracker campaign [m]\n" + header + "\n\n"
                    + "".join(f" {x} ,\t{y}\r\n" for x, y in poses))
    return path


def test_given_poses_are_the_ones_measured_with_the_seeded_noise(config):
    data = simulate_measurements(config, poses=POSES, sigma=2e-5, seed=3)
    assert np.array_equal(data.poses, np.array(POSES)) and data.n_poses == len(POSES)
    again = simulate_measurements(config, poses=np.array(POSES), sigma=2e-5, seed=3)
    assert np.array_equal(data.tcp, again.tcp) and 0 < np.abs(data.tcp - data.poses).max() < 1e-4
    for p, q in zip(data.poses.tolist(), data.joints.tolist()):
        assert np.allclose(forward_kinematics(config.real, *q, config.assembly_mode_sign), p, rtol=0, atol=1e-12)
    run = calibrate(poses=POSES, sigma=2e-5, seed=3)
    assert np.array_equal(run.measurements.poses, np.array(POSES)) and run.calibration.rank == 8
    with pytest.raises(CalibrationError, match="give either the number of poses or the poses, not both"):
        calibrate(n_poses=9, poses=POSES)


@pytest.mark.parametrize("poses, words", [
    (POSES[:MIN_POSES - 1], "the poses: 7 poses given; at least 8 are needed"),
    (POSES[:2] + [(0.28, 1.18)] + POSES[2:], r"the poses: pose 3: the pose \(0.28, 1.18\) m is outside the workspace "
                                             r"polygon X \(vertices \(-0.3, 0.7\), .* give poses inside X"),
    ([(0.0, 0.9, 1.0)] * 9, r"must be an array of shape \(N, 2\)"),
    (POSES[:-1] + [(0.0, float("nan"))], r"must be an array of shape \(N, 2\)"),
    ("x,y", r"must be an array of shape \(N, 2\)"),
])
def test_bad_poses_are_refused_before_anything_is_measured(config, poses, words):
    with pytest.raises(CalibrationError, match=words):
        check_poses(poses, config.polygon)
    with pytest.raises(CalibrationError, match=words):
        simulate_measurements(config, poses=poses)


def test_the_command_measures_the_poses_of_a_file(tmp_path, capsys):
    out = tmp_path / "calibrated.toml"
    code = main(["calibrate", "--out", str(out), "--poses-file", str(poses_csv(tmp_path / "poses.csv", POSES)),
                 "--seed", "5"])
    captured = capsys.readouterr()
    assert code == 0 and not captured.err, captured.err
    assert f"robot: {len(POSES)} poses, tracker sigma 2e-05 m" in captured.out and "rank 8 of 8" in captured.out
    loaded = load_design_config(out)
    expected = calibrate(poses=POSES, seed=5)
    assert np.array_equal(geometry(loaded.identified), expected.calibration.values)
    assert f"Campaign: {len(POSES)} poses" in out.read_text()


@pytest.mark.parametrize("rows, header, arguments, words", [
    (POSES[:4] + [(0.4, 1.0)] + POSES[4:], "x,y", [],
     "poses.csv: row 8: the pose (0.4, 1) m is outside the workspace polygon X (vertices (-0.3, 0.7)"),
    ([(y, x) for x, y in POSES[:3]], "y,x", [], "poses.csv: 3 poses given; at least 8 are needed (a pose per "
                                                "identifiable geometric parameter): add poses inside the workspace "
                                                "polygon X"),
    ([], "x,y", [], "poses.csv: 0 poses given; at least 8 are needed"),
    (POSES, "x,z", [], 'poses.csv: row 2: the header "x,z" must name the columns x and y (metres), once each'),
    (POSES[:2] + [("0.1", "1e")] + POSES[2:], "x,y", [], 'row 6: column y: "1e" is not a finite decimal number'),
    (POSES, "x,y", ["--poses", "9"], "give either --poses N (drawn over X) or --poses-file CSV (the poses), not both"),
    (POSES, "x,y", ["--sigma", "0"], "--sigma must be a positive number"),
    (None, "x,y", [], "poses.csv: cannot be read (No such file or directory)"),
])
def test_a_bad_poses_file_gives_one_error_line_and_writes_nothing(tmp_path, capsys, rows, header, arguments, words):
    csv = tmp_path / "poses.csv"
    if rows is not None:
        poses_csv(csv, rows, header)
    code = main(["calibrate", "--out", str(tmp_path / "calibrated.toml"), "--poses-file", str(csv), *arguments])
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 1 and len(lines) == 1 and lines[0].startswith("error: "), captured.err
    assert words in lines[0] and not captured.out, lines[0]
    assert [p.name for p in tmp_path.iterdir()] == ([csv.name] if rows is not None else [])


def test_the_position_errors_over_x_are_those_v_is_sampled_from(config):
    calibration = identify(simulate_measurements(config, 20, sigma=2e-5, seed=2), config.identified)
    calibrated = load_design_config(overrides={"robot.identified": {n: getattr(calibration.geometry, n)
                                                                    for n in GEOMETRY_NAMES}})
    for c in (config, calibrated):
        errors = position_errors(c)
        assert errors.shape == (estimation_error_set(c).n_samples // 9, 2)  # 3 x 3 velocities per position
        assert np.array_equal(np.abs(errors).max(axis=0), estimation_error_set(c).half_widths[:2])
    assert np.abs(position_errors(calibrated)).max() < np.abs(position_errors(config)).max() / 100


@pytest.mark.slow
def test_the_design_runs_for_the_calibrated_robot_with_the_widened_v(tmp_path):
    from fmus.design.pipeline.run import run_design

    run = calibrate(n_poses=50, sigma=2e-5, seed=0)
    path = run.write(tmp_path / "calibrated.toml")
    config = load_design_config(path, overrides={"delay.loop_delays": []})
    design = run_design(config)
    half = design.estimation.half_widths
    assert np.array_equal(design.V.h[:4], half) and np.array_equal(half, estimation_error_set(config).half_widths)
    assert np.all(half >= run.widening) and np.all(half < estimation_error_set(run.base).half_widths / 20)
    assert design.Xbar.contains(np.zeros(4) + np.r_[np.mean(config.polygon, axis=0), 0, 0])
