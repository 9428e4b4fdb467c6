"""The native Reference with a table: the same trajectory and the same messages as the Python.

``reference_table.c`` is compiled with a small driver (with the builder's flags and the
``runtime_data.h`` it writes, and again under AddressSanitizer and UndefinedBehaviorSanitizer):
on every bad table of tests/fmus/test_reference_table.py, and a few of bytes that are not UTF-8,
it gives the Python's message, character for character; on good tables it samples the Python's values
bit for bit. The native Reference FMU that carries a table (with_resource_files) equals the
pythonfmu one over a run, bit for bit, in fmpy and in a C host without Python (also built
from its sources under the sanitizers), keeps its FMU state, and a bad table fails
fmi2EnterInitializationMode with fmi2Error and the Python's message.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from fmus.builder.native_data import write_generated_headers
from fmus.builder.native_fmu import CFLAGS, NATIVE_DIR, compiler
from fmus.runtime.reference import preview_names
from fmus.runtime.reference_table import (
    REFERENCE_TABLE_RESOURCE,
    ReferenceTableError,
    TableReference,
    read_reference_table,
)
from orchestrator.fmu import FMUError
from orchestrator.fmu_resources import with_resource_files
from tests.conftest import fmu_instance
from tests.fmus.test_reference_table import BAD_TABLES, DERIVATIVE_TABLE, SPLINE_TABLE
from tests.native.test_c_host import SANITIZER_ENV, SANITIZERS, Unpacked, assert_clean, compile_host, parse, run_host
from tests.native.test_differential import outputs_of, replay

TS = 0.01

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "reference_table.h"

/* driver TABLE [T...]: "status|message" on the first line, then the sample at each T */
int main(int argc, char **argv)
{
    ReferenceTable table;
    char error[2048];
    int status = reference_table_read(argv[1], &table, error, sizeof error);
    printf("%d|%s\n", status, status == REFERENCE_TABLE_INVALID ? error : "");
    for (int k = 2; k < argc && status == REFERENCE_TABLE_READ; k++) {
        double out[6];
        reference_table_sample(&table, strtod(argv[k], NULL), out);
        printf("%.17g %.17g %.17g %.17g %.17g %.17g\n", out[0], out[1], out[2], out[3], out[4], out[5]);
    }
    reference_table_free(&table);
    return 0;
}
"""

#: Tables of bytes: invalid UTF-8 in a quoted field (replaced as Python's decoder does), a long
#: non-ASCII field, a byte-order mark and CRLF lines.
BYTE_TABLES = [
    b"t,x,y\n0,0,0\n1,\xff\xfe1,0\n2,0,0\n",
    b"t,x,y\n0,0,0\n1,\xe2\x82,0\n2,0,0\n",
    b"t,x,y\n0,0,0\n1,\xe0\x80\xf0\x9f\x98\x80\xf4\x90\x80\x80\xed\xa0\x80,0\n",
    b"t,x,y\n0,0,0\n1," + "\u00e9".encode() * 40 + b",0\n",
    b"t,x,y\n0,0,0\n1," + "\u00e9".encode() * 32 + b",0\n",
    b"t,x,y\n0,0,0\n1,\xf0\x9f\x98\x80" * 1 + b"x" * 31 + b"\xc3,0\n",
    b"\xef\xbb\xbft,x,y\r\n0,0,0\r\n0,1,1\r\n",
    b"\xef\xbb\xbf\xef\xbb\xbft,x,y\n",
    b"t,x,y,\xc3\xa9\xc3\n",
]


def compile_driver(folder: Path, flags: tuple[str, ...] = ()) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "driver.c").write_text(DRIVER)
    shutil.copy2(NATIVE_DIR / "reference_table.c", folder / "reference_table.c")
    assert write_generated_headers(folder) == ["runtime_data.h"]  # its limits and messages, from the Python
    binary = folder / "driver"
    cflags = [f for f in CFLAGS if f not in ("-shared", "-fvisibility=hidden")]
    subprocess.run([compiler(), *cflags, *flags, "-I", str(folder), "-I", str(NATIVE_DIR), "-o", str(binary),
                    str(folder / "driver.c"), str(folder / "reference_table.c"), "-lm"], check=True)
    return binary


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Path:
    return compile_driver(tmp_path_factory.mktemp("table_driver"))


@pytest.fixture(scope="module")
def sanitized_driver(tmp_path_factory) -> Path:
    return compile_driver(tmp_path_factory.mktemp("table_driver_asan"), SANITIZERS)


