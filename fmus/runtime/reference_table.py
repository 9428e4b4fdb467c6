"""Reference trajectory from a table: a CSV of knots, interpolated with continuous p, v and a.

The table (:func:`read_reference_table`) gives the TCP position ``t, x, y`` at strictly
increasing times, optionally with the knots' velocity and acceleration ``vx, vy, ax, ay``.

Interpolation. Between knots ``i`` and ``i + 1`` the reference is the quintic Hermite
segment that matches position, velocity and acceleration at both knots, so all three are
continuous across knots. The knots' derivatives are the table's ``vx, vy, ax, ay`` columns
when it has them; otherwise those of the clamped cubic spline through the positions (per
axis), whose end velocities are the second-order one-sided finite differences of the first
three and the last three rows (the non-uniform formula), its tridiagonal system solved by
the Thomas algorithm. A time ``t_i <= t < t_{i+1}`` is in segment ``i`` (binary search;
``t_end`` in the last one). Outside ``[t_start, t_end]`` the reference holds the first (or
last) row's position with zero velocity and acceleration.

Everything is plain Python floats, operation by operation as the native FMU's C
(``fmus/native/reference_table.c``) does it, so both agree bit for bit. The module is over
400 lines because it holds the whole format: the parser with its checks and messages, the
spline, the segments and the reference built of them.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass

from .errors import FmusError
from .reference import PREVIEW_STEPS, sample_preview

#: The resource file (in the FMU's ``resources/``) that switches the Reference to the table (the
#: native ``REFERENCE_TABLE_RESOURCE`` is generated from it, as are the limits, the columns, the
#: quoted length and the messages below: :mod:`fmus.builder.native_data`).
REFERENCE_TABLE_RESOURCE = "reference_table.csv"
#: The most data rows and bytes a table may have.
MAX_ROWS = 100_000
MAX_BYTES = 64 * 1024 * 1024
#: At least this many data rows (the end slopes need three).
MIN_ROWS = 3
#: The least time [s] between two rows: closer knots make the segments' powers of their length underflow.
MIN_SPACING = 1e-9
#: The columns a table must have, and those it has all four or none of.
REQUIRED_COLUMNS = ("t", "x", "y")
DERIVATIVE_COLUMNS = ("vx", "vy", "ax", "ay")
#: The characters of a field a message quotes (a longer one ends in "...").
SHOWN = 32

_BLANKS = " \t\r"
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_COLUMNS_TEXT = "the columns are t, x, y and optionally vx, vy, ax, ay"
#: The table's checks' messages, ``str.format`` templates shared by every kind of FMU (the native
#: ``TABLE_MESSAGE_<NAME>`` are generated from them, as are the limits above:
#: :mod:`fmus.builder.native_data`). A message is ``row`` (or ``table``, when no row applies)
#: followed by one of the problems.
MESSAGES = {
    "row": "reference table {name}: row {row}: ",
    "table": "reference table {name}: ",
    "nul": "contains a NUL character",
    "unknown_column": f"unknown column {{column}} ({_COLUMNS_TEXT})",
    "twice": "column {column} appears twice",
    "missing": "missing the column{plural} {columns}",
    "derivatives": "the derivative columns vx, vy, ax, ay come all four or none: missing {columns}",
    "fields": "has {n_fields} fields; the header has {n_columns}",
    "too_many_rows": "more than {max_rows} data rows",
    "not_number": "column {column}: {field} is not a finite decimal number",
    "time_order": "time {field} is not after the previous row's {earlier}",
    "time_spacing": "time {field} is less than {min_spacing:g} s after the previous row's {earlier}",
    "no_header": f"has no header row ({_COLUMNS_TEXT})",
    "too_few_rows": "has {rows} data rows; at least {min_rows} are needed",
    "unreadable": "cannot be read",
    "too_large": "is larger than {max_bytes} bytes",
}


class ReferenceTableError(FmusError, ValueError):
    """A reference table that cannot be read or used; the message is one line."""


@dataclass(frozen=True)
class ReferenceTable:
    """The columns of a reference table, as read.

    Attributes
    ----------
    name : str
        Where it came from (the path), for messages.
    t, x, y : tuple of float
        Times [s] (strictly increasing) and positions [m].
    vx, vy, ax, ay : tuple of float or None
        The knots' velocities [m/s] and accelerations [m/s2]; all four or none.
    lines : tuple of int or None
        The line of the text each knot was read from (1-based, as messages name rows).
    """

    name: str
    t: tuple[float, ...]
    x: tuple[float, ...]
    y: tuple[float, ...]
    vx: tuple[float, ...] | None = None
    vy: tuple[float, ...] | None = None
    ax: tuple[float, ...] | None = None
    ay: tuple[float, ...] | None = None
    lines: tuple[int, ...] | None = None

    @property
    def rows(self) -> int:
        """Number of data rows (knots)."""
        return len(self.t)

    @property
    def has_derivatives(self) -> bool:
        """Whether the table gives the knots' velocities and accelerations."""
        return self.vx is not None


