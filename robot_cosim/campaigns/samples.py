"""The robot side of a Monte-Carlo campaign: what is perturbed, what is measured, the summary.

The generic machinery (:mod:`orchestrator.campaigns.sweep`) runs a campaign from two callables; this
module supplies them for the 5R scenario, plus the summary and figures:

- :func:`perturbation_for` binds a :class:`PerturbationModel` to a scenario (the components
  running ``Plant5R.fmu``, ``TcpEstimator.fmu`` and ``Reference.fmu``): a picklable callable
  ``(sample_id, seed) -> {component: {parameter: value}}``.
- :class:`SampleMetrics`: ``(result, context) -> {metric: value}``: the flattened summary of
  :func:`analysis.metrics.summarise_run` (the metric code of ``orchestrator run``), plus the
  checks of the design's hypotheses along the run (:func:`guarantee_checks`).

The campaign's summary, table and figure come from its rows (:mod:`analysis.campaign`).

Randomness. Sample ``i`` of a campaign with seed ``s`` draws everything from
``numpy.random.SeedSequence([s, i])``, spawned into six independent streams (plant
parameters, initial position, encoder, reference, the sensor fault of ``sweep --faults`` and
the calibration of ``sweep --calibration``, :mod:`.calibration`): a sample is reproducible on
its own, and changing one group's bounds (or adding the faults or the calibration) does not
change the values drawn for the others.

Perturbation models (bounds; ``docs/campaign.md`` explains the choice):

``design`` (within the designed uncertainty)
    each mass (m_c, m_L1, m_L2, m_l1, m_l2) and each inertia (I_L1, I_L2, I_l1, I_l2, I_c)
    of the REAL plant × (1 + U(−10 %, +10 %)), independently; each link length (L1, L2,
    l1, l2) + U(−0.25, +0.25) mm; the initial TCP position r(0) + U(−5, +5) mm per axis (at
    rest); the encoder resolution from {0 (ideal), 2^14, 2^16, 2^18} counts per revolution;
    the reference phase φ ~ U(0, 2π) of its slowest axis, applied as a time shift of the
    whole figure (phase_x += φ f_x / f_slow, phase_y += φ f_y / f_slow: the scenario's path,
    started at another point of it; independent phases would move the Lissajous figure into
    the cut corners of the workspace, where the reference is not admissible).
``nominal`` (none)
    the scenario as it is (ideal encoder, no phase shift): with ``--faults`` a campaign over
    the fault alone.
``beyond`` (past the designed uncertainty)
    as ``design``, but every mass and inertia × k · (1 + U(−2 %, +2 %)) with one factor
    k ~ U(1, 5) per sample: the campaign maps where the guarantees stop holding.

Within the design is checked per sample, along the run
(:func:`analysis.guarantees.guarantee_checks`): the tube argument on the estimate,
x̂_{k+1} − x̄_{k+1} = A_K (x̂_k − x̄_k) + w_k (− B d̂_k for the compensated RMPC-T) ∈ Φ, needs
every REALISED one-step disturbance w_k = x̂_{k+1} − A x̂_k − B u_k to lie in W, and the bound
on the true state needs every estimation error x_k − x̂_k to lie in V. ``w_gauge_max`` and
``v_gauge_max`` are the largest Minkowski gauges (≤ 1: inside), ``within_design`` both ≤ 1;
the summary's ``shift_step_*`` figures check the tube step itself.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from analysis.guarantees import gauge, guarantee_checks, phi_plus_v, true_tube_violations
from analysis.metrics import summarise_run
from analysis.signals import is_mpc

# Imported here, before a worker loads any FMU: importing scipy.optimize (HiGHS) AFTER the
# pythonfmu FMUs were loaded makes the Dask worker process abort at exit (glibc "free():
# corrupted unsorted chunks"); unpickling the campaign's callables imports this module first.
from fmus.runtime.design_data import ControllerDesign, load_design
from fmus.runtime.reference import SinusoidalReference
from fmus.runtime.robot import REAL
from orchestrator.results import SimulationResult
from orchestrator.scenario import model_description

from ..errors import RobotCosimError
from ..system import design_for_scenario
from .calibration import BoundCalibration
from .envelope import a_priori_envelope
from .faults import FaultModel, injected_fault
from .reference import sample_reference_admissible

__all__ = ["MODELS", "PerturbationModel", "BoundPerturbation", "SampleMetrics", "perturbation_for", "prepare_metrics",
           "guarantee_checks", "true_tube_violations", "gauge", "a_priori_envelope",
           "MASS_NAMES", "INERTIA_NAMES", "LENGTH_NAMES"]

PLANT_FMU = "Plant5R.fmu"
ESTIMATOR_FMU = "TcpEstimator.fmu"
REFERENCE_FMU = "Reference.fmu"
MASS_NAMES = ("m_c", "m_L1", "m_L2", "m_l1", "m_l2")
INERTIA_NAMES = ("I_L1", "I_L2", "I_l1", "I_l2", "I_c")
LENGTH_NAMES = ("L1", "L2", "l1", "l2")


class CampaignSetupError(RobotCosimError, ValueError):
    """The scenario does not fit the perturbation model (a component is missing)."""


# --------------------------------------------------------------------------------------
# perturbation models


@dataclass(frozen=True)
class PerturbationModel:
    """Bounds of the random perturbations of one sample (see the module docstring).

    Relative ranges multiply the nominal value by ``1 + U(lo, hi)``; ``common_scale``
    (when not None) multiplies every mass and inertia by one extra factor ``U(lo, hi)``
    per sample.
    """

    name: str
    description: str
    mass_rel: tuple[float, float] = (-0.10, 0.10)
    inertia_rel: tuple[float, float] = (-0.10, 0.10)
    length_abs: tuple[float, float] = (-0.25e-3, 0.25e-3)
    start_offset: float = 5e-3
    encoder_counts: tuple[int, ...] = (0, 2 ** 14, 2 ** 16, 2 ** 18)
    phase_range: tuple[float, float] = (0.0, 2.0 * math.pi)
    common_scale: tuple[float, float] | None = None

    def bounds(self) -> dict[str, Any]:
        """The bounds as plain data (for campaign.json and the docs)."""
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()}


MODELS: dict[str, PerturbationModel] = {
    "design": PerturbationModel(
        "design", "within the designed uncertainty: masses and inertias ±10 %, link lengths "
                  "±0.25 mm, start ±5 mm, encoder {0, 2^14, 2^16, 2^18}, reference time shift "
                  "(phase U(0, 2π))"),
    "beyond": PerturbationModel(
        "beyond", "past the designed uncertainty: masses and inertias × k (1 ± 2 %), k ~ U(1, 5); "
                  "the rest as 'design'",
        mass_rel=(-0.02, 0.02), inertia_rel=(-0.02, 0.02), common_scale=(1.0, 5.0)),
    "nominal": PerturbationModel(
        "nominal", "no perturbation: the scenario's robot, start, ideal encoder and reference (with --faults: "
                   "the fault alone varies)",
        mass_rel=(0.0, 0.0), inertia_rel=(0.0, 0.0), length_abs=(0.0, 0.0), start_offset=0.0,
        encoder_counts=(0,), phase_range=(0.0, 0.0)),
}


def component_of(scenario: Any, fmu_name: str) -> str:
    """Name of the scenario component running ``fmu_name``.

    Parameters
    ----------
    scenario : Scenario
        The scenario.
    fmu_name : str
        An FMU file name, e.g. ``"Plant5R.fmu"``.

    Returns
    -------
    str

    Raises
    ------
    CampaignSetupError
        If no component runs it.
    """
    for name, component in scenario.components.items():
        if component.fmu.name == fmu_name:
            return name
    raise CampaignSetupError(f"the scenario has no component running {fmu_name}; the campaign "
                             f"perturbs the plant, the estimator and the reference")


@dataclass(frozen=True)
class BoundPerturbation:
    """A :class:`PerturbationModel` bound to a scenario: ``(sample_id, seed) -> overrides``."""

    model: PerturbationModel
    plant: str
    estimator: str
    reference: str
    nominal: Mapping[str, float]
    start: tuple[float, float]
    phases: tuple[float, float] = (0.0, 0.0)
    frequencies: tuple[float, float] = (1.0, 1.0)
    faults: FaultModel | None = None
    calibration: BoundCalibration | None = None

    def identity(self) -> dict[str, Any]:
        """The bounds a campaign's rows depend on: ``perturbation``, and ``faults``, ``calibration`` if drawn."""
        return {"perturbation": self.model.bounds(),
                **({"faults": self.faults.bounds()} if self.faults is not None else {}),
                **({"calibration": self.calibration.bounds()} if self.calibration is not None else {})}

    def __call__(self, sample_id: int, seed: int) -> dict[str, dict[str, Any]]:
        """The parameter overrides ``{component: {parameter: value}}`` of one sample."""
        m = self.model
        plant_rng, start_rng, encoder_rng, reference_rng, fault_rng, calibration_rng = (
            np.random.default_rng(s) for s in np.random.SeedSequence([int(seed), int(sample_id)]).spawn(6))
        scale = 1.0 if m.common_scale is None else float(plant_rng.uniform(*m.common_scale))
        plant: dict[str, Any] = {}
        for names, (lo, hi) in ((MASS_NAMES, m.mass_rel), (INERTIA_NAMES, m.inertia_rel)):
            for name in names:
                plant[name] = float(self.nominal[name] * scale * (1.0 + plant_rng.uniform(lo, hi)))
        for name in LENGTH_NAMES:
            plant[name] = float(self.nominal[name] + plant_rng.uniform(*m.length_abs))
        offset = start_rng.uniform(-m.start_offset, m.start_offset, size=2)
        plant["x0"] = float(self.start[0] + offset[0])
        plant["y0"] = float(self.start[1] + offset[1])
        counts = int(m.encoder_counts[int(encoder_rng.integers(len(m.encoder_counts)))])
        # a time shift of the whole figure: phase phi of the slowest axis, the other axis
        # shifted by the same time (the path is the scenario's, started at another point)
        phi = float(reference_rng.uniform(*m.phase_range))
        positive = [f for f in self.frequencies if f > 0.0]
        slow = min(positive) if positive else 1.0
        phase = [math.fmod(p0 + phi * f / slow, 2.0 * math.pi) for p0, f in zip(self.phases, self.frequencies)]
        estimator: dict[str, Any] = {"counts_per_revolution": counts}
        if self.faults is not None:
            estimator.update(self.faults.draw(fault_rng))
        if self.calibration is not None:
            estimator.update(self.calibration.draw(calibration_rng, {**self.nominal, **plant}))
        return {self.plant: plant,
                self.estimator: estimator,
                self.reference: {"phase_x": phase[0], "phase_y": phase[1]}}


