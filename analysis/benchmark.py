"""Benchmark of the 10 ms loop: per-block step cost through FMI and in-process, and whole runs.

``python -m orchestrator bench [SCENARIO] [--out FILE.json] [--repeats N]`` measures, on the
machine it runs on, with medians and 99th percentiles over every step of several passes:

* per FMU step (``fmi2SetReal`` of the block's inputs + ``fmi2DoStep`` + ``fmi2GetReal`` of
  its outputs) for every block of the scenario, each controller variant included, fed with
  the inputs recorded from a real co-simulation of the scenario (so the QPs see the states
  and references of the closed loop);
* the same blocks' logic called in-process without FMI, on the same inputs, and the ratio;
* the whole co-simulation per controller: wall time and real-time factor.

It is a benchmark, not a test: nothing here asserts a time.
"""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from fmus.control.ctc import ComputedTorqueController
from fmus.control.design_data import ControllerDesign
from fmus.control.linearisation import FeedbackLinearisation
from fmus.control.tube_mpc import TubeMpcController
from fmus.estimator import TcpStateEstimator
from fmus.plant import RobotPlant
from fmus.reference import PREVIEW_STEPS, SinusoidalReference
from fmus.robot import IDENTIFIED, REAL, RobotParameters


def _stats(samples_s: np.ndarray) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "samples": int(us.size)}


def _inputs_of(result, component: str, fmu: Path) -> tuple[list[str], np.ndarray]:
    """The recorded connected inputs of ``component``, in the FMU's declaration order."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    names = [v.name for v in md.modelVariables if v.causality == "input" and f"{component}.{v.name}" in result.names]
    if not names:
        return [], np.zeros((len(result.time), 0))
    return names, np.column_stack([result.column(f"{component}.{n}") for n in names])


def time_fmu_steps(fmu: Path, parameters: dict, inputs: list[str], rows: np.ndarray, step: float,
                   repeats: int) -> np.ndarray:
    """Seconds per step (set inputs, doStep, get outputs) over ``repeats`` passes of ``rows``."""
    from fmpy import read_model_description

    from orchestrator.fmu import FMUInstance

    md = read_model_description(str(fmu), validate=False)
    outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    times = []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            inst = FMUInstance(fmu, "bench", Path(tmp) / "unzip", model_description=md)
            try:
                inst.setup_experiment(0.0)
                inst.set_parameters(parameters)
                inst.enter_initialization_mode()
                inst.exit_initialization_mode()
                port_in, port_out = inst.real_port(inputs), inst.real_port(outputs)
                set_real, get_real, do_step, handle = inst.raw_set_real, inst.raw_get_real, inst.raw_do_step, inst.handle
                clock = time.perf_counter
                for k, row in enumerate(rows):
                    port_in.buf[:port_in.n] = row.tolist()
                    t0 = clock()
                    set_real(handle, port_in.vr_addr, port_in.n, port_in.buf_addr)
                    do_step(handle, k * step, step, 1)
                    get_real(handle, port_out.vr_addr, port_out.n, port_out.buf_addr)
                    times.append(clock() - t0)
            finally:
                inst.close()
    return np.array(times)


def _direct_block(kind: str, design: ControllerDesign, parameters: dict, step: float) -> Callable[[int, np.ndarray], object]:
    """The in-process logic of a block as ``f(k, input_row)``, inputs in the FMU's order."""
    model = RobotParameters.from_mapping({**IDENTIFIED.as_dict(), **design.identified})
    linearisation = FeedbackLinearisation(model, design.tau_max)
    if kind in ("RmpcT", "Rmpc"):
        controller = TubeMpcController(design, preview=kind == "RmpcT",
                                       feedforward=bool(parameters.get("feedforward", 1)))

        def mpc(k, row):
            x_hat, preview = np.array(row[:4]), np.array(row[4:]).reshape(6, PREVIEW_STEPS + 1)
            s = controller.make_step(x_hat, preview)
            return linearisation.torque(*x_hat, *s.u)
        return mpc
    if kind == "Ctc":
        ctc = ComputedTorqueController(linearisation, parameters.get("kp", 784.0), parameters.get("kd", 56.0),
                                       bool(parameters.get("feedforward", 1)))

        def ctc_step(k, row):
            preview = np.array(row[4:]).reshape(6, PREVIEW_STEPS + 1)
            return ctc.make_step(tuple(row[:4]), tuple(preview[:, 0]))
        return ctc_step
    if kind == "Plant5R":
        plant = RobotPlant(REAL.with_values(**{k: v for k, v in parameters.items() if k in REAL.as_dict()}),
                           parameters.get("x0", 0.0), parameters.get("y0", 0.95))
        return lambda k, row: plant.step(row[0], row[1], step)
    if kind == "TcpEstimator":
        estimator = TcpStateEstimator(IDENTIFIED)
        return lambda k, row: estimator.estimate(*row)
    if kind == "Reference":
        reference = SinusoidalReference(**{k: float(v) for k, v in parameters.items()
                                           if k in SinusoidalReference.__dataclass_fields__})
        return lambda k, row: reference.preview(k * step, step)
    raise ValueError(f"no in-process model of {kind}")


