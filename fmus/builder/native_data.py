"""The data a native FMU shares with the Python runtime, written as the C header ``runtime_data.h``.

What the Python modules hold as plain data, the C does not copy: the builder writes it at
build time into the FMU's ``sources/`` (beside ``variables.h``), and the C includes it. Held
so far: the monitor's fault codes (``FAULT_*`` of :mod:`fmus.runtime.monitor`), the fault
injection's off value (``FAULTS_OFF``, :data:`fmus.runtime.sensor_faults.OFF`), the time bound
and the sample clock's constants (:mod:`fmus.runtime.sampling`), the plant's singularity margin
and most sub-steps (:mod:`fmus.runtime.plant`), and as printf formats the error messages of these
four modules and of the sinusoid's parameter checks (:mod:`fmus.runtime.reference`), their
``MESSAGES`` tables. A real constant is written with ``repr``, the shortest text that reads back
as the same double, so the C has it bit for bit.

A message is a ``str.format`` template; each ``{field}`` becomes the C conversion that
:data:`C_CONVERSIONS` gives its name, or, for a ``%g`` field, its own spec ``g`` or ``.<n>g``
(``{t:.9g}`` is ``%.9g``, as the same value prints in both). The fields in the template's
order are the arguments of the C call: the header's comment lists them, and
``-Wformat -Werror`` checks them.
"""

from __future__ import annotations

import re
import string
from pathlib import Path

from .specs import BuildError

#: The generated header's file name.
HEADER_NAME = "runtime_data.h"
#: The C conversion of each field a message may have, by field name.
C_CONVERSIONS = {
    "resolution": "%g", "jerk_bound": "%g", "t": "%g", "previous": "%g", "reading": "%g", "rate": "%g",
    "q1": "%g", "q2": "%g", "dq1": "%g", "dq2": "%g", "joint": "%d", "name": "%s", "value": "%g",
    "drop_every": "%d", "jump_size": "%g", "noise_std": "%g", "bound": "%g", "offset": "%g", "period": "%g",
    "min_period": "%g", "step": "%g", "instant": "%g", "substeps": "%d", "max_substeps": "%d",
    "ramp_time": "%g",
}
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


def _messages(prefix: str, messages: dict[str, str]) -> list[str]:
    lines = []
    for key, template in messages.items():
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


def runtime_data_header() -> str:
    """The text of ``runtime_data.h``: the fault codes, the constants and the messages of the five modules."""
    from fmus.runtime import monitor, plant, reference, sampling, sensor_faults

    lines = ["/* Generated by the rmpct-5r builder (fmus/builder/native_data.py) from fmus/runtime/monitor.py,",
             " * sensor_faults.py, sampling.py, plant.py and reference.py: do not edit. Each message is a printf",
             " * format; the comment above it names its arguments in order. */",
             "#ifndef RUNTIME_DATA_H", "#define RUNTIME_DATA_H", "",
             "/* The monitor's fault codes (FaultStatus.code, the estimator's fault_code output). */"]
    lines += [f"#define {name} {value}" for name, value in fault_codes()]
    lines += ["", "/* The monitor's messages (monitor.MESSAGES). */", *_messages("MONITOR", monitor.MESSAGES), "",
              "/* The value of a fault time that switches the fault off (sensor_faults.OFF). */",
              f"#define FAULTS_OFF {c_real(sensor_faults.OFF)}", "",
              "/* The fault injection's messages (sensor_faults.MESSAGES). */",
              *_messages("FAULTS", sensor_faults.MESSAGES), "",
              "/* The longest time [s] the FMUs accept as a communication point, a delay or a period",
              " * (sampling.TIME_BOUND). */",
              f"#define MODEL_TIME_BOUND {c_real(sampling.TIME_BOUND)}",
              "/* Times closer than this fraction of the period to an instant are on it",
              " * (sampling.RELATIVE_TOLERANCE). */",
              f"#define SAMPLE_RELATIVE_TOLERANCE {c_real(sampling.RELATIVE_TOLERANCE)}",
              "/* The shortest sample period [s] (sampling.MIN_SAMPLE_PERIOD). */",
              f"#define SAMPLE_MIN_PERIOD {c_real(sampling.MIN_SAMPLE_PERIOD)}", "",
              "/* The sample clock's and the time bound's messages (sampling.MESSAGES). */",
              *_messages("SAMPLE", sampling.MESSAGES), "",
              "/* Smallest |sin| singularity margin accepted for a pose (plant.MIN_SINGULARITY_MARGIN). */",
              f"#define ROBOT_MIN_SINGULARITY_MARGIN {c_real(plant.MIN_SINGULARITY_MARGIN)}",
              "/* Most RK4 sub-steps per step (plant.MAX_SUBSTEPS). */",
              f"#define ROBOT_PLANT_MAX_SUBSTEPS {int(plant.MAX_SUBSTEPS)}", "",
              "/* The plant's substeps messages (plant.MESSAGES). */", *_messages("PLANT", plant.MESSAGES), "",
              "/* The sinusoid's parameter checks' messages (reference.MESSAGES). */",
              *_messages("REFERENCE", reference.MESSAGES), "", "#endif", ""]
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
