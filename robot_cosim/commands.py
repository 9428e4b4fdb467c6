"""The commands of ``python -m orchestrator``: run, export, sweep, bench, tune-ctc, calibrate.

Each ``command_*`` takes the parsed arguments and a ``log`` callable, returns the exit code,
and raises the packages' errors (caught once, in :func:`robot_cosim.cli.main`). Results are
written through :func:`orchestrator.files.staged_output`: a failed command leaves the
previous results (or nothing) behind.
"""

from __future__ import annotations

import argparse
import functools
import os
import shutil
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fmus.builder import BuildError, native_dir
from fmus.builder.native_fmu import compiler
from fmus.runtime.design_data import load_design
from orchestrator.files import staged_output
from orchestrator.master import simulate
from orchestrator.results import write_csv

from .designs import (
    check_fmu_designs,
    design_in_fmus,
    design_of_folder,
    fmu_dir_for,
    identity_of,
    requested_design,
)
from .errors import CommandError
from .progress import Progress
from .system import (
    RobotSystem,
    build_step,
    check_references,
    default_scenario,
    display_path,
    prepare_robot_system,
    read_scenario,
    run_settings,
    select_variants,
)

Log = Callable[[str], Any]


def _system(args: argparse.Namespace, log: Log | None, **overrides: Any) -> RobotSystem:
    return prepare_robot_system(args.scenario, args.fmu_dir, controller=args.controller, no_build=args.no_build,
                                stop_time=args.stop_time, log=log, fmu_kind=args.fmu_kind,
                                design_config=args.design_config, **overrides)


def command_run(args: argparse.Namespace, log: Log = print) -> int:
    """``run``: co-simulate every selected variant, summarise, plot, report (:mod:`.api`)."""
    if args.ssp:
        return command_run_ssp(args, log)
    from .api import run_system

    study = run_system(_system(args, log, master=args.master), progress=True, fmu_kind=args.fmu_kind, log=log)
    out = Path(args.out)
    report = study.write(out)
    log("")
    log(study.table())
    for line in study.warnings():
        log(f"warning: {line}")
    log(f"\nResults in {out}/ (report: {report})")
    return 0


def command_run_ssp(args: argparse.Namespace, log: Log = print) -> int:
    """``run --ssp FILE``: co-simulate the one system of an SSP archive.

    The master settings come from the archive's orchestrator annotation (a foreign SSP gets
    the documented defaults); ``--master`` and ``--stop-time`` override. Writes
    ``DIR/<file stem>/signals.csv``, and for the robot system (a controller FMU embeds
    ``design.json``) also ``summary.json``, ``design.json`` and the report.
    """
    from analysis import signals as sig
    from analysis.metrics import summarise_run, write_summary_json
    from analysis.report import format_comparison_table, write_report
    from analysis.run_folder import new_run_id
    from analysis.run_warnings import run_warnings
    from orchestrator.ssp import open_ssp

    if args.scenario:
        raise CommandError("give either a SCENARIO or --ssp FILE, not both")
    if args.controller not in (None, "all"):
        raise CommandError("--controller selects variants of a TOML scenario; an SSP file holds "
                           "one system (export one .ssp per variant)")
    ssp_path = Path(args.ssp)
    label = ssp_path.stem if ssp_path.suffix else ssp_path.name
    out = Path(args.out)
    summaries: dict[str, Any] = {}
    with open_ssp(ssp_path, stop_time=args.stop_time, master=args.master) as scenario, \
            staged_output(out) as stage:
        design = design_in_fmus(scenario, stage / "design.json")
        if design is not None:
            check_fmu_designs(scenario, [None], identity_of(design))
        checks = check_references(scenario, [None], design) if design is not None else {}
        for check in checks.values():
            if check.message:
                log(f"warning: {check.message}")
        log(f"Co-simulating {ssp_path.name}: {scenario.stop_time - scenario.start_time:g} s at "
            f"{scenario.step_size * 1000:g} ms steps, {scenario.master}")
        progress = Progress(label)
        result = simulate(scenario, progress=progress)
        wall = progress.done(scenario.stop_time - scenario.start_time)
        folder = stage / label
        folder.mkdir()
        write_csv(result, folder / "signals.csv")
        if design is not None and all(name in result for name in sig.REQUIRED):
            settings = run_settings(scenario, wall, ssp=display_path(ssp_path), run_id=new_run_id())
            if "run" in checks:
                settings["reference_check"] = checks["run"].to_dict()
            summaries[label] = summarise_run(result, design, controller=label, settings=settings)
            write_summary_json(summaries[label], folder / "summary.json")
            write_report(stage, title=out.resolve().name)
        else:
            (stage / "design.json").unlink(missing_ok=True)
    log("")
    if summaries:
        log(format_comparison_table(summaries))
        for line in run_warnings(summaries):
            log(f"warning: {line}")
        log(f"\nResults in {out}/ (report: {out / 'report.md'})")
    else:
        log(f"Signals in {out / label / 'signals.csv'} (not the robot system: no summary or report)")
    return 0


