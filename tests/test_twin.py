"""The twin made explicit: docs/architecture.md's mirror table, and the data generated for the C.

The table of 'The twin: Python and C' has a row for every runtime module (``fmus/runtime/**``
but ``__init__.py``) and every C file of ``fmus/native/``, and names no file that does not
exist; the check is also run on copies of the table and of the tree that break it. The
runtime's data the C shares (:mod:`fmus.builder.native_data`) reaches the C as the Python
has it: the generated ``runtime_data.h`` compiled and run prints the Python's codes, off value,
the sample clock's, the controllers' tolerances, the plant's, the sinusoid's and the reference
table's constants (bit for bit), the table's resource and columns and the messages of every block
(each joined from the ``MESSAGES`` of the modules that make the checks); ``robot5r.c`` compiled
with it has the Python's robot parameter sets (bit for bit, in field order) and names; the C
keeps no copy of them, and the sources compile with the written header (and not without it).
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import string
import subprocess
from pathlib import Path

import pytest

from fmus.builder.native_data import (
    C_CONVERSIONS,
    HEADER_NAME,
    MESSAGE_BLOCKS,
    block_messages,
    c_format,
    fault_codes,
    runtime_data_header,
    write_generated_headers,
)
from fmus.builder.native_fmu import CFLAGS, NATIVE_DIR, compiler
from fmus.builder.specs import BuildError
from fmus.runtime import design_data, estimator, monitor, plant, reference, reference_table, sampling, sensor_faults
from fmus.runtime.control import ctc, delay, linearisation, stop
from fmus.runtime.fmi import controller_slave
from fmus.runtime.robot import parameters
from fmus.runtime.slaves import fmu_ctc, fmu_reference, fmu_tcp_estimator

ROOT = Path(__file__).resolve().parents[1]
SECTION = "## The twin: Python and C"


def _table(text: str) -> list[tuple[str, str, str]]:
    """The (Python, C, reason) cells of the rows of the section's first table."""
    section = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    table = next(block for block in section.split("\n\n") if block.lstrip().startswith("|"))
    rows = []
    for line in table.strip().splitlines()[2:]:  # after the header and its rule
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        assert len(cells) == 3, f"a row of the twin table has {len(cells)} cells: {line}"
        rows.append((cells[0], cells[1], cells[2]))
    return rows


def twin_problems(text: str, root: Path = ROOT) -> list[str]:
    """What the twin table of ``text`` gets wrong about the tree at ``root`` (empty: nothing)."""
    runtime, native = root / "fmus" / "runtime", root / "fmus" / "native"
    problems, named = [], {"python": set(), "c": set()}
    for python, c, reason in _table(text):
        # a side without files says so: "C only" in the Python column, "Python only" in the C one
        for side, cell, none_here, folder, suffixes in (("python", python, "C only", runtime, (".py",)),
                                                        ("c", c, "Python only", native, (".c", ".h"))):
            if cell in ("C only", "Python only"):
                if cell != none_here:
                    problems.append(f"a row says {cell!r} in the wrong column: {python} | {c}")
                continue
            names = re.findall(r"`([^`]+)`", cell)
            if not names:
                problems.append(f"a row names no file: {python} | {c}")
            for name in names:
                if not name.endswith(suffixes) or not (folder / name).is_file():
                    problems.append(f"the row of {name} names a file that does not exist in "
                                    f"{folder.relative_to(root)}")
                named[side].add(name)
        if not reason:
            problems.append(f"a row gives no reason: {python} | {c}")
    modules = sorted(p.relative_to(runtime).as_posix() for p in runtime.rglob("*.py")
                     if p.name != "__init__.py" and "__pycache__" not in p.parts)
    problems += [f"fmus/runtime/{name} has no row" for name in modules if name not in named["python"]]
    problems += [f"fmus/native/{p.name} has no row" for p in sorted(native.glob("*.[ch]"))
                 if p.name not in named["c"]]
    return problems


def _architecture() -> str:
    return (ROOT / "docs" / "architecture.md").read_text()


def test_every_runtime_module_and_c_file_has_its_row_and_every_row_its_files():
    assert SECTION in _architecture()
    assert twin_problems(_architecture()) == []


