"""From a scenario to a result: build the model, design, fly, summarise.

:func:`build_design` is the one place a scenario becomes a :class:`ClosedLoopDesign` (for both
modes); :func:`run_scenario` flies a scenario with its fault-free twin (same seed, noise,
turbulence and manoeuvre) and returns a :class:`RunResult` holding the time series and the
summary; :func:`run_linear_batch` flies many linear-mode scenarios that share a design as one
vectorised batch, for campaigns.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ftfc import __version__
from ftfc.core.settings import AccommodationSettings
from ftfc.core.actuators import SegmentLayout
from ftfc.ftc.closed_loop import ClosedLoopDesign, design_closed_loop
from ftfc.ftc.lqr import OutputFeedback, lqr_design, output_feedback, state_feedback
from ftfc.core.errors import ScenarioError
from ftfc.analysis.metrics import RunMetrics
from ftfc.core.models import PAPER_K_LQR, PAPER_U, LinearModel, paper_model
from ftfc.experiment.scenarios import (DEG, Scenario, excitation_profile, noise_std, reference_profile,
                                       tracked_outputs)
from ftfc.loop.linear import BatchResult, RunSpec, simulate_linear

__all__ = [
    "RunResult",
    "build_model",
    "build_design",
    "run_scenario",
    "run_linear_batch",
    "summarise_batch_run",
    "DEFAULT_LATERAL_Q",
    "DEFAULT_LATERAL_R",
]

#: Default LQR weights for a lateral model (Bryson's rule, 1 / largest acceptable value squared):
#: beta 2 deg, p 5 deg/s, r 2 deg/s, phi 3 deg (tracking error); aileron 10 deg, rudder 5 deg.
#: On the B747 at 20,000 ft / 300 KCAS a phi weight for 1 deg limit-cycles against the
#: (unmodelled) actuator lag and rate limits; 3 deg tracks a 15 deg doublet to about 2.5 deg RMS.
DEFAULT_LATERAL_Q = tuple(1.0 / (v * DEG) ** 2 for v in (2.0, 5.0, 2.0, 3.0))
DEFAULT_LATERAL_R = tuple(1.0 / (v * DEG) ** 2 for v in (10.0, 5.0))


@dataclass
class RunResult:
    """A flown scenario: its summary and time series (and those of its twins).

    Attributes
    ----------
    scenario : Scenario
    summary : dict
        JSON-ready; see the README for every key.
    timeseries : pandas.DataFrame
        One row per iteration.
    twin : pandas.DataFrame or None
        The fault-free twin's time series (None for a fault-free scenario).
    unaccommodated : pandas.DataFrame or None
        The same fault with accommodation off (linear mode), for the reconfiguration figure.
    design_info : dict
        The design's info records (banks, signature, controller).
    """

    scenario: Scenario
    summary: dict
    timeseries: pd.DataFrame
    twin: pd.DataFrame | None = None
    unaccommodated: pd.DataFrame | None = None
    design_info: dict = field(default_factory=dict)


# ---------------------------------------------------------------------------------------------
# model and design
# ---------------------------------------------------------------------------------------------
def flight_condition(scenario: Scenario):
    """The scenario's :class:`ftfc.plant.jsbsim.trim.FlightCondition`."""
    from ftfc.plant.jsbsim.trim import FlightCondition

    f = scenario.section("flight")
    return FlightCondition(f["altitude_ft"], f["kcas"], f["gamma_deg"])


@functools.lru_cache(maxsize=32)
def _jsbsim_model(altitude_ft: float, kcas: float, gamma_deg: float, yaw_damper: bool,
                  per_channel: int) -> LinearModel:
    from ftfc.plant.jsbsim.linearise import linearise_lateral
    from ftfc.plant.jsbsim.trim import FlightCondition

    return linearise_lateral(FlightCondition(altitude_ft, kcas, gamma_deg), yaw_damper=yaw_damper,
                             segments={"aileron": per_channel, "rudder": per_channel})


def build_model(scenario: Scenario) -> LinearModel:
    """The design model: the paper's (eq. 30), given matrices, or the B747 linearised."""
    m = scenario.section("model")
    if m["source"] == "paper":
        return paper_model()
    if m["source"] == "matrices":
        try:
            return LinearModel(m["A"], m["B"], m["C"], None, m["state_names"], m["input_names"],
                               m["output_names"], m["state_units"], m["input_units"],
                               name=f"{scenario.name}: given matrices")
        except Exception as exc:
            raise ScenarioError(f"{scenario.path}: [model] matrices: {exc}") from None
    f = scenario.section("flight")
    return _jsbsim_model(f["altitude_ft"], f["kcas"], f["gamma_deg"], m["yaw_damper"],
                         scenario.section("actuators")["per_channel"])


