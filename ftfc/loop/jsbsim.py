"""The closed loop against the nonlinear JSBSim B747.

The design (LQR, both UIO banks, thresholds) is made on the B747 linearised at the scenario's
flight condition (:func:`ftfc.experiment.runner.build_design`); here it flies the nonlinear composed
aircraft (:class:`ftfc.plant.jsbsim.plant.JsbsimPlant`) with real actuator dynamics, seeded
turbulence and seeded sensor noise. Controller and banks run on deviations from the trim point
every ``rate_divisor`` JSBSim steps (120 Hz by default). Per control sample the loop reads the
lateral state, the flight condition and the segment positions through bound JSBSim property
nodes into one buffer, makes one call of the compiled kernel (:func:`ftfc.loop.kernel.advance`:
sensors, sensor fault, LQR, allocation, healthy actuator replica, both banks, evaluation,
record), steps the supervisor (:class:`~ftfc.ftc.accommodation.Supervisor`, shared with the linear
core) only on the samples where a residual fires or a decision is under way, writes two
commands and steps JSBSim. The supervisor's gains drive the real actuator allocation
properties, its sensor selection the kernel's sensors.
"""

from __future__ import annotations

import math

import numpy as np

from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FaultSpec
from ftfc.experiment.scenarios import (DEG, Scenario, excitation_profile, manoeuvres, noise_std,
                                       reference_profile)
from ftfc.loop.linear import BatchResult, draw_noise, fault_arrays, RunSpec

__all__ = ["run_jsbsim_scenario", "fly_jsbsim", "KT_TO_FPS"]

KT_TO_FPS = 1.6878098571011957  # 1 kt in ft/s


def _plant(scenario: Scenario, design: ClosedLoopDesign):
    from ftfc.plant.jsbsim.aircraft import compose_aircraft
    from ftfc.experiment.runner import flight_condition
    from ftfc.plant.jsbsim.plant import JsbsimPlant, Turbulence

    n = design.layout.per_channel
    aircraft = compose_aircraft(
        segments_per_channel=dict(zip(design.layout.channels, n)),
        yaw_damper=scenario.section("model")["yaw_damper"], actuator_dynamics=True)
    t = scenario.section("turbulence")
    turb = Turbulence(t["kind"], t["severity"], t["windspeed_20ft_kt"] * KT_TO_FPS)
    return JsbsimPlant(aircraft, flight_condition(scenario), dt_s=1.0 / 120.0, seed=scenario.seed,
                       turbulence=turb, manoeuvres=manoeuvres(scenario))


def _inject(plant, fault: FaultSpec) -> None:
    kind = fault.kind
    if fault.target == "engine":
        plant.inject_engine_fault(fault.engine_index, kind)
    elif kind == "hardover":
        plant.inject_actuator_fault(fault.component, fault.segment, "hardover",
                                    -1.0 if fault.magnitude < 0 else 1.0)
    elif kind in ("loe", "bias"):
        plant.inject_actuator_fault(fault.component, fault.segment, kind, fault.magnitude)
    else:
        plant.inject_actuator_fault(fault.component, fault.segment, kind)


