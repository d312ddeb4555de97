"""Campaign report section on accommodation: what each fault cost the flight, per component.

Reads the accommodation quality every run stored (``accommodation_quality`` in the run summary,
in the ``extra`` column of ``runs.csv``; one definition, :mod:`ftfc.analysis.accommodation`):
tracking over a fixed window after onset against the manoeuvre amplitude and the fault-free
twin, worst bank and side-slip, time outside tolerance, saturation, time to accommodation. Then
the faults that were not accommodated (missed, or detected but not isolated) with their
consequence.
"""

from __future__ import annotations

import math
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.analysis.accommodation import DEFINITION  # noqa: E402
from ftfc.report.campaign_data import extra_of  # noqa: E402
from ftfc.report.html import Page  # noqa: E402
from ftfc.report.tables import (MODE_NAME, RAD2DEG, as_bool, fault_of_row, make_table,  # noqa: E402
                                modes_of)

__all__ = ["section_accommodation", "quality_frame"]


def _deg(v: Any) -> float:
    return math.nan if v is None else float(v) * RAD2DEG


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def quality_frame(df: pd.DataFrame) -> pd.DataFrame:
    """One row per ok faulty run with its stored accommodation quality, angles in deg.

    Columns: ``run_id, mode, fault_class, fault_kind, fault_component, fault_segment, detected,
    isolation_correct, accommodated, accommodation_delay_s, tracking_rms_over_amplitude,
    fault_free_tracking_rms_over_amplitude, tracking_excess_rms_over_amplitude, bank_max_deg,
    fault_free_bank_max_deg, sideslip_max_deg, fault_free_sideslip_max_deg,
    time_outside_tolerance_s, fault_free_time_outside_tolerance_s, saturation_healthy_s``
    (the longest time any surface other than the faulty segment sat at its limit).
    """
    ok = df[(df["status"] != "error") & (df["fault_kind"] != "none")]
    rows = []
    for (_, r), ex in zip(ok.iterrows(), extra_of(ok)):
        q = ex.get("accommodation_quality")
        if not isinstance(q, dict):
            continue
        faulty_seg = (f"{r['fault_component']}_{int(r['fault_segment'])}"
                      if r["fault_class"] == "actuator" else None)
        sat = q.get("saturation_time_s") or {}
        healthy = [v for k, v in sat.items() if k != faulty_seg and v is not None]
        rows.append({
            "run_id": r["run_id"], "mode": r["mode"], "status": r["status"],
            "fault": fault_of_row(r), "fault_class": r["fault_class"],
            "fault_kind": r["fault_kind"], "fault_component": r["fault_component"],
            "detected": bool(as_bool(pd.Series([r["detected"]])).iloc[0]),
            "isolation_correct": bool(as_bool(pd.Series([r["isolation_correct"]])).iloc[0]),
            "isolated_component": r["isolated_component"],
            "accommodated": bool(q.get("accommodated")),
            "accommodation_delay_s": _num(q.get("accommodation_delay_s")),
            "tracking_rms_over_amplitude": _num(q.get("tracking_rms_over_amplitude")),
            "fault_free_tracking_rms_over_amplitude": _num(q.get("fault_free_tracking_rms_over_amplitude")),
            "tracking_excess_rms_over_amplitude": _num(q.get("tracking_excess_rms_over_amplitude")),
            "tracking_rms_deg": _deg(q.get("tracking_rms_rad")),
            "bank_max_deg": _deg(q.get("bank_max_rad")),
            "fault_free_bank_max_deg": _deg(q.get("fault_free_bank_max_rad")),
            "sideslip_max_deg": _deg(q.get("sideslip_max_rad")),
            "fault_free_sideslip_max_deg": _deg(q.get("fault_free_sideslip_max_rad")),
            "time_outside_tolerance_s": _num(q.get("time_outside_tolerance_s")),
            "fault_free_time_outside_tolerance_s": _num(q.get("fault_free_time_outside_tolerance_s")),
            "saturation_healthy_s": max(healthy) if healthy else math.nan,
            "window_s": _num(q.get("window_s")),
        })
    return pd.DataFrame(rows)


def _med(s: pd.Series) -> float | None:
    s = s.dropna()
    return float(s.median()) if len(s) else None


def _max(s: pd.Series) -> float | None:
    s = s.dropna()
    return float(s.max()) if len(s) else None


