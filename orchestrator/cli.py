"""Command line: ``python -m orchestrator run [SCENARIO] [--controller NAME|all] [--out DIR]``,
``python -m orchestrator run --ssp FILE.ssp [--out DIR]`` and
``python -m orchestrator export [SCENARIO] [--out DIR]``.

``run`` co-simulates a scenario once per selected variant (the paper's scenario names its
variants after the controllers: ``rmpct``, ``rmpc``, ``ctc``, ``ctc-nff``). With no
arguments it runs the shipped paper scenario for every variant, building the FMUs first
when they are missing or stale. Per variant it writes ``DIR/<variant>/signals.csv`` (every
signal, first column ``time``) and ``summary.json``; then the plots and ``report.md`` of
:mod:`analysis`, and prints the comparison table.

Results are written atomically: everything goes to a hidden staging folder inside DIR and
is moved into place only when every run succeeded, so a failed command leaves the previous
results (or nothing) behind. Errors are one line on stderr and a non-zero exit.

``run --ssp FILE`` runs an SSP archive (:mod:`orchestrator.ssp`: one we exported, another
tool's, or one edited by hand) instead: its one system is co-simulated with the master
settings of its orchestrator annotation (or, for a foreign SSP, the documented defaults:
Jacobi, element order, ``step_end``); ``--master`` and ``--stop-time`` override. It writes
``DIR/<file stem>/signals.csv``; when the signals of the robot system are there and a
controller FMU embeds ``design.json``, also ``summary.json``, ``design.json`` and the report.
``--master`` also overrides a TOML scenario's master.

``export`` writes, for each selected variant of a scenario, an SSP 1.0 archive
``DIR/<variant>.ssp`` (FMUs inside, parameters, the expanded connections, the master
settings; see :mod:`orchestrator.ssp`), and copies the FMUs and ``design.json`` into DIR
for tools that take FMUs one by one. Default DIR: ``build/ssp``.

``sweep`` runs a Monte-Carlo campaign on Dask (:func:`command_sweep`; the generic machinery
is :mod:`orchestrator.sweep`, the robot's perturbations and metrics :mod:`analysis.campaign`).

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
DEFAULT_EXPORT_DIR = Path("build") / "ssp"


class CommandError(Exception):
    """A user-facing error: printed as one line, exit code 1."""


def default_scenario() -> Path:
    """Path of the shipped paper scenario."""
    return Path(str(resources.files("orchestrator") / "scenarios" / "paper.toml"))


def read_scenario(path: Path, fmu_dir: Path, stop_time: float | None = None,
                  master: str | None = None):
    """Load ``path`` with FMU paths resolved against ``fmu_dir`` unless it sets ``fmu_dir``.

    ``stop_time`` replaces the scenario's ``[simulation] stop_time`` when given, ``master``
    its ``[simulation] master``.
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
        if master is not None:
            simulation["master"] = master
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


def _build(fmu_dir: Path, log: Callable[[str], Any] | None) -> None:
    """Build the FMUs and the design into ``fmu_dir`` when stale; a failure is a CommandError."""
    from fmus.build import BuildError, build_fmus

    if log is not None:
        log(f"FMUs in {fmu_dir}:")
    try:
        build_fmus(fmu_dir, log=log or (lambda line: None))
    except (BuildError, ValueError) as exc:
        raise CommandError(str(exc)) from None


def _prepare_robot_system(args: argparse.Namespace, log: Callable[[str], Any], master: str | None = None):
    """Build the FMUs (unless ``--no-build``), read the scenario, select the variants, load the
    design and check every variant's reference; returns
    ``(scenario_path, fmu_dir, scenario, variants, design, design_path)``."""
    from analysis.preflight import InadmissibleReference, check_reference
    from fmus.control.design_data import DesignFileError, load_design

    scenario_path = Path(args.scenario) if args.scenario else default_scenario()
    fmu_dir = Path(args.fmu_dir)
    if not args.no_build:
        _build(fmu_dir, log)
    scenario = read_scenario(scenario_path, fmu_dir, args.stop_time, master)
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
    return scenario_path, fmu_dir, scenario, variants, design, design_path