#: The configurations ``export`` writes: file suffix, master, and what the SSP is for.
EXPORTED_MASTERS = (("", "jacobi", "Jacobi-ready: any master"),
                    ("-gauss-seidel", "gauss-seidel", "Gauss-Seidel at the sample period: our master"))


def command_export(args: argparse.Namespace, log: Log = print) -> int:
    """``export``: the FMUs, ``design.json`` and two SSP 1.0 archives per selected variant.

    ``<variant>.ssp`` is the Jacobi-ready system (:func:`robot_cosim.loop_timing.configure_loop`:
    1 ms steps, the blocks configured for the loop delay a master that exchanges after every
    FMU stepped puts on every connection): it runs in libcosim or any such master as it is.
    ``<variant>-gauss-seidel.ssp`` is the system at the sample period for our Gauss-Seidel
    master (its order in the orchestrator annotation). By default (``--fmu-kind native``) each
    block with a native build is written as its native FMU, which needs no Python in the
    importing process; the others as their pythonfmu FMU.
    """
    from orchestrator.ssp import write_ssp
    from orchestrator.ssp.connections import connection_table

    scenario_path = Path(args.scenario) if args.scenario else default_scenario()
    requested = requested_design(args.design_config)
    fmu_dir = fmu_dir_for(args.fmu_dir, requested)
    if args.no_build:
        design_of_folder(fmu_dir, requested if args.design_config is not None else None)
    else:
        build_step(fmu_dir, log, args.fmu_kind, requested.config)
    configurations = [(suffix, read_scenario(scenario_path, fmu_dir, args.stop_time, master,
                                             log if suffix == EXPORTED_MASTERS[0][0] else None, args.fmu_kind), text)
                      for suffix, master, text in EXPORTED_MASTERS]
    design = load_design(fmu_dir / "design.json") if (fmu_dir / "design.json").is_file() else None
    variants = select_variants(configurations[0][1], args.controller)
    if design is not None:
        log(f"design: {design.config_source} ({identity_of(design).short})")
        for _, scenario, _ in configurations:
            check_fmu_designs(scenario, variants, identity_of(design))
    out = Path(args.out)
    copied: dict[str, Path] = {}
    with staged_output(out) as stage:
        for variant in variants:
            label = variant or scenario_path.stem
            for suffix, scenario, text in configurations:
                sc = scenario.with_variant(variant)
                if design is not None:
                    for check in check_references(scenario, [variant], design).values():
                        if check.message and suffix == EXPORTED_MASTERS[0][0]:
                            log(f"warning: {check.message}")
                target = stage / f"{label}{suffix}.ssp"
                write_ssp(sc, target, name=f"{scenario_path.stem}-{label}{suffix}",
                          description=scenario_path.name + (f", variant {variant}" if variant else "")
                          + f"; {text}, {sc.step_size * 1000:g} ms steps")
                log(f"  {target.name:<26} written      {out / target.name} ({text}, {sc.step_size * 1000:g} ms)")
                for component in sc.components.values():
                    source = component.fmu.resolve()
                    previous = copied.get(component.fmu.name)
                    if previous is not None and previous != source:
                        raise CommandError(f"two different FMUs are named {component.fmu.name}: "
                                           f"{previous} and {source}")
                    if previous is None:
                        shutil.copy2(source, stage / component.fmu.name)
                        copied[component.fmu.name] = source
        if design is not None:
            shutil.copy2(fmu_dir / "design.json", stage / "design.json")
        first = configurations[0][1].with_variant(variants[0])  # the same wiring in every variant
        (stage / "connections.md").write_text(f"# Connections of {scenario_path.name} (every variant; "
                                              "docs/other-tools.md)\n\n"
                                              + connection_table(first))
    log(f"FMUs ({', '.join(sorted(copied))}) and {len(variants) * len(configurations)} SSP file(s) in {out}/; "
        "the wiring in connections.md")
    return 0


