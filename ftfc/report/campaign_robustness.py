"""Campaign report sections for designs compared on the same runs ([sweep] designs).

* **Robustness map** (:func:`section_robustness`): for each design, the fault-free JSBSim
  runs' largest residual over its threshold at each flight condition (the worst residual and
  the worst seed; each residual's peak over the threshold in use at that sample, the summary's
  ``residual_peak_over_threshold_before_fault``), a table and a heat map per design: < 1 where
  the design holds, >= 1 where it false-alarms.
* **Transitions** (:func:`section_transitions`): per transition (the runs' ``description``,
  set by a ``[sweep] group`` entry) and design, the fault-free flight time, false alarms and
  worst ratio; the faulty runs' isolations per phase of the fault onset against the transition
  (before, during, after its manoeuvres), each design beside the others; rudder faults flown
  with an engine out.

A design is named from the run's overrides: ``schedule.enabled`` true is the scheduled
design, false a point design (made at ``design.altitude_ft`` / ``design.kcas`` when the run
names them, else at the run's start condition). Reads stored rows only.
"""

from __future__ import annotations

import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.report.campaign_data import extra_of, json_cell  # noqa: E402
from ftfc.report.html import Page  # noqa: E402
from ftfc.report.tables import as_bool, format_cell, make_table  # noqa: E402

__all__ = ["design_of", "has_design_axis", "robustness_frame", "section_robustness",
           "section_transitions", "transition_end_s", "phase_of"]

SCHEDULED = "scheduled"


def design_of(overrides: dict) -> str | None:
    """The design a run flew, in words, from its overrides; None without a design axis."""
    if "schedule.enabled" not in overrides:
        return None
    if overrides["schedule.enabled"]:
        return SCHEDULED
    h, v = overrides.get("design.altitude_ft"), overrides.get("design.kcas")
    if h is not None and v is not None:
        return f"point {format_cell(float(h))} ft / {format_cell(float(v))} KCAS"
    return "point (start condition)"


def has_design_axis(df: pd.DataFrame) -> bool:
    """Whether the campaign's runs name their design (a ``[sweep] designs`` axis)."""
    return bool(len(df)) and any(design_of(json_cell(o)) is not None for o in df["overrides"])


def _worst(ex: dict) -> float:
    r = ex.get("residual_peak_over_threshold_before_fault") or {}
    vals = [float(v) for v in r.values() if v is not None and math.isfinite(float(v))]
    return max(vals) if vals else math.nan


def transition_end_s(overrides: dict) -> tuple[float, float]:
    """(first start, last end) [s] of a run's manoeuvres, from its overrides (nan without):
    each from ``start_s`` over the change at its rate plus its ``transition_s`` (the rate builds
    up over half of it and washes out over the other half)."""
    man = overrides.get("manoeuvre") or []
    if not man:
        return math.nan, math.nan
    h0 = float(overrides.get("flight.altitude_ft", math.nan))
    v0 = float(overrides.get("flight.kcas", math.nan))
    starts, ends = [], []
    for m in man:
        tr = float(m.get("transition_s", 10.0))
        if m["kind"] == "altitude":
            dur = abs(float(m["target_ft"]) - h0) / (float(m["rate_ft_min"]) / 60.0)
            h0 = float(m["target_ft"])
        else:
            dur = abs(float(m["target_kcas"]) - v0) / float(m["rate_kt_s"])
            v0 = float(m["target_kcas"])
        starts.append(float(m["start_s"]))
        ends.append(float(m["start_s"]) + dur + tr)
    return min(starts), max(ends)


def phase_of(onset_s: float, overrides: dict) -> str:
    """``before``, ``during`` or ``after`` the run's transition (``steady`` without one)."""
    start, end = transition_end_s(overrides)
    if not math.isfinite(start):
        return "steady"
    return "before" if onset_s < start else ("during" if onset_s <= end else "after")


def robustness_frame(df: pd.DataFrame) -> pd.DataFrame:
    """The JSBSim ok rows with their design, transition, worst ratio and engine-out flag."""
    ok = df[(df["mode"] == "jsbsim") & (df["status"] == "ok")].copy()
    ov = [json_cell(o) for o in ok["overrides"]]
    ok["design"] = [design_of(o) for o in ov]
    ok["transition"] = [o.get("description") or "" for o in ov]
    ok["engine_out"] = [any(isinstance(f, dict) and f.get("target") == "engine"
                            for f in (o.get("faults") or [])) for o in ov]
    ok["ratio"] = [_worst(ex) for ex in extra_of(ok)]
    # free of the banks' faults: fault-free, or an engine failure alone (a condition flown
    # through, not a fault the banks isolate: any detection in such a run is a false alarm)
    engine_only = ok["fault_class"] == "engine"
    ok["banks_fault_free"] = (ok["fault_class"] == "none") | engine_only
    ok["alarm"] = np.where(engine_only, ok["first_detection_time_s"].notna(),
                           as_bool(ok["false_alarm"]))
    ok["phase"] = [phase_of(float(t), o) if isinstance(t, (int, float)) and math.isfinite(t)
                   else "" for t, o in zip(ok["onset_time_s"], ov)]
    return ok[ok["design"].notna()]


