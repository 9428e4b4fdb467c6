"""The data a native FMU shares with the Python runtime, written as the C header ``runtime_data.h``.

What the Python modules hold as plain data, the C does not copy: the builder writes it at
build time into the FMU's ``sources/`` (beside ``variables.h``), and the C includes it. Held
so far: the monitor's fault codes (``FAULT_*`` of :mod:`fmus.runtime.monitor`), the fault
injection's off value and tolerance (``FAULTS_OFF``, ``FAULTS_ON_TOLERANCE``:
:mod:`fmus.runtime.sensor_faults`), the time bound, the sample clock's constants and the
controllers' sample period tolerance (:mod:`fmus.runtime.sampling`), the tolerances of
``delay_samples`` and of the stop's hold (:mod:`fmus.runtime.control.delay`,
:mod:`fmus.runtime.control.stop`), the plant's singularity margin and most sub-steps
(:mod:`fmus.runtime.plant`), the sinusoid's bounds (:mod:`fmus.runtime.reference`), the robot's
parameter sets ``REAL`` and ``IDENTIFIED`` and the parameters' names
(:mod:`fmus.runtime.robot.parameters`, as ``RobotParameters`` initialisers), the reference
table's resource name, limits, columns and quoted length (:mod:`fmus.runtime.reference_table`),
and as printf formats the error messages of these modules, of the estimator's, the
controllers' and the CTC's checks: the ``MESSAGES`` tables of the modules that make each check,
one block of macros per :data:`MESSAGE_BLOCKS` row (``<PREFIX>_MESSAGE_<KEY>``). A real
constant is written with ``repr``, the shortest text that reads back as the same double, so the
C has it bit for bit.

A message is a ``str.format`` template; each ``{field}`` becomes the C conversion that
:data:`C_CONVERSIONS` gives its name, or, for a ``%g`` field, its own spec ``g`` or ``.<n>g``
(``{t:.9g}`` is ``%.9g``, as the same value prints in both). The fields in the template's
order are the arguments of the C call: the header's comment lists them, and
``-Wformat -Werror`` checks them.
"""

from __future__ import annotations

import dataclasses
import importlib
import re
import string
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING

from .specs import BuildError

if TYPE_CHECKING:
    from fmus.runtime.robot import RobotParameters

#: The generated header's file name.
HEADER_NAME = "runtime_data.h"
#: The C conversion of each field a message may have, by field name.
C_CONVERSIONS = {
    "resolution": "%g", "jerk_bound": "%g", "t": "%g", "previous": "%g", "reading": "%g", "rate": "%g",
    "q1": "%g", "q2": "%g", "dq1": "%g", "dq2": "%g", "joint": "%d", "name": "%s", "value": "%g",
    "drop_every": "%d", "jump_size": "%g", "noise_std": "%g", "bound": "%g", "offset": "%g", "period": "%g",
    "min_period": "%g", "step": "%g", "instant": "%g", "substeps": "%d", "max_substeps": "%d",
    "ramp_time": "%g", "counts": "%d", "monitor": "%d", "tau_max": "%g", "kp": "%g", "kd": "%g", "ts": "%g",
    "delay_ms": "%g", "delay": "%g", "made": "%s", "row": "%ld", "column": "%s", "columns": "%s", "plural": "%s",
    "n_fields": "%d", "n_columns": "%d", "max_rows": "%d", "field": "%s", "earlier": "%s", "rows": "%d",
    "min_rows": "%d", "max_bytes": "%ld", "lead": "%g", "unit": "%s", "min_ramp": "%g", "table_rows": "%d",
    "x": "%g", "y": "%g", "kind": "%s", "margin": "%g", "min_margin": "%g", "min_spacing": "%g",
}
#: The blocks of messages: the macros' prefix and the modules (of :mod:`fmus.runtime`) whose
#: ``MESSAGES`` the block joins, in the header's order; a key is unique within its block.
MESSAGE_BLOCKS = (
    ("MONITOR", ("monitor",)),
    ("FAULTS", ("sensor_faults",)),
    ("SAMPLE", ("sampling",)),
    ("PLANT", ("plant",)),
    ("REFERENCE", ("reference", "slaves.fmu_reference")),
    ("ESTIMATOR", ("estimator", "slaves.fmu_tcp_estimator")),
    ("CONTROLLER", ("fmi.controller_slave", "design_data", "control.delay", "control.linearisation",
                    "control.stop")),
    ("CTC", ("control.ctc", "slaves.fmu_ctc")),
    ("ROBOT", ("robot.parameters",)),
    ("TABLE", ("reference_table",)),
)
#: A format spec a ``%g`` field may have: ``g`` or ``.<precision>g``, the same in C and Python.
_G_SPEC = re.compile(r"(\.\d{1,2})?g")


