"""A thin wrapper of one FMI 2.0 Co-Simulation FMU instance over ``fmpy.fmi2.FMU2Slave``.

:class:`FMUInstance` extracts the FMU into a folder given by the caller (a pythonfmu FMU into
one whose resource URI pythonfmu reads right, :mod:`orchestrator.fmu_resources`), loads and
instantiates it with a per-instance logger, and offers the FMI life cycle
(``setup_experiment`` → ``set_parameters`` → ``enter_initialization_mode`` →
``exit_initialization_mode`` → ``do_step``…; ``reset``) with every failing call turned into
:class:`FMUError` (naming the instance, the FMI function, the status and the FMU's last log
messages). :meth:`FMUInstance.close` terminates (if initialised and not failed), frees the
instance and the library, removes the extracted folder and the ``sys.path`` entry
pythonfmu adds for it; it is idempotent and safe after errors.

Logging: the instance is created with ``loggingOn=True`` (pythonfmu forwards no message at
all otherwise, not even errors) and a logger callback of its own, which keeps the last
``log_size`` messages and forwards them to the Python logger ``orchestrator.fmu``.
fmpy's ``addLoggerProxy`` (which formats printf-style variadic messages) is *not* used:
it routes every instance of the process to one global callback, and it would run
pythonfmu's plain messages through ``vsnprintf`` (a ``%`` in a message is undefined
behaviour). A C FMU that logs with printf arguments therefore shows its format string.

Fast access for a master loop: value references are resolved once by name
(:meth:`FMUInstance.real_port` and friends give preallocated ctypes buffers, a
:class:`~orchestrator.fmi.Port`), and the raw FMI functions of the loaded library are
exposed with pointer arguments typed as ``c_void_p`` so that a call passes plain integer
addresses (``raw_set_real``, ``raw_get_real``, ``raw_get_integer``, ``raw_get_boolean``,
``raw_do_step``, with ``handle`` as the component). They return the FMI status
(:class:`~orchestrator.fmi.Fmi2Status`); checking it is the caller's job.

The module stays over 400 lines because it is one class, :class:`FMUInstance`, whose life
cycle, logging and value access share the instance's state (the FMI definitions it builds
on are in :mod:`orchestrator.fmi`).
"""

from __future__ import annotations

import collections
import logging
import os
import shutil
import sys
from collections.abc import Iterable, Mapping, Sequence
from ctypes import c_double, c_int
from pathlib import Path
from typing import Any

from .fmi import (
    STATUS_LABELS,
    WORST_SUCCESS,
    ArrayCall,
    DoStepCall,
    Fmi2Status,
    FMUError,
    Port,
    for_this_platform,
    log_level,
    slave_class,
    status_label,
)
from .fmu_resources import is_pythonfmu, pythonfmu_extraction_folder, pythonfmu_resources_problem

__all__ = ["FMUError", "FMUInstance", "Fmi2Status", "Port", "STATUS_LABELS", "WORST_SUCCESS", "status_label"]

_log = logging.getLogger("orchestrator.fmu")

#: FMU libraries loaded by this process; never unloaded (see FMUInstance.close).
_KEPT_LIBRARIES: list[Any] = []


