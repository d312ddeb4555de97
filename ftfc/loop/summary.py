"""A run's outcome as a JSON-ready summary and its series as a table, for both plants.

:func:`outcome_summary` turns run ``r`` of a :class:`~ftfc.loop.outcome.BatchResult` into the
decisions as steps *and* times, the residual peaks before and after the fault, the thresholds,
the divergence and the tracking error; its metrics come from the one definition,
:func:`ftfc.analysis.run_metrics.run_metrics`. :func:`timeseries_frame` is the recorded series as a
pandas table with units in every column name.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from ftfc.analysis.run_metrics import NO_COMPONENT, run_metrics
from ftfc.core.faults import FaultSpec
from ftfc.fdi.isolation import STEP_MARGIN
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.loop.outcome import BatchResult
from ftfc.loop.layout import AIR_DATA, AIR_UNITS, DIVERGED_REASONS

__all__ = ["outcome_summary", "accommodation_summary", "fault_dict", "timeseries_frame",
           "column_unit", "true_component"]


def _t(step: int | None, dt: float) -> float | None:
    return None if step is None or step < 0 else float(step * dt)


def _s(step: int) -> int | None:
    return None if step < 0 else int(step)


def _fault_name(component: str, sig) -> str | None:
    """The signature-table row of an isolated component (``sensor:<air-data sensor>`` for an
    air-data switch), None when nothing was isolated."""
    if not component:
        return None
    if component in AIR_DATA or component.endswith(" (redundant)"):
        return f"sensor:{component}"
    return next(f for f in sig.faults if f.split(":", 1)[1] == component)


def fault_dict(fault: FaultSpec | None, magnitude_unit: str = "") -> dict | None:
    """A fault as a JSON-ready dict (the magnitude in SI with its unit, as the scenario layer
    names it: :func:`ftfc.experiment.scenarios.magnitude_unit`), None when fault-free."""
    if fault is None:
        return None
    d = {"target": fault.target, "component": fault.component, "kind": fault.kind,
         "magnitude_si": fault.magnitude, "magnitude_unit": magnitude_unit,
         "onset_s": fault.onset_s, "name": fault.name}
    if fault.target == "actuator" or fault.redundant:
        d["segment"] = fault.segment + 1
    return d


def true_component(fault: FaultSpec | None) -> str:
    """The component the banks should name: the faulty sensor or channel; "none" for a
    fault-free run and for an engine failure (not a fault of a sensor or an actuator); a fault
    of a redundant sensor is ``"<name> (redundant)"`` (what the sensor-pair vote names)."""
    if fault is None or fault.target == "engine":
        return NO_COMPONENT
    return f"{fault.component} (redundant)" if fault.redundant else fault.component


def accommodation_summary(design: ClosedLoopDesign, batch: BatchResult, r: int,
                          twin_r: int | None, amplitude_rad: float | None) -> dict:
    """:func:`ftfc.analysis.accommodation.accommodation_quality` of run ``r`` of a batch.

    The tracking errors come from the running integral both drivers keep; bank angle,
    side-slip and surface positions from the recorded series, or, in a batch without its whole
    record (a campaign's linear chunks), bank angle and side-slip from the true outputs kept
    per sample (:attr:`BatchResult.light`) and no surfaces.
    """
    from ftfc.analysis.accommodation import accommodation_quality, tracking_error_from_integral

    dt, m = batch.dt, design.model
    s = batch.series
    y = s.get("x") if s else batch.light.get("y_true")
    names = m.state_names if s else m.output_names

    def col(name: str, run: int | None):
        return None if y is None or run is None or name not in names else y[:, run, names.index(name)]

    def end(run: int | None):
        return None if run is None or not batch.diverged[run] else int(batch.diverged_step[run])

    seg = design.layout.segment_names()
    return accommodation_quality(
        dt, int(batch.onset_step[r]), tracking_error_from_integral(batch.track_sq_cumsum[:, r], dt),
        None if twin_r is None else tracking_error_from_integral(batch.track_sq_cumsum[:, twin_r], dt),
        accommodation_step=int(batch.accommodation_step[r]), end_step=end(r), twin_end_step=end(twin_r),
        amplitude_rad=amplitude_rad or None, bank_rad=col("phi", r), twin_bank_rad=col("phi", twin_r),
        sideslip_rad=col("beta", r), twin_sideslip_rad=col("beta", twin_r),
        surfaces_rad={nm: s["segments"][:, r, i] for i, nm in enumerate(seg)} if s else None,
        surface_limits_rad=dict(zip(seg, design.layout.segment_limits().tolist())))


def _pair_step(design: ClosedLoopDesign, rec: np.ndarray) -> dict[str, dict[str, float | None]]:
    """The pair step test's statistic per sensor (the difference of the readings' smoothed
    squared innovations over the smaller; :func:`ftfc.fdi.isolation.pair_vote`): its largest
    absolute value while the pair agreed before the onset (the margin a false verdict would
    need) and its absolute value at the pair's first disagreement (None: the pair never
    disagreed), against ``STEP_MARGIN``."""
    names = design.model.output_names
    p = len(names)
    return {"peak_before_onset": {n: float(rec[i]) for i, n in enumerate(names)},
            "at_first_disagreement": {n: (float(rec[p + i]) if rec[p + i] >= 0.0 else None)
                                      for i, n in enumerate(names)},
            "margin": STEP_MARGIN}


def outcome_summary(design: ClosedLoopDesign, batch: BatchResult, r: int,
                    fault: FaultSpec | None, twin_r: int | None = None,
                    amplitude_rad: float | None = None, magnitude_unit: str = "") -> dict[str, Any]:
    """The summary of run ``r`` of a batch (``twin_r``: its fault-free twin in the same batch).

    A faulty run's tracking and accommodation are judged over a fixed window after the onset
    (:func:`accommodation_summary`; ``amplitude_rad``: the manoeuvre's amplitude the tracking
    errors are relative to). A fault-free run's tracking RMS runs from a (false)
    accommodation, or the start, to the end.
    """
    dt, N = batch.dt, batch.n_steps
    sig = design.signature
    fdi_fault = fault is not None and fault.target != "engine"
    onset = int(batch.onset_step[r]) if fault is not None else None
    comp = lambda i: "" if i < 0 else sig.faults[i].split(":", 1)[1]  # noqa: E731
    iso_first = int(batch.isolated_fault[r])
    iso_after = int(batch.isolated_after_onset_fault[r])
    truth = true_component(fault)
    # decisions of the banks' supervisor, and of the air-data pair monitor (a switch of an
    # air-data sensor is a detection and an isolation of that sensor)
    first_det = int(batch.first_detection_step[r])
    det_after = int(batch.detected_after_onset_step[r])
    iso_after_step = int(batch.isolated_after_onset_step[r])
    iso_after_comp = comp(iso_after)
    iso_first_step, iso_first_comp = int(batch.isolation_step[r]), comp(iso_first)
    acc_first = int(batch.accommodation_step[r])
    # the sensor-pair detector blamed the redundant sensor: the isolation names it, right only
    # for a fault of the redundant sensor (true_component)
    voted = int(batch.pair_vote[r]) if batch.pair_vote.size else -1
    if voted == 0:
        blamed = comp(int(batch.pair_vote_sensor[r]))
        mark = lambda c: f"{c} (redundant)" if c == blamed else c  # noqa: E731
        iso_after_comp, iso_first_comp = mark(iso_after_comp), mark(iso_first_comp)
    air_k = int(batch.air_switch_step[r]) if batch.air_switch_step.size else -1
    air_name = AIR_DATA[int(batch.air_switched[r])] if air_k >= 0 else None
    if air_k >= 0:
        earlier = lambda a, b: b if a < 0 or (0 <= b < a) else a  # noqa: E731
        first_det = earlier(first_det, air_k)
        if iso_first_step < 0 or air_k < iso_first_step:
            iso_first_step, iso_first_comp = air_k, air_name
        if onset is not None and air_k >= onset:
            det_after = earlier(det_after, air_k)
            if iso_after_step < 0 or air_k < iso_after_step:
                iso_after_step, iso_after_comp = air_k, air_name
        acc_first = earlier(acc_first, air_k + 1)
    metrics = run_metrics(
        dt, onset if fdi_fault else None, truth, first_det, det_after, iso_after_step,
        iso_after_comp, iso_first_comp, iso_first_step, acc_first)
    names = sig.residuals
    thr = design.evaluation.vector(names)
    acc_step = acc_first
    seg_names = design.layout.segment_names()
    failed = int(batch.failed_segment[r])
    unacc = int(batch.unaccommodated_fault[r])
    f = fault is not None
    summary: dict[str, Any] = {
        "dt_s": dt,
        "iterations": N,
        "duration_s": N * dt,
        "fault": fault_dict(fault, magnitude_unit),
        "fault_onset_step": onset,
        "fault_onset_time_s": _t(onset, dt),
        "first_detection_step": _s(first_det),
        "first_detection_time_s": _t(first_det, dt),
        "detected_step": _s(det_after) if f else None,
        "detected_time_s": _t(det_after, dt) if f else None,
        "isolated": (iso_after_comp if f else iso_first_comp) or None,
        "isolated_fault": _fault_name(iso_after_comp if f else iso_first_comp, sig),
        "isolated_step": _s(iso_after_step) if f else _s(iso_first_step),
        "isolated_time_s": _t(iso_after_step, dt) if f else _t(iso_first_step, dt),
        "isolation_correct": bool(metrics.isolation_correct),
        "sensor_pair_vote": {1: "primary", 0: "redundant"}.get(voted),
        "accommodated_step": _s(acc_step),
        "accommodated_time_s": _t(acc_step, dt),
        "accommodation": None if acc_step < 0 else (
            {"kind": "actuator gain redistribution", "failed_actuator": seg_names[failed]}
            if failed >= 0 else {"kind": "switch to the redundant sensor"}),
        "not_accommodated": (None if unacc < 0 else
                             f"{sig.faults[unacc]} isolated while no actuator of it was flagged "
                             "by its position monitor: none switched off"),
        "false_alarm": bool(metrics.false_alarm),
        "missed_detection": bool(metrics.missed_detection),
        "thresholds": {n: float(v) for n, v in zip(names, thr)},
        "residual_peak_before_fault": {n: float(v) for n, v in zip(names, batch.peak_before[r])},
        "residual_peak_after_fault": ({n: float(v) for n, v in zip(names, batch.peak_after[r])}
                                      if f else None),
        "diverged": bool(batch.diverged[r]),
        "diverged_reason": (f"{DIVERGED_REASONS.get(int(batch.diverged_code[r]), 'diverged')} at "
                            f"t = {(int(batch.diverged_step[r]) - 1) * dt:.2f} s"
                            if batch.diverged[r] else None),
        "metrics": metrics.as_dict(),
        **({"cusum_peak_before_fault": {n: float(v) for n, v in
                                        zip(names, batch.cusum_peak_before[r])}}
           if design.evaluation.cusum and batch.cusum_peak_before.size else {}),
        **({"sensor_pair_step": _pair_step(design, batch.pair_step[r])}
           if design.accommodation.sensor_pair_detection and batch.pair_step.size else {}),
        "air_data_switch": (None if air_k < 0 else
                            {"sensor": air_name, "step": air_k, "time_s": air_k * dt,
                             "why": "its primary and redundant readings disagreed"}),
    }
    if fault is not None:
        q = summary["accommodation_quality"] = accommodation_summary(design, batch, r, twin_r,
                                                                     amplitude_rad)
        summary["tracking"] = {
            "variable": ",".join(design.controller.reference_names) or "all outputs (deviation from 0)",
            "window_start_s": q["window_start_s"], "window_end_s": q["window_end_s"],
            "rms_rad": q["tracking_rms_rad"], "fault_free_rms_rad": q["fault_free_tracking_rms_rad"],
            "ratio_to_fault_free": q["tracking_ratio_to_fault_free"],
            "rms_over_amplitude": q["tracking_rms_over_amplitude"],
            "excess_rms_over_amplitude": q["tracking_excess_rms_over_amplitude"]}
        return summary
    start = acc_step if acc_step >= 0 else (onset if onset is not None else 0)
    start = min(start, N - 1)
    cs = batch.track_sq_cumsum[:, r]
    window = (N - start) * dt
    rms = math.sqrt(max(cs[-1] - (cs[start - 1] if start > 0 else 0.0), 0.0) / window)
    summary["tracking"] = {
        "variable": ",".join(design.controller.reference_names) or "all outputs (deviation from 0)",
        "window_start_s": start * dt,
        "rms_rad": rms,
    }
    if twin_r is not None:
        cst = batch.track_sq_cumsum[:, twin_r]
        rms_t = math.sqrt(max(cst[-1] - (cst[start - 1] if start > 0 else 0.0), 0.0) / window)
        summary["tracking"]["fault_free_rms_rad"] = rms_t
        summary["tracking"]["ratio_to_fault_free"] = rms / rms_t if rms_t > 0 else (
            1.0 if rms == 0 else math.inf)
    return summary


def column_unit(u: str) -> str:
    """A unit as a column-name suffix: ``rad/s`` -> ``rad_s``."""
    return u.replace("/", "_").replace("^", "")


def timeseries_frame(design: ClosedLoopDesign, series: dict[str, np.ndarray], r: int,
                     state_names=None, state_units=None) -> pd.DataFrame:
    """The recorded series of run ``r`` as a table, column names carrying units."""
    model = design.model
    state_names = state_names or model.state_names
    state_units = state_units or model.state_units
    N = series["x"].shape[0]
    dt = design.dt
    cols: dict[str, Any] = {"iteration": np.arange(N), "time_s": np.arange(N) * dt}
    for i, (n, u) in enumerate(zip(state_names, state_units)):
        cols[f"{n}_{column_unit(u)}"] = series["x"][:, r, i]
    for key, prefix in (("y_used", "y"), ("y_primary", "y_primary"), ("y_redundant", "y_redundant")):
        for i, (n, u) in enumerate(zip(model.output_names, model.output_units)):
            cols[f"{prefix}_{n}_{column_unit(u)}"] = series[key][:, r, i]
    for key, prefix in (("u_cmd", "u_cmd"), ("u_known", "u_known"), ("u_eff", "u_eff")):
        for i, (n, u) in enumerate(zip(model.input_names, model.input_units)):
            cols[f"{prefix}_{n}_{column_unit(u)}"] = series[key][:, r, i]
    for i, n in enumerate(design.layout.segment_names()):
        cols[f"actuator_{n}_rad"] = series["segments"][:, r, i]
        cols[f"gain_{n}"] = series["gains"][:, r, i]
    for i, n in enumerate(design.controller.reference_names):
        cols[f"ref_{n}_rad"] = series["reference"][:, r, i]
    for i, n in enumerate(design.signature.residuals):
        cols[f"res_{n}"] = series["norms"][:, r, i]
    for i, n in enumerate(design.signature.residuals):
        cols[f"fired_{n}"] = series["fired"][:, r, i]
    cols["detected"] = series["detected"][:, r]
    labels = np.array([""] + [f for f in design.signature.faults], dtype=object)
    cols["isolated"] = labels[series["label"][:, r].astype(int) + 1]
    for i, n in enumerate(model.output_names):
        cols[f"redundant_in_use_{n}"] = series["sensor_switched"][:, r, i]
    if "air_used" in series:
        for i, (n, u) in enumerate(zip(AIR_DATA, AIR_UNITS)):
            cols[f"{n}_used" + ("" if u == "-" else f"_{u}")] = series["air_used"][:, r, i]
    return pd.DataFrame(cols)