def command_run(args: argparse.Namespace, log: Callable[[str], Any] = print) -> int:
    """``run``: co-simulate, summarise, plot, report."""
    if getattr(args, "ssp", None):
        return command_run_ssp(args, log)
    from analysis.metrics import summarise_run, write_summary_json
    from analysis.report import format_comparison_table, write_report

    from .master import simulate
    from .results import write_csv

    scenario_path, fmu_dir, scenario, variants, design, design_path = _prepare_robot_system(
        args, log, master=getattr(args, "master", None))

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
    from fmus.control.design_data import DesignFileError, load_design

    if args.repeats < 1:
        raise CommandError(f"--repeats must be at least 1, got {args.repeats}")
    if args.sweep_samples < 0:
        raise CommandError(f"--sweep-samples must be 0 (skip) or more, got {args.sweep_samples}")
    if args.sweep_pairs < 1:
        raise CommandError(f"--sweep-pairs must be at least 1, got {args.sweep_pairs}")
    fmu_dir = Path(args.fmu_dir)
    if not args.no_build:
        _build(fmu_dir, None)
    scenario = read_scenario(Path(args.scenario) if args.scenario else default_scenario(), fmu_dir, args.stop_time)
    try:
        design = load_design(fmu_dir / "design.json")
    except DesignFileError as exc:
        raise CommandError(str(exc)) from None
    log(f"Benchmark of {scenario.label} ({scenario.n_steps} steps per run, {args.repeats} passes):")
    report = run_benchmark(scenario, design, fmu_dir / "design.json", repeats=args.repeats, log=log)
    if args.sweep_samples > 0:
        from analysis.benchmark import add_sweep_throughput

        add_sweep_throughput(report, scenario.path, fmu_dir, samples=args.sweep_samples,
                             pairs=args.sweep_pairs, log=log)
    log("")
    log(format_benchmark(report))
    if args.out:
        log(f"\nwrote {write_benchmark(report, Path(args.out))}")
    return 0


# --------------------------------------------------------------------------------------
# SSP: run --ssp FILE, export (see orchestrator.ssp)


def _design_in_fmus(scenario, target: Path):
    """The design embedded in one of the scenario's FMUs (``resources/design.json``), copied
    to ``target`` and loaded; ``None`` if no FMU embeds one (not the robot system)."""
    import zipfile

    from fmus.control.design_data import DesignFileError, load_design

    for component in scenario.components.values():
        try:
            with zipfile.ZipFile(component.fmu) as fmu:
                if "resources/design.json" not in fmu.namelist():
                    continue
                target.write_bytes(fmu.read("resources/design.json"))
        except (OSError, zipfile.BadZipFile):
            continue
        try:
            return load_design(target)
        except DesignFileError as exc:
            raise CommandError(f"component '{component.name}': {exc}") from None
    return None


def command_run_ssp(args: argparse.Namespace, log: Callable[[str], Any] = print) -> int:
    """``run --ssp FILE``: co-simulate the system of an SSP archive (see the module docstring)."""
    from .master import simulate
    from .results import write_csv
    from .ssp import open_ssp

    if args.scenario:
        raise CommandError("give either a SCENARIO or --ssp FILE, not both")
    if args.controller not in (None, "all"):
        raise CommandError("--controller selects variants of a TOML scenario; an SSP file holds "
                           "one system (export one .ssp per variant)")
    ssp_path = Path(args.ssp)
    label = ssp_path.stem if ssp_path.suffix else ssp_path.name
    out = Path(args.out)
    summaries: dict[str, Any] = {}
    with open_ssp(ssp_path, stop_time=args.stop_time, master=getattr(args, "master", None)) as scenario:
        from analysis import signals as sig
        from analysis.metrics import summarise_run, write_summary_json
        from analysis.preflight import InadmissibleReference, check_reference
        from analysis.report import format_comparison_table, write_report

        stage = _stage_dir(out)
        try:
            design = _design_in_fmus(scenario, stage / "design.json")
            if design is not None:
                try:
                    check_reference(scenario, design)
                except InadmissibleReference as exc:
                    raise CommandError(str(exc)) from None
            log(f"Co-simulating {ssp_path.name}: {scenario.stop_time - scenario.start_time:g} s at "
                f"{scenario.step_size * 1000:g} ms steps, {scenario.master}")
            progress = Progress(label)
            result = simulate(scenario, progress=progress)
            wall = progress.done(scenario.stop_time - scenario.start_time)
            folder = stage / label
            folder.mkdir()
            write_csv(result, folder / "signals.csv")
            if design is not None and all(name in result for name in sig.REQUIRED):
                components = scenario.components.values()
                settings = {"ssp": str(ssp_path), "variant": None, "master": scenario.master,
                            "step_size": scenario.step_size, "stop_time": scenario.stop_time,
                            "wall_time_s": wall,
                            "parameters": {c.name: dict(c.parameters) for c in components},
                            "fmus": {c.name: c.fmu.name for c in components}}
                summaries[label] = summarise_run(result, design, controller=label, settings=settings)
                write_summary_json(summaries[label], folder / "summary.json")
                write_report(stage)
            else:
                (stage / "design.json").unlink(missing_ok=True)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        _publish(stage, out)
    log("")
    if summaries:
        log(format_comparison_table(summaries))
        log(f"\nResults in {out}/ (report: {out / 'report.md'})")
    else:
        log(f"Signals in {out / label / 'signals.csv'} (not the robot system: no summary or report)")
    return 0