def c_string(text: str) -> str:
    """``text`` as a C string literal (backslashes, quotes and control characters escaped)."""
    escaped = []
    for char in text:
        if char in '\\"':
            escaped.append("\\" + char)
        elif ord(char) < 0x20 or ord(char) == 0x7F:
            escaped.append(f"\\{ord(char):03o}")
        else:
            escaped.append(char)
    return '"' + "".join(escaped) + '"'


def c_format(template: str) -> tuple[str, list[str]]:
    """A ``str.format`` template as a printf format, and its fields in order.

    Parameters
    ----------
    template : str
        Plain text with ``{field}`` placeholders (no conversion; a ``%g`` field may have the spec
        ``g`` or ``.<n>g``).

    Returns
    -------
    (str, list of str)
        The format (``%`` doubled, each field its :data:`C_CONVERSIONS` conversion) and the
        field names in the order the C call passes them.

    Raises
    ------
    BuildError
        A field with a conversion or another spec, positional, or with no C conversion.
    """
    out, fields = [], []
    for text, field, spec, conversion in string.Formatter().parse(template):
        out.append(text.replace("%", "%%"))
        if field is None:
            continue
        known = field in C_CONVERSIONS and not conversion
        if not known or (spec and not (C_CONVERSIONS[field] == "%g" and _G_SPEC.fullmatch(spec))):
            raise BuildError(f"message {template!r}: field {{{field}}} has no C conversion "
                             f"(give it a name of fmus/builder/native_data.py's C_CONVERSIONS, "
                             f"and a %g field no spec but g or .<n>g)")
        out.append("%" + spec if spec else C_CONVERSIONS[field])
        fields.append(field)
    return "".join(out), fields


def block_messages(prefix: str) -> dict[str, str]:
    """The messages of a block of :data:`MESSAGE_BLOCKS`, its modules' ``MESSAGES`` joined.

    Parameters
    ----------
    prefix : str
        The block's prefix (``"CONTROLLER"``).

    Returns
    -------
    dict of str to str
        The templates by key, module by module in the block's order.

    Raises
    ------
    BuildError
        Two of the block's modules have a message of the same key.
    """
    modules = dict(MESSAGE_BLOCKS)[prefix]
    joined: dict[str, str] = {}
    for name in modules:
        messages = importlib.import_module(f"fmus.runtime.{name}").MESSAGES
        twice = sorted(set(joined) & set(messages))
        if twice:
            raise BuildError(f"the {prefix} messages have the key(s) {', '.join(twice)} twice (fmus.runtime.{name})")
        joined.update(messages)
    return joined


def _messages(prefix: str) -> list[str]:
    lines = []
    for key, template in block_messages(prefix).items():
        fmt, fields = c_format(template)
        lines += [f"/* {key}: {', '.join(fields) or 'no arguments'} */",
                  f"#define {prefix}_MESSAGE_{key.upper()} {c_string(fmt)}"]
    return lines


def fault_codes() -> list[tuple[str, int]]:
    """The monitor's fault codes, ``(name, value)`` in the order of their values."""
    from fmus.runtime import monitor

    codes = [(name, value) for name, value in vars(monitor).items()
             if name.startswith("FAULT_") and type(value) is int]
    return sorted(codes, key=lambda item: item[1])


def c_real(value: float) -> str:
    """``value`` as a C double constant that reads back as the same double (``repr``, parenthesised)."""
    return f"({float(value)!r})"


def _block(prefix: str, what: str) -> list[str]:
    """A block's comment, naming what its messages are and their modules, and its macros."""
    sources = ", ".join(f"{name.replace('.', '/')}.MESSAGES" for name in dict(MESSAGE_BLOCKS)[prefix])
    text = textwrap.wrap(f"/* {what} ({sources}). */", 100, subsequent_indent=" * ")
    return [*text, *_messages(prefix), ""]


