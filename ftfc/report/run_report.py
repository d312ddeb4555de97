"""The report of one run folder (``ftfc run SCENARIO -o DIR``, or a folder of ``ftfc compare``).

Sections: a summary paragraph; the decisions (events table and timeline with every residual's
fired flag); states and outputs against the fault-free twin and the reference; every surface,
commanded against actual per actuator segment, with the faulty segment, the position limits and
saturation visible; the position-monitor and sensor-pair signals; the residuals of both banks
with their thresholds, on a log axis over the run and zoomed on a linear axis around onset and
detection; accommodation (quality against the twin, and the not-accommodated counterfactual
where the run stored it); the design (thresholds and origin, signature, trim, modes).

Reads the run folder only: ``summary.json``, ``timeseries.csv``, ``twin_timeseries.csv``,
``unaccommodated_timeseries.csv``, ``design_record.json``. Everything is plotted against time
(linear runs also show the iteration on a second axis, as the paper counts them).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.analysis.accommodation import DEFINITION, accommodation_quality  # noqa: E402
from ftfc.experiment.records import read_design_record  # noqa: E402
from ftfc.experiment.results import RUN_RECORD_NAME, read_run  # noqa: E402
from ftfc.report.campaign_design import signature_figure, signature_table  # noqa: E402
from ftfc.report.figures import iteration_axis, to_display  # noqa: E402
from ftfc.report.html import Page, Report  # noqa: E402
from ftfc.report.tables import (RAD2DEG, as_bool, as_str, fault_label, format_cell,  # noqa: E402
                                format_time, make_table, quantity)

__all__ = ["run_report", "is_run_folder"]

_STATES = ("beta", "p", "r", "phi")


def is_run_folder(folder: str | Path) -> bool:
    """Whether ``folder`` holds one run (``summary.json`` and ``timeseries.csv``)."""
    f = Path(folder)
    return (f / "summary.json").exists() and (f / "timeseries.csv").exists()


def _state_cols(ts: pd.DataFrame) -> list[str]:
    out = []
    for c in ts.columns:
        if c.startswith(("y_", "u_", "ref_", "res_", "fired_", "actuator_", "gain_", "redundant_")):
            continue
        if c.endswith(("_rad", "_rad_s")) and c != "phi_abs_rad":
            out.append(c)
    return out


def _base(col: str) -> str:
    for suf in ("_rad_s", "_rad"):
        if col.endswith(suf):
            return col[: -len(suf)]
    return col


def _events(s: dict) -> list[list[Any]]:
    dt = s.get("dt_s")
    rows = []
    f = s.get("fault")

    def add(name: str, t: float | None, detail: str = "") -> None:
        if t is not None:
            rows.append([name, t, int(round(t / dt)) if dt else None, detail])

    add("fault onset", s.get("fault_onset_time_s"), fault_label(f) if f else "")
    fd = s.get("first_detection_time_s")
    if fd is not None and (f is None or fd < (s.get("fault_onset_time_s") or 0.0)):
        add("false alarm (first detection before any fault)", fd)
    add("detected", s.get("detected_time_s"),
        "" if s.get("detected_time_s") is None or s.get("fault_onset_time_s") is None else
        f"{format_time(s['detected_time_s'] - s['fault_onset_time_s'])} after onset")
    add("isolated", s.get("isolated_time_s"), s.get("isolated_fault") or "")
    acc = s.get("accommodation") or {}
    add("accommodated", s.get("accommodated_time_s"),
        acc.get("kind", "") + (f": {acc['failed_actuator']} off" if acc.get("failed_actuator") else ""))
    if s.get("diverged"):
        rows.append(["diverged", None, None, s.get("diverged_reason") or ""])
    rows.sort(key=lambda r: (r[1] is None, r[1] if r[1] is not None else 0.0))
    return rows


def _paragraph(s: dict, q: dict | None, stored_unacc: bool) -> str:
    mode = "the nonlinear JSBSim B747" if s.get("mode") == "jsbsim" else "the linear model"
    text = (f"{s.get('scenario')}: {format_time(s.get('duration_s'))} flown on {mode} at "
            f"{format_cell(1.0 / s['dt_s'])} Hz (seed {s.get('seed')}), "
            f"{fault_label(s.get('fault'))}.")
    f = s.get("fault")
    if s.get("false_alarm"):
        text += f" False alarm at {format_time(s.get('first_detection_time_s'))}."
    if f is not None:
        if s.get("detected_time_s") is None:
            text += " The banks did not detect the fault."
        else:
            text += (f" Detected {format_time(s['detected_time_s'] - s['fault_onset_time_s'])} "
                     f"after onset, isolated {s.get('isolated') or 'nothing'}"
                     + (" (correct)" if s.get("isolation_correct") else " (wrong)" if s.get("isolated")
                        else "")
                     + (f", accommodated at {format_time(s['accommodated_time_s'])}"
                        if s.get("accommodated_time_s") is not None else ", not accommodated") + ".")
        if q:
            ex = q.get("tracking_excess_rms_over_amplitude")
            bank, bank_t = q.get("bank_max_rad"), q.get("fault_free_bank_max_rad")
            if ex is not None:
                text += (f" Over the {format_time(q.get('window_s'))} after onset the tracking "
                         f"error's RMS exceeded the fault-free twin's by {format_cell(100 * ex)} % "
                         "of the manoeuvre amplitude")
                if bank is not None and bank_t is not None:
                    text += (f"; worst bank {format_cell(bank * RAD2DEG)} deg against "
                             f"{format_cell(bank_t * RAD2DEG)} deg fault-free")
                text += "."
    elif not s.get("false_alarm"):
        text += " No alarm."
    if s.get("diverged"):
        text += f" The run diverged: {s.get('diverged_reason')}."
    if f is not None and not stored_unacc:
        text += " The not-accommodated counterfactual is not stored for this run."
    return text


def _time(ts: pd.DataFrame) -> np.ndarray:
    return ts["time_s"].to_numpy(float)


def _marks(ax, s: dict) -> None:
    if s.get("fault_onset_time_s") is not None:
        ax.axvline(s["fault_onset_time_s"], color="0.35", ls="-.", lw=0.9, label="fault onset")
    if s.get("detected_time_s") is not None:
        ax.axvline(s["detected_time_s"], color="tab:red", ls=":", lw=0.9, label="detected")
    if s.get("accommodated_time_s") is not None:
        ax.axvline(s["accommodated_time_s"], color="tab:green", ls="--", lw=0.9, label="accommodated")


def _zoom(s: dict, t_end: float) -> tuple[float, float] | None:
    onset = s.get("fault_onset_time_s")
    if onset is None:
        onset = s.get("first_detection_time_s")
    if onset is None:
        return None
    events = [v for v in (s.get("detected_time_s"), s.get("isolated_time_s"),
                          s.get("accommodated_time_s")) if v is not None]
    hi = max(events + [onset + 2.0]) + 1.5
    return max(onset - 1.5, 0.0), min(hi, t_end)


def run_report(folder: str | Path, output: str | Path | None = None) -> Report:
    """Write the report of one stored run folder.

    Parameters
    ----------
    folder : str or Path
        A run folder (``ftfc run SCENARIO -o DIR``).
    output : str or Path, optional
        Report folder; default ``folder/report``.

    Raises
    ------
    ReportError
        The folder is not a run folder.
    """
    folder = Path(folder)
    s, ts, twin = read_run(folder)
    unacc_path = folder / "unaccommodated_timeseries.csv"
    unacc = pd.read_csv(unacc_path) if unacc_path.exists() else None
    rec = read_design_record(folder / RUN_RECORD_NAME)
    out = Path(output) if output is not None else folder / "report"
    by_it = s.get("mode") == "linear"
    page = Page("run", f"Run report: {s.get('scenario')}",
                f"folder {folder}, scenario {s.get('scenario_path')} (hash {s.get('scenario_hash')}), "
                f"mode {s.get('mode')}, seed {s.get('seed')}, ftfc {s.get('ftfc_version')}", out)
    q = s.get("accommodation_quality")
    page.summary_text = _paragraph(s, q, unacc is not None)
    summary: dict[str, Any] = {"source": {"run_folder": str(folder.resolve()),
                                          "scenario": s.get("scenario"), "mode": s.get("mode"),
                                          "seed": s.get("seed"), "fault": s.get("fault")},
                               "design_record": rec is not None}
    if rec is None:
        page.notes.append(f"{RUN_RECORD_NAME} missing (a run folder written by an older ftfc): "
                          "no segment limits, monitor thresholds, signature or threshold origin")
    for n in page.notes:
        page.text(n, "bad")
    t = _time(ts)
    t_end = float(t[-1]) if t.size else 0.0
    zoom = _zoom(s, t_end)
    _decisions(page, s, ts, zoom, by_it)
    _states(page, s, ts, twin, by_it)
    _surfaces(page, s, ts, rec, by_it)
    _monitors(page, s, ts, rec, by_it)
    _residuals(page, s, ts, zoom, by_it)
    _accommodation(page, s, ts, twin, unacc, rec, summary, by_it)
    _design(page, s, rec, summary)
    return page.write(summary)


# ---------------------------------------------------------------------------------------------
def _decisions(page: Page, s: dict, ts: pd.DataFrame, zoom, by_it: bool) -> None:
    page.section("decisions", "Decisions")
    page.table("events", make_table("What happened, in order", ["event", "time", "step", "detail"],
                                    _events(s), ["", "s", "", ""],
                                    f"Sample time {format_cell(s['dt_s'])} s "
                                    f"({format_cell(1.0 / s['dt_s'])} Hz)."))
    res = [c for c in ts.columns if c.startswith("fired_")]
    labels = sorted({v for v in as_str(ts["isolated"]) if v})
    t = _time(ts)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 2.6 + 0.28 * (len(res) + len(labels))),
                                   sharex=True, gridspec_kw={"height_ratios": [len(res) + 1, max(len(labels), 1) + 1]})
    for i, c in enumerate(res):
        on = as_bool(ts[c]).to_numpy()
        ax1.fill_between(t, i - 0.35, i + 0.35, where=on, step="post", lw=0,
                         color="tab:red" if c.startswith("fired_sensor") else "tab:purple")
    det = as_bool(ts["detected"]).to_numpy()
    ax1.fill_between(t, len(res) - 0.35, len(res) + 0.35, where=det, step="post", lw=0, color="k")
    ax1.set_yticks(range(len(res) + 1), [c[len("fired_"):] for c in res] + ["detected"], fontsize=7)
    iso = as_str(ts["isolated"]).to_numpy()
    on = iso != ""
    if labels:
        code = np.array([labels.index(v) for v in iso[on]], dtype=float)
        ax2.plot(t[on], code, "|", ms=10, mew=2.0, color="tab:blue")
    ax2.set_yticks(range(len(labels)), labels, fontsize=7)
    ax2.set_ylim(-0.6, max(len(labels), 1) - 0.4)
    ax2.set_ylabel("isolated [-]", fontsize=8)
    for ax in (ax1, ax2):
        _marks(ax, s)
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_xlim(*zoom)
    ax1.set_title("fired residuals (red: sensor bank, purple: actuator bank) and the detected flag"
                  + (f"; zoom {format_time(zoom[0])} to {format_time(zoom[1])}" if zoom else ""),
                  fontsize=8, loc="left")
    handles, lab = ax1.get_legend_handles_labels()
    if handles:
        ax1.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax2.set_xlabel("time [s]")
    if by_it:
        iteration_axis(ax1, s["dt_s"])
    fig.tight_layout()
    page.figure("timeline", fig, "Decision timeline: every residual's fired flag, the detected "
                "flag and the isolated fault at each sample, around the onset and the decisions")


def _states(page: Page, s: dict, ts: pd.DataFrame, twin: pd.DataFrame | None, by_it: bool) -> None:
    page.section("states", "States and outputs")
    t = _time(ts)
    cols = _state_cols(ts)
    fig, axes = plt.subplots(len(cols), 2, figsize=(11, 1.8 * len(cols) + 0.8), sharex=True,
                             squeeze=False)
    for i, c in enumerate(cols):
        name = _base(c)
        ax = axes[i, 0]
        v, unit = to_display(c, ts[c].to_numpy(float))
        ax.plot(t, v, lw=1.1, color="tab:blue", label="with fault")
        if twin is not None and c in twin:
            ax.plot(t, to_display(c, twin[c].to_numpy(float))[0], lw=0.9, ls="--", color="0.3",
                    label="fault-free twin")
        ref = f"ref_{name}_rad"
        if ref in ts:
            ax.plot(t, to_display(ref, ts[ref].to_numpy(float))[0], lw=0.8, color="tab:green",
                    label="reference")
        ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
        _marks(ax, s)
        ax.grid(alpha=0.3)
        ax = axes[i, 1]
        y = f"y_{c}"
        for pre, lab, style in (("y_primary_", "primary sensor", "-"), ("y_redundant_", "redundant sensor", "--"),
                                ("y_", "in use", ":")):
            col = f"{pre}{c}"
            if col in ts:
                ax.plot(t, to_display(col, ts[col].to_numpy(float))[0], ls=style, lw=0.9, label=lab)
        if y in ts:
            ax.set_ylabel(f"measured {name} [{unit}]", fontsize=8)
        _marks(ax, s)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 1].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title("true states (deviation from trim)", fontsize=9)
    axes[0, 1].set_title("measured outputs", fontsize=9)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    if by_it:
        iteration_axis(axes[0, 0], s["dt_s"])
    fig.tight_layout()
    page.figure("states", fig, "States against the fault-free twin (dashed) and the reference; "
                "the primary and redundant readings of every sensor and the one in use")
    if "altitude_ft" in ts and ts["altitude_ft"].notna().any():
        env = s.get("flight_envelope_seen") or {}
        page.table("envelope_seen", make_table(
            "Flight envelope the run went through", ["quantity", "value", "unit"],
            [["altitude min", env.get("altitude_min_ft"), "ft"],
             ["altitude max", env.get("altitude_max_ft"), "ft"],
             ["airspeed min", env.get("kcas_min_kt"), "kt"],
             ["airspeed max", env.get("kcas_max_kt"), "kt"],
             ["largest bank", env.get("bank_max_deg"), "deg"]]))


def _faulty_segment(s: dict) -> str | None:
    f = s.get("fault") or {}
    if f.get("target") != "actuator":
        return None
    return f"{f['component']}_{f.get('segment') or 1}"


def _surfaces(page: Page, s: dict, ts: pd.DataFrame, rec: dict | None, by_it: bool) -> None:
    page.section("surfaces", "Surfaces: commanded against actual")
    segs = [c[len("actuator_"):-len("_rad")] for c in ts.columns if c.startswith("actuator_")]
    if not segs:
        page.text("(no actuator positions stored)")
        return
    lay = (rec or {}).get("layout") or {}
    limits = dict(zip(lay.get("segments", []), lay.get("segment_limit_rad", [])))
    faulty = _faulty_segment(s)
    t = _time(ts)
    fig, axes = plt.subplots(len(segs) + 1, 1, figsize=(9, 1.7 * (len(segs) + 1) + 0.8), sharex=True)
    rows = []
    for ax, seg in zip(axes[:-1], segs):
        ch = seg.rsplit("_", 1)[0]
        cmd_col = f"u_cmd_{ch}_rad"
        gain = ts[f"gain_{seg}"].to_numpy(float) if f"gain_{seg}" in ts else np.ones(len(ts))
        pos = ts[f"actuator_{seg}_rad"].to_numpy(float) * RAD2DEG
        if cmd_col in ts:
            ax.plot(t, ts[cmd_col].to_numpy(float) * gain * RAD2DEG, lw=0.9, ls="--",
                    color="tab:orange", label="commanded (gain x channel command)")
        ax.plot(t, pos, lw=1.3, color="tab:blue", label="actual position", zorder=3)
        lim = limits.get(seg)
        if lim is not None and math.isfinite(lim):
            for sign in (1, -1):
                ax.axhline(sign * lim * RAD2DEG, color="k", lw=0.7, ls=":")
            sat = np.abs(pos) >= lim * RAD2DEG * (1 - 1e-3)
            ax.fill_between(t, 0, 1, where=sat, transform=ax.get_xaxis_transform(), color="tab:red",
                            alpha=0.15, step="post", lw=0, label="at its limit")
            rows.append([seg, lim * RAD2DEG, float(np.abs(pos).max()), float(sat.sum() * s["dt_s"]),
                         seg == faulty])
        else:
            rows.append([seg, None, float(np.abs(pos).max()), None, seg == faulty])
        title = f"{seg}" + ("   FAULTY SEGMENT: " + (s.get("fault") or {}).get("kind", "") if seg == faulty else "")
        ax.set_title(title, fontsize=8, loc="left", color="#a00" if seg == faulty else "k")
        ax.set_ylabel(f"{seg} [deg]", fontsize=8)
        _marks(ax, s)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="lower left", ncol=3)
    ax = axes[-1]
    for seg in segs:
        if f"gain_{seg}" in ts:
            ax.step(t, ts[f"gain_{seg}"].to_numpy(float), where="post", lw=1.1, label=f"a of {seg}")
    ax.set_ylabel("gain a_k [-]", fontsize=8)
    ax.set_ylim(-0.05, 1.1)
    ax.legend(fontsize=7, loc="center right")
    _marks(ax, s)
    ax.grid(alpha=0.3)
    ax.set_xlabel("time [s]")
    if by_it:
        iteration_axis(axes[0], s["dt_s"])
    fig.tight_layout()
    page.figure("surfaces", fig, "Every actuator segment: actual position against its command "
                "(the channel command times the segment's allocation gain), position limits "
                "dotted, time at a limit shaded; the faulty segment's title in red; the gains below")
    page.table("surface_usage", make_table(
        "Surface usage over the run", ["segment", "position limit", "largest deflection",
                                       "time at its limit", "faulty"], rows,
        ["", "deg", "deg", "s", ""]))


def _monitors(page: Page, s: dict, ts: pd.DataFrame, rec: dict | None, by_it: bool) -> None:
    page.section("monitors", "Position monitor and sensor pairs")
    acc = (rec or {}).get("accommodation") or {}
    page.text("The signals behind the two hardware monitors. Per channel: the effective "
              "deflection minus what healthy actuators would give for the same commands (the "
              "replica the observers use as known input), unsmoothed; the position monitor "
              "compares each actuator segment with its own replica, smoothed with a "
              f"{format_cell(acc.get('monitor_tau_s'))} s first-order filter, against the dashed "
              "threshold, and the run does not store that per-segment signal. Per sensor: the "
              "primary minus the redundant reading, and its magnitude through the monitor's "
              "filter (recomputed from the stored readings), which the sensor-pair comparison "
              "holds against the dashed threshold.")
    t = _time(ts)
    chans = [c[len("u_eff_"):-len("_rad")] for c in ts.columns if c.startswith("u_eff_")]
    outs = [c[len("y_primary_"):] for c in ts.columns if c.startswith("y_primary_")]
    fig, axes = plt.subplots(len(chans) + len(outs), 1,
                             figsize=(9, 1.45 * (len(chans) + len(outs)) + 0.8), sharex=True,
                             squeeze=False)
    axes = axes[:, 0]
    thr = acc.get("monitor_threshold_rad")
    for ax, ch in zip(axes, chans):
        d = (ts[f"u_eff_{ch}_rad"] - ts[f"u_known_{ch}_rad"]).to_numpy(float) * RAD2DEG
        ax.plot(t, d, lw=0.9, color="tab:purple")
        if thr:
            for sign in (1, -1):
                ax.axhline(sign * thr * RAD2DEG, color="tab:red", lw=0.8, ls="--")
        ax.set_ylabel("[deg]", fontsize=7)
        ax.set_title(f"{ch}: effective deflection minus the healthy replica's", fontsize=8, loc="left")
        _marks(ax, s)
        ax.grid(alpha=0.3)
    sthr = acc.get("sensor_monitor_threshold") or {}
    tau = acc.get("monitor_tau_s") or 0.0
    alpha = 1.0 - math.exp(-s["dt_s"] / tau) if tau > 0 else 1.0
    for ax, o in zip(axes[len(chans):], outs):
        name = _base(o)
        d, unit = to_display(o, (ts[f"y_primary_{o}"] - ts[f"y_redundant_{o}"]).to_numpy(float))
        ax.plot(t, d, lw=0.6, color="tab:blue", alpha=0.45, label="primary - redundant")
        # the sensor-pair monitor's own signal: |primary - redundant| through its first-order
        # filter (ftfc.ftc.accommodation.Supervisor.monitor_sensors), from the stored readings
        sm = np.empty_like(d)
        acc_v = 0.0
        for k, v in enumerate(np.abs(d).tolist()):
            acc_v += alpha * (v - acc_v)
            sm[k] = acc_v
        ax.plot(t, sm, lw=1.1, color="navy", label="smoothed |difference| (what the monitor compares)")
        if sthr.get(name):
            v = to_display(o, np.array([sthr[name]]))[0][0]
            ax.axhline(v, color="tab:red", lw=0.8, ls="--", label="monitor threshold")
        ax.set_ylabel(f"[{unit}]", fontsize=7)
        ax.set_title(f"{name} sensor: primary minus redundant reading", fontsize=8, loc="left")
        if o == outs[0]:
            ax.legend(fontsize=6, loc="upper left", ncol=3)
        _marks(ax, s)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    if by_it:
        iteration_axis(axes[0], s["dt_s"])
    fig.tight_layout()
    page.figure("monitors", fig, "Actuator position mismatch per channel and sensor-pair "
                "difference per sensor, with the monitors' thresholds (dashed; they apply to the "
                "smoothed signals)")


def _residuals(page: Page, s: dict, ts: pd.DataFrame, zoom, by_it: bool) -> None:
    page.section("residuals", "Residuals")
    thr = s.get("thresholds") or {}
    t = _time(ts)
    res = [c for c in ts.columns if c.startswith("res_")]
    fig, axes = plt.subplots(len(res), 2, figsize=(11, 1.45 * len(res) + 0.9), squeeze=False,
                             gridspec_kw={"width_ratios": [1.4, 1]})
    for i, c in enumerate(res):
        name = c[len("res_"):]
        v = ts[c].to_numpy(float)
        th = thr.get(name)
        for j, ax in enumerate(axes[i]):
            ax.plot(t, v, lw=0.9, color="tab:red" if name.startswith("sensor") else "tab:purple")
            if th:
                ax.axhline(th, color="k", lw=0.8, ls="--", label=f"threshold {format_cell(th)}")
            _marks(ax, s)
            ax.grid(alpha=0.3, which="both")
            ax.tick_params(labelsize=7)
        ax = axes[i, 0]
        ax.set_yscale("log")
        pos = v[v > 0]
        lo = min(th / 30 if th else 1e-6, float(np.percentile(pos, 5)) if pos.size else 1e-6)
        ax.set_ylim(bottom=max(lo, 1e-9))
        ax.set_ylabel(f"||{name}||", fontsize=7)
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if i == 0:
            ax.legend(fontsize=6, loc="upper left", ncol=2)
        ax = axes[i, 1]
        if zoom:
            ax.set_xlim(*zoom)
            inside = (t >= zoom[0]) & (t <= zoom[1])
            top = float(v[inside].max()) if inside.any() else 1.0
            ax.set_ylim(0, max(min(top, 4 * th) if th else top, (th or 0) * 1.6) * 1.1 or 1.0)
    axes[0, 0].set_title("over the run, log axis", fontsize=8)
    axes[0, 1].set_title("zoom on onset and decisions, linear axis (clipped at 4 x threshold)"
                         if zoom else "(no fault, no decision: no zoom)", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    axes[-1, 1].set_xlabel("time [s]")
    if by_it:
        iteration_axis(axes[0, 0], s["dt_s"])
    fig.tight_layout()
    page.figure("residuals", fig, "Residual norms of both banks (sensor bank red, actuator bank "
                "purple) with their thresholds: the whole run on a log axis, and a linear zoom "
                "around the onset and the decisions")
    before = s.get("residual_peak_before_fault") or {}
    after = s.get("residual_peak_after_fault") or {}
    page.table("residual_peaks", make_table(
        "Residual peaks against the thresholds",
        ["residual", "threshold", "peak before the fault", "peak from the onset",
         "before / threshold", "after / threshold"],
        [[k, thr.get(k), before.get(k), after.get(k) if after else None,
          None if before.get(k) is None or not thr.get(k) else before[k] / thr[k],
          None if not after or after.get(k) is None or not thr.get(k) else after[k] / thr[k]]
         for k in thr], ["", "-", "-", "-", "-", "-"],
        "A fault-free run's peaks are all 'before'. Residual norms are dimensionless "
        "combinations of the observer errors (rad, rad/s)."))


def _tracking_error(ts: pd.DataFrame) -> np.ndarray:
    refs = [c for c in ts.columns if c.startswith("ref_")]
    if refs:
        c = refs[0][len("ref_"):]
        return (ts[c] - ts[refs[0]]).to_numpy(float)
    outs = [c for c in _state_cols(ts)]
    return np.sqrt(np.sum(ts[outs].to_numpy(float) ** 2, axis=1))


def _accommodation(page: Page, s: dict, ts: pd.DataFrame, twin, unacc, rec, summary: dict,
                   by_it: bool) -> None:
    page.section("accommodation", "Accommodation")
    q = s.get("accommodation_quality")
    if s.get("fault") is None:
        page.text("A fault-free run: nothing to accommodate.")
        return
    page.text(DEFINITION)
    rows = []
    qu = None
    if unacc is not None:
        # the same definition on the stored counterfactual series (a computation on stored
        # arrays, no simulation)
        lay = (rec or {}).get("layout") or {}
        qu = accommodation_quality(
            s["dt_s"], s.get("fault_onset_step"), _tracking_error(unacc),
            None if twin is None else _tracking_error(twin),
            amplitude_rad=(q or {}).get("manoeuvre_amplitude_rad"),
            bank_rad=unacc["phi_rad"] if "phi_rad" in unacc else None,
            twin_bank_rad=twin["phi_rad"] if twin is not None and "phi_rad" in twin else None,
            sideslip_rad=unacc["beta_rad"] if "beta_rad" in unacc else None,
            twin_sideslip_rad=twin["beta_rad"] if twin is not None and "beta_rad" in twin else None,
            surfaces_rad={seg: unacc[f"actuator_{seg}_rad"] for seg in lay.get("segments", [])
                          if f"actuator_{seg}_rad" in unacc},
            surface_limits_rad=dict(zip(lay.get("segments", []), lay.get("segment_limit_rad", []))))
    summary["accommodation_quality"] = q
    summary["not_accommodated_quality"] = qu
    keys = [("tracking_rms_rad", "tracking RMS", "deg"), ("tracking_max_rad", "largest tracking error", "deg"),
            ("tracking_rms_over_amplitude", "tracking RMS / amplitude", "-"),
            ("time_outside_tolerance_s", "time outside tolerance", "s"),
            ("bank_max_rad", "worst bank", "deg"), ("sideslip_max_rad", "worst side-slip", "deg"),
            ("bank_deviation_from_fault_free_max_rad", "largest bank difference from fault-free", "deg"),
            ("sideslip_deviation_from_fault_free_max_rad", "largest side-slip difference from fault-free", "deg")]
    for key, label, unit in keys:
        ff_key = "fault_free_" + key
        f = RAD2DEG if unit == "deg" else 1.0
        cv = (lambda d, k: None if not d or d.get(k) is None else d[k] * f)  # noqa: E731
        rows.append([label, cv(q, key), cv(qu, key) if qu else None, cv(q, ff_key), unit])
    page.table("accommodation_quality", make_table(
        f"Over {format_time((q or {}).get('window_s'))} from the onset: with accommodation, "
        "without (if stored), fault-free twin",
        ["measure", "accommodated", "not accommodated", "fault-free", "unit"], rows))
    if q:
        page.table("accommodation_facts", make_table(
            "Accommodation", ["quantity", "value", "unit"],
            [["onset to accommodation", q.get("accommodation_delay_s"), "s"],
             ["manoeuvre amplitude", None if q.get("manoeuvre_amplitude_rad") is None
              else q["manoeuvre_amplitude_rad"] * RAD2DEG, "deg"],
             ["tolerance", None if q.get("tolerance_rad") is None else q["tolerance_rad"] * RAD2DEG, "deg"],
             ["tracking excess / amplitude", q.get("tracking_excess_rms_over_amplitude"), "-"],
             ["tracking RMS / fault-free RMS", q.get("tracking_ratio_to_fault_free"), "-"]]))
    if unacc is None:
        what = ("JSBSim runs do not store it" if s.get("mode") == "jsbsim" else
                "this run did not store it (accommodation off, or written without it)")
        page.text(f"The not-accommodated counterfactual (the same fault, seed and manoeuvre with "
                  f"accommodation off) is not shown: {what}. A run would need to store the "
                  "time series of that third flight (unaccommodated_timeseries.csv) for it to "
                  "appear here.", "bad")
        return
    t = _time(ts)
    cols = [c for c in ("phi_rad", "beta_rad", "p_rad_s", "r_rad_s") if c in ts]
    fig, axes = plt.subplots(len(cols), 1, figsize=(9, 1.8 * len(cols) + 0.8), sharex=True, squeeze=False)
    for ax, c in zip(axes[:, 0], cols):
        ax.plot(t, to_display(c, unacc[c].to_numpy(float))[0], color="tab:orange", lw=1.0,
                label="not accommodated")
        ax.plot(t, to_display(c, ts[c].to_numpy(float))[0], color="tab:blue", lw=1.1, label="accommodated")
        if twin is not None:
            ax.plot(t, to_display(c, twin[c].to_numpy(float))[0], color="0.3", ls="--", lw=0.9,
                    label="fault-free")
        ax.set_ylabel(f"{_base(c)} [{to_display(c, np.zeros(1))[1]}]", fontsize=8)
        _marks(ax, s)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    if by_it:
        iteration_axis(axes[0, 0], s["dt_s"])
    fig.tight_layout()
    page.figure("counterfactual", fig, "With and without accommodation, and fault-free: what "
                "the reconfiguration bought (paper Fig. 6 / 9)")


def _design(page: Page, s: dict, rec: dict | None, summary: dict) -> None:
    page.section("design", "Design")
    if rec is None:
        page.text("No design record stored with this run.", "bad")
        return
    o = rec.get("thresholds_origin") or {}
    if o.get("method"):
        page.text(f"Thresholds from {o.get('path')}: method {o['method']} {o.get('parameters')}, "
                  f"calibrated on {format_cell(o.get('n_runs'))} fault-free runs of "
                  f"{o.get('source_scenario')}" + (f"; set by hand over it: {o['given_in_scenario']}"
                                                   if o.get("given_in_scenario") else "") + ".")
    elif o.get("error"):
        page.text(f"The thresholds file could not be read when the design was made ({o['error']}).", "bad")
    else:
        page.text(f"Thresholds given in the scenario: {o.get('given_in_scenario')}.")
    ev = rec.get("evaluation") or {}
    acc = rec.get("accommodation") or {}
    page.table("settings", make_table(
        "Evaluation and accommodation settings", ["setting", "value", "unit"],
        [["persistence", ev.get("persistence"), "samples"],
         ["residual filter time constant", ev.get("filter_tau_s"), "s"],
         ["isolation rule", ev.get("isolation_rule"), ""],
         ["isolation decision window", ev.get("isolation_window_s"), "s"],
         ["settle time after a reconfiguration", acc.get("settle_s"), "s"],
         ["position monitor threshold", None if acc.get("monitor_threshold_rad") is None
          else acc["monitor_threshold_rad"] * RAD2DEG, "deg"],
         ["sample time", rec.get("dt_s"), "s"]]))
    if "signature" in rec:
        t, resp, sig = signature_table(rec, "Residual peak / threshold for a 1 deg (deg/s) step fault")
        page.table("signature", t)
        signature_figure(page, "signature", resp, sig, "Fault signature table of both banks")
    model = rec.get("model") or {}
    trim = model.get("trim") or {}
    if trim:
        rows = []
        for k, v in trim.items():
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                rows.append(list(quantity(k, float(v))))
        page.table("trim", make_table("Trim point", ["quantity", "value", "unit"], rows))
    modes = model.get("modes") or {}
    if modes:
        page.table("modes", make_table("Modes of the design model", [
            "mode", "real part", "imaginary part", "natural frequency", "damping", "time constant"],
            [[n, m.get("real_1_s"), m.get("imag_rad_s"), m.get("natural_frequency_rad_s"),
              m.get("damping"), m.get("time_constant_s")] for n, m in modes.items()],
            ["", "1/s", "rad/s", "rad/s", "-", "s"]))
    summary["design_id"] = rec.get("design_id")
    summary["thresholds_origin"] = o

