"""The tabulated reference: the table's checks, the interpolation, and the Reference FMU with a table.

The table file's problems are one line naming the file and the row; the quintic Hermite
segments give continuous position, velocity and acceleration, pass through the knots and
use the table's derivative columns there; outside the table the reference rests. A
pythonfmu Reference FMU that carries a table (orchestrator.fmu_resources.with_resource_files),
driven through fmpy, publishes TableReference's preview at every step bit for bit, tells
``table_rows`` and keeps its FMU state; a bad table fails the initialisation with an FMI
error, never a crash.
"""

from __future__ import annotations

import contextlib
import math
import zipfile
from pathlib import Path

import numpy as np
import pytest

from fmus.runtime.reference import preview_names
from fmus.runtime.reference_table import (
    MAX_ROWS,
    REFERENCE_TABLE_RESOURCE,
    ReferenceTableError,
    TableReference,
    clamped_spline,
    end_slopes,
    parse_reference_table,
    quintic_segment,
    read_reference_table,
)
from orchestrator.errors import OrchestratorError
from orchestrator.fmu import FMUError
from orchestrator.fmu_resources import FmuResourceError, with_resource_files
from tests.conftest import fmu_instance

TS = 0.01
COLUMNS_TEXT = "the columns are t, x, y and optionally vx, vy, ax, ay"

#: A table without derivative columns, non-uniform times, comments and blanks (file rows 1..8).
SPLINE_TABLE = """# a path through the workspace
t, x, y

0.0, 0.00, 0.95
0.35, 0.06, 0.99
0.9, 0.02, 0.90
1.3, -0.07, 0.93
2.0, 0.00, 0.95
"""

#: A table with derivative columns (the knots' velocities and accelerations).
DERIVATIVE_TABLE = """t,x,y,vx,vy,ax,ay
0.0,0.0,0.95,0.0,0.0,0.0,0.0
0.4,0.03,0.97,0.12,0.05,0.4,-0.3
1.0,0.08,0.93,-0.05,-0.1,-0.6,0.2
1.5,0.02,0.95,0.0,0.0,0.0,0.0
"""

#: (name, table text, the message after "reference table <path>: ").
BAD_TABLES = [
    ("time not increasing", "t,x,y\n0,0,0\n1,0,0\n1.0,0,0\n", 'row 4: time "1.0" is not after the previous row\'s "1"'),
    ("time decreasing", "t,x,y\n0,0,0\n# note\n\n2,0,0\n1,0,0\n",
     'row 6: time "1" is not after the previous row\'s "2"'),
    ("knots too close", "t,x,y\n0,0,0.95\n1e-300,0.1,0.95\n1,0,0.95\n",  # a ZeroDivisionError, once
     'row 3: time "1e-300" is less than 1e-09 s after the previous row\'s "0"'),
    ("nan", "t,x,y\n0,0,0\n1,nan,0\n2,0,0\n", 'row 3: column x: "nan" is not a finite decimal number'),
    ("overflow", "t,x,y\n0,0,0\n1,0,1e999\n2,0,0\n", 'row 3: column y: "1e999" is not a finite decimal number'),
    ("empty value", "t,x,y\n0,0,0\n1,,0\n2,0,0\n", 'row 3: column x: "" is not a finite decimal number'),
    ("not a number", "t,x,y\n0,0,0\n1,0x1,0\n2,0,0\n", 'row 3: column x: "0x1" is not a finite decimal number'),
    ("long field", "t,x,y\n0,0,0\n1," + "9" * 40 + "z,0\n",
     'row 3: column x: "' + "9" * 32 + '..." is not a finite decimal number'),
    ("too few rows", "t,x,y\n0,0,0\n1,0,0\n", "has 2 data rows; at least 3 are needed"),
    ("only a header", "t,x,y\n", "has 0 data rows; at least 3 are needed"),
    ("empty", "", f"has no header row ({COLUMNS_TEXT})"),
    ("missing column", "t,x\n0,0\n1,0\n2,0\n", "row 1: missing the column y"),
    ("missing columns", "# t is time\nt\n0\n1\n2\n", "row 2: missing the columns x, y"),
    ("wrong field count", "t,x,y\n0,0,0\n1,0\n2,0,0\n", "row 3: has 2 fields; the header has 3"),
    ("extra field", "t,x,y\n0,0,0\n1,0,0,5\n2,0,0\n", "row 3: has 4 fields; the header has 3"),
    ("unknown column", "t,x,y,z\n", f'row 1: unknown column "z" ({COLUMNS_TEXT})'),
    ("case matters", "T,x,y\n", f'row 1: unknown column "T" ({COLUMNS_TEXT})'),
    ("trailing comma", "t,x,y,\n", f'row 1: unknown column "" ({COLUMNS_TEXT})'),
    ("unknown non-ASCII column", "t,x,y,\u00e9\u00e8\n", f'row 1: unknown column "\u00e9\u00e8" ({COLUMNS_TEXT})'),
    ("duplicate column", "t,x,y,x\n", 'row 1: column "x" appears twice'),
    ("derivatives incomplete", "t,x,y,vx,vy\n0,0,0,0,0\n",
     "row 1: the derivative columns vx, vy, ax, ay come all four or none: missing ax, ay"),
    ("one derivative", "t,ay,x,y\n", "row 1: the derivative columns vx, vy, ax, ay come all four or none: "
                                     "missing vx, vy, ax"),
    ("NUL", "t,x,y\n0,0,0\x00\n", "contains a NUL character"),
]


