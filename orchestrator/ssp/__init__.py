"""SSP 1.0 archives (System Structure and Parameterization) of scenarios: write and read.

:func:`write_ssp` turns a :class:`~orchestrator.scenario.Scenario` (a variant applied) into
an ``.ssp`` archive that other SSP importers run (libcosim is the one the tests use);
:func:`read_ssp` (or :func:`open_ssp`, with a temporary folder) reads an archive back into
a scenario that :func:`orchestrator.master.simulate` runs. The package knows FMI, SSP and
the scenario model, nothing of the models it packs. Every problem is an :class:`SspError`
with a one-line message naming the archive and the element. :mod:`.model` holds what
writer and reader share, :mod:`.writer` and :mod:`.reader` the two directions.
"""

from .model import ANNOTATION_TYPE, FOREIGN_DEFAULTS, NS, SSD_NAME, SspError, step_size_nanoseconds
from .reader import open_ssp, read_ssp
from .writer import write_ssp

__all__ = ["ANNOTATION_TYPE", "FOREIGN_DEFAULTS", "NS", "SSD_NAME", "SspError", "open_ssp", "read_ssp",
           "step_size_nanoseconds", "write_ssp"]