def time_direct(make_block: Callable[[], Callable[[int, np.ndarray], object]], rows: np.ndarray,
                repeats: int) -> np.ndarray:
    """Seconds per call over ``repeats`` passes, each pass with a fresh block from ``make_block``."""
    times, clock = [], time.perf_counter
    rows = rows.tolist()  # Python floats, as the slaves see them
    for _ in range(repeats):
        fn = make_block()
        for k, row in enumerate(rows):
            t0 = clock()
            fn(k, row)
            times.append(clock() - t0)
    return np.array(times)


def run_benchmark(scenario, design: ControllerDesign, repeats: int = 3,
                  log: Callable[[str], object] = print) -> dict:
    """Measure every block and every variant of ``scenario``; returns the report dict."""
    from orchestrator.master import CoSimulation, simulate

    report = {"machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                          "cpus": os.cpu_count(), "python": platform.python_version()},
              "scenario": str(scenario.path), "step_size": scenario.step_size,
              "steps_per_run": scenario.n_steps, "repeats": repeats, "blocks": {}, "cosimulation": {}}
    variants = scenario.variants or [None]
    for variant in variants:
        sc = scenario.with_variant(variant)
        walls, loops = [], []
        for _ in range(repeats):
            t0 = time.perf_counter()
            result = simulate(sc, record_inputs=True)
            walls.append(time.perf_counter() - t0)
            with CoSimulation(sc) as cs:  # the stepping loop alone, FMUs loaded and initialised
                cs.initialise()
                t1 = time.perf_counter()
                cs.run()
                loops.append(time.perf_counter() - t1)
        wall, loop = float(np.median(walls)), float(np.median(loops))
        simulated = sc.stop_time - sc.start_time
        report["cosimulation"][variant or "run"] = {
            "wall_s_median": wall, "real_time_factor": simulated / wall,
            "stepping_s_median": loop, "stepping_real_time_factor": simulated / loop,
            "step_us_median_of_runs": loop / sc.n_steps * 1e6, "simulated_s": simulated}
        log(f"  co-simulation {variant or 'run':<8} {wall:6.3f} s wall incl. loading (real-time factor "
            f"{simulated / wall:5.1f}); stepping {loop:6.3f} s (real-time factor {simulated / loop:5.1f})")
        for comp in sc.components.values():
            kind = comp.fmu.stem
            key = kind if kind not in ("Ctc",) else f"Ctc[{variant}]"
            if key in report["blocks"] or (kind in ("Plant5R", "TcpEstimator", "Reference") and
                                           any(k == kind for k in report["blocks"])):
                continue
            inputs, rows = _inputs_of(result, comp.name, comp.fmu)
            fmi = time_fmu_steps(comp.fmu, dict(comp.parameters), inputs, rows, sc.step_size, repeats)
            direct = time_direct(lambda: _direct_block(kind, design, dict(comp.parameters), sc.step_size),
                                 rows, repeats)
            entry = {"fmi": _stats(fmi), "in_process": _stats(direct)}
            entry["fmi_overhead_ratio"] = entry["fmi"]["median_us"] / entry["in_process"]["median_us"]
            report["blocks"][key] = entry
            log(f"  {key:<14} through FMI {entry['fmi']['median_us']:8.1f} µs median, {entry['fmi']['p99_us']:8.1f} µs p99"
                f" | in-process {entry['in_process']['median_us']:8.1f} µs median | ratio {entry['fmi_overhead_ratio']:.2f}")
    return report


def time_sweep(scenario_path: Path, fmu_dir: Path, workers: int, samples: int, stop_time: float,
               variant: str = "rmpct") -> dict:
    """Wall time of ``python -m orchestrator sweep`` with ``workers`` Dask worker processes."""
    import subprocess
    import sys

    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "orchestrator", "sweep", str(scenario_path), "--samples", str(samples),
               "--controller", variant, "--workers", str(workers), "--stop-time", str(stop_time),
               "--out", str(Path(tmp) / "campaign"), "--fmu-dir", str(fmu_dir), "--no-build"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
    if proc.returncode != 0:
        detail = (proc.stderr.strip().splitlines() or ["(no output)"])[-1]
        raise RuntimeError(f"sweep with {workers} worker(s) failed: {detail}")
    return {"workers": workers, "samples": samples, "stop_time_s": stop_time, "wall_s": wall,
            "samples_per_s": samples / wall}


