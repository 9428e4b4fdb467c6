"""Fixed-step co-simulation masters (Gauss-Seidel and Jacobi) over FMI 2.0 Co-Simulation.

The master knows FMI and block diagrams, nothing of the models. Semantics:

Time grid
    A fixed communication step ``h``; communication points ``t_k = start + k*h``
    (computed like that, never by accumulation), ``k = 0 .. N-1`` with
    ``N = round((stop - start) / h)`` macro steps. Macro step ``k`` calls
    ``doStep(t_k, h)`` on every component.

Life cycle (per component, in ``order``)
    instantiate → ``setupExperiment(start, stop)`` → set parameters →
    ``enterInitializationMode`` → initial exchange → ``exitInitializationMode`` → steps →
    ``terminate`` → ``freeInstance``. The extracted FMU folders (one temporary work folder
    for the whole co-simulation) are always removed, also on errors and KeyboardInterrupt.

Initialization
    All components enter initialization mode (in order), then every output is read once
    into the *bus* (the latest value of every output). Then one propagation pass in order:
    set the component's connected inputs from the bus, read its outputs into the bus.
    Then, in order, each component gets its inputs from the bus, exits initialization
    mode and has its outputs read right after. (One pass: an algebraic chain that is
    listed in ``order`` is consistent after it; an algebraic loop is not iterated.)

Gauss-Seidel (default)
    Per macro step ``k``, for each component in ``order``: set its connected inputs from
    the latest values on the bus, ``doStep(t_k, h)``, read its outputs into the bus. A
    component thus sees the step-``k`` outputs of the components before it in ``order``
    and the step-``k-1`` outputs of those after it.

Jacobi
    Per macro step ``k``, every component sets its inputs from a snapshot of the bus taken
    at the end of macro step ``k-1`` (after initialization for ``k = 0``), all step, then
    their outputs go to the bus. Every connection sees the previous step's outputs: between
    blocks that compute their outputs at the step start this is one sample of delay per
    connection (a chain of n such blocks gets n samples). This is libcosim's
    ``fixed_step_algorithm``.

Recording
    One row per communication point ``t_0 … t_{N-1}`` (the state at ``t_N`` is not
    recorded), first column ``time``, then every output (Real, Integer, Enumeration and
    Boolean, as floats; String outputs are not recorded) of every component as
    ``component.variable``, components in the scenario's ``[components]`` order and
    variables in modelDescription order. A component with ``output_time = "step_start"``
    contributes the outputs it produced in ``doStep(t_k)``; one with ``"step_end"``
    (default) the outputs that belong to ``t_k``: those read after ``doStep(t_{k-1})``, or
    after initialization for ``k = 0``. With ``record_inputs=True`` every connected input
    is recorded too (after the outputs, as ``component.variable``): the value set before
    ``doStep(t_k)``.

Errors
    A failing FMI call (status discard, error or fatal) raises :class:`SimulationError`
    naming the component, the FMI function, the time ``t_k`` and the FMU's last log
    messages; the rows recorded so far are in its ``result``. Scenario problems raise
    :class:`~orchestrator.scenario.ScenarioError`.

NaN guard
    The master never forwards a non-finite value: a connected Real output that is NaN or
    infinite when read raises :class:`SimulationError` naming ``component.variable`` and
    the time (unconnected outputs may be anything). During the initial exchange in
    initialization mode the check is made on the values about to be set.

Speed
    Value references are resolved once; each component has preallocated ctypes buffers,
    and per macro step it makes one ``fmi2SetReal`` (all its connected inputs), one
    ``fmi2DoStep`` and one ``fmi2GetReal`` (all its Real outputs) call, plus one
    ``fmi2GetInteger``/``fmi2GetBoolean`` only if it has such outputs. The bus is a Python
    list; each component's outputs occupy one slice of it; rows go into a preallocated
    numpy array.
"""

from __future__ import annotations

import math
import operator
import os
import shutil
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .errors import OrchestratorError
from .fmu import FMUError, FMUInstance, status_label
from .results import SimulationResult
from .scenario import (
    Scenario,
    ScenarioError,
    expand_connections,
    load_scenario,
    parameter_problem,
    read_model_descriptions,
    validate_against_fmus,
)