def test_the_check_catches_a_missing_row_a_missing_file_and_a_new_module(tmp_path):
    text = _architecture()

    def edited(start: str, old: str, new: str) -> str:  # the text with one row of the table edited
        row = next(line for line in text.split(SECTION, 1)[1].splitlines() if line.startswith(start))
        return text.replace(row, row.replace(old, new, 1), 1)

    assert twin_problems(edited("| `monitor.py` |", "| `monitor.py` |", "| `monitor_old.py` |")) == [
        "the row of monitor_old.py names a file that does not exist in fmus/runtime",
        "fmus/runtime/monitor.py has no row"]
    monitor_row = next(line for line in text.splitlines() if line.startswith("| `monitor.py` |"))
    assert twin_problems(text.replace(monitor_row + "\n", "", 1)) == ["fmus/runtime/monitor.py has no row",
                                                                      "fmus/native/monitor.c has no row",
                                                                      "fmus/native/monitor.h has no row"]
    assert twin_problems(edited("| `sampling.py` |", "`sampling.h`", "`sampling.h`, `sampler.c`")) == [
        "the row of sampler.c names a file that does not exist in fmus/native"]
    assert twin_problems(edited("| `errors.py` |", "Python only", "")) == ["a row names no file: `errors.py` | "]
    assert twin_problems(edited("| `errors.py` |", "Python only", "C only")) == [
        "a row says 'C only' in the wrong column: `errors.py` | C only"]
    for folder in ("runtime", "native"):  # a copy of the tree with one module and one C file more
        shutil.copytree(ROOT / "fmus" / folder, tmp_path / "fmus" / folder,
                        ignore=shutil.ignore_patterns("__pycache__"))
    (tmp_path / "fmus" / "runtime" / "control" / "new_law.py").write_text("")
    (tmp_path / "fmus" / "native" / "new_law.c").write_text("")
    assert twin_problems(text, tmp_path) == ["fmus/runtime/control/new_law.py has no row",
                                             "fmus/native/new_law.c has no row"]


SAMPLES = {"%g": ("0.25", 0.25), "%d": ("3", 3), "%ld": ("3L", 3), "%s": ('"jump_at"', "jump_at")}
#: The value of a field with a spec: one whose g and .9g texts differ from its repr.
SPECIFIED = ("1.0 / 3.0", 1.0 / 3.0)
MODULE_MESSAGES = (("MONITOR", monitor.MESSAGES), ("FAULTS", sensor_faults.MESSAGES), ("SAMPLE", sampling.MESSAGES),
                   ("PLANT", plant.MESSAGES), ("REFERENCE", {**reference.MESSAGES, **fmu_reference.MESSAGES}),
                   ("ESTIMATOR", {**estimator.MESSAGES, **fmu_tcp_estimator.MESSAGES}),
                   ("CONTROLLER", {**controller_slave.MESSAGES, **design_data.MESSAGES, **delay.MESSAGES,
                                   **linearisation.MESSAGES, **stop.MESSAGES}),
                   ("CTC", {**ctc.MESSAGES, **fmu_ctc.MESSAGES}), ("ROBOT", parameters.MESSAGES),
                   ("TABLE", reference_table.MESSAGES))
#: The number of messages of each block the C uses.
BLOCK_SIZES = {"MONITOR": 8, "FAULTS": 5, "SAMPLE": 5, "PLANT": 3, "REFERENCE": 7, "ESTIMATOR": 2, "CONTROLLER": 7,
               "CTC": 2, "ROBOT": 3, "TABLE": 16}
#: The constants generated for the C: macro, the Python's value, the literal the C held before.
CONSTANTS = (("MODEL_TIME_BOUND", sampling.TIME_BOUND, 1e9),
             ("SAMPLE_RELATIVE_TOLERANCE", sampling.RELATIVE_TOLERANCE, 1e-7),
             ("SAMPLE_MIN_PERIOD", sampling.MIN_SAMPLE_PERIOD, 1e-6),
             ("SAMPLE_PERIOD_TOLERANCE", sampling.PERIOD_TOLERANCE, 1e-9),
             ("DELAY_SAMPLES_TOLERANCE", delay.DELAY_SAMPLES_TOLERANCE, 1e-9),
             ("STOP_HOLD_TOLERANCE", stop.HOLD_TOLERANCE, 1e-9),
             ("FAULTS_ON_TOLERANCE", sensor_faults.ON_TOLERANCE, 1e-9),
             ("ROBOT_MIN_SINGULARITY_MARGIN", plant.MIN_SINGULARITY_MARGIN, 1e-3),
             ("REFERENCE_MAX_LENGTH", reference.MAX_LENGTH, 1e3),
             ("REFERENCE_MAX_FREQUENCY", reference.MAX_FREQUENCY, 1e3),
             ("REFERENCE_MIN_RAMP", reference.MIN_RAMP, 1e-6),
             ("TABLE_MIN_SPACING", reference_table.MIN_SPACING, 1e-9))
