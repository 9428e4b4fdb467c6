"""The run report: figures and a markdown summary regenerated from a run directory alone.

Layout of a run directory::

    RUN/
      design.json              the design the controllers used
      rmpct/signals.csv        one folder per controller (rmpct, rmpc, ctc, or any other
      rmpct/summary.json       folder holding both files)
      ...

:func:`write_report` writes ``paths.png``, ``sets.png``, ``errors.png``, ``torques.png``,
``speed.png``, the animation of the arm ``arm.gif`` (when the runs recorded the joint angles
and the design has the real robot: :mod:`analysis.figures.animation`) and ``report.md`` into
``RUN/``. Everything is read and checked first, the figures are drawn into a staging folder
inside ``RUN/`` and only then moved into place
(:func:`orchestrator.files.staged_output`), ``report.md`` last: on any error nothing is left
half-written. The figures are drawn by up to two processes at once (:mod:`analysis.figures.render`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fmus.runtime.design_data import ControllerDesign, DesignFileError, load_design
from orchestrator.files import staged_output
from orchestrator.results import SimulationResult, read_csv

from . import guarantees, metrics
from . import signals as sig
from .errors import AnalysisError
from .figures.render import ANIMATION_FILE, FIGURE_FILES, STOP_FIGURE, animated_variants, render_figures
from .run_warnings import run_warnings

__all__ = ["ReportError", "FIGURES", "load_run", "write_report", "render_report", "format_comparison_table",
           "markdown_comparison_table"]

SIGNALS_FILE = "signals.csv"
SUMMARY_FILE = "summary.json"
DESIGN_FILE = "design.json"
REPORT_FILE = "report.md"
#: Figure files and their captions, in report order (:data:`analysis.figures.render.FIGURE_FILES`).
FIGURES = dict(zip(FIGURE_FILES, (
    "TCP paths, workspace X, tightened X̄ and the tube x̄*(t) ⊕ Φ_K (paper Fig. 2a); right, a zoom where "
    "the paths lie on top of each other (the red square).",
    "Sets of the design per axis and the input sets (paper Fig. 2b).",
    "Position error of the true TCP and of the estimate x̂ the controllers see (log axes), and the MSE per "
    "controller (paper Fig. 3).",
    "Actuator torques with the limit ±tau_max.",
    "True TCP velocity with the bounds of X and X̄.",
), strict=True))
_HEADER = ["controller", "MSE true [m²]", "MSE est. [m²]", "MSE est. t≥0.5 s [m²]", "RMS err [mm]",
           "max err [mm]", "viol. X/τ/shift", "infeasible", "solve med [µs]", "solve p99 [µs]",
           "RMPC-T red. true [%]", "RMPC-T red. est. [%]"]


class ReportError(AnalysisError, RuntimeError):
    """The run directory cannot be reported on (missing or malformed files)."""


def _controller_dirs(run_dir: Path) -> list[Path]:
    found = []
    for name in sig.CONTROLLERS:
        folder = run_dir / name
        if folder.is_dir():
            missing = [f for f in (SIGNALS_FILE, SUMMARY_FILE) if not (folder / f).is_file()]
            if missing:
                raise ReportError(f"{folder} lacks {' and '.join(missing)}")
            found.append(folder)
    for folder in sorted(p for p in run_dir.iterdir() if p.is_dir() and p.name not in sig.CONTROLLERS):
        if (folder / SIGNALS_FILE).is_file() and (folder / SUMMARY_FILE).is_file():
            found.append(folder)
    return found


def load_run(run_dir: str | os.PathLike) -> tuple[ControllerDesign, dict[str, SimulationResult],
                                                  dict[str, dict[str, Any]]]:
    """Read and check a run directory.

    Parameters
    ----------
    run_dir : path-like
        The run directory (layout in the module docstring).

    Returns
    -------
    design : ControllerDesign
        From ``design.json``.
    results : dict of str to SimulationResult
        Controller name → signals.
    summaries : dict of str to dict
        Controller name → summary.

    Raises
    ------
    ReportError
        If the folder, ``design.json`` or every controller folder is missing, or a file is
        malformed or lacks a required column.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise ReportError(f"run directory {run_dir} does not exist")
    folders = _controller_dirs(run_dir)
    if not folders:
        raise ReportError(f"no results in {run_dir} (no controller folder with {SIGNALS_FILE} "
                          f"and {SUMMARY_FILE})")
    try:
        design = load_design(run_dir / DESIGN_FILE)
    except DesignFileError as exc:
        raise ReportError(str(exc)) from None
    except (OSError, ValueError, TypeError) as exc:
        raise ReportError(f"{run_dir / DESIGN_FILE} is malformed: {exc}") from None
    results, summaries = {}, {}
    for folder in folders:
        csv_path = folder / SIGNALS_FILE
        try:
            result = read_csv(csv_path)
        except (OSError, ValueError, UnicodeDecodeError) as exc:
            raise ReportError(f"{csv_path} is malformed: {exc}") from None
        missing = [n for n in sig.REQUIRED if n not in result]
        if missing:
            raise ReportError(f"{csv_path} lacks the column(s) {', '.join(missing)}")
        if len(result) == 0:
            raise ReportError(f"{csv_path} has no rows")
        try:
            summaries[folder.name] = metrics.read_summary_json(folder / SUMMARY_FILE)
        except metrics.SummaryError as exc:
            raise ReportError(str(exc)) from None
        results[folder.name] = result
    _check_one_run(run_dir, summaries)
    return design, results, summaries


