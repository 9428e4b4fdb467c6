"""The Python API: a scenario, its controllers and a design in; summaries, signals and a report out.

The command line's ``run`` is this module: :func:`run` builds what is stale, checks the
design and every reference (:func:`~robot_cosim.system.prepare_robot_system`), co-simulates
each selected variant and returns a :class:`Study`; :meth:`Study.write` writes the run
folder ``python -m orchestrator run`` writes (signals, summaries, figures, ``report.md``).
:func:`scenario_from_table` makes a scenario of one's own trajectory, a CSV file or an
array of ``t, x, y`` rows. A short tour (docs/api.md has the whole)::

    import robot_cosim as rc

    study = rc.run(rc.scenario_from_table("figure8.csv", "work"), controllers=["rmpct", "ctc"])
    print(study.table())                       # the comparison table of the command line
    x = study["rmpct"]["plant.x"]              # any signal, a numpy array over study["rmpct"].time
    study.write("results/figure8")             # signals.csv, summary.json, figures, report.md
"""

from __future__ import annotations

import contextlib
import math
import shutil
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from fmus.runtime.reference_table import (
    DERIVATIVE_COLUMNS,
    REQUIRED_COLUMNS,
    parse_reference_table,
    read_reference_table,
)
from orchestrator.files import staged_output
from orchestrator.master import simulate
from orchestrator.results import SimulationResult, write_csv

from .errors import CommandError
from .progress import Progress
from .system import RobotSystem, default_scenario, display_path, prepare_robot_system, run_settings
from .tables import SINUSOID_PARAMETERS, TABLE_KEY

__all__ = ["Study", "VariantRun", "load", "run", "run_system", "scenario_from_table"]

Log = Callable[[str], Any]


@dataclass(frozen=True)
class VariantRun:
    """One variant's co-simulation: its signals and its summary.

    Attributes
    ----------
    label : str
        The variant (``"run"`` for a scenario without variants).
    result : SimulationResult
        Every signal at every communication point (``result.names``; ``plant.x``, ...).
    summary : dict
        The metrics of :func:`analysis.metrics.summarise_run` (``mse``, ``violations``,
        ``hypotheses``, ``settings``, ...), as ``summary.json`` holds them.
    """

    label: str
    result: SimulationResult
    summary: dict[str, Any]

    @property
    def time(self) -> np.ndarray:
        """The communication points [s]."""
        return self.result.time

    @property
    def names(self) -> list[str]:
        """The signals' names (``component.variable``)."""
        return self.result.names

    def __getitem__(self, name: str) -> np.ndarray:
        """A signal's values over :attr:`time` (``KeyError`` naming the signal if there is none)."""
        return self.result.column(name)

    def signals(self) -> dict[str, np.ndarray]:
        """Every signal as a numpy array, ``"time"`` first."""
        return {"time": self.result.time, **{n: self.result.column(n) for n in self.result.names}}


