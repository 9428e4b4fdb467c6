"""The robot system as the commands see it: shipped scenarios, the build step, the design.

:func:`prepare_robot_system` is the common start of ``run``, ``sweep`` and ``bench``: build
the FMUs (and the design) when stale, read the scenario, select its variants, load the
design and check every variant's reference against it (:mod:`.preflight`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from analysis.guarantees import design_for_run
from fmus.builder import DEFAULT_BUILD_DIR, build_fmus, native_dir
from fmus.runtime.design_data import ControllerDesign, DesignFileError, load_design
from orchestrator.scenario import Scenario, ScenarioError, model_description, read_scenario_file, scenario_from_dict
from orchestrator.validation import is_number, time_grid_problems

from .designs import check_fmu_designs, design_of_folder, fmu_dir_for, identity_of, requested_design
from .errors import CommandError
from .loop_timing import configure_loop, loop_delay_of
from .preflight import ReferenceCheck, check_reference
from .tables import attach_reference_tables, table_of

DEFAULT_FMU_DIR = DEFAULT_BUILD_DIR
FMU_KINDS = ("python", "native")  #: the pythonfmu FMUs, or the native (C) ones where a block has one
SCENARIO_DIR = Path(str(resources.files(__package__) / "scenarios"))


def default_scenario() -> Path:
    """Path of the shipped paper scenario."""
    return SCENARIO_DIR / "paper.toml"


def display_path(path: Path) -> str:
    """``path`` as a report shows it, without this machine's folders where it can.

    A shipped scenario by its place in the package, a path below the current folder relative
    to it, any other absolute.
    """
    path = Path(path).resolve()
    for base, shown in ((SCENARIO_DIR.resolve(), f"{__package__}/scenarios"), (Path.cwd().resolve(), ".")):
        if path.is_relative_to(base):
            relative = path.relative_to(base)
            return str(Path(shown) / relative) if shown != "." else str(relative)
    return str(path)


def read_scenario(path: Path, fmu_dir: Path, stop_time: float | None = None,
                  master: str | None = None, log: Callable[[str], Any] | None = None,
                  fmu_kind: str = "python") -> Scenario:
    """Load the scenario at ``path`` with its FMUs resolved against ``fmu_dir``.

    Parameters
    ----------
    path : Path
        A scenario TOML file.
    fmu_dir : Path
        The folder of the FMUs, unless the scenario sets ``[simulation] fmu_dir``.
    stop_time : float, optional
        Replaces the scenario's ``[simulation] stop_time``.
    master : str, optional
        Replaces the scenario's ``[simulation] master``; the loop is then configured for
        the master (:func:`robot_cosim.loop_timing.configure_loop`: under Jacobi the
        Jacobi-ready step and delays).
    log : callable, optional
        Told when the communication step is changed for the master, and which FMUs are
        native.
    fmu_kind : str
        ``"python"`` (the FMUs named by the scenario) or ``"native"``: every FMU named by
        a bare file name that has a native build in ``fmu_dir/native`` is taken from there
        (:func:`use_native_fmus`).

    Returns
    -------
    Scenario

    Raises
    ------
    CommandError
        If the file is missing or a folder, or the kind is unknown (a ``ScenarioError`` if
        the file is not UTF-8 TOML or the scenario is invalid).
    """
    if fmu_kind not in FMU_KINDS:
        raise CommandError(f"unknown FMU kind {fmu_kind!r}; use one of {', '.join(FMU_KINDS)}")
    if not path.exists():
        raise CommandError(f"scenario {path} does not exist")
    if path.is_dir():
        raise CommandError(f"scenario {path} is a folder, not a TOML file")
    data = read_scenario_file(path)  # one line for a file that is not UTF-8, not TOML or nested too deeply
    simulation = data.get("simulation")
    if isinstance(simulation, dict):
        simulation.setdefault("fmu_dir", str(fmu_dir.resolve()))
        if stop_time is not None:
            own_stop, simulation["stop_time"] = simulation.get("stop_time"), stop_time
        if master is not None:
            simulation["master"] = master
        if fmu_kind == "native":
            base = Path(simulation["fmu_dir"])  # a scenario's own fmu_dir is relative to its file
            native, python = use_native_fmus(data, base if base.is_absolute() else path.parent / base)
            if log is not None:
                log(f"native FMUs: {', '.join(native) or 'none'}"
                    + (f"; pythonfmu (no native build): {', '.join(python)}" if python else ""))
        design = _design_in(fmu_dir)
        tables = attach_reference_tables(data, path.parent, fmu_dir, design)
        if log is not None:
            for component, table in tables.items():
                log(f"reference table of {component}: {table}")
        if design is not None:
            configure_loop(data, fmu_dir, path.parent, design.Ts, log, force=master is not None)
    try:
        return scenario_from_dict(data, base_dir=path.parent, path=path)
    except ScenarioError:
        if is_number(stop_time) and isinstance(simulation, dict):  # the stop time given is off the grid: say so
            start, step = (v if is_number(v) else None for v in (simulation.get("start_time", 0.0),
                                                                  simulation.get("step_size")))
            own = time_grid_problems(start, step, own_stop if is_number(own_stop) else None)
            for problem in [p for p in time_grid_problems(start, step, float(stop_time)) if p not in own][:1]:
                raise CommandError(f"the stop time given, {stop_time:g} s, does not fit {path.name}: "
                                   f"{problem.removeprefix('[simulation] ')}") from None
        raise


def use_native_fmus(data: dict[str, Any], fmu_dir: Path) -> tuple[list[str], list[str]]:
    """Point the components of a scenario's data (and its variants) at the native FMUs.

    A component's ``fmu`` that is a bare file name (``"Plant5R.fmu"``) with a native build
    in ``fmu_dir/native`` (:func:`fmus.builder.native_dir`) becomes ``"native/Plant5R.fmu"``;
    the others are left as they are.

    Parameters
    ----------
    data : dict
        The scenario's TOML data, changed in place.
    fmu_dir : Path
        The build folder the FMU names resolve against.

    Returns
    -------
    (list of str, list of str)
        The FMU names now native, and those left pythonfmu, sorted.
    """
    folder = native_dir(fmu_dir)
    tables = [data.get("components")]
    tables += [v.get("components") for v in (data.get("variants") or {}).values() if isinstance(v, dict)]
    native, python = set(), set()
    for components in tables:
        for component in (components or {}).values():
            name = component.get("fmu") if isinstance(component, dict) else None
            if not isinstance(name, str) or Path(name).name != name:
                continue
            if (folder / name).is_file():
                component["fmu"] = f"{folder.name}/{name}"
                native.add(Path(name).stem)
            else:
                python.add(Path(name).stem)
    return sorted(native), sorted(python)


def _design_in(fmu_dir: Path) -> ControllerDesign | None:
    """The design of the build folder (``None`` without a readable design file)."""
    try:
        return load_design(Path(fmu_dir) / "design.json")
    except DesignFileError:
        return None


def select_variants(scenario: Scenario, requested: str | None) -> list[str | None]:
    """The variants named in ``requested``.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    requested : str or None
        Comma-separated names; ``None`` or ``"all"``: every variant.

    Returns
    -------
    list of str or None
        ``[None]`` for a scenario without variants (the scenario as it is).

    Raises
    ------
    CommandError
        Naming the unknown variants and the scenario's.
    """
    names = scenario.variants
    if requested in (None, "all"):
        return list(names) or [None]
    wanted, defined = [n.strip() for n in requested.split(",") if n.strip()], ", ".join(names) or "none"
    if not wanted:
        raise CommandError(f"no controller/variant given; the scenario defines: {defined}")
    unknown = [n for n in wanted if n not in names]
    if unknown:
        raise CommandError(f"unknown controller/variant {', '.join(unknown)}; the scenario defines: {defined}")
    return wanted


def design_for_scenario(scenario: Scenario, design: ControllerDesign) -> ControllerDesign:
    """The design the scenario's controller works with: the compensated variant's for RmpcTDC.

    Parameters
    ----------
    scenario : Scenario
        One variant of the robot system.
    design : ControllerDesign
        The design file's design.

    Returns
    -------
    ControllerDesign
        The design for the controller's loop delay
        (:meth:`~fmus.runtime.design_data.ControllerDesign.for_delay`), and of that
        :func:`fmus.runtime.design_data.compensated` when a component's FMU
        publishes the disturbance estimate (the columns :func:`analysis.signals.is_compensated`
        reads).

    Raises
    ------
    DesignFileError, CommandError
        If the design file has no design for the loop delay, or a delay is negative.
    """
    return design_for_run(design.for_delay(loop_delay_of(scenario)), _outputs(scenario))


def _outputs(scenario: Scenario) -> set[str]:
    """Every output of the scenario's components, as result columns (``component.output``)."""
    outputs = set()
    for component in scenario.components.values():
        try:
            outputs |= {f"{component.name}.{v.name}" for v in model_description(component.fmu).modelVariables
                        if v.causality == "output"}
        except Exception:  # noqa: BLE001 - a missing or broken FMU is reported where it is loaded
            continue
    return outputs


