"""Benchmark of the 10 ms loop: per-block step cost through FMI and in-process, and whole runs.

``python -m orchestrator bench [SCENARIO] [--out FILE.json] [--repeats N]`` measures, on the
machine it runs on, with medians and 99th percentiles over every step of several passes:

* per FMU step (``fmi2SetReal`` of the block's inputs + ``fmi2DoStep`` + ``fmi2GetReal`` of
  its outputs) for every block of the scenario, each controller variant included, fed with
  the inputs recorded from a real co-simulation of the scenario (so the QPs see the states
  and references of the closed loop);
* the same step of the FMU's own slave object driven by Python calls (``set_real``,
  ``do_step``, ``get_real``, what pythonfmu's C layer calls): the ratio to it is the FMI
  overhead proper (fmpy's ctypes calls and pythonfmu's C++/Python crossing);
* the block's model called directly (``RobotPlant.step``, ``TubeMpcController.make_step`` +
  feedback linearisation, ...): the ratio to it adds the slave's own marshalling;
* the same FMU step of the block's native (C) FMU where one is built, and the ratio of the
  pythonfmu FMU's step to it;
* the whole co-simulation per controller: wall time and real-time factor (beside it, on
  the native FMUs where they are built, under Gauss-Seidel and in the Jacobi-ready
  configuration, each with the master's stepping time per 10 ms beside that of a C loop of
  the same FMI calls on the same FMUs, and their ratio: :mod:`robot_cosim.bench.cosim`);
* optionally (:func:`robot_cosim.bench.sweep.add_sweep_throughput`) the campaign throughput
  with 1 and 2 workers.

All of it on the same inputs in the same process, so the ratios compare like with like
even when the machine's speed drifts between runs.

It is a benchmark, not a test: nothing here asserts a time.
"""

from __future__ import annotations

import functools
import os
import platform
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fmus.builder import native_dir
from fmus.runtime.control.ctc import ComputedTorqueController
from fmus.runtime.control.linearisation import FeedbackLinearisation
from fmus.runtime.control.tube_mpc import TubeMpcController
from fmus.runtime.design_data import ControllerDesign, compensated
from fmus.runtime.estimator import TcpStateEstimator
from fmus.runtime.fmi.controller_slave import STATE_INPUTS
from fmus.runtime.monitor import PlausibilityMonitor
from fmus.runtime.plant import RobotPlant
from fmus.runtime.reference import PREVIEW_STEPS, SinusoidalReference, preview_names
from fmus.runtime.robot import IDENTIFIED, REAL, RobotParameters
from orchestrator.scenario import model_description

from ..system import read_scenario
from .cosim import time_cosimulations


def machine_probe_ms(repeats: int = 5) -> float:
    """Median wall time [ms] of a fixed pure-Python loop: the machine's momentary speed.

    Shared machines drift (the same step measured 50-80 µs in runs minutes apart here); the
    report gives this figure at its start and end so runs can be compared.
    """
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        acc = 0.0
        for i in range(200_000):
            acc += i * 0.5
        times.append(time.perf_counter() - t0)
    return float(np.median(times) * 1e3)


def _stats(samples_s: np.ndarray) -> dict[str, float]:
    us = np.asarray(samples_s) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "mean_us": float(np.mean(us)), "samples": int(us.size)}


def _inputs_of(result, component: str, fmu: Path) -> tuple[list[str], np.ndarray]:
    """The recorded connected inputs of ``component``, in the FMU's declaration order."""
    md = model_description(fmu)
    names = [v.name for v in md.modelVariables if v.causality == "input" and f"{component}.{v.name}" in result.names]
    if not names:
        return [], np.zeros((len(result.time), 0))
    return names, np.column_stack([result.column(f"{component}.{n}") for n in names])


def time_fmu_steps(fmu: Path, parameters: dict, inputs: list[str], rows: np.ndarray, step: float,
                   repeats: int) -> np.ndarray:
    """Seconds per FMU step (set inputs, doStep, get outputs) through FMI.

    Parameters
    ----------
    fmu : Path
        The FMU, instantiated afresh for every pass.
    parameters : dict
        Its parameters.
    inputs : list of str
        The input variables, in the columns' order of ``rows``.
    rows : ndarray
        One row of input values per step.
    step : float
        Communication step [s].
    repeats : int
        Passes over ``rows``.

    Returns
    -------
    ndarray
        One time per step and pass [s].
    """
    from orchestrator.fmu import FMUInstance

    md = model_description(fmu)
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
                set_real, get_real, do_step = inst.raw_set_real, inst.raw_get_real, inst.raw_do_step
                handle = inst.handle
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


