"""FMI 2.0 definitions and fmpy plumbing shared by :mod:`orchestrator.fmu` and the master.

- :class:`Fmi2Status`, the status codes of the FMI 2.0 functions, named once, with
  :data:`WORST_SUCCESS` (a call returning anything above it failed) and
  :func:`status_label`; :class:`FMUError`, a failed FMI call;
- :class:`Port`, preallocated value references and buffers for a fixed list of variables;
- the ctypes prototypes of the raw array calls (``fmi2SetReal``/``fmi2GetReal``/...) and of
  ``fmi2DoStep``, with pointer arguments typed as ``c_void_p`` so that a call passes plain
  integer addresses;
- :func:`slave_class`, ``fmpy.fmi2.FMU2Slave`` with its FMI signatures worked out once per
  process, and :func:`for_this_platform`, the extraction filter.
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Sequence
from ctypes import CFUNCTYPE, c_double, c_int, c_size_t, c_uint, c_void_p
from enum import IntEnum
from typing import Any

from .errors import OrchestratorError

__all__ = ["STATUS_LABELS", "WORST_SUCCESS", "ArrayCall", "DoStepCall", "FMUError", "Fmi2Status", "Port",
           "for_this_platform", "log_level", "slave_class", "status_label"]


class Fmi2Status(IntEnum):
    """The ``fmi2Status`` values the FMI 2.0 functions return."""

    OK = 0
    WARNING = 1
    DISCARD = 2
    ERROR = 3
    FATAL = 4
    PENDING = 5


#: The worst status of a call that succeeded (fmi2Warning); any greater one is a failure.
WORST_SUCCESS = int(Fmi2Status.WARNING)

#: The statuses' names as messages show them, indexed by status.
STATUS_LABELS = tuple(status.name.lower() for status in Fmi2Status)

_LOG_LEVELS = {Fmi2Status.OK: logging.DEBUG, Fmi2Status.WARNING: logging.WARNING,
               Fmi2Status.DISCARD: logging.WARNING, Fmi2Status.ERROR: logging.ERROR,
               Fmi2Status.FATAL: logging.CRITICAL, Fmi2Status.PENDING: logging.INFO}

#: ``fmi2Status f(fmi2Component, const fmi2ValueReference[], size_t, <value>[])``, addresses as ints.
ArrayCall = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
#: ``fmi2Status fmi2DoStep(fmi2Component, fmi2Real t, fmi2Real step, fmi2Boolean noSetFMUStatePriorToCurrentPoint)``.
DoStepCall = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)


def status_label(status: int | None) -> str:
    """The name of an FMI status for messages (``"discard"``, ...).

    Parameters
    ----------
    status : int or None
        The status a call returned; ``None`` for a failure without a status.

    Returns
    -------
    str
        ``"failure"`` for ``None``, ``"illegal status N"`` for a value FMI does not define.
    """
    if status is None:
        return "failure"
    return STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else f"illegal status {status}"


def log_level(status: int) -> int:
    """The ``logging`` level of an FMU log message of status ``status``.

    Parameters
    ----------
    status : int
        The status the FMU gave the message.

    Returns
    -------
    int
        ``logging.ERROR`` for a value FMI does not define.
    """
    return _LOG_LEVELS.get(status, logging.ERROR)


class FMUError(OrchestratorError):
    """A failed FMI call (or a failure to load/instantiate an FMU).

    Parameters
    ----------
    instance : str
        The instance's name.
    function : str
        The FMI function (or the step: ``"loading"``, ``"extracting"``, ...).
    status : int or None
        The status the call returned (``None``: it failed without one).
    messages : sequence of str, optional
        The FMU's last log messages.
    detail : str, optional
        What went wrong, when the status does not say it.
    """

    def __init__(self, instance: str, function: str, status: int | None,
                 messages: Sequence[str] = (), detail: str | None = None) -> None:
        self.instance = instance
        self.function = function
        self.status = status
        self.messages = list(messages)
        self.detail = detail
        text = f"component '{instance}': {function} failed"
        if status is not None:
            text += f" with status {status_label(status)}"
        if detail:
            text += f" ({detail})"
        if self.messages:
            text += "; FMU log: " + " | ".join(self.messages)
        super().__init__(text)


class Port:
    """Preallocated value references and value buffer for a fixed list of variables.

    Parameters
    ----------
    names : sequence of str
        The variables (their number is :attr:`n`).
    refs : sequence of int
        Their value references.
    ctype : ctypes type
        The element type of the buffer (``c_double``, ``c_int``).

    Attributes
    ----------
    n : int
        The number of variables.
    vr, buf : ctypes arrays
        The value references and the values (at least one element each).
    vr_addr, buf_addr : int
        Their addresses, for the raw calls.
    """

    __slots__ = ("n", "vr", "buf", "vr_addr", "buf_addr")

    def __init__(self, names: Sequence[str], refs: Sequence[int], ctype: Any) -> None:
        self.n = len(names)
        self.vr = (c_uint * max(1, self.n))(*refs)
        self.buf = (ctype * max(1, self.n))()
        self.vr_addr = ctypes.addressof(self.vr)
        self.buf_addr = ctypes.addressof(self.buf)


_SLAVE_CLASS: Any = None


def slave_class() -> Any:
    """``fmpy.fmi2.FMU2Slave`` whose FMI function signatures are worked out once per process.

    fmpy derives the ctypes signature of every FMI function from its Python annotations
    (``inspect``) each time an FMU is loaded, ~3 ms per load; the signatures are the same
    for every FMU, so the first load records them and later loads only apply them. Should
    fmpy's internals differ from what this expects, every load takes fmpy's own path.

    Returns
    -------
    type
        A subclass of ``fmpy.fmi2.FMU2Slave``.
    """
    global _SLAVE_CLASS
    if _SLAVE_CLASS is not None:
        return _SLAVE_CLASS
    from fmpy.fmi2 import FMU2Slave

    class FMU2SlaveWithCachedSignatures(FMU2Slave):  # fmpy keys on the "FMU2" prefix
        _signatures: dict[str, tuple] | None = None

        def _loadFunctions(self) -> None:  # noqa: N802 - fmpy's name
            cls = type(self)
            functions = getattr(self, "_functions", None)
            if cls._signatures is None or not isinstance(functions, dict):
                super()._loadFunctions()
                functions = getattr(self, "_functions", None)
                if isinstance(functions, dict) and functions:
                    cls._signatures = {name: (f.argnames, f.argtypes, f.restype) for name, f in functions.items()}
                return
            for name, (argnames, argtypes, restype) in cls._signatures.items():
                c_fun = getattr(self.dll, name)
                c_fun.argnames, c_fun.argtypes, c_fun.restype = argnames, argtypes, restype
                functions[name] = c_fun

    _SLAVE_CLASS = FMU2SlaveWithCachedSignatures
    return _SLAVE_CLASS


def for_this_platform(member: str) -> bool:
    """Whether to extract an archive member: all but other platforms' binaries.

    Parameters
    ----------
    member : str
        The member's name in the FMU archive.

    Returns
    -------
    bool
    """
    from fmpy import platform

    return not member.startswith("binaries/") or member.startswith(f"binaries/{platform}/")