def fly_jsbsim(scenario: Scenario, design: ClosedLoopDesign, fault: FaultSpec | None,
               plant=None) -> tuple[BatchResult, dict[str, np.ndarray], str | None]:
    """Fly one run of the nonlinear closed loop.

    ``plant`` is a fresh :class:`~ftfc.plant.jsbsim.plant.JsbsimPlant` of this scenario and design
    (as :func:`_plant` makes it; default: made here), so that a benchmark can time the flight
    without the aircraft's loading and trim.

    Returns ``(batch, extra, diverged_reason)``: a one-run :class:`BatchResult` (recorded series
    included) as the linear simulation gives, the JSBSim-side series (altitude, airspeed, Mach,
    absolute bank angle), and why the run diverged (None if it did not).
    """
    model = design.model
    if model.state_names != ("beta", "p", "r", "phi") or model.input_names != ("aileron", "rudder"):
        raise ScenarioError(f"{scenario.path}: the JSBSim loop flies the lateral model "
                            "[beta, p, r, phi] x [aileron, rudder]")
    from ftfc.loop.kernel import (CODE_ALTITUDE, CODE_BANK, CODE_DECIDE, CODE_STEP_FAILED, IO_BETA,
                         IO_H, IO_OK, IO_SEG, KernelRun, advance)

    sim = scenario.section("simulation")
    div = int(sim["rate_divisor"])
    N, dt = scenario.n_steps, design.dt
    plant = plant if plant is not None else _plant(scenario, design)
    fdi_fault = fault if fault is not None and fault.target != "engine" else None
    s_faults, _ = fault_arrays([RunSpec(scenario.seed, fdi_fault)], model, design, dt, N)
    std = noise_std(scenario, model.output_names)
    noise = None
    if std is not None and np.any(std):
        draws = draw_noise([scenario.seed], N, 8)[:, 0, :]
        noise = draws * np.concatenate([std, std])  # primary, then redundant sensors
    ref = reference_profile(scenario)
    exc = excitation_profile(scenario, model.input_names)
    onset = N if fault is None else int(round(fault.onset_s / dt))
    act_fault = fault if fault is not None and fault.target in ("actuator", "engine") else None
    s_fault = None
    if fault is not None and fault.target == "sensor":
        s_fault = (model.index("output", fault.component), fault.kind, float(fault.magnitude),
                   s_faults.noise[:, 0] if s_faults.noise is not None else None)
    x_abs = [0.0] * 4
    plant.lateral_state(x_abs)
    x_trim = tuple(x_abs)
    h0 = min(plant.altitude_ft, plant.profile.lowest_altitude_ft)  # a descent is no loss
    max_bank = sim["max_bank_deg"] * DEG
    max_loss = sim["max_altitude_loss_ft"]
    run = KernelRun(design, N, x_trim, noise=noise, reference=ref, excitation=exc,
                    sensor_fault=s_fault, onset=onset,
                    limits=(max_bank, max_loss, h0, plant.aileron_rad, plant.rudder_rad))
    sup = run.supervisor
    layout = design.layout
    channels = layout.channels

    decisions: list[tuple[int, bool, int]] = []  # (k, detected, label) where the supervisor ran
    config_events: list[tuple[int, list[float], list[bool]]] = [
        (0, run.gains, sup.sensor_switched[0].tolist())]
    det_after = iso_after = iso_after_f = -1
    reason = None
    last = N
    # Per sample: read what JSBSim reached into io, one kernel call (finishes the last sample,
    # computes this one), the supervisor only when the kernel asks, two commands, the steps.
    io = run.io
    args = run.args
    getters = plant.hot_getters() + tuple(g for c in channels for g in plant.segment_getters(c))
    n_read = len(getters)  # io[IO_BETA:IO_SEG + S]: beta, p, r, phi, h, kcas, mach, ail, rud, segs
    cmd = IO_SEG + layout.n_segments
    set_ail, set_rud = plant.command_setters()
    step = plant.stepper()
    io[IO_BETA:IO_BETA + n_read] = [g() for g in getters]
    code = advance(*args)
    k = 0
    while True:
        if code == CODE_DECIDE:
            if run.decide(k):  # reconfigured: the new allocation drives the actuators from now
                g = np.asarray(run.gains)
                for i, c in enumerate(channels):
                    plant.set_allocation(c, g[layout.channel_of == i])
                config_events.append((k, run.gains, sup.sensor_switched[0].tolist()))
            decisions.append((k, run.detected, int(sup.label[0])))
            if k >= onset:
                if det_after < 0 and run.detected:
                    det_after = k
                if iso_after < 0 and run.isolated:
                    iso_after, iso_after_f = k, int(sup.label[0])
        set_ail(io[cmd])
        set_rud(io[cmd + 1])
        if k == onset and act_fault is not None:
            _inject(plant, act_fault)
        if div == 1:
            if not step():
                io[IO_OK] = 0.0
        else:
            for _ in range(div):
                if not step():
                    io[IO_OK] = 0.0
                    break
        io[IO_BETA:IO_BETA + n_read] = [g() for g in getters]
        k += 1
        code = advance(*args)
        if code >= CODE_STEP_FAILED:
            t = (k - 1) * dt
            phi = float(run.state("x_abs")[3])
            if code == CODE_STEP_FAILED:
                reason = plant.failure_reason or "JSBSim step failed"
            elif code == CODE_BANK:
                reason = (f"bank angle {math.degrees(phi):.1f} deg beyond the limit "
                          f"{sim['max_bank_deg']:.0f} deg at t = {t:.2f} s")
            elif code == CODE_ALTITUDE:
                reason = (f"altitude loss {h0 - io[IO_H]:.0f} ft beyond the limit {max_loss:.0f} ft "
                          f"at t = {t:.2f} s")
            else:
                reason = f"non-finite state at t = {t:.2f} s"
            last = k
            break
        if k >= N:
            break
    d = run.dims
    series, extra, track = _series(run.rec, list(run.columns().values()), N, last, d["no"],
                                   d["S"], d["q"], decisions, config_events, ref is not None)
    peak_before, peak_after = run.state("peak_before"), run.state("peak_after")
    batch = BatchResult(
        dt=dt, n_steps=N,
        first_detection_step=sup.first_detection_step.copy(),
        isolation_step=sup.isolation_step.copy(), isolated_fault=sup.isolated_fault.copy(),
        accommodation_step=sup.accommodation_step.copy(), failed_segment=sup.failed_segment.copy(),
        n_reconfigurations=sup.n_reconfigurations.copy(),
        diverged=np.array([reason is not None]), diverged_step=np.array([last if reason else -1]),
        onset_step=np.array([onset]), detected_after_onset_step=np.array([det_after]),
        isolated_after_onset_step=np.array([iso_after]),
        isolated_after_onset_fault=np.array([iso_after_f]),
        peak_before=peak_before[None, :].copy(), peak_after=peak_after[None, :].copy(),
        track_sq_cumsum=track, series=series,
    )
    extra["trim"] = np.array(x_trim)
    extra["steps_flown"] = np.array(last)
    return batch, extra, reason


