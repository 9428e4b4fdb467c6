"""How good a kinematic calibration gets: tracker noise σ × poses N, the TCP error left and V (a Markdown table).

    python examples/calibration_study.py [--seeds 5] [--design-config BASE.toml]

For σ in 5, 20, 100 µm and N in 10, 30, 100 poses (ideal encoders, as the paper scenario's
estimator), the simulated calibration of ``python -m orchestrator calibrate``
(``fmus.calibration.calibrate``) is run for seeds 0 .. S−1. For each calibrated geometry it
measures the TCP position error the estimator is left with over X (the design's
``[sampling] estimation_grid``: ``fmus.calibration.position_errors``; the largest and the RMS
of |x − x̂|) and V's position half-widths: sampled (the largest |x − x̂|, |y − ŷ|), the
widening at k = 3, and their sum, the calibrated design's. Each cell is the median over the
seeds. Nothing is written; docs/calibration.md shows the table.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fmus.calibration import calibrate, position_errors
from fmus.design.config import DesignError, load_design_config

SIGMAS_UM = (5, 20, 100)
POSES = (10, 30, 100)
UM = 1e6  # micrometres per metre


def measure(base: str | None, sigma: float, n_poses: int, seed: int) -> np.ndarray:
    """One calibration's figures [m]: TCP error max and RMS, V sampled x, y, widening x, y, V x, y."""
    run = calibrate(base, n_poses=n_poses, sigma=sigma, counts_per_revolution=0, seed=seed)
    errors = position_errors(run.config)
    distance = np.hypot(errors[:, 0], errors[:, 1])
    sampled, widening = np.abs(errors).max(axis=0), run.widening[:2]
    return np.concatenate([[distance.max(), np.sqrt(np.mean(distance ** 2))], sampled, widening, sampled + widening])


def pair(values: np.ndarray) -> str:
    """Two figures in µm as ``x / y``."""
    return " / ".join(f"{v * UM:.3g}" for v in values)


def main() -> None:
    """Run the study and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5, help="campaigns per cell, seeds 0 .. S-1 (default: 5)")
    parser.add_argument("--design-config", default=None, metavar="BASE",
                        help="the design configuration of the robot calibrated (default: the default design)")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error(f"--seeds must be at least 1, got {args.seeds}")
    started = time.perf_counter()
    try:
        before = position_errors(load_design_config(args.design_config))
    except DesignError as exc:   # the base configuration: one line
        parser.error(str(exc))
    distance = np.hypot(before[:, 0], before[:, 1])
    print(f"Before calibration (the identified geometry): TCP error over X max {distance.max() * 1e3:.3g} mm, "
          f"RMS {np.sqrt(np.mean(distance ** 2)) * 1e3:.3g} mm; V x / y {pair(np.abs(before).max(axis=0) / 1e3)} mm.\n")
    print(f"Median over seeds 0-{args.seeds - 1}, ideal encoders, V widened by k = 3 standard deviations; "
          "TCP error |x - x̂| over the estimation grid of X; µm.\n")
    print("| σ [µm] | N | TCP error max | TCP error RMS | V sampled x / y | widening x / y | V x / y |")
    print("|---|---|---|---|---|---|---|")
    for sigma in SIGMAS_UM:
        for n_poses in POSES:
            cell = np.median([measure(args.design_config, sigma / UM, n_poses, seed) for seed in range(args.seeds)],
                             axis=0)
            print(f"| {sigma} | {n_poses} | {cell[0] * UM:.3g} | {cell[1] * UM:.3g} | {pair(cell[2:4])} | "
                  f"{pair(cell[4:6])} | {pair(cell[6:8])} |")
    print(f"\n{len(SIGMAS_UM) * len(POSES) * args.seeds} calibrations in {time.perf_counter() - started:.0f} s")


if __name__ == "__main__":
    main()