def c_read(driver: Path, path: Path, times=(), env: dict | None = None) -> tuple[int, str, np.ndarray]:
    proc = subprocess.run([str(driver), str(path), *map(repr, times)], capture_output=True, timeout=60,
                          env=dict(env or {}))
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")[-3000:]
    assert b"Sanitizer" not in proc.stderr and b"runtime error" not in proc.stderr, proc.stderr[-3000:]
    head, _, rest = proc.stdout.decode("utf-8").partition("\n")
    status, _, message = head.partition("|")
    return int(status), message, parse(rest) if rest.strip() else np.zeros((0, 6))


def python_message(path: Path) -> str:
    with pytest.raises(ReferenceTableError) as info:
        read_reference_table(path)
    return str(info.value)


CASES = [text.encode("utf-8") for _, text, _ in BAD_TABLES] + BYTE_TABLES


@pytest.mark.parametrize("flavour", ["plain", "sanitized"])
def test_the_c_parser_gives_the_pythons_messages(driver, sanitized_driver, tmp_path, flavour):
    binary, env = (driver, None) if flavour == "plain" else (sanitized_driver, SANITIZER_ENV)
    compared = 0
    for k, data in enumerate(CASES):
        path = tmp_path / f"bad {k}.csv"
        path.write_bytes(data)
        try:
            read_reference_table(path)
        except ReferenceTableError as exc:
            status, message, _ = c_read(binary, path, env=env)
            assert (status, message) == (-1, str(exc)), data
            compared += 1
        else:
            assert c_read(binary, path, env=env)[0] == 0, data
    assert compared >= len(BAD_TABLES) + len(BYTE_TABLES) - 2
    for missing in (tmp_path / "missing.csv", tmp_path / "no folder" / "x.csv"):
        assert c_read(binary, missing, env=env)[:2] == (1, "")  # REFERENCE_TABLE_ABSENT: the sinusoid
    assert c_read(binary, tmp_path, env=env)[:2] == (-1, python_message(tmp_path))  # a folder: cannot be read


@pytest.mark.parametrize("text", [SPLINE_TABLE, DERIVATIVE_TABLE, "t,x,y\n0,0,0\n1e-3,1e-4,-2e-4\n5,0.3,0.1\n"],
                         ids=["spline", "derivatives", "three rows"])
def test_the_c_samples_equal_the_pythons_bit_for_bit(driver, sanitized_driver, tmp_path, text):
    path = tmp_path / "table.csv"
    path.write_text(text)
    reference = TableReference(read_reference_table(path))
    span = reference.t_end - reference.t_start
    times = [reference.t_start - 1.0, *reference.table.t, reference.t_end + 0.5, math.nextafter(reference.t_end, 9.0),
             *np.linspace(reference.t_start, reference.t_end, 173).tolist(),
             *(reference.t_start + span * np.random.default_rng(3).random(100)).tolist()]
    expected = np.array([reference.sample(t) for t in times])
    for binary, env in ((driver, None), (sanitized_driver, SANITIZER_ENV)):
        status, _, got = c_read(binary, path, times, env)
        assert status == 0
        np.testing.assert_array_equal(got, expected)


# ---- the native Reference FMU ------------------------------------------------------------


def table_copies(project_fmus: Path, native_fmus: Path, text: str, tmp_path: Path) -> tuple[Path, Path]:
    """The pythonfmu and the native Reference FMU, each carrying ``text`` as its table."""
    table = tmp_path / "table.csv"
    table.write_text(text)
    return tuple(with_resource_files(folder / "Reference.fmu", {REFERENCE_TABLE_RESOURCE: table}, tmp_path / kind)
                 for folder, kind in ((project_fmus, "python"), (native_fmus, "native")))


@pytest.mark.parametrize("text, parameters", [
    (SPLINE_TABLE, {"preview_step": 0.01}),
    (DERIVATIVE_TABLE, {"preview_step": 0.003, "preview_lead": 0.013, "ramp_time": -1.0}),  # the sinusoid's: ignored
], ids=["spline", "derivatives"])
def test_the_native_reference_with_a_table_equals_the_pythonfmu_one_bit_for_bit(project_fmus, native_fmus, tmp_path,
                                                                               text, parameters):
    python_fmu, native_fmu = table_copies(project_fmus, native_fmus, text, tmp_path)
    python = replay(python_fmu.parent, python_fmu.stem, tmp_path, parameters, {}, "python")
    native = replay(native_fmu.parent, native_fmu.stem, tmp_path, parameters, {}, "native")
    names = outputs_of(native_fmu)
    assert names == outputs_of(python_fmu) and names[-1] == "table_rows"
    assert np.all(python[:, names.index("table_rows")] == TableReference(
        read_reference_table(tmp_path / "table.csv")).rows)
    assert np.ptp(python[:, 0]) > 0.05 and np.all(python[:, -1] == -1)  # it moved; no failed step
    np.testing.assert_array_equal(native, python)