def _check_one_run(run_dir: Path, summaries: Mapping[str, Mapping[str, Any]]) -> None:
    """The results compared in one report are of one run: one ``settings.run_id`` (results without one pass)."""
    runs: dict[str, list[str]] = {}
    for name, summary in summaries.items():
        run_id = (summary.get("settings") or {}).get("run_id")
        if run_id is not None:
            runs.setdefault(str(run_id), []).append(name)
    if len(runs) > 1:
        raise ReportError(f"the results in {run_dir} are of {len(runs)} runs ("
                          + "; ".join(f"{', '.join(names)}: run {run}" for run, names in runs.items())
                          + "); run them together into one folder, or report each folder of its own")


def _fmt(value: Any, spec: str) -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "–"
    return format(value, spec)


def _table_cells(summaries: Mapping[str, Mapping[str, Any]]) -> list[list[str]]:
    cells = []
    for row in metrics.compare(summaries):
        viol = "/".join(_fmt(row[k], "d") for k in ("state_outside_X", "torque_over_limit", "shift_step_failures"))
        cells.append([row["label"], _fmt(row["mse"], ".3e"), _fmt(row["mse_estimated"], ".3e"),
                      _fmt(row["mse_estimated_settled"], ".3e"), _fmt(row["rms_error_mm"], ".3f"),
                      _fmt(row["max_error_mm"], ".3f"), viol, _fmt(row["infeasible_steps"], "d"),
                      _fmt(row["solve_time_median_us"], ".1f"), _fmt(row["solve_time_p99_us"], ".1f"),
                      _fmt(row["mse_reduction_pct"], "+.1f"), _fmt(row["mse_estimated_reduction_pct"], "+.1f")])
    return cells