def _designs(rf: pd.DataFrame) -> list[str]:
    return sorted(rf["design"].unique(), key=lambda d: (d == SCHEDULED, d))


def section_robustness(page: Page, df: pd.DataFrame, summary: dict) -> None:
    """The robustness map: fault-free peak / threshold per condition and design."""
    if not has_design_axis(df):
        return
    rf = robustness_frame(df)
    ff = rf[rf["banks_fault_free"] & (rf["transition"] == "")]
    if ff.empty:
        return
    page.section("robustness", "Robustness map")
    designs = _designs(ff)
    conds = sorted({(float(a), float(v)) for a, v in zip(ff["altitude_ft"], ff["kcas"])})
    rows, out = [], []
    for h, v in conds:
        row: list = [h, v]
        for d in designs:
            g = ff[(ff["altitude_ft"] == h) & (ff["kcas"] == v) & (ff["design"] == d)]
            worst = float(g["ratio"].max()) if len(g) else None
            fa = int(g["alarm"].sum())
            row += [worst, f"{fa} / {len(g)}"]
            out.append({"altitude_ft": h, "kcas": v, "design": d, "runs": len(g),
                        "false_alarms": fa, "worst_peak_over_threshold": worst})
        rows.append(row)
    cols = ["altitude", "airspeed"]
    units = ["ft", "KCAS"]
    for d in designs:
        cols += [f"{d}: worst peak / threshold", f"{d}: false alarms / runs"]
        units += ["", ""]
    held = {d: sum(1 for r in out if r["design"] == d and r["worst_peak_over_threshold"] is not None
                   and r["worst_peak_over_threshold"] < 1.0) for d in designs}
    n = len(conds)
    page.text(f"Fault-free JSBSim runs at {n} flight conditions, each flown with "
              f"{len(designs)} designs on the same seeds and turbulence. The number is the largest "
              "residual norm over its threshold (each residual against the threshold in use at "
              "that sample; the worst residual and the worst seed): below 1 the design holds "
              "there, at 1 or more it raises a false alarm. "
              + "; ".join(f"{d}: < 1 at {held[d]} of {n} conditions" for d in designs) + ".")
    page.table("robustness_map", make_table(
        "Fault-free residual peak over threshold per flight condition and design",
        cols, rows, units,
        "Worst over the seeds of each condition. A point design flies its own LQR, banks and "
        "thresholds wherever it is flown; the scheduled design interpolates its nodes' on the "
        "measured air data."))
    _heat_map(page, ff, designs, conds)
    summary["robustness_map"] = {"conditions": n, "designs": designs,
                                 "conditions_held": held, "cells": out}


def _heat_map(page: Page, ff: pd.DataFrame, designs: list[str], conds: list) -> None:
    alts = sorted({h for h, _ in conds})
    spds = sorted({v for _, v in conds})
    fig, axes = plt.subplots(1, len(designs), figsize=(5.2 * len(designs), 4.4), squeeze=False,
                             constrained_layout=True)
    vmax = max(2.0, float(np.nanmax(ff["ratio"])) if ff["ratio"].notna().any() else 2.0)
    norm = matplotlib.colors.TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=vmax)
    im = None
    for ax, d in zip(axes[0], designs):
        grid = np.full((len(alts), len(spds)), np.nan)
        for i, h in enumerate(alts):
            for j, v in enumerate(spds):
                g = ff[(ff["altitude_ft"] == h) & (ff["kcas"] == v) & (ff["design"] == d)]
                if len(g):
                    grid[i, j] = float(g["ratio"].max())
        im = ax.imshow(grid, origin="lower", cmap="RdYlGn_r", norm=norm, aspect="auto")
        for i in range(len(alts)):
            for j in range(len(spds)):
                if np.isfinite(grid[i, j]):
                    ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            fontweight="bold" if grid[i, j] >= 1.0 else "normal")
        ax.set_xticks(range(len(spds)), [f"{v:.0f}" for v in spds])
        ax.set_yticks(range(len(alts)), [f"{h:,.0f}" for h in alts])
        ax.set_xlabel("calibrated airspeed [KCAS]")
        ax.set_ylabel("pressure altitude [ft]")
        ax.set_title(d)
    fig.colorbar(im, ax=axes[0].tolist(), label="fault-free residual peak / threshold")
    page.figure("robustness_map", fig,
                "Fault-free residual peak over threshold (worst residual, worst seed) per flight "
                "condition, one panel per design: green below 1 (the design holds), red at 1 or "
                "more (false alarms); empty cells were not flown.")