def write(tmp_path: Path, text: str | bytes, name: str = "table.csv") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode("utf-8") if isinstance(text, str) else text)
    return path


# ---- the table's checks ------------------------------------------------------------------


@pytest.mark.parametrize("case, text, problem", BAD_TABLES, ids=[c[0] for c in BAD_TABLES])
def test_a_bad_table_is_one_line_naming_file_and_row(tmp_path, case, text, problem):
    path = write(tmp_path, text)
    with pytest.raises(ReferenceTableError) as info:
        read_reference_table(path)
    message = str(info.value)
    assert message == f"reference table {path}: {problem}"
    assert "\n" not in message


def test_too_many_rows_is_refused_at_the_first_row_past_the_limit():
    text = "t,x,y\n" + "".join(f"{k},0,0\n" for k in range(MAX_ROWS + 1))
    with pytest.raises(ReferenceTableError, match=rf"^reference table big: row {MAX_ROWS + 2}: more than "):
        parse_reference_table(text, "big")


def test_an_unreadable_table_is_one_line(tmp_path):
    with pytest.raises(ReferenceTableError, match=r"^reference table .*missing\.csv: cannot be read$"):
        read_reference_table(tmp_path / "missing.csv")
    with pytest.raises(ReferenceTableError, match=r": cannot be read$"):
        read_reference_table(tmp_path)  # a folder


def test_the_format_accepts_blanks_comments_bom_crlf_and_any_column_order(tmp_path):
    text = "\ufeff# comment\r\n  y ,\tt, x\r\n\r\n 0.95, 0 ,0\r\n   # another\r\n.97,+.5e0,5E-2\r\n0.9,1.,-3e-2\r\n"
    table = read_reference_table(write(tmp_path, text))
    assert table.rows == 3 and not table.has_derivatives
    assert table.t == (0.0, 0.5, 1.0) and table.x == (0.0, 0.05, -0.03) and table.y == (0.95, 0.97, 0.9)
    assert table.name == str(tmp_path / "table.csv")


# ---- interpolation -------------------------------------------------------------------------


@pytest.fixture
def spline_reference() -> TableReference:
    return TableReference(parse_reference_table(SPLINE_TABLE, "spline"))


def test_the_spline_passes_through_the_knots(spline_reference):
    table = spline_reference.table
    for k, t in enumerate(table.t[:-1]):
        x, y, *_ = spline_reference.sample(t)
        assert (x, y) == (table.x[k], table.y[k])  # exactly: tau = 0 on the knot's segment
    x, y, *_ = spline_reference.sample(table.t[-1])
    assert x == pytest.approx(table.x[-1], abs=1e-14) and y == pytest.approx(table.y[-1], abs=1e-14)


def test_position_velocity_and_acceleration_are_continuous_across_the_knots(spline_reference):
    ref, table = spline_reference, spline_reference.table
    for k in range(1, table.rows - 1):
        t = table.t[k]
        on = np.array(ref.sample(t))
        # the left limit: the previous segment's end, exactly (p, v, a of both axes)
        h = t - table.t[k - 1]
        left = [quintic_segment(h, h, p[k - 1], v[k - 1], a[k - 1], p[k], v[k], a[k])
                for p, v, a in ((table.x, ref._v[0], ref._a[0]), (table.y, ref._v[1], ref._a[1]))]
        left = np.array([left[0][0], left[1][0], left[0][1], left[1][1], left[0][2], left[1][2]])
        np.testing.assert_allclose(left, on, rtol=0, atol=1e-12)
        # and numerically: just before and just after the knot
        for eps in (1e-6, 1e-7):
            before, after = np.array(ref.sample(t - eps)), np.array(ref.sample(t + eps))
            np.testing.assert_allclose(before, on, rtol=0, atol=200 * eps)
            np.testing.assert_allclose(after, on, rtol=0, atol=200 * eps)
            assert np.max(np.abs(after - before)) < 400 * eps