def section_accommodation(page: Page, df: pd.DataFrame, summary: dict) -> None:
    page.section("accommodation", "Accommodation")
    page.text(DEFINITION)
    q = quality_frame(df)
    if q.empty:
        page.text("No run of this campaign stored its accommodation quality (a campaign made "
                  "before ftfc stored it, or one without faults).", "bad")
        summary["accommodation"] = None
        return
    lin = q[q["mode"] == "linear"]
    if len(lin) and lin["bank_max_deg"].isna().all():
        page.text("Linear runs of a campaign fly as unrecorded vectorised batches: their bank "
                  "angle, side-slip and surface positions are not kept, so those columns are "
                  "empty (-) for them; their tracking measures come from the running integral "
                  "of the squared tracking error both loops keep.", "note")
    rows = []
    for (mode, c, comp), g in q.groupby(["mode", "fault_class", "fault_component"], sort=True):
        acc = g[g["accommodated"]]
        rows.append([mode, c, comp, len(g), int(g["detected"].sum()), len(acc),
                     _med(acc["accommodation_delay_s"]),
                     _med(acc["tracking_excess_rms_over_amplitude"]),
                     _max(acc["tracking_excess_rms_over_amplitude"]),
                     _max(acc["bank_max_deg"]), _max(acc["fault_free_bank_max_deg"]),
                     _max(acc["sideslip_max_deg"]), _max(acc["fault_free_sideslip_max_deg"]),
                     _med(acc["time_outside_tolerance_s"]),
                     _med(acc["fault_free_time_outside_tolerance_s"]),
                     _max(acc["saturation_healthy_s"])])
    page.table("accommodation_by_component", make_table(
        "Accommodated faults per component: what they cost against the fault-free twin",
        ["mode", "class", "component", "faulty runs", "detected", "accommodated",
         "median onset to accommodation", "median tracking excess / amplitude",
         "largest tracking excess / amplitude", "worst bank", "worst bank fault-free",
         "worst side-slip", "worst side-slip fault-free", "median time outside tolerance",
         "median fault-free time outside tolerance", "longest healthy-surface saturation"],
        rows, ["", "", "", "", "", "", "s", "-", "-", "deg", "deg", "deg", "deg", "s", "s", "s"],
        "Columns after 'accommodated' are over the accommodated runs only. Tracking excess: RMS "
        "tracking error over the window minus the twin's, over the manoeuvre amplitude (0: as "
        "good as without the fault). Saturation counts every surface except the faulty "
        "segment (a hard-over segment sits at its stop by definition)."))
    summary["accommodation"] = {
        "faulty_runs": int(len(q)), "accommodated": int(q["accommodated"].sum()),
        "tracking_excess_rms_over_amplitude_max": _max(q.loc[q["accommodated"],
                                                             "tracking_excess_rms_over_amplitude"]),
    }
    # what the faults that were not accommodated did
    na = q[~q["accommodated"]].sort_values(["mode", "fault_class", "fault_component", "fault_kind"])
    nrows = []
    for (mode, c, comp, kind), g in na.groupby(["mode", "fault_class", "fault_component", "fault_kind"],
                                               sort=True):
        why = "missed" if not g["detected"].any() else (
            "detected, not isolated" if not g["detected"].all() else "detected, not accommodated")
        if g["detected"].any() and not g["detected"].all():
            why = "missed or not isolated"
        nrows.append([mode, c, comp, kind, len(g), why, int((g["status"] == "diverged").sum()),
                      _med(g["tracking_excess_rms_over_amplitude"]),
                      _max(g["tracking_excess_rms_over_amplitude"]), _max(g["bank_max_deg"]),
                      _max(g["fault_free_bank_max_deg"]), _max(g["sideslip_max_deg"]),
                      _max(g["time_outside_tolerance_s"]),
                      _max(g["fault_free_time_outside_tolerance_s"])])
    page.table("not_accommodated", make_table(
        "Faults not accommodated and their consequence",
        ["mode", "class", "component", "kind", "runs", "why", "diverged",
         "median tracking excess / amplitude", "largest tracking excess / amplitude",
         "worst bank", "worst bank fault-free", "worst side-slip", "longest time outside tolerance",
         "its fault-free time outside tolerance"],
        nrows, ["", "", "", "", "", "", "", "-", "-", "deg", "deg", "deg", "s", "s"],
        "A missed fault that costs nothing (excess near 0, bank as fault-free) is latent; one "
        "that banks the aircraft far beyond the twin, or diverges, is a hazard the banks did "
        "not see."))
    summary["not_accommodated"] = {"runs": int(len(na)),
                                   "diverged": int((na["status"] == "diverged").sum())}
    # figure: tracking excess per component, accommodated vs not
    comps = sorted({(c, comp) for c, comp in zip(q["fault_class"], q["fault_component"])})
    modes = modes_of(q)
    fig, axes = plt.subplots(len(modes), 2, figsize=(11, 2.9 * len(modes) + 0.8), squeeze=False)
    for i, mode in enumerate(modes):
        g = q[q["mode"] == mode]
        for j, (col, label) in enumerate((("tracking_excess_rms_over_amplitude",
                                           "tracking excess RMS / amplitude [-]"),
                                          ("bank_max_deg", "worst bank in the window [deg]"))):
            ax = axes[i, j]
            for x, (c, comp) in enumerate(comps):
                for acc, colour, dx in ((True, "tab:green", -0.12), (False, "tab:red", 0.12)):
                    v = g.loc[(g["fault_class"] == c) & (g["fault_component"] == comp)
                              & (g["accommodated"] == acc), col].to_numpy(float)
                    v = v[np.isfinite(v)]
                    if v.size:
                        ax.plot(np.full(v.size, x + dx), v, "o", ms=3.5, alpha=0.6, color=colour,
                                label=("accommodated" if acc else "not accommodated")
                                if x == 0 or not ax.get_legend_handles_labels()[1].count(
                                    "accommodated" if acc else "not accommodated") else None)
            if col == "bank_max_deg":
                ff = g["fault_free_bank_max_deg"].to_numpy(float)
                ff = ff[np.isfinite(ff)]
                if ff.size:
                    ax.axhline(float(np.max(ff)), color="0.4", ls="--", lw=0.8,
                               label="largest fault-free")
            ax.set_xticks(range(len(comps)), [f"{c}\n{comp}" for c, comp in comps], fontsize=7)
            ax.set_ylabel(label, fontsize=8)
            ax.set_title(MODE_NAME.get(mode, mode), fontsize=9, loc="left")
            ax.grid(alpha=0.3)
            handles, labels = ax.get_legend_handles_labels()
            if handles:
                uniq = dict(zip(labels, handles))
                ax.legend(uniq.values(), uniq.keys(), fontsize=7)
    fig.tight_layout()
    page.figure("accommodation", fig, "Per component: tracking excess over the manoeuvre "
                "amplitude and worst bank angle in the window after onset, accommodated (green) "
                "and not accommodated (red) faults")
