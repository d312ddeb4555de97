"""Campaign report sections on the designs flown: the banks' fault signature table, the
thresholds and where they came from, and the linear models' trim points and modes.

All of it comes from the design records the campaign stored (``designs/<design_id>.json``,
:mod:`ftfc.experiment.records`); nothing is designed, trimmed or linearised here. A campaign
folder made before the records were stored gets a note saying so.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ftfc.report.campaign_data import CampaignData, json_cell  # noqa: E402
from ftfc.report.html import Page  # noqa: E402
from ftfc.report.tables import RAD2DEG, format_cell, make_table  # noqa: E402

__all__ = ["section_signature", "section_thresholds", "modes_table", "signature_figure",
           "signature_table", "records_by_condition"]

#: The step fault of the signature table: 1 deg (1 deg/s for rate sensors) [rad or rad/s].
_DEG = 1.0 / RAD2DEG


def records_by_condition(data: CampaignData) -> list[tuple[Mapping[str, Any], dict | None, str]]:
    """One ``(row, record or None, design_id)`` per design used by the campaign, in the order of
    flight condition (JSBSim designs first: those are what the aircraft flew)."""
    df = data.table
    if "design_id" not in df.columns:
        return []
    out = []
    seen = set()
    order = df.assign(_m=(df["mode"] != "jsbsim")).sort_values(["_m", "altitude_ft", "kcas"],
                                                                kind="stable")
    for _, r in order.iterrows():
        did = str(r.get("design_id") or "")
        if not did or did in seen:
            continue
        seen.add(did)
        out.append((r, data.designs.get(did), did))
    return out


def signature_table(rec: dict, title: str) -> tuple[dict, np.ndarray, dict]:
    """The signature of a design record as a report table: peak residual norm after a 1 deg
    (deg/s) step fault, divided by the residual's threshold (0: structurally insensitive)."""
    sig = rec["signature"]
    faults, residuals = sig["faults"], sig["residuals"]
    sens = np.array(sig["sensitive"], dtype=bool)
    peak = np.array(sig["step_peak"], dtype=float)
    thr = np.array([rec["thresholds"][r] for r in residuals], dtype=float)
    resp = peak * _DEG / thr[None, :]
    t = make_table(title, ["fault \\ residual", *residuals],
                   [[f, *[float(v) if s else 0.0 for v, s in zip(resp[i], sens[i])]]
                    for i, f in enumerate(faults)],
                   note="0: structurally insensitive (the defining zero of eq. (22) / (27)). "
                        "Thresholds: those of this design (stored with it).")
    return t, resp, {"faults": faults, "residuals": residuals, "sensitive": sens}


def signature_figure(page: Page, name: str, resp: np.ndarray, s: dict, caption: str) -> None:
    """Heat map of a signature table (log10 of peak / threshold)."""
    sens = s["sensitive"]
    fig, ax = plt.subplots(figsize=(7, 4.6))
    with np.errstate(divide="ignore"):
        shown = np.where(sens, np.log10(np.maximum(resp, 1e-6)), np.nan)
    im = ax.imshow(shown, cmap="magma_r", vmin=-2, vmax=2)
    for (i, j), v in np.ndenumerate(resp):
        ax.text(j, i, format_cell(float(v)) if sens[i, j] else "0", ha="center", va="center",
                fontsize=8, color="white" if sens[i, j] and shown[i, j] > 0.8 else "black")
    ax.set_xticks(range(len(s["residuals"])), s["residuals"], rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(len(s["faults"])), s["faults"], fontsize=8)
    ax.set_xlabel("residual [-]")
    ax.set_ylabel("fault (1 deg or 1 deg/s step) [-]")
    fig.colorbar(im, ax=ax, label="log10(residual peak / threshold) [-]")
    ax.set_title("fault signature: residual peak / threshold (0 = insensitive)", fontsize=9)
    fig.tight_layout()
    page.figure(name, fig, caption)


def section_signature(page: Page, data: CampaignData) -> None:
    page.section("signature", "Fault signature of the banks")
    page.text("Which residual responds to which fault, from the designs (not from runs). Each "
              "bank's residual r_j is made insensitive to its own fault j (zero on the "
              "diagonal); the value is the largest residual norm after a 1 deg (1 deg/s for the "
              "rate sensors p, r) step fault, divided by the residual's threshold: above 1 an "
              "abrupt fault of that size alone trips the residual. From the design records the "
              "campaign stored (designs/).")
    recs = records_by_condition(data)
    if not recs:
        page.text("This campaign folder holds no design records (made by an ftfc before they "
                  "were stored): the signature table is not shown. Fly the campaign again to "
                  "have them.", "bad")
        return
    first = None
    rows = []
    for r, rec, did in recs:
        if rec is None or "signature" not in rec:
            why = (rec or {}).get("error") or "no record stored"
            rows.append([did, r["mode"], r["altitude_ft"], r["kcas"], None, f"design failed: {why}"])
            continue
        pattern = np.array(rec["signature"]["sensitive"], dtype=int)
        if first is None:
            first = (r, rec)
        same = bool(np.array_equal(pattern, np.array(first[1]["signature"]["sensitive"], dtype=int)))
        pairs = "; ".join(" / ".join(p) for p in rec.get("not_isolable", [])) or "all isolable"
        rows.append([did, r["mode"], r["altitude_ft"], r["kcas"], same, pairs])
    if first is not None:
        r0, rec = first
        t, resp, s = signature_table(
            rec, f"Residual peak / threshold for a 1 deg (deg/s) step fault, design "
                 f"{r0['design_id']} ({r0['mode']}, {format_cell(r0['altitude_ft'])} ft, "
                 f"{format_cell(r0['kcas'])} KCAS)")
        page.table("signature", t)
        signature_figure(page, "signature", resp, s, "Fault signature table of both banks "
                         "(sensor bank r 'sensor:*', actuator bank 'actuator:*')")
    page.table("signature_conditions", make_table(
        "Sensitivity pattern of every design flown", ["design", "mode", "altitude",
                                                      "airspeed (KCAS)", "same pattern as the first",
                                                      "not isolable"],
        rows, ["", "", "ft", "kt", "", ""]))