def test_the_knot_derivatives_are_the_clamped_cubic_spline(spline_reference):
    from scipy.interpolate import CubicSpline

    table = spline_reference.table
    for axis, p in enumerate((table.x, table.y)):
        start, end = end_slopes(table.t, p)
        spline = CubicSpline(table.t, p, bc_type=((1, start), (1, end)))
        np.testing.assert_allclose(spline_reference._v[axis], spline(table.t, 1), rtol=0, atol=1e-12)
        np.testing.assert_allclose(spline_reference._a[axis], spline(table.t, 2), rtol=0, atol=1e-10)
        # the end slopes are those of the parabolas through the first and the last three knots
        first, last = np.polyfit(table.t[:3], p[:3], 2), np.polyfit(table.t[-3:], p[-3:], 2)
        assert start == pytest.approx(np.polyval(np.polyder(first), table.t[0]), abs=1e-12)
        assert end == pytest.approx(np.polyval(np.polyder(last), table.t[-1]), abs=1e-12)


def test_the_derivative_columns_are_used_exactly_at_the_knots():
    ref = TableReference(parse_reference_table(DERIVATIVE_TABLE, "derivatives"))
    table = ref.table
    for k, t in enumerate(table.t[:-1]):
        assert ref.sample(t) == (table.x[k], table.y[k], table.vx[k], table.vy[k], table.ax[k], table.ay[k])
    np.testing.assert_allclose(ref.sample(table.t[-1]), [table.x[-1], table.y[-1], 0, 0, 0, 0], atol=1e-13)


def test_a_quintic_polynomial_with_its_derivatives_is_reproduced():
    c = np.array([0.02, -0.05, 0.3, 0.1, -0.4, 0.95])  # highest power first
    t = np.array([0.0, 0.3, 0.55, 1.1, 1.6])
    d1, d2 = np.polyder(c), np.polyder(c, 2)
    rows = [",".join(repr(float(v)) for v in (ti, np.polyval(c, ti), 0.9, np.polyval(d1, ti), 0.0,
                                              np.polyval(d2, ti), 0.0)) for ti in t]
    ref = TableReference(parse_reference_table("t,x,y,vx,vy,ax,ay\n" + "\n".join(rows), "quintic"))
    for s in np.linspace(0.0, 1.6, 57):
        x, _, vx, _, ax, _ = ref.sample(float(s))
        assert (x, vx, ax) == pytest.approx((np.polyval(c, s), np.polyval(d1, s), np.polyval(d2, s)), abs=1e-12)


def test_outside_the_table_the_reference_rests(spline_reference):
    table = spline_reference.table
    for t in (-5.0, -1e-9, math.nextafter(table.t[0], -math.inf)):
        assert spline_reference.sample(t) == (table.x[0], table.y[0], 0.0, 0.0, 0.0, 0.0)
    for t in (math.nextafter(table.t[-1], math.inf), 2.5, 1e6):
        assert spline_reference.sample(t) == (table.x[-1], table.y[-1], 0.0, 0.0, 0.0, 0.0)
    preview = spline_reference.preview(1.995, 0.01, 3)  # x_ref_0..3: the last three held
    assert preview[1:4] == [table.x[-1]] * 3 and preview[4 * 2 + 1:4 * 3] == [0.0] * 3


def test_clamped_spline_of_a_straight_line_is_exact():
    t = [0.0, 0.5, 1.25, 2.0]
    v, a = clamped_spline(t, [1.0 + 0.5 * s for s in t], 0.5, 0.5)
    np.testing.assert_allclose(v, 0.5, atol=1e-15)
    np.testing.assert_allclose(a, 0.0, atol=1e-14)


# ---- with_resource_files ------------------------------------------------------------------


def make_fmu(tmp_path: Path, entries: dict[str, bytes]) -> Path:
    fmu = tmp_path / "Model.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    return fmu