def command_export(args: argparse.Namespace, log: Callable[[str], Any] = print) -> int:
    """``export``: the FMUs and one SSP 1.0 archive per variant of a scenario."""

    from .ssp import write_ssp

    scenario_path = Path(args.scenario) if args.scenario else default_scenario()
    fmu_dir = Path(args.fmu_dir)
    if not args.no_build:
        _build(fmu_dir, log)
    scenario = read_scenario(scenario_path, fmu_dir, args.stop_time)
    variants = _select_variants(scenario, args.controller)
    out = Path(args.out)
    stage = _stage_dir(out)
    copied: dict[str, Path] = {}
    try:
        for variant in variants:
            sc = scenario.with_variant(variant)
            label = variant or scenario_path.stem
            target = stage / f"{label}.ssp"
            write_ssp(sc, target, name=f"{scenario_path.stem}-{label}",
                      description=scenario_path.name + (f", variant {variant}" if variant else ""))
            log(f"  {target.name:<13} written      {out / target.name}")
            for component in sc.components.values():
                source = component.fmu.resolve()
                previous = copied.get(component.fmu.name)
                if previous is not None and previous != source:
                    raise CommandError(f"two different FMUs are named {component.fmu.name}: "
                                       f"{previous} and {source}")
                if previous is None:
                    shutil.copy2(source, stage / component.fmu.name)
                    copied[component.fmu.name] = source
        design = fmu_dir / "design.json"
        if design.is_file():
            shutil.copy2(design, stage / "design.json")
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    _publish(stage, out)
    log(f"FMUs ({', '.join(sorted(copied))}) and {len(variants)} SSP file(s) in {out}/")
    return 0


def _add_ssp_arguments(sub, run) -> None:
    """``run --ssp/--master`` and the ``export`` subcommand."""
    run.add_argument("--ssp", metavar="FILE", default=None,
                     help="run the system of an SSP archive instead of a TOML scenario "
                          "(FMUs from the archive; --fmu-dir and --no-build do not apply)")
    run.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None,
                     help="override the master algorithm of the scenario or SSP")
    export = sub.add_parser("export", help="write the FMUs and an SSP 1.0 archive per variant, "
                                           "for other co-simulation tools")
    export.add_argument("scenario", nargs="?", help="scenario TOML (default: the paper's scenario)")
    export.add_argument("--controller", "-c", default="all",
                        help="variant(s) to export, comma-separated, or 'all' (default)")
    export.add_argument("--out", "-o", default=str(DEFAULT_EXPORT_DIR),
                        help="output folder (default: %(default)s)")
    export.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR),
                        help="folder of the FMUs, built there if missing or stale (default: %(default)s)")
    export.add_argument("--no-build", action="store_true", help="use the FMUs in --fmu-dir as they are")
    export.add_argument("--stop-time", type=float, default=None,
                        help="override the scenario's stop time [s] (the SSD's DefaultExperiment stopTime)")
    export.set_defaults(handler=command_export)