def _shown(field: str) -> str:
    """A field as quoted in a message (shortened)."""
    return f'"{field}"' if len(field) <= SHOWN else f'"{field[:SHOWN]}..."'


def _header(fields: list[str], fail) -> list[str]:
    """The header's column names, checked; ``fail(problem)`` raises."""
    seen: list[str] = []
    for name in fields:
        if name not in REQUIRED_COLUMNS and name not in DERIVATIVE_COLUMNS:
            fail(MESSAGES["unknown_column"].format(column=_shown(name)))
        if name in seen:
            fail(MESSAGES["twice"].format(column=_shown(name)))
        seen.append(name)
    missing = [name for name in REQUIRED_COLUMNS if name not in seen]
    if missing:
        fail(MESSAGES["missing"].format(plural="s" if len(missing) > 1 else "", columns=", ".join(missing)))
    absent = [name for name in DERIVATIVE_COLUMNS if name not in seen]
    if absent and len(absent) < len(DERIVATIVE_COLUMNS):
        fail(MESSAGES["derivatives"].format(columns=", ".join(absent)))
    return seen


def parse_reference_table(text: str, name: str) -> ReferenceTable:
    r"""Parse a reference table from its text.

    The text is CSV: a header row of column names, then one row per knot. Names and values
    are trimmed of spaces, tabs and carriage returns; names are case-sensitive: ``t, x, y``
    are required, ``vx, vy, ax, ay`` optional (all four or none); no other and none twice.
    Blank lines and comment lines (whose first non-blank character is ``#``) are skipped
    anywhere. Every value is a finite decimal number (``[+-]digits[.digits][e[+-]digits]``),
    time strictly increases, every row has the header's number of fields, and there are
    between 3 and :data:`MAX_ROWS` data rows. A leading UTF-8 byte-order mark is ignored.

    Parameters
    ----------
    text : str
        The table's text (lines end with ``\n``, optionally ``\r\n``).
    name : str
        Where it came from (the path), for messages.

    Returns
    -------
    ReferenceTable
        The columns.

    Raises
    ------
    ReferenceTableError
        The first problem, in one line: ``reference table <name>: row <N>: <problem>``, N
        the line number in the text (1-based), or without the row part when none applies.
    """
    def fail(problem: str, line: int | None = None) -> None:
        where = MESSAGES["row"].format(name=name, row=line) if line is not None else MESSAGES["table"].format(name=name)
        raise ReferenceTableError(where + problem)

    if "\x00" in text:
        fail(MESSAGES["nul"])
    if text.startswith("\ufeff"):
        text = text[1:]
    columns: list[str] | None = None
    values: list[list[float]] = []
    lines: list[int] = []
    previous = ""
    for number, raw in enumerate(text.split("\n"), start=1):
        line = raw.strip(_BLANKS)
        if not line or line.startswith("#"):
            continue
        fields = [field.strip(_BLANKS) for field in line.split(",")]
        if columns is None:
            columns = _header(fields, lambda problem, n=number: fail(problem, n))
            values = [[] for _ in columns]
            time = values[columns.index("t")]
            continue
        if len(fields) != len(columns):
            fail(MESSAGES["fields"].format(n_fields=len(fields), n_columns=len(columns)), number)
        if len(time) == MAX_ROWS:
            fail(MESSAGES["too_many_rows"].format(max_rows=MAX_ROWS), number)
        for column, field, target in zip(columns, fields, values):
            value = float(field) if _NUMBER.fullmatch(field) else math.nan
            if not math.isfinite(value):
                fail(MESSAGES["not_number"].format(column=column, field=_shown(field)), number)
            target.append(value)
        lines.append(number)
        if len(time) > 1 and not time[-1] > time[-2]:
            fail(MESSAGES["time_order"].format(field=_shown(fields[columns.index("t")]), earlier=_shown(previous)),
                 number)
        if len(time) > 1 and time[-1] - time[-2] < MIN_SPACING:
            fail(MESSAGES["time_spacing"].format(field=_shown(fields[columns.index("t")]), min_spacing=MIN_SPACING,
                                                 earlier=_shown(previous)), number)
        previous = fields[columns.index("t")]
    if columns is None:
        fail(MESSAGES["no_header"])
    if len(time) < MIN_ROWS:
        fail(MESSAGES["too_few_rows"].format(rows=len(time), min_rows=MIN_ROWS))
    by_name = {column: tuple(column_values) for column, column_values in zip(columns, values)}
    return ReferenceTable(name, by_name["t"], by_name["x"], by_name["y"],
                          *(by_name.get(column) for column in DERIVATIVE_COLUMNS), lines=tuple(lines))


