"""Campaign report sections on detection and isolation: confusion matrix, isolation accuracy,
detection delays (per fault class and kind), false alarms per flight hour, detectability (per
component, never pooled) and envelope maps (per fault class and kind).

Each ``section_*`` takes the :class:`~ftfc.report.html.Page` and the stored tables; they read,
count and draw, nothing else.
"""

from __future__ import annotations

import math
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.report.html import Page  # noqa: E402
from ftfc.report.tables import (MODE_NAME, as_bool, format_cell, frame_table, magnitude_column,  # noqa: E402
                                magnitude_for_display, make_table, modes_of, plain)

__all__ = ["section_confusion", "section_isolation", "section_delays", "section_false_alarms",
           "section_detectability", "section_envelope", "MODE_STYLE"]

MODE_STYLE = {"jsbsim": dict(color="tab:blue", ls="-", label="nonlinear (JSBSim)"),
              "linear": dict(color="tab:orange", ls="--", label="linear twin")}


def _confidence_note(df: pd.DataFrame) -> str:
    if "confidence" in df and len(df):
        return f"Intervals at {format_cell(float(df['confidence'].iloc[0]))} confidence, two-sided."
    return ""


def section_confusion(page: Page, cm: pd.DataFrame) -> None:
    page.section("confusion", "Confusion matrix")
    page.text("Rows: the true faulty component ('none' = fault-free run); columns: the component "
              "the banks isolated first after the onset ('none' = nothing isolated). The "
              "diagonal is correct isolation; off the diagonal, 'none' columns are missed "
              "isolations and the 'none' row holds false isolations of fault-free runs.")
    if cm.empty:
        page.text("(no ok run)")
        return
    modes = modes_of(cm)
    fig, axes = plt.subplots(1, len(modes), figsize=(5.2 * len(modes), 4.8), squeeze=False)
    for ax, mode in zip(axes[0], modes):
        g = cm[cm["mode"] == mode]
        labels = list(dict.fromkeys(list(g["true_component"]) + list(g["isolated_component"])))
        piv = g.pivot_table(index="true_component", columns="isolated_component", values="runs",
                            aggfunc="sum", fill_value=0).reindex(index=labels, columns=labels,
                                                                 fill_value=0)
        page.table(f"confusion_{mode}", make_table(
            f"{MODE_NAME.get(mode, mode)}: true component (rows) x isolated component (columns), runs",
            ["true \\ isolated", *labels],
            [[t, *[int(piv.loc[t, i]) for i in labels]] for t in labels]))
        m = piv.to_numpy(dtype=float)
        share = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(m):
            if v:
                ax.text(j, i, int(v), ha="center", va="center",
                        color="white" if share[i, j] > 0.6 else "black", fontsize=9)
        ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
        ax.set_yticks(range(len(labels)), labels)
        ax.set_xlabel("isolated component [-]")
        ax.set_ylabel("true component [-]")
        ax.set_title(f"{MODE_NAME.get(mode, mode)} (colour: share of the row)", fontsize=10)
    fig.tight_layout()
    page.figure("confusion_matrix", fig, "Confusion matrices, counts of runs; colour = share of "
                "the true component's runs")


def section_isolation(page: Page, acc: pd.DataFrame) -> None:
    page.section("isolation", "Isolation accuracy")
    cols = ["mode", "fault_class", "fault_component", "runs", "isolated_runs",
            "isolation_correct_runs", "isolation_correct_rate", "isolation_correct_rate_lower",
            "isolation_correct_rate_upper", "isolation_delay_median_s"]
    page.table("isolation_accuracy", frame_table(
        "Correct isolations of faulty runs, exact (Clopper-Pearson) interval", acc, cols,
        {"isolation_correct_rate": "fraction", "isolation_correct_rate_lower": "fraction",
         "isolation_correct_rate_upper": "fraction", "isolation_delay_median_s": "s"},
        {"fault_class": "class", "fault_component": "component", "isolated_runs": "isolated",
         "isolation_correct_runs": "correct", "isolation_correct_rate": "rate",
         "isolation_correct_rate_lower": "lower", "isolation_correct_rate_upper": "upper",
         "isolation_delay_median_s": "median isolation delay"},
        _confidence_note(acc)))


