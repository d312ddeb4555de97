"""Campaign report section on linear twins: where the linear model's verdicts differ from the
JSBSim aircraft's. Summarised first (counts per fault class and kind, one figure whatever the
campaign's size), then only the differing runs listed."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.report.html import Page  # noqa: E402
from ftfc.report.tables import as_bool, as_str, format_cell, make_table, plain  # noqa: E402

__all__ = ["section_twins", "verdict"]


def verdict(r: pd.Series, sfx: str = "") -> str:
    """A run's verdict in words (``sfx="_linear"``: its twin's, from a ``twins.csv`` row)."""
    if r.get("status" + sfx, "ok") != "ok":
        return str(r.get("status" + sfx))
    if r["false_alarm" + sfx]:
        return "false alarm"
    if r["fault_kind"] != "none" and not r["detected" + sfx]:
        return "missed"
    iso = r["isolated_component" + sfx] or "nothing"
    return f"isolated {iso}"


def section_twins(page: Page, df: pd.DataFrame, twins: pd.DataFrame | None, summary: dict) -> None:
    page.section("twins", "Linear versus nonlinear verdicts")
    if twins is None or twins.empty:
        page.text("The campaign has no linear twins; set twins = true in its [campaign] table to "
                  "fly the linear twin of every JSBSim run (the B747 linearised at the same trim "
                  "point; same fault, seed, noise and manoeuvre; no turbulence).")
        summary["twins"] = None
        return
    tw = twins.copy()
    for c in ("detected", "detected_linear", "false_alarm", "false_alarm_linear",
              "isolation_correct", "isolation_correct_linear", "verdicts_agree"):
        tw[c] = as_bool(tw[c])
    for c in ("isolated_component", "isolated_component_linear"):
        tw[c] = as_str(tw[c])
    agree = int(tw["verdicts_agree"].sum())
    summary["twins"] = {"pairs": len(tw), "agree": agree, "disagree": len(tw) - agree}
    page.text(f"{len(tw):,} JSBSim runs with their linear twin: the verdicts (detected, isolated "
              f"component, false alarm) agree in {agree:,} and differ in {len(tw) - agree:,}.")
    dt = df.set_index("run_id")["dt_s"]
    pairs = tw[tw["jsbsim_run_id"].isin(dt.index) & tw["linear_run_id"].isin(dt.index)]
    off = pairs[~np.isclose(dt.loc[pairs["jsbsim_run_id"]].to_numpy(float),
                            dt.loc[pairs["linear_run_id"]].to_numpy(float), rtol=1e-9, atol=0)]
    if len(off):
        r = off.iloc[0]
        msg = (f"{len(off)} linear twins were flown at another sample time than their JSBSim run "
               f"(e.g. {format_cell(float(dt[r['linear_run_id']]))} s against "
               f"{format_cell(float(dt[r['jsbsim_run_id']]))} s): their observers and thresholds "
               "do not work at the rate they were designed and calibrated for")
        page.notes.append(msg)
        page.text(msg, "bad")
    rows = []
    for (c, k), g in tw.groupby(["fault_class", "fault_kind"], sort=True):
        rows.append([c, k, len(g), int(g["verdicts_agree"].sum()), int((~g["verdicts_agree"]).sum()),
                     int(g["isolation_correct"].sum()), int(g["isolation_correct_linear"].sum())])
    page.table("twin_agreement", make_table(
        "Agreement per fault class and kind", ["class", "kind", "pairs", "agree", "disagree",
                                                "nonlinear correct", "linear correct"], rows))
    # how the verdicts differ: nonlinear verdict x linear verdict, counted
    dis = tw[~tw["verdicts_agree"]]
    kinds = dis.assign(nl=[verdict(r) for _, r in dis.iterrows()],
                       li=[verdict(r, "_linear") for _, r in dis.iterrows()])
    if len(kinds):
        how = kinds.groupby(["nl", "li"]).size().reset_index(name="pairs")
        page.table("twin_difference_kinds", make_table(
            "How the differing verdicts differ", ["nonlinear verdict", "linear verdict", "pairs"],
            how.values.tolist()))
    page.table("twin_disagreements", make_table(
        "Runs where the linear and nonlinear verdicts differ",
        ["JSBSim run", "linear run", "fault", "nonlinear verdict", "nonlinear delay",
         "linear verdict", "linear delay"],
        [[r["jsbsim_run_id"], r["linear_run_id"],
          "none" if r["fault_kind"] == "none" else f"{r['fault_class']} {r['fault_component']} {r['fault_kind']}",
          verdict(r), plain(r["detection_delay_s"]), verdict(r, "_linear"),
          plain(r["detection_delay_s_linear"])] for _, r in dis.iterrows()],
        ["", "", "", "", "s", "", "s"],
        "Linear twins fly without turbulence and without the nonlinear aircraft's couplings; a "
        "difference here is what linear analysis would have got wrong about the aircraft."))
    # one bar per fault class and kind: agree / differ (scales with any number of runs)
    fig, ax = plt.subplots(figsize=(7.5, 0.32 * len(rows) + 1.4))
    y = np.arange(len(rows))
    ag = np.array([r[3] for r in rows], dtype=float)
    di = np.array([r[4] for r in rows], dtype=float)
    ax.barh(y, ag, color="#4caf50", label="verdicts agree")
    ax.barh(y, di, left=ag, color="#e53935", label="verdicts differ")
    for yi, a, d in zip(y, ag, di):
        if d:
            ax.text(a + d, yi, f" {int(d)}", va="center", fontsize=7, color="#a00")
    ax.set_yticks(y, [f"{r[0]} {r[1]}" for r in rows], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("pairs of runs [-]", fontsize=8)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("JSBSim runs and their linear twins: verdicts per fault class and kind", fontsize=9)
    fig.tight_layout()
    page.figure("twin_verdicts", fig, "Pairs whose verdicts agree (green) and differ (red), per "
                "fault class and kind; the differing runs are listed in the table above")
