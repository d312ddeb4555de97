"""The one per-sample step (ftfc.loop.step) and its two drivers.

* The drivers: the batch driver (many runs, the linear plant inside compiled code) and a run
  driven one sample at a time from Python through ``advance`` / ``decide_sample`` (exactly how
  the JSBSim driver drives it) give the same record bit for bit, for every sensor and actuator
  fault kind, noise, references, excitation, windows and reconfigurations: one step, two
  drivers, nothing to drift apart.
* Properties of the step: the observers start consistent with the first measurements (the
  residual of the first sample is zero, not the sensor noise: the calibration artefact of issue
  13), the healthy replica is JSBSim's actuator form, and a run stops at the same divergence
  limits in both plants (issue 12, defect 3).
"""

from pathlib import Path

import numpy as np
import pytest

from ftfc.core.faults import FaultSpec
from ftfc.core.models import zoh
from ftfc.experiment.build import build_design, run_limits
from ftfc.experiment.scenarios import DEG, load_scenario
from ftfc.loop.batch import simulate_linear
from ftfc.loop.outcome import FAULT_NOISE_SEED_OFFSET, RunSpec, draw_noise
from ftfc.ftc.accommodation import (SV_ACCOMMODATION_STEP, SV_FAILED_SEGMENT, SV_FIRST_DETECTION,
                                    SV_ISOLATED_FAULT, SV_ISOLATION_STEP, SV_N_RECONF,
                                    SV_UNACCOMMODATED)
from ftfc.loop.step import (CODE_BANK, CODE_DECIDE, CODE_OK, F_SEG, I_CR, NO_AXES, NO_GRID, O_F,
                            RunLimits, StepSpec, advance,
                            decide_sample, field, pack, set_run)
from ftfc.plant.actuators import ACTUATOR_FAULT_CODES, ActuatorModel, actuator_fault, actuator_step
from ftfc.plant.linear import plant_outputs, plant_update

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {  # the B747 scenarios' evaluation on the paper's model: filter, persistence, window,
    # directional rule, both monitors (the paper's own settings are the other case)
    "evaluation.filter_tau_s": 0.05, "evaluation.persistence": 3,
    "evaluation.isolation_window_s": 0.2, "evaluation.isolation_rule": "directional",
    "accommodation.sensor_monitor_sigma": 4.0,
    "sensors.noise_std_deg": {"beta": 0.1, "p": 0.03, "r": 0.03, "phi": 0.05},
    "actuators.lag_s": [0.05, 0.05], "actuators.rate_limit_deg_s": [40.0, 40.0],
    "actuators.limit_deg": [20.0, 20.0],
}


def _python_driver(design, spec: RunSpec, n_steps: int, std, excitation):
    """The linear plant flown one sample at a time from Python through advance/decide_sample,
    as the JSBSim driver flies JSBSim: the test's own plant (zoh, actuators with the fault)."""
    model = design.model
    p, m, n = model.n_outputs, model.n_inputs, model.n_states
    layout = design.layout
    S = layout.n_segments
    noisy = std is not None and bool(np.any(std))
    buf, ip = pack(design, StepSpec(n_steps, np.zeros(p), np.zeros(m),
                                    run_limits_for(design), noisy=noisy,
                                    has_excitation=excitation is not None))
    f = spec.fault
    onset = n_steps if f is None else int(round(f.onset_s / design.dt))
    s_fault = None if f is None or f.target != "sensor" else (
        model.index("output", f.component), f.kind, f.magnitude)
    set_run(buf, ip, onset, s_fault)
    q = len(design.controller.reference_names)
    c = 2 * p + 6  # sensor noise, air-data sensor noise, then reference and excitation
    inputs = np.zeros((n_steps, c + q + m + 1))
    if noisy:
        inputs[:, :2 * p] = draw_noise([spec.seed], n_steps, 2 * p)[:, 0, :] * np.concatenate([std, std])
    if excitation is not None:
        inputs[:, c + q:c + q + m] = excitation
    if s_fault is not None and f.kind == "noise":
        inputs[:, -1] = draw_noise([spec.seed + FAULT_NOISE_SEED_OFFSET], n_steps, 1)[:, 0, 0]
    record = np.zeros((n_steps + 1, int(ip[I_CR])))
    Ad, Bd = zoh(model.A, model.B, design.dt)
    act = ActuatorModel.from_layout(layout, design.dt)
    co = np.concatenate([act.ca, act.cb, act.has_lag, act.max_step, act.limit])
    st = np.zeros(4 * S + 1)
    a = (0, -1, 0.0, 0.0, n_steps)
    if f is not None and f.target == "actuator":
        s = layout.flat_index(model.index("input", f.component), f.segment)
        a = (ACTUATOR_FAULT_CODES[f.kind], s, f.magnitude,
             (-1.0 if f.magnitude < 0 else 1.0) * layout.segment_limits()[s], onset)
    x = np.zeros(2 * n)  # the state and scratch
    inp = field(buf, ip, "inp")
    ch = layout.channel_of
    out = st[3 * S:4 * S]
    for k in range(n_steps + 1):
        plant_outputs(model.C, x, 0, buf, int(ip[O_F]) + 1)
        inp[1 + p + 3:1 + p + 3 + m] = 0.0
        for i in range(S):  # in segment order, as the batch driver adds them
            inp[1 + p + 3 + ch[i]] += out[i]
        inp[1 + p + 3 + m:] = out
        code = advance(k, buf, ip, inputs, record, NO_GRID, NO_AXES)
        if code == CODE_DECIDE:
            decide_sample(k, buf, ip, inputs, record)
        elif code != CODE_OK or k == n_steps:
            break
        actuator_step(buf, int(ip[O_F + F_SEG]), st, 0, co, 0, S, act.ideal, act.rate_limited)
        actuator_fault(k, a[4], a[0], a[1], a[2], a[3], st, 3 * S, 4 * S)
        plant_update(Ad, Bd, x, 0, n, st, 3 * S, ch.astype(np.int64), 0, S)
    return buf, ip, record[:n_steps]


