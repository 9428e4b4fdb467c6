"""Analysis of closed-loop runs: metrics, figures and the run report.

- :mod:`analysis.signals`: the column names of a result CSV;
- :mod:`analysis.metrics`: :func:`~analysis.metrics.summarise_run` (the summary JSON),
  :func:`~analysis.metrics.compare`, summary file I/O;
- :mod:`analysis.guarantees`: the design's hypotheses along a run (shift step, w ∈ W, x − x̂ ∈ V);
- :mod:`analysis.plots`: the figures (paper Figs. 2 and 3, torques, speeds), drawing the sets
  through :mod:`analysis.set_views`;
- :mod:`analysis.campaign`: campaign summaries, table and figure from the rows;
- :mod:`analysis.report`: :func:`~analysis.report.write_report` for a run directory;
- ``python -m analysis report DIR``: the same from the command line.

The plotting modules are imported lazily (``analysis.plots`` pulls in matplotlib).
"""

from __future__ import annotations

from .metrics import SummaryError, compare, read_summary_json, summarise_run, write_summary_json

__all__ = ["SummaryError", "compare", "read_summary_json", "summarise_run", "write_summary_json"]