def test_the_native_reference_without_a_table_says_table_rows_0(native_fmus, tmp_path):
    with fmu_instance(native_fmus, "Reference", tmp_path) as inst:
        assert inst.get_integer(["table_rows"]) == [0]


def test_the_native_fmu_state_with_a_table_round_trips(project_fmus, native_fmus, tmp_path):
    from tests.export.test_fmu_state import slave

    _, fmu = table_copies(project_fmus, native_fmus, SPLINE_TABLE, tmp_path)
    with slave(fmu, "native_a") as (s, _, variables):
        reals = [variables[n].valueReference for n in preview_names()]

        def step(k):
            s.doStep(k * TS, TS)
            return tuple(s.getReal(reals)) + tuple(s.getInteger([variables["table_rows"].valueReference]))
        for k in range(30):
            step(k)
        state = s.getFMUstate()
        first = [step(k) for k in range(30, 70)]
        s.setFMUstate(state)
        again = [step(k) for k in range(30, 70)]
        blob = bytes(s.serializeFMUstate(state))
        s.freeFMUstate(state)
    assert again == first and len(set(first)) > 1 and first[0][-1] == 5
    with slave(fmu, "native_b", {"preview_step": 0.02}) as (s, _, variables):
        restored = s.deSerializeFMUstate(blob)
        s.setFMUstate(restored)
        s.freeFMUstate(restored)
        assert [step(k) for k in range(30, 70)] == first


@pytest.mark.parametrize("index", [0, 2, 7, 10, 19], ids=["time", "nan", "few rows", "missing column", "derivatives"])
def test_a_bad_table_fails_the_native_initialisation_with_the_pythons_message(project_fmus, native_fmus, tmp_path,
                                                                            index):
    _, text, problem = BAD_TABLES[index]
    python_fmu, native_fmu = table_copies(project_fmus, native_fmus, text, tmp_path)
    logged = {}
    for kind, fmu in (("python", python_fmu), ("native", native_fmu)):
        with pytest.raises(FMUError) as info:
            with fmu_instance(fmu.parent, fmu.stem, tmp_path, name=kind):
                pass
        assert info.value.function == "fmi2EnterInitializationMode" and info.value.status == 3
        (logged[kind],) = [m for m in info.value.messages if m.startswith("[ERROR]")]
        assert logged[kind].endswith(f"{REFERENCE_TABLE_RESOURCE}: {problem}"), logged[kind]
    # the same table message after the path (the Python's line names the FMI call too)
    tail = {kind: line.partition("reference table ")[2].rpartition(f"{REFERENCE_TABLE_RESOURCE}: ")[2]
            for kind, line in logged.items()}
    assert tail["python"] == tail["native"] == problem


# ---- in a C host without Python, built from its sources under the sanitizers -----------------


@pytest.fixture(scope="module")
def sanitized_host(tmp_path_factory) -> Path:
    return compile_host(tmp_path_factory.mktemp("table_asan_host") / "fmi2_host", SANITIZERS)


def test_the_reference_with_a_table_built_from_its_sources_runs_cleanly_under_sanitizers(
        project_fmus, native_fmus, sanitized_host, tmp_path):
    python_fmu, native_fmu = table_copies(project_fmus, native_fmus, SPLINE_TABLE, tmp_path)
    fmu = Unpacked(native_fmu, tmp_path / "unpacked")
    fmu.rebuild_from_sources(SANITIZERS)
    names = [n for n in outputs_of(native_fmu) if fmu.types[n] == "Real"]
    proc = run_host(fmu.command(sanitized_host, {"preview_step": 0.01}, [], names, steps=260), None, SANITIZER_ENV)
    assert_clean(proc)
    python = replay(python_fmu.parent, python_fmu.stem, tmp_path, {"preview_step": 0.01}, {}, "python")
    np.testing.assert_array_equal(parse(proc.stdout), python[:261, :len(names)])
    # a bad table: fmi2EnterInitializationMode returns fmi2Error with the message, and nothing leaks
    (tmp_path / "table.csv").write_text(BAD_TABLES[0][1])
    bad = with_resource_files(native_fmus / "Reference.fmu", {REFERENCE_TABLE_RESOURCE: tmp_path / "table.csv"},
                              tmp_path / "bad")
    bad_fmu = Unpacked(bad, tmp_path / "bad_unpacked")
    bad_fmu.rebuild_from_sources(SANITIZERS)
    proc = run_host(bad_fmu.command(sanitized_host, {}, [], names[:1], steps=3), None, SANITIZER_ENV)
    assert_clean(proc, status=2)
    assert "fmi2EnterInitializationMode returned status 3" in proc.stderr
    assert BAD_TABLES[0][2] in proc.stderr