class FMUInstance:
    """One instance of an FMI 2.0 Co-Simulation FMU (see the module docstring).

    Parameters
    ----------
    path : path-like
        The ``.fmu`` file.
    name : str
        The instance name (used in every message).
    unzipdir : path-like
        The folder to extract into (created if missing); always removed by :meth:`close`,
        which also runs when the constructor fails. A pythonfmu FMU goes into a folder of its
        own in a temporary folder instead when pythonfmu would misread the resource URI of
        this one (:func:`~orchestrator.fmu_resources.pythonfmu_extraction_folder`: a path
        with a character a URI escapes, but spaces); :attr:`unzipdir` is the folder used.
    model_description : fmpy ModelDescription, optional
        The model description of ``path``, if already read.
    log_size : int, optional
        How many of the FMU's last log messages to keep.
    visible : bool, optional
        Passed to ``fmi2Instantiate``.

    Raises
    ------
    FMUError
        If the FMU cannot be read, extracted, loaded or instantiated.
    """

    def __init__(self, path: str | os.PathLike, name: str, unzipdir: str | os.PathLike, *,
                 model_description: Any = None, log_size: int = 20, visible: bool = False) -> None:
        self.path = Path(path)
        self.name = name
        self.unzipdir = Path(os.path.abspath(unzipdir))  # a file URI needs an absolute path
        self.messages: collections.deque[str] = collections.deque(maxlen=log_size)
        self.errors_logged = 0
        self.state = "new"
        self._fmu = None
        self._closed = False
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

        pythonfmu = is_pythonfmu(self.path)
        try:
            if pythonfmu:  # its binary segfaults on a resource URI it misreads
                self.unzipdir = pythonfmu_extraction_folder(self.unzipdir)
            self.unzipdir.mkdir(parents=True, exist_ok=True)
            self.state = "extracted"
            extract(str(self.path), str(self.unzipdir), include=for_this_platform)
            (self.unzipdir / "resources").mkdir(exist_ok=True)  # the folder the resource URI names
        except Exception as exc:  # noqa: BLE001
            raise FMUError(self.name, "extracting", None, detail=f"{self.path}: {exc}") from exc
        problem = pythonfmu_resources_problem(self.unzipdir / "resources") if pythonfmu else None
        if problem:
            raise FMUError(self.name, "fmi2Instantiate", None, detail=f"not called: {problem}")

        cwd = os.getcwd()  # fmpy changes into the library folder and may not change back
        try:
            self._fmu = slave_class()(guid=md.guid, unzipDirectory=str(self.unzipdir),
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
        self.raw_set_real = ArrayCall(("fmi2SetReal", dll))
        self.raw_get_real = ArrayCall(("fmi2GetReal", dll))
        self.raw_get_integer = ArrayCall(("fmi2GetInteger", dll))
        self.raw_get_boolean = ArrayCall(("fmi2GetBoolean", dll))
        self.raw_do_step = DoStepCall(("fmi2DoStep", dll))

    def close(self) -> None:
        """Terminate (when initialised and not failed), free, remove the extracted folder.

        An instance still in initialization mode (another FMU failed to initialise) is freed
        without fmi2Terminate, which FMI 2.0 allows only after the initialisation (the calling-sequence table).
        Idempotent; never raises (problems are logged at debug level).
        """
        if self._closed:
            return
        self._closed = True
        fmu = self._fmu
        if fmu is not None and self.state == "initialised":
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
            if not (norm and (norm == root or norm.startswith(root + os.sep))):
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
            if status >= Fmi2Status.ERROR:
                self.errors_logged += 1
            _log.log(log_level(status), "%s: %s", self.name, text)
        except Exception:  # noqa: BLE001 - never raise into the FMU
            pass

    def last_messages(self, n: int = 5) -> list[str]:
        """The FMU's last log messages.

        Parameters
        ----------
        n : int, optional
            How many.

        Returns
        -------
        list of str
            Oldest first, each ``"[STATUS] text"`` on one line.
        """
        return list(self.messages)[-n:] if n > 0 else []

    def error(self, function: str, status: int | None, detail: str | None = None,
              n_messages: int = 5) -> FMUError:
        """An :class:`FMUError` for this instance; marks the instance failed for ``status >= error``.

        Parameters
        ----------
        function : str
            The FMI function that failed.
        status : int or None
            The status it returned.
        detail : str, optional
            What went wrong, when the status does not say it.
        n_messages : int, optional
            How many of the FMU's last log messages the error carries.

        Returns
        -------
        FMUError
            The error, to raise.
        """
        if status is not None and status >= Fmi2Status.ERROR:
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
        """fmi2SetupExperiment.

        Parameters
        ----------
        start_time : float, optional
            The start time [s].
        stop_time, tolerance : float, optional
            The stop time [s] and the tolerance, if defined.

        Raises
        ------
        FMUError
            If the call fails.
        """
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
            raise self.error(function, Fmi2Status.ERROR, detail="the FMU logged an error")

    def enter_initialization_mode(self) -> None:
        """fmi2EnterInitializationMode; :class:`FMUError` if it fails or the FMU logs an error."""
        self._initialisation_call("fmi2EnterInitializationMode",
                                  self._fmu.enterInitializationMode if self._fmu else None)
        self.state = "initialization"

    def exit_initialization_mode(self) -> None:
        """fmi2ExitInitializationMode; :class:`FMUError` if it fails or the FMU logs an error."""
        self._initialisation_call("fmi2ExitInitializationMode",
                                  self._fmu.exitInitializationMode if self._fmu else None)
        self.state = "initialised"

    def do_step(self, t: float, step: float) -> None:
        """fmi2DoStep from ``t`` over ``step`` (the master loop calls :attr:`raw_do_step` itself).

        Parameters
        ----------
        t : float
            The current communication point [s].
        step : float
            The communication step [s].

        Raises
        ------
        FMUError
            If the call returns a status worse than warning.
        """
        status = self.raw_do_step(self.handle, t, step, 1)
        if status > WORST_SUCCESS:
            raise self.error("fmi2DoStep", status, detail=f"at t = {t:.9g} s")

    def reset(self) -> None:
        """fmi2Reset: back to the instantiated state (pythonfmu re-creates the slave object).

        :class:`FMUError` if the call fails.
        """
        self._call_fmpy("fmi2Reset", self._fmu.reset if self._fmu else None)
        self.state = "instantiated"

    # ----------------------------------------------------------------------------------
    # values by name

    def value_reference(self, name: str) -> int:
        """The value reference of variable ``name``.

        Parameters
        ----------
        name : str
            The variable.

        Returns
        -------
        int

        Raises
        ------
        KeyError
            If the FMU has no such variable.
        """
        try:
            return self._vr[name]
        except KeyError:
            raise KeyError(f"component '{self.name}' ({self.path.name}) has no variable '{name}'") from None

    def _port(self, names: Sequence[str], ctype: Any) -> Port:
        return Port(names, [self.value_reference(n) for n in names], ctype)

    def real_port(self, names: Sequence[str]) -> Port:
        """A :class:`~orchestrator.fmi.Port` of Real variables (for the raw calls).

        Parameters
        ----------
        names : sequence of str
            The variables.

        Returns
        -------
        Port

        Raises
        ------
        KeyError
            If the FMU lacks one of them.
        """
        return self._port(names, c_double)

    def integer_port(self, names: Sequence[str]) -> Port:
        """:meth:`real_port` for Integer (and Enumeration) variables (``c_int`` values)."""
        return self._port(names, c_int)

    def boolean_port(self, names: Sequence[str]) -> Port:
        """:meth:`real_port` for Boolean variables (``c_int`` values, 0 or 1)."""
        return self._port(names, c_int)

    def set_real(self, names: Sequence[str], values: Iterable[float]) -> None:
        """fmi2SetReal by name.

        Parameters
        ----------
        names : sequence of str
            The variables.
        values : iterable of float
            Their values.

        Raises
        ------
        KeyError
            If the FMU lacks a variable.
        FMUError
            If the call fails (or the instance is closed).
        """
        refs = [self.value_reference(n) for n in names]
        self._call_fmpy("fmi2SetReal", self._fmu.setReal if self._fmu else None, refs,
                        [float(v) for v in values])

    def get_real(self, names: Sequence[str]) -> list[float]:
        """fmi2GetReal of the variables ``names``; raises as :meth:`set_real` does."""
        refs = [self.value_reference(n) for n in names]
        return self._call_fmpy("fmi2GetReal", self._fmu.getReal if self._fmu else None, refs)

    def get_integer(self, names: Sequence[str]) -> list[int]:
        """fmi2GetInteger of the variables ``names``; raises as :meth:`set_real` does."""
        refs = [self.value_reference(n) for n in names]
        return self._call_fmpy("fmi2GetInteger", self._fmu.getInteger if self._fmu else None, refs)

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        """Set start values by name, each with the setter of its declared type.

        Parameters
        ----------
        values : Mapping
            Variable name -> value (converted to the variable's type).

        Raises
        ------
        FMUError
            If a variable is unknown, of a type that cannot be set, or a call fails.
        """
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
