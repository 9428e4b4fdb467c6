"""The FMUs of the 5R RMPC-T co-simulation, in three separate places.

- :mod:`fmus.runtime`: what runs inside the FMUs (the shared robot model, the block logic,
  the controllers, the slaves) and nothing else; the builder embeds exactly this folder.
- :mod:`fmus.design`: the offline robust design (sets, gains, the cvxpy statement of the
  MPC problems) that produces ``design.json``.
- :mod:`fmus.builder`: the FMU builder (``python -m fmus build``), with the design as a
  build step.

Every error the package raises derives from :class:`fmus.runtime.errors.FmusError`.
"""