def add_sweep_throughput(report: dict, scenario_path: Path, fmu_dir: Path, samples: int = 80,
                         stop_time: float = 2.0, log: Callable[[str], object] = print) -> dict:
    """Campaign throughput with 1 and with 2 workers (cluster start-up included) and the ratio."""
    one = time_sweep(scenario_path, fmu_dir, 1, samples, stop_time)
    log(f"  sweep, 1 worker   {one['wall_s']:6.2f} s for {samples} samples ({one['samples_per_s']:.2f}/s)")
    two = time_sweep(scenario_path, fmu_dir, 2, samples, stop_time)
    log(f"  sweep, 2 workers  {two['wall_s']:6.2f} s for {samples} samples ({two['samples_per_s']:.2f}/s)")
    report["sweep"] = {"one_worker": one, "two_workers": two,
                       "throughput_ratio": two["samples_per_s"] / one["samples_per_s"]}
    loop = [name for name in ("Reference", "TcpEstimator", "RmpcT", "Plant5R") if name in report["blocks"]]
    if loop:
        fmi = sum(report["blocks"][n]["fmi"]["median_us"] for n in loop)
        direct = sum(report["blocks"][n]["in_process"]["median_us"] for n in loop)
        report["rmpct_loop"] = {"blocks": loop, "fmi_median_sum_us": fmi, "in_process_median_sum_us": direct,
                                "fmi_overhead_ratio": fmi / direct}
        log(f"  RMPC-T loop ({' + '.join(loop)}): {fmi:.1f} µs through FMI, {direct:.1f} µs in-process, "
            f"ratio {fmi / direct:.2f}")
    return report


def format_benchmark(report: dict) -> str:
    """Markdown tables of a benchmark report."""
    m = report["machine"]
    lines = [f"Machine: {m['processor']}, {m['cpus']} CPUs, {m['platform']}, Python {m['python']}; "
             f"{report['repeats']} passes of {report['steps_per_run']} steps.", "",
             "| block | through FMI median [µs] | p99 [µs] | in-process median [µs] | p99 [µs] | FMI/in-process |",
             "|---|---|---|---|---|---|"]
    for name, e in report["blocks"].items():
        lines.append(f"| {name} | {e['fmi']['median_us']:.1f} | {e['fmi']['p99_us']:.1f} | "
                     f"{e['in_process']['median_us']:.1f} | {e['in_process']['p99_us']:.1f} | {e['fmi_overhead_ratio']:.2f} |")
    if "rmpct_loop" in report:
        e = report["rmpct_loop"]
        lines.append(f"| RMPC-T loop ({' + '.join(e['blocks'])}) | {e['fmi_median_sum_us']:.1f} | | "
                     f"{e['in_process_median_sum_us']:.1f} | | {e['fmi_overhead_ratio']:.2f} |")
    lines += ["", "| co-simulation | wall time incl. loading [s] | real-time factor | stepping only [s] "
              "| real-time factor | µs per 10 ms step |", "|---|---|---|---|---|---|"]
    for name, e in report["cosimulation"].items():
        lines.append(f"| {name} | {e['wall_s_median']:.3f} | {e['real_time_factor']:.1f} | "
                     f"{e['stepping_s_median']:.3f} | {e['stepping_real_time_factor']:.1f} | "
                     f"{e['step_us_median_of_runs']:.0f} |")
    if "sweep" in report:
        sw = report["sweep"]
        lines += ["", "| sweep | samples | wall time [s] | samples/s |", "|---|---|---|---|"]
        for key in ("one_worker", "two_workers"):
            e = sw[key]
            lines.append(f"| {e['workers']} worker(s) | {e['samples']} × {e['stop_time_s']:g} s | "
                         f"{e['wall_s']:.2f} | {e['samples_per_s']:.2f} |")
        lines.append(f"| ratio 2/1 | | | {sw['throughput_ratio']:.2f} |")
    return "\n".join(lines)


def write_benchmark(report: dict, path: Path) -> Path:
    """Write the report as JSON atomically."""
    from orchestrator.results import write_text_atomic

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(path, json.dumps(report, indent=2) + "\n")
