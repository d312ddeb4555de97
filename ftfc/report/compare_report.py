"""The linear-versus-nonlinear comparison: a JSBSim run and its linear twin, overlaid.

:func:`compare_report` reads a JSBSim run folder and the run folder of its linear twin (the
B747 linearised at the same trim point; same fault, seed, noise and manoeuvre) and shows both
overlaid: states, outputs, residual norms, detection and isolation timelines; their mismatch
(RMS and peak); the fault-free residual floor each plant produces against the thresholds (the
nonlinear aircraft's holds turbulence, linearisation error and actuator nonlinearity together;
the linear twin flies without turbulence, so their difference is not linearisation error
alone); and the linear model's modes and trim point.

:func:`compare_scenario` is the one function of the reports that flies, by definition: it flies
both modes through the experiment layer (:func:`ftfc.experiment.runner.run_scenario`), stores
both run folders (:func:`ftfc.experiment.results.write_run`), then builds the report from those
folders only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc.core.errors import ReportError  # noqa: E402
from ftfc.experiment.results import read_run  # noqa: E402
from ftfc.report.figures import to_display  # noqa: E402
from ftfc.report.html import Page, Report  # noqa: E402
from ftfc.report.tables import (MODE_NAME, RAD2DEG, as_bool, as_str, fault_label,  # noqa: E402
                                format_cell, format_time, make_table, quantity)

__all__ = ["compare_report", "compare_scenario", "signal_mismatch", "residual_floor",
           "state_columns", "flown_samples"]

_MODE_STYLE = {"jsbsim": dict(color="tab:blue", ls="-", label="nonlinear (JSBSim)"),
               "linear": dict(color="tab:orange", ls="--", label="linear twin")}
_MODE_NAME = MODE_NAME


def signal_mismatch(a: pd.DataFrame, b: pd.DataFrame, columns: Sequence[str],
                    n: int | None = None) -> dict[str, dict[str, float]]:
    """RMS and peak of ``a[c] - b[c]`` over the first ``n`` samples, per column.

    Parameters
    ----------
    a, b : pandas.DataFrame
        Time series on the same time grid (same sample time and start).
    columns : sequence of str
        Columns present in both.
    n : int, optional
        Samples to use; default the shorter length.

    Returns
    -------
    dict
        ``{column: {"rms": ..., "peak": ...}}`` in the columns' stored units.

    Raises
    ------
    ReportError
        A column is missing from either series.
    """
    n = min(len(a), len(b)) if n is None else min(n, len(a), len(b))
    out = {}
    for c in columns:
        if c not in a.columns or c not in b.columns:
            raise ReportError(f"column {c!r} is not in both time series; the two runs were not "
                              "flown with the same model")
        d = a[c].to_numpy(float)[:n] - b[c].to_numpy(float)[:n]
        d = d[np.isfinite(d)]
        out[c] = {"rms": float(np.sqrt(np.mean(d ** 2))) if d.size else math.nan,
                  "peak": float(np.max(np.abs(d))) if d.size else math.nan}
    return out


def residual_floor(nonlinear: pd.DataFrame, linear: pd.DataFrame, thresholds: Mapping[str, float],
                   n: int | None = None) -> dict[str, dict[str, float]]:
    """The fault-free residual floor of each plant against the thresholds.

    With no fault the residuals of the linear plant hold only what sensor noise puts in them;
    those of the nonlinear aircraft add turbulence, linearisation error and actuator
    nonlinearity. The difference of the two floors is what the linear design costs on the
    aircraft; a floor near its threshold means false alarms.

    Parameters
    ----------
    nonlinear, linear : pandas.DataFrame
        Fault-free time series of the two plants (``res_<residual>`` columns).
    thresholds : mapping of str to float
        Residual name -> threshold.
    n : int, optional
        Samples to use (e.g. those flown before a divergence); default all.

    Returns
    -------
    dict
        Per residual: ``threshold``, ``nonlinear_peak``, ``nonlinear_rms``, ``linear_peak``,
        ``linear_rms``, ``nonlinear_peak_over_threshold``, ``linear_peak_over_threshold`` and
        ``peak_ratio`` (nonlinear / linear peak), in the residual's units.
    """
    out = {}
    for name, thr in thresholds.items():
        col = f"res_{name}"
        if col not in nonlinear.columns or col not in linear.columns:
            continue
        vals = []
        for ts in (nonlinear, linear):
            v = ts[col].to_numpy(float)[:n]
            v = v[np.isfinite(v)]
            vals.append((float(v.max()) if v.size else math.nan,
                         float(np.sqrt(np.mean(v ** 2))) if v.size else math.nan))
        (pn, rn), (pl, rl) = vals
        out[name] = {"threshold": float(thr), "nonlinear_peak": pn, "nonlinear_rms": rn,
                     "linear_peak": pl, "linear_rms": rl,
                     "nonlinear_peak_over_threshold": pn / thr if thr else math.nan,
                     "linear_peak_over_threshold": pl / thr if thr else math.nan,
                     "peak_ratio": pn / pl if pl else math.nan}
    return out


def state_columns(ts: pd.DataFrame) -> list[str]:
    known = ("beta_rad", "p_rad_s", "r_rad_s", "phi_rad")
    cols = [c for c in known if c in ts.columns]
    return cols


def flown_samples(summary: dict, ts: pd.DataFrame) -> int:
    """Samples flown: a run that diverged stops early and its series are zero after that."""
    if not summary.get("diverged"):
        return len(ts)
    cols = state_columns(ts)
    if not cols:
        return len(ts)
    nz = np.flatnonzero(np.any(ts[cols].to_numpy(float) != 0.0, axis=1))
    return int(nz[-1] + 1) if nz.size else len(ts)


def _name_unit(col: str) -> tuple[str, str]:
    for suf, unit in (("_rad_s", "deg/s"), ("_rad", "deg")):
        if col.endswith(suf):
            return col[: -len(suf)], unit
    return col, "-"


# ---------------------------------------------------------------------------------------------
# the comparison report
# ---------------------------------------------------------------------------------------------
def compare_report(nonlinear_folder: str | Path, linear_folder: str | Path,
                   output: str | Path) -> Report:
    """Write the linear-versus-nonlinear report from two stored run folders.

    Parameters
    ----------
    nonlinear_folder : str or Path
        Run folder of the JSBSim-mode run (:func:`ftfc.experiment.results.write_run`).
    linear_folder : str or Path
        Run folder of its linear twin (the same scenario in linear mode).
    output : str or Path
        Report folder.

    Returns
    -------
    Report

    Raises
    ------
    ReportError
        A folder is not a run folder, the first is not a JSBSim run or the second not a linear
        one, or the two runs are not twins (different sample time, length, seed or fault).
    """
    s_nl, ts_nl, tw_nl = read_run(nonlinear_folder)
    s_li, ts_li, tw_li = read_run(linear_folder)
    if s_nl.get("mode") != "jsbsim":
        raise ReportError(f"{nonlinear_folder}: a {s_nl.get('mode')!r} run; the first folder must "
                          "hold the JSBSim (nonlinear) run")
    if s_li.get("mode") != "linear":
        raise ReportError(f"{linear_folder}: a {s_li.get('mode')!r} run; the second folder must "
                          "hold the linear twin")
    for key in ("dt_s", "iterations", "seed", "fault"):
        if s_nl.get(key) != s_li.get(key) and not (key == "dt_s" and math.isclose(
                s_nl.get(key) or 0, s_li.get(key) or 0, rel_tol=1e-12)):
            raise ReportError(f"{nonlinear_folder} and {linear_folder} are not twins: {key} "
                              f"{s_nl.get(key)!r} vs {s_li.get(key)!r}; fly them with `ftfc compare`")
    faulty = s_nl.get("fault") is not None
    # fault-free series of each plant: the twin of a faulty run, or the run itself
    ff_nl, ff_li = (tw_nl, tw_li) if faulty else (ts_nl, ts_li)
    out = Path(output)
    page = Page("compare", f"Linear versus nonlinear: {s_nl.get('scenario')}",
                 f"{fault_label(s_nl.get('fault'))}; seed {s_nl.get('seed')}; "
                 f"{format_cell(s_nl.get('duration_s'))} s at {format_cell(s_nl.get('dt_s'))} s; "
                 f"runs {Path(nonlinear_folder)} (JSBSim) and {Path(linear_folder)} (linear)", out)
    thr = s_nl.get("thresholds") or {}
    n = min(flown_samples(s_nl, ts_nl), flown_samples(s_li, ts_li))
    summary: dict[str, Any] = {
        "source": {"nonlinear_folder": str(Path(nonlinear_folder).resolve()),
                   "linear_folder": str(Path(linear_folder).resolve()),
                   "scenario": s_nl.get("scenario"), "scenario_hash": {
                       "jsbsim": s_nl.get("scenario_hash"), "linear": s_li.get("scenario_hash")},
                   "seed": s_nl.get("seed"), "fault": s_nl.get("fault"),
                   "samples_compared": n},
    }
    if n < len(ts_nl):
        page.notes.append(f"a run diverged: the mismatch is taken over the first {n} samples "
                          f"({format_cell(n * s_nl['dt_s'])} s) flown by both")
    if faulty and (ff_nl is None or ff_li is None):
        page.notes.append("a fault-free twin series is missing (flown with --no-twin): no "
                          "fault-free residual floor")
    for note in page.notes:
        page.text(note, "bad")
    page.summary_text = _compare_paragraph(s_nl, s_li)
    _cmp_verdicts(page, s_nl, s_li, summary)
    _cmp_model(page, s_nl, summary)
    _cmp_overlays(page, s_nl, ts_nl, ts_li, thr, n)
    _cmp_mismatch(page, ts_nl, ts_li, ff_nl, ff_li, thr, n, faulty, summary)
    _cmp_floor(page, s_nl, ff_nl, ff_li, thr, n, summary)
    _cmp_timeline(page, s_nl, s_li, ts_nl, ts_li)
    return page.write(summary)


def _outcome(s: dict) -> str:
    if s.get("diverged"):
        return f"diverged ({s.get('diverged_reason')})"
    if s.get("fault") is None:
        return "a false alarm" if s.get("false_alarm") else "no alarm"
    if s.get("detected_time_s") is None:
        return "did not detect the fault"
    text = (f"detected it after {format_time(s['detected_time_s'] - s['fault_onset_time_s'])} and "
            f"isolated {s.get('isolated') or 'nothing'}")
    if s.get("accommodated_time_s") is not None:
        text += f", accommodated at {format_time(s['accommodated_time_s'])}"
    return text


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{format_cell(100 * v)} %"


def _compare_paragraph(s_nl: dict, s_li: dict) -> str:
    """One paragraph: what was flown and what each plant made of it."""
    q_nl, q_li = (s.get("accommodation_quality") or {} for s in (s_nl, s_li))
    text = (f"{s_nl.get('scenario')} flown for {format_time(s_nl.get('duration_s'))} at "
            f"{format_cell(1.0 / s_nl['dt_s'])} Hz on the nonlinear JSBSim B747 and on its linear "
            f"twin (the B747 linearised at the same trim point; same seed {s_nl.get('seed')}, "
            f"noise, manoeuvre and fault; no turbulence): {fault_label(s_nl.get('fault'))}. "
            f"The nonlinear aircraft {_outcome(s_nl)}; the linear twin {_outcome(s_li)}.")
    if q_nl.get("tracking_excess_rms_over_amplitude") is not None:
        text += (f" Tracking excess over the fault-free twin in the "
                 f"{format_time(q_nl.get('window_s'))} after onset: "
                 f"{_pct(q_nl['tracking_excess_rms_over_amplitude'])} (nonlinear) and "
                 f"{_pct(q_li.get('tracking_excess_rms_over_amplitude'))} (linear) of the "
                 "manoeuvre amplitude.")
    return text


def _verdict_row(s: dict) -> dict[str, Any]:
    q = s.get("accommodation_quality") or {}
    onset = s.get("fault_onset_time_s")
    det = s.get("detected_time_s")
    deg = (lambda v: None if v is None else v * RAD2DEG)  # noqa: E731
    return {"fault onset": onset, "first detection": s.get("first_detection_time_s"),
            "detected after onset": det,
            "detection delay": det - onset if det is not None and onset is not None else None,
            "isolated": s.get("isolated") or "nothing", "isolated at": s.get("isolated_time_s"),
            "accommodated at": s.get("accommodated_time_s"),
            "false alarm": bool(s.get("false_alarm")), "diverged": bool(s.get("diverged")),
            "tracking RMS / amplitude": q.get("tracking_rms_over_amplitude"),
            "tracking excess / amplitude": q.get("tracking_excess_rms_over_amplitude"),
            "worst bank": deg(q.get("bank_max_rad")), "worst side-slip": deg(q.get("sideslip_max_rad"))}


def _cmp_verdicts(page: Page, s_nl: dict, s_li: dict, summary: dict) -> None:
    page.section("verdicts", "Verdicts")
    rows_ = {m: _verdict_row(s) for m, s in (("jsbsim", s_nl), ("linear", s_li))}
    cols = list(rows_["jsbsim"])
    units = ["s", "s", "s", "s", "", "s", "s", "", "", "-", "-", "deg", "deg"]
    page.table("verdicts", make_table("Detection, isolation and accommodation of both plants",
                                  ["plant", *cols],
                                  [[_MODE_NAME[m], *r.values()] for m, r in rows_.items()],
                                  ["", *units],
                                  "Tracking and worst bank and side-slip over the fixed window "
                                  "after onset (ftfc.analysis.accommodation); excess: the run's "
                                  "RMS minus its fault-free twin's, over the manoeuvre amplitude."))
    summary["verdicts"] = rows_
    for m, s in (("jsbsim", s_nl), ("linear", s_li)):
        if s.get("diverged"):
            page.text(f"{_MODE_NAME[m]} run diverged: {s.get('diverged_reason')}", "bad")


def _cmp_model(page: Page, s_nl: dict, summary: dict) -> None:
    page.section("model", "Trim point and linear model")
    trim = s_nl.get("trim") or {}
    rows = []
    for k, v in trim.items():
        if v is None or isinstance(v, (dict, list, str)):
            continue
        name, val, unit = quantity(k, float(v))
        rows.append([name, val, unit])
    page.table("trim", make_table("Trim point of the B747 (JSBSim trim at the scenario's flight "
                              "condition)", ["quantity", "value", "unit"], rows))
    lm = s_nl.get("linear_model") or {}
    modes = lm.get("modes") or {}
    mrows = [[name, m.get("real_1_s"), m.get("imag_rad_s"), m.get("natural_frequency_rad_s"),
              m.get("damping"), m.get("time_constant_s"), (m.get("real_1_s") or 0) < 0]
             for name, m in modes.items()]
    page.table("modes", make_table("Lateral modes of the linear model", [
        "mode", "real part", "imaginary part", "natural frequency", "damping", "time constant",
        "stable"], mrows, ["", "1/s", "rad/s", "rad/s", "-", "s", ""],
        "Time constant -1/real part; negative for an unstable mode (the spiral usually is)."))
    summary["modes"] = modes
    summary["trim"] = trim
    A, B = lm.get("A"), lm.get("B")
    if A and B:
        states = ["beta", "p", "r", "phi"][:len(A)]
        page.table("linear_model", make_table(
            "Linear lateral model x' = A x + B u (states beta [rad], p [rad/s], r [rad/s], phi "
            "[rad]; inputs aileron, rudder [rad]); stored units",
            ["state", *[f"A: {s}" for s in states], "B: aileron", "B: rudder"][:1 + len(A) + len(B[0])],
            [[s, *a, *b] for s, a, b in zip(states, A, B)],
            note=f"Largest deviation from JSBSim's FGLinearization: A "
                 f"{format_cell(lm.get('fglinearization_max_abs_dev_A'))}, B "
                 f"{format_cell(lm.get('fglinearization_max_abs_dev_B'))}."))
    env = s_nl.get("flight_envelope_seen") or {}
    if env:
        page.table("envelope_seen", make_table(
            "Flight envelope the nonlinear run went through", ["quantity", "value", "unit"],
            [["altitude min", env.get("altitude_min_ft"), "ft"],
             ["altitude max", env.get("altitude_max_ft"), "ft"],
             ["airspeed min", env.get("kcas_min_kt"), "kt"],
             ["airspeed max", env.get("kcas_max_kt"), "kt"],
             ["largest bank", env.get("bank_max_deg"), "deg"]]))


def _overlay(page: Page, name: str, cols: Sequence[str], ts_nl: pd.DataFrame,
             ts_li: pd.DataFrame, s_nl: dict, n: int, caption: str, title: str,
             thresholds: Mapping[str, float] | None = None, log: bool = False) -> None:
    fig, axes = plt.subplots(len(cols), 1, figsize=(9, 1.75 * len(cols) + 0.8), sharex=True,
                             squeeze=False)
    t = ts_nl["time_s"].to_numpy(float)[:n]
    for ax, c in zip(axes[:, 0], cols):
        for mode, ts in (("jsbsim", ts_nl), ("linear", ts_li)):
            v, unit = to_display(c, ts[c].to_numpy(float)[:n])
            if thresholds is not None:
                unit = "-"
            ax.plot(t, v, lw=1.0, **_MODE_STYLE[mode])
        if thresholds is not None:
            res = c[len("res_"):]
            if res in thresholds:
                ax.axhline(thresholds[res], color="tab:red", lw=1.0, ls=":",
                           label=f"threshold {format_cell(thresholds[res])}")
            ax.set_ylabel(f"||{res}|| [{unit}]", fontsize=8)
            if log:
                ax.set_yscale("log")
                lo = thresholds.get(res, 1e-4) / 100
                ax.set_ylim(bottom=lo)
        else:
            nm, unit = _name_unit(c[2:] if c.startswith("y_") else c)
            ax.set_ylabel(f"{nm} [{unit}]", fontsize=8)
        if s_nl.get("fault_onset_time_s") is not None:
            ax.axvline(s_nl["fault_onset_time_s"], color="0.4", ls="-.", lw=0.8, label="fault onset")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper left", ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    page.figure(name, fig, caption)


def _cmp_overlays(page: Page, s_nl: dict, ts_nl: pd.DataFrame, ts_li: pd.DataFrame,
                  thr: Mapping[str, float], n: int) -> None:
    page.section("overlays", "States, outputs and residuals of both plants")
    states = state_columns(ts_nl)
    _overlay(page, "states", states, ts_nl, ts_li, s_nl, n,
             "States (deviations from trim) of the nonlinear aircraft and its linear twin",
             "states, deviation from trim")
    outputs = [c for c in ts_nl.columns if c.startswith("y_") and
               not c.startswith(("y_primary", "y_redundant"))]
    _overlay(page, "outputs", outputs, ts_nl, ts_li, s_nl, n,
             "Measured outputs (the sensors in use, noise included) of both plants",
             "measured outputs")
    res = [c for c in ts_nl.columns if c.startswith("res_")]
    _overlay(page, "residuals", res, ts_nl, ts_li, s_nl, n,
             "Residual norms of both banks with their thresholds (log scale; a residual fires at "
             "or above its threshold for the persistence time)", "residual norms",
             thresholds=thr, log=True)


def _cmp_mismatch(page: Page, ts_nl, ts_li, ff_nl, ff_li, thr, n: int, faulty: bool,
                  summary: dict) -> None:
    page.section("mismatch", "Mismatch of the two plants")
    states = state_columns(ts_nl)
    m = signal_mismatch(ts_nl, ts_li, states, n)
    m_ff = signal_mismatch(ff_nl, ff_li, states, n) if faulty and ff_nl is not None and \
        ff_li is not None else None
    rows = []
    for c in states:
        nm, unit = _name_unit(c)
        row = [nm, unit, m[c]["rms"] * RAD2DEG, m[c]["peak"] * RAD2DEG]
        if faulty:
            row += [None if m_ff is None else m_ff[c]["rms"] * RAD2DEG,
                    None if m_ff is None else m_ff[c]["peak"] * RAD2DEG]
        rows.append(row)
    cols = ["state", "unit", "RMS of difference", "peak of difference"]
    if faulty:
        cols = ["state", "unit", "RMS, with fault", "peak, with fault", "RMS, fault-free",
                "peak, fault-free"]
    page.table("state_mismatch", make_table("States: nonlinear minus linear (deviations from trim), "
                                        "in the unit of each row", cols, rows))
    res = [c for c in ts_nl.columns if c.startswith("res_")]
    r = signal_mismatch(ts_nl, ts_li, res, n)
    rrows = []
    for c in res:
        name = c[len("res_"):]
        t = thr.get(name)
        rrows.append([name, t, r[c]["rms"], r[c]["peak"], None if not t else r[c]["peak"] / t])
    page.table("residual_mismatch", make_table(
        "Residual norms: nonlinear minus linear, over the run" + (" with the fault" if faulty else ""),
        ["residual", "threshold", "RMS of difference", "peak of |difference|", "peak / threshold"],
        rrows, ["", "-", "-", "-", "-"]))
    summary["state_mismatch"] = {c: {"with_fault": m[c], "fault_free": None if m_ff is None else m_ff[c]}
                                 for c in states}
    summary["residual_mismatch"] = {c[len("res_"):]: r[c] for c in res}
    fig, axes = plt.subplots(len(states), 1, figsize=(9, 1.6 * len(states) + 0.8), sharex=True,
                             squeeze=False)
    t = ts_nl["time_s"].to_numpy(float)[:n]
    for ax, c in zip(axes[:, 0], states):
        d, unit = to_display(c, ts_nl[c].to_numpy(float)[:n] - ts_li[c].to_numpy(float)[:n])
        ax.plot(t, d, lw=1.0, color="tab:purple", label="with fault" if faulty else "run")
        if m_ff is not None:
            dff, _ = to_display(c, ff_nl[c].to_numpy(float)[:n] - ff_li[c].to_numpy(float)[:n])
            ax.plot(t, dff, lw=0.9, ls="--", color="0.3", label="fault-free twins")
        ax.set_ylabel(f"d{_name_unit(c)[0]} [{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("state mismatch, nonlinear minus linear", fontsize=10)
    fig.tight_layout()
    page.figure("state_mismatch", fig, "State mismatch: nonlinear minus linear twin, with the "
                "fault and between the fault-free twins")


def _cmp_floor(page: Page, s_nl: dict, ff_nl, ff_li, thr, n: int, summary: dict) -> None:
    page.section("floor", "Fault-free residual floor")
    if ff_nl is None or ff_li is None:
        page.text("(no fault-free series stored)")
        summary["residual_floor"] = None
        return
    fl = residual_floor(ff_nl, ff_li, thr, n)
    worst = max(fl, key=lambda k: fl[k]["nonlinear_peak_over_threshold"] or 0.0) if fl else None
    summary["residual_floor"] = fl
    summary["residual_floor_worst"] = None if worst is None else {
        "residual": worst, "nonlinear_peak_over_threshold": fl[worst]["nonlinear_peak_over_threshold"]}
    page.text("With no fault, the linear twin's residuals hold sensor noise only; the nonlinear "
              "aircraft's add turbulence, linearisation error and the actuators' nonlinearity. "
              "A nonlinear floor near its threshold (peak / threshold near 1) means false alarms; "
              "the ratio of the two peaks is what the linear design loses on the aircraft. "
              "Linear mode flies without turbulence.")
    page.table("residual_floor", make_table(
        "Fault-free residual norms of both plants against the thresholds",
        ["residual", "threshold", "nonlinear peak", "nonlinear RMS", "linear peak", "linear RMS",
         "nonlinear peak / threshold", "linear peak / threshold", "nonlinear / linear peak"],
        [[k, v["threshold"], v["nonlinear_peak"], v["nonlinear_rms"], v["linear_peak"],
          v["linear_rms"], v["nonlinear_peak_over_threshold"], v["linear_peak_over_threshold"],
          v["peak_ratio"]] for k, v in fl.items()],
        ["", "-", "-", "-", "-", "-", "-", "-", "-"],
        "Over the whole fault-free run" + (f" (first {n} samples)" if n < len(ff_nl) else "") + "."))
    res = [f"res_{k}" for k in fl]
    _overlay(page, "residual_floor", res, ff_nl, ff_li, {**s_nl, "fault_onset_time_s": None}, n,
             "Fault-free residual norms of the nonlinear aircraft and of the linear twin, with "
             "the thresholds (log scale)", "fault-free residual floor", thresholds=thr, log=True)


def _cmp_timeline(page: Page, s_nl: dict, s_li: dict, ts_nl: pd.DataFrame,
                  ts_li: pd.DataFrame) -> None:
    page.section("timeline", "Detection and isolation timelines")
    labels = sorted({str(v) for ts in (ts_nl, ts_li) for v in as_str(ts["isolated"]) if v})
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 2.2 + 0.35 * max(len(labels), 2)),
                                   sharex=True, gridspec_kw={"height_ratios": [1, max(len(labels), 2) / 2]})
    for lane, (mode, ts, s) in enumerate((("jsbsim", ts_nl, s_nl), ("linear", ts_li, s_li))):
        y = 1 - lane
        t = ts["time_s"].to_numpy(float)
        det = as_bool(ts["detected"]).to_numpy()
        st = _MODE_STYLE[mode]
        ax1.fill_between(t, y - 0.35, y + 0.35, where=det, color=st["color"], alpha=0.5,
                         step="post", lw=0)
        for key, marker, lab in (("first_detection_time_s", "v", "first detection"),
                                 ("isolated_time_s", "D", "isolated"),
                                 ("accommodated_time_s", "s", "accommodated")):
            if s.get(key) is not None:
                ax1.plot(s[key], y, marker, color="k", ms=6, label=lab if lane == 0 else None)
        if s.get("isolated_time_s") is not None:
            ax1.annotate(f" {s.get('isolated')}", (s["isolated_time_s"], y + 0.15), fontsize=7)
        iso = as_str(ts["isolated"]).to_numpy()
        on = iso != ""
        code = np.array([labels.index(v) for v in iso[on]], dtype=float)
        ax2.plot(t[on], code + (0.1 if lane == 0 else -0.1), "|", ms=12, mew=2.0,
                 color=st["color"], label=st["label"])
    events = [s.get(k) for s in (s_nl, s_li) for k in ("first_detection_time_s", "isolated_time_s",
                                                         "accommodated_time_s")]
    events = [e for e in events if e is not None]
    onset = s_nl.get("fault_onset_time_s")
    t_end = float(ts_nl["time_s"].iloc[-1])
    if onset is not None:
        # the decisions take fractions of a second: zoom on them, the whole run is in the overlays
        lo, hi = max(onset - 1.0, 0.0), min(max(events + [onset]) + 1.0, t_end)
        zoom = f"; zoom {format_cell(lo)} s to {format_cell(hi)} s"
    else:
        lo, hi, zoom = 0.0, t_end, ""
    for ax in (ax1, ax2):
        if onset is not None:
            ax.axvline(onset, color="0.4", ls="-.", lw=0.8)
        ax.set_xlim(lo, hi)
        ax.grid(alpha=0.3)
    ax1.set_yticks([1, 0], [_MODE_NAME["jsbsim"], _MODE_NAME["linear"]], fontsize=8)
    ax1.set_ylim(-0.6, 1.6)
    ax1.set_title(f"shaded: detected flag set; dash-dot: fault onset{zoom}", fontsize=8, loc="left")
    ax1.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax2.set_yticks(range(len(labels)), labels or [], fontsize=8)
    ax2.set_ylim(-0.6, max(len(labels), 1) - 0.4)
    ax2.set_ylabel("isolated fault [-]", fontsize=8)
    ax2.set_title("isolation decisions (the label at the steps the banks isolate)", fontsize=8,
                  loc="left")
    ax2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax2.set_xlabel("time [s]")
    fig.tight_layout()
    page.figure("timeline", fig, "Detection (shaded) and isolation decisions of both plants "
                "against time")


def compare_scenario(scenario, output: str | Path, *, figures: bool = True) -> Report:
    """Fly a JSBSim scenario and its linear twin, store both, and write their comparison.

    The only function of this module that flies: both modes with their fault-free twins
    (:func:`ftfc.experiment.runner.run_scenario`) into ``output/nonlinear`` and ``output/linear``
    (:func:`ftfc.experiment.results.write_run`), then :func:`compare_report` from those folders into
    ``output/report``.

    Parameters
    ----------
    scenario : Scenario or str or Path
        A JSBSim-mode scenario (or its file). Its linear twin is the scenario in linear mode at
        the same sample time: the B747 linearised at the same trim point, same seed, noise,
        manoeuvre and fault.
    output : str or Path
        Folder; its ``nonlinear``, ``linear`` and ``report`` sub-folders are (over)written.
    figures : bool
        Also write each run's own figures into its folder.

    Raises
    ------
    ReportError
        The scenario is not a JSBSim-mode scenario.
    """
    from ftfc.report.figures import write_run_folder as write_run
    from ftfc.experiment.runner import run_scenario
    from ftfc.experiment.scenarios import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if sc.mode != "jsbsim":
        raise ReportError(f"{sc.path}: compare needs a JSBSim-mode scenario (mode = \"jsbsim\"); "
                          f"this one is {sc.mode!r}, and its linear twin is made from it")
    if sc.section("model")["source"] != "jsbsim":
        raise ReportError(f"{sc.path}: compare needs model.source = \"jsbsim\" (the linear twin "
                          "flies the B747 linearised at the scenario's trim point)")
    out = Path(output)
    # Scenario.in_mode("linear") alone re-derives the sample time from the linear default
    # (0.01 s) when the file leaves dt_s out; the twin must keep JSBSim's 1/120 s (rate_divisor)
    linear = sc.with_overrides({"mode": "linear", "simulation.dt_s": sc.dt_s,
                                "simulation.rate_divisor": None})
    nl = run_scenario(sc, twin=True)
    write_run(nl, out / "nonlinear", figures=figures)
    li = run_scenario(linear, twin=True)
    write_run(li, out / "linear", figures=figures)
    return compare_report(out / "nonlinear", out / "linear", out / "report")