def check_references(scenario: Scenario, variants: list[str | None], design: ControllerDesign
                     ) -> dict[str, ReferenceCheck]:
    """Check every variant's reference against that variant's design (:func:`.preflight.check_reference`).

    A variant whose controller publishes the MPC diagnostics (:func:`analysis.signals.is_mpc`
    on its outputs) is refused on a violation; another (a CTC) is warned.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    variants : list of str or None
        The variants to check.
    design : ControllerDesign
        The design file's design.

    Returns
    -------
    dict of str to ReferenceCheck
        By variant label (``"run"`` for a scenario without variants).

    Raises
    ------
    InadmissibleReferenceError
        For the first variant that refuses its reference.
    """
    from analysis.signals import is_mpc

    checks = {}
    for variant in variants:
        run = scenario.with_variant(variant)
        checks[variant or "run"] = check_reference(run, design_for_scenario(run, design), mpc=is_mpc(_outputs(run)))
    return checks


def build_step(fmu_dir: Path, log: Callable[[str], Any] | None, fmu_kind: str = "python",
               design_config: Path | None = None) -> None:
    """Build the FMUs and the design into ``fmu_dir`` when stale (progress lines to ``log``, if given).

    ``fmu_kind="native"`` builds both kinds: the blocks without a C implementation run as
    pythonfmu FMUs. ``design_config`` is the design configuration (``None``: the defaults);
    a folder that holds another design is refused, never rebuilt
    (:func:`fmus.builder.design_step.check_folder_design`).
    """
    if log is not None:
        log(f"FMUs in {fmu_dir}:")
    build_fmus(fmu_dir, log=log or (lambda line: None), kind="all" if fmu_kind == "native" else "python",
               design_config=design_config)