def section_delays(page: Page, df: pd.DataFrame) -> None:
    """Detection delays per plant, fault class and kind (the stored aggregate pools the classes:
    a sensor bias and an actuator bias are different faults, so the table is counted here)."""
    from ftfc.analysis.aggregates import detection_delay_percentiles

    page.section("delays", "Detection delays")
    ok = df[(df["status"] == "ok") & (df["fault_kind"] != "none")]
    det = ok[as_bool(ok["detected"]) & ok["detection_delay_s"].notna()]
    modes = modes_of(df)
    cases = sorted({(c, k) for c, k in zip(ok["fault_class"], ok["fault_kind"])})
    if cases:
        fig, axes = plt.subplots(len(modes), 1, figsize=(9, 2.9 * len(modes) + 0.6),
                                 squeeze=False, sharex=True)
        for ax, mode in zip(axes[:, 0], modes):
            for i, (c, k) in enumerate(cases):
                d = det[(det["mode"] == mode) & (det["fault_class"] == c) & (det["fault_kind"] == k)]
                v = d["detection_delay_s"].to_numpy(float)
                n_all = int(((ok["mode"] == mode) & (ok["fault_class"] == c) & (ok["fault_kind"] == k)).sum())
                if v.size >= 3:
                    ax.boxplot([v], positions=[i], widths=0.5, showfliers=False)
                if v.size:
                    jitter = (np.arange(v.size) - (v.size - 1) / 2) * (0.3 / max(v.size, 1))
                    ax.plot(i + jitter, v, "o", ms=4, alpha=0.7, color="tab:blue")
                ax.text(i, 1.02, f"{v.size}/{n_all}", transform=ax.get_xaxis_transform(),
                        ha="center", fontsize=7)
            ax.set_yscale("log")
            ax.set_ylabel("detection delay [s]")
            ax.set_title(f"{MODE_NAME.get(mode, mode)} (detected/runs above each kind)",
                         fontsize=9, loc="left", pad=12)
            ax.grid(alpha=0.3, which="both")
        axes[-1, 0].set_xticks(range(len(cases)), [f"{c}\n{k}" for c, k in cases], fontsize=8)
        axes[-1, 0].set_xlabel("fault class and kind [-]")
        fig.tight_layout()
        page.figure("detection_delays", fig, "Detection delay of each detected fault (points; "
                    "box plots from 3 detections on), log scale, per fault class and kind")
    pct = detection_delay_percentiles(df, by=("mode", "fault_class", "fault_kind"))
    names = [c for c in pct.columns if c.startswith("detection_delay_p")]
    page.table("detection_delay_percentiles", frame_table(
        "Detection delay percentiles of detected faults, per plant, fault class and kind", pct,
        ["mode", "fault_class", "fault_kind", "runs", "detected_runs", *names], {n: "s" for n in names},
        {"fault_class": "class", "fault_kind": "kind", "detected_runs": "detected",
         **{n: n[len("detection_delay_"):-2] for n in names}},
        "Over the detected runs only (missed detections are counted, not in the percentiles); "
        "with few detections the high percentiles are the largest delay."))


