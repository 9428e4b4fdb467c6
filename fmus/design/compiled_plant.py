"""The real plant for the design's sampling, stepped by the native Plant5R's C twin.

The design integrates the real robot some 200,000 times (W, each loop delay's W and V, the
monitor's jerk bound), and :class:`fmus.runtime.plant.RobotPlant`'s pure-Python RK4 is most of
its processor time. :func:`design_plant` returns a plant with RobotPlant's interface whose
:meth:`~CompiledPlant.step` runs ``robot_plant_step`` of ``fmus/native/robot_plant.c``, the C
mirror of ``plant.py`` written operation for operation (the native FMUs' differential tests hold
the two equal bit for bit; ``tests/design/test_compiled_plant.py`` holds this plant to it on
the design's own kind of samples, failures included, and the design file made with it to the
one made without it). Everything else of the plant (its checks, the encoders) stays Python.

The C is compiled once per machine with the native FMUs' flags (``-ffp-contract=off``: no fused
multiply-adds, the operations Python does) against the system's own ``libm``, the one Python's
``math`` calls, by :func:`orchestrator.native_library.cached_library` (into
``$XDG_CACHE_HOME/rmpct-5r/design_plant/``, keyed by the two sources, every header of
``fmus/native`` and the generated ``runtime_data.h``). Where it cannot be built (no compiler, a
failed build, a cache that cannot be written) the design uses the Python plant and says so once
per process (a :class:`RuntimeWarning`; the design loads the library before it starts its
workers): the same numbers, slower. :data:`PLANT_VARIABLE` ``= python`` chooses the Python plant
without trying.
"""

from __future__ import annotations

import ctypes
import dataclasses
import os

from orchestrator.native_library import LoadedOnce, cached_library

from ..runtime.plant import RobotPlant
from ..runtime.robot import ELBOWS_OUT, KinematicsError, RobotParameters

__all__ = ["PLANT_VARIABLE", "STATE_NOT_FINITE", "CompiledPlant", "design_plant", "plant_library"]

#: The environment variable that chooses the Python plant (``python``).
PLANT_VARIABLE = "RMPCT_DESIGN_PLANT"
#: The native sources compiled (``fmus/native``); every header there is given to the build.
SOURCES = ("robot5r.c", "robot_plant.c")
#: ``ROBOT_STATE_NOT_FINITE`` of ``robot_plant.h``: the one code that is not a pose the mechanism cannot take.
STATE_NOT_FINITE = 102


class _Parameters(ctypes.Structure):
    """``RobotParameters`` of ``robot5r.h``: the Python dataclass's fields, in order, as doubles."""

    _fields_ = [(f.name, ctypes.c_double) for f in dataclasses.fields(RobotParameters)]


_State = ctypes.c_double * 4


def _load() -> ctypes.CDLL:
    from ..builder.native_data import HEADER_NAME, runtime_data_header
    from ..builder.native_fmu import CFLAGS, NATIVE_DIR

    files = {path.name: path.read_bytes() for path in sorted(NATIVE_DIR.glob("*.h"))}
    files.update({name: (NATIVE_DIR / name).read_bytes() for name in SOURCES})
    files[HEADER_NAME] = runtime_data_header().encode()
    flags = tuple(flag for flag in CFLAGS if flag != "-fvisibility=hidden")
    library = ctypes.CDLL(str(cached_library("design_plant", files, SOURCES, flags)))
    library.robot_plant_step.argtypes = [ctypes.POINTER(_Parameters), ctypes.POINTER(ctypes.c_double),
                                         ctypes.c_double, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    library.robot_plant_step.restype = ctypes.c_int
    library.robot_error_text.argtypes = [ctypes.c_int]
    library.robot_error_text.restype = ctypes.c_char_p
    return library


_PLANT = LoadedOnce(_load, "step", "the design samples with the Python plant", PLANT_VARIABLE,
                    errors=(Exception,))  # whatever the build raised, the Python plant serves


def plant_library() -> ctypes.CDLL | None:
    """The compiled step, built on first use; ``None`` (and a warning, once) where it cannot be.

    Returns
    -------
    ctypes.CDLL or None
        ``None`` also when :data:`PLANT_VARIABLE` chooses the Python plant.
    """
    if os.environ.get(PLANT_VARIABLE, "").strip().lower() == "python":
        return None
    return _PLANT.get()


def forget_library() -> None:
    """Forget the loaded library and any failure, so that the next use looks again (for tests)."""
    _PLANT.forget()


class CompiledPlant(RobotPlant):
    """:class:`~fmus.runtime.plant.RobotPlant` whose :meth:`step` is the native C twin's.

    Parameters
    ----------
    library : ctypes.CDLL
        :func:`plant_library`'s.
    params, x0, y0, substeps
        As :class:`~fmus.runtime.plant.RobotPlant`'s (its working mode is "elbows out", the C's).
        The parameters are copied for the C once: ``params`` is not to be replaced afterwards.
    """

    def __init__(self, library: ctypes.CDLL, params: RobotParameters, x0: float, y0: float,
                 substeps: int = 1) -> None:
        super().__init__(params, x0, y0, substeps, ELBOWS_OUT)
        self._library = library
        self._step = library.robot_plant_step
        self._params = _Parameters(*dataclasses.astuple(params))
        self._buffer = _State()

    def step(self, tau1: float, tau2: float, dt: float) -> tuple[float, float, float, float]:
        """Advance the state by ``dt`` with the torques held: :meth:`fmus.runtime.plant.RobotPlant.step`, in C.

        The parameters, the result and the exceptions are the Python step's: a state out of reach or
        singular on the way is a :class:`KinematicsError` (with the C's text of it), a non-finite one a
        :class:`FloatingPointError`; either leaves the state as it was.
        """
        buffer = self._buffer
        buffer[0], buffer[1], buffer[2], buffer[3] = self.state
        code = self._step(self._params, buffer, tau1, tau2, dt, self.substeps)
        if code == STATE_NOT_FINITE:
            raise FloatingPointError("the plant state became non-finite")
        if code:
            raise KinematicsError(f"the plant's step: {self._library.robot_error_text(code).decode()}")
        self.state = (buffer[0], buffer[1], buffer[2], buffer[3])
        return self.state


def design_plant(params: RobotParameters, x0: float, y0: float, substeps: int = 1,
                 working_mode: tuple[int, int] = ELBOWS_OUT) -> RobotPlant:
    """The plant the design samples with: compiled where it can be (see the module docstring).

    Parameters
    ----------
    params, x0, y0, substeps, working_mode
        As :class:`~fmus.runtime.plant.RobotPlant`'s.

    Returns
    -------
    RobotPlant
        A :class:`CompiledPlant`, or the Python plant where the C cannot serve (no library,
        another working mode than the C's "elbows out").

    Raises
    ------
    ValueError, KinematicsError
        As :class:`~fmus.runtime.plant.RobotPlant`'s.
    """
    library = plant_library() if tuple(working_mode) == tuple(ELBOWS_OUT) else None
    if library is None:
        return RobotPlant(params, x0, y0, substeps, working_mode)
    return CompiledPlant(library, params, x0, y0, substeps)