def command_bench(args: argparse.Namespace, log: Log = print) -> int:
    """``bench``: per-block step cost through FMI and in-process, whole co-simulations, sweeps."""
    from .bench.benchmark import run_benchmark
    from .bench.report import format_benchmark, write_benchmark
    from .bench.sweep import add_sweep_throughput

    if args.repeats < 1:
        raise CommandError(f"--repeats must be at least 1, got {args.repeats}")
    if args.sweep_samples < 0:
        raise CommandError(f"--sweep-samples must be 0 (skip) or more, got {args.sweep_samples}")
    if args.sweep_pairs < 1:
        raise CommandError(f"--sweep-pairs must be at least 1, got {args.sweep_pairs}")
    built = args.no_build
    requested = requested_design(args.design_config)
    fmu_dir = fmu_dir_for(args.fmu_dir, requested)
    if not built and args.fmu_kind == "python":  # both kinds: the native FMUs are timed beside the pythonfmu ones
        try:
            compiler()
            build_step(fmu_dir, None, "native", requested.config)
            built = True
        except BuildError as exc:
            log(f"Native FMUs left out of the benchmark: {exc}")
    system = prepare_robot_system(args.scenario, fmu_dir, controller=None, no_build=built,
                                  stop_time=args.stop_time, log=None, fmu_kind=args.fmu_kind,
                                  design_config=args.design_config)
    scenario = system.scenario
    log(f"Benchmark of {scenario.label} ({scenario.n_steps} steps per run, {args.repeats} passes):")
    jacobi = None
    if scenario.master != "jacobi":  # the Jacobi-ready configuration beside it
        jacobi = read_scenario(system.scenario_path, system.fmu_dir, args.stop_time, "jacobi",
                               fmu_kind=args.fmu_kind)
    native = None
    if args.fmu_kind == "python" and native_dir(system.fmu_dir).is_dir():  # the native FMUs beside them
        native = read_scenario(system.scenario_path, system.fmu_dir, args.stop_time, fmu_kind="native")
    report = run_benchmark(scenario, system.design, system.design_path, repeats=args.repeats, log=log,
                           jacobi=jacobi, native=native)
    if args.sweep_samples > 0:
        add_sweep_throughput(report, scenario.path, system.fmu_dir, samples=args.sweep_samples,
                             pairs=args.sweep_pairs, log=log)
    log("")
    log(format_benchmark(report))
    if args.out:
        log(f"\nwrote {write_benchmark(report, Path(args.out))}")
    return 0