@dataclass(frozen=True)
class Study:
    """The co-simulations of a scenario's selected variants for one design.

    Attributes
    ----------
    system : RobotSystem
        What was run: the scenario, its variants, the design and the preflight's checks.
    runs : dict of str to VariantRun
        Per variant label, in the order run.
    """

    system: RobotSystem
    runs: dict[str, VariantRun]

    def __getitem__(self, label: str) -> VariantRun:
        """One variant's run (``KeyError`` naming the variants there are)."""
        try:
            return self.runs[label]
        except KeyError:
            raise KeyError(f"no variant {label!r} was run; run: {', '.join(self.runs)}") from None

    def summaries(self) -> dict[str, dict[str, Any]]:
        """The summary of every variant, by label."""
        return {label: r.summary for label, r in self.runs.items()}

    def table(self) -> str:
        """The comparison table the command line prints (and a line per run that detected a sensor fault)."""
        from analysis.faults import fault_lines
        from analysis.report import format_comparison_table

        return "\n".join([format_comparison_table(self.summaries()), *fault_lines(self.summaries())])

    def warnings(self) -> list[str]:
        """The ``warning:`` lines of the run (failed hypotheses, warned or unchecked references)."""
        from analysis.run_warnings import run_warnings

        return run_warnings(self.summaries())

    def write(self, out: str | Path, *, title: str | None = None) -> Path:
        """Write the run folder: ``<variant>/signals.csv`` and ``summary.json``, ``design.json``, report.

        The folder is written whole or not at all (a failure leaves what was there before). What
        an earlier run wrote there and this one does not is removed then (another controller's
        results, and its folder if nothing else is in it; ``stop.png``, ``arm.gif``:
        :func:`analysis.run_folder.earlier_run_leftovers`); other files are left as they are.

        Parameters
        ----------
        out : str or Path
            The results folder (its run replaced if it holds one).
        title : str, optional
            The report's title (default: the folder's name).

        Returns
        -------
        Path
            ``out/report.md``.
        """
        from analysis.metrics import write_summary_json
        from analysis.report import write_report
        from analysis.run_folder import earlier_run_leftovers

        out = Path(out)
        with staged_output(out) as stage:
            for label, variant_run in self.runs.items():
                folder = stage / label
                folder.mkdir()
                write_csv(variant_run.result, folder / "signals.csv")
                write_summary_json(variant_run.summary, folder / "summary.json")
            shutil.copy2(self.system.design_path, stage / "design.json")
            write_report(stage, title=title or out.resolve().name)
            written = {entry.name for entry in stage.iterdir()}
        for path in earlier_run_leftovers(out, written):  # what cannot go stays: it mixes with nothing
            with contextlib.suppress(OSError):
                path.rmdir() if path.is_dir() else path.unlink()
        return out / "report.md"


def load(scenario: str | Path | None = None, *, controllers: str | Sequence[str] = "all",
         design_config: str | Path | None = None, fmu_dir: str | Path | None = None, fmu_kind: str = "python",
         stop_time: float | None = None, master: str | None = None, build: bool = True,
         log: Log | None = None) -> RobotSystem:
    """Build what is stale, read a scenario, select its controllers and check them against the design.

    Parameters
    ----------
    scenario : str or Path, optional
        A scenario TOML (default: the paper's, ``robot_cosim/scenarios/paper.toml``).
    controllers : str or sequence of str
        The variants: ``"all"``, one name, a comma-separated string or a list
        (``"rmpct"``, ``"rmpc"``, ``"ctc"``, ``"ctc-nff"``, ``"rmpct-dc"`` in the shipped scenarios).
    design_config : str or Path, optional
        A design configuration TOML: the robot (``[robot.real]``, ``[robot.identified]``),
        its limits and the weights, overlaid on the defaults. The design is run and the FMUs
        built for it in a folder of its own (default: the default design).
    fmu_dir : str or Path, optional
        The build folder (default: ``build/fmus``, or ``build/fmus-<hash>`` for a design
        configuration).
    fmu_kind : str
        ``"python"`` (pythonfmu) or ``"native"`` (C FMUs where a block has one).
    stop_time : float, optional
        Replaces the scenario's stop time [s].
    master : str, optional
        ``"gauss-seidel"`` or ``"jacobi"``, replacing the scenario's.
    build : bool
        Build the FMUs and the design when stale (``False``: use the folder as it is).
    log : callable, optional
        Receives the progress and ``warning:`` lines (default: quiet).

    Returns
    -------
    RobotSystem

    Raises
    ------
    RobotCosimError, FmusError, OrchestratorError
        In one line: a bad scenario, table or design configuration, FMUs of another design,
        or a reference an MPC's design does not admit.
    """
    selected = controllers if isinstance(controllers, str) else ",".join(controllers)
    return prepare_robot_system(None if scenario is None else str(scenario), fmu_dir, controller=selected,
                                no_build=not build, stop_time=stop_time, master=master, log=log,
                                fmu_kind=fmu_kind, design_config=design_config)