def read_reference_table(path: str | os.PathLike) -> ReferenceTable:
    """Read a reference table file (:func:`parse_reference_table` describes the format).

    Parameters
    ----------
    path : str or path-like
        The CSV file (UTF-8; at most :data:`MAX_BYTES` bytes).

    Returns
    -------
    ReferenceTable
        The columns, named by ``path``.

    Raises
    ------
    ReferenceTableError
        In one line naming ``path``: unreadable, too large, or the table's first problem.
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as file:
            data = file.read(MAX_BYTES + 1)
    except OSError:
        raise ReferenceTableError(MESSAGES["table"].format(name=name) + MESSAGES["unreadable"]) from None
    if len(data) > MAX_BYTES:
        raise ReferenceTableError(MESSAGES["table"].format(name=name)
                                  + MESSAGES["too_large"].format(max_bytes=MAX_BYTES))
    return parse_reference_table(data.decode("utf-8", errors="replace"), name)


def end_slopes(t: Sequence[float], p: Sequence[float]) -> tuple[float, float]:
    """Second-order one-sided finite differences at both ends (non-uniform spacing).

    The slope at ``t_0`` of the parabola through the first three knots, and that at
    ``t_{n-1}`` of the parabola through the last three.

    Parameters
    ----------
    t, p : sequence of float
        Knot times (at least three, increasing) and values.

    Returns
    -------
    tuple of float
        ``(start slope, end slope)``.
    """
    n = len(t)
    h0 = t[1] - t[0]
    h1 = t[2] - t[1]
    d0 = (p[1] - p[0]) / h0
    d1 = (p[2] - p[1]) / h1
    ha = t[n - 2] - t[n - 3]
    hb = t[n - 1] - t[n - 2]
    da = (p[n - 2] - p[n - 3]) / ha
    db = (p[n - 1] - p[n - 2]) / hb
    return d0 - h0 * (d1 - d0) / (h0 + h1), db + hb * (db - da) / (ha + hb)


def clamped_spline(t: Sequence[float], p: Sequence[float], start: float,
                   end: float) -> tuple[list[float], list[float]]:
    """Knot velocities and accelerations of the clamped cubic spline through ``(t, p)``.

    The spline's second derivatives M solve the tridiagonal system of the clamped spline
    (strictly diagonally dominant) by the Thomas algorithm, a plain loop.

    Parameters
    ----------
    t, p : sequence of float
        Knot times (at least three, strictly increasing) and values.
    start, end : float
        The spline's slopes at ``t_0`` and ``t_{n-1}``.

    Returns
    -------
    tuple of list of float
        ``(v, a)`` at the knots: ``v_0 = start``, ``v_{n-1} = end``, ``a = M``.
    """
    n = len(t)
    c = [0.0] * n  # the sweep's modified super-diagonal, then the velocities
    r = [0.0] * n  # the sweep's modified right-hand side, then M
    h = t[1] - t[0]
    d = (p[1] - p[0]) / h
    c[0] = h / (2.0 * h)
    r[0] = 6.0 * (d - start) / (2.0 * h)
    for i in range(1, n):
        sub = t[i] - t[i - 1]
        d_before = (p[i] - p[i - 1]) / sub
        if i < n - 1:
            sup = t[i + 1] - t[i]
            diag = 2.0 * (sub + sup)
            rhs = 6.0 * ((p[i + 1] - p[i]) / sup - d_before)
        else:
            sup = 0.0
            diag = 2.0 * sub
            rhs = 6.0 * (end - d_before)
        m = diag - sub * c[i - 1]
        c[i] = sup / m
        r[i] = (rhs - sub * r[i - 1]) / m
    for i in range(n - 2, -1, -1):
        r[i] = r[i] - c[i] * r[i + 1]
    c[0] = start
    for i in range(1, n - 1):
        h = t[i + 1] - t[i]
        c[i] = (p[i + 1] - p[i]) / h - h * (2.0 * r[i] + r[i + 1]) / 6.0
    c[n - 1] = end
    return c, r


def quintic_segment(h: float, tau: float, p0: float, v0: float, a0: float, p1: float, v1: float,
                    a1: float) -> tuple[float, float, float]:
    """Position, velocity and acceleration on a quintic Hermite segment.

    Parameters
    ----------
    h : float
        The segment's duration ``t_1 - t_0`` [s].
    tau : float
        Time since its start ``t - t_0`` [s].
    p0, v0, a0, p1, v1, a1 : float
        Position, velocity and acceleration at both ends.

    Returns
    -------
    tuple of float
        ``(p, v, a)`` at ``t_0 + tau`` (exactly ``(p0, v0, a0)`` at ``tau = 0``).
    """
    dp = p1 - p0
    hv0 = h * v0
    hv1 = h * v1
    h2 = h * h
    ha0 = h2 * a0
    ha1 = h2 * a1
    c3 = 10.0 * dp - 6.0 * hv0 - 4.0 * hv1 - 1.5 * ha0 + 0.5 * ha1
    c4 = -15.0 * dp + 8.0 * hv0 + 7.0 * hv1 + 1.5 * ha0 - ha1
    c5 = 6.0 * dp - 3.0 * hv0 - 3.0 * hv1 - 0.5 * ha0 + 0.5 * ha1
    h3 = h2 * h
    k3 = c3 / h3
    k4 = c4 / (h3 * h)
    k5 = c5 / (h3 * h2)
    return (p0 + tau * (v0 + tau * (0.5 * a0 + tau * (k3 + tau * (k4 + tau * k5)))),
            v0 + tau * (a0 + tau * (3.0 * k3 + tau * (4.0 * k4 + tau * (5.0 * k5)))),
            a0 + tau * (6.0 * k3 + tau * (12.0 * k4 + tau * (20.0 * k5))))


class TableReference:
    """A tabulated reference with the interface of :class:`~fmus.runtime.reference.SinusoidalReference`.

    Parameters
    ----------
    table : ReferenceTable
        The knots (:func:`read_reference_table`); without derivative columns, the knots'
        derivatives are the clamped cubic spline's (module docstring).

    Attributes
    ----------
    t_start, t_end : float
        The table's first and last time [s].
    rows : int
        Its number of data rows.
    """

    def __init__(self, table: ReferenceTable) -> None:
        if table.rows < MIN_ROWS:
            raise ReferenceTableError(MESSAGES["table"].format(name=table.name)
                                      + MESSAGES["too_few_rows"].format(rows=table.rows, min_rows=MIN_ROWS))
        if any(not later > earlier for earlier, later in zip(table.t, table.t[1:])):
            raise ReferenceTableError(f"reference table {table.name}: time does not strictly increase")
        self.table = table
        self.rows = table.rows
        self._t = list(table.t)
        self._p = (list(table.x), list(table.y))
        if table.has_derivatives:
            self._v = (list(table.vx), list(table.vy))
            self._a = (list(table.ax), list(table.ay))
        else:
            x, y = (clamped_spline(self._t, p, *end_slopes(self._t, p)) for p in self._p)
            self._v, self._a = (x[0], y[0]), (x[1], y[1])
        self.t_start, self.t_end = self._t[0], self._t[-1]

    def sample(self, t: float) -> tuple[float, float, float, float, float, float]:
        """The reference at time ``t`` (held, at rest, outside the table's span).

        Parameters
        ----------
        t : float
            Time [s].

        Returns
        -------
        tuple of float
            ``(x, y, vx, vy, ax, ay)``.
        """
        times, (px, py) = self._t, self._p
        if t < times[0]:
            return px[0], py[0], 0.0, 0.0, 0.0, 0.0
        if t > times[-1]:
            return px[-1], py[-1], 0.0, 0.0, 0.0, 0.0
        lo, hi = 0, len(times) - 1
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if t < times[mid]:
                hi = mid
            else:
                lo = mid
        h, tau = times[hi] - times[lo], t - times[lo]
        (vx, vy), (ax, ay) = self._v, self._a
        x = quintic_segment(h, tau, px[lo], vx[lo], ax[lo], px[hi], vx[hi], ax[hi])
        y = quintic_segment(h, tau, py[lo], vy[lo], ay[lo], py[hi], vy[hi], ay[hi])
        return x[0], y[0], x[1], y[1], x[2], y[2]

    def preview(self, t: float, step: float, steps: int = PREVIEW_STEPS) -> list[float]:
        """The preview: samples at ``t + j*step``, ``j = 0..steps``.

        Parameters
        ----------
        t : float
            Current time [s].
        step : float
            Time between preview samples [s].
        steps : int
            Preview steps after the current point.

        Returns
        -------
        list of float
            The values in the order of :func:`~fmus.runtime.reference.preview_names`.
        """
        return sample_preview(self.sample, t, step, steps)
