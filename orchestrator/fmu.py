"""A thin wrapper of one FMI 2.0 Co-Simulation FMU instance over ``fmpy.fmi2.FMU2Slave``.

:class:`FMUInstance` extracts the FMU into a folder given by the caller, loads and
instantiates it with a per-instance logger, and offers the FMI life cycle
(``setup_experiment`` → ``set_parameters`` → ``enter_initialization_mode`` →
``exit_initialization_mode`` → ``do_step``… → ``terminate``; ``reset``) with every failing
call turned into :class:`FMUError` (naming the instance, the FMI function, the status and
the FMU's last log messages). :meth:`FMUInstance.close` terminates (if initialised and not
failed), frees the instance and the library, removes the extracted folder and the
``sys.path`` entry pythonfmu adds for it; it is idempotent and safe after errors.

Logging: the instance is created with ``loggingOn=True`` (pythonfmu forwards no message at
all otherwise, not even errors) and a logger callback of its own, which keeps the last
``log_size`` messages and forwards them to the Python logger ``orchestrator.fmu``.
fmpy's ``addLoggerProxy`` (which formats printf-style variadic messages) is *not* used:
it routes every instance of the process to one global callback, and it would run
pythonfmu's plain messages through ``vsnprintf`` (a ``%`` in a message is undefined
behaviour). A C FMU that logs with printf arguments therefore shows its format string.

Fast access for a master loop: value references are resolved once by name
(:meth:`FMUInstance.real_port` and friends give preallocated ctypes buffers), and the raw
FMI functions of the loaded library are exposed with pointer arguments typed as
``c_void_p`` so that a call passes plain integer addresses (``raw_set_real``,
``raw_get_real``, ``raw_get_integer``, ``raw_get_boolean``, ``raw_do_step``, with
``handle`` as the component). They return the FMI status; checking it is the caller's job.
"""

from __future__ import annotations

import collections
import ctypes
import logging
import os
import shutil
import sys
from collections.abc import Iterable, Mapping, Sequence
from ctypes import CFUNCTYPE, c_double, c_int, c_size_t, c_uint, c_void_p
from pathlib import Path
from typing import Any

from .errors import OrchestratorError

__all__ = ["FMUError", "FMUInstance", "Port", "STATUS_LABELS"]

_log = logging.getLogger("orchestrator.fmu")

#: FMU libraries loaded by this process; never unloaded (see FMUInstance.close).
_KEPT_LIBRARIES: list[Any] = []

STATUS_LABELS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LOG_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL,
               logging.INFO)

_ArrayCall = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
_DoStepCall = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)


_SLAVE_CLASS: Any = None


def _slave_class() -> Any:
    """``fmpy.fmi2.FMU2Slave`` whose FMI function signatures are worked out once per process.

    fmpy derives the ctypes signature of every FMI function from its Python annotations
    (``inspect``) each time an FMU is loaded, ~3 ms per load; the signatures are the same
    for every FMU, so the first load records them and later loads only apply them. Should
    fmpy's internals differ from what this expects, every load takes fmpy's own path.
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


def _for_this_platform(member: str) -> bool:
    """Whether to extract an archive member: all but other platforms' binaries."""
    from fmpy import platform

    return not member.startswith("binaries/") or member.startswith(f"binaries/{platform}/")


def status_label(status: int | None) -> str:
    if status is None:
        return "failure"
    return STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else f"illegal status {status}"


class FMUError(OrchestratorError):
    """A failed FMI call (or a failure to load/instantiate an FMU)."""

    def __init__(self, instance: str, function: str, status: int | None,
                 messages: Sequence[str] = (), detail: str | None = None):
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
    """Preallocated value references and value buffer for a fixed list of variables."""

    __slots__ = ("names", "n", "vr", "buf", "vr_addr", "buf_addr")

    def __init__(self, names: Sequence[str], refs: Sequence[int], ctype: Any):
        self.names = tuple(names)
        self.n = len(self.names)
        self.vr = (c_uint * max(1, self.n))(*refs)
        self.buf = (ctype * max(1, self.n))()
        self.vr_addr = ctypes.addressof(self.vr)
        self.buf_addr = ctypes.addressof(self.buf)


