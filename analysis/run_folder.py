"""What an earlier run left in a run folder that a new run does not write.

A run folder (``python -m orchestrator run --out DIR``, :meth:`robot_cosim.Study.write`) holds
``design.json``, one folder per controller with ``signals.csv`` and ``summary.json``, the
report's figures and ``report.md``; every summary a run writes records the run's
``settings.run_id``. When a new run is written into the folder of an earlier one,
:func:`earlier_run_leftovers` names what is left of the earlier run: the two files of each
controller folder it wrote that the new run did not (a folder whose ``summary.json`` records a
``run_id`` and the folder's variant: another folder, a copy under another name or a link is
none), those folders, to be removed if nothing else is in them, and the figures of its report
the new report does not draw (``stop.png``, ``arm.gif``).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable
from pathlib import Path

from .figures.render import ANIMATION_FILE, FIGURE_FILES, STOP_FIGURE
from .report import SIGNALS_FILE, SUMMARY_FILE

__all__ = ["earlier_run_leftovers", "new_run_id"]


def new_run_id() -> str:
    """An id for the summaries of one run: the time, this process and a counter's last digits."""
    return f"{time.strftime('%Y-%m-%dT%H:%M:%S')}-{os.getpid()}-{time.perf_counter_ns() % 10**6:06d}"


def _of_a_run(folder: Path) -> bool:
    """Whether ``folder`` is a controller folder as a run wrote it (its summary: a ``run_id``, its variant)."""
    try:
        settings = json.loads((folder / SUMMARY_FILE).read_text()).get("settings")
    except (OSError, ValueError, AttributeError):
        return False
    return (isinstance(settings, dict) and "run_id" in settings and (settings.get("variant") or "run") == folder.name
            and (folder / SIGNALS_FILE).is_file())


def earlier_run_leftovers(out: Path, written: Iterable[str]) -> list[Path]:
    """The files an earlier run left in ``out`` that the run just written there did not, then their folders.

    Parameters
    ----------
    out : Path
        The run folder.
    written : iterable of str
        The names of the entries the new run wrote into ``out``.

    Returns
    -------
    list of Path
        Files to remove, then folders to remove when empty (none a link).
    """
    written = set(written)
    folders = [p for p in sorted(out.iterdir()) if p.name not in written and p.is_dir() and not p.is_symlink()
               and _of_a_run(p)]
    figures = [out / name for name in (*FIGURE_FILES, STOP_FIGURE, ANIMATION_FILE) if name not in written]
    return ([f / name for f in folders for name in (SUMMARY_FILE, SIGNALS_FILE)]
            + [f for f in figures if f.is_file() and not f.is_symlink()] + folders)
