"""The benchmark report as markdown tables (what ``bench`` prints) and as a JSON file."""

from __future__ import annotations

import json
from pathlib import Path

from orchestrator.files import write_atomic


def format_benchmark(report: dict) -> str:
    """Markdown tables of a benchmark report."""
    m = report["machine"]
    probe = report.get("machine_probe_ms", {})
    lines = [f"Machine: {m['processor']}, {m['cpus']} CPUs, {m['platform']}, Python {m['python']}; "
             f"{report['repeats']} passes of {report['steps_per_run']} steps; machine probe "
             f"{probe.get('start', float('nan')):.1f} ms at the start, {probe.get('end', float('nan')):.1f} ms "
             f"at the end of the block measurements.", "",
             "| block | through FMI median / p99 [µs] | slave in-process median / p99 [µs] | FMI overhead ratio "
             "| model in-process median / p99 [µs] | FMI + slave ratio |",
             "|---|---|---|---|---|---|"]
    for name, e in report["blocks"].items():
        lines.append(f"| {name} | {e['fmi']['median_us']:.1f} / {e['fmi']['p99_us']:.1f} | "
                     f"{e['slave_in_process']['median_us']:.1f} / {e['slave_in_process']['p99_us']:.1f} | "
                     f"{e['fmi_overhead_ratio']:.2f} | {e['in_process']['median_us']:.1f} / "
                     f"{e['in_process']['p99_us']:.1f} | {e['fmi_and_slave_ratio']:.2f} |")
    if "rmpct_loop" in report:
        e = report["rmpct_loop"]
        lines.append(f"| RMPC-T loop ({' + '.join(e['blocks'])}) | {e['fmi_median_sum_us']:.1f} | "
                     f"{e['slave_in_process_median_sum_us']:.1f} | {e['fmi_overhead_ratio']:.2f} | "
                     f"{e['in_process_median_sum_us']:.1f} | {e['fmi_and_slave_ratio']:.2f} |")
    lines += ["", "| co-simulation | master, step | wall time incl. loading [s] | real-time factor "
              "| stepping only [s] | real-time factor | µs per step | first run in the process [s] |",
              "|---|---|---|---|---|---|---|---|"]
    ratios = report.get("jacobi_over_gauss_seidel", {})
    for key in ("cosimulation", "cosimulation_jacobi", "cosimulation_native", "cosimulation_native_jacobi"):
        for name, e in report.get(key, {}).items():
            master = f"{e.get('master', 'gauss-seidel')}, {e.get('step_size', report['step_size']) * 1000:g} ms"
            master += ", native FMUs" if key.startswith("cosimulation_native") else ""
            first = f"{e['first_run_s']:.3f}" if e.get("first_run_s") is not None else ""
            lines.append(f"| {name} | {master} | {e['wall_s_median']:.3f} | {e['real_time_factor']:.1f} | "
                         f"{e['stepping_s_median']:.3f} | {e['stepping_real_time_factor']:.1f} | "
                         f"{e['step_us_median_of_runs']:.0f} | {first} |")
    if ratios:
        lines.append("| stepping time Jacobi / Gauss-Seidel | " + ", ".join(f"{n} {r:.2f}" for n, r in ratios.items())
                     + " | | | | | | |")
    if report.get("pythonfmu_over_native"):
        lines.append("| stepping time pythonfmu / native FMUs | "
                     + ", ".join(f"{n} {r:.2f}" for n, r in report["pythonfmu_over_native"].items()) + " | | | | | | |")
    if report.get("master_over_c_loop"):
        lines += ["", "| native stepping | master, step | master [µs per 10 ms] | C loop of the same calls "
                  "[µs per 10 ms] | master / C loop (median of pairs) | in CPU time: master / C loop [µs] "
                  "| CPU ratio |", "|---|---|---|---|---|---|---|"]
        for entries in report["master_over_c_loop"].values():
            for name, e in entries.items():
                lines.append(f"| {name} | {e['master']}, {e['step_size'] * 1000:g} ms | {e['master_us_per_10ms']:.1f} "
                             f"| {e['c_loop_us_per_10ms']:.1f} | {e['ratio']:.2f} "
                             f"| {e['master_cpu_us_per_10ms']:.1f} / {e['c_loop_cpu_us_per_10ms']:.1f} "
                             f"| {e['cpu_ratio']:.2f} |")
    native = {name: e for name, e in report["blocks"].items() if "native_fmi" in e}
    if native:
        lines += ["", "| block | pythonfmu FMU median / p99 [µs] | native FMU median / p99 [µs] | pythonfmu / native |",
                  "|---|---|---|---|"]
        for name, e in native.items():
            lines.append(f"| {name} | {e['fmi']['median_us']:.1f} / {e['fmi']['p99_us']:.1f} | "
                         f"{e['native_fmi']['median_us']:.2f} / {e['native_fmi']['p99_us']:.2f} | "
                         f"{e['pythonfmu_over_native']:.0f} |")
    if "sweep" in report:
        sw = report["sweep"]
        lines += ["", "| sweep | samples | samples' phase [s] | samples/s | command end to end [s] "
                  "| cluster start [s] | warm-up [s] | samples/s end to end |", "|---|---|---|---|---|---|---|---|"]
        for key in ("one_worker", "two_workers"):
            e = sw[key]
            lines.append(f"| {e['workers']} worker(s) | {e['samples']} × {e['stop_time_s']:g} s | "
                         f"{e['samples_s']:.2f} | {e['samples_per_s']:.2f} | {e['wall_s']:.2f} | "
                         f"{e['cluster_start_s']:.2f} | {e['warmup_s']:.2f} | {e['end_to_end_samples_per_s']:.2f} |")
        lines.append(f"| ratio 2/1 | | | {sw['throughput_ratio']:.2f} | | | | {sw['end_to_end_ratio']:.2f} |")
    return "\n".join(lines)


def write_benchmark(report: dict, path: Path) -> Path:
    """Write the report as JSON atomically (its folder is created if missing); returns ``path``."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    return write_atomic(path, json.dumps(report, indent=2) + "\n")