class FMUInstance:
    """One instance of an FMI 2.0 Co-Simulation FMU (see the module docstring).

    Parameters
    ----------
        path: the ``.fmu`` file.
        name: the instance name (used in every message).
        unzipdir: the folder to extract into (created if missing); always removed by
            :meth:`close`, which also runs when the constructor fails.
        model_description: an ``fmpy`` ModelDescription of ``path``, if already read.
        log_size: how many of the FMU's last log messages to keep.
    """

    def __init__(self, path: str | os.PathLike, name: str, unzipdir: str | os.PathLike, *,
                 model_description: Any = None, log_size: int = 20, visible: bool = False):
        self.path = Path(path)
        self.name = name
        self.unzipdir = Path(unzipdir)
        self.messages: collections.deque[str] = collections.deque(maxlen=log_size)
        self.errors_logged = 0
        self.state = "new"
        self._fmu = None
        self._closed = False
        self._removed_paths: list[str] = []
        try:
            self._open(model_description, visible)
        except BaseException:
            self.close()
            raise

    # ----------------------------------------------------------------------------------
    # opening and closing

    def _open(self, model_description: Any, visible: bool) -> None:
        from fmpy import calloc, extract, free, read_model_description
        from fmpy.fmi2 import (
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
            fmi2CallbackLoggerTYPE,
        )

        try:
            md = model_description or read_model_description(str(self.path), validate=False)
        except Exception as exc:  # noqa: BLE001
            raise FMUError(self.name, "reading modelDescription.xml", None,
                           detail=f"{self.path}: {exc}") from exc
        if md.coSimulation is None:
            raise FMUError(self.name, "loading", None, detail=f"{self.path} has no Co-Simulation interface")
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}
        self._vr = {v.name: v.valueReference for v in md.modelVariables}

        self.unzipdir.mkdir(parents=True, exist_ok=True)
        self.state = "extracted"
        try:
            extract(str(self.path), str(self.unzipdir), include=_for_this_platform)
        except Exception as exc:  # noqa: BLE001
            raise FMUError(self.name, "extracting", None, detail=f"{self.path}: {exc}") from exc

        cwd = os.getcwd()  # fmpy changes into the library folder and may not change back
        try:
            self._fmu = _slave_class()(guid=md.guid, unzipDirectory=str(self.unzipdir),
                                  modelIdentifier=md.coSimulation.modelIdentifier,
                                  instanceName=self.name)
        except Exception as exc:  # noqa: BLE001
            raise FMUError(self.name, "loading the shared library", None, detail=str(exc)) from exc
        finally:
            os.chdir(cwd)
        self.state = "loaded"

        callbacks = fmi2CallbackFunctions()
        self._logger_fn = fmi2CallbackLoggerTYPE(self._on_log)  # must outlive the instance
        callbacks.logger = self._logger_fn
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._callbacks = callbacks
        self._call_fmpy("fmi2Instantiate", self._fmu.instantiate, visible=visible,
                        callbacks=callbacks, loggingOn=True)
        self.state = "instantiated"

        dll = self._fmu.dll
        self.handle = self._fmu.component
        self.raw_set_real = _ArrayCall(("fmi2SetReal", dll))
        self.raw_get_real = _ArrayCall(("fmi2GetReal", dll))
        self.raw_get_integer = _ArrayCall(("fmi2GetInteger", dll))
        self.raw_get_boolean = _ArrayCall(("fmi2GetBoolean", dll))
        self.raw_do_step = _DoStepCall(("fmi2DoStep", dll))

    def close(self) -> None:
        """Terminate (when initialised and not failed), free, remove the extracted folder.

        Idempotent; never raises (problems are logged at debug level).
        """
        if self._closed:
            return
        self._closed = True
        fmu = self._fmu
        if fmu is not None and self.state in ("initialization", "initialized"):
            try:
                fmu.terminate()
            except Exception as exc:  # noqa: BLE001
                _log.debug("%s: fmi2Terminate failed while closing: %s", self.name, exc)
        if fmu is not None and self.state != "loaded":
            try:
                fmu.fmi2FreeInstance(fmu.component)
            except Exception as exc:  # noqa: BLE001
                _log.debug("%s: fmi2FreeInstance failed while closing: %s", self.name, exc)
        if fmu is not None:
            # The shared library is deliberately NOT unloaded. Python objects that a pythonfmu
            # FMU creates (its slave, whose variables form reference cycles, and objects the
            # C++ layer keeps) can outlive fmi2FreeInstance and be collected at any later time;
            # once the library is unmapped the collector runs into freed code and the process
            # crashes (seen with pythonfmu 0.7). A loaded library costs ~0.4 MB; campaigns load
            # each FMU once per worker and reset it between samples.
            _KEPT_LIBRARIES.append(fmu.dll)
        self._fmu = None
        for attr in ("raw_set_real", "raw_get_real", "raw_get_integer", "raw_get_boolean",
                     "raw_do_step"):
            self.__dict__.pop(attr, None)
        self.state = "closed"
        self._forget_sys_path()
        shutil.rmtree(self.unzipdir, ignore_errors=True)

    def _forget_sys_path(self) -> None:
        # pythonfmu puts <unzipdir>/resources at the front of sys.path and never removes it
        root = os.path.normcase(os.path.abspath(self.unzipdir))
        keep = []
        for entry in sys.path:
            norm = os.path.normcase(os.path.abspath(entry)) if entry else entry
            if norm and (norm == root or norm.startswith(root + os.sep)):
                self._removed_paths.append(entry)
            else:
                keep.append(entry)
        sys.path[:] = keep

    def __enter__(self) -> FMUInstance:
        return self

    def __exit__(self, *exc_info: Any) -> None:
        self.close()

    def __del__(self) -> None:  # last resort; close() is the way
        try:
            self.close()
        except Exception:  # noqa: BLE001
            pass

    # ----------------------------------------------------------------------------------
    # logging and errors

    def _on_log(self, env: Any, instance: bytes | None, status: int, category: bytes | None,
                message: bytes | None) -> None:
        try:
            text = message.decode("utf-8", "replace") if message else ""
            label = status_label(status).upper()
            one_line = " ".join(part.strip() for part in text.splitlines() if part.strip())
            self.messages.append(f"[{label}] {one_line}")
            if status >= 3:
                self.errors_logged += 1
            level = _LOG_LEVELS[status] if 0 <= status < len(_LOG_LEVELS) else logging.ERROR
            _log.log(level, "%s: %s", self.name, text)
        except Exception:  # noqa: BLE001 - never raise into the FMU
            pass

    def last_messages(self, n: int = 5) -> list[str]:
        """The FMU's last ``n`` log messages (oldest first)."""
        return list(self.messages)[-n:] if n > 0 else []

    def error(self, function: str, status: int | None, detail: str | None = None,
              n_messages: int = 5) -> FMUError:
        """An :class:`FMUError` for this instance; marks the instance failed for ``status >= error``."""
        if status is not None and status >= 3:
            self.state = "error"
        return FMUError(self.name, function, status, self.last_messages(n_messages), detail)

    def _call_fmpy(self, function: str, call: Any, *args: Any, **kwargs: Any) -> Any:
        from fmpy.fmi1 import FMICallException

        if self._fmu is None:
            raise FMUError(self.name, function, None, detail="the instance is closed")
        try:
            return call(*args, **kwargs)
        except FMICallException as exc:
            raise self.error(function, exc.status) from None
        except Exception as exc:  # noqa: BLE001 - e.g. "Failed to instantiate model"
            raise self.error(function, None, detail=str(exc)) from exc

    # ----------------------------------------------------------------------------------
    # life cycle

    def setup_experiment(self, start_time: float = 0.0, stop_time: float | None = None,
                         tolerance: float | None = None) -> None:
        self._call_fmpy("fmi2SetupExperiment", self._fmu.setupExperiment if self._fmu else None,
                        tolerance=tolerance, startTime=start_time, stopTime=stop_time)

    def _initialisation_call(self, function: str, call: Any) -> None:
        # An FMU that logs an error (or worse) during initialisation has failed, whatever
        # status it returns: pythonfmu slaves can only report errors there by logging them
        # (a Python exception would become fmi2Fatal, and pythonfmu 0.7's handling of it
        # corrupts the interpreter's heap).
        before = self.errors_logged
        self._call_fmpy(function, call)
        if self.errors_logged > before:
            raise self.error(function, 3, detail="the FMU logged an error")

    def enter_initialization_mode(self) -> None:
        self._initialisation_call("fmi2EnterInitializationMode",
                                  self._fmu.enterInitializationMode if self._fmu else None)
        self.state = "initialization"

    def exit_initialization_mode(self) -> None:
        self._initialisation_call("fmi2ExitInitializationMode",
                                  self._fmu.exitInitializationMode if self._fmu else None)
        self.state = "initialized"

    def do_step(self, t: float, h: float) -> None:
        status = self.raw_do_step(self.handle, t, h, 1)
        if status > 1:
            raise self.error("fmi2DoStep", status, detail=f"at t = {t:.9g} s")

    def terminate(self) -> None:
        self._call_fmpy("fmi2Terminate", self._fmu.terminate if self._fmu else None)
        self.state = "terminated"

    def reset(self) -> None:
        """fmi2Reset: back to the instantiated state (pythonfmu re-creates the slave object)."""
        self._call_fmpy("fmi2Reset", self._fmu.reset if self._fmu else None)
        self.state = "instantiated"

    # ----------------------------------------------------------------------------------
    # values by name

    def value_reference(self, name: str) -> int:
        try:
            return self._vr[name]
        except KeyError:
            raise KeyError(f"component '{self.name}' ({self.path.name}) has no variable '{name}'") from None

    def real_port(self, names: Sequence[str]) -> Port:
        return Port(names, [self.value_reference(n) for n in names], c_double)

    def integer_port(self, names: Sequence[str]) -> Port:
        """Also for Enumeration variables."""
        return Port(names, [self.value_reference(n) for n in names], c_int)

    def boolean_port(self, names: Sequence[str]) -> Port:
        return Port(names, [self.value_reference(n) for n in names], c_int)

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        refs = [self.value_reference(n) for n in names]
        self._call_fmpy("fmi2SetReal", self._fmu.setReal if self._fmu else None, refs,
                        [float(v) for v in values])

    def get_real(self, names: Sequence[str]) -> list[float]:
        refs = [self.value_reference(n) for n in names]
        return self._call_fmpy("fmi2GetReal", self._fmu.getReal if self._fmu else None, refs)

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set start values by name, each with the setter of its declared type."""
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        convert = {"Real": float, "Integer": int, "Enumeration": int, "Boolean": bool, "String": str}
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None:
                raise self.error("setting parameters", None,
                                 detail=f"no variable '{name}' in {self.path.name}")
            refs, vals = groups.setdefault(var.type, ([], []))
            refs.append(var.valueReference)
            vals.append(convert.get(var.type, lambda v: v)(value))
        fmu = self._fmu
        setters = {"Real": ("fmi2SetReal", fmu.setReal), "Integer": ("fmi2SetInteger", fmu.setInteger),
                   "Enumeration": ("fmi2SetInteger", fmu.setInteger),
                   "Boolean": ("fmi2SetBoolean", fmu.setBoolean), "String": ("fmi2SetString", fmu.setString)}
        for vtype, (refs, vals) in groups.items():
            if vtype not in setters:
                raise self.error("setting parameters", None, detail=f"cannot set {vtype} variables")
            fname, setter = setters[vtype]
            if vtype == "Boolean":
                vals = [1 if v else 0 for v in vals]
            self._call_fmpy(fname, setter, refs, vals)
