"""SSP 1.0 export and import (temporary single module, being split)."""

from ._all import (
                   ANNOTATION_TYPE,
                   FOREIGN_DEFAULTS,
                   NS,
                   SSD_NAME,
                   SspError,
                   open_ssp,
                   read_ssp,
                   step_size_nanoseconds,
                   write_ssp,
)

__all__ = ["ANNOTATION_TYPE", "FOREIGN_DEFAULTS", "NS", "SSD_NAME", "SspError", "open_ssp", "read_ssp",
           "step_size_nanoseconds", "write_ssp"]