def test_with_resource_files_adds_and_replaces_and_keys_the_name_by_content(tmp_path):
    fmu = make_fmu(tmp_path, {"modelDescription.xml": b"<x/>", "resources/old.txt": b"old",
                              f"resources/{REFERENCE_TABLE_RESOURCE}": b"before"})
    table = write(tmp_path, "t,x,y\n")
    out = tmp_path / "copies"
    copy = with_resource_files(fmu, {REFERENCE_TABLE_RESOURCE: table, "more.bin": write(tmp_path, b"\x00\x01", "m")},
                               out)
    assert copy.parent == out and copy.name.startswith("Model-") and copy.suffix == ".fmu"
    assert len(copy.stem.rpartition("-")[2]) == 12
    with zipfile.ZipFile(copy) as archive:
        names = archive.namelist()
        assert archive.read(f"resources/{REFERENCE_TABLE_RESOURCE}") == b"t,x,y\n"
        assert archive.read("resources/more.bin") == b"\x00\x01" and archive.read("resources/old.txt") == b"old"
        assert archive.read("modelDescription.xml") == b"<x/>"
    assert names.count(f"resources/{REFERENCE_TABLE_RESOURCE}") == 1
    assert [p.name for p in out.iterdir()] == [copy.name]  # nothing half-written left
    # the same content: the same file, reused; other content: another name
    mtime = copy.stat().st_mtime_ns
    assert with_resource_files(fmu, {"more.bin": tmp_path / "m", REFERENCE_TABLE_RESOURCE: table}, out) == copy
    assert copy.stat().st_mtime_ns == mtime
    table.write_text("t,x,y\n0,0,0\n")
    other = with_resource_files(fmu, {REFERENCE_TABLE_RESOURCE: table, "more.bin": tmp_path / "m"}, out)
    assert other != copy and other.is_file()
    assert with_resource_files(fmu, {"renamed.csv": table, "more.bin": tmp_path / "m"}, out) not in (copy, other)


@pytest.mark.parametrize("name", ["", ".", "..", "a/b.csv", "../x.csv", "/abs.csv", "a\\b.csv", " x.csv", "x\n"])
def test_with_resource_files_refuses_a_name_that_is_not_a_plain_file_name(tmp_path, name):
    fmu = make_fmu(tmp_path, {"modelDescription.xml": b"<x/>"})
    with pytest.raises(FmuResourceError) as info:
        with_resource_files(fmu, {name: write(tmp_path, "t,x,y\n")}, tmp_path / "out")
    assert isinstance(info.value, OrchestratorError) and "\n" not in str(info.value)
    assert "not a plain file name" in str(info.value)
    assert not (tmp_path / "out").exists()


def test_with_resource_files_errors_are_one_line(tmp_path):
    fmu = make_fmu(tmp_path, {"modelDescription.xml": b"<x/>"})
    table = write(tmp_path, "t,x,y\n")
    cases = [(fmu, {"t.csv": tmp_path / "nothing.csv"}, "cannot be read"),
             (tmp_path / "no.fmu", {"t.csv": table}, "cannot be read"),
             (write(tmp_path, b"not a zip", "bad.fmu"), {"t.csv": table}, "not a readable zip archive"),
             (fmu, {}, "no resource files")]
    for source, files, words in cases:
        with pytest.raises(FmuResourceError) as info:
            with_resource_files(source, files, tmp_path / "out")
        assert words in str(info.value) and "\n" not in str(info.value), str(info.value)


# ---- the pythonfmu Reference FMU with a table ---------------------------------------------


def table_fmu(fmu_dir: Path, text: str, tmp_path: Path, name: str = "table.csv") -> Path:
    """The Reference FMU of ``fmu_dir`` carrying ``text`` as its table."""
    return with_resource_files(fmu_dir / "Reference.fmu", {REFERENCE_TABLE_RESOURCE: write(tmp_path, text, name)},
                               tmp_path / "tables")


@contextlib.contextmanager
def reference_instance(fmu: Path, tmp_path: Path, parameters: dict | None = None, name: str = "reference"):
    with fmu_instance(fmu.parent, fmu.stem, tmp_path, parameters, name=name) as inst:
        yield inst


def run(inst, steps: int, step: float = TS) -> np.ndarray:
    """The preview after initialisation and after every step."""
    names = preview_names()
    rows = [inst.get_real(names)]
    for k in range(steps):
        inst.do_step(k * step, step)
        rows.append(inst.get_real(names))
    return np.array(rows)


