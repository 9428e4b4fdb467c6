"""The master's data plane: the bus, the records, the initial exchange and the stepping loop.

:class:`Stepper` moves the values of an open co-simulation between its FMUs through the
bus laid out by :mod:`orchestrator.stepping.layout`: the initial exchange in initialization mode,
the Gauss-Seidel or Jacobi macro steps (the hot loop: one ``fmi2SetReal``, ``fmi2DoStep``
and ``fmi2GetReal`` per component and step, plus one ``fmi2GetInteger``/``fmi2GetBoolean``
only for components with such outputs), the NaN guard and the recorded rows.
:class:`~orchestrator.master.CoSimulation` drives it and keeps the life cycle.

The macro steps run in C where the loop compiles (:mod:`orchestrator.stepping.step_loop`: the same
calls in the same order on the same buffers, the same rows, bit for bit), in chunks
between the ``progress`` calls; elsewhere, or with ``RMPCT_STEP_LOOP=python``, in the
Python loop of :meth:`Stepper.advance`. Either way a failure raises the same
:class:`SimulationError`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import OrchestratorError
from ..fmu import WORST_SUCCESS, FMUError, status_label
from ..results import SimulationResult
from .layout import ComponentTables, Layout, StepPlan
from .step_loop import CompiledLoop, LoopFailure, compiled_loop_library

__all__ = ["SimulationError", "Stepper"]


class SimulationError(OrchestratorError):
    """A co-simulation that failed at run time (an FMU call or the NaN guard).

    Parameters
    ----------
    message : str
        The one-line message: the component, the FMI function, the time, the FMU's log.
    component, function : str, optional
        The component and the FMI function that failed.
    time : float, optional
        The communication point ``t_k`` of the failure.
    status : int, optional
        The FMI status returned.
    messages : sequence of str, optional
        The FMU's last log messages.
    variable : str, optional
        The non-finite output ``component.variable`` (NaN guard).

    Attributes
    ----------
    result : SimulationResult or None
        The rows recorded before the failure (set by :meth:`CoSimulation.run`).
    """

    def __init__(self, message: str, *, component: str | None = None, function: str | None = None,
                 time: float | None = None, status: int | None = None,
                 messages: Sequence[str] = (), variable: str | None = None) -> None:
        super().__init__(message)
        self.component = component
        self.function = function
        self.time = time
        self.status = status
        self.messages = list(messages)
        self.variable = variable
        self.result: SimulationResult | None = None

    @classmethod
    def from_fmu_error(cls, exc: FMUError, message: str | None = None, time: float | None = None) -> SimulationError:
        """The error of a co-simulation whose FMI call failed.

        Parameters
        ----------
        exc : FMUError
            The failed call.
        message : str, optional
            The message (default: ``exc``'s).
        time : float, optional
            The communication point of the failure.

        Returns
        -------
        SimulationError
        """
        return cls(str(exc) if message is None else message, component=exc.instance, function=exc.function,
                   time=time, status=exc.status, messages=exc.messages)


class Stepper:
    """The bus and the records of an open co-simulation, and the loop that fills them.

    Parameters
    ----------
    layout : Layout
        The bus layout and the component tables.
    n_steps : int
        The N macro steps of a run (rows are preallocated).
    start_time, step_size : float
        The time grid ``t_k = start_time + k * step_size``.
    jacobi : bool
        Jacobi (every component sees the bus of the previous step) or Gauss-Seidel.
    record_inputs : bool
        Whether the connected inputs are recorded.

    Attributes
    ----------
    k : int
        The macro steps done since :meth:`restart`.
    phase : str
        What :meth:`initialise` was doing last (for messages).
    compiled : CompiledLoop or None
        The compiled loop; ``None``: the Python loop steps.
    bus : sequence of float
        The latest value of every recorded output (:mod:`orchestrator.stepping.layout`): the
        compiled loop's C array, or a list for the Python loop.
    """

    def __init__(self, layout: Layout, *, n_steps: int, start_time: float, step_size: float,
                 jacobi: bool, record_inputs: bool) -> None:
        self.layout = layout
        self.n_steps = n_steps
        self.start_time = start_time
        self.step_size = step_size
        self.jacobi = jacobi
        self.record_inputs = record_inputs
        self.rec = np.zeros((n_steps, layout.n_bus))
        self.rec_in = np.zeros((n_steps, len(layout.in_columns))) if record_inputs else None
        library = compiled_loop_library()
        self.compiled = None if library is None else CompiledLoop(
            library, layout, self.rec, self.rec_in, start_time=start_time, step_size=step_size, jacobi=jacobi)
        # the compiled loop's C array, or a list (what the Python loop slices fastest)
        self.bus = self.compiled.bus if self.compiled is not None else [0.0] * layout.n_bus
        # what the Python loop binds to its locals (the names of StepPlan.LOOP_FIELDS)
        self.loop_rows = [StepPlan(i, tables, record_inputs).loop_fields()
                          for i, tables in enumerate(layout.components)]
        self.k = 0
        self.phase = ""

    def restart(self) -> None:
        """Recording restarts at ``t_0``."""
        self.k = 0
        self.rec[:] = 0.0
        if self.rec_in is not None:
            self.rec_in[:] = 0.0

    # ----------------------------------------------------------------------------------
    # initialisation

    def initialise(self, stop_time: float, parameters: Mapping[str, Mapping[str, Any]]) -> None:
        """setupExperiment, parameters and initialization mode with the initial exchange.

        Parameters
        ----------
        stop_time : float
            Passed to ``setupExperiment``.
        parameters : Mapping
            ``{component: {name: value}}`` set before initialization mode.

        Raises
        ------
        FMUError
            If an FMI call fails (:attr:`phase` says when).
        SimulationError
            If a connected value is not finite.
        """
        start = self.start_time
        components = self.layout.components
        self.phase = "setupExperiment"
        for tables in components:
            tables.inst.setup_experiment(start, stop_time)
            if parameters[tables.name]:
                tables.inst.set_parameters(parameters[tables.name])
        self.phase = "enterInitializationMode"
        for tables in components:
            tables.inst.enter_initialization_mode()
        self.phase = "initialization mode"
        for tables in components:
            self._read_outputs(tables, start, guard=False)
        for tables in components:
            self._set_inputs(tables, start, guard=True)
            self._read_outputs(tables, start, guard=False)
        self.phase = "exit of initialization mode"
        for tables in components:
            self._set_inputs(tables, start, guard=True)
            tables.inst.exit_initialization_mode()
            self._read_outputs(tables, start, guard=True)

    def _set_inputs(self, tables: ComponentTables, t: float, guard: bool) -> None:
        if not tables.in_names:
            return
        values = [self.bus[i] for i in tables.in_bus_indices]
        if guard:
            for n, v, src in zip(tables.in_names, values, tables.in_sources):
                if not math.isfinite(v):
                    raise SimulationError(
                        f"component '{src.split('.', 1)[0]}': output {src} = {v} is not finite "
                        f"(during {self.phase}, t = {t:.9g} s) and drives {tables.name}.{n}; the master "
                        f"does not forward non-finite values",
                        component=src.split(".", 1)[0], variable=src, time=t)
        port = tables.in_port
        port.buf[:] = values
        status = tables.inst.raw_set_real(tables.inst.handle, port.vr_addr, port.n, port.buf_addr)
        if status > WORST_SUCCESS:
            raise tables.inst.error("fmi2SetReal", status)

    def _read_outputs(self, tables: ComponentTables, t: float, guard: bool) -> None:
        port = tables.out_port
        if port.n:
            status = tables.inst.raw_get_real(tables.inst.handle, port.vr_addr, port.n, port.buf_addr)
            if status > WORST_SUCCESS:
                raise tables.inst.error("fmi2GetReal", status)
            self.bus[tables.bus_start:tables.bus_end] = port.buf[:port.n]
            if guard:
                self._guard_outputs(tables, t, f"during {self.phase}")
        for extra in tables.extras:
            status = extra.read(tables.inst.handle, extra.vr_addr, extra.n, extra.buf_addr)
            if status > WORST_SUCCESS:
                raise tables.inst.error(extra.function, status)
            self.bus[extra.bus_start:extra.bus_end] = extra.buf[:extra.n]

    def _guard_outputs(self, tables: ComponentTables, t: float, when: str) -> None:
        for i in tables.checked:
            v = tables.out_port.buf[i]
            if not math.isfinite(v):
                var = f"{tables.name}.{tables.out_names[i]}"
                targets = ", ".join(self.layout.connected_outputs[(tables.name, tables.out_names[i])])
                raise SimulationError(
                    f"component '{tables.name}': output {var} = {v} is not finite {when} "
                    f"(t = {t:.9g} s) and is connected to {targets}; the master does not "
                    f"forward non-finite values", component=tables.name, variable=var, time=t,
                    function=None)

    # ----------------------------------------------------------------------------------
    # stepping

    def advance(self, k_end: int, progress: Callable[[int, int], Any] | None) -> None:
        """Do the macro steps ``k .. k_end - 1`` (:attr:`k` is updated, also on errors).

        Parameters
        ----------
        k_end : int
            The step to stop at (at most N).
        progress : callable, optional
            ``progress(k, N)``, called about every 1% of the N steps and at step N.

        Raises
        ------
        SimulationError
            If an FMI call fails or a connected output is not finite.
        """
        if self.compiled is not None:
            self._advance_compiled(k_end, progress)
            return
        N = self.n_steps
        bus = self.bus
        rec = self.rec
        rec_in = self.rec_in
        n_start = self.layout.n_step_start  # bus[:n_start]: step_start outputs, bus[n_start:]: step_end
        has_end = n_start < len(bus)
        start = self.start_time
        step_size = self.step_size
        jacobi = self.jacobi
        rows = self.loop_rows
        worst_success = WORST_SUCCESS
        every = max(1, N // 100)
        k = self.k
        t = start + k * step_size
        try:
            while k < k_end:
                t = start + k * step_size
                if has_end:
                    rec[k, n_start:] = bus[n_start:]
                source = bus[:] if jacobi else bus
                for (index, handle, set_real, n_inputs, inputs_vr, inputs_buf, inputs_addr, inputs_from_bus,
                     do_step, get_real, n_outputs, outputs_vr, outputs_buf, outputs_addr, bus_start, bus_end,
                     checked_outputs, extras, input_columns) in rows:
                    if n_inputs:
                        inputs_buf[:] = inputs_from_bus(source)
                        status = set_real(handle, inputs_vr, n_inputs, inputs_addr)
                        if status > worst_success:
                            self._fail(index, "fmi2SetReal", t, status)
                        if input_columns is not None:
                            rec_in[k, input_columns[0]:input_columns[1]] = inputs_buf
                    status = do_step(handle, t, step_size, 1)
                    if status > worst_success:
                        self._fail(index, "fmi2DoStep", t, status)
                    if n_outputs:
                        status = get_real(handle, outputs_vr, n_outputs, outputs_addr)
                        if status > worst_success:
                            self._fail(index, "fmi2GetReal", t, status)
                        values = outputs_buf[:n_outputs]  # a list at C speed (iterating the array is ~4x slower)
                        bus[bus_start:bus_end] = values
                        if checked_outputs is not None:
                            s = sum(checked_outputs(values))
                            if s - s != 0.0:  # NaN or infinite
                                self._guard_outputs(self.layout.components[index], t, "after fmi2DoStep")
                    for read, n, vr_addr, buf, buf_addr, extra_start, extra_end, function in extras:
                        status = read(handle, vr_addr, n, buf_addr)
                        if status > worst_success:
                            self._fail(index, function, t, status)
                        bus[extra_start:extra_end] = buf[:n]
                if n_start:
                    rec[k, :n_start] = bus[:n_start]
                k += 1
                if progress is not None and (k % every == 0 or k == N):
                    progress(k, N)
        finally:
            self.k = k

    def _advance_compiled(self, k_end: int, progress: Callable[[int, int], Any] | None) -> None:
        # advance()'s loop in C: in one call, or in chunks ending where the Python loop calls progress
        N = self.n_steps
        every = max(1, N // 100)
        run = self.compiled.run
        k = self.k
        try:
            while k < k_end:
                k, failure = run(k, k_end if progress is None else min(k_end, (k // every + 1) * every))
                if failure is not None:
                    self._raise_failure(failure, self.start_time + k * self.step_size)
                if progress is not None and (k % every == 0 or k == N):
                    progress(k, N)
        finally:
            self.k = k

    def _raise_failure(self, failure: LoopFailure, t: float) -> None:
        if failure.function is None:
            self._guard_outputs(self.layout.components[failure.component], t, "after fmi2DoStep")
            raise AssertionError("the compiled loop saw a non-finite output the NaN guard does not")
        self._fail(failure.component, failure.function, t, failure.status)

    def _fail(self, index: int, function: str, t: float, status: int) -> None:
        tables = self.layout.components[index]
        err = tables.inst.error(function, status)
        raise SimulationError(
            f"component '{tables.name}': {function} returned {status_label(status)} at t = {t:.9g} s"
            + ("; FMU log: " + " | ".join(err.messages) if err.messages else ""),
            component=tables.name, function=function, time=t, status=status, messages=err.messages)
