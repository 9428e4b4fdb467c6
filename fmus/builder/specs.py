"""What the builder builds: one :class:`FmuSpec` per FMU, where its code lives, and its error.

Everything under ``fmus/runtime/`` is embedded in every FMU (the slave scripts of
``fmus/runtime/slaves/`` become the FMUs' entry modules, the rest their helper package);
nothing outside that folder runs inside an FMU.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..runtime.errors import FmusError


class BuildError(FmusError):
    """An FMU or the design it embeds could not be built."""


#: The run-time code embedded in every FMU.
RUNTIME_DIR = Path(__file__).resolve().parents[1] / "runtime"
#: The slave scripts, one per FMU, inside :data:`RUNTIME_DIR`.
SLAVES_DIR = RUNTIME_DIR / "slaves"
#: The builder itself: a change here rebuilds every FMU.
BUILDER_DIR = Path(__file__).resolve().parent

#: CoSimulation flags of an FMU whose slave saves and restores its whole state
#: (``SlaveBase._get_fmu_state`` and the slave's ``get_internal_state``).
FMU_STATE = (("canGetAndSetFMUstate", True), ("canSerializeFMUstate", True))


@dataclass(frozen=True)
class FmuSpec:
    """One FMU to build.

    Attributes
    ----------
    model_name : str
        The FMU's model name, also the slave class name and the file name ``<model_name>.fmu``.
    script : str
        The slave script's file name in :data:`SLAVES_DIR`.
    needs_design : bool
        Whether the FMU embeds ``design.json`` as a resource (every FMU of the project does:
        its model description then records the design it was built for, and the plant takes
        the real robot's parameters from it).
    capabilities : tuple of (str, bool)
        CoSimulation capability flags written into modelDescription.xml.
    """

    model_name: str
    script: str
    needs_design: bool = False
    capabilities: tuple[tuple[str, bool], ...] = ()

    @property
    def script_path(self) -> Path:
        """The slave script."""
        return SLAVES_DIR / self.script


FMU_SPECS: tuple[FmuSpec, ...] = (
    FmuSpec("Plant5R", "fmu_plant5r.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("TcpEstimator", "fmu_tcp_estimator.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("Reference", "fmu_reference.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("RmpcT", "fmu_rmpct.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("RmpcTDC", "fmu_rmpctdc.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("Rmpc", "fmu_rmpc.py", needs_design=True, capabilities=FMU_STATE),
    FmuSpec("Ctc", "fmu_ctc.py", needs_design=True, capabilities=FMU_STATE),
)


def spec_by_name(name: str) -> FmuSpec:
    """The spec of the FMU named ``name``.

    Raises
    ------
    ValueError
        If no FMU has that name (the message lists the known names).
    """
    for spec in FMU_SPECS:
        if spec.model_name == name:
            return spec
    raise ValueError(f"unknown FMU {name!r}; known: {', '.join(s.model_name for s in FMU_SPECS)}")
