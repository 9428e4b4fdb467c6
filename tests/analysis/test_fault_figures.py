"""The campaign's sensor-fault figures and tables from rows (strings, as read back from campaign.csv)."""

from __future__ import annotations

import pytest

from analysis.campaign import (
    CAMPAIGN_TABLE_NOTES,
    fault_figures,
    format_campaign_table,
    format_fault_table,
    summarise_campaign,
)


def _row(sid, injected, detected, delay="", rest="", outside="0"):
    return {"sample_id": str(sid), "variant": "rmpct", "status": "ok", "fault_injected": injected,
            "fault.injected_time_s": "" if injected == "none" else "1.0", "fault.detected": detected,
            "fault.detection_delay_s": delay, "fault.time_to_rest_s": rest, "fault.stopping_distance_m": "0.05",
            "fault.max_excursion_m": "0.06", "violations.state_outside_X": outside}


def test_fault_figures_count_detections_misses_false_alarms_and_rests():
    rows = [_row(0, "stuck", "True", "0.01", "0.2"), _row(1, "stuck", "True", "0.07", ""),
            _row(2, "noise", "False"), _row(3, "none", "True", "", "0.1"), _row(4, "none", "False", outside="3")]
    f = fault_figures(rows)
    assert (f["injected"], f["detected"], f["false_alarms"], f["missed"]) == (3, 3, 1, 1)
    assert f["missed_by_kind"] == {"noise": 1} and f["not_at_rest"] == 1 and f["outside_X"] == 1
    assert f["detection_delay_s"]["p100"] == pytest.approx(0.07) and f["time_to_rest_s"]["p100"] == pytest.approx(0.2)
    table = format_fault_table(summarise_campaign(rows))
    assert "missed" in table and "1 (noise 1)" in table and "RMPC-T" in table


def test_rows_without_fault_columns_have_no_fault_figures():
    rows = [{"sample_id": "0", "variant": "rmpct", "status": "ok", "mse": "1e-5"}]
    assert fault_figures(rows) is None
    assert format_fault_table(summarise_campaign(rows)) == ""


def test_a_detection_before_the_injected_fault_acted_is_a_false_alarm():
    rows = [_row(0, "stuck", "True", "-0.5", "0.2"), _row(1, "stuck", "True", "0.02", "0.2")]
    f = fault_figures(rows)
    assert f["false_alarms"] == 1 and f["detection_delay_s"]["p0"] == pytest.approx(0.02)


def test_no_fault_table_when_no_fault_was_injected_or_detected():
    rows = [{**_row(k, "none", "False"), "variant": v, "mse": "1e-5", "within_design": "True"}
            for v in ("rmpct", "ctc") for k in range(3)]
    summary = summarise_campaign(rows)
    assert summary["controllers"]["rmpct"]["faults"]["injected"] == 0  # the rows have the fault columns
    assert format_fault_table(summary) == ""
    table = format_campaign_table(summary)
    assert "false alarms" not in table and "RMPC-T" in table
    rows[0] = {**rows[0], "fault.detected": "True"}  # a false alarm is worth a table
    assert "false alarms" in format_campaign_table(summarise_campaign(rows))


def test_every_percentage_of_the_campaign_table_is_explained_under_it():
    rows = [{"sample_id": "0", "variant": "rmpct", "status": "ok", "mse": "1e-5", "mpc": "True"}]
    table = format_campaign_table(summarise_campaign(rows))
    head = table.splitlines()[0]
    for column in ("violations", "feasible", "shift step in tube", "in design"):
        assert column in head
        assert any(line.startswith(f"{column}: % of the samples") for line in CAMPAIGN_TABLE_NOTES), column
    assert "\n".join(CAMPAIGN_TABLE_NOTES) in table
