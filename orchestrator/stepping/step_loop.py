"""The compiled stepping loop: the master's per-component tables as the C structures of ``step_loop.c``.

:class:`CompiledLoop` lays a :class:`~orchestrator.stepping.layout.Layout` out for
``step_loop_run`` (:mod:`orchestrator.stepping.step_loop_build` compiles and loads it): per
component the ``fmi2Component``, the addresses of the FMI functions its instance calls
(``raw_set_real`` and the others: the library's own entry points), the value references
and buffers of its ports (the same ctypes buffers the Python loop fills), the bus index of
each input, the NaN guard's outputs, the extras and the input-record columns; and the bus
as a C array, the records as the stepper's numpy arrays. :meth:`CompiledLoop.run` makes the
steps ``k .. k_end - 1`` in one C call (the GIL released) and says how a failed step
failed; :class:`~orchestrator.stepping.stepper.Stepper` raises the error from that exactly as its
Python loop does. :func:`fmi_calls_only` drives the same loop without the records and
the NaN guard: the floor ``bench`` compares the master with.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Sequence
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_void_p
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from .layout import ComponentTables, Layout
from .step_loop_build import python_loop_chosen, step_loop_library

if TYPE_CHECKING:
    from ..master import CoSimulation

__all__ = ["CompiledLoop", "LoopFailure", "compiled_loop_library", "fmi_calls_only"]


class _ExtraOutputs(ctypes.Structure):
    _fields_ = [("read", c_void_p), ("vr", c_void_p), ("n", c_size_t), ("values", c_void_p), ("bus_start", c_int64)]


class _ComponentPlan(ctypes.Structure):
    _fields_ = [("handle", c_void_p), ("set_real", c_void_p), ("do_step", c_void_p), ("get_real", c_void_p),
                ("n_inputs", c_size_t), ("inputs_vr", c_void_p), ("inputs", c_void_p),
                ("inputs_from_bus", POINTER(c_int64)), ("input_column", c_int64), ("n_outputs", c_size_t),
                ("outputs_vr", c_void_p), ("outputs", c_void_p), ("bus_start", c_int64), ("n_checked", c_size_t),
                ("checked", POINTER(c_int64)), ("n_extras", c_size_t), ("extras", POINTER(_ExtraOutputs))]


class _LoopPlan(ctypes.Structure):
    _fields_ = [("n_components", c_size_t), ("components", POINTER(_ComponentPlan)), ("bus", c_void_p),
                ("source", c_void_p), ("n_bus", c_size_t), ("n_step_start", c_size_t), ("rec", c_void_p),
                ("rec_in", c_void_p), ("n_rec_in", c_size_t), ("start_time", c_double), ("step_size", c_double),
                ("jacobi", c_int), ("bookkeeping", c_int)]


class _LoopFailure(ctypes.Structure):
    _fields_ = [("component", c_int64), ("call", c_int64), ("status", c_int64)]


#: The structures in the order of ``step_loop_struct_size``'s argument.
_STRUCTURES = (_ExtraOutputs, _ComponentPlan, _LoopPlan, _LoopFailure)
#: ``loop_failure.call``: the functions of the calls below NOT_FINITE, then the NaN guard, then the extras.
_CALLS = ("fmi2SetReal", "fmi2DoStep", "fmi2GetReal")
_NOT_FINITE = 3
_FIRST_EXTRA = 4


def _prepare(library: ctypes.CDLL) -> None:
    sizes = library.step_loop_struct_size
    sizes.argtypes, sizes.restype = [c_int], c_size_t
    for which, structure in enumerate(_STRUCTURES):
        if sizes(which) != ctypes.sizeof(structure):
            raise OSError(f"step_loop.c's {structure.__name__[1:]} has {sizes(which)} bytes, its ctypes "
                          f"declaration {ctypes.sizeof(structure)}")
    run = library.step_loop_run
    run.argtypes, run.restype = [c_void_p, c_int64, c_int64, c_void_p], c_int64


def compiled_loop_library(for_master: bool = True) -> ctypes.CDLL | None:
    """The compiled loop's library, or ``None`` for the Python loop (chosen, or no compiler).

    Parameters
    ----------
    for_master : bool, optional
        ``False``: the library even where ``RMPCT_STEP_LOOP=python`` has the master step
        in Python (the benchmark's C loop).

    Returns
    -------
    ctypes.CDLL or None
    """
    return None if for_master and python_loop_chosen() else step_loop_library(_prepare)


def _address(function: Any) -> int:
    return ctypes.cast(function, c_void_p).value


def _indices(values: Sequence[int]) -> Any:
    return (c_int64 * max(1, len(values)))(*values)


@dataclass(frozen=True)
class LoopFailure:
    """How :meth:`CompiledLoop.run` stopped early.

    Attributes
    ----------
    component : int
        The component's position in the order.
    function : str or None
        The FMI function that failed; ``None``: a checked Real output is not finite.
    status : int
        The status it returned.
    """

    component: int
    function: str | None
    status: int


class CompiledLoop:
    """A co-simulation's steps in C (see the module docstring).

    Parameters
    ----------
    library : ctypes.CDLL
        From :func:`compiled_loop_library`.
    layout : Layout
        The bus layout and the component tables (their ports are the loop's buffers).
    rec : ndarray
        The output record, ``n_steps x n_bus`` float64, C order.
    rec_in : ndarray or None
        The input record (``None``: inputs not recorded).
    start_time, step_size : float
        The grid ``t_k = start_time + k * step_size``.
    jacobi : bool
        Jacobi or Gauss-Seidel.
    bookkeeping : bool, optional
        Record the rows and guard the outputs (``False``: the FMI calls and the bus alone).

    Attributes
    ----------
    bus : ctypes array of c_double
        The bus the loop reads and writes (``layout.n_bus`` entries, zeros at first): the
        master's bus when it steps with this loop.
    """

    def __init__(self, library: ctypes.CDLL, layout: Layout, rec: np.ndarray, rec_in: np.ndarray | None, *,
                 start_time: float, step_size: float, jacobi: bool, bookkeeping: bool = True) -> None:
        self.layout = layout
        self._run = library.step_loop_run
        n_bus = layout.n_bus
        self.bus = (c_double * n_bus)()
        self._source = (c_double * n_bus)()
        self._extras = [self._extras_of(t) for t in layout.components]
        components = (_ComponentPlan * max(1, len(layout.components)))()
        self._keep: list[Any] = []  # the index arrays the plan points to
        for plan, tables, extras in zip(components, layout.components, self._extras):
            self._fill(plan, tables, extras, record_inputs=rec_in is not None)
        self._components = components
        self._rec, self._rec_in = rec, rec_in
        self.plan = _LoopPlan(
            n_components=len(layout.components), components=components, bus=ctypes.addressof(self.bus),
            source=ctypes.addressof(self._source), n_bus=n_bus, n_step_start=layout.n_step_start,
            rec=rec.ctypes.data, rec_in=rec_in.ctypes.data if rec_in is not None else None,
            n_rec_in=rec_in.shape[1] if rec_in is not None else 0, start_time=start_time, step_size=step_size,
            jacobi=int(jacobi), bookkeeping=int(bookkeeping))
        self._failure = _LoopFailure()
        self._plan_addr, self._failure_addr = ctypes.addressof(self.plan), ctypes.addressof(self._failure)

    @staticmethod
    def _extras_of(tables: ComponentTables) -> Any:
        extras = (_ExtraOutputs * max(1, len(tables.extras)))()
        for e, extra in zip(extras, tables.extras):
            e.read, e.vr, e.n, e.values, e.bus_start = (_address(extra.read), extra.vr_addr, extra.n, extra.buf_addr,
                                                        extra.bus_start)
        return extras

    def _fill(self, plan: _ComponentPlan, tables: ComponentTables, extras: Any, record_inputs: bool) -> None:
        inst, ip, op = tables.inst, tables.in_port, tables.out_port
        inputs_from_bus, checked = _indices(tables.in_bus_indices), _indices(tables.checked)
        self._keep += [inputs_from_bus, checked]
        plan.handle = inst.handle
        plan.set_real, plan.do_step, plan.get_real = (_address(inst.raw_set_real), _address(inst.raw_do_step),
                                                      _address(inst.raw_get_real))
        plan.n_inputs, plan.inputs_vr, plan.inputs = ip.n, ip.vr_addr, ip.buf_addr
        plan.inputs_from_bus = inputs_from_bus
        columns = tables.input_columns if record_inputs else None
        plan.input_column = columns[0] if columns is not None else -1
        plan.n_outputs, plan.outputs_vr, plan.outputs, plan.bus_start = op.n, op.vr_addr, op.buf_addr, tables.bus_start
        plan.n_checked, plan.checked = len(tables.checked), checked
        plan.n_extras, plan.extras = len(tables.extras), extras

    def run(self, k: int, k_end: int) -> tuple[int, LoopFailure | None]:
        """The steps ``k .. k_end - 1`` on the loop's bus.

        Parameters
        ----------
        k, k_end : int
            The first step and the step to stop at.

        Returns
        -------
        k : int
            The step reached (``k_end``, or the step that failed).
        failure : LoopFailure or None
            How the step ``k`` failed.
        """
        k = self._run(self._plan_addr, k, k_end, self._failure_addr)
        failure = self._failure
        if failure.component < 0:
            return k, None
        call = failure.call
        if call == _NOT_FINITE:
            function = None
        elif call >= _FIRST_EXTRA:
            function = self.layout.components[failure.component].extras[call - _FIRST_EXTRA].function
        else:
            function = _CALLS[call]
        return k, LoopFailure(int(failure.component), function, int(failure.status))


def fmi_calls_only(cosimulation: CoSimulation) -> Callable[[], int]:
    """A C loop of the master's FMI calls over an initialised co-simulation, ready to run to its stop time.

    The floor of the master's stepping (``bench``): the same FMUs, the same calls in the same
    order on the same values as the master makes, in one C call with no Python between the
    steps, no records and no NaN guard (also where ``RMPCT_STEP_LOOP=python`` has the master
    step in Python). Once it has run, the co-simulation is unusable (its
    FMUs are past the steps it counts): close it.

    Parameters
    ----------
    cosimulation : CoSimulation
        Initialised, not yet stepped.

    Returns
    -------
    callable
        ``run()``: steps to the stop time, returns the steps made; raises ``RuntimeError``
        if a call fails.

    Raises
    ------
    RuntimeError
        If the compiled loop is not available.
    """
    library = compiled_loop_library(for_master=False)
    if library is None:
        raise RuntimeError("the compiled loop is not available")
    stepper = cosimulation._stepper
    loop = CompiledLoop(library, stepper.layout, stepper.rec, None, start_time=stepper.start_time,
                        step_size=stepper.step_size, jacobi=stepper.jacobi, bookkeeping=False)
    loop.bus[:] = stepper.bus[:]
    k_start, k_end = stepper.k, stepper.n_steps

    def run() -> int:
        cosimulation.state = "failed"  # whatever happens, its records do not match its FMUs any more
        cosimulation._failure = "stepped by a C loop of the FMI calls alone, without records"
        k, failure = loop.run(k_start, k_end)
        if failure is not None:
            raise RuntimeError(f"step {k}: component {failure.component}: {failure.function or 'NaN guard'} "
                               f"returned status {failure.status}")
        return k - k_start

    return run