def _series(rec: np.ndarray, cols: list[int], N: int, last: int, n_res: int, S: int, q: int,
            decisions: list, config_events: list, has_ref: bool):
    """The recorded series (as the linear simulation's, one run) from the per-sample rows."""
    parts = np.split(rec, np.cumsum(cols)[:-1], axis=1)
    (x, y_u, y_p, y_r, u, uk, norms, refc, seg, ueff, h, kcas, mach, phi, track,
     fired_bits) = parts
    series = {
        "x": x[:, None, :], "y_used": y_u[:, None, :], "y_primary": y_p[:, None, :],
        "y_redundant": y_r[:, None, :], "u_cmd": u[:, None, :], "u_eff": ueff[:, None, :],
        "segments": seg[:, None, :], "gains": np.zeros((N, 1, S)), "u_known": uk[:, None, :],
        "norms": norms[:, None, :], "fired": np.zeros((N, 1, n_res), dtype=bool),
        "detected": np.zeros((N, 1), dtype=bool), "label": np.full((N, 1), -1, dtype=np.int16),
        "sensor_switched": np.zeros((N, 1, 4), dtype=bool),
        "reference": (refc[:, None, :] if has_ref else np.zeros((N, 1, q))),
    }
    series = {k_: np.ascontiguousarray(v) for k_, v in series.items()}
    bits = fired_bits[:, 0].astype(np.int64)
    series["fired"][:, 0] = (bits[:, None] >> np.arange(n_res)) & 1 != 0
    for k, detected, label in decisions:
        series["detected"][k, 0] = detected
        series["label"][k, 0] = label
    for k, gains, switched in config_events:  # a configuration holds until the next one
        series["gains"][k:, 0] = gains
        series["sensor_switched"][k:, 0] = switched
    track = np.ascontiguousarray(track)
    extra = {"altitude_ft": np.full(N, np.nan), "kcas": np.full(N, np.nan),
             "mach": np.full(N, np.nan), "phi_abs_rad": np.full(N, np.nan)}
    extra["altitude_ft"][:last] = h[:last, 0]
    extra["kcas"][:last] = kcas[:last, 0]
    extra["mach"][:last] = mach[:last, 0]
    extra["phi_abs_rad"][:last] = phi[:last, 0]
    if last < N:
        track[last:] = track[last - 1]
        for v in series.values():
            v[last:] = 0
    return series, extra, track