def run_limits_for(design):
    return RunLimits(state_limit=1e3)


@pytest.mark.parametrize("settings", [{}, SETTINGS], ids=["paper", "b747-like"])
@pytest.mark.parametrize("fault", [
    None,
    FaultSpec("sensor", "beta", "bias", 3.0, 0.1),
    FaultSpec("sensor", "p", "drift", 3.0, 0.05),
    FaultSpec("sensor", "r", "stuck", 3.0),
    FaultSpec("sensor", "phi", "noise", 3.0, 0.05),
    FaultSpec("actuator", "aileron", "float", 3.0, 0.0, 1),
    FaultSpec("actuator", "rudder", "stuck", 3.0),
    FaultSpec("actuator", "aileron", "loe", 3.0, 0.3),
    FaultSpec("actuator", "rudder", "bias", 3.0, 0.05),
    FaultSpec("actuator", "aileron", "hardover", 3.0, -1.0),
], ids=lambda f: "none" if f is None else f"{f.component}-{f.kind}")
def test_both_drivers_give_the_same_record(settings, fault):
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").without_faults().with_overrides(settings)
    design, _ = build_design(sc)
    if fault is not None and fault.kind == "hardover" and not settings:
        pytest.skip("the paper's actuators have no stop: a hard-over diverges at once")
    N = 600
    std = None
    if settings:
        std = np.radians([0.1, 0.03, 0.03, 0.05])
    excitation = np.zeros((N, 2))
    excitation[100:150, 0] = 0.05  # an aileron pulse: something for the observers to follow
    spec = RunSpec(7, fault)
    batch = simulate_linear(design, [spec], N, noise_std=std, excitation=excitation,
                            limits=run_limits_for(design))
    buf, ip, rec = _python_driver(design, spec, N, std, excitation)
    a = np.swapaxes(batch.series["norms"], 0, 1)[0]
    from ftfc.loop.outcome import split_record

    cols = split_record(rec, dict(p=4, m=2, no=6, S=4, q=0))
    np.testing.assert_array_equal(cols["norms"], a)
    np.testing.assert_array_equal(cols["u_cmd"], batch.series["u_cmd"][:, 0])
    np.testing.assert_array_equal(cols["segments"], batch.series["segments"][:, 0])
    np.testing.assert_array_equal(cols["gains"], batch.series["gains"][:, 0])
    np.testing.assert_array_equal(cols["label"][:, 0], batch.series["label"][:, 0])
    sv = field(buf, ip, "sv")
    for key, i in (("first_detection_step", SV_FIRST_DETECTION), ("isolation_step", SV_ISOLATION_STEP),
                   ("isolated_fault", SV_ISOLATED_FAULT), ("accommodation_step", SV_ACCOMMODATION_STEP),
                   ("failed_segment", SV_FAILED_SEGMENT), ("n_reconfigurations", SV_N_RECONF),
                   ("unaccommodated_fault", SV_UNACCOMMODATED)):
        assert sv[i] == getattr(batch, key)[0], key
    # the cases that exercise a reconfiguration of each kind in each setting (measured)
    expected = {("beta", "bias"): 0, ("aileron", "float"): 4 if not settings else None,
                ("aileron", "hardover"): 4}
    key = None if fault is None else (fault.component, fault.kind)
    if expected.get(key) is not None:
        assert batch.isolated_fault[0] == expected[key] and batch.accommodation_step[0] > 0


