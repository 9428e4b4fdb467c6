"""``python -m orchestrator``: the command line of the 5R robot co-simulation.

``run [SCENARIO] [--controller NAME,...|all] [--out DIR]`` co-simulates a scenario once per
selected variant (the paper scenario names its variants after the controllers: ``rmpct``,
``rmpc``, ``ctc``, ``ctc-nff``, and ``rmpct-dc`` beyond the paper), building the FMUs first
when they are missing or stale; per
variant it writes ``DIR/<variant>/signals.csv`` (every signal, first column ``time``) and
``summary.json``, then the plots and ``report.md`` of :mod:`analysis`, and prints the
comparison table. ``run --ssp FILE`` runs the system of an SSP archive instead.
``export`` writes the FMUs and two SSP 1.0 archives per variant (default ``build/ssp``: the
Jacobi-ready system for any master, and the Gauss-Seidel one for ours);
``sweep`` runs a Monte-Carlo campaign on Dask; ``bench`` measures the step costs;
``tune-ctc`` searches the CTC gains; ``calibrate`` simulates a kinematic calibration and
writes the design configuration of the calibrated robot. The handlers are in :mod:`.commands`.

Errors are one line ``error: ...`` on stderr and exit code 1; every package's base error
is caught here, once. The arguments every command shares are checked here before the
command starts (:func:`check_arguments`): ``--stop-time``, the ``--out`` folder, and the
scenario file's text.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import math
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from orchestrator import interrupts
from orchestrator.files import check_output_folder
from orchestrator.scenario import read_scenario_file

from . import commands
from .errors import ERRORS, CommandError
from .system import DEFAULT_FMU_DIR, FMU_KINDS

DEFAULT_OUT = "results"
DEFAULT_EXPORT_DIR = os.path.join("build", "ssp")
SCENARIO_HELP = "scenario TOML (default: the paper's scenario)"
#: The commands whose ``--out`` is a folder (``bench --out`` is a file).
OUT_FOLDER_COMMANDS = ("run", "export", "sweep")


def _common(parser: argparse.ArgumentParser, *, controller: bool = True, build: bool = True,
            fmu_kind: str = "python") -> None:
    """The arguments most commands share: scenario, variants, FMU folder and kind, stop time."""
    parser.add_argument("scenario", nargs="?", help=SCENARIO_HELP)
    if controller:
        parser.add_argument("--controller", "-c", default="all",
                            help="variant(s), comma-separated, or 'all' (default)")
    parser.add_argument("--design-config", metavar="FILE", default=None,
                        help="design configuration TOML (the robot, its limits, the weights; values overlaid on "
                             "fmus/design/default_design.toml): the design is run and the FMUs built for it "
                             "(default: the default design)")
    parser.add_argument("--fmu-dir", default=None,
                        help=f"folder of the FMUs, built there if missing or stale; it holds one design (default: "
                             f"{DEFAULT_FMU_DIR}, or {DEFAULT_FMU_DIR}-<12 hex of the configuration's hash> with "
                             "--design-config)")
    if build:
        parser.add_argument("--no-build", action="store_true", help="use the FMUs in --fmu-dir as they are")
    parser.add_argument("--fmu-kind", choices=FMU_KINDS, default=fmu_kind,
                        help="pythonfmu FMUs, or native (C) FMUs for the blocks that have one and pythonfmu for "
                             "the others (default: %(default)s; docs/results.md, 'Without Python: the native FMUs')")
    parser.add_argument("--stop-time", type=float, default=None, help="override the scenario's stop time [s]")


def package_version() -> str:
    """The installed package's version (pyproject.toml's, through the package metadata)."""
    try:
        return importlib.metadata.version("rmpct-5r")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (the project is not installed: pip install -e .)"


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m orchestrator``."""
    parser = argparse.ArgumentParser(prog="python -m orchestrator",
                                     description="Co-simulate the 5R RMPC-T system with fmpy.")
    parser.add_argument("--version", action="version", version=f"rmpct-5r {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="co-simulate a scenario for one or all controllers")
    _common(run)
    run.add_argument("--out", "-o", default=DEFAULT_OUT, help="results folder (default: %(default)s)")
    run.add_argument("--ssp", metavar="FILE", default=None,
                     help="run the system of an SSP archive instead of a TOML scenario "
                          "(FMUs from the archive; --fmu-dir, --fmu-kind and --no-build do not apply)")
    run.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None,
                     help="override the master algorithm of the scenario or SSP (jacobi on a scenario at the "
                          "sample period: the Jacobi-ready 1 ms configuration)")
    run.set_defaults(handler=commands.command_run)

    export = sub.add_parser("export", help="write the FMUs and two SSP 1.0 archives per variant (Jacobi-ready, "
                                           "and Gauss-Seidel for our master), "
                                           "for other co-simulation tools")
    _common(export, fmu_kind="native")  # the native FMUs are the portable ones
    export.add_argument("--out", "-o", default=DEFAULT_EXPORT_DIR, help="output folder (default: %(default)s)")
    export.set_defaults(handler=commands.command_export)

    sweep = sub.add_parser("sweep", help="Monte-Carlo campaign of perturbed runs on Dask (resumable)")
    _common(sweep)
    sweep.add_argument("--samples", "-n", type=int, required=True, help="samples per controller")
    where = sweep.add_mutually_exclusive_group()
    where.add_argument("--workers", "-w", type=int, default=None,
                       help="worker processes of the local Dask cluster (default: the CPU count)")
    where.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on the Dask cluster of the scheduler at ADDRESS (e.g. tcp://host:8786): "
                            "its workers need the project installed, no shared folder (the FMUs and the "
                            "design go to them by content; docs/campaign.md)")
    sweep.add_argument("--out", "-o", default="campaign", help="campaign folder (default: %(default)s)")
    sweep.add_argument("--seed", type=int, default=0, help="campaign seed (default: %(default)s)")
    sweep.add_argument("--master", choices=("gauss-seidel", "jacobi"), default=None,
                       help="override the master algorithm of the scenario (jacobi: the Jacobi-ready configuration)")
    sweep.add_argument("--perturbation", "-p", default="design", choices=("design", "beyond", "nominal"),
                       help="perturbation model (docs/campaign.md; default: %(default)s)")
    sweep.add_argument("--faults", default=None, metavar="KINDS",
                       help="inject one sensor fault per sample at a random time and joint: 'all', or some of "
                            "stuck, drop, noise, jump, comma-separated (docs/faults.md)")
    sweep.add_argument("--calibration", default=None, metavar="RANGES",
                       help="set each sample's estimator geometry to a simulated calibration of its plant: 'default' "
                            "(poses=10:100,sigma=5e-6:1e-4,counts=0/16384/65536/262144) or some of those KEY=VALUE "
                            "pairs, comma-separated (docs/campaign.md)")
    sweep.set_defaults(handler=commands.command_sweep)

    bench = sub.add_parser("bench", help="benchmark: per-block step cost through FMI and in-process, whole runs")
    _common(bench, controller=False)
    bench.add_argument("--out", "-o", default=None, help="write the figures as JSON to this file")
    bench.add_argument("--repeats", type=int, default=5, help="passes over the run per measurement (default: 5)")
    bench.add_argument("--sweep-samples", type=int, default=120,
                       help="samples of the 1- and 2-worker sweep throughput runs (0: skip; default 120)")
    bench.add_argument("--sweep-pairs", type=int, default=3,
                       help="alternating 1-worker / 2-worker sweep runs, medians reported (default 3)")
    bench.set_defaults(handler=commands.command_bench)

    tune = sub.add_parser("tune-ctc", help="search the CTC gains: best MSE that respects the limits")
    _common(tune, controller=False)
    tune.add_argument("--omega", type=float, nargs="+", help="natural frequencies to try [1/s]")
    tune.set_defaults(handler=commands.command_tune_ctc)

    calibrate = sub.add_parser("calibrate", help="simulate a laser-tracker calibration of the robot's geometry and "
                                                 "write the design configuration of the calibrated robot")
    calibrate.add_argument("--out", "-o", required=True, metavar="FILE", help="design configuration TOML to write")
    calibrate.add_argument("--design-config", metavar="BASE", default=None,
                           help="the design configuration of the robot calibrated (its [robot.real] is measured, "
                                "its [robot.identified] the start; default: the default design)")
    calibrate.add_argument("--poses", type=int, default=None, metavar="N",
                           help="poses measured, drawn over the workspace polygon X (default: 50)")
    calibrate.add_argument("--poses-file", metavar="CSV", default=None,
                           help="measure these poses instead: a CSV with the header x,y [m], every pose in X, "
                                "at least 8 (not with --poses)")
    calibrate.add_argument("--sigma", type=float, default=2e-5,
                           help="tracker noise per axis [m] (default: %(default)s)")
    calibrate.add_argument("--encoder-counts", type=int, default=0, metavar="C",
                           help="encoder counts per revolution (0: ideal, the estimator FMU's default; "
                                "default: %(default)s)")
    calibrate.add_argument("--seed", type=int, default=0, help="seed of the poses and the noise (default: %(default)s)")
    calibrate.add_argument("--k-sigma", type=float, default=3.0,
                           help="standard deviations V is widened by (default: %(default)s)")
    calibrate.set_defaults(handler=commands.command_calibrate)
    return parser


