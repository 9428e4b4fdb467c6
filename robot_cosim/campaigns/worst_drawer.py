"""A second process for a campaign's worst-sample figures, forked before the cluster starts.

The end of ``sweep`` re-runs each controller's worst sample and draws it
(:func:`analysis.figures.worst_plot.plot_worst_sample`, about 0.3 s a figure), which the
command's own process did one after the other once the campaign was over. A Dask client
runs threads, and a process that runs threads must not fork (the child inherits their
locks, not the threads), so :class:`WorstSampleDrawer` forks its process earlier: when the
command still runs one thread, just before it asks for the cluster. The child imports what
it draws with while the cluster starts, then waits for its share of the figures
(:meth:`WorstSampleDrawer.submit`); the command draws the others and the histogram
meanwhile. The child has the command's campaign and system as they were at the fork, so it
re-runs the same samples with the same code and writes the same bytes (each file written
atomically).

Where no second process can be had (one usable core or ``RMPCT_FIGURE_WORKERS=1``:
:func:`analysis.figures.workers.figure_processes`; no ``fork``; threads already running; a
fork that fails) there is no child and :meth:`~WorstSampleDrawer.submit` takes nothing: the
command draws every figure itself. A figure the child did not confirm (it died, or drawing
raised there) is drawn by the command afterwards, so an error is raised where it would have
been without the child.
"""

from __future__ import annotations

import functools
import multiprocessing
import signal
import threading
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from analysis.figures.workers import figure_processes

__all__ = ["JOIN_TIMEOUT_S", "WorstSampleDrawer", "draw_worst_sample", "import_worst_plot", "worst_sample_drawer"]

#: How long closing waits for the child before it is killed [s].
JOIN_TIMEOUT_S = 30.0

#: A figure job: whatever the draw function takes (for ``sweep``: label, variant, sample id).
Job = Any


def _serve(draw: Callable[[Job], None], warm_up: Callable[[], None] | None, conn: Connection,
           parent_end: Connection) -> None:
    """The child: warm up, take one list of jobs, draw them in order, say which were drawn."""
    parent_end.close()
    signal.signal(signal.SIGINT, signal.SIG_DFL)  # Ctrl-C ends it quietly; the command reports it
    if warm_up is not None:
        try:
            warm_up()
        except Exception:  # noqa: BLE001 - only a head start: drawing raises it again, and then here too
            pass
    try:
        jobs = conn.recv()
    except (EOFError, OSError):  # the command ended or gave up on the child
        return
    try:
        for index, job in enumerate(jobs or ()):
            try:
                draw(job)
            except BaseException:  # noqa: BLE001 - the command draws it again and raises what it raises
                break
            conn.send(index)  # each figure confirmed once written: a child that dies later keeps it
        conn.send(None)
    except (OSError, ValueError):  # the command is gone
        pass


class WorstSampleDrawer:
    """A forked process that draws a share of the figure jobs of a finished campaign.

    Parameters
    ----------
    draw : callable
        ``draw(job)`` draws one figure (writing its file); the same function in the child
        and, for what the child did not draw, in this process.
    warm_up : callable, optional
        Called in the child once forked (its imports), before it waits for its jobs.
    """

    def __init__(self, draw: Callable[[Job], None], warm_up: Callable[[], None] | None = None) -> None:
        self._draw = draw
        self._conn: Connection | None = None
        self._process: Any = None
        self._given: list[Job] = []
        if (figure_processes(2) < 2 or "fork" not in multiprocessing.get_all_start_methods()
                or threading.active_count() > 1):
            return
        context = multiprocessing.get_context("fork")
        try:
            parent_end, child_end = context.Pipe()
        except OSError:
            return
        try:
            process = context.Process(target=_serve, args=(draw, warm_up, child_end, parent_end),
                                      name="worst-sample-figures", daemon=True)
            process.start()
        except (OSError, ValueError):
            parent_end.close()
            child_end.close()
            return
        child_end.close()
        self._conn, self._process = parent_end, process

    @property
    def forked(self) -> bool:
        """Whether a child process draws a share of the jobs."""
        return self._conn is not None

    def submit(self, jobs: Sequence[Job]) -> list[Job]:
        """Give the child its share of ``jobs`` (every other one, from the first); return the rest.

        Parameters
        ----------
        jobs : sequence
            The figure jobs, in order.

        Returns
        -------
        list
            The jobs this process draws (all of them when there is no child, or once it was given its share).
        """
        if self._conn is None or self._given:
            return list(jobs)
        share, rest = list(jobs[0::2]), list(jobs[1::2])
        try:
            self._conn.send(share)
        except (OSError, ValueError):
            self.close()
            return list(jobs)
        self._given = share
        return rest

    def finish(self) -> None:
        """Wait for the child's share and draw here whatever it did not draw; then close."""
        given, done = self._given, set()
        if self._conn is not None and given:
            try:
                while (index := self._conn.recv()) is not None:
                    done.add(index)
            except (EOFError, OSError):  # the child died: the figures it did not confirm are drawn here
                pass
        self.close()
        for index, job in enumerate(given):
            if index not in done:
                self._draw(job)

    def close(self) -> None:
        """End the child (it draws nothing more) and reap it."""
        conn, process, self._conn, self._process, self._given = self._conn, self._process, None, None, []
        if conn is not None:
            conn.close()
        if process is not None:
            process.join(JOIN_TIMEOUT_S)
            if process.is_alive():
                process.kill()
                process.join()

    def __enter__(self) -> WorstSampleDrawer:
        return self

    def __exit__(self, kind: object, *rest: object) -> None:
        if kind is not None and self._process is not None and self._process.is_alive():
            self._process.kill()  # the command failed: the child's figures are moot
        self.close()


def worst_sample_drawer(campaign: Any, system: Any, out: Path) -> WorstSampleDrawer:
    """The drawer of ``sweep``: :func:`draw_worst_sample` of this campaign, the child importing matplotlib at once.

    Parameters
    ----------
    campaign, system, out
        As :func:`draw_worst_sample`.

    Returns
    -------
    WorstSampleDrawer
    """
    return WorstSampleDrawer(functools.partial(draw_worst_sample, campaign, system, out), warm_up=import_worst_plot)


def import_worst_plot() -> None:
    """The child's warm-up for ``sweep``: import what a worst-sample figure is drawn with (matplotlib)."""
    import analysis.figures.worst_plot  # noqa: F401


def draw_worst_sample(campaign: Any, system: Any, out: Path, job: tuple[str, str | None, int]) -> None:
    """Re-run a campaign's sample and draw it as ``out/worst_<label>.png`` (nothing if it recorded no rows).

    Parameters
    ----------
    campaign : orchestrator.campaigns.sweep.Campaign
        What ran (its scenario, seed and perturbation re-run the sample).
    system : RobotSystem
        The system (its design draws the figure).
    out : Path
        The campaign folder.
    job : (str, str or None, int)
        The controller's label, its variant and the sample id.
    """
    from analysis.figures.worst_plot import plot_worst_sample
    from orchestrator.campaigns import sweep

    label, variant, sid = job
    result, _ = sweep.rerun_sample(campaign.scenario, variant, sid, campaign.seed, campaign.perturb)
    if result is not None:
        plot_worst_sample(result, system.design, label, sid, out / f"worst_{label}.png")