def build_layout(scenario: Scenario, model: LinearModel) -> SegmentLayout:
    """The actuators of each channel: from the aircraft manifest (B747) or the scenario."""
    a = scenario.section("actuators")
    n = a["per_channel"]
    m = model.n_inputs
    if scenario.section("model")["source"] == "jsbsim":
        from ftfc.plant.jsbsim.aircraft import manifest

        ch = manifest()["channels"]
        names = model.input_names
        lag = [1.0 / ch[c]["lag_rad_s"] for c in names]
        rate = [ch[c]["rate_limit_deg_s"] * DEG for c in names]
        limit = [ch[c]["limit_rad"] for c in names]
    else:
        lag = [0.0] * m
        rate = [math.inf] * m
        limit = [math.inf] * m
    if a["lag_s"] is not None:
        lag = a["lag_s"]
    if a["rate_limit_deg_s"] is not None:
        rate = [v * DEG for v in a["rate_limit_deg_s"]]
    if a["limit_deg"] is not None:
        limit = [v * DEG for v in a["limit_deg"]]
    return SegmentLayout.uniform(model.input_names, n, list(lag), list(rate), list(limit))


def build_controller(scenario: Scenario, model: LinearModel) -> OutputFeedback:
    """The controller ``u = u0 + G r - K y`` the scenario asks for: paper eq. (31) or LQR (state
    gains flown on the outputs), or a given output gain K (inputs x outputs). The tracked and
    held variables are outputs; tracking ``phi`` alone holds ``beta`` at zero (a coordinated
    turn) unless ``held_zero`` says otherwise."""
    c = scenario.section("controller")
    tracked = tracked_outputs(scenario)
    held = tuple(c["held_zero"]) if c["held_zero"] is not None else (
        ("beta",) if "phi" in tracked and "beta" not in tracked and "beta" in model.output_names
        else ())
    u0 = c["u0"]
    try:
        if c["gain"] == "paper":
            return state_feedback(model, PAPER_K_LQR, PAPER_U if u0 is None else u0, tracked, held,
                                  source="paper eq. (31), as printed")
        if c["gain"] == "given":
            return output_feedback(model, np.asarray(c["K"], dtype=float), u0, tracked, held)
        Q = c["Q"] if c["Q"] is not None else (DEFAULT_LATERAL_Q if model.n_states == 4 else [1.0] * model.n_states)
        R = c["R"] if c["R"] is not None else (DEFAULT_LATERAL_R if model.n_inputs == 2 else [1.0] * model.n_inputs)
        return lqr_design(model, Q, R, u0, tracked, held)
    except Exception as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"{scenario.path}: [controller] {exc}") from None


def unknown_input_matrix(scenario: Scenario, model: LinearModel) -> np.ndarray | None:
    """E of the banks: none, a side gust (``A[:, beta]``: a gust acts like side-slip), or given."""
    o = scenario.section("observers")
    if o["unknown_input"] == "none":
        return None
    if o["unknown_input"] == "gust":
        return model.A[:, [model.index("state", "beta")]]
    return np.asarray(o["E"], dtype=float)


def thresholds(scenario: Scenario) -> dict[str, float]:
    """The thresholds: given in the scenario, or read from its thresholds file."""
    ev = scenario.section("evaluation")
    out: dict[str, float] = {}
    if ev["thresholds_file"] is not None:
        from ftfc.analysis.calibration import Thresholds

        path = scenario.thresholds_path()
        if not path.exists():
            raise ScenarioError(
                f"{scenario.path}: thresholds file {path} does not exist; make it with "
                f"`ftfc calibrate {scenario.path} --runs N` (at this flight condition)")
        out.update(Thresholds.load(path).values)
    out.update(ev["thresholds"] or {})
    return out


_DESIGN_CACHE: dict[str, tuple[ClosedLoopDesign, dict]] = {}


def design_key(scenario: Scenario) -> str:
    """What a scenario's design depends on, as a hash: the scenario without its faults and seed
    plus the bytes of its thresholds file (runs that differ only in fault and seed share it)."""
    import hashlib
    import json

    raw = {k: v for k, v in scenario.raw.items() if k != "faults"}
    raw["simulation"] = {k: v for k, v in raw["simulation"].items() if k != "seed"}
    h = hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode())
    path = scenario.thresholds_path()
    if path is not None and path.exists():
        h.update(path.read_bytes())
    return h.hexdigest()