def check_arguments(args: argparse.Namespace) -> None:
    """Check the arguments the commands share, before a command builds or runs anything.

    ``--stop-time`` is a positive, finite number of seconds; the ``--out`` folder of ``run``,
    ``export`` and ``sweep`` is a folder that exists or can be created, and can be written
    (:func:`orchestrator.files.check_output_folder`); the scenario file, if it is a file,
    is UTF-8 TOML that can be parsed (:func:`orchestrator.scenario.read_scenario_file`; a
    missing one is reported where it is read). Its content is validated when it is read.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Raises
    ------
    CommandError, OrchestratorError
        The first argument that is not usable, in one line.
    """
    stop_time = getattr(args, "stop_time", None)
    if stop_time is not None and not (0.0 < stop_time < math.inf):
        raise CommandError(f"--stop-time must be a positive, finite number of seconds, got {stop_time}")
    if args.command in OUT_FOLDER_COMMANDS:
        check_output_folder(args.out, "--out")
    scenario = getattr(args, "scenario", None)
    try:
        is_file = bool(scenario) and Path(scenario).is_file()
    except OSError as exc:  # a name longer than the system allows, ...
        raise CommandError(f"scenario {scenario} cannot be read: {exc.strerror or exc}") from None
    if is_file:
        read_scenario_file(scenario)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code: 0 on success, 1 on a reported error, 130 when interrupted (2 for a
        usage error, from argparse).
    """
    with interrupts.ctrl_c_held() as ctrl_c:  # Ctrl-C held while FMU code may run, raised after it
        try:
            args = build_parser().parse_args(argv)
            check_arguments(args)
            code = args.handler(args)
            interrupts.raise_held()  # a signal held in FMU code no later step of the command raised
            return code
        except ERRORS as exc:  # one line (anything else is a bug and shows its traceback)
            if _terminated_at:  # SIGTERM raised inside an FMU's own Python (pythonfmu swallows it): the real cause
                return _report_terminated()
            if ctrl_c is not None and ctrl_c.pressed:  # the same for Ctrl-C
                return _report_interrupted()
            print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
            return 1
        except Terminated:
            return _report_terminated()
        except KeyboardInterrupt:  # a Ctrl-C held first wins, but not over a SIGTERM that followed it
            return _report_terminated() if _terminated_at else _report_interrupted()


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: raised where the process is, so every ``finally`` cleans up as for Ctrl-C."""