def _concat(a: BatchResult, b: BatchResult) -> BatchResult:
    """Two one-run results as one two-run result (run 0 = a, run 1 = b)."""
    out = {}
    for name in ("first_detection_step", "isolation_step", "isolated_fault", "accommodation_step",
                 "failed_segment", "n_reconfigurations", "diverged", "diverged_step", "onset_step",
                 "detected_after_onset_step", "isolated_after_onset_step",
                 "isolated_after_onset_fault", "peak_before", "peak_after"):
        out[name] = np.concatenate([getattr(a, name), getattr(b, name)])
    out["track_sq_cumsum"] = np.concatenate([a.track_sq_cumsum, b.track_sq_cumsum], axis=1)
    out["series"] = {k: np.concatenate([a.series[k], b.series[k]], axis=1) for k in a.series}
    return BatchResult(dt=a.dt, n_steps=a.n_steps, **out)


def run_jsbsim_scenario(scenario: Scenario, *, twin: bool = True):
    """Fly a JSBSim-mode scenario (and its fault-free twin); a :class:`ftfc.experiment.runner.RunResult`."""
    import pandas as pd

    from ftfc.experiment.runner import RunResult, _add_deviation, cached_design, summarise_batch_run, timeseries_frame

    design, info = cached_design(scenario)
    fault = scenario.faults[0] if scenario.faults else None
    batch, extra, reason = fly_jsbsim(scenario, design, fault)
    twin_batch = twin_extra = None
    if fault is not None and twin:
        twin_batch, twin_extra, twin_reason = fly_jsbsim(scenario, design, None)
        merged = _concat(batch, twin_batch)
        summary = summarise_batch_run(scenario, design, merged, 0, 1)
    else:
        twin_reason = None
        summary = summarise_batch_run(scenario, design, batch, 0, None)
    summary["diverged_reason"] = reason
    if twin_reason:
        summary["twin_diverged_reason"] = twin_reason

    def frame(b: BatchResult, ex: dict) -> pd.DataFrame:
        ts = timeseries_frame(design, b.series, 0)
        ts["altitude_ft"] = ex["altitude_ft"]
        ts["kcas_kt"] = ex["kcas"]
        ts["mach"] = ex["mach"]
        ts["phi_abs_rad"] = ex["phi_abs_rad"]
        return ts

    ts = frame(batch, extra)
    twin_ts = frame(twin_batch, twin_extra) if twin_batch is not None else None
    if twin_ts is not None:
        _add_deviation(summary, design, ts, twin_ts)
    trim = design.model.trim
    summary["flight"] = dict(scenario.section("flight"))
    summary["trim"] = dict(trim)
    summary["linear_model"] = {
        "A": design.model.A.tolist(), "B": design.model.B.tolist(),
        "modes": design.model.lateral_modes(),
        "fglinearization_max_abs_dev_A": design.model.info.get("fglinearization_max_abs_dev_A"),
        "fglinearization_max_abs_dev_B": design.model.info.get("fglinearization_max_abs_dev_B"),
    }
    alt = extra["altitude_ft"][np.isfinite(extra["altitude_ft"])]
    spd = extra["kcas"][np.isfinite(extra["kcas"])]
    summary["flight_envelope_seen"] = {
        "altitude_min_ft": float(alt.min()) if alt.size else None,
        "altitude_max_ft": float(alt.max()) if alt.size else None,
        "kcas_min_kt": float(spd.min()) if spd.size else None,
        "kcas_max_kt": float(spd.max()) if spd.size else None,
        "bank_max_deg": float(np.nanmax(np.abs(extra["phi_abs_rad"])) / DEG),
    }
    summary["design"] = {"not_isolable": info["not_isolable"],
                         "observer_notes": {k: v["notes"] for bank in ("sensor_bank", "actuator_bank")
                                            for k, v in info[bank]["observers"].items()}}
    return RunResult(scenario, summary, ts, twin_ts, None, info)
