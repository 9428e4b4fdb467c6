"""Whole co-simulations timed for the benchmark: each variant, under each master, interleaved.

On the native FMUs each run's stepping is timed beside a C loop of the same calls
(:func:`orchestrator.stepping.step_loop.fmi_calls_only`): the same FMUs, opened and initialised
the same way, stepped to the stop time in one C call with the master's FMI calls in the
master's order on the same values, with no Python between the steps and nothing recorded
or checked. It is the floor of any master of these FMUs that moves their values through a
bus (what a pure C host does per step; its own loading and initialisation are left out, as
they are of the master's stepping time), so ``master / C loop`` is what the master costs on
top of the FMUs' own work and the FMI calls.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from fmus.builder import native_dir

#: The report's entries of the systems, their names in the log.
SYSTEM_LABELS = {"cosimulation": "", "cosimulation_jacobi": "", "cosimulation_native": " native",
                 "cosimulation_native_jacobi": " native"}


def all_native(scenario) -> bool:
    """Whether every FMU of the scenario and of its variants is a native build (``<build>/native/X.fmu``)."""
    scenarios = [scenario] + [scenario.with_variant(v) for v in scenario.variants]
    fmus = {Path(c.fmu) for sc in scenarios for c in sc.components.values()}
    return all(native_dir(fmu.parent.parent) == fmu.parent for fmu in fmus)


def _c_loop_seconds(sc) -> tuple[float, float]:
    """Wall and CPU seconds of the C loop of the master's calls over a run of ``sc``, FMUs loaded and initialised."""
    from orchestrator.master import CoSimulation
    from orchestrator.stepping.step_loop import fmi_calls_only

    with CoSimulation(sc) as cs:
        cs.initialise()
        run = fmi_calls_only(cs)
        t0, c0 = time.perf_counter(), time.thread_time()
        run()
        return time.perf_counter() - t0, time.thread_time() - c0