_MAIN_PROCESS = os.getpid()
#: Whether SIGTERM arrived: a failure that follows is reported as the termination it is.
_terminated_at: list[int] = []


def _report_terminated() -> int:
    print("error: terminated (SIGTERM); what the command had begun to write was removed", file=sys.stderr)
    return 143


def _report_interrupted() -> int:
    print("error: interrupted", file=sys.stderr)
    return 130


def _terminated(signum: int, frame: object) -> None:
    """SIGTERM in the command's process: :class:`Terminated` once (a second SIGTERM waits for the cleanup).

    A process forked from it (the campaign's fork server and its Dask workers) ends as by default.
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL if os.getpid() != _MAIN_PROCESS else signal.SIG_IGN)
    if os.getpid() != _MAIN_PROCESS:
        os.kill(os.getpid(), signal.SIGTERM)
        return
    _terminated_at.append(signum)
    if interrupts.inside_fmu_calls():  # raised there, pythonfmu's C++ layer would swallow it: the master raises it
        interrupts.hold(Terminated(signum))
        return
    raise Terminated(signum)


def run_and_exit() -> None:
    """Run :func:`main` and end the process with its exit code, without interpreter teardown.

    pythonfmu 0.7's native layer can leave the heap in a state that glibc rejects during the
    interpreter's teardown (an abort *after* all results are written), which would turn a
    successful command into a crash (see docs/limits.md). SIGTERM ends a command as Ctrl-C
    does: its working folders and half-written outputs are removed (exit code 143). Ctrl-C ends
    it the same way with exit code 130 (:func:`main`); both are raised where the master's own
    code runs, not inside an FMU's (:mod:`orchestrator.interrupts`).
    """
    global _MAIN_PROCESS
    _MAIN_PROCESS = os.getpid()
    signal.signal(signal.SIGTERM, _terminated)
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