@dataclass(frozen=True)
class RobotSystem:
    """What a command works on: the scenario, its selected variants and the design.

    Attributes
    ----------
    scenario_path : Path
        The scenario file.
    fmu_dir : Path
        The folder of the FMUs and ``design.json``.
    scenario : Scenario
        The scenario as read (overrides applied).
    variants : list of str or None
        The selected variants.
    design : ControllerDesign
        The design the controller FMUs embed.
    reference_checks : dict of str to ReferenceCheck
        The preflight's outcome per variant label (admitted, warned or unchecked).
    """

    scenario_path: Path
    fmu_dir: Path
    scenario: Scenario
    variants: list[str | None]
    design: ControllerDesign
    reference_checks: dict[str, ReferenceCheck] = field(default_factory=dict)

    @property
    def design_path(self) -> Path:
        """The design file."""
        return self.fmu_dir / "design.json"


def prepare_robot_system(scenario: str | None, fmu_dir: str | Path | None = None, *,
                         controller: str | None = "all", no_build: bool = False, stop_time: float | None = None,
                         master: str | None = None, log: Callable[[str], Any] | None = print,
                         fmu_kind: str = "python", design_config: str | Path | None = None) -> RobotSystem:
    """Build (unless ``no_build``), read the scenario, select the variants, load and check the design.

    The design is the one ``design_config`` asks for (:mod:`.designs`): built into
    ``fmu_dir`` (default: that design's own folder), or, with ``no_build``, the folder's own,
    which must then be the one asked for if ``design_config`` is given. Every FMU of the
    selected variants must have been built for the run's design (:func:`.designs.check_fmu_designs`).

    Parameters
    ----------
    scenario : str, optional
        The scenario file (default: the shipped paper scenario).
    fmu_dir : str or Path, optional
        The folder of the FMUs (default: :func:`.designs.fmu_dir_for`).
    controller : str, optional
        The variants to select (see :func:`select_variants`).
    no_build : bool
        Use the FMUs as they are.
    stop_time, master : optional
        Overrides of the scenario's settings.
    log : callable, optional
        Receives the build's progress lines (``None``: quiet).
    fmu_kind : str
        ``"python"`` or ``"native"`` (see :func:`read_scenario`).
    design_config : str or Path, optional
        A design configuration TOML (``--design-config``; ``None``: the default design).

    Returns
    -------
    RobotSystem

    Raises
    ------
    RobotCosimError, FmusError, OrchestratorError
        A build, scenario or design problem (an FMU or folder of another design), or a
        reference the design does not admit.
    """
    requested = requested_design(design_config)
    fmu_dir = fmu_dir_for(fmu_dir, requested)
    if no_build:
        design_of_folder(fmu_dir, requested if design_config is not None else None)
    else:
        build_step(fmu_dir, log, fmu_kind, requested.config)
    scenario_path = Path(scenario) if scenario else default_scenario()
    sc = read_scenario(scenario_path, fmu_dir, stop_time, master, log, fmu_kind)
    variants = select_variants(sc, controller)
    design = load_design(fmu_dir / "design.json")
    identity = identity_of(design)
    if log is not None:
        log(f"design: {identity.config_source} ({identity.short})")
    check_fmu_designs(sc, variants, identity)
    checks = check_references(sc, variants, design)
    if log is not None:
        for check in checks.values():
            if check.message:
                log(f"warning: {check.message}")
    return RobotSystem(scenario_path, fmu_dir, sc, variants, design, checks)


def run_settings(run: Scenario, wall_time_s: float, **identity: Any) -> dict[str, Any]:
    """The ``settings`` block of a run's summary.

    Where the run came from (``identity`` first, e.g. the scenario or the SSP), the master,
    the parameters and FMUs of every component.
    """
    components = run.components.values()
    return {**identity, "variant": run.variant, "master": run.master,
            "step_size": run.step_size, "stop_time": run.stop_time, "wall_time_s": wall_time_s,
            "parameters": {c.name: dict(c.parameters) for c in components},
            "fmus": {c.name: c.fmu.name for c in components},
            **({"tables": tables} if (tables := {c.name: table_of(c.fmu) for c in components
                                                 if table_of(c.fmu)}) else {})}