def command_sweep(args: argparse.Namespace, log: Log = print) -> int:
    """``sweep``: a Monte-Carlo campaign of perturbed runs on Dask, resumable.

    Writes ``DIR/campaign.csv`` (a row per sample and variant, appended as samples finish),
    ``DIR/campaign.json`` (what the rows depend on), and at the end ``DIR/summary.json``,
    ``DIR/mse_distribution.png`` and ``DIR/worst_<controller>.png`` (the worst sample of
    each controller, re-run here: :mod:`.campaigns.outputs`). Re-running the same command
    skips the samples done. Everything the arguments decide is checked before anything is
    written. The FMUs and ``design.json`` go to the workers by content (no shared folder
    needed); the summary reads back only the columns it needs, so the client's memory stays
    nearly flat in the number of samples (its peak is ``settings.timing.client_peak_rss_mib``).
    A local cluster's workers are forks of one server
    (:func:`orchestrator.campaigns.worker_server.start_worker_server`): forked from this process
    once the campaign is checked, with its imports and the designs' Φ⊕V bounds
    (:func:`.campaigns.samples.prepare_metrics`), or spawned while the scenario is checked;
    the cluster starts while the figures' modules are imported and stops while the figures are made.
    """
    from orchestrator.campaigns import sweep

    from .campaigns.calibration import parse_calibration
    from .campaigns.faults import FaultModel
    from .campaigns.samples import SampleMetrics, perturbation_for, prepare_metrics

    if args.samples < 1:
        raise CommandError(f"--samples must be at least 1, got {args.samples}")
    if args.workers is not None and args.workers < 1:
        raise CommandError(f"--workers must be at least 1, got {args.workers}")
    if args.seed < 0:
        raise CommandError(f"--seed must be a non-negative integer, got {args.seed}")
    out = Path(args.out)  # a usable folder (robot_cosim.cli.check_arguments), as --stop-time
    faults = None
    if args.faults is not None:
        try:
            kinds = tuple(k.strip() for k in args.faults.split(",") if k.strip())
            faults = FaultModel() if kinds == ("all",) else FaultModel(kinds=kinds)
        except ValueError as exc:
            raise CommandError(f"--faults: {exc}") from None
    calibration_model = None if args.calibration is None else parse_calibration(args.calibration)  # before the build
    worker_modules = sweep.worker_modules(perturbation_for, SampleMetrics)
    local = args.scheduler is None
    if local and not sweep.can_fork_here():  # a spawned server imports while the scenario is checked
        sweep.start_worker_server(worker_modules)
    system = _system(args, log, master=args.master)
    calibration = None if calibration_model is None else calibration_model.bind(system.design)
    campaign = _sweep_campaign(args, system, perturbation_for(system.scenario, args.perturbation, faults, calibration))
    sweep.check_resume(out, campaign.identity)
    where = f"the Dask scheduler at {args.scheduler}" if args.scheduler else \
        f"a local Dask cluster of {args.workers or os.cpu_count() or 1} worker process(es)"
    log(f"Campaign: {args.samples} sample(s) x {len(system.variants)} controller(s) "
        f"({', '.join(v or 'run' for v in system.variants)}), "
        f"{system.scenario.stop_time - system.scenario.start_time:g} s each, perturbation "
        f"'{campaign.perturb.model.name}'{' with sensor faults' if faults else ''}"
        f"{' and a calibrated estimator' if calibration else ''}, seed {args.seed}, on {where}")
    if local:  # forked from here: the workers start with this process's imports and the designs' bounds
        sweep.start_worker_server(worker_modules, prepare=functools.partial(
            prepare_metrics, system.scenario, system.variants, system.design))
    started = time.perf_counter()
    progress = Progress("sweep")
    with sweep.in_background(sweep.open_client(args.workers, args.scheduler, preload=worker_modules)) as cluster:
        from .campaigns.outputs import write_campaign_outputs  # its imports (matplotlib) while the cluster starts

        client = cluster.value()
        connected = time.perf_counter()
        outcome = sweep.run_campaign(campaign, out, client, progress=progress, log=log)
        cluster.close()  # the cluster stops while the summary and the figures are made
        progress.end_line()
        write_campaign_outputs(campaign, outcome, system, out, log, requested=args.samples, started=started,
                               cluster_start_s=connected - started)
    if outcome.lost:
        variant, sid, reason = outcome.lost[0]
        raise CommandError(f"{len(outcome.lost)} sample(s) could not be run (first: {variant} sample {sid}: "
                           f"{reason}); re-run the same command to run them")
    return 0


