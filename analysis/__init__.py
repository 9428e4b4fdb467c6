"""Analysis of closed-loop runs: metrics, figures and the run report.

- :mod:`analysis.signals`: the column names of a result CSV;
- :mod:`analysis.metrics`: :func:`~analysis.metrics.summarise_run` (the summary JSON),
  :func:`~analysis.metrics.compare`, summary file I/O;
- :mod:`analysis.guarantees`: the design's hypotheses along a run (shift step, w ∈ W, x − x̂ ∈ V);
- :mod:`analysis.figures`: everything drawn: :mod:`~analysis.figures.styles` (the one colour and
  line style of each variant, used by every figure), :mod:`~analysis.figures.plots` (paths with a
  zoom, sets: paper Fig. 2, drawing the sets through :mod:`~analysis.figures.set_views`) and
  :mod:`~analysis.figures.time_plots` (errors: paper Fig. 3, torques, speeds), the figures of a
  run; :mod:`~analysis.figures.animation` (with :mod:`~analysis.figures.arm_scene`): the arm in
  motion, ``arm.gif``;
- :mod:`analysis.campaign`: campaign summaries, table and figure from the rows;
  :mod:`analysis.figures.worst_plot`: the figure of a campaign's worst sample;
- :mod:`analysis.report`: :func:`~analysis.report.write_report` for a run directory;
  :mod:`analysis.run_folder`: what an earlier run left in it;
- ``python -m analysis report DIR`` and ``python -m analysis animate DIR``: the same, and
  the animation of chosen variants, from the command line.

The plotting modules are imported lazily (``analysis.figures.plots`` pulls in matplotlib).
"""

from __future__ import annotations

from .metrics import SummaryError, compare, read_summary_json, summarise_run, write_summary_json

__all__ = ["SummaryError", "compare", "read_summary_json", "summarise_run", "write_summary_json"]
