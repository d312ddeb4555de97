"""Campaign report sections on swept keys and on predicted detectability.

:func:`section_swept_keys`: the main rates per value of every swept key of the campaign
(turbulence severity, a magnitude, ...; :func:`ftfc.analysis.aggregates.by_swept_key`, the keys
read from the rows' ``overrides``, Monte Carlo keys of ``campaign.json`` left out).
:func:`section_predicted_detectability`: the predicted against measured minimum detectable
magnitudes that ``ftfc detectability DIR`` stored in ``DIR/detectability/comparison.csv``, one
point per plant and component (never pooled). Both read stored results only.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib
import matplotlib.ticker

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.report.html import Page  # noqa: E402
from ftfc.report.tables import MODE_NAME, make_table, plain  # noqa: E402

__all__ = ["section_swept_keys", "section_predicted_detectability", "display_size"]


def display_size(kind: str, component: str, size: Any) -> tuple[float | None, str]:
    """A fault size for people: degrees (deg/s for rates) for a bias, the loss for loe."""
    v = plain(size)
    if v is None:
        return None, ""
    if kind == "loe":
        return float(v), "loss 1-k"
    rate = component in ("p", "r")
    if kind == "drift":
        return math.degrees(float(v)), "deg/s^2" if rate else "deg/s"
    return math.degrees(float(v)), "deg/s" if rate else "deg"


def section_swept_keys(page: Page, df: pd.DataFrame, meta: dict) -> None:
    """The rates per value of each swept key (flight condition has its own section)."""
    from ftfc.analysis.aggregates import by_swept_key, swept_keys

    drawn = list((meta.get("expansion") or {}).get("monte_carlo") or {})
    keys = [k for k in swept_keys(df, exclude=drawn)
            if k not in ("flight.altitude_ft", "flight.kcas")]
    page.section("swept_keys", "Per swept key")
    if not keys:
        page.text("No swept key besides the flight condition (the rows' overrides vary in no "
                  "other scenario key, and no fault was flown at more than one magnitude).")
        return
    page.text(f"Swept keys, read from the rows' overrides: {', '.join(keys)} (Monte Carlo "
              f"draws left out: {', '.join(drawn) or 'none'}). A magnitude is split per fault "
              "class, kind and component; other keys pool every run with that value.")
    t = by_swept_key(df, keys)
    rows = []
    for _, r in t.iterrows():
        value = plain(r["value"])
        if r["swept_key"] == "fault_magnitude_si":
            value, unit = display_size(r["fault_kind"], r["fault_component"], value)
            if r["fault_kind"] == "loe" and value is not None:
                unit = "fraction left"
                value = 1.0 - value
        else:
            unit = ""
        rows.append([r["swept_key"], value, unit, r["mode"], r["fault_class"], r["fault_kind"],
                     r["fault_component"], int(r["runs"]), int(r["faulty_runs"]),
                     int(r["false_alarm_runs"]), plain(r["false_alarm_rate_upper_per_h"]),
                     plain(r["missed_detection_rate"]), plain(r["isolation_correct_rate"]),
                     plain(r["detection_delay_median_s"])])
    page.table("by_swept_key", make_table(
        "Rates per value of each swept key",
        ["swept key", "value", "value unit", "mode", "class", "kind", "component", "runs",
         "faulty", "false alarms", "false alarm rate upper", "missed", "correct isolation",
         "median delay"], rows,
        ["", "", "", "", "", "", "", "", "", "", "1/h", "fraction", "fraction", "s"],
        "From ftfc.analysis.aggregates.by_swept_key over the ok runs; upper bounds exact "
        "(Garwood) at 95 %."))


def section_predicted_detectability(page: Page, folder: Path) -> None:
    """Predicted against measured minimum detectable size, per plant and component."""
    path = Path(folder) / "detectability" / "comparison.csv"
    page.section("detectability_predicted", "Detectability: predicted and measured")
    if not path.is_file():
        page.text("No prediction stored: `ftfc detectability DIR` predicts every fault of the "
                  "campaign from its design and stores it in DIR/detectability/.")
        return
    c = pd.read_csv(path)
    if "min_size" not in c.columns or c.empty:
        page.text(f"{path}: no sized fault to compare.")
        return
    rows = []
    for _, r in c.iterrows():
        k, comp = r["fault_kind"], r["fault_component"]
        pv, unit = display_size(k, comp, r["min_size"])
        mv, _ = display_size(k, comp, r["measured_min_size"])
        lo, _ = display_size(k, comp, r["largest_missed_size"])
        rows.append([r["mode"], r["fault_class"], comp, k, unit, pv, lo, mv, r["status"],
                     plain(r["ratio_best_in_bracket"]), bool(r["within_1_5"]),
                     bool(r["agrees"]) if "agrees" in r else bool(r["within_1_5"]), r["residual"]])
    page.table("detectability_predicted", make_table(
        "Minimum detectable fault size: predicted from the design, measured over the sweep",
        ["mode", "class", "component", "kind", "size unit", "predicted", "largest missed",
         "measured minimum", "measured", "predicted / measured", "within 1.5", "agrees",
         "residual"],
        rows, ["", "", "", "", "", "", "", "", "", "-", "", "", ""],
        "Predicted: threshold / gain of the residual that sees the fault best (fault response "
        "alone, through the residual filter and persistence; ftfc.analysis.detectability). "
        "Measured: the smallest swept size from which every larger one is detected in at least "
        "95 % of its runs; the minimum lies between 'largest missed' and it, and the ratio is "
        "to the nearest end of that bracket (1 inside it); 'agrees' also where both say the fault "
        "is not detectable within the sweep."))
    ok = [r for r in rows if r[5] is not None and r[7] is not None]
    if not ok:
        return
    fig, ax = plt.subplots(figsize=(6.4, 5.0))
    lim_lo = min(min(r[5], r[7], r[6] or r[7]) for r in ok) / 1.6
    lim_hi = max(max(r[5], r[7]) for r in ok) * 1.6
    xs = np.array([lim_lo, lim_hi])
    ax.plot(xs, xs, color="k", lw=0.8)
    ax.fill_between(xs, xs / 1.5, xs * 1.5, color="0.85", label="within a factor 1.5")
    markers = {"jsbsim": "o", "linear": "s"}
    for i, r in enumerate(ok):
        lo = r[6] if r[6] is not None else r[7]
        ax.errorbar(r[5], r[7], yerr=[[r[7] - lo], [0.0]], fmt=markers.get(r[0], "^"),
                    color=f"C{i % 10}", capsize=3,
                    mfc="none" if r[0] == "linear" else f"C{i % 10}",
                    label=f"{r[2]} {r[3]} [{r[4]}], {MODE_NAME.get(r[0], r[0])}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    for axis in (ax.xaxis, ax.yaxis):  # the minor labels of a log axis overlap
        axis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlim(lim_lo, lim_hi)
    ax.set_ylim(lim_lo, lim_hi)
    ax.set_xlabel("predicted minimum size [deg, deg/s or loss, per component]")
    ax.set_ylabel("measured minimum size [same unit]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=6, loc="upper left")
    fig.tight_layout()
    page.figure("detectability_predicted", fig, "Predicted against measured minimum detectable "
                "size, one point per plant and component (filled: JSBSim, open: linear twin); "
                "the bar spans the measured bracket (largest missed size to the measured "
                "minimum); grey: within a factor 1.5")