__all__ = ["SimulationError", "CoSimulation", "simulate"]

_RECORDED_TYPES = ("Real", "Integer", "Enumeration", "Boolean")


class SimulationError(OrchestratorError):
    """A co-simulation that failed at run time (an FMU call or the NaN guard)."""

    def __init__(self, message: str, *, component: str | None = None, function: str | None = None,
                 time: float | None = None, status: int | None = None,
                 messages: Sequence[str] = (), variable: str | None = None):
        super().__init__(message)
        self.component = component
        self.function = function
        self.time = time
        self.status = status
        self.messages = list(messages)
        self.variable = variable
        self.result: SimulationResult | None = None
        """The rows recorded before the failure (set by :meth:`CoSimulation.run`)."""


def _getter(indices: Sequence[int]) -> Callable[[Any], Any]:
    """A fast ``f(seq) -> sequence of seq[i] for i in indices`` (a slice when contiguous)."""
    indices = list(indices)
    if indices and indices == list(range(indices[0], indices[0] + len(indices))):
        return operator.itemgetter(slice(indices[0], indices[0] + len(indices)))
    if len(indices) == 1:
        i = indices[0]
        return operator.itemgetter(slice(i, i + 1))
    return operator.itemgetter(*indices)


@dataclass
class _Runtime:
    """Per-component tables, built once in :meth:`CoSimulation.open`."""

    name: str
    inst: FMUInstance
    output_time: str
    out_names: list[str]          # Real outputs (one getReal)
    out_port: Any
    bus_a: int                    # Real outputs are bus[bus_a:bus_b]
    bus_b: int
    extras: list[tuple]           # (fmi name, raw fn, port, bus_a, bus_b) for Integer/Boolean outputs
    in_names: list[str]           # connected inputs (one setReal)
    in_port: Any
    in_src: list[int]             # bus index driving each input
    in_sources: list[str]         # "comp.var" driving each input
    checked: list[int]            # positions in out_port of the connected Real outputs
    rec_in: tuple[int, int] | None = None   # columns in the input record


