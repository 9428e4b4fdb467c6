"""Everything drawn from result files: the report's figures, the campaign figures, the animation.

- :mod:`.render`: the figures of a run report (:func:`~.render.render_figures`), drawn by up to
  two processes; :mod:`.cache`: the set figure kept between runs;
- :mod:`.plots`, :mod:`.time_plots`, :mod:`.zoom`, :mod:`.set_views`: the paths and the sets,
  the time plots, the zoomed inset, 2-D views of the sets;
- :mod:`.fault_plots`, :mod:`.worst_plot`: the controlled stops; a campaign's worst sample;
- :mod:`.animation`, :mod:`.arm_scene`: the arm in motion (``arm.gif``);
- :mod:`.styles`: the one look of each controller variant and each set.

The quantities drawn come from the modules above (:mod:`analysis.metrics`,
:mod:`analysis.guarantees`, :mod:`analysis.samples`, :mod:`analysis.signals`).
"""
