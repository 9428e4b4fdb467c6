"""Command line: ``python -m orchestrator run [SCENARIO] [--controller NAME|all] [--out DIR]``.

``run`` co-simulates a scenario once per selected variant (the paper's scenario names its
variants after the controllers: ``rmpct``, ``rmpc``, ``ctc``, ``ctc-nff``). With no
arguments it runs the shipped paper scenario for every variant, building the FMUs first
when they are missing or stale. Per variant it writes ``DIR/<variant>/signals.csv`` (every
signal, first column ``time``) and ``summary.json``; then the plots and ``report.md`` of
:mod:`analysis`, and prints the comparison table.

Results are written atomically: everything goes to a hidden staging folder inside DIR and
is moved into place only when every run succeeded, so a failed command leaves the previous
results (or nothing) behind. Errors are one line on stderr and a non-zero exit.

The co-simulation itself (:mod:`orchestrator.master`) knows nothing of robots; this module
is the application around it and uses the project's builder (:mod:`fmus.build`) and
analysis (:mod:`analysis`).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Callable

from .master import SimulationError
from .scenario import ScenarioError, scenario_from_dict

DEFAULT_OUT = Path("results")
DEFAULT_FMU_DIR = Path("build") / "fmus"


class CommandError(Exception):
    """A user-facing error: printed as one line, exit code 1."""


def default_scenario() -> Path:
    """Path of the shipped paper scenario."""
    return Path(str(resources.files("orchestrator") / "scenarios" / "paper.toml"))


def read_scenario(path: Path, fmu_dir: Path, stop_time: float | None = None):
    """Load ``path`` with FMU paths resolved against ``fmu_dir`` unless it sets ``fmu_dir``.

    ``stop_time`` replaces the scenario's ``[simulation] stop_time`` when given.
    """
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CommandError(f"scenario {path} does not exist") from None
    except IsADirectoryError:
        raise CommandError(f"scenario {path} is a folder, not a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise CommandError(f"scenario {path} is not valid TOML: {exc}") from None
    simulation = data.get("simulation")
    if isinstance(simulation, dict):
        simulation.setdefault("fmu_dir", str(fmu_dir.resolve()))
        if stop_time is not None:
            simulation["stop_time"] = stop_time
    return scenario_from_dict(data, base_dir=path.parent, path=path)


class Progress:
    """A one-line progress bar on stderr (a line per quarter when stderr is not a terminal)."""

    def __init__(self, label: str, stream=sys.stderr) -> None:
        self.label = label
        self.stream = stream
        self.tty = stream.isatty()
        self.start = time.perf_counter()
        self.last_quarter = -1

    def __call__(self, k: int, n: int) -> None:
        frac = k / n if n else 1.0
        elapsed = time.perf_counter() - self.start
        if self.tty:
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            self.stream.write(f"\r  {self.label:<8} [{bar}] {100 * frac:5.1f}%  {elapsed:6.1f} s")
            self.stream.flush()
        elif int(4 * frac) > self.last_quarter:
            self.last_quarter = int(4 * frac)
            self.stream.write(f"  {self.label:<8} {100 * frac:5.1f}%  {elapsed:6.1f} s\n")

    def done(self, simulated: float) -> float:
        wall = time.perf_counter() - self.start
        if self.tty:
            self.stream.write("\n")
        self.stream.write(f"  {self.label:<8} done: {simulated:.2f} s simulated in {wall:.2f} s "
                          f"(real-time factor {simulated / wall:.0f})\n")
        return wall


def _select_variants(scenario, requested: str | None) -> list[str | None]:
    names = scenario.variants
    if requested in (None, "all"):
        return list(names) or [None]
    wanted = [n.strip() for n in requested.split(",")]
    unknown = [n for n in wanted if n not in names]
    if unknown:
        raise CommandError(f"unknown controller/variant {', '.join(unknown)}; "
                           f"the scenario defines: {', '.join(names) or 'none'}")
    return wanted


def _stage_dir(out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    stage = out / f".partial-{os.getpid()}"
    if stage.exists():
        shutil.rmtree(stage)
    stage.mkdir()
    return stage


def _publish(stage: Path, out: Path) -> None:
    """Move every entry of ``stage`` into ``out`` (replacing), then remove ``stage``."""
    for entry in stage.iterdir():
        target = out / entry.name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        os.replace(entry, target)
    stage.rmdir()


def command_run(args: argparse.Namespace, log: Callable[[str], Any] = print) -> int:
    """``run``: co-simulate, summarise, plot, report."""
    from analysis.metrics import summarise_run, write_summary_json
    from analysis.report import format_comparison_table, write_report
    from analysis.preflight import InadmissibleReference, check_reference
    from fmus.build import BuildError, build_fmus
    from fmus.control.design_data import DesignFileError, load_design

    from .master import simulate
    from .results import write_csv

    scenario_path = Path(args.scenario) if args.scenario else default_scenario()
    fmu_dir = Path(args.fmu_dir)
    if not args.no_build:
        log(f"FMUs in {fmu_dir}:")
        try:
            build_fmus(fmu_dir, log=log)
        except (BuildError, ValueError) as exc:
            raise CommandError(str(exc)) from None
    scenario = read_scenario(scenario_path, fmu_dir, args.stop_time)
    variants = _select_variants(scenario, args.controller)
    design_path = fmu_dir / "design.json"
    try:
        design = load_design(design_path)
    except DesignFileError as exc:
        raise CommandError(str(exc)) from None
    for variant in variants:
        try:
            check_reference(scenario.with_variant(variant), design)
        except InadmissibleReference as exc:
            raise CommandError(str(exc)) from None

    out = Path(args.out)
    stage = _stage_dir(out)
    try:
        summaries = {}
        log(f"Co-simulating {scenario_path.name}: {scenario.stop_time - scenario.start_time:g} s at "
            f"{scenario.step_size * 1000:g} ms steps, {scenario.master}")
        for variant in variants:
            label = variant or "run"
            progress = Progress(label)
            result = simulate(scenario, variant=variant, progress=progress)
            wall = progress.done(scenario.stop_time - scenario.start_time)
            folder = stage / label
            folder.mkdir()
            write_csv(result, folder / "signals.csv")
            components = scenario.with_variant(variant).components.values()
            settings = {"scenario": str(scenario_path), "variant": variant, "master": scenario.master,
                        "step_size": scenario.step_size, "stop_time": scenario.stop_time,
                        "fmu_dir": str(fmu_dir), "wall_time_s": wall,
                        "parameters": {c.name: dict(c.parameters) for c in components},
                        "fmus": {c.name: c.fmu.name for c in components}}
            summaries[label] = summarise_run(result, design, controller=label, settings=settings)
            write_summary_json(summaries[label], folder / "summary.json")
        shutil.copy2(design_path, stage / "design.json")
        write_report(stage)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    _publish(stage, out)
    log("")
    log(format_comparison_table(summaries))
    log(f"\nResults in {out}/ (report: {out / 'report.md'})")
    return 0


def command_bench(args: argparse.Namespace, log: Callable[[str], Any] = print) -> int:
    """``bench``: per-block step cost through FMI and in-process, and whole co-simulations."""
    from analysis.benchmark import format_benchmark, run_benchmark, write_benchmark
    from fmus.build import BuildError, build_fmus
    from fmus.control.design_data import DesignFileError, load_design

    fmu_dir = Path(args.fmu_dir)
    if not args.no_build:
        try:
            build_fmus(fmu_dir, log=lambda line: None)
        except (BuildError, ValueError) as exc:
            raise CommandError(str(exc)) from None
    scenario = read_scenario(Path(args.scenario) if args.scenario else default_scenario(), fmu_dir, args.stop_time)
    try:
        design = load_design(fmu_dir / "design.json")
    except DesignFileError as exc:
        raise CommandError(str(exc)) from None
    if args.repeats < 1:
        raise CommandError(f"--repeats must be at least 1, got {args.repeats}")
    log(f"Benchmark of {scenario.label} ({scenario.n_steps} steps per run, {args.repeats} passes):")
    report = run_benchmark(scenario, design, repeats=args.repeats, log=log)
    log("")
    log(format_benchmark(report))
    if args.out:
        log(f"\nwrote {write_benchmark(report, Path(args.out))}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m orchestrator``."""
    parser = argparse.ArgumentParser(prog="python -m orchestrator",
                                     description="Co-simulate the 5R RMPC-T system with fmpy.")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="co-simulate a scenario for one or all controllers")
    run.add_argument("scenario", nargs="?", help="scenario TOML (default: the paper's scenario)")
    run.add_argument("--controller", "-c", default="all",
                     help="variant(s) to run, comma-separated, or 'all' (default)")
    run.add_argument("--out", "-o", default=str(DEFAULT_OUT), help="results folder (default: %(default)s)")
    run.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR),
                     help="folder of the FMUs, built there if missing or stale (default: %(default)s)")
    run.add_argument("--no-build", action="store_true", help="use the FMUs in --fmu-dir as they are")
    run.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    run.set_defaults(handler=command_run)
    bench = sub.add_parser("bench", help="benchmark: per-block step cost through FMI and in-process, whole runs")
    bench.add_argument("scenario", nargs="?", help="scenario TOML (default: the paper's scenario)")
    bench.add_argument("--out", "-o", default=None, help="write the figures as JSON to this file")
    bench.add_argument("--repeats", type=int, default=3, help="passes over the run per measurement (default: 3)")
    bench.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="folder of the FMUs (default: %(default)s)")
    bench.add_argument("--no-build", action="store_true", help="use the FMUs in --fmu-dir as they are")
    bench.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    bench.set_defaults(handler=command_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.handler(args)
    except (CommandError, ScenarioError, SimulationError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
