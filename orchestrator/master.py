"""Fixed-step co-simulation masters (Gauss-Seidel and Jacobi) over FMI 2.0 Co-Simulation.

:class:`CoSimulation` opens a scenario's FMUs, initialises them (one propagation pass in
initialization mode), steps them on the grid ``t_k = start + k * step`` Gauss-Seidel (in
``order``, each component seeing the latest outputs) or Jacobi (the outputs of the
previous step), records one row per point ``t_0 … t_{N-1}`` and can be reset and run
again; :func:`simulate` runs a scenario to the end. Failures raise :class:`SimulationError`
with the rows so far. The bus is laid out by :mod:`orchestrator.stepping.layout` and driven by
:mod:`orchestrator.stepping.stepper`. The module stays over 400 lines because :class:`CoSimulation`,
the one class callers drive, documents the life cycle they rely on.

See docs/architecture.md, section 'The master: step and output-time semantics'.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from . import interrupts
from .fmu import FMUError, FMUInstance
from .results import SimulationResult
from .scenario import (
    Scenario,
    ScenarioError,
    checked_model_descriptions,
    expand_connections,
    load_scenario,
    parameters_problems,
)
from .stepping.layout import build_layout
from .stepping.stepper import SimulationError, Stepper

__all__ = ["INTERRUPT_CHECK_STEPS", "SimulationError", "CoSimulation", "simulate"]

#: A run raises an interrupt held while FMU code ran (:mod:`orchestrator.interrupts`) at least
#: every this many macro steps, and at its progress points (0.1–0.2 s of a pythonfmu run).
INTERRUPT_CHECK_STEPS = 1000


class CoSimulation:
    """A co-simulation of a scenario, step by step; :func:`simulate` runs one to the end.

    Usage::

        with CoSimulation("scenario.toml", variant="ctc") as cs:   # opens the FMUs
            cs.set_parameters("controller", {"kp": 400.0})
            cs.initialise()
            result = cs.run()
            cs.reset(parameters={"controller": {"kp": 500.0}})      # fmi2Reset + initialise
            result2 = cs.run()

    Row ``k`` of a result is the communication point ``t_k``: a ``step_start`` component
    contributes the outputs of its ``doStep(t_k)``, a ``step_end`` one those read after
    ``doStep(t_{k-1})`` (after initialisation for ``k = 0``); with ``record_inputs`` every
    connected input follows, as set before ``doStep(t_k)``.

    Parameters
    ----------
    scenario : Scenario or path-like
        A :class:`~orchestrator.scenario.Scenario` or a scenario file.
    variant : str, optional
        The variant to apply.
    record_inputs : bool, optional
        Record every connected input too (after the outputs, as ``component.variable``).
    workdir : path-like, optional
        The folder in which the temporary extraction folder is created (default: the
        system's).

    Attributes
    ----------
    state : str
        ``"new"``, ``"open"`` (FMUs instantiated), ``"initialised"`` (ready to step),
        ``"failed"`` (a step or the initialisation failed: :meth:`reset` it) or
        ``"closed"``.
    scenario : Scenario
        The scenario run (the variant applied).
    model_descriptions : dict
        Component name -> ``fmpy`` ModelDescription, once open.

    Raises
    ------
    ScenarioError
        If the scenario file or the variant is not valid.
    """

    def __init__(self, scenario: Scenario | str | os.PathLike, *, variant: str | None = None,
                 record_inputs: bool = False, workdir: str | os.PathLike | None = None) -> None:
        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        self.scenario = scenario.with_variant(variant) if variant is not None else scenario
        self.record_inputs = record_inputs
        self._workdir_parent = workdir
        self.workdir: Path | None = None
        self.n_steps = self.scenario.n_steps
        self.start_time = self.scenario.start_time
        self.stop_time = self.scenario.stop_time
        self.step_size = self.scenario.step_size
        self.master = self.scenario.master
        self.state = "new"
        self._instances: dict[str, FMUInstance] = {}
        self._stepper: Stepper | None = None
        self._failure: str | None = None
        self._params = {name: dict(c.parameters) for name, c in self.scenario.components.items()}
        self.model_descriptions: dict[str, Any] = {}

    # ----------------------------------------------------------------------------------
    # context manager

    def __enter__(self) -> CoSimulation:
        if self.state == "new":
            self.open()
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:  # last resort; close() (or the with statement) is the way
        try:
            if self.state not in ("new", "closed"):
                self.close()
        except Exception:  # noqa: BLE001
            pass
        except BaseException as exc:  # an interrupt that came while closing: raised at the next safe point
            interrupts.hold(exc)

    # ----------------------------------------------------------------------------------
    # properties

    @property
    def k(self) -> int:
        """Number of macro steps done since initialisation."""
        return self._stepper.k if self._stepper is not None else 0

    @property
    def time(self) -> float:
        """The current communication point ``t_k``."""
        return self.start_time + self.k * self.step_size

    @property
    def names(self) -> list[str]:
        """The recorded column names (without ``time``)."""
        layout = self._stepper.layout
        return list(layout.out_columns) + (list(layout.in_columns) if self.record_inputs else [])

    def value(self, name: str) -> float:
        """The latest value on the bus of an output.

        Parameters
        ----------
        name : str
            ``component.variable``.

        Returns
        -------
        float

        Raises
        ------
        KeyError
            If no such output is recorded.
        """
        stepper = self._stepper
        try:
            return stepper.bus[stepper.layout.bus_index[name]]
        except KeyError:
            raise KeyError(f"no recorded output '{name}'") from None

    # ----------------------------------------------------------------------------------
    # open / close

    def open(self) -> CoSimulation:
        """Check the scenario against its FMUs, extract and instantiate every component.

        Returns
        -------
        CoSimulation
            ``self``.

        Raises
        ------
        ScenarioError
            If the scenario does not fit its FMUs (nothing is extracted then).
        SimulationError
            If an FMU cannot be loaded or instantiated (everything is closed again).
        RuntimeError
            If the co-simulation is not new.
        """
        if self.state != "new":
            raise RuntimeError(f"open() in state '{self.state}'")
        sc = self.scenario
        mds = checked_model_descriptions(sc)
        self.model_descriptions = mds
        self.state = "opening"
        try:
            self.workdir = Path(tempfile.mkdtemp(prefix="orchestrator_", dir=self._workdir_parent))
            with interrupts.fmu_calls():  # an interrupt held while the FMUs load is raised here, then closed
                for name in sc.order:
                    comp = sc.components[name]
                    self._instances[name] = FMUInstance(comp.fmu, name, self.workdir / name,
                                                        model_description=mds[name])
            layout = build_layout(sc, mds, self._instances, expand_connections(sc, mds))
            self._stepper = Stepper(layout, n_steps=self.n_steps, start_time=self.start_time,
                                    step_size=self.step_size, jacobi=self.master == "jacobi",
                                    record_inputs=self.record_inputs)
        except FMUError as exc:
            self.close()
            raise SimulationError.from_fmu_error(exc) from exc
        except BaseException:
            self.close()
            raise
        self.state = "open"
        return self

    def close(self) -> None:
        """Terminate and free every instance, remove the extracted files. Idempotent.

        An interrupt held while the FMUs are freed (:mod:`orchestrator.interrupts`) is raised
        once the files are removed.
        """
        with interrupts.fmu_calls(raise_at_end=False):
            for inst in reversed(list(self._instances.values())):
                inst.close()
        if self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)
        self.state = "closed"
        interrupts.raise_held()

    # ----------------------------------------------------------------------------------
    # parameters and initialisation

    def set_parameters(self, component: str, values: Mapping[str, Any]) -> None:
        """Override parameters of a component for the next initialisation (kept by reset).

        Parameters
        ----------
        component : str
            The component.
        values : Mapping
            Parameter name -> value.

        Raises
        ------
        ScenarioError
            If the component is unknown or a value cannot be set (checked against the FMU
            once the co-simulation is open).
        RuntimeError
            If the co-simulation is initialised already (use :meth:`reset`).
        """
        if component not in self.scenario.components:
            raise ScenarioError(f"{self.scenario.label}: unknown component '{component}' "
                                f"(components: {', '.join(self.scenario.components)})")
        if self.state not in ("new", "open"):
            raise RuntimeError(f"set_parameters() in state '{self.state}': parameters can only be "
                               f"set before initialise(); use reset(parameters=...)")
        if self.model_descriptions:
            variables = {v.name: v for v in self.model_descriptions[component].modelVariables}
            problems = parameters_problems(component, variables, values, self.scenario.components[component].fmu.name)
            if problems:
                raise ScenarioError(f"{self.scenario.label}: " + "; ".join(problems), problems)
        self._params[component].update(values)

    def initialise(self) -> None:
        """setupExperiment, parameters, initialization mode with the initial exchange.

        All components enter initialization mode (in order) and have their outputs read;
        then one pass in order sets each one's connected inputs and reads its outputs;
        then, in order, each sets its inputs, exits initialization mode and has its
        outputs read (an algebraic loop is not iterated). Opens the co-simulation first
        if it is new.

        Raises
        ------
        SimulationError
            If an FMI call fails or a connected value is not finite (the state is then
            ``"failed"``).
        RuntimeError
            If the co-simulation is not open.
        """
        if self.state == "new":
            self.open()
        if self.state != "open":
            raise RuntimeError(f"initialise() in state '{self.state}'")
        stepper = self._stepper
        stepper.restart()
        self._failure = None
        try:
            with interrupts.fmu_calls():
                stepper.initialise(self.stop_time, self._params)
        except FMUError as exc:
            self._failure = str(exc)
            self.state = "failed"
            start = self.start_time
            raise SimulationError.from_fmu_error(exc, f"{exc} (during {stepper.phase}, t = {start:.9g} s)",
                                                 start) from exc
        except BaseException as exc:
            self._failure = str(exc) or type(exc).__name__
            self.state = "failed"
            raise
        self.state = "initialised"

    # ----------------------------------------------------------------------------------
    # stepping

    def step(self) -> float:
        """Do one macro step: record row k, ``doStep(t_k, step_size)`` on every component.

        Returns
        -------
        float
            The new time ``t_{k+1}``.

        Raises
        ------
        SimulationError
            If an FMI call fails or a connected output is not finite.
        RuntimeError
            If the co-simulation is not initialised, has failed or is at its stop time.
        """
        self._advance(self.k + 1, None)
        return self.time

    def run(self, progress: Callable[[int, int], Any] | None = None) -> SimulationResult:
        """Step to the stop time.

        Parameters
        ----------
        progress : callable, optional
            ``progress(k, N)``, called about every 1% of the N macro steps and at the end.

        Returns
        -------
        SimulationResult
            Every row recorded since initialisation.

        Raises
        ------
        SimulationError
            As :meth:`step`; the rows recorded so far are in its ``result``.
        RuntimeError
            As :meth:`step`.
        """
        try:
            self._advance(self.n_steps, progress)
        except SimulationError as exc:
            exc.result = self.result()
            raise
        return self.result()

    def _advance(self, k_end: int, progress: Callable[[int, int], Any] | None) -> None:
        if self.state != "initialised":
            if self.state in ("new", "open"):
                raise RuntimeError("initialise() the co-simulation before stepping")
            if self.state == "failed":
                raise RuntimeError(f"the co-simulation failed ({self._failure}); reset() it first")
            raise RuntimeError(f"cannot step in state '{self.state}'")
        if k_end > self.n_steps:
            raise RuntimeError(f"the co-simulation is at its stop time (t = {self.time:.9g} s)")

        def checked(k: int, n: int) -> None:  # a progress point: the master's own code raises a held interrupt
            interrupts.raise_held()
            progress(k, n)

        stepper, on_progress = self._stepper, None if progress is None else checked
        try:
            with interrupts.fmu_calls():
                while stepper.k < k_end:  # in chunks: a held interrupt is raised between them
                    interrupts.raise_held()
                    stepper.advance(min(k_end, stepper.k + INTERRUPT_CHECK_STEPS), on_progress)
        except SimulationError as exc:
            self._failure = str(exc)
            self.state = "failed"
            raise

    # ----------------------------------------------------------------------------------
    # reset and results

    def reset(self, parameters: Mapping[str, Mapping[str, Any]] | None = None,
              *, initialise: bool = True) -> None:
        """fmi2Reset every instance, apply parameter overrides and, by default, initialise again.

        Recording restarts at ``t_0``.

        Parameters
        ----------
        parameters : Mapping, optional
            ``{component: {name: value}}`` overrides, kept for later resets too.
        initialise : bool, optional
            Whether to :meth:`initialise` right away.

        Raises
        ------
        SimulationError
            If ``fmi2Reset`` fails (or the initialisation does).
        ScenarioError
            If an override cannot be set.
        RuntimeError
            If the co-simulation is not open, initialised or failed.
        """
        if self.state not in ("initialised", "open", "failed"):
            raise RuntimeError(f"reset() in state '{self.state}'")
        for tables in self._stepper.layout.components:
            try:
                with interrupts.fmu_calls():
                    tables.inst.reset()
            except FMUError as exc:
                self._failure = str(exc)
                raise SimulationError.from_fmu_error(exc) from exc
        self.state = "open"
        self._stepper.k = 0
        self._failure = None
        for component, values in (parameters or {}).items():
            self.set_parameters(component, values)
        if initialise:
            self.initialise()

    def result(self) -> SimulationResult:
        """The rows recorded so far (``t_0 … t_{k-1}``) with the run's metadata.

        Returns
        -------
        SimulationResult
            Columns: every output (Real, Integer, Enumeration, Boolean, as floats) as
            ``component.variable`` in ``[components]`` and modelDescription order, then
            the recorded inputs.
        """
        stepper = self._stepper
        k, layout = stepper.k, stepper.layout
        time = self.start_time + np.arange(k) * self.step_size
        values = stepper.rec[:k][:, layout.permutation]
        names = list(layout.out_columns)
        if self.record_inputs and layout.in_columns:
            values = np.hstack([values, stepper.rec_in[:k]])
            names += layout.in_columns
        sc = self.scenario
        metadata = {
            "scenario": str(sc.path) if sc.path is not None else None,
            "variant": sc.variant,
            "master": self.master,
            "step_size": self.step_size,
            "start_time": self.start_time,
            "stop_time": self.stop_time,
            "n_steps": self.n_steps,
            "completed_steps": k,
            "order": list(sc.order),
            "components": {n: {"fmu": str(c.fmu), "output_time": c.output_time}
                           for n, c in sc.components.items()},
            "parameters": {n: dict(p) for n, p in self._params.items() if p},
            "record_inputs": self.record_inputs,
        }
        return SimulationResult(time=time, names=names, values=values, metadata=metadata)


def simulate(scenario: Scenario | str | os.PathLike, *, variant: str | None = None,
             progress: Callable[[int, int], Any] | None = None,
             record_inputs: bool = False) -> SimulationResult:
    """Run a scenario from start to stop time.

    In the main thread, where Python's own SIGINT handler is set, Ctrl-C is held while FMU code
    may run (:func:`orchestrator.interrupts.ctrl_c_held`: a pythonfmu FMU's C++ layer would
    swallow it) and raised at the run's next check (:data:`INTERRUPT_CHECK_STEPS`).

    Parameters
    ----------
    scenario, variant, record_inputs
        As :class:`CoSimulation`.
    progress : callable, optional
        ``progress(k, N)``, called about every 1% of the N macro steps (and at the end).

    Returns
    -------
    SimulationResult

    Raises
    ------
    ScenarioError
        If the scenario is not valid or does not fit its FMUs.
    SimulationError
        If the co-simulation fails (the rows so far are in its ``result``).
    """
    with interrupts.ctrl_c_held(), CoSimulation(scenario, variant=variant, record_inputs=record_inputs) as cs:
        cs.initialise()
        return cs.run(progress=progress)
