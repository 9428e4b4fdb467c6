"""Whole co-simulations timed for the benchmark: each variant, under each master, interleaved."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np


def time_cosimulations(scenario, variants: list, repeats: int, report: dict,
                        log: Callable[[str], object], jacobi=None, native=None) -> dict:
    """Whole co-simulations per variant into ``report["cosimulation"]`` (and the others below).

    With ``jacobi`` (the scenario's Jacobi-ready configuration) each variant's Jacobi run is
    timed beside its Gauss-Seidel one, interleaved, into ``report["cosimulation_jacobi"]``,
    and ``report["jacobi_over_gauss_seidel"]`` holds the ratios of their stepping times.
    With ``native`` (the scenario on the native FMUs) the same into
    ``report["cosimulation_native"]`` and ``report["pythonfmu_over_native"]``. Returns the
    first Gauss-Seidel run of each variant, which also records the blocks' inputs.
    """
    from orchestrator.master import CoSimulation, simulate

    systems = {"cosimulation": scenario}
    if jacobi is not None:
        systems["cosimulation_jacobi"] = jacobi
    if native is not None:
        systems["cosimulation_native"] = native
    recorded, first = {}, {}
    for variant in variants:  # the first load of each variant's FMUs in this process; the blocks' inputs
        t0 = time.perf_counter()
        recorded[variant] = simulate(scenario.with_variant(variant), record_inputs=True)
        first[variant] = time.perf_counter() - t0
    walls: dict = {(key, v): [] for key in systems for v in variants}
    loops: dict = {(key, v): [] for key in systems for v in variants}
    for _ in range(repeats):  # the variants and masters interleaved, so a drift of the machine's speed hits all
        for variant in variants:
            for key, system in systems.items():
                sc = system.with_variant(variant)
                t0 = time.perf_counter()
                simulate(sc)
                walls[key, variant].append(time.perf_counter() - t0)
                with CoSimulation(sc) as cs:  # the stepping loop alone, FMUs loaded and initialised
                    cs.initialise()
                    t1 = time.perf_counter()
                    cs.run()
                    loops[key, variant].append(time.perf_counter() - t1)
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
            label = f"{sc.master} native" if key == "cosimulation_native" else sc.master
            log(f"  co-simulation {variant or 'run':<8} {label:<12} {sc.step_size * 1000:g} ms: {wall:6.3f} s "
                f"wall incl. loading (real-time factor {simulated / wall:5.1f}); stepping {loop:6.3f} s (real-time "
                f"factor {simulated / loop:5.1f})")
    if jacobi is not None:
        report["jacobi_over_gauss_seidel"] = {
            name: report["cosimulation_jacobi"][name]["stepping_s_median"] / e["stepping_s_median"]
            for name, e in report["cosimulation"].items()}
    if native is not None:
        report["pythonfmu_over_native"] = {
            name: e["stepping_s_median"] / report["cosimulation_native"][name]["stepping_s_median"]
            for name, e in report["cosimulation"].items()}
    return recorded