def c_initialiser(name: str, items: list[str]) -> list[str]:
    """``#define <name> {item, ...}``, its lines continued with a backslash within 100 characters.

    Parameters
    ----------
    name : str
        The macro's name.
    items : list of str
        The initialiser's items, as C text.

    Returns
    -------
    list of str
        The macro's lines.
    """
    lines, line = [], f"#define {name} {{"
    for k, item in enumerate(items):
        text = item + ("," if k < len(items) - 1 else "}")
        if len(line) + len(text) + 3 > 100:
            lines.append(line + " \\")
            line = "    " + text
        else:
            line += ("" if line.endswith("{") else " ") + text
    return [*lines, line]


def robot_initialiser(parameters: RobotParameters) -> list[str]:
    """A robot parameter set's designated initialiser items: each field by name, in field order, by repr.

    Parameters
    ----------
    parameters : RobotParameters
        The set (``REAL``, ``IDENTIFIED``).

    Returns
    -------
    list of str
        ``.<field> = (<value>)`` per field, the value read back bit for bit (:func:`c_real`).
    """
    return [f".{field.name} = {c_real(getattr(parameters, field.name))}" for field in dataclasses.fields(parameters)]


def _robot_sets() -> list[str]:
    from fmus.runtime.robot import IDENTIFIED, REAL, RobotParameters

    names = [field.name for field in dataclasses.fields(RobotParameters)]
    return ["/* The real robot and the identified model (robot/parameters.REAL, IDENTIFIED) as initialisers",
            " * of RobotParameters, each field by name in the order of the fields, each value by repr (bit",
            " * for bit); the fields' names in that order, the FMU parameter names, and their number. */",
            f"#define ROBOT_PARAMETER_FIELDS {len(names)}",
            *c_initialiser("ROBOT_PARAMETER_NAMES_VALUES", [c_string(name) for name in names]),
            *c_initialiser("ROBOT_REAL_VALUES", robot_initialiser(REAL)),
            *c_initialiser("ROBOT_IDENTIFIED_VALUES", robot_initialiser(IDENTIFIED)), ""]


def _reference_table() -> list[str]:
    from fmus.runtime import reference_table as table

    columns = (*table.REQUIRED_COLUMNS, *table.DERIVATIVE_COLUMNS)
    return ["/* The reference table's resource file, its most data rows, fewest data rows, least time between",
            " * rows [s] and most bytes, its columns (the required ones first), the characters of a field a",
            " * message quotes (reference_table.REFERENCE_TABLE_RESOURCE, MAX_ROWS, MIN_ROWS, MIN_SPACING,",
            " * MAX_BYTES, REQUIRED_COLUMNS then DERIVATIVE_COLUMNS, SHOWN), and its messages",
            " * (reference_table.MESSAGES). */",
            f"#define REFERENCE_TABLE_RESOURCE {c_string(table.REFERENCE_TABLE_RESOURCE)}",
            f"#define TABLE_MAX_ROWS {int(table.MAX_ROWS)}",
            f"#define TABLE_MIN_ROWS {int(table.MIN_ROWS)}",
            f"#define TABLE_MIN_SPACING {c_real(table.MIN_SPACING)}",
            f"#define TABLE_MAX_BYTES {int(table.MAX_BYTES)}L",
            f"#define TABLE_COLUMN_COUNT {len(columns)}",
            f"#define TABLE_REQUIRED_COLUMN_COUNT {len(table.REQUIRED_COLUMNS)}",
            *c_initialiser("TABLE_COLUMN_NAMES_VALUES", [c_string(name) for name in columns]),
            f"#define TABLE_SHOWN {int(table.SHOWN)}", *_messages("TABLE"), ""]