def _slave_in_process(fmu: Path, kind: str, parameters: dict, resources: Path):
    """The FMU's own slave object and its value references by name: ``(slave, vr_of)``.

    Created and initialised by Python calls in FMI order (what pythonfmu's C layer does),
    with its parameters set through ``set_real`` / ``set_integer``.
    """
    import importlib.util

    from fmus.builder import spec_by_name

    spec = spec_by_name(kind)
    module_spec = importlib.util.spec_from_file_location(f"_bench_{spec.script[:-3]}", spec.script_path)
    module = importlib.util.module_from_spec(module_spec)
    module_spec.loader.exec_module(module)
    slave = getattr(module, kind)(instance_name="bench", resources=str(resources))
    variables = {v.name: v for v in model_description(fmu).modelVariables}
    for name, value in parameters.items():
        v = variables[name]
        if v.type == "Real":
            slave.set_real([v.valueReference], [float(value)])
        else:
            slave.set_integer([v.valueReference], [int(value)])
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    if slave.failure is not None:
        raise RuntimeError(f"{kind} in-process: {slave.failure}")
    return slave, {name: v.valueReference for name, v in variables.items()}


def time_slave_steps(fmu: Path, kind: str, parameters: dict, inputs: list[str], rows: np.ndarray,
                     step: float, repeats: int, resources: Path) -> np.ndarray:
    """Seconds per step of the FMU's slave driven in-process.

    A step is ``set_real`` of the inputs, ``do_step``, ``get_real`` of the Real outputs: the
    Python side of an FMI step.

    Parameters
    ----------
    fmu : Path
        The FMU (its model description names the variables).
    kind : str
        Its model name (the slave class).
    parameters, inputs, rows, step, repeats
        As for :func:`time_fmu_steps`.
    resources : Path
        The folder the slave reads its resources (``design.json``) from.

    Returns
    -------
    ndarray
        One time per step and pass [s].
    """
    md = model_description(fmu)
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    times, clock = [], time.perf_counter
    values = rows.tolist()
    for _ in range(repeats):
        slave, vr_of = _slave_in_process(fmu, kind, parameters, resources)
        in_vrs = [vr_of[n] for n in inputs]
        for k, row in enumerate(values):
            t0 = clock()
            slave.set_real(in_vrs, row)
            ok = slave.do_step(k * step, step)
            slave.get_real(outputs)
            times.append(clock() - t0)
            if not ok:
                raise RuntimeError(f"{kind} in-process: {slave.failure}")
    return np.array(times)


def _direct_block(kind: str, design: ControllerDesign, parameters: dict, step: float,
                  inputs: list[str]) -> Callable[[int, np.ndarray], object]:
    """The in-process logic of a block as ``f(k, input_row)``, the row's entries named by ``inputs``."""
    model = RobotParameters.from_mapping({**IDENTIFIED.as_dict(), **design.identified})
    index = {name: i for i, name in enumerate(inputs)}
    state_at = [index[n] for n in STATE_INPUTS if n in index]
    preview_at = [index[n] for n in preview_names(PREVIEW_STEPS) if n in index]
    linearisation = FeedbackLinearisation(model, design.tau_max)
    if kind in ("RmpcT", "Rmpc", "RmpcTDC"):
        controller = TubeMpcController(compensated(design) if kind == "RmpcTDC" else design, preview=kind != "Rmpc",
                                       feedforward=bool(parameters.get("feedforward", 1)))

        def mpc(k, row):
            x_hat = np.array([row[i] for i in state_at])
            preview = np.array([row[i] for i in preview_at]).reshape(6, PREVIEW_STEPS + 1)
            s = controller.make_step(x_hat, preview)
            return linearisation.torque(*x_hat, *s.u)
        return mpc
    if kind == "Ctc":
        ctc = ComputedTorqueController(linearisation, parameters.get("kp", 784.0), parameters.get("kd", 56.0),
                                       bool(parameters.get("feedforward", 1)))

        def ctc_step(k, row):
            preview = np.array([row[i] for i in preview_at]).reshape(6, PREVIEW_STEPS + 1)
            return ctc.make_step(tuple(row[i] for i in state_at), tuple(preview[:, 0]))
        return ctc_step
    if kind == "Plant5R":
        plant = RobotPlant(REAL.with_values(**{k: v for k, v in parameters.items() if k in REAL.as_dict()}),
                           parameters.get("x0", 0.0), parameters.get("y0", 0.95))
        return lambda k, row: plant.step(row[0], row[1], step)
    if kind == "TcpEstimator":
        estimator = TcpStateEstimator(IDENTIFIED)
        monitor = PlausibilityMonitor(estimator.resolution, design.monitor_jerk_bound)
        joints = [index[n] for n in ("q1", "q2", "dq1", "dq2")]

        def estimate(k, row):
            q1, q2, dq1, dq2 = (row[i] for i in joints)
            readings = (estimator.quantise(q1), estimator.quantise(q2))
            return estimator.state_from_joints(*monitor.update(k * step, readings, (dq1, dq2)))
        return estimate
    if kind == "Reference":
        reference = SinusoidalReference(**{k: float(v) for k, v in parameters.items()
                                           if k in SinusoidalReference.__dataclass_fields__})
        return lambda k, row: reference.preview(k * step, step)
    raise ValueError(f"no in-process model of {kind}")