def run_system(system: RobotSystem, *, progress: bool = False, fmu_kind: str = "python",
               log: Log | None = None) -> Study:
    """Co-simulate every selected variant of a loaded system and summarise it.

    Parameters
    ----------
    system : RobotSystem
        From :func:`load`.
    progress : bool
        Show a progress bar per variant on stderr.
    fmu_kind : str
        Recorded in the summaries' settings (the kind :func:`load` was given).
    log : callable, optional
        Receives the line announcing the run.

    Returns
    -------
    Study
    """
    from analysis.metrics import summarise_run
    from analysis.run_folder import new_run_id

    scenario = system.scenario
    if log is not None:
        log(f"Co-simulating {system.scenario_path.name}: {scenario.stop_time - scenario.start_time:g} s at "
            f"{scenario.step_size * 1000:g} ms steps, {scenario.master}")
    runs, run_id = {}, new_run_id()
    for variant in system.variants:
        label = variant or "run"
        bar = Progress(label) if progress else None
        started = time.perf_counter()
        result = simulate(scenario, variant=variant, progress=bar)
        wall = bar.done(scenario.stop_time - scenario.start_time) if bar else time.perf_counter() - started
        settings = run_settings(scenario.with_variant(variant), wall, scenario=display_path(system.scenario_path),
                                fmu_dir=display_path(system.fmu_dir), fmu_kind=fmu_kind,
                                design={"config_sha256": system.design.config_sha256,
                                        "config_source": system.design.config_source}, run_id=run_id)
        if label in system.reference_checks:
            settings["reference_check"] = system.reference_checks[label].to_dict()
        runs[label] = VariantRun(label, result, summarise_run(result, system.design, controller=label,
                                                              settings=settings))
    return Study(system, runs)


def run(scenario: str | Path | None = None, *, controllers: str | Sequence[str] = "all",
        design_config: str | Path | None = None, fmu_dir: str | Path | None = None, fmu_kind: str = "python",
        stop_time: float | None = None, master: str | None = None, build: bool = True, progress: bool = False,
        out: str | Path | None = None, log: Log | None = None) -> Study:
    """Co-simulate a scenario's controllers for a design: :func:`load`, then :func:`run_system`.

    Parameters
    ----------
    scenario, controllers, design_config, fmu_dir, fmu_kind, stop_time, master, build, log
        As :func:`load`.
    progress : bool
        Show a progress bar per variant on stderr.
    out : str or Path, optional
        Also write the run folder there (:meth:`Study.write`).

    Returns
    -------
    Study

    Raises
    ------
    RobotCosimError, FmusError, OrchestratorError, AnalysisError
        In one line (see :func:`load`); a co-simulation that fails names the FMU and step.
    """
    system = load(scenario, controllers=controllers, design_config=design_config, fmu_dir=fmu_dir,
                  fmu_kind=fmu_kind, stop_time=stop_time, master=master, build=build, log=log)
    study = run_system(system, progress=progress, fmu_kind=fmu_kind, log=log)
    if out is not None:
        study.write(out)
    return study


def _table_rows(table: Any) -> tuple[list[str], np.ndarray]:
    """An array-like table's header and rows: ``t, x, y`` or ``t, x, y, vx, vy, ax, ay`` columns."""
    if isinstance(table, Mapping):
        names = [n for n in (*REQUIRED_COLUMNS, *DERIVATIVE_COLUMNS) if n in table]
        extra = sorted(set(table) - set(names))
        if extra:
            raise CommandError(f"table: unknown column(s) {', '.join(extra)}; the columns are t, x, y and "
                               "optionally vx, vy, ax, ay")
        rows = np.column_stack([np.asarray(table[n], dtype=float) for n in names])
    else:
        rows = np.asarray(table, dtype=float)
        if rows.ndim != 2 or rows.shape[1] not in (3, 7):
            raise CommandError(f"table: an array of shape {rows.shape}; give rows of t, x, y (3 columns) or "
                               "t, x, y, vx, vy, ax, ay (7 columns)")
        names = list(REQUIRED_COLUMNS) + (list(DERIVATIVE_COLUMNS) if rows.shape[1] == 7 else [])
    return names, rows


