"""Interrupts held while an FMU's own code may run, raised where the master's own code runs.

A pythonfmu FMU runs Python inside the importing process, called by its C++ layer. An
exception that a signal handler raises while that code runs (a ``KeyboardInterrupt``, a
command's termination on SIGTERM) does not come back to the master: the C++ layer swallows it,
or turns it into a failed FMI call that the master may never see (a run then ends as if no
signal had come). Python runs a signal handler between any two bytecodes, so a handler
cannot tell from the stack whether a C++ layer is below it.

So the master marks where FMU code may run: :class:`~orchestrator.master.CoSimulation`
loads, initialises, steps, resets and frees its FMUs inside :func:`fmu_calls`. A handler that
finds :func:`inside_fmu_calls` true calls :func:`hold` with its exception instead of raising
it, and the master raises it (:func:`raise_held`) where its own code runs: at the end of
such a block, and between the steps of a run, at least every
:data:`~orchestrator.master.INTERRUPT_CHECK_STEPS` steps and at its progress points (about
every 1 %, for a run that reports its progress). The
cleanup is then what it is for any exception there: the FMUs freed, their files removed.

The state is per thread: a signal handler runs in the main thread, and holds for the FMU
calls of that thread, which raises it; co-simulations in other threads are not concerned.

Ctrl-C is such a signal: :func:`ctrl_c_held` sets :class:`CtrlC` as the handler of SIGINT for a
block (``orchestrator.master.simulate`` and the command line use it), where Python's own
handler is set.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from typing import Any

__all__ = ["CtrlC", "ctrl_c_held", "fmu_calls", "hold", "inside_fmu_calls", "raise_held"]

_state = threading.local()  # depth: the open fmu_calls blocks; held: the interrupt held, if any


def _depth() -> int:
    return getattr(_state, "depth", 0)


@contextlib.contextmanager
def fmu_calls(*, raise_at_end: bool = True) -> Iterator[None]:
    """The block in which FMU code may run: an interrupt held meanwhile is raised when it ends.

    Parameters
    ----------
    raise_at_end : bool
        Raise a held interrupt when the block ends normally (``False``: keep it held, for a
        block whose caller raises it once its own cleanup is done).
    """
    _state.depth = _depth() + 1
    try:
        yield
    finally:
        _state.depth -= 1
    if raise_at_end:
        raise_held()


def inside_fmu_calls() -> bool:
    """Whether FMU code may be running now (a :func:`fmu_calls` block is open).

    Returns
    -------
    bool
    """
    return _depth() > 0


def hold(exc: BaseException) -> None:
    """Keep ``exc`` to be raised at the master's next safe point (the first held one wins).

    Parameters
    ----------
    exc : BaseException
        What a signal handler would have raised.
    """
    if getattr(_state, "held", None) is None:
        _state.held = exc


def raise_held() -> None:
    """Raise the held interrupt, if there is one (it is then no longer held).

    Raises
    ------
    BaseException
        The exception given to :func:`hold`.
    """
    exc = getattr(_state, "held", None)
    if exc is not None:
        _state.held = None
        raise exc


class CtrlC:
    """A SIGINT handler: ``KeyboardInterrupt``, held while FMU code may run.

    The first Ctrl-C inside :func:`fmu_calls` is held (:func:`hold`); one outside them, or a
    second one (the user insists), raises ``KeyboardInterrupt`` where it lands, as Python's own
    handler does. In a process forked from the one that made it (a worker, a figure process),
    it is Python's own handler.

    Attributes
    ----------
    pressed : int
        How many times Ctrl-C came (a failure that follows one is the interruption's).
    """

    def __init__(self) -> None:
        self.pressed = 0
        self._pid = os.getpid()

    def __call__(self, signum: int, frame: Any) -> None:
        """Handle one SIGINT (see the class).

        Raises
        ------
        KeyboardInterrupt
            Outside FMU calls, for a second Ctrl-C, and in a forked process.
        """
        if os.getpid() != self._pid:
            signal.default_int_handler(signum, frame)
        self.pressed += 1
        if self.pressed == 1 and inside_fmu_calls():
            hold(KeyboardInterrupt())
            return
        raise KeyboardInterrupt


@contextlib.contextmanager
def ctrl_c_held() -> Iterator[CtrlC | None]:
    """For the block, :class:`CtrlC` handles SIGINT; the handler before it is set again at the end.

    Only in the main thread (where signal handlers run) and where Python's own handler is set:
    a handler someone else set (the command line's, an application's) and a SIGINT ignored
    (a job started with ``&``) are left as they are.

    Yields
    ------
    CtrlC or None
        The handler set (``None`` where none was).
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield None
        return
    handler, previous = CtrlC(), signal.getsignal(signal.SIGINT)
    try:
        signal.signal(signal.SIGINT, handler)
        yield handler
    finally:
        signal.signal(signal.SIGINT, previous)
