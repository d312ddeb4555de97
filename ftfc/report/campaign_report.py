"""The campaign report: one self-contained HTML page of a stored campaign folder.

Sections: a summary paragraph (what was flown, false alarms, isolations, the misses and what
they cost), the runs per plant, confusion matrix, isolation accuracy, detection delays per fault
class and kind, false alarms per flight hour with their exact interval, detectability per
component, envelope maps (all faults, then per fault class and kind), for designs compared on
the same runs the robustness map and the transitions (:mod:`ftfc.report.campaign_robustness`),
accommodation per
component, the banks' fault signature table, the thresholds and where they came from, the
linear twins' verdicts (summarised, then the differing runs) and the failed runs.

Reads stored results only (:mod:`ftfc.report.campaign_data`): no design, trim or flight, so it
works where JSBSim is not installed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from ftfc.report.campaign_accommodation import quality_frame, section_accommodation
from ftfc.report.campaign_data import CampaignData, read_campaign
from ftfc.report.campaign_design import modes_table, section_signature, section_thresholds
from ftfc.report.campaign_detection import (section_confusion, section_delays,
                                            section_detectability, section_envelope,
                                            section_false_alarms, section_isolation)
from ftfc.report.campaign_robustness import section_robustness, section_transitions
from ftfc.report.campaign_sweeps import section_predicted_detectability, section_swept_keys
from ftfc.report.campaign_twins import section_twins
from ftfc.report.html import Page, Report
from ftfc.report.tables import (MODE_NAME, as_bool, fault_of_row, format_cell, make_table,
                                modes_of, plain)

__all__ = ["campaign_report", "summary_paragraph"]


def campaign_report(folder: str | Path, output: str | Path | None = None, *,
                    signature: bool = True) -> Report:
    """Write the report of a campaign folder.

    Parameters
    ----------
    folder : str or Path
        A campaign folder (``ftfc campaign FILE -o DIR``).
    output : str or Path, optional
        Report folder; default ``folder/report``.
    signature : bool
        Show the fault signature table (from the stored design records). False leaves the
        section out.

    Returns
    -------
    Report

    Raises
    ------
    ReportError
        The folder is not a campaign folder, or holds no run.
    """
    data = read_campaign(folder)
    out = Path(output) if output is not None else data.folder / "report"
    meta = data.meta
    name = meta.get("name", data.folder.name)
    page = Page("campaign", f"Campaign report: {name}",
                f"{meta.get('description', '')} - folder {data.folder}, campaign file "
                f"{meta.get('campaign_file', '?')}, base scenario {meta.get('base_scenario', '?')}, "
                f"master seed {meta.get('master_seed', '?')}, ftfc {meta.get('ftfc_version', '?')}",
                out)
    df = data.table
    summary: dict[str, Any] = {
        "source": {"campaign_folder": str(data.folder.resolve()), "campaign": name,
                   "campaign_file": meta.get("campaign_file"),
                   "base_scenario": meta.get("base_scenario"),
                   "master_seed": meta.get("master_seed"), "digest": meta.get("digest"),
                   "status": meta.get("status"), "campaign_ftfc_version": meta.get("ftfc_version"),
                   "wall_time_s": meta.get("wall_time_s"),
                   "design_records": len(data.designs),
                   "aggregates": "recomputed from runs" if data.aggregates_recomputed
                   else "aggregates/aggregates.json"},
    }
    if meta.get("status") != "complete":
        page.notes.append(f"the campaign's status is {meta.get('status')!r}: the report shows the "
                          f"{len(df)} runs on disk of {meta.get('expansion', {}).get('runs', '?')}")
    if data.aggregates_recomputed:
        page.notes.append("aggregates/aggregates.json missing: the aggregates were recomputed "
                          "from the runs with ftfc.analysis.aggregates.aggregate")
    for n in page.notes:
        page.text(n, "bad")
    _overview(page, df, summary)
    page.summary_text = summary_paragraph(data, summary)
    section_confusion(page, data.aggregates["confusion_matrix"])
    section_isolation(page, data.aggregates["isolation_accuracy"])
    section_delays(page, df)
    section_false_alarms(page, data.aggregates["false_alarm_rate"], summary)
    section_detectability(page, df)
    section_predicted_detectability(page, data.folder)
    section_envelope(page, df, data.aggregates["by_flight_condition"])
    section_swept_keys(page, df, meta)
    section_robustness(page, df, summary)
    section_transitions(page, df, summary)
    modes_table(page, data)
    section_accommodation(page, df, summary)
    if signature:
        section_signature(page, data)
    section_thresholds(page, data, summary)
    section_twins(page, df, data.twins, summary)
    _failures(page, df)
    return page.write(summary)


def _overview(page: Page, df: pd.DataFrame, summary: dict) -> None:
    page.section("overview", "Overview")
    rows = []
    headline = {}
    for mode in modes_of(df):
        g = df[df["mode"] == mode]
        ok = g[g["status"] == "ok"]
        ff = ok[ok["fault_kind"] == "none"]
        faulty = ok[ok["fault_kind"] != "none"]
        det = int(as_bool(faulty["detected"]).sum())
        iso = int(as_bool(faulty["isolation_correct"]).sum())
        wrong = int((as_bool(faulty["detected"]) & ~as_bool(faulty["isolation_correct"])
                     & (faulty["isolated_component"] != "")).sum())
        twins = int((g["twin_of"] != "").sum())
        row = [MODE_NAME.get(mode, mode), len(g), len(ok), int((g["status"] == "diverged").sum()),
               int((g["status"] == "error").sum()), twins, len(ff),
               int(as_bool(ok["false_alarm"]).sum()), len(faulty), det, iso, wrong,
               iso / len(faulty) if len(faulty) else None,
               float(ff["duration_s"].fillna(0).sum()) / 3600.0,
               float(g["duration_s"].fillna(0).sum()) / 3600.0]
        rows.append(row)
        headline[mode] = dict(zip(("runs", "ok", "diverged", "error", "linear_twins",
                                   "fault_free_runs", "false_alarms", "faulty_runs", "detected",
                                   "isolated_correctly", "isolated_wrongly",
                                   "isolation_correct_fraction", "fault_free_flight_hours",
                                   "flight_hours"), row[1:]))
    summary["headline"] = headline
    page.table("overview", make_table(
        "Runs per plant (rates count only runs with status ok)",
        ["plant", "runs", "ok", "diverged", "error", "of which linear twins", "fault-free ok",
         "false alarms", "faulty ok", "detected", "isolated correctly", "isolated wrongly",
         "isolated correctly", "fault-free flight time", "flight time"],
        rows, ["", "", "", "", "", "", "", "", "", "", "", "", "fraction", "h", "h"],
        "Linear rows include the linear twins of the JSBSim runs when the campaign asked for "
        "them; plants are never pooled (different plants, and in general different thresholds). "
        "The false-alarm rate's time at risk also counts the pre-onset part of the faulty runs."))


def summary_paragraph(data: CampaignData, summary: dict) -> str:
    """One paragraph: what was flown, false alarms, isolations, the misses and why."""
    df = data.table
    conds = df.drop_duplicates(["altitude_ft", "kcas"])
    kinds = df.loc[df["fault_kind"] != "none"].drop_duplicates(
        ["fault_class", "fault_component", "fault_kind"])
    def span(col: str, unit: str) -> str:
        lo, hi = float(conds[col].min()), float(conds[col].max())
        return f"{format_cell(lo)} {unit}" if lo == hi else f"{format_cell(lo)}-{format_cell(hi)} {unit}"

    parts = [f"{len(df):,} runs of {format_cell(float(df['duration_s'].max()))} s at "
             f"{len(conds)} flight condition{'s' if len(conds) != 1 else ''} "
             f"({span('altitude_ft', 'ft')}, {span('kcas', 'KCAS')}), {len(kinds)} fault cases "
             "(component and kind) and fault-free runs."]
    q = quality_frame(df)
    for mode, h in summary.get("headline", {}).items():
        name = MODE_NAME.get(mode, mode)
        g = df[(df["mode"] == mode) & (df["status"] == "ok") & (df["fault_kind"] != "none")]
        missed = g[~as_bool(g["detected"])]
        top = missed.groupby(["fault_class", "fault_component", "fault_kind"]).size() \
            .sort_values(ascending=False).head(3)
        miss_txt = ", ".join(f"{c} {comp} {k} ({n})" for (c, comp, k), n in top.items())
        qm = q[(q["mode"] == mode) & ~q["detected"]] if len(q) else q
        hazard = ""
        if len(qm) and qm["bank_max_deg"].notna().any():
            bad = qm[(qm["bank_max_deg"] > qm["fault_free_bank_max_deg"] + 10.0) | (qm["status"] == "diverged")]
            hazard = (f"; {len(bad)} of the missed faults banked the aircraft more than 10 deg "
                      "beyond its fault-free twin or diverged, the others were latent "
                      "(see Accommodation)") if len(bad) else \
                "; none of the missed faults banked the aircraft more than 10 deg beyond its twin"
        n = format_cell
        parts.append(
            f"{name[0].upper() + name[1:]}: {n(h['false_alarms'])} false "
            f"alarm{'s' if h['false_alarms'] != 1 else ''} in {n(h['fault_free_runs'])} fault-free "
            f"runs ({n(h['fault_free_flight_hours'])} h of fault-free flight); of "
            f"{n(h['faulty_runs'])} faulty runs {n(h['detected'])} detected, "
            f"{n(h['isolated_correctly'])} isolated correctly, {n(h['isolated_wrongly'])} wrongly; "
            f"{n(len(missed))} missed"
            + (f", most often {miss_txt}" if miss_txt else "") + hazard
            + (f"; {h['diverged']} diverged, {h['error']} failed" if h["diverged"] or h["error"] else "")
            + ".")
    if data.twins is not None and not data.twins.empty:
        agree = int(as_bool(data.twins["verdicts_agree"]).sum())
        parts.append(f"The linear twins' verdicts agree with JSBSim's in {agree:,} of "
                     f"{len(data.twins):,} pairs.")
    return " ".join(parts)


def _failures(page: Page, df: pd.DataFrame) -> None:
    page.section("failures", "Failed runs and wrong verdicts")
    bad = df[df["status"] != "ok"]
    page.table("failed_runs", make_table(
        "Runs that did not finish ok (left out of every rate)",
        ["run", "seed", "mode", "fault", "status", "reason"],
        [[r["run_id"], int(r["seed"]), r["mode"], fault_of_row(r), r["status"], r["reason"]]
         for _, r in bad.iterrows()]))
    ok = df[df["status"] == "ok"]
    wrong = ok[as_bool(ok["false_alarm"]) | ~as_bool(ok["isolation_correct"])]
    rows = []
    for _, r in wrong.iterrows():
        v = []
        if as_bool(pd.Series([r["false_alarm"]])).iloc[0]:
            v.append(f"false alarm at {format_cell(plain(r['false_alarm_time_s']))} s")
        if as_bool(pd.Series([r["missed_detection"]])).iloc[0]:
            v.append("not detected")
        v.append(f"isolated {r['isolated_component'] or 'nothing'}")
        rows.append([r["run_id"], r["mode"], r["twin_of"] or "", fault_of_row(r), "; ".join(v),
                     plain(r["detection_delay_s"])])
    page.table("wrong_verdicts", make_table(
        "Ok runs with a false alarm, a missed detection or a wrong or missing isolation",
        ["run", "mode", "twin of", "fault", "verdict", "detection delay"], rows,
        ["", "", "", "", "", "s"]))
