"""The offline design as a pipeline: from the sampled sets to the gains, the tube and ``design.json``.

- :mod:`.run`: :func:`~.run.run_design`, the steps in order, and the content of ``design.json``;
- :mod:`.stages`, :mod:`.tube`, :mod:`.compensated`: the steps around the sets, the tube for one
  disturbance bound, the disturbance-compensated RMPC-T;
- :mod:`.steps`, :mod:`.parallel`: the design's independent parts on worker processes.

It builds on the robot's sets (:mod:`fmus.design.robot_sets` and the modules beside it) and on
the set mathematics (:mod:`fmus.design.sets`).
"""