def runtime_data_header() -> str:
    """The text of ``runtime_data.h``: the fault codes, the constants, the robot's sets and every block's messages."""
    from fmus.runtime import plant, reference, sampling, sensor_faults
    from fmus.runtime.control import delay, stop

    lines = ["/* Generated by the rmpct-5r builder (fmus/builder/native_data.py) from fmus/runtime/ (the",
             " * modules each comment names): do not edit. Each message is a printf format; the comment above",
             " * it names its arguments in order. */",
             "#ifndef RUNTIME_DATA_H", "#define RUNTIME_DATA_H", "",
             "/* The monitor's fault codes (FaultStatus.code, the estimator's fault_code output). */"]
    lines += [f"#define {name} {value}" for name, value in fault_codes()]
    lines += ["", "/* The monitor's messages (monitor.MESSAGES). */", *_messages("MONITOR"), "",
              "/* The value of a fault time that switches the fault off (sensor_faults.OFF). */",
              f"#define FAULTS_OFF {c_real(sensor_faults.OFF)}",
              "/* A fault acts from its start time less this fraction of it (of 1 s for a start below 1 s) on",
              " * (sensor_faults.ON_TOLERANCE). */",
              f"#define FAULTS_ON_TOLERANCE {c_real(sensor_faults.ON_TOLERANCE)}", "",
              "/* The fault injection's messages (sensor_faults.MESSAGES). */",
              *_messages("FAULTS"), "",
              "/* The longest time [s] the FMUs accept as a communication point, a delay or a period",
              " * (sampling.TIME_BOUND). */",
              f"#define MODEL_TIME_BOUND {c_real(sampling.TIME_BOUND)}",
              "/* Times closer than this fraction of the period to an instant are on it",
              " * (sampling.RELATIVE_TOLERANCE). */",
              f"#define SAMPLE_RELATIVE_TOLERANCE {c_real(sampling.RELATIVE_TOLERANCE)}",
              "/* The shortest sample period [s] (sampling.MIN_SAMPLE_PERIOD). */",
              f"#define SAMPLE_MIN_PERIOD {c_real(sampling.MIN_SAMPLE_PERIOD)}",
              "/* A controller's sample period within this fraction of its design's Ts is Ts",
              " * (sampling.PERIOD_TOLERANCE). */",
              f"#define SAMPLE_PERIOD_TOLERANCE {c_real(sampling.PERIOD_TOLERANCE)}", "",
              "/* The sample clock's and the time bound's messages (sampling.MESSAGES). */",
              *_messages("SAMPLE"), "",
              "/* Smallest |sin| singularity margin accepted for a pose (plant.MIN_SINGULARITY_MARGIN). */",
              f"#define ROBOT_MIN_SINGULARITY_MARGIN {c_real(plant.MIN_SINGULARITY_MARGIN)}",
              "/* Most RK4 sub-steps per step (plant.MAX_SUBSTEPS). */",
              f"#define ROBOT_PLANT_MAX_SUBSTEPS {int(plant.MAX_SUBSTEPS)}", "",
              "/* The plant's substeps and singularity messages (plant.MESSAGES). */", *_messages("PLANT"), "",
              "/* The sinusoid's largest |centre| and |amplitude| [m], |frequency| [Hz] and shortest ramp",
              " * but none [s] (reference.MAX_LENGTH, MAX_FREQUENCY, MIN_RAMP). */",
              f"#define REFERENCE_MAX_LENGTH {c_real(reference.MAX_LENGTH)}",
              f"#define REFERENCE_MAX_FREQUENCY {c_real(reference.MAX_FREQUENCY)}",
              f"#define REFERENCE_MIN_RAMP {c_real(reference.MIN_RAMP)}",
              *_block("REFERENCE", "The sinusoid's, the preview's and the restored trajectory's checks' messages"),
              *_block("ESTIMATOR", "The estimator's parameter checks' messages"),
              "/* A delay within this fraction of a period above a whole number of periods spans that number",
              " * (control/delay.DELAY_SAMPLES_TOLERANCE). */",
              f"#define DELAY_SAMPLES_TOLERANCE {c_real(delay.DELAY_SAMPLES_TOLERANCE)}",
              "/* The standstill hold applies from hold_after after the reference's rest less this [s] on",
              " * (control/stop.HOLD_TOLERANCE). */",
              f"#define STOP_HOLD_TOLERANCE {c_real(stop.HOLD_TOLERANCE)}",
              *_block("CONTROLLER", "The controllers' parameter checks' messages: the sample period, the loop "
                                    "delay, the delays, tau_max and the stop"),
              *_block("CTC", "The CTC's gains' messages"),
              *_robot_sets(),
              *_block("ROBOT", "The robot parameters' checks' messages"),
              *_reference_table(), "#endif", ""]
    return "\n".join(lines)


#: The generated headers by file name, each with the function that writes its text.
GENERATED_HEADERS = {HEADER_NAME: runtime_data_header}


def write_generated_headers(src: Path) -> list[str]:
    """Write into ``src`` each generated header that one of its C files includes.

    Parameters
    ----------
    src : Path
        A native FMU's ``sources/`` folder, with the C sources and headers already copied.

    Returns
    -------
    list of str
        The headers written (sorted).
    """
    texts = [path.read_text() for path in sorted(Path(src).glob("*.[ch]"))]
    written = []
    for name, header in sorted(GENERATED_HEADERS.items()):
        if any(f'#include "{name}"' in text for text in texts):
            (Path(src) / name).write_text(header())
            written.append(name)
    return written
