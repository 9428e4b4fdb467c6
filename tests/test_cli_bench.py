"""``python -m orchestrator bench`` end to end: the report it writes (figures, not timings), bad input."""

import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def bench(*args):
    return subprocess.run([sys.executable, "-m", "orchestrator", "bench", *map(str, args)],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)


def _positive(value):
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


def test_bench_reports_every_block_run_and_sweep(project_fmus, tmp_path):
    out = tmp_path / "bench.json"
    proc = bench("--stop-time", "0.1", "--repeats", "2", "--sweep-samples", "4", "--sweep-pairs", "2", "--out", out,
                 "--fmu-dir", project_fmus, "--no-build")
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(out.read_text())
    assert report["steps_per_run"] == 10 and report["repeats"] == 2 and report["machine"]["cpus"] >= 1
    assert _positive(report["machine_probe_ms"]["start"]) and _positive(report["machine_probe_ms"]["end"])
    expected = {"Reference", "TcpEstimator", "Plant5R", "RmpcT", "Rmpc", "RmpcTDC", "Ctc[ctc]", "Ctc[ctc-nff]"}
    assert set(report["blocks"]) == expected
    for name, entry in report["blocks"].items():
        for kind in ("fmi", "slave_in_process", "in_process"):
            stats = entry[kind]
            assert stats["samples"] == 2 * 10, (name, kind)  # every step of every pass
            assert _positive(stats["median_us"]) and stats["p99_us"] >= stats["median_us"], (name, kind)
        fmi = entry["fmi"]["median_us"]
        assert math.isclose(entry["fmi_overhead_ratio"], fmi / entry["slave_in_process"]["median_us"])
        assert math.isclose(entry["fmi_and_slave_ratio"], entry["fmi"]["median_us"] / entry["in_process"]["median_us"])
    native = {name for name, entry in report["blocks"].items() if "native_fmi" in entry}
    # every block has a native build, timed beside its pythonfmu FMU
    assert native == expected
    for name in native:
        entry = report["blocks"][name]
        assert entry["native_fmi"]["samples"] == 20 and _positive(entry["native_fmi"]["median_us"])
        ratio = entry["fmi"]["median_us"] / entry["native_fmi"]["median_us"]
        assert math.isclose(entry["pythonfmu_over_native"], ratio)
    assert set(report["cosimulation_native"]) == set(report["cosimulation"])
    for name, ratio in report["pythonfmu_over_native"].items():
        native_run = report["cosimulation_native"][name]
        assert math.isclose(ratio, report["cosimulation"][name]["stepping_s_median"] / native_run["stepping_s_median"])
    assert "| stepping time pythonfmu / native FMUs |" in proc.stdout and "| native FMU median" in proc.stdout
    # the native FMUs in the Jacobi-ready configuration too; both native systems beside a C loop of their calls
    assert set(report["cosimulation_native_jacobi"]) == set(report["cosimulation"])
    assert {e["master"] for e in report["cosimulation_native_jacobi"].values()} == {"jacobi"}
    floors = report["master_over_c_loop"]
    assert set(floors) == {"cosimulation_native", "cosimulation_native_jacobi"}
    for key, entries in floors.items():
        assert set(entries) == set(report["cosimulation"])
        for name, e in entries.items():
            run = report[key][name]
            assert e["master"] == run["master"] and e["step_size"] == run["step_size"]
            assert math.isclose(e["master_us_per_10ms"], run["stepping_s_median"] / 0.1 * 0.01 * 1e6)
            for figure in ("c_loop_us_per_10ms", "ratio", "master_cpu_us_per_10ms", "c_loop_cpu_us_per_10ms",
                           "cpu_ratio"):
                assert _positive(e[figure]), (key, name, figure)
            if e["master"] == "jacobi":
                assert run["step_size"] < report["step_size"]  # the Jacobi-ready configuration's shorter step
    assert "| native stepping | master, step | master [µs per 10 ms] | C loop of the same calls" in proc.stdout
    loop = report["rmpct_loop"]
    assert loop["blocks"] == ["Reference", "TcpEstimator", "RmpcT", "Plant5R"]
    assert math.isclose(loop["fmi_median_sum_us"], sum(report["blocks"][n]["fmi"]["median_us"] for n in loop["blocks"]))
    assert set(report["cosimulation"]) == {"rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc"}
    for entry in report["cosimulation"].values():
        assert math.isclose(entry["simulated_s"], 0.1)
        assert math.isclose(entry["real_time_factor"], 0.1 / entry["wall_s_median"])
        assert entry["stepping_s_median"] < entry["wall_s_median"]
    sweep = report["sweep"]
    for key, workers in (("one_worker", 1), ("two_workers", 2)):
        assert sweep[key]["workers"] == workers and len(sweep[key]["each"]) == 2  # alternating pairs
        for e in sweep[key]["each"]:
            assert e["workers"] == workers and e["samples"] == 4
            assert math.isclose(e["samples_per_s"], 4 / e["samples_s"])
            assert e["wall_s"] > e["cluster_start_s"] + e["samples_s"]
        rates = [e["samples_per_s"] for e in sweep[key]["each"]]
        assert math.isclose(sweep[key]["samples_per_s"], sum(rates) / 2)  # the median of two runs
    one, two = sweep["one_worker"]["samples_per_s"], sweep["two_workers"]["samples_per_s"]
    assert math.isclose(sweep["throughput_ratio"], two / one)
    assert "| RMPC-T loop" in proc.stdout and "| ratio 2/1 |" in proc.stdout


def test_bench_refuses_bad_arguments_before_doing_anything(project_fmus, tmp_path):
    out = tmp_path / "bench.json"
    for args, words in ((("--repeats", "0"), "--repeats must be at least 1"),
                        (("--sweep-samples", "-1"), "--sweep-samples must be 0"),
                        (("--sweep-pairs", "0"), "--sweep-pairs must be at least 1")):
        proc = bench(*args, "--out", out, "--fmu-dir", project_fmus, "--no-build")
        assert proc.returncode == 1
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and words in lines[0], proc.stderr
        assert not out.exists()