def section_thresholds(page: Page, data: CampaignData, summary: dict) -> None:
    """The thresholds the runs used, where they came from (as recorded when the design was
    made), and this campaign's largest fault-free peaks against them."""
    page.section("thresholds", "Thresholds")
    df = data.table
    ok = df[df["status"] == "ok"]
    origins = []
    for r, rec, did in records_by_condition(data):
        o = (rec or {}).get("thresholds_origin") or {}
        origins.append({"design_id": did, "mode": r["mode"], "altitude_ft": r["altitude_ft"],
                        "kcas": r["kcas"], **o})
    summary["thresholds_origin"] = origins
    if not origins:
        page.text("No design records stored: where the thresholds came from is not known to "
                  "this report; the values below are those stored with each run.", "bad")
    file_values: dict[tuple, dict] = {}
    for o in origins:
        where = (f"Design {o['design_id']} ({o['mode']}, {format_cell(o['altitude_ft'])} ft, "
                 f"{format_cell(o['kcas'])} KCAS): ")
        if o.get("method"):
            page.text(where + f"thresholds file {o.get('path')}, method {o['method']} "
                      f"{o.get('parameters')}, calibrated on {format_cell(o.get('n_runs'))} fault-free "
                      f"runs ({len(o.get('seeds') or [])} seeds stored) of {o.get('source_scenario')}"
                      + (f"; set by hand over it: {o['given_in_scenario']}" if o.get("given_in_scenario") else "")
                      + ".")
            file_values[(o["mode"], float(o["altitude_ft"]), float(o["kcas"]))] = o
        elif o.get("error"):
            page.text(where + f"the thresholds file could not be read when the design was made "
                      f"({o['error']}).", "bad")
        else:
            page.text(where + f"thresholds given in the scenario: {o.get('given_in_scenario')}.")
    groups: dict[tuple, dict[str, Any]] = {}
    for _, r in ok.iterrows():
        th = json_cell(r["thresholds"])
        key = (r["mode"], float(r["altitude_ft"]), float(r["kcas"]), json.dumps(th, sort_keys=True))
        g = groups.setdefault(key, {"thresholds": th, "runs": 0, "peaks": {}})
        g["runs"] += 1
        for k, v in json_cell(r["residual_peak_before_fault"]).items():
            if v is not None:
                g["peaks"][k] = max(g["peaks"].get(k, 0.0), float(v))
    rows = []
    for (mode, alt, kcas, _), g in sorted(groups.items(), key=lambda kv: kv[0]):
        o = file_values.get((mode, alt, kcas)) or {}
        fv_all = o.get("file_values") or {}
        cal_all = o.get("calibration_peak") or {}
        for res, v in sorted(g["thresholds"].items()):
            pk = g["peaks"].get(res)
            rows.append([mode, alt, kcas, g["runs"], res, v, fv_all.get(res), cal_all.get(res), pk,
                         None if pk is None or not v else pk / v])
    page.table("thresholds", make_table(
        "Thresholds used by the runs, the file's value when designed, and this campaign's "
        "fault-free peaks",
        ["mode", "altitude", "airspeed (KCAS)", "runs", "residual", "threshold used",
         "threshold in file", "largest calibration peak", "largest fault-free peak here",
         "peak here / threshold"],
        rows, ["", "ft", "kt", "", "", "-", "-", "-", "-", "-"],
        "Residual norms are dimensionless combinations of the observer errors (rad, rad/s). "
        "'Fault-free peak here' is the largest residual norm of the ok runs before any fault "
        "(fault-free runs whole, faulty runs before the onset); near 1 means false alarms are "
        "near."))


def modes_table(page: Page, data: CampaignData) -> None:
    """The linear models the designs were made on: trim and lateral modes per condition."""
    rows = []
    for r, rec, did in records_by_condition(data):
        if rec is None or r["mode"] != "jsbsim" or "model" not in rec:
            continue
        modes_ = rec["model"].get("modes") or {}
        dr, roll, spiral = (modes_.get(k, {}) for k in ("dutch_roll", "roll", "spiral"))
        trim = rec["model"].get("trim") or {}
        rows.append([r["altitude_ft"], r["kcas"], trim.get("mach"),
                     None if trim.get("alpha_rad") is None else trim["alpha_rad"] * RAD2DEG,
                     dr.get("natural_frequency_rad_s"), dr.get("damping"),
                     roll.get("time_constant_s"), spiral.get("real_1_s")])
    if rows:
        page.table("envelope_modes", make_table(
            "The B747 linearised at each flight condition (from the stored design records)",
            ["altitude", "airspeed (KCAS)", "Mach", "trim alpha", "dutch roll frequency",
             "dutch roll damping", "roll time constant", "spiral eigenvalue"], sorted(rows),
            ["ft", "kt", "-", "deg", "rad/s", "-", "s", "1/s"],
            "A positive spiral eigenvalue is an unstable (slowly divergent) spiral mode, usual "
            "for transports; the LQR stabilises it."))

