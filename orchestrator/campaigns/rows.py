"""Reading a campaign file (``campaign.csv``) as a stream: the rows, the samples done, a compact table.

The file's contract is :mod:`orchestrator.campaigns.sweep`'s: a header, then one row per (variant,
sample); the last line may be cut short (no newline, or too few fields) and is then left
out; a malformed line before it is an error; duplicate (variant, sample_id) rows keep the
first. Three readers share one streaming scan, so none holds the file in memory:

- :func:`read_rows`: every complete row as a dict (what a small campaign or a test wants);
- :func:`scan_done`: the header, the length of the complete part and the samples done
  (:class:`SampleSet`, one bit per sample), what resuming needs;
- :func:`read_table`: chosen columns of every row in a :class:`ColumnTable`, about 9 bytes
  per cell, read back as the exact text of the file: what a summary of a large campaign
  needs, with the client's memory nearly flat in the number of samples.
"""

from __future__ import annotations

import csv
import os
from array import array
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import OrchestratorError
from .result_file import FIXED_COLUMNS, CampaignError

__all__ = ["ColumnNotReadError", "ColumnTable", "SampleSet", "read_rows", "read_table", "scan_done"]


class _Scan:
    """The complete rows of a campaign CSV, one list of fields at a time.

    ``header`` is set before the first row is yielded (``None`` for a missing or empty
    file), ``valid`` grows with each complete row: after the iteration it is the length in
    bytes of the complete part of the file.
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self.header: list[str] | None = None
        self.valid = 0

    def _text(self, raw: bytes) -> str:
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            raise CampaignError(f"{self.path} is not a campaign file (not UTF-8 text)") from None

    def __iter__(self) -> Iterator[list[str]]:
        try:
            f = open(self.path, "rb")
        except FileNotFoundError:
            return
        except OSError as exc:
            raise CampaignError(f"cannot read {self.path}: {exc.strerror or exc}") from None
        with f:
            first = f.readline()
            if not first.endswith(b"\n"):  # empty, or not even a whole header
                return
            header = next(csv.reader([self._text(first)]), [])
            if tuple(header[:len(FIXED_COLUMNS)]) != FIXED_COLUMNS:
                raise CampaignError(f"{self.path} is not a campaign file (its header does not start with "
                                    f"{', '.join(FIXED_COLUMNS)})")
            self.header, self.valid = header, len(first)
            short_line = None  # a complete line with the wrong number of fields: fine only as the last
            for number, raw in enumerate(f, start=2):
                if not raw.endswith(b"\n"):  # a last line cut short
                    return
                if short_line is not None:
                    raise CampaignError(f"{self.path}: line {short_line[0]} has {short_line[1]} fields, the header "
                                        f"{len(header)}; the file is damaged (move it away to start afresh)")
                fields = next(csv.reader([self._text(raw)]), [])
                if len(fields) != len(header):
                    short_line = (number, len(fields))
                    continue
                self.valid += len(raw)
                yield fields


def _sample_number(sample_id: Any) -> int | None:
    text = str(sample_id)
    return int(text) if text.isdigit() and str(int(text)) == text else None


class SampleSet:
    """A set of (variant, sample id) pairs: one bit per sample id and variant.

    Sample ids that are not non-negative integers (not written by a campaign) are kept in
    an ordinary set.
    """

    def __init__(self) -> None:
        self._bits: dict[str, bytearray] = {}
        self._other: set[tuple[str, str]] = set()

    def add(self, variant: str, sample_id: int | str) -> bool:
        """Add a pair; whether it was new.

        Parameters
        ----------
        variant : str
            The variant's label (the file's ``variant`` column).
        sample_id : int or str
            The sample.

        Returns
        -------
        bool
        """
        n = _sample_number(sample_id)
        if n is None:
            key = (variant, str(sample_id))
            new = key not in self._other
            self._other.add(key)
            return new
        bits = self._bits.setdefault(variant, bytearray())
        byte, bit = divmod(n, 8)
        if byte >= len(bits):
            bits.extend(bytes(byte + 1 - len(bits)))
        new = not bits[byte] & (1 << bit)
        bits[byte] |= 1 << bit
        return new

    def __contains__(self, pair: object) -> bool:
        if not isinstance(pair, tuple) or len(pair) != 2:
            return False
        variant, sample_id = pair
        n = _sample_number(sample_id)
        if n is None:
            return (variant, str(sample_id)) in self._other
        bits = self._bits.get(variant, b"")
        byte, bit = divmod(n, 8)
        return byte < len(bits) and bool(bits[byte] & (1 << bit))

    def count(self, variant: str, below: int) -> int:
        """How many samples of ``variant`` with an id below ``below`` the set holds."""
        bits = self._bits.get(variant, b"")[: (below + 7) // 8]
        total = int.from_bytes(bits, "little").bit_count()
        extra = len(bits) * 8 - below
        if extra > 0 and bits:
            total -= (bits[-1] >> (8 - extra)).bit_count()
        return total


def read_rows(path: str | os.PathLike) -> tuple[list[str] | None, list[dict[str, str]], int]:
    """Read a campaign CSV: every complete row (see the module docstring).

    Parameters
    ----------
    path : path-like
        The campaign CSV.

    Returns
    -------
    header : list of str or None
        ``None`` for a missing or empty file.
    rows : list of dict
        The complete rows, column -> text.
    valid : int
        The length in bytes of the complete part of the file.

    Raises
    ------
    CampaignError
        If the file cannot be read, is not a campaign file, or has a malformed line
        other than the last.
    """
    scan, rows, seen = _Scan(path), [], SampleSet()
    for fields in scan:
        row = dict(zip(scan.header, fields))
        if seen.add(row["variant"], row["sample_id"]):
            rows.append(row)
    return scan.header, rows, scan.valid


def scan_done(path: str | os.PathLike) -> tuple[list[str] | None, int, SampleSet]:
    """The header, the length of the complete part and the samples a campaign CSV holds.

    As :func:`read_rows` (same errors), without keeping the rows: ``(header or None, the
    length in bytes of the complete part, a SampleSet of the complete rows' (variant, sample
    id) pairs)``.
    """
    scan, done = _Scan(path), SampleSet()
    for fields in scan:
        done.add(fields[1], fields[0])  # the header starts with FIXED_COLUMNS: sample_id, variant, ...
    return scan.header, scan.valid, done


def read_table(path: str | os.PathLike, columns: Iterable[str] | None = None) -> ColumnTable:
    """The complete rows of a campaign CSV, ``columns`` only, in a :class:`ColumnTable`.

    Parameters
    ----------
    path : path-like
        The campaign CSV.
    columns : iterable of str, optional
        The columns to keep (default: all); names the file does not have are ignored.

    Returns
    -------
    ColumnTable
        Empty (no header) for a missing or empty file.

    Raises
    ------
    CampaignError
        As :func:`read_rows`.
    """
    scan, seen = _Scan(path), SampleSet()
    wanted = None if columns is None else set(columns)
    table: ColumnTable | None = None
    for fields in scan:
        if table is None:
            table = ColumnTable(scan.header, wanted)
        if seen.add(fields[1], fields[0]):  # the header starts with FIXED_COLUMNS: sample_id, variant, ...
            table.append(fields)
    return table if table is not None else ColumnTable(scan.header or [], wanted)


class ColumnNotReadError(OrchestratorError, LookupError):
    """A column of the file that the table was not asked to keep (not a ``KeyError``: loud in ``get``)."""


_FLOAT, _INT, _TEXT, _EMPTY = 0, 1, 2, 3


class ColumnTable(Sequence[Mapping[str, str]]):
    """Rows of text stored by column: a kind byte and a double per cell, read back exactly.

    A cell that is a float as ``repr`` writes it is kept as that float, an integer as that
    integer (below 2^53), an empty cell as such, anything else as an index into the
    column's distinct texts; every cell reads back as the text it was. Rows are
    :class:`~collections.abc.Mapping` views (column -> text) made on access; asking a row
    for a column of the file the table did not keep raises :class:`ColumnNotReadError`.

    Parameters
    ----------
    header : sequence of str
        The file's columns.
    columns : collection of str, optional
        The columns to keep (default: all).
    """

    def __init__(self, header: Sequence[str], columns: Iterable[str] | None = None) -> None:
        wanted = None if columns is None else set(columns)
        kept = [name for name in header if wanted is None or name in wanted]
        self.header = list(header)
        self.columns = kept
        self._position = {name: i for i, name in enumerate(kept)}
        self._fields = [list(header).index(name) for name in kept]
        self._dropped = set(header) - set(kept)
        self._kinds = [bytearray() for _ in kept]
        self._values = [array("d") for _ in kept]
        self._texts: list[list[str]] = [[] for _ in kept]
        self._text_index: list[dict[str, int]] = [{} for _ in kept]
        self._n = 0

    def append(self, fields: Sequence[str]) -> None:
        """Add a row, given as all the fields of a file line (in the header's order).

        Parameters
        ----------
        fields : sequence of str
            The line's fields.
        """
        for c, f in enumerate(self._fields):
            kind, value = self._encode(c, fields[f])
            self._kinds[c].append(kind)
            self._values[c].append(value)
        self._n += 1

    def _encode(self, c: int, text: str) -> tuple[int, float]:
        if text == "":
            return _EMPTY, 0.0
        if text.lstrip("-").isdigit():
            n = int(text)
            if str(n) == text and abs(n) < 2 ** 53:
                return _INT, float(n)
        else:
            try:
                x = float(text)
            except ValueError:
                pass
            else:
                if repr(x) == text:
                    return _FLOAT, x
        index = self._text_index[c].get(text)
        if index is None:
            index = self._text_index[c][text] = len(self._texts[c])
            self._texts[c].append(text)
        return _TEXT, float(index)

    def value(self, row: int, column: str) -> str:
        """The text of the cell in row ``row`` (its index) and ``column``."""
        c = self._position.get(column)
        if c is None:
            if column in self._dropped:
                raise ColumnNotReadError(f"column {column} was not read into this table")
            raise KeyError(column)
        kind, value = self._kinds[c][row], self._values[c][row]
        if kind == _FLOAT:
            return repr(value)
        if kind == _INT:
            return str(int(value))
        if kind == _TEXT:
            return self._texts[c][int(value)]
        return ""

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, index: int | slice) -> Any:
        if isinstance(index, slice):
            return [_Row(self, i) for i in range(*index.indices(self._n))]
        if index < 0:
            index += self._n
        if not 0 <= index < self._n:
            raise IndexError(index)
        return _Row(self, index)

    def __iter__(self) -> Iterator[Mapping[str, str]]:
        return (_Row(self, i) for i in range(self._n))


class _Row(Mapping[str, str]):
    """One row of a :class:`ColumnTable`, column -> text."""

    __slots__ = ("_table", "_row")

    def __init__(self, table: ColumnTable, row: int) -> None:
        self._table = table
        self._row = row

    def __getitem__(self, column: str) -> str:
        return self._table.value(self._row, column)

    def __iter__(self) -> Iterator[str]:
        return iter(self._table.columns)

    def __len__(self) -> int:
        return len(self._table.columns)