def cached_design(scenario: Scenario) -> tuple[ClosedLoopDesign, dict]:
    """:func:`build_design`, memoised on :func:`design_key`: per process, and for a design on
    the linearised B747 on disk as well (:mod:`ftfc.experiment.cache`: such a design costs a trim,
    a linearisation, two bank designs and the import of the design tools)."""
    from ftfc.experiment import cache

    key = design_key(scenario)
    if key not in _DESIGN_CACHE:
        on_disk = scenario.section("model")["source"] == "jsbsim"  # a JSBSim design
        made = cache.load(key) if on_disk else None
        if made is None:
            made = build_design(scenario)
            if on_disk:
                cache.store(key, made)
        remember_design(key, made)
    return _DESIGN_CACHE[key]


def remember_design(key: str, design: tuple[ClosedLoopDesign, dict]) -> None:
    """Put a design made elsewhere (e.g. by a campaign's parent process) in this process's
    cache (at most 16 kept, oldest out first)."""
    if key not in _DESIGN_CACHE and len(_DESIGN_CACHE) >= 16:
        _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
    _DESIGN_CACHE[key] = design


def _sensor_monitor_threshold(scenario: Scenario, model: LinearModel) -> tuple[float, ...] | None:
    """``[accommodation] sensor_monitor_sigma`` x each sensor's noise standard deviation [output
    units], or None when the comparison is off (sigma 0)."""
    sigma = scenario.section("accommodation")["sensor_monitor_sigma"]
    if sigma < 0:
        raise ScenarioError(f"{scenario.path}: accommodation.sensor_monitor_sigma must be >= 0")
    if sigma == 0:
        return None
    std = noise_std(scenario, model.output_names)
    std = np.zeros(model.n_outputs) if std is None else std
    return tuple(float(sigma * v) for v in std)


def build_design(scenario: Scenario, model: LinearModel | None = None,
                 threshold_values: dict[str, float] | None = None) -> tuple[ClosedLoopDesign, dict]:
    """Design the scenario's closed loop (controller, both banks, signature, settings)."""
    model = model or build_model(scenario)
    ctrl = build_controller(scenario, model)
    ev = scenario.section("evaluation")
    acc = scenario.section("accommodation")
    poles = scenario.section("observers")["poles"]
    try:
        return design_closed_loop(
            model, ctrl, poles, threshold_values if threshold_values is not None else thresholds(scenario),
            build_layout(scenario, model), scenario.dt_s, unknown_input_matrix(scenario, model),
            {"persistence": ev["persistence"], "filter_tau_s": ev["filter_tau_s"],
             "isolation_persistence": ev["isolation_persistence"],
             "isolation_rule": ev["isolation_rule"],
             "isolation_window_s": ev["isolation_window_s"]},
            AccommodationSettings(acc["enabled"], acc["settle_s"], acc["monitor_tau_s"],
                                  acc["monitor_threshold_deg"] * DEG,
                                  _sensor_monitor_threshold(scenario, model)),
        )
    except ScenarioError as exc:
        raise ScenarioError(f"{scenario.path}: {exc}") from None


# ---------------------------------------------------------------------------------------------
# summaries
# ---------------------------------------------------------------------------------------------
def _t(step: int, dt: float) -> float | None:
    return None if step is None or step < 0 else float(step * dt)


def _s(step: int) -> int | None:
    return None if step < 0 else int(step)


def fault_dict(scenario: Scenario) -> dict | None:
    """The scenario's (first) fault as a JSON-ready dict, None when fault-free."""
    if not scenario.faults:
        return None
    f = scenario.faults[0]
    return {"target": f.target, "component": f.component, "kind": f.kind,
            "magnitude": f.magnitude, "segment": f.segment + 1, "onset_s": f.onset_s,
            "name": f.name}


