"""Campaign throughput for the benchmark: the real ``sweep`` command with 1 and with 2 workers."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def time_sweep(scenario_path: Path, fmu_dir: Path, workers: int, samples: int, stop_time: float,
               variant: str = "rmpct") -> dict:
    """Run ``python -m orchestrator sweep`` with ``workers`` Dask worker processes.

    Parameters
    ----------
    scenario_path : Path
        The scenario of the campaign.
    fmu_dir : Path
        Built FMUs (the command runs with ``--no-build``).
    workers : int
        Worker processes of the local cluster.
    samples : int
        Samples of the campaign.
    stop_time : float
        Simulated seconds per sample.
    variant : str
        The one variant run.

    Returns
    -------
    dict
        The command's wall time and the phases it reports in ``summary.json``: cluster
        start-up, the workers' warm-up (loading the FMUs) and the samples' phase, whose rate
        is the campaign's throughput.

    Raises
    ------
    RuntimeError
        If the command fails (with its last error line).
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "campaign"
        cmd = [sys.executable, "-m", "orchestrator", "sweep", str(scenario_path), "--samples", str(samples),
               "--controller", variant, "--workers", str(workers), "--stop-time", str(stop_time),
               "--out", str(out), "--fmu-dir", str(fmu_dir), "--no-build"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            detail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
            raise RuntimeError(f"sweep with {workers} worker(s) failed: {detail}")
        timing = json.loads((out / "summary.json").read_text())["settings"]["timing"]
    return {"workers": workers, "samples": samples, "stop_time_s": stop_time, "wall_s": wall,
            "end_to_end_samples_per_s": samples / wall, "cluster_start_s": timing["cluster_start_s"],
            "warmup_s": timing["warmup_s"], "samples_s": timing["samples_s"],
            "samples_per_s": timing["samples_per_s"]}


def add_sweep_throughput(report: dict, scenario_path: Path, fmu_dir: Path, samples: int = 120,
                         stop_time: float = 2.0, pairs: int = 3, log: Callable[[str], object] = print) -> dict:
    """Campaign throughput with 1 and with 2 workers, and the ratios, into ``report["sweep"]``.

    The two configurations run alternately ``pairs`` times (1, 2, 1, 2, ...) and each
    figure is the median over its runs, so a drift of the machine's speed does not fall on
    one configuration only. The ratios are over the samples' phase and end to end (with the
    command's start-up and analysis).

    Parameters
    ----------
    report : dict
        The benchmark report, extended in place.
    scenario_path, fmu_dir : Path
        As for :func:`time_sweep`.
    samples : int
        Samples per campaign.
    stop_time : float
        Simulated seconds per sample.
    pairs : int
        Alternating 1-/2-worker runs.
    log : callable
        Receives one line per run.

    Returns
    -------
    dict
        ``report``.
    """
    runs: dict[str, list[dict]] = {"one_worker": [], "two_workers": []}
    for _ in range(pairs):
        for key, workers in (("one_worker", 1), ("two_workers", 2)):
            e = time_sweep(scenario_path, fmu_dir, workers, samples, stop_time)
            runs[key].append(e)
            log(f"  sweep, {workers} worker(s): {e['samples_per_s']:.2f} samples/s over the samples' phase "
                f"({e['samples_s']:.2f} s); command {e['wall_s']:.2f} s end to end (cluster start "
                f"{e['cluster_start_s']:.2f} s, warm-up {e['warmup_s']:.2f} s)")
    summary = {}
    for key, entries in runs.items():
        summary[key] = {k: float(np.median([e[k] for e in entries])) if isinstance(entries[0][k], float)
                        else entries[0][k] for k in entries[0]}
        summary[key]["each"] = entries
    one, two = summary["one_worker"], summary["two_workers"]
    report["sweep"] = {**summary, "throughput_ratio": two["samples_per_s"] / one["samples_per_s"],
                       "end_to_end_ratio": two["end_to_end_samples_per_s"] / one["end_to_end_samples_per_s"]}
    log(f"  sweep throughput 2 workers / 1 worker: {report['sweep']['throughput_ratio']:.2f} "
        f"(end to end {report['sweep']['end_to_end_ratio']:.2f})")
    return report