def time_direct(make_block: Callable[[], Callable[[int, np.ndarray], object]], rows: np.ndarray,
                repeats: int) -> np.ndarray:
    """Seconds per call of a block's model, each pass with a fresh block from ``make_block``.

    Parameters
    ----------
    make_block : callable
        Returns ``f(k, input_row)``, the block's logic.
    rows : ndarray
        One row of inputs per step (passed as Python floats, as the slaves see them).
    repeats : int
        Passes over ``rows``.

    Returns
    -------
    ndarray
        One time per call [s].
    """
    times, clock = [], time.perf_counter
    rows = rows.tolist()  # Python floats, as the slaves see them
    for _ in range(repeats):
        fn = make_block()
        for k, row in enumerate(rows):
            t0 = clock()
            fn(k, row)
            times.append(clock() - t0)
    return np.array(times)


def fmu_kinds_of(fmu: Path) -> tuple[Path, Path | None]:
    """The pythonfmu FMU of a block and its native build (``None`` if there is none), from either's path."""
    fmu = Path(fmu)
    python = fmu.parent.parent / fmu.name if native_dir(fmu.parent.parent) == fmu.parent else fmu
    native = native_dir(python.parent) / python.name
    return python, native if native.is_file() else None


def _time_block(comp, kind: str, design: ControllerDesign, result, step: float, repeats: int,
                resources: Path) -> dict:
    """One block three or four ways, interleaved.

    Through FMI (the pythonfmu FMU, and the native one where it is built), its slave
    in-process, its model in-process.
    """
    python_fmu, native_fmu = fmu_kinds_of(comp.fmu)
    inputs, rows = _inputs_of(result, comp.name, python_fmu)
    parameters = dict(comp.parameters)
    fmi, native, slave, direct = [], [], [], []
    for _ in range(repeats):  # interleaved, so a drift of the machine's speed hits all of them
        fmi.append(time_fmu_steps(python_fmu, parameters, inputs, rows, step, 1))
        if native_fmu is not None:
            native.append(time_fmu_steps(native_fmu, parameters, inputs, rows, step, 1))
        slave.append(time_slave_steps(python_fmu, kind, parameters, inputs, rows, step, 1, resources))
        direct.append(time_direct(functools.partial(_direct_block, kind, design, parameters, step, inputs),
                                  rows, 1))
    entry = {"fmi": _stats(np.concatenate(fmi)), "slave_in_process": _stats(np.concatenate(slave)),
             "in_process": _stats(np.concatenate(direct))}
    entry["fmi_overhead_ratio"] = entry["fmi"]["median_us"] / entry["slave_in_process"]["median_us"]
    entry["fmi_and_slave_ratio"] = entry["fmi"]["median_us"] / entry["in_process"]["median_us"]
    if native:
        entry["native_fmi"] = _stats(np.concatenate(native))
        entry["pythonfmu_over_native"] = entry["fmi"]["median_us"] / entry["native_fmi"]["median_us"]
    return entry