def test_observers_start_consistent_with_the_first_measurement():
    # Issue 13: a fault-free residual peak that is the same at every flight condition and for
    # every design came from the first sample: the observers started at z = 0, so the first
    # residual was My y0 = the first sample's sensor noise (the same seed, the same noise). Now
    # they start at z = R0 y0 (the state that matches the measurement): r0 = 0 exactly.
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").without_faults()
    design, _ = build_design(sc.with_overrides({"evaluation.filter_tau_s": 0.2}))
    std = np.radians([0.1, 0.03, 0.03, 0.05])
    b = simulate_linear(design, [RunSpec(1, None)], 50, noise_std=std)
    np.testing.assert_allclose(b.series["norms"][0, 0], 0.0, atol=1e-15)
    assert b.series["norms"][1:, 0].max() > 0  # and the residuals move afterwards


def test_replica_is_jsbsims_actuator_form():
    # Tustin lag, then the rate limit, then the clip of the output only (the states wind up),
    # FGActuator's order; against a direct evaluation of the same difference equations.
    from ftfc.core.actuators import SegmentLayout

    lay = SegmentLayout.uniform(("aileron", "rudder"), 2, lag_s=0.1, rate_limit=np.radians(40),
                                limit=np.radians(20))
    dt = 1 / 120
    act = ActuatorModel.from_layout(lay, dt)
    co = np.concatenate([act.ca, act.cb, act.has_lag, act.max_step, act.limit])
    st = np.zeros(16)
    cmd = np.zeros(4)
    w = 10.0
    ca, cb = dt * w / (2 + dt * w), (2 - dt * w) / (2 + dt * w)
    lag_in = lag_out = rate_out = 0.0
    for k in range(300):
        c = 0.3 if 10 <= k < 200 else -0.1  # beyond the segment's stop (10 deg) for a while
        cmd[:] = c
        actuator_step(cmd, 0, st, 0, co, 0, 4, act.ideal, act.rate_limited)
        lo = ca * (c + lag_in) + cb * lag_out
        lag_in, lag_out = c, lo
        d = np.clip(lo - rate_out, -np.radians(40) / 2 * dt, np.radians(40) / 2 * dt)
        rate_out += d
        assert st[12] == pytest.approx(np.clip(rate_out, -np.radians(10), np.radians(10)), abs=1e-15)


def test_the_linear_twin_of_the_b747_stops_at_the_bank_limit():
    # Issue 12, defect 3: a linear run of the B747's model stops where its JSBSim run would, at
    # [simulation] max_bank_deg (here a 70 deg bank step with a 60 deg limit), with the reason;
    # before, linear runs stopped only at |x| > 1e3 rad and twins banked to 60 deg counted ok.
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml").with_overrides({
        "mode": "linear", "simulation.duration_s": 20.0, "sensors.noise_std_deg": None,
        "reference": [{"kind": "step", "start_s": 1.0, "amplitude_deg": 70.0}]})
    design, _ = build_design(sc)
    limits = run_limits(sc, design.model)
    assert limits.max_bank_rad == pytest.approx(60 * DEG)
    from ftfc.experiment.scenarios import reference_profile

    b = simulate_linear(design, [RunSpec(1, None)], sc.n_steps, reference=reference_profile(sc),
                        limits=limits)
    assert b.diverged[0] and 0 < b.diverged_step[0] < sc.n_steps
    assert b.diverged_code[0] == CODE_BANK
    # the last sample computed is just inside the limit (the plant step after it left it)
    phi = np.degrees(np.abs(b.series["x"][:, 0, 3]))
    assert 59.0 < phi[b.diverged_step[0] - 1] <= 60.0