def run_metrics_from_steps(dt: float, n_steps: int, onset_step: int | None, true_component: str,
                           first_detection_step: int, detected_after_onset_step: int,
                           isolated_after_onset_step: int, isolated_after_onset: str,
                           first_isolated: str, first_isolation_step: int,
                           accommodation_step: int) -> RunMetrics:
    """:class:`ftfc.analysis.metrics.RunMetrics` from decision steps (same definitions as
    :func:`ftfc.analysis.metrics.summarise_decisions`, which works on whole time series; a test checks
    that the two agree)."""
    nan = float("nan")
    t = lambda s: nan if s is None or s < 0 else s * dt  # noqa: E731
    faulty = onset_step is not None
    if faulty:
        fa = 0 <= first_detection_step < onset_step
        det = detected_after_onset_step >= 0
        iso_comp, iso_step = (isolated_after_onset, isolated_after_onset_step) if \
            isolated_after_onset_step >= 0 else ("", -1)
    else:
        fa = first_detection_step >= 0
        det = False
        iso_comp = first_isolated
        iso_step = first_isolation_step
    return RunMetrics(
        first_detection_time_s=t(first_detection_step),
        detected=bool(det),
        detected_time_s=t(detected_after_onset_step) if faulty else nan,
        detection_delay_s=(detected_after_onset_step - onset_step) * dt if faulty and det else nan,
        isolated_component=iso_comp,
        isolated_time_s=t(iso_step),
        isolation_delay_s=(iso_step - onset_step) * dt if faulty and iso_step >= 0 else nan,
        isolation_correct=(iso_comp == true_component) if faulty else iso_comp == "",
        false_alarm=bool(fa),
        false_alarm_time_s=t(first_detection_step) if fa else nan,
        missed_detection=bool(faulty and not det),
        accommodated_time_s=t(accommodation_step),
    )


def summarise_batch_run(scenario: Scenario, design: ClosedLoopDesign, batch: BatchResult, r: int,
                        twin_r: int | None = None) -> dict:
    """The summary of run ``r`` of a batch (``twin_r``: its fault-free twin in the same batch)."""
    dt, N = batch.dt, batch.n_steps
    sig = design.signature
    f = scenario.faults[0] if scenario.faults else None
    onset = int(batch.onset_step[r]) if f else None
    comp = lambda i: "" if i < 0 else sig.faults[i].split(":", 1)[1]  # noqa: E731
    iso_first = int(batch.isolated_fault[r])
    iso_after = int(batch.isolated_after_onset_fault[r])
    metrics = run_metrics_from_steps(
        dt, N, onset, f.component if f else "none", int(batch.first_detection_step[r]),
        int(batch.detected_after_onset_step[r]), int(batch.isolated_after_onset_step[r]),
        comp(iso_after), comp(iso_first), int(batch.isolation_step[r]),
        int(batch.accommodation_step[r]))
    names = sig.residuals
    thr = design.evaluation.vector(names)
    acc_step = int(batch.accommodation_step[r])
    seg_names = design.layout.segment_names()
    failed = int(batch.failed_segment[r])
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "scenario_path": scenario.path,
        "scenario_hash": scenario.digest(),
        "ftfc_version": __version__,
        "mode": scenario.mode,
        "seed": scenario.seed,
        "dt_s": dt,
        "iterations": N,
        "duration_s": N * dt,
        "fault": fault_dict(scenario),
        "fault_onset_step": onset,
        "fault_onset_time_s": _t(onset, dt) if f else None,
        "first_detection_step": _s(int(batch.first_detection_step[r])),
        "first_detection_time_s": _t(int(batch.first_detection_step[r]), dt),
        "detected_step": _s(int(batch.detected_after_onset_step[r])) if f else None,
        "detected_time_s": _t(int(batch.detected_after_onset_step[r]), dt) if f else None,
        "isolated": (comp(iso_after) if f else comp(iso_first)) or None,
        "isolated_fault": (sig.faults[iso_after] if f and iso_after >= 0 else
                           (sig.faults[iso_first] if not f and iso_first >= 0 else None)),
        "isolated_step": _s(int(batch.isolated_after_onset_step[r])) if f else _s(int(batch.isolation_step[r])),
        "isolated_time_s": (_t(int(batch.isolated_after_onset_step[r]), dt) if f
                            else _t(int(batch.isolation_step[r]), dt)),
        "isolation_correct": bool(metrics.isolation_correct),
        "accommodated_step": _s(acc_step),
        "accommodated_time_s": _t(acc_step, dt),
        "accommodation": None if acc_step < 0 else (
            {"kind": "actuator gain redistribution", "failed_actuator": seg_names[failed]}
            if failed >= 0 else {"kind": "switch to the redundant sensor"}),
        "false_alarm": bool(metrics.false_alarm),
        "missed_detection": bool(metrics.missed_detection),
        "thresholds": {n: float(v) for n, v in zip(names, thr)},
        "residual_peak_before_fault": {n: float(v) for n, v in zip(names, batch.peak_before[r])},
        "residual_peak_after_fault": ({n: float(v) for n, v in zip(names, batch.peak_after[r])}
                                      if f else None),
        "diverged": bool(batch.diverged[r]),
        "diverged_reason": (f"state left the linear range (|x| > limit) at step {int(batch.diverged_step[r])}"
                            if batch.diverged[r] else None),
        "metrics": metrics.as_dict(),
    }
    # Accommodation quality over a fixed window after the onset (ftfc.analysis.accommodation)
    q = summary["accommodation_quality"] = _accommodation_quality(scenario, design, batch, r, twin_r)
    if q is not None:
        summary["tracking"] = {
            "variable": ",".join(design.controller.reference_names) or "all outputs (deviation from 0)",
            "window_start_s": q["window_start_s"], "window_end_s": q["window_end_s"],
            "rms_rad": q["tracking_rms_rad"], "fault_free_rms_rad": q["fault_free_tracking_rms_rad"],
            "ratio_to_fault_free": q["tracking_ratio_to_fault_free"],
            "rms_over_amplitude": q["tracking_rms_over_amplitude"],
            "excess_rms_over_amplitude": q["tracking_excess_rms_over_amplitude"]}
        return summary
    # Fault-free: tracking error (of the tracked reference, or of all outputs when nothing is
    # tracked) from a (false) accommodation, or the start, to the end.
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


