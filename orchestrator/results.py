"""Simulation results: a small container and full-precision, atomic CSV files.

CSV layout: one header line ``time,<name>,<name>,...`` (names quoted by the ``csv``
module only where needed), then one line per communication point with every value
written with ``%.17g`` (round-trips a float64 exactly; NaN as ``nan``). The file is written
atomically (:func:`orchestrator.files.write_atomic`): a reader never sees a half-written
file and nothing is left behind on error. Metadata is
not written to the CSV (it stays a plain table that ``fmpy.util.read_csv``, numpy and
pandas read); keep it beside the file if needed.
"""

from __future__ import annotations

import csv
import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .files import write_atomic

__all__ = ["SimulationResult", "write_csv", "read_csv"]


@dataclass
class SimulationResult:
    """Recorded signals: ``values[k, j]`` is signal ``names[j]`` at ``time[k]``.

    Parameters
    ----------
    time : array_like
        The communication points (float).
    names : list of str
        The signals (unique, not ``"time"``).
    values : array_like
        ``len(time) x len(names)`` values (float).
    metadata : dict, optional
        What the run was (scenario, master, parameters, ...).

    Raises
    ------
    ValueError
        If the names repeat or include ``"time"``, or ``values`` has another shape.
    """

    time: np.ndarray
    names: list[str]
    values: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.values = np.asarray(self.values, dtype=float).reshape(len(self.time), len(self.names))
        self.names = list(self.names)
        if len(set(self.names)) != len(self.names):
            raise ValueError("duplicate signal names in a SimulationResult")
        if "time" in self.names:
            raise ValueError("'time' is reserved for the time column")
        self._index = {name: j for j, name in enumerate(self.names)}

    def __len__(self) -> int:
        return len(self.time)

    def column(self, name: str) -> np.ndarray:
        """A signal's values (``result[name]`` too).

        Parameters
        ----------
        name : str
            The signal (``"time"`` gives the time column).

        Returns
        -------
        ndarray

        Raises
        ------
        KeyError
            If there is no such signal.
        """
        if name == "time":
            return self.time
        try:
            return self.values[:, self._index[name]]
        except KeyError:
            raise KeyError(f"no signal '{name}' in the result (signals: {', '.join(self.names)})") from None

    __getitem__ = column

    def __contains__(self, name: object) -> bool:
        return name == "time" or name in self._index

    def to_structured(self) -> np.ndarray:
        """The signals as a numpy structured array, as ``fmpy.simulate_fmu`` returns.

        Returns
        -------
        ndarray
            Fields ``time`` and every signal, float64.
        """
        dtype = np.dtype([("time", np.float64)] + [(name, np.float64) for name in self.names])
        out = np.empty(len(self.time), dtype=dtype)
        out["time"] = self.time
        for j, name in enumerate(self.names):
            out[name] = self.values[:, j]
        return out


def write_csv(result: SimulationResult, path: str | os.PathLike) -> Path:
    """Write a result as CSV, atomically (see the module docstring).

    Parameters
    ----------
    result : SimulationResult
        The signals.
    path : path-like
        The CSV file.

    Returns
    -------
    Path
        ``path``.
    """
    header = io.StringIO()
    csv.writer(header, lineterminator="\n").writerow(["time"] + list(result.names))
    data = np.column_stack([result.time, result.values]) if len(result.names) else \
        result.time.reshape(-1, 1)

    text = header
    if len(data):
        np.savetxt(text, data, fmt="%.17g", delimiter=",")
    return write_atomic(path, text.getvalue(), newline="")


def read_csv(path: str | os.PathLike) -> SimulationResult:
    """Read a CSV written by :func:`write_csv` (first column ``time``).

    Parameters
    ----------
    path : path-like
        The CSV file.

    Returns
    -------
    SimulationResult
        The signals, with ``metadata = {"source": path}``.

    Raises
    ------
    ValueError
        If the first column is not ``time`` or the rows do not match the header.
    """
    path = Path(path)
    with open(path, newline="") as f:
        header = next(csv.reader(f), None)
        if not header or header[0] != "time":
            raise ValueError(f"{path}: the first column must be 'time'")
        rows = [line for line in f if line.strip()]
    if rows:
        data = np.loadtxt(rows, delimiter=",", dtype=float, ndmin=2)
    else:
        data = np.empty((0, len(header)))
    if data.shape[1] != len(header):
        raise ValueError(f"{path}: {data.shape[1]} columns of data for {len(header)} names")
    return SimulationResult(time=data[:, 0].copy(), names=header[1:], values=data[:, 1:].copy(),
                            metadata={"source": str(path)})
