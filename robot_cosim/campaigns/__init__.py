"""The robot side of ``sweep``: what a sample perturbs and measures, and the campaign's outputs.

The generic machinery is :mod:`orchestrator.campaigns`; this package supplies its callables.

- :mod:`.samples`: the perturbation models and :class:`~.samples.SampleMetrics`;
- :mod:`.faults`: the sensor fault a sample of ``sweep --faults`` injects;
- :mod:`.calibration`: the calibrated estimator geometry a sample of ``sweep --calibration`` draws;
- :mod:`.reference`: whether a sample's own reference is admissible;
- :mod:`.envelope`: the a-priori check of the design envelope for perturbed plants;
- :mod:`.outputs`: the summary, table and figures written at the end of ``sweep``.
"""
