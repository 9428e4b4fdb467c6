"""The end of ``sweep``: a campaign's summary, table and figures, from its file.

:func:`write_campaign_outputs` reads back the columns the summary needs
(:func:`orchestrator.campaigns.sweep.read_table`), writes ``summary.json`` (:func:`analysis.campaign.
summarise_campaign`, with the command's timing), ``mse_distribution.png`` and, for each
controller, ``worst_<controller>.png`` (its worst sample, re-run in this process), and logs
the timing line and the table (:func:`analysis.campaign.format_campaign_table`).
"""

from __future__ import annotations

import resource
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from analysis.campaign import format_campaign_table, plot_mse_distribution, summarise_campaign, worst_sample
from analysis.figures.worst_plot import plot_worst_sample
from analysis.metrics import write_summary_json
from orchestrator.campaigns import sweep

from ..system import RobotSystem

__all__ = ["SUMMARY_COLUMNS", "write_campaign_outputs"]

#: What the summary, the histogram and the worst samples read (:mod:`analysis.campaign`), ~9 bytes a cell.
SUMMARY_COLUMNS = (
    "sample_id", "variant", "status", "error", "mpc", "mse", "mse_estimated", "mse_estimated_settled",
    "violations.state_outside_X", "violations.torque_over_limit", "infeasible_steps", "qp_failures",
    "tube_violations", "shift_step_failures", "shift_step_gauge_max", "true_tube_violations", "within_design",
    "reference_admissible", "saturation_steps", "w_gauge_max", "v_gauge_max", "plant_mass_ratio",
    "fault_injected", "fault.injected_time_s", "fault.detected", "fault.detection_delay_s",
    "fault.time_to_rest_s", "fault.stopping_distance_m", "fault.max_excursion_m")


def write_campaign_outputs(campaign: sweep.Campaign, outcome: sweep.CampaignOutcome, system: RobotSystem,
                           out: Path, log: Callable[[str], Any], *, requested: int, started: float,
                           cluster_start_s: float) -> dict[str, Any]:
    """Write ``summary.json`` and the figures of a finished ``sweep``, and log its timing and table.

    Parameters
    ----------
    campaign : Campaign
        What ran (its variants, seed and perturbation re-run the worst samples).
    outcome : CampaignOutcome
        What :func:`orchestrator.campaigns.sweep.run_campaign` returned.
    system : RobotSystem
        The system (its design draws the figures).
    out : Path
        The campaign folder.
    log : callable
        ``log(line)``.
    requested : int
        The samples per controller the command asked for.
    started : float
        ``time.perf_counter()`` when the command asked for the cluster.
    cluster_start_s : float
        How long it waited for the cluster [s].

    Returns
    -------
    dict
        The summary as written.
    """
    variants = campaign.variants
    rows = sweep.read_table(outcome.csv_path, SUMMARY_COLUMNS)
    timing = {"cluster_start_s": cluster_start_s, "warmup_s": outcome.warmup_s,
              "samples_s": outcome.samples_s, "samples_per_s": outcome.samples_per_s}
    summary = summarise_campaign(rows, settings={
        "csv": str(outcome.csv_path), "identity": campaign.identity,
        "samples_requested": requested, "controllers_requested": [v or "run" for v in variants],
        "new_rows": outcome.new_rows, "skipped": outcome.skipped,
        "wall_time_s": time.perf_counter() - started, "lost": [list(x) for x in outcome.lost],
        "notes": outcome.notes, "timing": timing})
    write_summary_json(summary, out / "summary.json")
    plot_mse_distribution(rows, out / "mse_distribution.png")
    for variant in variants:
        label = variant or "run"
        worst = worst_sample(rows, label)
        if worst is None:
            continue
        sid = int(worst["sample_id"])
        result, _ = sweep.rerun_sample(campaign.scenario, variant, sid, campaign.seed, campaign.perturb)
        if result is not None:
            plot_worst_sample(result, system.design, label, sid, out / f"worst_{label}.png")
    timing["client_peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB
    write_summary_json(summary, out / "summary.json")  # again, with the peak over the whole command
    rate = f" ({outcome.samples_per_s:.1f} samples/s)" if outcome.samples_per_s else ""
    log(f"  sweep    {outcome.new_rows} new row(s), {outcome.skipped} already done, "
        f"{time.perf_counter() - started:.1f} s: cluster start {cluster_start_s:.1f} s, "
        f"warm-up {outcome.warmup_s:.1f} s, samples {outcome.samples_s:.1f} s{rate}; "
        f"client peak memory {timing['client_peak_rss_mib']:.0f} MiB")
    log("")
    log(format_campaign_table(summary))
    log(f"\nCampaign in {out}/ ({sweep.CSV_NAME}, summary.json, mse_distribution.png, worst_*.png)")
    return summary