def perturbation_for(scenario: Any, model: str | PerturbationModel = "design", faults: FaultModel | None = None,
                     calibration: BoundCalibration | None = None) -> BoundPerturbation:
    """Bind ``model`` to ``scenario``: the picklable perturbation of a campaign.

    Nominal plant values: the real robot's parameter set with the scenario's plant parameters
    on top; the start position is the reference at the start time.

    Parameters
    ----------
    scenario : Scenario
        Must run ``Plant5R.fmu``, ``TcpEstimator.fmu`` and ``Reference.fmu``.
    model : str or PerturbationModel
        A name of :data:`MODELS` or a model.
    faults : FaultModel, optional
        Inject one sensor fault per sample (:mod:`robot_cosim.campaigns.faults`), on the
        scenario's step, the fault times capped 0.5 s before its stop time.
    calibration : BoundCalibration, optional
        Set the estimator's geometry to a calibration of each sample's plant
        (:mod:`robot_cosim.campaigns.calibration`, bound to the campaign's design).

    Returns
    -------
    BoundPerturbation
        ``(sample_id, seed) -> {component: {parameter: value}}``.

    Raises
    ------
    CampaignSetupError
        For an unknown model name or a missing component.
    """
    if isinstance(model, str):
        if model not in MODELS:
            raise CampaignSetupError(f"unknown perturbation model '{model}' (known: {', '.join(MODELS)})")
        model = MODELS[model]
    plant = component_of(scenario, PLANT_FMU)
    # the plant the FMU is (its start values: the real robot of the design it was built for), then the scenario's
    variables = {v.name: v.start for v in model_description(scenario.components[plant].fmu).modelVariables}
    nominal = {**{n: float(value if variables.get(n) is None else variables[n]) for n, value in REAL.as_dict().items()},
               **{k: float(v) for k, v in scenario.components[plant].parameters.items() if isinstance(v, (int, float))}}
    reference = reference_of(scenario)
    x, y = reference.sample(scenario.start_time)[:2]
    return BoundPerturbation(model, plant, component_of(scenario, ESTIMATOR_FMU),
                             component_of(scenario, REFERENCE_FMU), nominal, (float(x), float(y)),
                             (reference.phase_x, reference.phase_y),
                             (reference.frequency_x, reference.frequency_y),
                             None if faults is None else _fault_model_for(faults, scenario), calibration)