def format_comparison_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """Plain-text comparison table (for a terminal), one line per controller.

    Parameters
    ----------
    summaries : mapping of str to dict
        Controller name → summary.

    Returns
    -------
    str
        Aligned columns (see :func:`analysis.metrics.compare`); ``–`` where not applicable.
    """
    rows = [_HEADER] + _table_cells(summaries)
    widths = [max(len(r[j]) for r in rows) for j in range(len(_HEADER))]
    lines = ["  ".join(c.ljust(w) if j == 0 else c.rjust(w) for j, (c, w) in enumerate(zip(r, widths)))
             for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_comparison_table(summaries: Mapping[str, Mapping[str, Any]]) -> str:
    """The comparison table of :func:`format_comparison_table` as GitHub-flavoured markdown.

    The same cells; a header, an alignment row and one row per entry of ``summaries``.
    """
    lines = ["| " + " | ".join(_HEADER) + " |", "|" + "|".join([":---"] + ["---:"] * (len(_HEADER) - 1)) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in _table_cells(summaries)]
    return "\n".join(lines)


def _value(v: Any) -> str:
    return f"`{v}`" if isinstance(v, (str, int, float, bool)) or v is None else \
        f"`{json.dumps(v, sort_keys=True, default=str)}`"


def _settings_section(summaries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    settings = {name: dict(s.get("settings") or {}) for name, s in summaries.items()}
    keys = list(dict.fromkeys(k for st in settings.values() for k in st))
    common = [k for k in keys if all(k in st for st in settings.values())
              and len({json.dumps(st[k], sort_keys=True, default=str) for st in settings.values()}) == 1]
    lines = ["## Settings", ""]
    if common:
        lines += ["Common to every controller:", "", "| setting | value |", "|:---|:---|"]
        first = next(iter(settings.values()))
        lines += [f"| {k} | {_value(first[k])} |" for k in common]
        lines.append("")
    for name, st in settings.items():
        own = {k: v for k, v in st.items() if k not in common}
        if own:
            lines.append(f"- **{sig.label(name)}**: " + ", ".join(f"{k} = {_value(v)}" for k, v in own.items()))
    skips = {name: s.get("skip_time_s") for name, s in summaries.items()}
    lines += ["", "MSE evaluated over t ≥ skip time: "
              + ", ".join(f"{sig.label(n)} {_fmt(v, 'g')} s" for n, v in skips.items()) + ".", ""]
    return lines


def _design_section(design: ControllerDesign) -> list[str]:
    workspace = design.raw.get("workspace") or {}
    lines = ["## Design", "", f"- Ts = {design.Ts:g} s, horizon h = {design.horizon}, "
             f"λ = {design.lam:g}, tau_max = {design.tau_max:g} N·m"
             + (f", speed bound {workspace['speed_max']:g} m/s" if "speed_max" in workspace else ""),
             "- rows per set: " + ", ".join(f"{n} {len(hs.h)}" for n, hs in design.sets.items()),
             "- the guarantee holds on " + ("the true state: X̄ = X ⊖ (Φ ⊕ V) keeps x in X"
                                            if design.guarantee == "true_state" else
                                            "the estimate: X̄ = X ⊖ Φ (the paper's) keeps x̂ in X, the true "
                                            "state in X ⊕ V")]
    info = design.raw.get("info")
    if isinstance(info, Mapping):
        scalars = {k: v for k, v in info.items() if isinstance(v, (str, int, float, bool))}
        if scalars:
            lines.append("- design info: " + ", ".join(f"{k} = {_value(v)}" for k, v in scalars.items()))
    return lines + [""]


def _sizes_section(design: ControllerDesign, results: Mapping[str, SimulationResult]) -> list[str]:
    """The sizes of the sets each controller's design has, one row per controller."""
    rows = []
    for name, result in results.items():
        sizes = guarantees.design_sizes(guarantees.design_for_run(design, result))
        if sizes:
            rows.append((name, sizes))
    if not rows:
        return []
    keys = [(k, text, unit) for k, text, unit in guarantees.DESIGN_SIZES if any(k in sz for _, sz in rows)]
    lines = ["## Design sizes", "", "The sets of the design each controller works with (its loop delay's; the "
             "compensated RMPC-T's own Φ, X̄, Ū): a smaller input or speed box leaves a reference less room.", "",
             "| controller | " + " | ".join(f"{text} [{unit}]" for _, text, unit in keys) + " |",
             "|:---|" + "---:|" * len(keys)]
    for name, sizes in rows:
        lines.append(f"| {sig.label(name)} | " + " | ".join(
            ", ".join(f"{v:.3g}" for v in sizes[k]) if k in sizes else "–" for k, _, _ in keys) + " |")
    return lines + [""]


def _warnings_section(summaries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    lines = run_warnings(summaries)
    if not lines:
        return []
    return ["## Warnings", ""] + [f"- **warning**: {line}" for line in lines] + [""]


def _ms(value: Any) -> str:
    return "–" if value is None else f"{1e3 * float(value):.0f}"


def _fault_section(summaries: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """The sensor faults and controlled stops of the runs (nothing if no run had one)."""
    faulty = [(n, s["fault"]) for n, s in summaries.items()
              if s.get("fault") and (s["fault"].get("detected") or s["fault"].get("injected_time_s") is not None)]
    if not faulty:
        return []
    lines = ["## Sensor faults and controlled stops", "",
             "| controller | injected [s] | detected [s] | kind | joint | delay [ms] | stop from [s] | "
             "to rest [ms] | stopping distance [mm] | max |p − p̂| after [mm] |",
             "|:---|---:|---:|:---|---:|---:|---:|---:|---:|---:|"]
    for name, f in faulty:
        lines.append("| " + " | ".join([
            sig.label(name), _fmt(f.get("injected_time_s"), ".3f"), _fmt(f.get("detection_time_s"), ".3f"),
            f.get("kind") or "not detected", _fmt(f.get("joint"), "d"), _ms(f.get("detection_delay_s")),
            _fmt(f.get("stop_time_s"), ".3f"), _ms(f.get("time_to_rest_s")),
            _ms(f.get("stopping_distance_m")), _fmt(None if f.get("estimate_error_max_m") is None
                                                    else 1e3 * f["estimate_error_max_m"], ".2f")]) + " |")
    lines += ["", "- delay: detection minus the first step the injected fault acted on; to rest: from the "
              "detection until the true TCP speed stays below 1 mm/s (– if it does not); docs/faults.md.", ""]
    if any(f.get("detection_time_s") is not None for _, f in faulty):
        caption = "True TCP speed and travel after the detected fault (controlled stop)."
        lines += [f"![{caption}]({STOP_FIGURE})", "", f"*{caption}*", ""]
    return lines


def _animation_section(design: ControllerDesign, results: Mapping[str, SimulationResult]) -> list[str]:
    """The arm in motion (nothing when the runs cannot be animated)."""
    variants = animated_variants(design, results)
    if not variants:
        return []
    names = " and ".join(sig.label(v) for v in variants)
    caption = (f"The five-bar under {names}, from the recorded joint angles plant.q1, plant.q2 and the real "
               "robot's geometry: base joints (squares), proximal and distal links, the true TCP and its trail "
               "in the workspace X and the tightened X̄, the reference r; beside it the millimetre view around "
               "the true TCP with the estimate x̂ (×) and r (○). A sensor fault (✖ where it was detected) and "
               "the controlled stop are written under that view when they happen; the bar is the simulated "
               "time. `python -m analysis animate DIR --variant V ...` draws others, side by side.")
    return ["## The arm in motion", "", f"![The arm in motion ({names})]({ANIMATION_FILE})", "", f"*{caption}*", ""]


def _markdown(title: str, design: ControllerDesign, summaries: Mapping[str, Mapping[str, Any]],
              results: Mapping[str, SimulationResult] | None = None) -> str:
    lines = [f"# Run report: {title}", "",
             "The controllers on the 5R parallel robot (FMI co-simulation, 10 ms steps). "
             "Regenerated from the files of this folder by `python -m analysis report`.", ""]
    lines += _warnings_section(summaries)
    lines += _settings_section(summaries)
    lines += _design_section(design)
    lines += _sizes_section(design, results or {})
    lines += ["## Comparison", "", markdown_comparison_table(summaries), "",
              "- MSE true: mean of |p − r|² with p the TRUE TCP (plant); MSE est.: the same with the "
              "estimate x̂ the controllers see; t≥0.5 s: over the settled part of the run.",
              "- viol. X/τ/shift: rows (over the whole run) with the true state outside X, a torque above "
              "tau_max, and steps whose shift step x̂(k+1) − (A x̄*(k) + B ū*(k)) leaves the controller's "
              "tube Φ (MPC only: the hypothesis recursive feasibility rests on); 1e-9 tolerance.",
              "- RMPC-T red.: 100·(1 − MSE_RMPC-T / MSE_controller); positive means RMPC-T tracks better.",
              "- solve times: QP solver call for the MPC controllers, whole control computation for "
              "the others.", ""]
    other = [(sig.label(n), s) for n, s in summaries.items()
             if s.get("saturation_steps") or s.get("qp_failures")]
    if other:
        lines += ["Further counts: " + "; ".join(
            f"{name}: {s.get('saturation_steps', 0)} saturated steps, QP failures {_fmt(s.get('qp_failures'), 'd')}"
            for name, s in other) + ".", ""]
    lines += _fault_section(summaries)
    lines += _animation_section(design, results or {})
    lines += ["## Figures", ""]
    for file, caption in FIGURES.items():
        lines += [f"![{caption}]({file})", "", f"*{caption}*", ""]
    return "\n".join(lines)


def write_report(run_dir: str | os.PathLike, title: str | None = None) -> Path:
    """Regenerate every figure and ``report.md`` of a run directory.

    Parameters
    ----------
    run_dir : path-like
        The run directory (layout in the module docstring).
    title : str, optional
        The report's title (default: the run directory's name; a command that writes the run
        in a staging folder passes the name of the folder it publishes to).

    Returns
    -------
    Path
        The path of ``report.md``.

    Raises
    ------
    ReportError
        If the directory cannot be read (see :func:`load_run`); nothing is written then.
    """
    return render_report(run_dir, *load_run(run_dir), title=title)


def render_report(run_dir: str | os.PathLike, design: ControllerDesign,
                  results: Mapping[str, SimulationResult], summaries: Mapping[str, Mapping[str, Any]],
                  title: str | None = None) -> Path:
    """Write the figures and ``report.md`` of already loaded data into ``run_dir``.

    Parameters
    ----------
    run_dir : path-like
        Target folder (must exist).
    design, results, summaries
        As :func:`load_run` returns them.
    title : str, optional
        As for :func:`write_report`.

    Returns
    -------
    Path
        The path of ``report.md``.
    """
    run_dir = Path(run_dir)
    design = guarantees.design_for_delay_of(design, results.values())  # the sets the runs' controllers used
    text = _markdown(title or run_dir.resolve().name, design, summaries, results)
    with staged_output(run_dir) as staging:
        render_figures(staging, design, results, summaries)
        (staging / REPORT_FILE).write_text(text)
    return run_dir / REPORT_FILE
