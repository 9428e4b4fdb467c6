"""One look per variant: every figure draws each variant's lines in the style of analysis.figures.styles, legends out.

The figures are captured before they are saved (``save_figure`` patched in the modules that
save them); each line or patch labelled with a variant must have that variant's colour and
line style, whatever other variants the figure has, and each legend must lie outside the
data of its axes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.lines import Line2D

from analysis import campaign
from analysis import signals as sig
from analysis.figures import arm_scene, fault_plots, plots, styles, time_plots, worst_plot
from analysis.metrics import summarise_run
from fmus.runtime.design_data import design_from_dict
from fmus.runtime.robot.parameters import REAL

from . import synthetic_design_dict, synthetic_result
from .test_animation import robot_design_dict, robot_result

ALL = ("rmpct", "rmpc", "ctc", "ctc-nff", "rmpct-dc", "my-variant")


@pytest.fixture()
def captured(monkeypatch) -> list:
    """The figures saved while the test runs (laid out and drawn, not written)."""
    figures = []

    def capture(fig, path):
        fig.canvas.draw()
        figures.append(fig)
        return Path(path)

    for module in (plots, time_plots, worst_plot):
        monkeypatch.setattr(module, "save_figure", capture)
    yield figures
    for fig in figures:
        plots.plt.close(fig)


def variant_of(label: str) -> str | None:
    """The variant a legend label names (the longest display name it starts with: RMPC-T+DC before RMPC-T)."""
    for name in sorted(ALL, key=lambda n: -len(sig.label(n))):
        if label.startswith(sig.label(name)):
            return name
    return None


def dash(artist) -> tuple:
    return artist._unscaled_dash_pattern  # (offset, dashes) of lines and patches alike (None: solid)


def reference_dash(style: styles.VariantStyle) -> tuple:
    return dash(Line2D([], [], linestyle=style.linestyle))


def styled_artists(fig) -> dict[str, list]:
    """The lines and patches of each variant in a figure, checked against its style on the way."""
    found: dict[str, list] = {}
    for ax in fig.axes:
        for artist in [*ax.get_lines(), *ax.patches]:
            name = variant_of(str(artist.get_label()))
            if name is None:
                continue
            style = styles.variant_style(name)
            colour = artist.get_color() if isinstance(artist, Line2D) else artist.get_edgecolor()
            assert to_rgba(colour) == to_rgba(style.color), (artist.get_label(), colour)
            assert dash(artist) == reference_dash(style), artist.get_label()
            found.setdefault(name, []).append(artist)
    return found


def assert_legends_outside_the_data(fig) -> None:
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None or not ax.get_lines() and not ax.patches:  # a legend's own empty slot
            continue
        assert not legend.get_window_extent(renderer).overlaps(ax.get_window_extent(renderer)), ax.get_title()


def runs(names):
    design = design_from_dict(synthetic_design_dict())
    results = {n: synthetic_result(n=101, offset=(0.001 * (k + 1), 0.0), mpc=n.startswith("rmpc"))
               for k, n in enumerate(names)}
    summaries = {n: summarise_run(r, design, controller=n, settings={}) for n, r in results.items()}
    return design, results, summaries


def test_a_variant_has_one_style_whatever_else_is_drawn():
    assert styles.variant_style("rmpct-dc") is styles.VARIANT_STYLES["rmpct-dc"]
    assert styles.variant_style("my-variant") is styles.variant_style("my-variant")
    assert styles.variant_style("my-variant") in styles.OTHER_STYLES
    shipped = [styles.variant_style(n) for n in sig.CONTROLLERS]
    assert len({s.color for s in shipped}) == len({str(s.linestyle) for s in shipped}) == len(sig.CONTROLLERS)


@pytest.mark.parametrize("names", [("rmpct", "rmpct-dc"), ("my-variant", "ctc-nff", "rmpct-dc", "rmpc", "ctc",
                                                              "rmpct")])
def test_every_run_figure_draws_each_variant_in_its_style(captured, names, tmp_path):
    design, results, summaries = runs(names)
    faulty = {n: {**s, "fault": {"detection_time_s": 0.5}} for n, s in summaries.items()}
    plots.plot_paths(results, design, tmp_path / "paths.png")
    time_plots.plot_errors(results, tmp_path / "errors.png", summaries=summaries)
    time_plots.plot_torques(results, design, tmp_path / "torques.png")
    time_plots.plot_speed(results, design, tmp_path / "speed.png")
    fault_plots.plot_stops(results, faulty, tmp_path / "stop.png")
    assert len(captured) == 5
    for fig in captured:
        found = styled_artists(fig)
        assert set(found) == set(names), fig.axes[0].get_title()
        assert_legends_outside_the_data(fig)
    # the same variant, in two runs of other variants, is drawn alike
    dc = [a for a in styled_artists(captured[1])["rmpct-dc"] if isinstance(a, Line2D)][0]
    assert to_rgba(dc.get_color()) == to_rgba("tab:purple")


def test_the_campaign_figures_draw_each_variant_in_its_style(captured, tmp_path):
    rows = [{"sample_id": str(k), "variant": v, "status": "ok", "mse": str(1e-5 * (1 + k + 3 * j))}
            for j, v in enumerate(("ctc", "rmpct-dc", "rmpct")) for k in range(6)]
    campaign.plot_mse_distribution(rows, tmp_path / "mse.png")
    design, results, _ = runs(["rmpct-dc"])
    worst_plot.plot_worst_sample(results["rmpct-dc"], design, "rmpct-dc", 3, tmp_path / "worst.png")
    histogram, worst = captured
    assert set(styled_artists(histogram)) == {"ctc", "rmpct-dc", "rmpct"}
    assert set(styled_artists(worst)) == {"rmpct-dc"}
    for fig in captured:
        assert_legends_outside_the_data(fig)


def test_the_animated_trail_has_the_variant_style():
    fig = plots.plt.figure()
    try:
        axes = tuple(fig.add_subplot(3, 1, k) for k in (1, 2, 3))
        panel = arm_scene.ArmPanel(axes, "rmpct-dc", robot_result(), REAL, design_from_dict(robot_design_dict()),
                                   ((-1, 1), (-0.5, 1.3)))
        style = styles.variant_style("rmpct-dc")
        assert to_rgba(panel.trail.get_color()) == to_rgba(style.color) and dash(panel.trail) == reference_dash(style)
    finally:
        plots.plt.close(fig)


def test_the_worst_sample_figure_shows_the_quantity_that_violated(captured, tmp_path):
    design, results, _ = runs(["ctc"])
    result = results["ctc"]
    fast = result.values.copy()
    fast[40:45, result.names.index(sig.TRUE_VY)] = 3.94  # |vy| over X's 2 m/s for 5 rows
    from orchestrator.results import SimulationResult

    worst_plot.plot_worst_sample(SimulationResult(result.time, list(result.names), fast), design, "ctc", 7,
                                 tmp_path / "worst.png")
    titles = [ax.get_title() for ax in captured[0].axes]
    assert "CTC, worst sample 7: TCP path (sets at v = 0)" in titles
    assert "speed (X's bounds): VIOLATED in 5 row(s), by up to 1.94 m/s" in titles
    assert "position: within its bound" in titles and "torque (τ_max): within its bound" in titles
    speed_axes = next(ax for ax in captured[0].axes if ax.get_title().startswith("speed"))
    marked = [line for line in speed_axes.get_lines() if line.get_marker() == "x" and len(line.get_ydata())]
    assert len(marked) == 1 and np.allclose(marked[0].get_ydata(), 3.94)  # the rows over the bound, marked


def test_a_noted_name_is_its_variant_and_the_zoom_only_where_paths_lie_close(captured, tmp_path):
    assert styles.variant_style("rmpct (worst: sample 3)") is styles.variant_style("rmpct")
    design, results, _ = runs(["rmpct", "ctc"])
    plots.plot_paths(results, design, tmp_path / "paths.png")
    far = {"rmpc": synthetic_result(n=101, offset=(0.05, 0.0))}  # 50 mm off: a zoom would be 80 mm wide
    plots.plot_paths(far, design, tmp_path / "far.png")
    close, alone = ([ax.get_title() for ax in fig.axes] for fig in captured)
    assert any(title.startswith("zoom: ") for title in close)
    assert not any(title.startswith("zoom: ") for title in alone)