def _accommodation_quality(scenario: Scenario, design: ClosedLoopDesign, batch: BatchResult,
                           r: int, twin_r: int | None) -> dict | None:
    """:func:`ftfc.analysis.accommodation.accommodation_quality` of run ``r`` of a batch.

    The tracking errors come from the running integral both loops keep; bank angle, side-slip
    and surface positions from the recorded series (absent, so None, in unrecorded batches such
    as a campaign's linear chunks). The amplitude is the largest ``amplitude_deg`` of the
    scenario's ``[[reference]]`` entries.
    """
    from ftfc.analysis.accommodation import accommodation_quality, tracking_error_from_integral

    if not scenario.faults:
        return None
    dt, s, m = batch.dt, batch.series, design.model

    def col(key: str, name: str, run: int | None):
        names = m.state_names
        return None if not s or run is None or name not in names else s[key][:, run, names.index(name)]

    def end(run: int | None):
        return None if run is None or not batch.diverged[run] else int(batch.diverged_step[run])

    amp = max((abs(x["amplitude_deg"]) for x in scenario.raw["reference"] or []), default=0.0) * DEG
    seg = design.layout.segment_names()
    return accommodation_quality(
        dt, int(batch.onset_step[r]), tracking_error_from_integral(batch.track_sq_cumsum[:, r], dt),
        None if twin_r is None else tracking_error_from_integral(batch.track_sq_cumsum[:, twin_r], dt),
        accommodation_step=int(batch.accommodation_step[r]), end_step=end(r), twin_end_step=end(twin_r),
        amplitude_rad=amp or None, bank_rad=col("x", "phi", r), twin_bank_rad=col("x", "phi", twin_r),
        sideslip_rad=col("x", "beta", r), twin_sideslip_rad=col("x", "beta", twin_r),
        surfaces_rad={nm: s["segments"][:, r, i] for i, nm in enumerate(seg)} if s else None,
        surface_limits_rad=dict(zip(seg, design.layout.segment_limits().tolist())))


# ---------------------------------------------------------------------------------------------
# time series
# ---------------------------------------------------------------------------------------------
def _unit(u: str) -> str:
    return u.replace("/", "_").replace("^", "")


def timeseries_frame(design: ClosedLoopDesign, series: dict[str, np.ndarray], r: int,
                     model: LinearModel | None = None) -> pd.DataFrame:
    """The recorded series of run ``r`` as a table, column names carrying units."""
    model = model or design.model
    N = series["x"].shape[0]
    dt = design.dt
    cols: dict[str, Any] = {"iteration": np.arange(N), "time_s": np.arange(N) * dt}
    for i, (n, u) in enumerate(zip(model.state_names, model.state_units)):
        cols[f"{n}_{_unit(u)}"] = series["x"][:, r, i]
    for key, prefix in (("y_used", "y"), ("y_primary", "y_primary"), ("y_redundant", "y_redundant")):
        for i, (n, u) in enumerate(zip(model.output_names, model.output_units)):
            cols[f"{prefix}_{n}_{_unit(u)}"] = series[key][:, r, i]
    for key, prefix in (("u_cmd", "u_cmd"), ("u_known", "u_known"), ("u_eff", "u_eff")):
        for i, (n, u) in enumerate(zip(model.input_names, model.input_units)):
            cols[f"{prefix}_{n}_{_unit(u)}"] = series[key][:, r, i]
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
    return pd.DataFrame(cols)