class CoSimulation:
    """A co-simulation of a scenario, step by step; :func:`simulate` runs one to the end.

    Usage::

        with CoSimulation("scenario.toml", variant="ctc") as cs:   # opens the FMUs
            cs.set_parameters("controller", {"kp": 400.0})
            cs.initialise()
            result = cs.run()
            cs.reset(parameters={"controller": {"kp": 500.0}})      # fmi2Reset + initialise
            result2 = cs.run()

    ``scenario`` is a :class:`Scenario` or a path to a scenario file. ``workdir`` is the
    folder in which the temporary extraction folder is created (default: the system's).
    """

    def __init__(self, scenario: Scenario | str | os.PathLike, *, variant: str | None = None,
                 record_inputs: bool = False, workdir: str | os.PathLike | None = None):
        if not isinstance(scenario, Scenario):
            scenario = load_scenario(scenario)
        self.base_scenario = scenario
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
        self._rt: list[_Runtime] = []
        self._k = 0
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

    # ----------------------------------------------------------------------------------
    # properties

    @property
    def k(self) -> int:
        """Number of macro steps done since initialisation."""
        return self._k

    @property
    def time(self) -> float:
        """The current communication point ``t_k``."""
        return self.start_time + self._k * self.step_size

    @property
    def names(self) -> list[str]:
        """The recorded column names (without ``time``)."""
        return list(self._out_columns) + (list(self._in_columns) if self.record_inputs else [])

    @property
    def instances(self) -> Mapping[str, FMUInstance]:
        return self._instances

    def value(self, name: str) -> float:
        """The latest value on the bus of output ``component.variable``."""
        try:
            return self._bus[self._bus_index[name]]
        except KeyError:
            raise KeyError(f"no recorded output '{name}'") from None

    # ----------------------------------------------------------------------------------
    # open / close

    def open(self) -> CoSimulation:
        """Check the scenario against its FMUs, extract and instantiate every component."""
        if self.state != "new":
            raise RuntimeError(f"open() in state '{self.state}'")
        sc = self.scenario
        mds, problems = read_model_descriptions(sc)
        if not problems:
            problems = validate_against_fmus(sc, mds)
        if problems:
            raise ScenarioError(f"{sc.label}" + (f" (variant '{sc.variant}')" if sc.variant else "")
                                + ": " + "; ".join(problems))
        self.model_descriptions = mds
        self.state = "opening"
        try:
            self.workdir = Path(tempfile.mkdtemp(prefix="orchestrator_", dir=self._workdir_parent))
            for name in sc.order:
                comp = sc.components[name]
                self._instances[name] = FMUInstance(comp.fmu, name, self.workdir / name,
                                                    model_description=mds[name])
            self._build_tables(expand_connections(sc, mds))
        except FMUError as exc:
            self.close()
            raise SimulationError(str(exc), component=exc.instance, function=exc.function,
                                  status=exc.status, messages=exc.messages) from exc
        except BaseException:
            self.close()
            raise
        self.state = "open"
        return self

    def close(self) -> None:
        """Terminate and free every instance, remove the extracted files. Idempotent."""
        for inst in reversed(list(self._instances.values())):
            inst.close()
        if self.workdir is not None:
            shutil.rmtree(self.workdir, ignore_errors=True)
        self.state = "closed"

    def _build_tables(self, connections: list[tuple[str, str, str, str]]) -> None:
        sc = self.scenario
        order = list(sc.order)
        inputs_of: dict[str, dict[str, tuple[str, str]]] = {n: {} for n in order}
        connected_outputs: dict[tuple[str, str], list[str]] = {}
        for s, sv, d, dv in connections:
            inputs_of[d][dv] = (s, sv)
            connected_outputs.setdefault((s, sv), []).append(f"{d}.{dv}")
        self._connected_outputs = connected_outputs

        # bus layout: step_start components first, then step_end ones (each in `order`)
        bus_names: list[str] = []
        layout: dict[str, tuple] = {}
        for group in ("step_start", "step_end"):
            for name in order:
                if sc.components[name].output_time != group:
                    continue
                md = self.model_descriptions[name]
                reals = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
                a = len(bus_names)
                bus_names += [f"{name}.{v}" for v in reals]
                b = len(bus_names)
                extras = []
                for kind in ("Integer", "Boolean"):
                    types = ("Integer", "Enumeration") if kind == "Integer" else ("Boolean",)
                    vs = [v.name for v in md.modelVariables if v.causality == "output" and v.type in types]
                    if vs:
                        a2 = len(bus_names)
                        bus_names += [f"{name}.{v}" for v in vs]
                        extras.append((kind, vs, a2, len(bus_names)))
                layout[name] = (reals, a, b, extras)
            if group == "step_start":
                self._E = len(bus_names)
        self._bus_names = bus_names
        self._bus_index = {n: i for i, n in enumerate(bus_names)}

        # record columns: [components] order, modelDescription order
        out_columns = []
        for name in sc.components:
            md = self.model_descriptions[name]
            out_columns += [f"{name}.{v.name}" for v in md.modelVariables
                            if v.causality == "output" and v.type in _RECORDED_TYPES]
        self._out_columns = out_columns
        self._perm = np.array([self._bus_index[c] for c in out_columns], dtype=np.intp)

        rts = []
        in_columns = []
        for name in order:
            inst = self._instances[name]
            md = self.model_descriptions[name]
            reals, a, b, extras = layout[name]
            in_names = [v.name for v in md.modelVariables if v.name in inputs_of[name]]
            in_src = [self._bus_index[f"{s}.{sv}"] for s, sv in (inputs_of[name][n] for n in in_names)]
            ext = []
            for kind, vs, a2, b2 in extras:
                if kind == "Integer":
                    ext.append(("fmi2GetInteger", inst.raw_get_integer, inst.integer_port(vs), a2, b2))
                else:
                    ext.append(("fmi2GetBoolean", inst.raw_get_boolean, inst.boolean_port(vs), a2, b2))
            rt = _Runtime(name=name, inst=inst, output_time=sc.components[name].output_time,
                          out_names=reals, out_port=inst.real_port(reals), bus_a=a, bus_b=b,
                          extras=ext, in_names=in_names, in_port=inst.real_port(in_names),
                          in_src=in_src,
                          in_sources=[f"{s}.{sv}" for s, sv in (inputs_of[name][n] for n in in_names)],
                          checked=[i for i, v in enumerate(reals) if (name, v) in connected_outputs])
            if in_names:
                rt.rec_in = (len(in_columns), len(in_columns) + len(in_names))
                in_columns += [f"{name}.{n}" for n in in_names]
            rts.append(rt)
        self._rt = rts
        self._in_columns = in_columns
        self._bus = [0.0] * len(bus_names)
        self._rec = np.zeros((self.n_steps, len(bus_names)))
        self._rec_in = np.zeros((self.n_steps, len(in_columns))) if self.record_inputs else None
        self._fast = [self._fast_tuple(i, rt) for i, rt in enumerate(rts)]

    def _fast_tuple(self, i: int, rt: _Runtime) -> tuple:
        ip, op = rt.in_port, rt.out_port
        chk = None
        if rt.checked:
            chk = _getter(rt.checked)
        rec_in = rt.rec_in if self.record_inputs else None
        return (i, rt.inst.handle, rt.inst.raw_set_real, ip.n, ip.vr_addr, ip.buf, ip.buf_addr,
                _getter(rt.in_src) if rt.in_src else None, rt.inst.raw_do_step, rt.inst.raw_get_real,
                op.n, op.vr_addr, op.buf, op.buf_addr, rt.bus_a, rt.bus_b, chk,
                tuple((fn, p.n, p.vr_addr, p.buf, p.buf_addr, a, b, fname) for fname, fn, p, a, b in rt.extras),
                rec_in)

    # ----------------------------------------------------------------------------------
    # parameters and initialisation

    def set_parameters(self, component: str, values: Mapping[str, Any]) -> None:
        """Override parameters of ``component`` for the next initialisation (kept by reset)."""
        if component not in self.scenario.components:
            raise ScenarioError(f"{self.scenario.label}: unknown component '{component}' "
                                f"(components: {', '.join(self.scenario.components)})")
        if self.state not in ("new", "open"):
            raise RuntimeError(f"set_parameters() in state '{self.state}': parameters can only be "
                               f"set before initialise(); use reset(parameters=...)")
        if self.model_descriptions:
            md = self.model_descriptions[component]
            variables = {v.name: v for v in md.modelVariables}
            problems = [p for p in (parameter_problem(component, variables, n, v,
                                                      self.scenario.components[component].fmu.name)
                                    for n, v in values.items()) if p]
            if problems:
                raise ScenarioError(f"{self.scenario.label}: " + "; ".join(problems))
        self._params[component].update(values)

    def initialise(self) -> None:
        """setupExperiment, parameters, initialization mode with the initial exchange."""
        if self.state == "new":
            self.open()
        if self.state != "open":
            raise RuntimeError(f"initialise() in state '{self.state}'")
        start, stop = self.start_time, self.stop_time
        self._k = 0
        self._failure = None
        self._rec[:] = 0.0
        if self._rec_in is not None:
            self._rec_in[:] = 0.0
        phase = "setupExperiment"
        try:
            for rt in self._rt:
                rt.inst.setup_experiment(start, stop)
                if self._params[rt.name]:
                    rt.inst.set_parameters(self._params[rt.name])
            for rt in self._rt:
                rt.inst.enter_initialization_mode()
            phase = "initialization mode"
            for rt in self._rt:
                self._read_outputs(rt, start, phase, guard=False)
            for rt in self._rt:
                self._set_inputs(rt, start, phase, guard=True)
                self._read_outputs(rt, start, phase, guard=False)
            phase = "exit of initialization mode"
            for rt in self._rt:
                self._set_inputs(rt, start, phase, guard=True)
                rt.inst.exit_initialization_mode()
                self._read_outputs(rt, start, phase, guard=True)
        except FMUError as exc:
            self._failure = str(exc)
            self.state = "failed"
            raise SimulationError(f"{exc} (during {phase}, t = {start:.9g} s)", component=exc.instance,
                                  function=exc.function, time=start, status=exc.status,
                                  messages=exc.messages) from exc
        except BaseException as exc:
            self._failure = str(exc) or type(exc).__name__
            self.state = "failed"
            raise
        self.state = "initialized"

    def _set_inputs(self, rt: _Runtime, t: float, phase: str, guard: bool) -> None:
        if not rt.in_names:
            return
        values = [self._bus[i] for i in rt.in_src]
        if guard:
            for n, v, src in zip(rt.in_names, values, rt.in_sources):
                if not math.isfinite(v):
                    raise SimulationError(
                        f"component '{src.split('.', 1)[0]}': output {src} = {v} is not finite "
                        f"(during {phase}, t = {t:.9g} s) and drives {rt.name}.{n}; the master "
                        f"does not forward non-finite values",
                        component=src.split(".", 1)[0], variable=src, time=t)
        port = rt.in_port
        port.buf[:] = values
        status = rt.inst.raw_set_real(rt.inst.handle, port.vr_addr, port.n, port.buf_addr)
        if status > 1:
            raise rt.inst.error("fmi2SetReal", status)

    def _read_outputs(self, rt: _Runtime, t: float, phase: str, guard: bool) -> None:
        port = rt.out_port
        if port.n:
            status = rt.inst.raw_get_real(rt.inst.handle, port.vr_addr, port.n, port.buf_addr)
            if status > 1:
                raise rt.inst.error("fmi2GetReal", status)
            self._bus[rt.bus_a:rt.bus_b] = port.buf[:port.n]
            if guard:
                self._guard_outputs(rt, t, f"during {phase}")
        for fname, fn, p, a, b in rt.extras:
            status = fn(rt.inst.handle, p.vr_addr, p.n, p.buf_addr)
            if status > 1:
                raise rt.inst.error(fname, status)
            self._bus[a:b] = p.buf[:p.n]

    def _guard_outputs(self, rt: _Runtime, t: float, when: str) -> None:
        for i in rt.checked:
            v = rt.out_port.buf[i]
            if not math.isfinite(v):
                var = f"{rt.name}.{rt.out_names[i]}"
                targets = ", ".join(self._connected_outputs[(rt.name, rt.out_names[i])])
                raise SimulationError(
                    f"component '{rt.name}': output {var} = {v} is not finite {when} "
                    f"(t = {t:.9g} s) and is connected to {targets}; the master does not "
                    f"forward non-finite values", component=rt.name, variable=var, time=t,
                    function=None)

    # ----------------------------------------------------------------------------------
    # stepping

    def step(self) -> float:
        """Do one macro step (record row k, doStep(t_k, h)); returns the new time."""
        self._advance(self._k + 1, None)
        return self.time

    def run(self, progress: Callable[[int, int], Any] | None = None) -> SimulationResult:
        """Step to the stop time and return the result (the rows so far on failure: in the error)."""
        try:
            self._advance(self.n_steps, progress)
        except SimulationError as exc:
            exc.result = self.result()
            raise
        return self.result()

    def _advance(self, k_end: int, progress: Callable[[int, int], Any] | None) -> None:
        if self.state != "initialized":
            if self.state in ("new", "open"):
                raise RuntimeError("initialise() the co-simulation before stepping")
            if self.state == "failed":
                raise RuntimeError(f"the co-simulation failed ({self._failure}); reset() it first")
            raise RuntimeError(f"cannot step in state '{self.state}'")
        N = self.n_steps
        if k_end > N:
            raise RuntimeError(f"the co-simulation is at its stop time (t = {self.time:.9g} s)")
        bus = self._bus
        rec = self._rec
        rec_in = self._rec_in
        E = self._E
        n_bus = len(bus)
        has_end = E < n_bus
        start = self.start_time
        h = self.step_size
        jacobi = self.master == "jacobi"
        fast = self._fast
        every = max(1, N // 100)
        k = self._k
        t = start + k * h
        try:
            while k < k_end:
                t = start + k * h
                if has_end:
                    rec[k, E:] = bus[E:]
                src = bus[:] if jacobi else bus
                for (i, handle, set_real, n_in, in_vr, in_buf, in_addr, in_get, do_step, get_real,
                     n_out, out_vr, out_buf, out_addr, a, b, chk, extras, rin) in fast:
                    if n_in:
                        in_buf[:] = in_get(src)
                        status = set_real(handle, in_vr, n_in, in_addr)
                        if status > 1:
                            self._fail(i, "fmi2SetReal", t, status)
                        if rin is not None:
                            rec_in[k, rin[0]:rin[1]] = in_buf
                    status = do_step(handle, t, h, 1)
                    if status > 1:
                        self._fail(i, "fmi2DoStep", t, status)
                    if n_out:
                        status = get_real(handle, out_vr, n_out, out_addr)
                        if status > 1:
                            self._fail(i, "fmi2GetReal", t, status)
                        values = out_buf[:n_out]  # a list at C speed (iterating the array is ~4x slower)
                        bus[a:b] = values
                        if chk is not None:
                            s = sum(chk(values))
                            if s - s != 0.0:
                                self._guard_outputs(self._rt[i], t, "after fmi2DoStep")
                    for fn, n, vr, buf, addr, a2, b2, fname in extras:
                        status = fn(handle, vr, n, addr)
                        if status > 1:
                            self._fail(i, fname, t, status)
                        bus[a2:b2] = buf[:n]
                if E:
                    rec[k, :E] = bus[:E]
                k += 1
                if progress is not None and (k % every == 0 or k == N):
                    progress(k, N)
        except SimulationError as exc:
            self._failure = str(exc)
            self.state = "failed"
            raise
        finally:
            self._k = k

    def _fail(self, i: int, function: str, t: float, status: int) -> None:
        rt = self._rt[i]
        err = rt.inst.error(function, status)
        raise SimulationError(
            f"component '{rt.name}': {function} returned {status_label(status)} at t = {t:.9g} s"
            + ("; FMU log: " + " | ".join(err.messages) if err.messages else ""),
            component=rt.name, function=function, time=t, status=status, messages=err.messages)

    # ----------------------------------------------------------------------------------
    # reset and results

    def reset(self, parameters: Mapping[str, Mapping[str, Any]] | None = None,
              *, initialise: bool = True) -> None:
        """fmi2Reset every instance, apply ``{component: {name: value}}`` overrides (kept for
        later resets too) and, by default, initialise again. Recording restarts at t_0.
        """
        if self.state not in ("initialized", "open", "failed"):
            raise RuntimeError(f"reset() in state '{self.state}'")
        for rt in self._rt:
            try:
                rt.inst.reset()
            except FMUError as exc:
                self._failure = str(exc)
                raise SimulationError(str(exc), component=exc.instance, function=exc.function,
                                      status=exc.status, messages=exc.messages) from exc
        self.state = "open"
        self._k = 0
        self._failure = None
        for component, values in (parameters or {}).items():
            self.set_parameters(component, values)
        if initialise:
            self.initialise()

    def result(self) -> SimulationResult:
        """The rows recorded so far (t_0 … t_{k-1})."""
        k = self._k
        time = self.start_time + np.arange(k) * self.step_size
        values = self._rec[:k][:, self._perm]
        names = list(self._out_columns)
        if self.record_inputs and self._in_columns:
            values = np.hstack([values, self._rec_in[:k]])
            names += self._in_columns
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
    """Run a scenario (a :class:`Scenario` or a file) from start to stop time.

    ``progress(k, N)`` is called about every 1% of the N macro steps (and at the end).
    Raises :class:`ScenarioError` (invalid scenario or FMUs) or :class:`SimulationError`.
    """
    with CoSimulation(scenario, variant=variant, record_inputs=record_inputs) as cs:
        cs.initialise()
        return cs.run(progress=progress)
