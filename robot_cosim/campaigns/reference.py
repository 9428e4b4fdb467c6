"""Whether a campaign sample's own reference is admissible: its recorded preview held to the variant's sets.

:func:`sample_reference_admissible` is the ``reference_admissible`` metric of
:class:`robot_cosim.campaigns.samples.SampleMetrics`: the preview points the run's reference published
(:func:`robot_cosim.reference_samples.samples_from_result`) held to the sets of the variant's
design (:func:`robot_cosim.preflight.admissibility_violation`, as the preflight holds a
scenario's reference). A worker process keeps the variant's design and each verdict
(:class:`_PerProcess`): samples that share their reference (the same sample of another
variant, a perturbation that leaves the reference as it is) are checked once.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from fmus.runtime.design_data import ControllerDesign
from orchestrator.results import SimulationResult

from ..preflight import admissibility_violation
from ..reference_samples import preview_spacing, recorded_preview, samples_from_result
from ..system import design_for_scenario

__all__ = ["sample_reference_admissible"]


class _PerProcess:
    """Results that depend on objects a worker process keeps (its open scenarios, its design), kept per process.

    Keyed by the identity of those objects, which the entry holds, so an identity is never
    reused while its entry lives; values of other keys are computed afresh.
    """

    def __init__(self) -> None:
        self._entries: dict[tuple, tuple[tuple, Any]] = {}

    def get(self, owners: tuple, extra: Any, compute: Any) -> Any:
        """The value for ``owners`` (objects, by identity) and ``extra`` (a hashable value), computed once."""
        key = (*map(id, owners), extra)
        entry = self._entries.get(key)
        if entry is None or any(a is not b for a, b in zip(entry[0], owners)):
            entry = self._entries[key] = (owners, compute())
        return entry[1]


#: The design of each (scenario, design) a worker meets (reading the scenario's model descriptions).
_VARIANT_DESIGNS = _PerProcess()
#: The admissibility verdict of each reference a worker meets, per variant design.
_VERDICTS = _PerProcess()


def sample_reference_admissible(result: SimulationResult, scenario: Any, design: ControllerDesign) -> bool | None:
    """Whether every preview point the sample's reference published is admissible (None: no preview recorded).

    The points are the run's own recorded outputs (:func:`robot_cosim.reference_samples.samples_from_result`),
    held to the sets of the variant's design as the preflight holds them. The verdict is
    computed once per distinct set of points (their bytes' digest) and variant design.
    """
    sources = recorded_preview(result)
    if sources is None:
        return None
    component = next(iter(sources.values()))[0]
    spacing = preview_spacing(scenario, component, design) if component in scenario.components else design.Ts
    samples = samples_from_result(result, sources, spacing)
    variant_design = _VARIANT_DESIGNS.get((scenario, design), None, lambda: design_for_scenario(scenario, design))
    digest = hashlib.blake2b(np.ascontiguousarray(samples.times).tobytes()
                             + np.ascontiguousarray(samples.points).tobytes(), digest_size=20).digest()
    return _VERDICTS.get((variant_design,), (samples.points.shape, digest),
                         lambda: admissibility_violation(samples, variant_design) is None)
