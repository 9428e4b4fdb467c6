"""The poses of a calibration given as a file: a CSV of ``x, y`` [m] (``calibrate --poses-file``).

The format follows the reference tables' (:func:`fmus.runtime.reference_table.parse_reference_table`):
a header row naming the columns ``x`` and ``y`` (each once, in either order, no other), then
one row per pose; names and values are trimmed of spaces, tabs and carriage returns; blank
lines and comment lines (first non-blank character ``#``) are skipped anywhere; every value
is a finite decimal number; a leading UTF-8 byte-order mark is ignored. The poses are then
checked against the design (:func:`~fmus.calibration.measurement.check_poses`: at least
:data:`~fmus.calibration.measurement.MIN_POSES`, each inside the workspace polygon X). Every
message is one line, ``poses file <name>: row <n>: <problem>``, n the line in the file.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np

from ..runtime.reference_table import _BLANKS, _NUMBER, MAX_BYTES, MAX_ROWS, _shown  # the tables' conventions
from .measurement import CalibrationError, check_poses

__all__ = ["COLUMNS", "parse_poses", "read_poses_file"]

#: The columns of a poses file.
COLUMNS = ("x", "y")


def parse_poses(text: str, name: str) -> tuple[np.ndarray, list[int]]:
    r"""Parse the poses of a poses file from its text (the module docstring gives the format).

    Parameters
    ----------
    text : str
        The file's text (lines end with ``\n``, optionally ``\r\n``).
    name : str
        Where it came from (the path), for messages.

    Returns
    -------
    (np.ndarray, list of int)
        The poses, shape (N, 2) [m], and the line each was read from (1-based).

    Raises
    ------
    CalibrationError
        The first problem, in one line naming the file and the row.
    """
    def fail(problem: str, line: int | None = None) -> None:
        raise CalibrationError(f"poses file {name}: {f'row {line}: ' if line is not None else ''}{problem}")

    if "\x00" in text:
        fail("contains a NUL character")
    columns: list[str] | None = None
    poses: list[tuple[float, float]] = []
    lines: list[int] = []
    for number, raw in enumerate(text.removeprefix("\ufeff").split("\n"), start=1):
        line = raw.strip(_BLANKS)
        if not line or line.startswith("#"):
            continue
        fields = [field.strip(_BLANKS) for field in line.split(",")]
        if columns is None:
            if sorted(fields) != sorted(COLUMNS):
                fail(f"the header {_shown(line)} must name the columns x and y (metres), once each", number)
            columns = fields
            continue
        if len(fields) != len(columns):
            fail(f"has {len(fields)} fields; the header has {len(columns)}", number)
        if len(poses) == MAX_ROWS:
            fail(f"more than {MAX_ROWS} data rows", number)
        values = {}
        for column, field in zip(columns, fields):
            value = float(field) if _NUMBER.fullmatch(field) else math.nan
            if not math.isfinite(value):
                fail(f"column {column}: {_shown(field)} is not a finite decimal number", number)
            values[column] = value
        poses.append((values["x"], values["y"]))
        lines.append(number)
    if columns is None:
        fail("has no header row (the columns are x, y)")
    return np.array(poses, dtype=float).reshape(-1, 2), lines


def read_poses_file(path: str | os.PathLike, polygon: Sequence[Sequence[float]]) -> np.ndarray:
    """Read and check a poses file: the poses a calibration measures.

    Parameters
    ----------
    path : str or path-like
        The CSV file (UTF-8; at most :data:`~fmus.runtime.reference_table.MAX_BYTES` bytes).
    polygon : sequence of (x, y)
        The design's workspace polygon X, counter-clockwise [m]; every pose must lie in it.

    Returns
    -------
    np.ndarray
        Shape (N, 2), N >= :data:`~fmus.calibration.measurement.MIN_POSES` [m].

    Raises
    ------
    CalibrationError
        In one line naming ``path``: unreadable, too large, a bad row, too few poses, or a
        pose outside X (its row and what to do).
    """
    name = os.fspath(path)
    try:
        with open(name, "rb") as file:
            data = file.read(MAX_BYTES + 1)
    except OSError as exc:
        raise CalibrationError(f"poses file {name}: cannot be read ({exc.strerror or exc})") from None
    if len(data) > MAX_BYTES:
        raise CalibrationError(f"poses file {name}: is larger than {MAX_BYTES} bytes")
    poses, lines = parse_poses(data.decode("utf-8", errors="replace"), name)
    return check_poses(poses, polygon, rows=[f"row {n}" for n in lines], source=f"poses file {name}")