def _sweep_campaign(args: argparse.Namespace, system: RobotSystem, perturb: Any) -> Any:
    """The campaign of ``sweep``: the system's variants, the perturbation, the metrics and the identity."""
    from orchestrator.campaigns import sweep

    from .campaigns.samples import SampleMetrics

    scenario = system.scenario
    fmu_files = sorted({c.fmu for v in (scenario.variants or [None])
                        for c in scenario.with_variant(v).components.values()})
    missing = [str(f) for f in fmu_files if not f.is_file()]
    if missing:
        raise CommandError(f"FMU file not found: {missing[0]}")
    identity = {
        "scenario": str(system.scenario_path.resolve()),
        "scenario_sha256": sweep.file_digest([system.scenario_path]),
        "start_time": scenario.start_time, "stop_time": scenario.stop_time,
        "step_size": scenario.step_size, "master": scenario.master,
        "seed": args.seed,
        **perturb.identity(),
        "fmus_sha256": sweep.file_digest(fmu_files),
        "design_sha256": sweep.file_digest([system.design_path]),
    }
    # the design travels by content: each worker builds the metrics on its cached copy
    evaluate = sweep.WithFiles.of(SampleMetrics, design_path=sweep.ShippedFile.of(system.design_path))
    campaign = sweep.Campaign(scenario=scenario, variants=tuple(system.variants), samples=args.samples,
                              seed=args.seed, perturb=perturb, evaluate=evaluate, identity=identity)
    sweep.validate_campaign(campaign)
    return campaign


def command_tune_ctc(args: argparse.Namespace, log: Log = print) -> int:
    """``tune-ctc``: the CTC gain search (best MSE that respects the limits); prints the table."""
    from .ctc_tuning import DEFAULT_OMEGAS, format_tuning, tune_ctc

    system = prepare_robot_system(args.scenario, args.fmu_dir, controller=None, no_build=args.no_build,
                                  stop_time=args.stop_time, log=None, fmu_kind=args.fmu_kind,
                                  design_config=args.design_config)
    results = tune_ctc(system.scenario, system.design, omegas=args.omega or DEFAULT_OMEGAS, log=log)
    log(format_tuning(results))
    for variant, (best, _) in results.items():
        if best is None:
            log(f"{variant}: no gain of the grid respects the limits")
        else:
            log(f"{variant}: kp = {best.kp:g}, kd = {best.kd:g} (omega_n = {best.omega_n:g} 1/s), "
                f"mse = {best.mse:.4e} m²")
    return 0


def command_calibrate(args: argparse.Namespace, log: Log = print) -> int:
    """``calibrate``: a simulated laser-tracker calibration; writes the calibrated robot's design configuration.

    The options and the ``--out`` folder are checked first, the file is written (atomically)
    only once everything is computed, then the summary is printed (:mod:`fmus.calibration`,
    docs/calibration.md).
    """
    from fmus.calibration import DEFAULT_POSES, calibrate, check_options, check_target

    if not 0.0 < args.sigma < float("inf"):
        raise CommandError(f"--sigma must be a positive number of metres (the tracker noise), got {args.sigma}")
    if args.poses is not None and args.poses_file is not None:
        raise CommandError("give either --poses N (drawn over X) or --poses-file CSV (the poses), not both")
    check_options(DEFAULT_POSES if args.poses is None else args.poses, args.sigma, args.encoder_counts, args.seed,
                  args.k_sigma, names={"n_poses": "--poses", "sigma": "--sigma", "counts_per_revolution":
                                       "--encoder-counts", "seed": "--seed", "k_sigma": "--k-sigma"})
    out = check_target(args.out, "--out")
    run = calibrate(args.design_config, n_poses=args.poses, sigma=args.sigma, counts_per_revolution=args.encoder_counts,
                    seed=args.seed, k_sigma=args.k_sigma, poses_file=args.poses_file)
    written = run.write(out)
    for line in run.summary():
        log(line)
    log(f"wrote {written} (python -m orchestrator run --design-config {written})")
    return 0