# --------------------------------------------------------------------------------------
# sweep: a Monte-Carlo campaign on Dask (see orchestrator.sweep and analysis.campaign)


def command_sweep(args: argparse.Namespace, log: Callable[[str], Any] = print) -> int:
    """``sweep``: a Monte-Carlo campaign of perturbed runs on Dask, resumable.

    Writes ``DIR/campaign.csv`` (a row per sample and controller, appended as samples
    finish), ``DIR/campaign.json`` (what the rows depend on), and at the end
    ``DIR/summary.json``, ``DIR/mse_distribution.png`` and ``DIR/worst_<controller>.png``
    (the worst sample of each controller, re-run here). Re-running the same command skips
    the samples done. Everything the arguments decide is checked before anything is written.
    """
    from analysis.campaign import (CampaignSetupError, SampleMetrics, format_campaign_table,
                                   perturbation_for, plot_mse_distribution, summarise_campaign,
                                   worst_sample)
    from analysis.metrics import write_summary_json
    from analysis.plots import plot_paths

    from . import sweep

    if args.samples < 1:
        raise CommandError(f"--samples must be at least 1, got {args.samples}")
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be at least 1, got {args.workers}")
    if args.seed < 0:
        raise CommandError(f"--seed must be a non-negative integer, got {args.seed}")
    if args.stop_time is not None and not (0.0 < args.stop_time < float("inf")):
        raise CommandError(f"--stop-time must be a positive number of seconds, got {args.stop_time}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(f"--out {out} is a file, not a folder")
    scenario_path, fmu_dir, scenario, variants, design, design_path = _prepare_robot_system(args, log)
    try:
        perturb = perturbation_for(scenario, args.perturbation)
    except CampaignSetupError as exc:
        raise CommandError(str(exc)) from None
    fmu_files = sorted({c.fmu for v in (scenario.variants or [None])
                        for c in scenario.with_variant(v).components.values()})
    missing = [str(f) for f in fmu_files if not f.is_file()]
    if missing:
        raise CommandError(f"FMU file not found: {missing[0]}")
    identity = {
        "scenario": str(scenario_path.resolve()),
        "scenario_sha256": sweep.file_digest([scenario_path]),
        "start_time": scenario.start_time, "stop_time": scenario.stop_time,
        "step_size": scenario.step_size, "master": scenario.master,
        "seed": args.seed,
        "perturbation": perturb.model.bounds(),
        "fmus_sha256": sweep.file_digest(fmu_files),
        "design_sha256": sweep.file_digest([design_path]),
    }
    campaign = sweep.Campaign(scenario=scenario, variants=tuple(variants), samples=args.samples,
                              seed=args.seed, perturb=perturb,
                              evaluate=SampleMetrics(str(design_path.resolve())), identity=identity)
    try:
        sweep.validate_campaign(campaign)
        sweep.check_resume(out, identity)
    except sweep.CampaignError as exc:
        raise CommandError(str(exc)) from None

    where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else \
        f"a local Dask cluster of {args.workers or os.cpu_count() or 1} worker process(es)"
    log(f"Campaign: {args.samples} sample(s) x {len(variants)} controller(s) "
        f"({', '.join(v or 'run' for v in variants)}), {scenario.stop_time - scenario.start_time:g} s each, "
        f"perturbation '{perturb.model.name}', seed {args.seed}, on {where}")
    started = time.perf_counter()
    progress = Progress("sweep")
    try:
        with sweep.open_client(args.workers, args.scheduler) as client:
            connected = time.perf_counter()
            outcome = sweep.run_campaign(campaign, out, client, progress=progress, log=log)
        if progress.tty:
            progress.stream.write("\n")
        summary = summarise_campaign(outcome.rows, settings={
            "csv": str(outcome.csv_path), "identity": identity,
            "samples_requested": args.samples, "controllers_requested": [v or "run" for v in variants],
            "new_rows": outcome.new_rows, "skipped": outcome.skipped,
            "wall_time_s": time.perf_counter() - started, "lost": [list(x) for x in outcome.lost],
            "timing": {"cluster_start_s": connected - started, "warmup_s": outcome.warmup_s,
                       "samples_s": outcome.samples_s, "samples_per_s": outcome.samples_per_s}})
        write_summary_json(summary, out / "summary.json")
        plot_mse_distribution(outcome.rows, out / "mse_distribution.png")
        for variant in variants:
            label = variant or "run"
            worst = worst_sample(outcome.rows, label)
            if worst is None:
                continue
            sid = int(worst["sample_id"])
            result, _ = sweep.rerun_sample(scenario, variant, sid, args.seed, perturb)
            if result is not None:
                plot_paths({f"{label} (worst: sample {sid})": result}, design, out / f"worst_{label}.png")
    except sweep.CampaignError as exc:
        raise CommandError(str(exc)) from None
    rate = f" ({outcome.samples_per_s:.1f} samples/s)" if outcome.samples_per_s else ""
    log(f"  sweep    {outcome.new_rows} new row(s), {outcome.skipped} already done, "
        f"{time.perf_counter() - started:.1f} s: cluster start {connected - started:.1f} s, "
        f"warm-up {outcome.warmup_s:.1f} s, samples {outcome.samples_s:.1f} s{rate}")
    log("")
    log(format_campaign_table(summary))
    log(f"\nCampaign in {out}/ ({sweep.CSV_NAME}, summary.json, mse_distribution.png, worst_*.png)")
    if outcome.lost:
        variant, sid, reason = outcome.lost[0]
        raise CommandError(f"{len(outcome.lost)} sample(s) could not be run (first: {variant} sample {sid}: "
                           f"{reason}); re-run the same command to run them")
    return 0


def _add_sweep_parser(sub) -> None:
    """The ``sweep`` subcommand."""
    sweep = sub.add_parser("sweep", help="Monte-Carlo campaign of perturbed runs on Dask (resumable)")
    sweep.add_argument("scenario", nargs="?", help="scenario TOML (default: the paper's scenario)")
    sweep.add_argument("--samples", "-n", type=int, required=True, help="samples per controller")
    sweep.add_argument("--controller", "-c", default="all",
                       help="variant(s) to run, comma-separated, or 'all' (default)")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", "-w", type=int, default=None,
                       help="worker processes of the local Dask cluster (default: the CPU count)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="use the running Dask scheduler at ADDRESS (e.g. tcp://host:8786); its "
                            "workers need the project installed and the FMU folder at the same path")
    sweep.add_argument("--out", "-o", default="campaign", help="campaign folder (default: %(default)s)")
    sweep.add_argument("--seed", type=int, default=0, help="campaign seed (default: %(default)s)")
    sweep.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    sweep.add_argument("--perturbation", "-p", default="design", choices=("design", "beyond"),
                       help="perturbation model (docs/campaign.md; default: %(default)s)")
    sweep.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR),
                       help="folder of the FMUs, built there if missing or stale (default: %(default)s)")
    sweep.add_argument("--no-build", action="store_true", help="use the FMUs in --fmu-dir as they are")
    sweep.set_defaults(handler=command_sweep)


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
    _add_ssp_arguments(sub, run)
    bench = sub.add_parser("bench", help="benchmark: per-block step cost through FMI and in-process, whole runs")
    bench.add_argument("scenario", nargs="?", help="scenario TOML (default: the paper's scenario)")
    bench.add_argument("--out", "-o", default=None, help="write the figures as JSON to this file")
    bench.add_argument("--repeats", type=int, default=5, help="passes over the run per measurement (default: 5)")
    bench.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="folder of the FMUs (default: %(default)s)")
    bench.add_argument("--no-build", action="store_true", help="use the FMUs in --fmu-dir as they are")
    bench.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")
    bench.add_argument("--sweep-samples", type=int, default=120,
                       help="samples of the 1- and 2-worker sweep throughput runs (0: skip; default 120)")
    bench.add_argument("--sweep-pairs", type=int, default=3,
                       help="alternating 1-worker / 2-worker sweep runs, medians reported (default 3)")
    bench.set_defaults(handler=command_bench)
    _add_sweep_parser(sub)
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