def scenario_from_table(table: str | Path | Any, folder: str | Path, *, base: str | Path | None = None,
                        name: str | None = None, stop_time: float | None = None) -> Path:
    """Write a scenario that tracks one's own trajectory: a table of ``t, x, y`` (optional ``vx, vy, ax, ay``).

    The scenario is ``base`` (default: the paper's, with all its controllers) with its
    reference component's sinusoid replaced by the table (``table = "<file>"``,
    :mod:`robot_cosim.tables`), and the plant starting at rest at the table's first point.
    The table is interpolated by quintic Hermite segments with continuous position,
    velocity and acceleration (docs/api.md, "Your own trajectory").

    Parameters
    ----------
    table : str, Path, array_like or mapping
        A CSV file (kept where it is and named by its absolute path), or the rows as an
        array of 3 or 7 columns, or a mapping of column name to values (written to
        ``folder/<name>.csv``).
    folder : str or Path
        Where the scenario (and an array's CSV) is written; created if missing.
    base : str or Path, optional
        The scenario to start from (default: the paper's). Its reference component is the
        one named ``reference``.
    name : str, optional
        The files' stem (default: the CSV's stem, or ``"table"``).
    stop_time : float, optional
        The scenario's stop time (default: the table's last time, rounded up to the step).

    Returns
    -------
    Path
        The scenario file, ``folder/<name>.toml``; run it with :func:`run` or ``python -m
        orchestrator run FILE``.

    Raises
    ------
    CommandError, ReferenceTableError
        In one line: a bad table (the file, the row, the problem), a base scenario without a
        ``reference`` component, or a stop time that is not positive.
    """
    folder = Path(folder)
    base_path = Path(base) if base is not None else default_scenario()
    try:
        data = tomllib.loads(base_path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise CommandError(f"base scenario {base_path}: {exc}") from None
    reference = (data.get("components") or {}).get("reference")
    if not isinstance(reference, dict):
        raise CommandError(f"base scenario {base_path} has no component 'reference' to give the table")
    if isinstance(table, (str, Path)):
        csv = Path(table).resolve()
        stem = name or csv.stem
        rows = read_reference_table(csv)
        t, x, y = rows.t, rows.x, rows.y
    else:
        stem = name or "table"
        columns, values = _table_rows(table)
        csv = (folder / f"{stem}.csv").resolve()
        folder.mkdir(parents=True, exist_ok=True)
        lines = [",".join(columns)] + [",".join(repr(float(v)) for v in row) for row in values]
        text = "\n".join(lines) + "\n"
        parsed = parse_reference_table(text, str(csv))  # a file's checks, before anything is written
        t, x, y = parsed.t, parsed.x, parsed.y
        csv.write_text(text)
    simulation = data.setdefault("simulation", {})
    step = float(simulation.get("step_size", 0.01))
    end = stop_time if stop_time is not None else math.ceil(round((t[-1] - float(simulation.get("start_time", 0.0)))
                                                                  / step, 9)) * step
    if not end > 0:
        raise CommandError(f"the scenario's stop time must be positive, got {end}")
    simulation["stop_time"] = float(end)
    reference[TABLE_KEY] = str(csv)
    parameters = {k: v for k, v in (reference.get("parameters") or {}).items() if k not in SINUSOID_PARAMETERS}
    reference.pop("parameters", None)
    if parameters:
        reference["parameters"] = parameters
    plant = (data.get("components") or {}).get("plant")
    if isinstance(plant, dict):
        plant.setdefault("parameters", {}).update({"x0": float(x[0]), "y0": float(y[0])})
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"{stem}.toml"
    header = (f"# {stem}: the scenario {base_path.name} tracking the table {csv.name} "
              f"(written by robot_cosim.api.scenario_from_table)\n\n")
    target.write_text(header + tomli_w.dumps(data))
    return target