def section_false_alarms(page: Page, fa: pd.DataFrame, summary: dict) -> None:
    page.section("false-alarms", "False alarms per flight hour")
    cols = ["mode", "runs", "false_alarm_runs", "exposure_h", "false_alarm_rate_per_h",
            "false_alarm_rate_lower_per_h", "false_alarm_rate_upper_per_h"]
    page.table("false_alarm_rate", frame_table(
        "False alarms per flight hour, exact Poisson (Garwood) interval", fa, cols,
        {"exposure_h": "h", "false_alarm_rate_per_h": "1/h", "false_alarm_rate_lower_per_h": "1/h",
         "false_alarm_rate_upper_per_h": "1/h"},
        {"false_alarm_runs": "runs with a false alarm", "exposure_h": "fault-free time at risk",
         "false_alarm_rate_per_h": "rate", "false_alarm_rate_lower_per_h": "lower",
         "false_alarm_rate_upper_per_h": "upper"},
        "Time at risk: all of a fault-free run and the pre-onset part of a faulty one, each up "
        "to its first false alarm. " + _confidence_note(fa)))
    summary["false_alarm_rate_per_h"] = {
        str(r["mode"]): {"rate": plain(r["false_alarm_rate_per_h"]),
                         "lower": plain(r["false_alarm_rate_lower_per_h"]),
                         "upper": plain(r["false_alarm_rate_upper_per_h"]),
                         "exposure_h": plain(r["exposure_h"])} for _, r in fa.iterrows()}
    if fa.empty:
        return
    fig, ax = plt.subplots(figsize=(6, 0.7 * len(fa) + 1.6))
    y = np.arange(len(fa))
    rate = fa["false_alarm_rate_per_h"].to_numpy(float)
    lo = fa["false_alarm_rate_lower_per_h"].to_numpy(float)
    hi = fa["false_alarm_rate_upper_per_h"].to_numpy(float)
    ax.errorbar(np.nan_to_num(rate), y, xerr=[np.nan_to_num(rate - lo), np.nan_to_num(hi - rate)],
                fmt="o", capsize=5, color="tab:red")
    for yi, r, h, e in zip(y, rate, hi, fa["exposure_h"]):
        ax.text(np.nan_to_num(h), yi + 0.15, f" {format_cell(float(r))} /h  (upper "
                f"{format_cell(float(h))}, {format_cell(float(e))} h)", fontsize=8)
    ax.set_yticks(y, [MODE_NAME.get(m, m) for m in fa["mode"]])
    ax.set_ylim(-0.6, len(fa) - 0.4)
    ax.set_xlim(left=0, right=max(np.nanmax(np.nan_to_num(hi)) * 2.0, 1e-3))
    ax.set_xlabel("false alarms per flight hour [1/h]")
    ax.grid(alpha=0.3)
    ax.set_title(f"rate and {format_cell(float(fa['confidence'].iloc[0]))} interval", fontsize=9)
    fig.tight_layout()
    page.figure("false_alarm_rate", fig, "False alarms per flight hour with their exact interval "
                "(zero events: the interval is [0, upper])")


def _same(series: pd.Series, value: Any) -> pd.Series:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return series.isna()
    return np.isclose(series.to_numpy(float), float(value), rtol=0, atol=0) & series.notna()


