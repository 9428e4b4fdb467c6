"""The result file of a campaign: ``DIR/campaign.csv`` rows, ``DIR/campaign.json`` identity, the lock.

Used by :mod:`orchestrator.campaigns.sweep` (see its docstring for the file's contract: rows appended
as samples finish, a truncated last line cut off on resume, one identity per folder); the
file is read back, as a stream, by :mod:`orchestrator.campaigns.rows`.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..errors import OrchestratorError
from ..files import write_atomic

__all__ = ["CSV_NAME", "META_NAME", "META_SCHEMA", "LOCK_NAME", "FIXED_COLUMNS", "CampaignError", "RowWriter",
           "check_resume", "file_digest", "label", "lock_folder", "plain", "write_json_atomic"]

CSV_NAME = "campaign.csv"
META_NAME = "campaign.json"
META_SCHEMA = "rmpct-5r.campaign/1"
#: The first columns of every row, in this order.
FIXED_COLUMNS = ("sample_id", "variant", "seed", "status", "error", "wall_time_s")
LOCK_NAME = ".campaign.lock"


class CampaignError(OrchestratorError):
    """A campaign that cannot be run or resumed (one-line message)."""


def label(variant: str | None) -> str:
    """The ``variant`` column of a variant (``"run"`` for the base scenario).

    Parameters
    ----------
    variant : str or None
        The variant.

    Returns
    -------
    str
    """
    return variant if variant is not None else "run"


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                         ("inf" if value > 0 else "-inf"))
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # numpy scalars
        return _cell(value.item())
    return " ".join(str(value).split())  # one line


class RowWriter:
    """Appends rows to the campaign CSV.

    Each row is written and flushed at once, ``fsync``-ed at least every ``sync_interval``
    seconds and on :meth:`close`.

    Parameters
    ----------
    path : Path
        The campaign CSV (appended to).
    header : list of str or None
        Its header, if it has one; else the header is written with the first row that has
        metrics (rows without wait for it).
    valid_bytes : int
        The length of its complete part (a truncated last line beyond it is cut off).
    sync_interval : float, optional
        The most seconds between two ``fsync``.
    """

    def __init__(self, path: Path, header: list[str] | None, valid_bytes: int,
                 sync_interval: float = 1.0) -> None:
        self.path = path
        self.header = header
        self.pending: list[dict[str, Any]] = []
        self.sync_interval = sync_interval
        self._synced = time.monotonic()
        self.file = open(path, "ab")
        if self.file.tell() != valid_bytes:  # drop a truncated last line
            self.file.truncate(valid_bytes)
            self.file.seek(valid_bytes)

    def _line(self, values: Sequence[Any]) -> bytes:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow([_cell(v) for v in values])
        return buf.getvalue().encode("utf-8")

    def _append(self, data: bytes) -> None:
        self.file.write(data)
        self.file.flush()
        now = time.monotonic()
        if now - self._synced >= self.sync_interval:
            os.fsync(self.file.fileno())
            self._synced = now

    def write(self, row: Mapping[str, Any], *, has_metrics: bool) -> None:
        """Append a row (or keep it until a row with metrics gives the header).

        Parameters
        ----------
        row : Mapping
            Column -> value.
        has_metrics : bool
            Whether the row has the metric columns (a failed sample may have none).

        Raises
        ------
        CampaignError
            If the row has columns the file does not have.
        """
        if self.header is None:
            if not has_metrics:  # wait for a row with the full set of columns
                self.pending.append(dict(row))
                return
            self.header = list(row)
            self._append(self._line(self.header))
            for pending in self.pending:
                self._write(pending)
            self.pending = []
        self._write(row)

    def _write(self, row: Mapping[str, Any]) -> None:
        unknown = [k for k in row if k not in self.header]
        if unknown:
            raise CampaignError(f"{self.path}: this run produces columns the file does not have "
                                f"({', '.join(unknown[:5])}); write the campaign to another folder")
        self._append(self._line([row.get(k) for k in self.header]))

    def close(self) -> None:
        """Write what is pending (with the columns there are), ``fsync`` and close the file."""
        if self.header is None and self.pending:  # no row had metrics: use what there is
            keys = list(dict.fromkeys(k for row in self.pending for k in row))
            self.header = keys
            self._append(self._line(keys))
            for pending in self.pending:
                self._write(pending)
            self.pending = []
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()


def write_json_atomic(data: Mapping[str, Any], path: Path) -> None:
    """Write ``data`` as indented JSON, atomically (:func:`orchestrator.files.write_atomic`).

    Parameters
    ----------
    data : Mapping
        JSON data (other values are written as strings).
    path : Path
        The file.
    """
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False, default=str) + "\n")


def file_digest(paths: Sequence[str | os.PathLike]) -> str:
    """sha256 over the contents of files.

    Parameters
    ----------
    paths : sequence of path-like
        The files, in the order they are hashed.

    Returns
    -------
    str
        The hex digest.
    """
    digest = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                digest.update(chunk)
    return digest.hexdigest()


def plain(value: Any) -> Any:
    """``value`` as JSON reads it back (tuples as lists, other objects as strings).

    Parameters
    ----------
    value : Any
        JSON-like data.

    Returns
    -------
    Any
    """
    return json.loads(json.dumps(value, default=str))


def check_resume(out_dir: Path, identity: Mapping[str, Any]) -> bool:
    """Whether ``out_dir`` holds this campaign (to resume).

    Parameters
    ----------
    out_dir : Path
        The campaign folder (it need not exist).
    identity : Mapping
        What the campaign's rows depend on (``campaign.json``'s ``identity``).

    Returns
    -------
    bool
        True if it holds this campaign, False if it holds none.

    Raises
    ------
    CampaignError
        If it holds another campaign, or something that is not a campaign of this tool.
    """
    meta_path = out_dir / META_NAME
    csv_path = out_dir / CSV_NAME
    if out_dir.exists() and not out_dir.is_dir():
        raise CampaignError(f"--out {out_dir} is a file, not a folder")
    if not meta_path.exists():
        if csv_path.exists() and csv_path.stat().st_size > 0:
            raise CampaignError(f"{csv_path} exists without {META_NAME}: not a campaign folder of this "
                                f"tool; choose another --out")
        return False
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise CampaignError(f"{meta_path} is unreadable ({exc}); move it away or choose another --out") from None
    if not isinstance(meta, dict) or meta.get("schema") != META_SCHEMA:
        raise CampaignError(f"{meta_path} is not a campaign description of this tool")
    old, new = meta.get("identity", {}), plain(identity)
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            raise CampaignError(f"{out_dir} holds a campaign with another {key} "
                                f"({_short(old.get(key))} there, {_short(new.get(key))} now); resume it "
                                f"with the same settings or choose another --out")
    return True


def _short(value: Any) -> str:
    text = json.dumps(value, default=str)
    return text if len(text) <= 60 else text[:57] + "..."


def lock_folder(out_dir: Path) -> Any:
    """An exclusive lock on the campaign folder (two sweeps must not append to one file).

    Parameters
    ----------
    out_dir : Path
        The campaign folder.

    Returns
    -------
    file object
        The locked lock file: closing it releases the lock.

    Raises
    ------
    CampaignError
        If another process holds the lock.
    """
    import fcntl

    f = open(out_dir / LOCK_NAME, "a")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        raise CampaignError(f"another sweep is writing to {out_dir}; wait for it or choose another --out") from None
    return f