def time_cosimulations(scenario, variants: list, repeats: int, report: dict, log: Callable[[str], object],
                       jacobi=None, native=None, native_jacobi=None) -> dict:
    """Whole co-simulations per variant into ``report["cosimulation"]`` (and the others below).

    With ``jacobi`` (the scenario's Jacobi-ready configuration) each variant's Jacobi run is
    timed beside its Gauss-Seidel one, interleaved, into ``report["cosimulation_jacobi"]``,
    and ``report["jacobi_over_gauss_seidel"]`` holds the ratios of their stepping times.
    With ``native`` (the scenario on the native FMUs) the same into
    ``report["cosimulation_native"]`` and ``report["pythonfmu_over_native"]``, with
    ``native_jacobi`` (its Jacobi-ready configuration) into
    ``report["cosimulation_native_jacobi"]``. Every system on native FMUs alone is also
    stepped by the C loop of the same calls (the module docstring), interleaved:
    ``report["master_over_c_loop"]`` has, per system and variant, the master's and the C
    loop's median stepping time per 10 ms of simulated time and the median of the ratios of
    the pairs, in wall and in CPU time. Returns the first Gauss-Seidel run of each variant, which also records the
    blocks' inputs.
    """
    from orchestrator.master import CoSimulation, simulate
    from orchestrator.stepping.step_loop import compiled_loop_library

    systems = {"cosimulation": scenario, "cosimulation_jacobi": jacobi, "cosimulation_native": native,
               "cosimulation_native_jacobi": native_jacobi}
    systems = {key: system for key, system in systems.items() if system is not None}
    floors = [key for key, system in systems.items() if all_native(system)]
    if floors and compiled_loop_library(for_master=False) is None:
        log("  no C loop beside the native runs: the compiled loop is not available on this machine")
        floors = []
    recorded, first = {}, {}
    for variant in variants:  # the first load of each variant's FMUs in this process; the blocks' inputs
        t0 = time.perf_counter()
        recorded[variant] = simulate(scenario.with_variant(variant), record_inputs=True)
        first[variant] = time.perf_counter() - t0
    walls: dict = {(key, v): [] for key in systems for v in variants}
    loops: dict = {(key, v): [] for key in systems for v in variants}
    cpus: dict = {(key, v): [] for key in floors for v in variants}  # the master's stepping in CPU seconds
    c_loops: dict = {(key, v): [] for key in floors for v in variants}  # (wall, CPU) seconds
    for _ in range(repeats):  # the variants and masters interleaved, so a drift of the machine's speed hits all
        for variant in variants:
            for key, system in systems.items():
                sc = system.with_variant(variant)
                t0 = time.perf_counter()
                simulate(sc)
                walls[key, variant].append(time.perf_counter() - t0)
                with CoSimulation(sc) as cs:  # the stepping loop alone, FMUs loaded and initialised
                    cs.initialise()
                    t1, c1 = time.perf_counter(), time.thread_time()
                    cs.run()
                    loops[key, variant].append(time.perf_counter() - t1)
                    if key in floors:
                        cpus[key, variant].append(time.thread_time() - c1)
                if key in floors:
                    c_loops[key, variant].append(_c_loop_seconds(sc))
    for key, system in systems.items():
        report[key] = {}
        for variant in variants:
            sc = system.with_variant(variant)
            wall, loop = float(np.median(walls[key, variant])), float(np.median(loops[key, variant]))
            simulated = sc.stop_time - sc.start_time
            report[key][variant or "run"] = {
                "master": sc.master, "step_size": sc.step_size,
                "wall_s_median": wall, "real_time_factor": simulated / wall,
                "stepping_s_median": loop, "stepping_real_time_factor": simulated / loop,
                "step_us_median_of_runs": loop / sc.n_steps * 1e6, "simulated_s": simulated,
                "first_run_s": first[variant] if key == "cosimulation" else None}
            label = f"{sc.master}{SYSTEM_LABELS[key]}"
            log(f"  co-simulation {variant or 'run':<8} {label:<19} {sc.step_size * 1000:g} ms: {wall:6.3f} s "
                f"wall incl. loading (real-time factor {simulated / wall:5.1f}); stepping {loop:6.3f} s (real-time "
                f"factor {simulated / loop:5.1f})")
    if floors:
        report["master_over_c_loop"] = _master_over_c_loop(systems, floors, variants, loops, cpus, c_loops, log)
    if jacobi is not None:
        report["jacobi_over_gauss_seidel"] = {
            name: report["cosimulation_jacobi"][name]["stepping_s_median"] / e["stepping_s_median"]
            for name, e in report["cosimulation"].items()}
    if native is not None:
        report["pythonfmu_over_native"] = {
            name: e["stepping_s_median"] / report["cosimulation_native"][name]["stepping_s_median"]
            for name, e in report["cosimulation"].items()}
    return recorded


def _master_over_c_loop(systems: dict, floors: list, variants: list, loops: dict, cpus: dict, c_loops: dict,
                        log: Callable[[str], object]) -> dict:
    """Per system and variant: the master's and the C loop's µs per 10 ms simulated, the median pair ratio.

    In wall time (the master's is its ``stepping_s_median``) and in the thread's CPU time
    (which a busy machine's other processes do not lengthen).
    """
    out: dict = {}
    for key in floors:
        out[key] = {}
        for variant in variants:
            sc = systems[key].with_variant(variant)
            per_10ms = 0.01 / (sc.stop_time - sc.start_time) * 1e6  # µs per 10 ms simulated, per second of run
            entry = out[key][variant or "run"] = {"master": sc.master, "step_size": sc.step_size}
            c_loop = np.array(c_loops[key, variant])
            for prefix, master, floor in (("", np.array(loops[key, variant]), c_loop[:, 0]),
                                          ("cpu_", np.array(cpus[key, variant]), c_loop[:, 1])):
                entry[f"master_{prefix}us_per_10ms"] = float(np.median(master)) * per_10ms
                entry[f"c_loop_{prefix}us_per_10ms"] = float(np.median(floor)) * per_10ms
                entry[f"{prefix}ratio"] = float(np.median(master / floor))
            log(f"  native stepping {variant or 'run':<8} {sc.master:<12} {sc.step_size * 1000:g} ms: master "
                f"{entry['master_us_per_10ms']:7.1f} µs per 10 ms, C loop of the same calls "
                f"{entry['c_loop_us_per_10ms']:7.1f} µs (master / C loop {entry['ratio']:.2f}; in CPU time "
                f"{entry['master_cpu_us_per_10ms']:.1f} / {entry['c_loop_cpu_us_per_10ms']:.1f} µs, "
                f"{entry['cpu_ratio']:.2f})")
    return out