def section_detectability(page: Page, df: pd.DataFrame) -> None:
    """Missed-detection rate against magnitude per plant, fault class, kind and component: an
    aileron and a rudder fault, or a side-slip and a roll-rate sensor, are never pooled."""
    from ftfc.analysis.aggregates import missed_detection_rate

    page.section("detectability", "Detectability")
    ok = df[(df["status"] == "ok") & (df["fault_kind"] != "none")]
    if ok.empty:
        page.text("(no ok faulty run)")
        return
    mcol = magnitude_column(df)
    md = missed_detection_rate(df, by=("mode", "fault_class", "fault_kind", "fault_component", mcol))
    rows = []
    for _, r in md.iterrows():
        mag, unit = magnitude_for_display(r["fault_class"], r["fault_kind"], r["fault_component"],
                                          plain(r[mcol]))
        rows.append([r["mode"], r["fault_class"], r["fault_kind"], r["fault_component"], mag, unit,
                     int(r["runs"]), int(r["missed_detection_runs"]), plain(r["missed_detection_rate"]),
                     plain(r["missed_detection_rate_lower"]), plain(r["missed_detection_rate_upper"])])
    page.table("detectability", make_table(
        "Missed detections per component and fault magnitude, exact (Clopper-Pearson) interval",
        ["mode", "class", "kind", "component", "magnitude", "magnitude unit", "runs", "missed",
         "rate", "lower", "upper"], rows,
        ["", "", "", "", "", "", "", "", "fraction", "fraction", "fraction"],
        "One row per plant, fault class, kind, component and magnitude: components are never "
        "pooled (an aileron and a rudder fault are seen by different residuals). Stuck and "
        "float faults have no magnitude. " + _confidence_note(md)))
    curves = sorted({(r[1], r[2]) for r in rows if r[4] is not None})
    if not curves:
        return
    ncol = min(3, len(curves))
    nrow = math.ceil(len(curves) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.4 * ncol, 3.1 * nrow + 0.4), squeeze=False)
    for ax, (c, k) in zip(axes.flat, curves):
        unit = next((r[5] for r in rows if r[1] == c and r[2] == k and r[4] is not None), "")
        comps = sorted({r[3] for r in rows if r[1] == c and r[2] == k and r[4] is not None})
        for ci, comp in enumerate(comps):
            for mode in modes_of(df):
                pts = sorted((r[4], r[8], r[9], r[10]) for r in rows if r[0] == mode and
                             r[1] == c and r[2] == k and r[3] == comp and r[4] is not None)
                if not pts:
                    continue
                x, rate, lo, hi = (np.array(v, dtype=float) for v in zip(*pts))
                st = MODE_STYLE.get(mode, {})
                ax.errorbar(x, rate, yerr=[rate - lo, hi - rate], marker="os^vD<>"[ci % 7],
                            capsize=3, color=f"C{ci}", ls=st.get("ls", "-"),
                            label=f"{comp}, {'JSBSim' if mode == 'jsbsim' else mode}")
        ax.set_ylim(-0.05, 1.05)
        top = max(r[4] for r in rows if r[1] == c and r[2] == k and r[4] is not None)
        ax.set_xlim(left=0.0, right=max(1.15 * top, 1.0 if k == "loe" else 0.0))
        ax.set_xlabel(f"magnitude [{unit}]", fontsize=8)
        ax.set_ylabel("missed-detection rate [-]", fontsize=8)
        ax.set_title(f"{c} {k}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in list(axes.flat)[len(curves):]:
        ax.set_visible(False)
    fig.tight_layout()
    page.figure("detectability", fig, "Detectability curves: missed-detection rate against fault "
                "magnitude with exact intervals, per fault class, kind and component (solid: "
                "JSBSim, dashed: linear)")


_ENVELOPE_METRICS = (
    ("false_alarm_rate_per_h", "false alarms", "1/h"),
    ("missed_detection_rate", "missed detections", "fraction"),
    ("isolation_correct_rate", "correct isolations", "fraction"),
    ("detection_delay_median_s", "median detection delay", "s"),
)


def _grid(fc: pd.DataFrame) -> tuple[float, float, float, float, float, float]:
    x_all = fc["kcas"].to_numpy(float)
    y_all = fc["altitude_ft"].to_numpy(float)
    dx = max(np.ptp(x_all) * 0.15, 25.0)
    dy = max(np.ptp(y_all) * 0.15, 3000.0)
    return x_all.min() - dx, x_all.max() + dx, y_all.min() - dy, y_all.max() + dy, dx, dy


def _map(ax, fig, x, y, v, label: str, unit: str, vmax: float, lims, cmap: str = "viridis",
         small: bool = False) -> None:
    sc = ax.scatter(x, y, c=np.where(np.isfinite(v), v, np.nan), cmap=cmap, vmin=0.0, vmax=vmax,
                    s=260 if small else 500, marker="s", plotnonfinite=True)
    for xk, ya, val in zip(x, y, v):
        ax.annotate(format_cell(float(val)) if np.isfinite(val) else "n/a", (xk, ya),
                    xytext=(0, -13 if small else -17), textcoords="offset points", ha="center",
                    va="top", fontsize=6 if small else 7)
    fig.colorbar(sc, ax=ax, label=f"{label} [{unit}]", shrink=0.85)
    ax.set_xlim(lims[0], lims[1])
    ax.set_ylim(lims[2], lims[3])
    ax.set_xlabel("airspeed [kt KCAS]", fontsize=7)
    ax.set_ylabel("altitude [ft]", fontsize=7)
    ax.tick_params(labelsize=7)
    ax.grid(alpha=0.3)


def section_envelope(page: Page, df: pd.DataFrame, fc: pd.DataFrame) -> None:
    """The rates of each flight condition (all faults), then the missed-detection and
    correct-isolation rates per fault class and kind (kinds are not pooled)."""
    from ftfc.analysis.aggregates import by_flight_condition

    page.section("envelope", "Over the flight envelope")
    cols = ["mode", "altitude_ft", "kcas", "runs", "faulty_runs", "false_alarm_runs", "exposure_h",
            "false_alarm_rate_per_h", "false_alarm_rate_upper_per_h", "missed_detection_rate",
            "missed_detection_rate_upper", "isolation_correct_rate", "isolation_correct_rate_lower",
            "detection_delay_median_s"]
    page.table("by_flight_condition", frame_table(
        "Rates per flight condition (all fault kinds together; per kind below)", fc, cols,
        {"altitude_ft": "ft", "kcas": "kt", "exposure_h": "h", "false_alarm_rate_per_h": "1/h",
         "false_alarm_rate_upper_per_h": "1/h", "missed_detection_rate": "fraction",
         "missed_detection_rate_upper": "fraction", "isolation_correct_rate": "fraction",
         "isolation_correct_rate_lower": "fraction", "detection_delay_median_s": "s"},
        {"altitude_ft": "altitude", "kcas": "airspeed (KCAS)", "faulty_runs": "faulty",
         "false_alarm_runs": "false alarms", "exposure_h": "time at risk",
         "false_alarm_rate_per_h": "false alarm rate", "false_alarm_rate_upper_per_h": "upper",
         "missed_detection_rate": "missed", "missed_detection_rate_upper": "upper",
         "isolation_correct_rate": "correct isolation", "isolation_correct_rate_lower": "lower",
         "detection_delay_median_s": "median delay"}, _confidence_note(fc)))
    if fc.empty:
        return
    lims = _grid(fc)
    modes = modes_of(fc)
    fig, axes = plt.subplots(len(modes), len(_ENVELOPE_METRICS),
                             figsize=(3.6 * len(_ENVELOPE_METRICS), 3.1 * len(modes) + 0.4),
                             squeeze=False)
    for i, mode in enumerate(modes):
        g = fc[fc["mode"] == mode]
        for j, (col, label, unit) in enumerate(_ENVELOPE_METRICS):
            finite = fc[col].to_numpy(float)
            finite = finite[np.isfinite(finite)]
            # a colour scale of at least 1 /h or 1 s: a zero rate must not fill the scale
            vmax = 1.0 if unit == "fraction" else max(float(finite.max()) if finite.size else 1.0, 1.0)
            _map(axes[i, j], fig, g["kcas"], g["altitude_ft"], g[col].to_numpy(float), label, unit,
                 vmax, lims, "viridis_r" if col == "isolation_correct_rate" else "viridis")
            axes[i, j].set_title(f"{MODE_NAME.get(mode, mode)}: {label}", fontsize=8)
    fig.tight_layout()
    page.figure("envelope_maps", fig, "Envelope maps: the rates of each flight condition over "
                "altitude x calibrated airspeed, all fault kinds together (grey: no run)")
    # per fault class and kind
    ok = df[(df["fault_kind"] != "none")]
    if ok.empty:
        return
    per = by_flight_condition(ok, by=("mode", "fault_class", "fault_kind", "altitude_ft", "kcas"))
    rows = [[r["mode"], r["fault_class"], r["fault_kind"], r["altitude_ft"], r["kcas"],
             int(r["faulty_runs"]), plain(r["missed_detection_rate"]),
             plain(r["isolation_correct_rate"]), plain(r["detection_delay_median_s"])]
            for _, r in per.iterrows()]
    page.table("by_flight_condition_and_kind", make_table(
        "Missed detections and correct isolations per flight condition and fault class and kind",
        ["mode", "class", "kind", "altitude", "airspeed (KCAS)", "faulty", "missed",
         "correct isolation", "median delay"], rows,
        ["", "", "", "ft", "kt", "", "fraction", "fraction", "s"]))
    kinds = sorted({(r[1], r[2]) for r in rows})
    for mode in modes:
        ncol = 2
        fig, axes = plt.subplots(len(kinds), ncol, figsize=(7.6, 2.4 * len(kinds) + 0.5),
                                 squeeze=False)
        for i, (c, k) in enumerate(kinds):
            g = per[(per["mode"] == mode) & (per["fault_class"] == c) & (per["fault_kind"] == k)]
            for j, (col, label, cmap) in enumerate((("missed_detection_rate", "missed", "viridis"),
                                                    ("isolation_correct_rate", "correct isolation",
                                                     "viridis_r"))):
                _map(axes[i, j], fig, g["kcas"], g["altitude_ft"], g[col].to_numpy(float), label,
                     "fraction", 1.0, lims, cmap, small=True)
                axes[i, j].set_title(f"{c} {k}: {label}", fontsize=8)
        fig.suptitle(f"{MODE_NAME.get(mode, mode)}: per fault class and kind", fontsize=10)
        fig.tight_layout()
        page.figure(f"envelope_maps_by_kind_{mode}", fig,
                    f"{MODE_NAME.get(mode, mode)}: missed-detection and correct-isolation rate of "
                    "each fault class and kind over altitude x airspeed")