def _fault_model_for(faults: FaultModel, scenario: Any) -> FaultModel:
    """``faults`` on the scenario's step, its fault times capped 0.5 s before the stop time."""
    lo, hi = faults.time_range
    hi = max(scenario.start_time, min(hi, scenario.stop_time - 0.5))
    return dataclasses.replace(faults, step_size=scenario.step_size, time_range=(min(lo, hi), hi))


# --------------------------------------------------------------------------------------
# checks of the design's hypotheses along a run


def _flatten(summary: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in summary.items():
        if isinstance(value, Mapping):
            out.update(_flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


_DESIGNS: dict[str, ControllerDesign] = {}
_DROPPED_SUMMARY_KEYS = ("schema", "controller", "settings", "solve_time_source", "hypotheses")  # guarantee_checks


@dataclass(frozen=True)
class SampleMetrics:
    """``evaluate`` of a campaign: the flattened run summary plus :func:`guarantee_checks`.

    Also ``fault_injected`` / ``fault_injected_joint`` (the sensor fault the sample injects,
    :func:`robot_cosim.campaigns.faults.injected_fault`), ``plant_mass_ratio`` (total mass of
    the sample's plant / that of the real robot
    the design was made for) and ``reference_admissible`` (the sample's reference passes
    :func:`robot_cosim.preflight.check_reference`). The design is read from ``design_path``
    once per process.
    """

    design_path: str

    def design(self) -> ControllerDesign:
        """The design, read once per process."""
        design = _DESIGNS.get(self.design_path)
        if design is None:
            design = _DESIGNS[self.design_path] = load_design(self.design_path)
        return design

    def __call__(self, result: SimulationResult, context: Mapping[str, Any]) -> dict[str, Any]:
        """The metrics of one sample's run (``context``: variant, parameters, scenario)."""
        design = self.design()
        checks = guarantee_checks(result, design)
        summary = summarise_run(result, design, controller=str(context.get("variant")), settings={}, checks=checks)
        row = _flatten({k: v for k, v in summary.items() if k not in _DROPPED_SUMMARY_KEYS})
        row.update(checks)
        parameters = context.get("parameters", {})
        scenario = context.get("scenario")
        row["fault_injected"], row["fault_injected_joint"] = "none", 0
        if scenario is not None:
            estimator = dict(parameters.get(component_of(scenario, ESTIMATOR_FMU), {}))
            row["fault_injected"], row["fault_injected_joint"] = injected_fault(estimator)
        real = design.raw.get("real") or REAL.as_dict()
        row["plant_mass_ratio"] = None
        row["reference_admissible"] = None
        if scenario is not None:
            plant = component_of(scenario, PLANT_FMU)
            values = {**real, **dict(scenario.components[plant].parameters), **dict(parameters.get(plant, {}))}
            row["plant_mass_ratio"] = (sum(float(values[n]) for n in MASS_NAMES)
                                       / sum(float(real[n]) for n in MASS_NAMES))
            row["reference_admissible"] = sample_reference_admissible(result, scenario, design)
        return row


def prepare_metrics(scenario: Any, variants: Sequence[str | None], design: ControllerDesign) -> None:
    """Compute in this process what :class:`SampleMetrics` computes once per process for ``variants``.

    That is the Φ_K ⊕ V bound of each MPC variant's design (:func:`analysis.guarantees.phi_plus_v`,
    one LP per row of Φ_K, kept by the sets' content), which the checks of every MPC sample
    use: worker processes forked from this one (the worker server calls this before it serves:
    :func:`orchestrator.campaigns.cluster.start_worker_server`) start with it instead of each solving
    the LPs again.

    Parameters
    ----------
    scenario : Scenario
        The campaign's scenario.
    variants : sequence of str or None
        Its variants run.
    design : ControllerDesign
        The design file's design.
    """
    for variant in variants:
        run = scenario.with_variant(variant)
        outputs = {f"{c.name}.{v.name}" for c in run.components.values()
                   for v in model_description(c.fmu).modelVariables if v.causality == "output"}
        if is_mpc(outputs):  # the samples that check the true state against x̄ ⊕ Φ_K ⊕ V
            phi_plus_v(design_for_scenario(run, design))


def reference_of(scenario: Any) -> SinusoidalReference:
    """The sinusoid of the scenario's component running ``Reference.fmu``, which the campaign perturbs.

    Raises
    ------
    CampaignSetupError
        If there is no such component, it runs a table (the campaign perturbs the
        sinusoid's phase), or its parameters are not a sinusoid's.
    """
    name = component_of(scenario, REFERENCE_FMU)
    component = scenario.components[name]
    fields = SinusoidalReference.__dataclass_fields__
    unknown = [k for k in component.parameters if k not in fields and k not in ("preview_step", "preview_lead")]
    if unknown:
        raise CampaignSetupError(f"component '{name}': unknown reference parameter(s) {', '.join(unknown)}")
    try:
        return SinusoidalReference(**{k: float(v) for k, v in component.parameters.items() if k in fields})
    except ValueError as exc:
        raise CampaignSetupError(f"component '{name}': {exc}") from None