@pytest.mark.parametrize("text, parameters", [
    (SPLINE_TABLE, {"preview_step": 0.01}),
    (DERIVATIVE_TABLE, {"preview_step": 0.004, "preview_lead": 0.002, "amplitude_x": math.inf}),  # ignored
])
def test_the_fmu_with_a_table_publishes_the_tables_preview_bit_for_bit(project_fmus, tmp_path, text, parameters):
    fmu = table_fmu(project_fmus, text, tmp_path)
    reference = TableReference(parse_reference_table(text, "expected"))
    step, lead = parameters["preview_step"], parameters.get("preview_lead", 0.0)
    with reference_instance(fmu, tmp_path, parameters) as inst:
        assert inst.get_integer(["table_rows"]) == [reference.rows]
        got = run(inst, 250)
        assert inst.get_real(["preview_time"]) == [249 * TS + lead]
    expected = np.array([reference.preview(0.0 + lead, step)]
                        + [reference.preview(k * TS + lead, step) for k in range(250)])
    np.testing.assert_array_equal(got, expected)
    assert np.ptp(got[:, 0]) > 0.05  # it moved, then rested at the last row
    assert got[-1, 0] == reference.table.x[-1]


def test_without_a_table_the_fmu_is_the_sinusoid_and_says_table_rows_0(project_fmus, tmp_path):
    from fmus.runtime.reference import SinusoidalReference

    with reference_instance(project_fmus / "Reference.fmu", tmp_path, {"ramp_time": 0.3}) as inst:
        assert inst.get_integer(["table_rows"]) == [0]
        got = run(inst, 20)
    sinusoid = SinusoidalReference(ramp_time=0.3)
    np.testing.assert_array_equal(got[1:], [sinusoid.preview(k * TS, TS) for k in range(20)])


def test_the_fmu_state_of_a_table_reference_round_trips(project_fmus, tmp_path):
    from tests.export.test_fmu_state import slave

    fmu = table_fmu(project_fmus, SPLINE_TABLE, tmp_path)
    with slave(fmu, "table_a") as (s, md, variables):
        reals = [variables[n].valueReference for n in preview_names()]
        rows_vr = [variables["table_rows"].valueReference]

        def step(k):
            s.doStep(k * TS, TS)
            return tuple(s.getReal(reals)) + tuple(s.getInteger(rows_vr))
        for k in range(30):
            step(k)
        state = s.getFMUstate()
        first = [step(k) for k in range(30, 70)]
        s.setFMUstate(state)
        again = [step(k) for k in range(30, 70)]
        blob = bytes(s.serializeFMUstate(state))
        s.freeFMUstate(state)
    assert again == first and len(set(first)) > 1 and first[0][-1] == 5
    with slave(fmu, "table_b", {"preview_step": 0.02}) as (s, _, variables):
        restored = s.deSerializeFMUstate(blob)
        s.setFMUstate(restored)
        s.freeFMUstate(restored)
        fresh = [step(k) for k in range(30, 70)]
    assert fresh == first


def test_a_state_of_the_sinusoid_is_refused_by_a_table_reference(project_fmus, tmp_path):
    from fmpy.fmi1 import FMICallException

    from tests.export.test_fmu_state import slave

    with slave(project_fmus / "Reference.fmu", "sinusoid") as (s, _, _):
        s.doStep(0.0, TS)
        state = s.getFMUstate()
        blob = bytes(s.serializeFMUstate(state))
        s.freeFMUstate(state)
    with slave(table_fmu(project_fmus, SPLINE_TABLE, tmp_path), "table") as (s, _, variables):
        restored = s.deSerializeFMUstate(blob)
        with contextlib.suppress(FMICallException):  # pythonfmu logs the error; its status may say OK
            s.setFMUstate(restored)
        s.freeFMUstate(restored)
        with pytest.raises(FMICallException):  # the instance failed: it refuses to step
            s.doStep(TS, TS)


@pytest.mark.parametrize("case, text, problem", [BAD_TABLES[0], BAD_TABLES[2], BAD_TABLES[7], BAD_TABLES[19]],
                         ids=["time", "nan", "few rows", "derivatives"])
def test_a_bad_table_fails_the_initialisation_with_an_fmi_error(project_fmus, tmp_path, case, text, problem):
    fmu = table_fmu(project_fmus, text, tmp_path)
    with pytest.raises(FMUError) as info:
        with reference_instance(fmu, tmp_path):
            pass
    error = info.value
    assert error.function == "fmi2EnterInitializationMode" and error.status >= 3
    (logged,) = [m for m in error.messages if m.startswith("[ERROR]")]
    assert logged.endswith(f"{REFERENCE_TABLE_RESOURCE}: {problem}") and logged.count("reference table ") == 1