def run_benchmark(scenario, design: ControllerDesign, design_path: Path, repeats: int = 3,
                  log: Callable[[str], object] = print, jacobi=None, native=None) -> dict:
    """Measure every block and every variant of ``scenario``.

    Parameters
    ----------
    scenario : Scenario
        The scenario; each variant is co-simulated, each distinct block timed.
    design : ControllerDesign
        The design the controller FMUs embed (for the in-process models).
    design_path : Path
        That ``design.json`` file (the in-process slaves read it from its folder).
    repeats : int
        Passes per measurement.
    log : callable
        Receives one progress line per measurement.
    jacobi : Scenario, optional
        The scenario's Jacobi-ready configuration, co-simulated beside it.
    native : Scenario, optional
        The scenario on the native FMUs, co-simulated beside it (with ``jacobi``, in its
        Jacobi-ready configuration too).

    Returns
    -------
    dict
        The report (``machine``, ``blocks``, ``cosimulation``, ``cosimulation_jacobi``,
        ``jacobi_over_gauss_seidel``, ``cosimulation_native``, ``cosimulation_native_jacobi``,
        ``pythonfmu_over_native``, ``master_over_c_loop``, ``rmpct_loop``,
        ``machine_probe_ms``). A block with a native build has its native FMU's step
        (``native_fmi``) and the ratio ``pythonfmu_over_native``.
    """
    resources = Path(design_path).parent
    report = {"machine": {"platform": platform.platform(), "processor": platform.processor() or platform.machine(),
                          "cpus": os.cpu_count(), "python": platform.python_version()},
              "scenario": str(scenario.path), "step_size": scenario.step_size,
              "steps_per_run": scenario.n_steps, "repeats": repeats, "blocks": {}, "cosimulation": {},
              "machine_probe_ms": {"start": machine_probe_ms()}}
    log(f"  machine probe (fixed pure-Python loop): {report['machine_probe_ms']['start']:.1f} ms")
    variants = scenario.variants or [None]
    native_jacobi = None
    if native is not None and jacobi is not None:  # the native FMUs in the Jacobi-ready configuration
        native_jacobi = read_scenario(native.path, native.fmu_dir, native.stop_time, jacobi.master, fmu_kind="native")
    recorded = time_cosimulations(scenario, variants, repeats, report, log, jacobi, native, native_jacobi)
    for variant in variants:
        sc, result = scenario.with_variant(variant), recorded[variant]
        for comp in sc.components.values():
            kind = comp.fmu.stem
            key = kind if kind not in ("Ctc",) else f"Ctc[{variant}]"
            if key in report["blocks"] or (kind in ("Plant5R", "TcpEstimator", "Reference") and
                                           any(k == kind for k in report["blocks"])):
                continue
            entry = report["blocks"][key] = _time_block(comp, kind, design, result, sc.step_size, repeats, resources)
            log(f"  {key:<14} through FMI {entry['fmi']['median_us']:6.1f} µs median, "
                f"{entry['fmi']['p99_us']:6.1f} µs p99 | slave in-process {entry['slave_in_process']['median_us']:6.1f}"
                f" µs (ratio {entry['fmi_overhead_ratio']:.2f}) | model in-process "
                f"{entry['in_process']['median_us']:6.1f} µs (ratio {entry['fmi_and_slave_ratio']:.2f})"
                + (f" | native through FMI {entry['native_fmi']['median_us']:5.2f} µs (pythonfmu / native "
                   f"{entry['pythonfmu_over_native']:.0f})" if "native_fmi" in entry else ""))
    loop = [name for name in ("Reference", "TcpEstimator", "RmpcT", "Plant5R") if name in report["blocks"]]
    if len(loop) == 4:
        sums = {kind: sum(report["blocks"][n][kind]["median_us"] for n in loop)
                for kind in ("fmi", "slave_in_process", "in_process")}
        report["rmpct_loop"] = {"blocks": loop, "fmi_median_sum_us": sums["fmi"],
                                "slave_in_process_median_sum_us": sums["slave_in_process"],
                                "in_process_median_sum_us": sums["in_process"],
                                "fmi_overhead_ratio": sums["fmi"] / sums["slave_in_process"],
                                "fmi_and_slave_ratio": sums["fmi"] / sums["in_process"]}
        log(f"  RMPC-T loop ({' + '.join(loop)}): {sums['fmi']:.1f} µs through FMI, {sums['slave_in_process']:.1f}"
            f" µs slaves in-process (ratio {sums['fmi'] / sums['slave_in_process']:.2f}), "
            f"{sums['in_process']:.1f} µs models in-process (ratio {sums['fmi'] / sums['in_process']:.2f})")
    report["machine_probe_ms"]["end"] = machine_probe_ms()
    log(f"  machine probe at the end: {report['machine_probe_ms']['end']:.1f} ms")
    return report