#: The integer constants: macro, the Python's value, the value the C held before.
INTEGERS = (("ROBOT_PLANT_MAX_SUBSTEPS", plant.MAX_SUBSTEPS, 1000),
            ("TABLE_MAX_ROWS", reference_table.MAX_ROWS, 100000), ("TABLE_MIN_ROWS", reference_table.MIN_ROWS, 3),
            ("TABLE_MAX_BYTES", reference_table.MAX_BYTES, 64 << 20),
            ("TABLE_COLUMN_COUNT", len(reference_table.REQUIRED_COLUMNS + reference_table.DERIVATIVE_COLUMNS), 7),
            ("TABLE_REQUIRED_COLUMN_COUNT", len(reference_table.REQUIRED_COLUMNS), 3),
            ("TABLE_SHOWN", reference_table.SHOWN, 32),
            ("ROBOT_PARAMETER_FIELDS", len(dataclasses.fields(parameters.RobotParameters)), 19))
#: The texts and lists of texts: macro, the Python's value, the value the C held before.
TEXTS = (("REFERENCE_TABLE_RESOURCE", reference_table.REFERENCE_TABLE_RESOURCE, "reference_table.csv"),
         ("TABLE_COLUMN_NAMES_VALUES", ",".join(reference_table.REQUIRED_COLUMNS + reference_table.DERIVATIVE_COLUMNS),
          "t,x,y,vx,vy,ax,ay"),
         ("ROBOT_PARAMETER_NAMES_VALUES", ",".join(f.name for f in dataclasses.fields(parameters.RobotParameters)),
          "a1x,a1y,a2x,a2y,L1,L2,l1,l2,m_c,m_L1,m_L2,m_l1,m_l2,I_L1,I_L2,I_l1,I_l2,I_c,g"))
#: The robot's parameter sets as robot5r.c held them before, in field order.
ROBOT_SETS = (("ROBOT_REAL", parameters.REAL, (-0.5, 0.0, 0.5, 0.0, 0.5, 0.5, 1.0, 1.0, 0.5, 0.4239, 0.4239, 0.8477,
                                               0.8477, 8.800e-3, 8.800e-3, 7.070e-2, 7.070e-2, 8.3333e-4, 0.0)),
              ("ROBOT_IDENTIFIED", parameters.IDENTIFIED,
               (-0.4950, -0.005, 0.4950, -0.005, 0.495, 0.495, 0.995, 0.995, 0.6, 0.3239, 0.4239, 0.7477, 0.7477,
                8.800e-3, 8.800e-3, 7.770e-2, 7.770e-2, 8.3333e-4, 0.0)))


def _sample_messages():
    """Per message: its C macro, the C call's arguments and the Python's text of the same values."""
    for prefix, messages in MODULE_MESSAGES:
        for key, template in messages.items():
            _, fields = c_format(template)
            specs = {field: spec for _, field, spec, _ in string.Formatter().parse(template) if field}
            values = {f: SPECIFIED if specs[f] else SAMPLES[C_CONVERSIONS[f]] for f in fields}
            python = template.format(**{f: value for f, (_, value) in values.items()})
            yield f"{prefix}_MESSAGE_{key.upper()}", [values[f][0] for f in fields], python


def test_every_block_joins_the_messages_of_its_modules():
    assert [prefix for prefix, _ in MESSAGE_BLOCKS] == [prefix for prefix, _ in MODULE_MESSAGES] == list(BLOCK_SIZES)
    for prefix, messages in MODULE_MESSAGES:
        assert block_messages(prefix) == messages and len(messages) == BLOCK_SIZES[prefix], prefix
    assert sum(BLOCK_SIZES.values()) == 58


def test_two_modules_of_a_block_with_one_key_are_refused(monkeypatch):
    monkeypatch.setitem(fmu_ctc.MESSAGES, "gains", ctc.MESSAGES["gains"])
    with pytest.raises(BuildError, match="the CTC messages have the key.s. gains twice"):
        block_messages("CTC")


