"""A run seen on the controller's own grid: its sample rows, application instants and reference.

The estimator and the controllers are sampled-data blocks: under our Gauss-Seidel master
at their sample period every row is a control sample; at a finer communication step, or
under a Jacobi master, the controller computes on every n-th row and holds its outputs in
between, and its torque acts ``actuation_delay`` after its sample instant, on the state it
predicted (``controller.x_pred ..``). The design's hypotheses are statements about those
samples and instants, so the checks take them from here:

- :func:`sample_rows`: the rows of the controller's samples (where ``sample_count`` steps);
- :func:`application_rows`: for each, the row of the true state at its application instant;
- :func:`controlled_state`: the state the controller acted on (the prediction; x̂ in runs
  recorded without it);
- :func:`reference_at`: the reference at given times, from the rows whose preview is for
  them (the reference leads its preview by the loop delay: ``reference.preview_time``).

Runs without these columns (recorded before them, or by another tool) are read row by row,
as every row a sample at its own time.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from orchestrator.results import SimulationResult

from . import signals as sig


def stack_columns(result: SimulationResult, names: Sequence[str]) -> np.ndarray:
    """The columns ``names`` of ``result`` side by side, shape (rows, len(names))."""
    return np.column_stack([result.column(n) for n in names])


def sample_rows(result: SimulationResult) -> np.ndarray:
    """Indices of the rows on which the controller computed a new sample.

    Parameters
    ----------
    result : SimulationResult
        A run.

    Returns
    -------
    np.ndarray
        Row indices, increasing (every row without ``controller.sample_count``).
    """
    if sig.SAMPLE_COUNT not in result:
        return np.arange(len(result))
    count = np.round(result.column(sig.SAMPLE_COUNT))
    previous = np.concatenate([[0.0], count[:-1]])
    return np.flatnonzero(count > previous)


def _row_of(times: np.ndarray, wanted: np.ndarray, tolerance: float) -> np.ndarray:
    """The index of the row at each wanted time (-1 where no row is within ``tolerance``)."""
    index = np.clip(np.searchsorted(times, wanted - tolerance), 0, max(len(times) - 1, 0))
    ok = np.abs(times[index] - wanted) <= tolerance if len(times) else np.zeros(len(wanted), dtype=bool)
    return np.where(ok, index, -1)


def _tolerance(result: SimulationResult) -> float:
    t = result.time
    return 1e-6 * (float(np.min(np.diff(t))) if len(t) > 1 else 1.0)


def application_rows(result: SimulationResult, rows: np.ndarray) -> np.ndarray:
    """For each sample row, the row whose true state is the one at the sample's application instant.

    Parameters
    ----------
    result : SimulationResult
        A run.
    rows : np.ndarray
        Sample rows (:func:`sample_rows`).

    Returns
    -------
    np.ndarray
        Row indices, -1 where the instant is past the last row (the rows themselves without
        ``controller.application_time``).
    """
    if sig.APPLICATION_TIME not in result:
        return np.asarray(rows)
    wanted = result.column(sig.APPLICATION_TIME)[rows]
    return _row_of(result.time, wanted, _tolerance(result))


def controlled_state(result: SimulationResult, rows: np.ndarray) -> np.ndarray:
    """The state the controller acted on at each sample row: its prediction, else x̂.

    Returns
    -------
    np.ndarray
        Shape (len(rows), 4).
    """
    names = sig.PRED_STATE if all(n in result for n in sig.PRED_STATE) else sig.EST_STATE
    return stack_columns(result, names)[rows]


def reference_at(result: SimulationResult, times: np.ndarray) -> np.ndarray:
    """The reference position r at ``times``: from the row whose preview is for that time.

    Parameters
    ----------
    result : SimulationResult
        A run with the reference columns.
    times : np.ndarray
        The times [s].

    Returns
    -------
    np.ndarray
        Shape (len(times), 2); NaN where no row's preview is for the time (before the
        first preview, with a lead). Without ``reference.preview_time`` each row's own.
    """
    reference = stack_columns(result, sig.REF_POSITION)
    if sig.PREVIEW_TIME not in result:
        return reference[_row_of(result.time, np.asarray(times, dtype=float), _tolerance(result))]
    rows = _row_of(result.column(sig.PREVIEW_TIME), np.asarray(times, dtype=float), _tolerance(result))
    out = np.full((len(rows), 2), np.nan)
    out[rows >= 0] = reference[rows[rows >= 0]]
    return out
