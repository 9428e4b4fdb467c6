"""The master's tables, built once when a co-simulation opens (:func:`build_layout`).

The *bus* is a Python list holding the latest value of every recorded output: the
outputs of the ``step_start`` components first, then those of the ``step_end`` ones (each
group in the scenario's order), each component's Real outputs in one slice and its
Integer/Boolean outputs in slices after it. :class:`Layout` maps the bus to names and to
the recorded columns; per component, :class:`ComponentTables` holds its ports and index
lists and :class:`StepPlan` the same resolved to what the stepping loop calls.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..fmu import FMUInstance, Port

if TYPE_CHECKING:
    from ..scenario import Scenario

__all__ = ["RECORDED_TYPES", "ComponentTables", "ExtraOutputs", "Layout", "StepPlan", "build_layout", "bus_getter"]

#: The output types that are recorded (as floats).
RECORDED_TYPES = ("Real", "Integer", "Enumeration", "Boolean")


def bus_getter(indices: Sequence[int]) -> Callable[[Any], Any]:
    """A fast ``f(seq) -> sequence of seq[i] for i in indices`` (a slice when contiguous).

    Parameters
    ----------
    indices : sequence of int
        Positions in the bus (at least one).

    Returns
    -------
    callable
    """
    indices = list(indices)
    if indices and indices == list(range(indices[0], indices[0] + len(indices))):
        return operator.itemgetter(slice(indices[0], indices[0] + len(indices)))
    if len(indices) == 1:
        i = indices[0]
        return operator.itemgetter(slice(i, i + 1))
    return operator.itemgetter(*indices)


class _LoopFields:
    """A record whose fields :data:`LOOP_FIELDS` the stepping loop unpacks into locals of the same names."""

    __slots__ = ()
    LOOP_FIELDS: tuple[str, ...] = ()

    def loop_fields(self) -> tuple:
        """The values of :data:`LOOP_FIELDS`, in that order.

        Returns
        -------
        tuple
        """
        return operator.attrgetter(*self.LOOP_FIELDS)(self)


class ExtraOutputs(_LoopFields):
    """The Integer (and Enumeration) or the Boolean outputs of a component: one raw call.

    Parameters
    ----------
    read : callable
        The raw ``fmi2GetInteger``/``fmi2GetBoolean`` of the instance.
    port : Port
        The outputs' port.
    bus_start, bus_end : int
        The outputs are ``bus[bus_start:bus_end]``.
    function : str
        The FMI function's name, for messages.
    """

    LOOP_FIELDS = ("read", "n", "vr_addr", "buf", "buf_addr", "bus_start", "bus_end", "function")
    __slots__ = (*LOOP_FIELDS, "port")

    def __init__(self, read: Callable[..., int], port: Port, bus_start: int, bus_end: int, function: str) -> None:
        self.port = port  # keeps the value references that vr_addr points to
        self.read = read
        self.n, self.vr_addr, self.buf, self.buf_addr = port.n, port.vr_addr, port.buf, port.buf_addr
        self.bus_start, self.bus_end = bus_start, bus_end
        self.function = function


@dataclass
class ComponentTables:
    """Per-component tables (initialisation, the NaN guard and messages use them by name).

    Parameters
    ----------
    name : str
        The component.
    inst : FMUInstance
        Its instance.
    out_names : list of str
        Its Real outputs (one ``fmi2GetReal``), ``bus[bus_start:bus_end]``.
    out_port : Port
        Their port.
    bus_start, bus_end : int
        Their slice of the bus.
    extras : list of ExtraOutputs
        Its Integer/Enumeration and Boolean outputs.
    in_names : list of str
        Its connected inputs (one ``fmi2SetReal``).
    in_port : Port
        Their port.
    in_bus_indices : list of int
        The bus index driving each input.
    in_sources : list of str
        The ``component.output`` driving each input.
    checked : list of int
        Positions in ``out_port`` of the connected Real outputs (the NaN guard's).
    input_columns : tuple of int, optional
        The columns ``(start, end)`` of its inputs in the input record.
    """

    name: str
    inst: FMUInstance
    out_names: list[str]
    out_port: Port
    bus_start: int
    bus_end: int
    extras: list[ExtraOutputs]
    in_names: list[str]
    in_port: Port
    in_bus_indices: list[int]
    in_sources: list[str]
    checked: list[int]
    input_columns: tuple[int, int] | None = None


class StepPlan(_LoopFields):
    """What the stepping loop needs of one component, resolved once.

    The loop binds :meth:`loop_fields` to locals of the same names once, when the
    co-simulation opens (attribute access in the loop would cost time).

    Parameters
    ----------
    index : int
        The component's position in the order.
    tables : ComponentTables
        The component's tables.
    record_inputs : bool
        Whether the inputs are recorded.
    """

    LOOP_FIELDS = ("index", "handle", "set_real", "n_inputs", "inputs_vr", "inputs_buf", "inputs_addr",
                   "inputs_from_bus", "do_step", "get_real", "n_outputs", "outputs_vr", "outputs_buf",
                   "outputs_addr", "bus_start", "bus_end", "checked_outputs", "extras", "input_columns")
    __slots__ = (*LOOP_FIELDS, "tables")

    def __init__(self, index: int, tables: ComponentTables, record_inputs: bool) -> None:
        inst, ip, op = tables.inst, tables.in_port, tables.out_port
        self.tables = tables  # keeps the ports that the addresses point to
        self.index = index
        self.handle = inst.handle
        self.set_real, self.do_step, self.get_real = inst.raw_set_real, inst.raw_do_step, inst.raw_get_real
        self.n_inputs, self.inputs_vr, self.inputs_buf, self.inputs_addr = ip.n, ip.vr_addr, ip.buf, ip.buf_addr
        self.inputs_from_bus = bus_getter(tables.in_bus_indices) if tables.in_bus_indices else None
        self.n_outputs, self.outputs_vr, self.outputs_buf, self.outputs_addr = op.n, op.vr_addr, op.buf, op.buf_addr
        self.bus_start, self.bus_end = tables.bus_start, tables.bus_end
        self.checked_outputs = bus_getter(tables.checked) if tables.checked else None
        self.extras = tuple(extra.loop_fields() for extra in tables.extras)
        self.input_columns = tables.input_columns if record_inputs else None


@dataclass
class Layout:
    """The bus and the records of a co-simulation (see the module docstring).

    Parameters
    ----------
    bus_index : dict
        ``component.output`` -> position on the bus.
    n_step_start : int
        How many bus entries belong to ``step_start`` components (they come first).
    out_columns : list of str
        The recorded outputs: [components] order, modelDescription order.
    permutation : ndarray
        The bus position of each of ``out_columns``.
    in_columns : list of str
        The recorded inputs.
    components : list of ComponentTables
        In the scenario's order.
    connected_outputs : dict
        ``(component, output)`` -> the ``component.input`` it drives.
    """

    bus_index: dict[str, int]
    n_step_start: int
    out_columns: list[str]
    permutation: np.ndarray
    in_columns: list[str]
    components: list[ComponentTables]
    connected_outputs: dict[tuple[str, str], list[str]]

    @property
    def n_bus(self) -> int:
        """The bus's length."""
        return len(self.bus_index)


def build_layout(scenario: Scenario, model_descriptions: Mapping[str, Any], instances: Mapping[str, FMUInstance],
                 connections: Sequence[tuple[str, str, str, str]]) -> Layout:
    """The bus layout, the recorded columns and every component's tables.

    Parameters
    ----------
    scenario : Scenario
        The scenario (a variant applied, if any).
    model_descriptions : Mapping
        Component name -> ``fmpy`` ModelDescription.
    instances : Mapping
        Component name -> its open :class:`~orchestrator.fmu.FMUInstance`.
    connections : sequence of tuple
        ``(source, output, target, input)``, shorthands expanded.

    Returns
    -------
    Layout
    """
    order = list(scenario.order)
    inputs_of: dict[str, dict[str, tuple[str, str]]] = {n: {} for n in order}
    connected_outputs: dict[tuple[str, str], list[str]] = {}
    for s, sv, d, dv in connections:
        inputs_of[d][dv] = (s, sv)
        connected_outputs.setdefault((s, sv), []).append(f"{d}.{dv}")

    # the bus: step_start components first, then step_end ones (each in `order`)
    bus_names: list[str] = []
    slices: dict[str, tuple] = {}
    n_step_start = 0
    for group in ("step_start", "step_end"):
        for name in order:
            if scenario.components[name].output_time != group:
                continue
            variables = model_descriptions[name].modelVariables
            reals = [v.name for v in variables if v.causality == "output" and v.type == "Real"]
            start = len(bus_names)
            bus_names += [f"{name}.{v}" for v in reals]
            extras = []
            for kind, types in (("Integer", ("Integer", "Enumeration")), ("Boolean", ("Boolean",))):
                names = [v.name for v in variables if v.causality == "output" and v.type in types]
                if names:
                    extra_start = len(bus_names)
                    bus_names += [f"{name}.{v}" for v in names]
                    extras.append((kind, names, extra_start, len(bus_names)))
            slices[name] = (reals, start, start + len(reals), extras)
        if group == "step_start":
            n_step_start = len(bus_names)
    bus_index = {n: i for i, n in enumerate(bus_names)}

    out_columns = []
    for name in scenario.components:
        out_columns += [f"{name}.{v.name}" for v in model_descriptions[name].modelVariables
                        if v.causality == "output" and v.type in RECORDED_TYPES]

    components = []
    in_columns: list[str] = []
    for name in order:
        inst = instances[name]
        reals, start, end, extras = slices[name]
        in_names = [v.name for v in model_descriptions[name].modelVariables if v.name in inputs_of[name]]
        sources = [f"{s}.{sv}" for s, sv in (inputs_of[name][n] for n in in_names)]
        tables = ComponentTables(
            name=name, inst=inst, out_names=reals, out_port=inst.real_port(reals), bus_start=start, bus_end=end,
            extras=[_extra_outputs(inst, *extra) for extra in extras], in_names=in_names,
            in_port=inst.real_port(in_names), in_bus_indices=[bus_index[s] for s in sources], in_sources=sources,
            checked=[i for i, v in enumerate(reals) if (name, v) in connected_outputs])
        if in_names:
            tables.input_columns = (len(in_columns), len(in_columns) + len(in_names))
            in_columns += [f"{name}.{n}" for n in in_names]
        components.append(tables)
    return Layout(bus_index=bus_index, n_step_start=n_step_start, out_columns=out_columns,
                  permutation=np.array([bus_index[c] for c in out_columns], dtype=np.intp),
                  in_columns=in_columns, components=components, connected_outputs=connected_outputs)


def _extra_outputs(inst: FMUInstance, kind: str, names: list[str], start: int, end: int) -> ExtraOutputs:
    if kind == "Integer":
        return ExtraOutputs(inst.raw_get_integer, inst.integer_port(names), start, end, "fmi2GetInteger")
    return ExtraOutputs(inst.raw_get_boolean, inst.boolean_port(names), start, end, "fmi2GetBoolean")