def section_transitions(page: Page, df: pd.DataFrame, summary: dict) -> None:
    """Transitions flown with each design: false alarms, isolations per phase, engine-out."""
    if not has_design_axis(df):
        return
    rf = robustness_frame(df)
    rf = rf[rf["transition"] != ""]
    if rf.empty:
        return
    page.section("transitions", "Transitions: designs compared on the same runs")
    designs = _designs(rf)
    ff = rf[rf["banks_fault_free"]]
    rows, out = [], {}
    for t in sorted(ff["transition"].unique(), key=list(ff["transition"]).index):
        row: list = [t]
        for d in designs:
            g = ff[(ff["transition"] == t) & (ff["design"] == d)]
            row += [len(g), int(g["alarm"].sum()),
                    float(g["ratio"].max()) if len(g) else None]
        rows.append(row)
    tot: list = ["all transitions"]
    for d in designs:
        g = ff[ff["design"] == d]
        hours = float(g["duration_s"].sum()) / 3600.0
        fa = int(g["alarm"].sum())
        tot += [len(g), fa, float(g["ratio"].max()) if len(g) else None]
        out[d] = {"fault_free_runs": len(g), "fault_free_flight_hours": hours, "false_alarms": fa,
                  "worst_peak_over_threshold": float(g["ratio"].max()) if len(g) else None}
    rows.append(tot)
    cols, units = ["transition"], [""]
    for d in designs:
        cols += [f"{d}: runs", f"{d}: false alarms", f"{d}: worst peak / threshold"]
        units += ["", "", ""]
    page.text("Fault-free: " + "; ".join(
        f"{d}: {v['false_alarms']} false alarm{'s' if v['false_alarms'] != 1 else ''} in "
        f"{v['fault_free_runs']} runs, {format_cell(v['fault_free_flight_hours'])} h of flight"
        for d, v in out.items()) + ".")
    page.table("transitions_fault_free", make_table(
        "Fault-free transitions per design (JSBSim)", cols, rows, units,
        "The same seeds, turbulence and manoeuvres for every design. Peak / threshold as in the "
        "robustness map, over the whole run. Runs with an engine failure alone count here (any "
        "detection in them is a false alarm: the engine is not the banks' fault)."))

    faulty = rf[~rf["banks_fault_free"]]
    prow, pout = [], {}
    for ph in ("before", "during", "after"):
        row = [ph]
        for d in designs:
            g = faulty[(faulty["phase"] == ph) & (faulty["design"] == d)]
            det = int(as_bool(g["detected"]).sum())
            iso = int(as_bool(g["isolation_correct"]).sum())
            wrong = int((as_bool(g["detected"]) & ~as_bool(g["isolation_correct"])
                         & (g["isolated_component"].fillna("") != "")).sum())
            rate = iso / len(g) if len(g) else None
            row += [len(g), det, iso, wrong, rate]
            pout.setdefault(ph, {})[d] = {"faulty_runs": len(g), "detected": det,
                                          "isolated_correctly": iso, "isolated_wrongly": wrong,
                                          "isolated_correctly_fraction": rate}
        prow.append(row)
    cols, units = ["fault onset"], [""]
    for d in designs:
        cols += [f"{d}: faulty runs", f"{d}: detected", f"{d}: isolated correctly",
                 f"{d}: isolated wrongly", f"{d}: isolated correctly"]
        units += ["", "", "", "", "fraction"]
    page.table("transitions_faults", make_table(
        "Faults before, during and after the transitions, per design (JSBSim)", cols, prow, units,
        "Phase of the onset against the run's manoeuvres: before the first starts, during (until "
        "the last has washed out), after. Same runs (seed, fault, onset) for every design; "
        "isolated wrongly = detected and isolated as another component."))
    eo = faulty[faulty["engine_out"] & (faulty["fault_component"] == "rudder")]
    erow, eout = [], {}
    for d in designs:
        g = eo[eo["design"] == d]
        det = int(as_bool(g["detected"]).sum())
        iso = int(as_bool(g["isolation_correct"]).sum())
        erow.append([d, len(g), det, iso])
        eout[d] = {"runs": len(g), "detected": det, "isolated_correctly": iso}
    if len(eo):
        page.table("transitions_engine_out_rudder", make_table(
            "Rudder faults with an engine out (JSBSim)",
            ["design", "rudder-fault runs", "detected", "isolated correctly"], erow,
            note="The asymmetric thrust makes the rudder work, so its faults show."))
    summary["transitions"] = {"fault_free": out, "faults_by_phase": pout,
                              "engine_out_rudder": eout}
    json.dumps(summary["transitions"])  # JSON-ready (report.json)