# ---------------------------------------------------------------------------------------------
# running
# ---------------------------------------------------------------------------------------------
def run_scenario(scenario: Scenario, *, twin: bool = True) -> RunResult:
    """Fly a scenario (with its fault-free twin) and summarise it.

    Linear mode flies the design model (the paper's, the given matrices, or the B747 linearised
    at the flight condition); JSBSim mode flies the nonlinear B747 (:mod:`ftfc.loop.jsbsim`).
    """
    if scenario.mode == "jsbsim":
        from ftfc.loop.jsbsim import run_jsbsim_scenario

        return run_jsbsim_scenario(scenario, twin=twin)
    design, info = cached_design(scenario)
    model = design.model
    has_fault = bool(scenario.faults)
    specs = [RunSpec(scenario.seed, scenario.faults[0] if has_fault else None)]
    if has_fault and twin:
        specs.append(RunSpec(scenario.seed, None))
    kw = dict(reference=reference_profile(scenario), noise_std=noise_std(scenario, model.output_names),
              excitation=excitation_profile(scenario, model.input_names))
    batch = simulate_linear(design, specs, scenario.n_steps, **kw)
    summary = summarise_batch_run(scenario, design, batch, 0, 1 if len(specs) > 1 else None)
    ts = timeseries_frame(design, batch.series, 0)
    twin_ts = timeseries_frame(design, batch.series, 1) if len(specs) > 1 else None
    unacc = None
    if has_fault and design.accommodation.enabled:
        off = dataclasses.replace(design, accommodation=dataclasses.replace(design.accommodation, enabled=False))
        b2 = simulate_linear(off, specs[:1], scenario.n_steps, **kw)
        unacc = timeseries_frame(off, b2.series, 0)
    if twin_ts is not None:
        _add_deviation(summary, design, ts, twin_ts)
    summary["design"] = {"not_isolable": info["not_isolable"],
                         "observer_notes": {k: v["notes"] for bank in ("sensor_bank", "actuator_bank")
                                            for k, v in info[bank]["observers"].items()}}
    return RunResult(scenario, summary, ts, twin_ts, unacc, info)


def _add_deviation(summary: dict, design: ClosedLoopDesign, ts: pd.DataFrame, twin: pd.DataFrame) -> None:
    """Largest output deviation from the fault-free twin over the last 20 % of the run."""
    m = design.model
    n = len(ts)
    tail = slice(int(0.8 * n), n)
    dev = {}
    for name, unit in zip(m.state_names, m.state_units):
        col = f"{name}_{_unit(unit)}"
        dev[f"{name}_{_unit(unit)}"] = float(np.max(np.abs(ts[col].values[tail] - twin[col].values[tail])))
    summary["deviation_from_fault_free_last_20pct"] = dev


def run_linear_batch(scenarios: Sequence[Scenario], design: ClosedLoopDesign | None = None,
                     twins: bool = False) -> list[dict]:
    """Fly linear-mode scenarios that differ only in seed and fault, as one vectorised batch.

    Returns one summary per scenario (no time series). With ``twins`` every faulty run also
    flies its fault-free twin in the batch, for the tracking ratio.
    """
    if not scenarios:
        return []
    base = scenarios[0]
    if any(s.mode != "linear" for s in scenarios):
        raise ScenarioError("run_linear_batch flies linear-mode scenarios only")
    design = design or build_design(base)[0]
    ref = base.without_faults().with_seed(0).digest()
    for s in scenarios[1:]:
        if s.without_faults().with_seed(0).digest() != ref:
            raise ScenarioError(f"{s.path}: a batch shares everything but seed and fault")
    specs = [RunSpec(s.seed, s.faults[0] if s.faults else None) for s in scenarios]
    twin_of: list[int | None] = [None] * len(scenarios)
    if twins:
        for i, s in enumerate(scenarios):
            if s.faults:
                twin_of[i] = len(specs)
                specs.append(RunSpec(s.seed, None))
    batch = simulate_linear(design, specs, base.n_steps, reference=reference_profile(base),
                            noise_std=noise_std(base, design.model.output_names),
                            excitation=excitation_profile(base, design.model.input_names),
                            record=False)
    return [summarise_batch_run(s, design, batch, i, twin_of[i]) for i, s in enumerate(scenarios)]
