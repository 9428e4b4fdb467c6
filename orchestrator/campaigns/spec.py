"""What a campaign runs and what a run of it did: :class:`Campaign`, :class:`CampaignOutcome`, the validation.

:mod:`orchestrator.campaigns.sweep` runs them (its docstring has the contract of the callables and
of the result file).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..scenario import Scenario, ScenarioError, checked_model_descriptions, parameters_problems
from .result_file import CampaignError
from .rows import read_rows
from .worker import Evaluate, Perturb, check_overrides

__all__ = ["Campaign", "CampaignOutcome", "validate_campaign"]


@dataclass(frozen=True)
class Campaign:
    """What to run: ``samples`` samples of ``scenario`` for each of ``variants``.

    Parameters
    ----------
    scenario : Scenario
        The base scenario.
    variants : tuple of str or None
        The variants to run (``None``: the base scenario).
    samples : int
        The samples per variant (ids ``0 .. samples - 1``).
    seed : int
        The campaign's seed, passed to ``perturb``.
    perturb, evaluate : callable
        See :mod:`orchestrator.campaigns.sweep`; both picklable (a :class:`~orchestrator.campaigns.content.WithFiles`
        for one that reads files).
    identity : Mapping, optional
        Everything the rows depend on beyond the sample id and variant; stored in
        ``campaign.json`` and must match when a campaign is resumed.
    retries : int, optional
        How often the scheduler retries a task that raised.
    """

    scenario: Scenario
    variants: tuple[str | None, ...]
    samples: int
    seed: int
    perturb: Perturb
    evaluate: Evaluate
    identity: Mapping[str, Any] = field(default_factory=dict)
    retries: int = 2


@dataclass
class CampaignOutcome:
    """What :func:`run_campaign` did.

    Parameters
    ----------
    new_rows : int
        The rows this run wrote.
    skipped : int
        Samples that already had a row.
    lost : list of tuple
        ``(variant, sample_id, reason)`` of the tasks that could not be run this time.
    csv_path : Path
        The campaign file.
    wall_time_s : float
        Wall time of :func:`run_campaign` (preparation, warm-up and samples).
    warmup_s : float, optional
        Wall time of the workers' warm-up (shipping the files, opening the co-simulations).
    samples_s : float, optional
        Wall time of the samples' phase: first submission to the last row on disk.
    notes : list of str, optional
        What the workers reported besides rows (a corrupted cache entry replaced, ...).
    """

    new_rows: int
    skipped: int
    lost: list[tuple[str, int, str]]
    csv_path: Path
    wall_time_s: float
    warmup_s: float = 0.0
    samples_s: float = 0.0
    notes: list[str] = field(default_factory=list)

    @property
    def rows(self) -> list[dict[str, str]]:
        """Every complete row of the file (old and new), read now: the whole file in memory.

        For large campaigns read the columns needed with :func:`read_table` instead.
        """
        return read_rows(self.csv_path)[1]

    @property
    def samples_per_s(self) -> float | None:
        """Throughput of the samples' phase (new rows per second), ``None`` without rows."""
        return self.new_rows / self.samples_s if self.new_rows and self.samples_s > 0 else None


def validate_campaign(campaign: Campaign) -> None:
    """Check the scenario of every variant and the perturbation of sample 0 against the FMUs.

    Parameters
    ----------
    campaign : Campaign
        The campaign.

    Raises
    ------
    CampaignError
        Naming the first problem.
    """
    if campaign.samples < 1:
        raise CampaignError(f"--samples must be at least 1, got {campaign.samples}")
    if not campaign.variants:
        raise CampaignError("the campaign has no variant to run")
    overrides = check_overrides(campaign.perturb(0, campaign.seed), 0)
    for variant in campaign.variants:
        sc = campaign.scenario.with_variant(variant)
        try:
            mds = checked_model_descriptions(sc)
        except ScenarioError as exc:
            raise CampaignError(f"{sc.label}" + (f" (variant '{variant}')" if variant else "")
                                + f": {exc.problems[0]}") from None
        for comp, values in overrides.items():
            if comp not in sc.components:
                raise CampaignError(f"the perturbation names the component '{comp}', which the scenario "
                                    f"does not have")
            variables = {v.name: v for v in mds[comp].modelVariables}
            problems = parameters_problems(comp, variables, values, sc.components[comp].fmu.name)
            if problems:
                raise CampaignError(f"perturbation: {problems[0]}")