def test_the_generated_header_gives_the_c_the_pythons_codes_constants_and_messages(tmp_path):
    (tmp_path / HEADER_NAME).write_text(runtime_data_header())
    samples = list(_sample_messages())
    assert len(samples) == sum(len(messages) for _, messages in MODULE_MESSAGES) == 58
    body = [f'    printf("%s=%d\\n", "{name}", {name});' for name, _ in fault_codes()]
    body += ['    printf("OFF=%.17g\\n", FAULTS_OFF);']
    body += [f'    printf("%a\\n", {name});' for name, *_ in CONSTANTS]
    body += [f'    printf("%lld\\n", (long long){name});' for name, *_ in INTEGERS]
    listed = '    {{ static const char *const v[] = {}; for (size_t k = 0; k < sizeof v / sizeof *v; k++) ' \
             'printf("%s%s", k ? "," : "", v[k]); printf("\\n"); }}'
    body += [listed.format(name) if name.endswith("_VALUES") else f'    printf("%s\\n", {name});' for name, *_ in TEXTS]
    body += [f'    printf({macro}); printf("\\n");' if not args else
             f'    printf({macro}, {", ".join(args)}); printf("\\n");' for macro, args, _ in samples]
    (tmp_path / "driver.c").write_text(f'#include <stdio.h>\n#include "{HEADER_NAME}"\n\nint main(void)\n{{\n'
                                       + "\n".join(body) + "\n    return 0;\n}\n")
    binary = tmp_path / "driver"
    subprocess.run([compiler(), "-std=c11", "-Wall", "-Wextra", "-Wformat=2", "-Werror", "-I", str(tmp_path),
                    "-o", str(binary), str(tmp_path / "driver.c")], check=True)
    lines = subprocess.run([str(binary)], capture_output=True, text=True, check=True).stdout.splitlines()
    codes = {name: value for name, value in vars(monitor).items() if name.startswith("FAULT_") and type(value) is int}
    assert codes == {"FAULT_NONE": 0, "FAULT_INCONSISTENT": 1, "FAULT_NON_FINITE": 2, "FAULT_LOST": 3}
    assert lines[:len(codes)] == [f"{name}={value}" for name, value in sorted(codes.items(), key=lambda kv: kv[1])]
    assert float(lines[len(codes)].split("=")[1]) == sensor_faults.OFF
    constants = lines[len(codes) + 1:len(codes) + 1 + len(CONSTANTS)]
    for (name, python, old), c_hex in zip(CONSTANTS, constants, strict=True):  # the same double, bit for bit
        assert float.fromhex(c_hex) == python == old and float(python).hex() == old.hex(), name
    rest = lines[len(codes) + 1 + len(CONSTANTS):]
    integers, rest = rest[:len(INTEGERS)], rest[len(INTEGERS):]
    texts, messages = rest[:len(TEXTS)], rest[len(TEXTS):]
    assert integers == [str(python) for _, python, _ in INTEGERS] == [str(old) for *_, old in INTEGERS]
    assert texts == [python for _, python, _ in TEXTS] == [old for *_, old in TEXTS]
    assert messages == [python for *_, python in samples]


def test_robot5r_c_has_the_pythons_parameter_sets_bit_for_bit(tmp_path):
    for name in ("robot5r.c", "robot5r.h"):
        shutil.copy2(NATIVE_DIR / name, tmp_path / name)
    assert write_generated_headers(tmp_path) == [HEADER_NAME]
    names = [field.name for field in dataclasses.fields(parameters.RobotParameters)]
    body = ['    for (int k = 0; k < ROBOT_PARAMETER_COUNT; k++) printf("%s\\n", ROBOT_PARAMETER_NAMES[k]);']
    body += [f'    printf("%.17g\\n", {macro}.{field});' for macro, *_ in ROBOT_SETS for field in names]
    (tmp_path / "driver.c").write_text('#include <stdio.h>\n#include "robot5r.h"\n\nint main(void)\n{\n'
                                       + "\n".join(body) + "\n    return 0;\n}\n")
    binary = tmp_path / "driver"
    flags = [f for f in CFLAGS if f not in ("-shared", "-fvisibility=hidden")]
    subprocess.run([compiler(), *flags, "-I", str(tmp_path), "-o", str(binary), str(tmp_path / "driver.c"),
                    str(tmp_path / "robot5r.c"), "-lm"], check=True)
    lines = subprocess.run([str(binary)], capture_output=True, text=True, check=True).stdout.splitlines()
    assert lines[:len(names)] == names and len(lines) == len(names) * (1 + len(ROBOT_SETS))
    for k, (macro, python, before) in enumerate(ROBOT_SETS):  # %.17g reads back as the same double
        c_values = [float(text) for text in lines[len(names) * (k + 1):len(names) * (k + 2)]]
        assert c_values == [getattr(python, field) for field in names] == list(before), macro
        assert [v.hex() for v in c_values] == [float(getattr(python, field)).hex() for field in names], macro


def test_the_c_keeps_no_copy_of_the_generated_data():
    formats = [c_format(t)[0] for _, messages in MODULE_MESSAGES for t in messages.values()]
    constants = "|".join(name for name, *_ in (*CONSTANTS, *INTEGERS, *TEXTS, *ROBOT_SETS))
    copies = []
    for path in sorted(NATIVE_DIR.glob("*.[ch]")):
        text = path.read_text()
        literal = "".join(re.findall(r'"((?:[^"\\\n]|\\.)*)"', text))  # adjacent literals joined
        copies += [f"{path.name}: {fmt!r}" for fmt in formats if fmt[:40] in literal]
        if re.search(r"\bFAULT_(NONE|INCONSISTENT|NON_FINITE|LOST)\b\s*(=|,\s*FAULT_)", text) or \
                re.search(r"#define\s+(FAULTS_OFF|FAULT_\w+)\b", text):
            copies.append(f"{path.name}: defines a fault code or FAULTS_OFF")
        if re.search(rf"#define\s+({constants})\b", text) or \
                re.search(r"#define\s+(MAX_ROWS|MIN_ROWS|MAX_BYTES|COLUMNS_TEXT|SHOWN)\b", text):
            copies.append(f"{path.name}: defines a generated constant")
        if re.search(r"#define\s+(N_COLUMNS|N_REQUIRED)\s+\d", text):
            copies.append(f"{path.name}: counts the table's columns")
        if re.search(r"\b(ROBOT_REAL|ROBOT_IDENTIFIED|ROBOT_PARAMETER_NAMES\[\w*\])\s*=\s*\{", text) or \
                re.search(r'=\s*\{\s*"t",\s*"x"', text) or '"reference_table.csv"' in text:
            copies.append(f"{path.name}: lists a robot parameter set, the parameters' or the table's names, "
                          "or names the table's resource")
        if re.search(r"\b1e-0?9\b", text) and path.name in ("controller.c", "sensor_faults.c"):
            copies.append(f"{path.name}: a tolerance of the sample period, delay_samples, the hold or a fault")
    assert copies == []
    for header in ("monitor.h", "sensor_faults.h", "model.h", "sampling.h", "robot_plant.h", "robot5r.c",
                   "reference_table.c"):
        assert f'#include "{HEADER_NAME}"' in (NATIVE_DIR / header).read_text()


def test_the_sources_compile_with_the_header_the_builder_writes_and_not_without(tmp_path):
    own = ("monitor.c", "sensor_faults.c", "robot_plant.c", "robot5r.c", "reference_table.c")
    for name in (*own, "monitor.h", "sensor_faults.h", "robot_plant.h", "robot5r.h", "reference_table.h"):
        shutil.copy2(NATIVE_DIR / name, tmp_path / name)
    flags = [f for f in CFLAGS if f != "-shared"]

    def compiles() -> subprocess.CompletedProcess:
        return subprocess.run([compiler(), *flags, "-fsyntax-only", "-I", str(tmp_path),
                               *(str(tmp_path / name) for name in own)], capture_output=True, text=True)

    assert compiles().returncode != 0
    assert write_generated_headers(tmp_path) == [HEADER_NAME]
    assert (tmp_path / HEADER_NAME).read_text() == runtime_data_header()
    proc = compiles()
    assert proc.returncode == 0, proc.stderr
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy2(NATIVE_DIR / "robot5r.h", other / "robot5r.h")
    assert write_generated_headers(other) == [] and not (other / HEADER_NAME).exists()


def test_a_message_field_without_a_c_conversion_is_refused_and_percent_is_escaped():
    assert c_format("{joint} at 100% of {value}") == ("%d at 100%% of %g", ["joint", "value"])
    assert c_format("{t:.9g} s, {value:g}") == ("%.9g s, %g", ["t", "value"])
    for bad in ("{value:.3f} rad", "{value!r} rad", "{unknown} rad", "{} rad", "{joint:g}", "{value:>9g}"):
        with pytest.raises(BuildError, match="has no C conversion"):
            c_format(bad)
