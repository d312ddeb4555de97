"""The one per-sample step (ftfc.loop.step) and its two drivers.

* The drivers: the batch driver (many runs, the linear plant inside compiled code) and a run
  driven one sample at a time from Python through ``advance`` / ``decide_sample`` (exactly how
  the JSBSim driver drives it) give the same record bit for bit, for every sensor and actuator
  fault kind, noise, references, excitation, windows and reconfigurations: one step, two
  drivers, nothing to drift apart.
* Properties of the step: the observers start at the trim the run starts at, with no start-up
  transient (neither the first sample's sensor noise as its residual, the calibration artefact
  of issue 13, nor that noise in the estimate), the healthy replica is JSBSim's actuator form, and a run stops at the same divergence
  limits in both plants (issue 12, defect 3).
"""

from pathlib import Path

import numpy as np
import pytest

from ftfc.core.faults import FaultSpec
from ftfc.core.jit import LANES
from ftfc.core.models import zoh
from ftfc.experiment.build import build_design, run_limits
from ftfc.experiment.scenarios import load_scenario
from ftfc.experiment.schema import DEG
from ftfc.loop.batch import simulate_linear
from ftfc.loop.outcome import (AIR_NOISE_SEED_OFFSET, FAULT_NOISE_SEED_OFFSET, RunSpec, draw_noise,
                               sensor_index, split_record)
from ftfc.ftc.accommodation import (SV_ACCOMMODATION_STEP, SV_FAILED_SEGMENT, SV_FIRST_DETECTION,
                                    SV_ISOLATED_FAULT, SV_ISOLATION_STEP, SV_N_RECONF,
                                    SV_UNACCOMMODATED)
from ftfc.loop.layout import (CODE_BANK, CODE_DECIDE, CODE_NON_FINITE, CODE_OK, CODE_STATE_LIMIT,
                              F_SEG, I_CR, NO_AXES, NO_GRID, O_F, SCHEDULED, RunLimits,
                              ScheduleData, StepSpec, field, pack, set_run, set_runs)
from ftfc.loop.step import advance, decide_sample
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


class Case:
    """One run both drivers fly: its design, fault, inputs, limits and schedule."""

    def __init__(self, design, fault=None, N=600, std=None, excitation=None, reference=None,
                 air=None, air_std=None, air_thr=None, schedule=None, limits=None):
        self.design, self.spec, self.N = design, RunSpec(7, fault), N
        self.std, self.excitation, self.reference = std, excitation, reference
        self.air = np.zeros((N, 3)) if air is None else air
        self.air_std, self.air_thr, self.schedule = air_std, air_thr, schedule
        self.limits = limits or RunLimits(state_limit=1e3)

    def batch(self):
        return simulate_linear(self.design, [self.spec], self.N, noise_std=self.std,
                               excitation=self.excitation, reference=self.reference,
                               limits=self.limits, air_data=self.air,
                               air_noise_std=self.air_std, air_monitor_threshold=self.air_thr,
                               schedule=self.schedule)

    def python_driver(self):
        """The linear plant flown one sample at a time from Python through advance and
        decide_sample, as the JSBSim driver flies JSBSim: the test's own plant loop (the
        compiled plant and actuator functions, the run's actuator fault)."""
        design, spec, n_steps = self.design, self.spec, self.N
        model = design.model
        p, m, n = model.n_outputs, model.n_inputs, model.n_states
        layout = design.layout
        S = layout.n_segments
        std = self.std
        noisy = std is not None and bool(np.any(std))
        air_noisy = self.air_std is not None and bool(np.any(self.air_std))
        sch = self.schedule
        buf, ip = pack(design, StepSpec(
            n_steps, np.zeros(p), np.zeros(m), self.limits, noisy=noisy,
            has_reference=self.reference is not None, has_excitation=self.excitation is not None,
            air_noise_std=self.air_std, air_monitor_threshold=self.air_thr,
            schedule_every=0 if sch is None else sch.every,
            schedule_axes=((), ()) if sch is None else (tuple(sch.axes[:sch.na]),
                                                        tuple(sch.axes[sch.na:]))))
        f = spec.fault
        onset = n_steps if f is None else int(round(f.onset_s / design.dt))
        s_fault = None if f is None or f.target != "sensor" else (
            sensor_index(model, f.component), f.kind, f.magnitude, f.redundant)
        set_run(buf, ip, onset, s_fault)
        q = len(design.controller.reference_names)
        c = 2 * p + 6  # sensor noise, air-data sensor noise, then reference and excitation
        inputs = np.zeros((n_steps, c + q + m + 1))
        if noisy:
            inputs[:, :2 * p] = draw_noise([spec.seed], n_steps, 2 * p, np.concatenate([std, std]))[0]
        if air_noisy:
            inputs[:, 2 * p:c] = draw_noise([spec.seed + AIR_NOISE_SEED_OFFSET], n_steps, 6,
                                            np.concatenate([self.air_std, self.air_std]))[0]
        if self.reference is not None:
            inputs[:, c:c + q] = self.reference
        if self.excitation is not None:
            inputs[:, c + q:c + q + m] = self.excitation
        if s_fault is not None and f.kind == "noise":
            inputs[:, -1] = draw_noise([spec.seed + FAULT_NOISE_SEED_OFFSET], n_steps, 1)[0, :, 0]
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
        grid, axes = (NO_GRID, NO_AXES) if sch is None else (sch.grid, sch.axes)
        last, code = n_steps, CODE_OK
        for k in range(n_steps + 1):
            plant_outputs(model.C, x, 0, buf, int(ip[O_F]) + 1)
            inp[1 + p:1 + p + 3] = self.air[min(k, n_steps - 1)]
            inp[1 + p + 3:1 + p + 3 + m] = 0.0
            for i in range(S):  # in segment order, as the batch driver adds them
                inp[1 + p + 3 + ch[i]] += out[i]
            inp[1 + p + 3 + m:] = out
            code = advance(k, buf, ip, inputs, record, grid, axes)
            if code == CODE_DECIDE:
                decide_sample(k, buf, ip, inputs, record)
            elif code != CODE_OK or k == n_steps:
                last = k
                break
            actuator_step(buf, int(ip[O_F + F_SEG]), st, 0, co, 0, S, act.ideal, act.rate_limited)
            actuator_fault(k, a[4], a[0], a[1], a[2], a[3], st, 3 * S, 4 * S)
            plant_update(Ad, Bd, x, 0, n, st, 3 * S, ch.astype(np.int64), 0, S)
        return buf, ip, record[:n_steps], code, last


def run_limits_for(design):
    return RunLimits(state_limit=1e3)


def _paper(settings=None):
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").without_faults()
    return build_design(sc.with_overrides(settings or {}))[0]


def test_the_runs_own_data_set_for_many_runs_is_each_set_alone():
    """The batch driver sets its runs' own data (onset, sensor fault, altitude reference) for
    all runs at once (set_runs, into each run's misc field); the JSBSim driver sets one run's
    in its float array (set_run). Every run's misc field is the same bytes either way, for runs
    with and without a sensor fault of every kind, of the primary and of the redundant sensor,
    and nothing else of the float array is written."""
    design = _paper()
    buf0, ip = pack(design, StepSpec(100, np.zeros(4), np.zeros(2), RunLimits(state_limit=1e3)))
    runs = [(100, None), (12, (0, "bias", 0.01, False)), (40, (3, "stuck", -0.2, True)),
            (0, None), (99, (1, "drift", 1e-3, True)), (7, (2, "noise", 0.05, False)),
            (55, (4, "bias", 30.0, False))]  # 4: the first air-data sensor
    rows = np.tile(field(buf0, ip, "misc"), (len(runs), 1))
    set_runs(rows, [o for o, _ in runs], [f for _, f in runs], 1234.5)
    for r, (onset, fault) in enumerate(runs):
        buf = buf0.copy()
        set_run(buf, ip, onset, fault, 1234.5)
        assert field(buf, ip, "misc").tobytes() == rows[r].tobytes()
        rest = np.ones(buf.size, dtype=bool)
        rest[field(np.arange(buf.size), ip, "misc")] = False
        assert buf[rest].tobytes() == buf0[rest].tobytes()
    assert len({rows[r].tobytes() for r in range(len(runs))}) == len(runs)


def _grid(design):
    """A synthetic three-node schedule along KCAS (250, 300, 350 kt) of the paper's design:
    each node's controller 5 % stronger and thresholds 10 % lower than the last, so the
    interpolation shows in every number."""
    from ftfc.loop.layout import schedulable_values

    v = schedulable_values(design)
    rows = []
    for i in range(3):
        vi = dict(v, K=np.asarray(v["K"]) * 1.05 ** i, thr=np.asarray(v["thr"]) * 0.9 ** i)
        rows.append(np.concatenate([np.ravel(vi[f]) for f in SCHEDULED]))
    return ScheduleData(np.array(rows), np.array([20000.0, 250.0, 300.0, 350.0]), 1, 3, 5)


def _grid_2d(design):
    """A two-altitude, three-KCAS schedule (20,000 and 25,000 ft x 250, 300, 350 kt) of the
    paper's design with three nodes the aircraft "cannot fly" (rows of NaN: 20,000 ft / 300 kt,
    25,000 ft / 250 and 350 kt), each node's controller and thresholds scaled as in
    :func:`_grid`: the bilinear weights in both directions, the unflyable nodes of every corner
    of a cell, and a condition whose every flyable node has no weight."""
    from ftfc.loop.layout import schedulable_values

    v = schedulable_values(design)
    rows = []
    for i in range(6):
        vi = dict(v, K=np.asarray(v["K"]) * 1.05 ** i, thr=np.asarray(v["thr"]) * 0.9 ** i)
        row = np.concatenate([np.ravel(vi[f]) for f in SCHEDULED])
        rows.append(np.full_like(row, np.nan) if i in (1, 3, 5) else row)
    return ScheduleData(np.array(rows), np.array([20000.0, 25000.0, 250.0, 300.0, 350.0]), 2,
                        3, 5)


FAULTS = [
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
]


def _cases():
    paper, b747 = _paper(), _paper(SETTINGS)
    exc = np.zeros((600, 2))
    exc[100:150, 0] = 0.05  # an aileron pulse: something for the observers to follow
    std = np.radians([0.1, 0.03, 0.03, 0.05])
    out = {}
    for f in FAULTS:
        name = "none" if f is None else f"{f.component}-{f.kind}"
        out[f"paper/{name}"] = lambda f=f: Case(paper, f, excitation=exc)
        out[f"b747-like/{name}"] = lambda f=f: Case(b747, f, std=std, excitation=exc)
    tracking = _paper({"controller.track": "phi"})
    ref = np.zeros((600, 1))
    ref[50:250, 0] = 0.1
    out["tracking/beta-bias"] = lambda: Case(tracking, FAULTS[1], reference=ref)
    ramp = np.column_stack([np.full(600, 20000.0), np.linspace(250.0, 350.0, 600),
                            np.full(600, 0.7)])
    air_std = np.array([10.0, 0.5, 0.001])
    out["air-data/kcas-bias"] = lambda: Case(
        b747, FaultSpec("sensor", "kcas", "bias", 3.0, 20.0), std=std, air=ramp,
        air_std=air_std, air_thr=6.0 * air_std, schedule=_grid(b747))
    out["scheduled/aileron-float"] = lambda: Case(
        paper, FAULTS[5], excitation=exc, air=ramp, schedule=_grid(paper))
    # between the altitudes through both KCAS cells, then at the unflyable 20,000 ft / 300 kt
    air_2d = np.column_stack([np.r_[np.full(300, 22500.0), np.full(300, 20000.0)],
                              np.r_[np.linspace(250.0, 350.0, 300), np.full(300, 300.0)],
                              np.full(600, 0.7)])
    out["scheduled-2d/beta-bias"] = lambda: Case(
        paper, FAULTS[1], excitation=exc, air=air_2d, schedule=_grid_2d(paper))
    out["bank-limit/none"] = lambda: Case(paper, None, limits=RunLimits(3, 0.5, np.inf, 1e3))
    out["state-limit/none"] = lambda: Case(paper, None, limits=RunLimits(state_limit=1.0))
    # thresholds far below the floor: decisions before the onset (false alarms); actuators
    # with a lag and no rate limit
    touchy = _paper({"evaluation.thresholds": {"sensor": 1e-4, "actuator": 1e-4},
                     "actuators.lag_s": [0.05, 0.05]})
    out["false-alarm/beta-bias"] = lambda: Case(touchy, FAULTS[1], excitation=exc)
    # issue 13: adaptive thresholds and the CUSUM beside the instantaneous test, alone and
    # together, through detections, isolations and reconfigurations (the CUSUM's restart)
    adaptive = _paper({**SETTINGS, "evaluation.adaptive_rms_factor": 3.0,
                       "evaluation.adaptive_tau_s": 0.5})
    cusum = _paper({**SETTINGS, "evaluation.cusum": True, "evaluation.cusum_reference": 0.3,
                    "evaluation.cusum_h_s": 0.05})
    both = _paper({**SETTINGS, "evaluation.cusum": True, "evaluation.cusum_h_s": 0.05,
                   "evaluation.adaptive_rms_factor": 3.0, "evaluation.adaptive_tau_s": 0.5})
    out["adaptive/beta-bias"] = lambda: Case(adaptive, FAULTS[1], std=std, excitation=exc)
    # the sensor pair as a detector (its freeze and step tests, then the estimate's band rule)
    # and the actuator position monitor as a detector, through their isolations
    pair = _paper({**SETTINGS, "accommodation.sensor_pair_detection": True})
    out["pair/beta-bias"] = lambda: Case(pair, FAULTS[1], std=std, excitation=exc)
    out["pair/p-drift"] = lambda: Case(pair, FAULTS[2], std=std, excitation=exc)
    out["pair/r-stuck"] = lambda: Case(pair, FAULTS[3], std=std, excitation=exc)
    out["pair/phi-noise"] = lambda: Case(pair, FAULTS[4], std=std, excitation=exc)
    out["pair/redundant-p-bias"] = lambda: Case(
        pair, FaultSpec("sensor", "p", "bias", 3.0, 0.005, 1), std=std, excitation=exc)
    # slow drifts: no step, no freeze; the estimate's band rule decides, past its plain-mean
    # start (1,200 samples)
    exc_long = np.zeros((1200, 2))
    exc_long[100:150, 0] = 0.05
    out["pair/p-slow-drift"] = lambda: Case(
        pair, FaultSpec("sensor", "p", "drift", 3.0, 0.001), N=1200, std=std,
        excitation=exc_long)
    out["pair/redundant-r-slow-drift"] = lambda: Case(
        pair, FaultSpec("sensor", "r", "drift", 3.0, 0.001, 1), N=1200, std=std,
        excitation=exc_long)
    monitor = _paper({**SETTINGS, "accommodation.actuator_monitor_detection": True})
    out["monitor/aileron-float"] = lambda: Case(monitor, FAULTS[5], std=std, excitation=exc)
    out["monitor/rudder-stuck"] = lambda: Case(monitor, FAULTS[6], std=std, excitation=exc)
    out["cusum/p-drift"] = lambda: Case(cusum, FAULTS[2], std=std, excitation=exc)
    out["cusum/aileron-loe"] = lambda: Case(cusum, FAULTS[7], std=std, excitation=exc)
    out["adaptive-cusum/beta-bias"] = lambda: Case(both, FAULTS[1], std=std, excitation=exc)
    return out


CASES = _cases()


@pytest.mark.parametrize("name", list(CASES))
def test_both_drivers_give_the_same_record(name):
    """Every case flown by the batch driver and sample by sample from Python: the same record,
    the same decisions, the same stop, bit for bit.

    Coverage of the compiled step, checked with ``NUMBA_DISABLE_JIT=1 coverage run --branch -m
    pytest -n 0 tests/test_step.py -k same_record`` (2026-12-22): every line and branch of the
    per-sample functions of ftfc/loop/step.py (finish, sample, pair_vote, monitor_flag,
    conclude, decide, step, advance), ftfc/plant/sensors.py, ftfc/plant/linear.py,
    ftfc/plant/actuators.py, ftfc/fdi/evaluation.py, ftfc/fdi/residuals.py's bank_step,
    ftfc/ftc/schedule.py and ftfc/fdi/isolation.py's step_innovation and pair_vote runs in these
    cases, except: the altitude-loss and failed-plant-step exits of ``finish`` and the measured
    inputs of ``sample`` (a JSBSim plant's: tests/test_manoeuvres.py,
    tests/test_thrust_moment.py); the packed entry the JSBSim driver calls
    (tests/test_closed_loop_jsbsim.py); a second pair vote in one run (``decide``'s record of
    the first vote), and in ``pair_vote`` two pairs parting or decided on the same sample, a
    pair that parts a second time, a disagreement on a sample where the observers restart and
    an output without an estimate (none of these in a one-fault run of this design). The
    supervisor's and the isolation rules' branches are pinned on the compiled functions
    themselves by tests/test_evaluation.py. (The one branch not taken in ``actuator_fault``,
    past its last ``elif``, has no fault code to take it.) Checked again on 2026-12-25 for
    ftfc/fdi/residuals.py's bank_step (both lane tiles: a design's matrices common to the lanes,
    and each lane's own in the scheduled cases), ftfc/fdi/evaluation.py (every line; of its
    branches only ``evaluate`` without a stored code, which tests/test_evaluation.py takes) and
    ftfc/loop/batch.py's fly_group (all but the scheduled plant and the per-sample record of
    ``record=False``, which tests/test_schedule.py's linear twin and the linear campaigns of
    the campaign tests take).
    """
    case = CASES[name]()
    batch = case.batch()
    buf, ip, rec, code, last = case.python_driver()
    d = case.design
    cols = split_record(rec, dict(p=4, m=2, no=6, S=d.layout.n_segments,
                                  q=len(d.controller.reference_names)))
    assert batch.diverged_code[0] == code and batch.diverged_step[0] == (last if code else -1)
    n = int(last if code else case.N)
    for key, series in (("norms", "norms"), ("u_cmd", "u_cmd"), ("segments", "segments"),
                        ("gains", "gains"), ("y_used", "y_used"), ("air_used", "air_used")):
        np.testing.assert_array_equal(cols[key][:n - 1], batch.series[series][:n - 1, 0], key)
    np.testing.assert_array_equal(cols["label"][:n, 0], batch.series["label"][:n, 0])
    sv = field(buf, ip, "sv")
    for key, i in (("first_detection_step", SV_FIRST_DETECTION), ("isolation_step", SV_ISOLATION_STEP),
                   ("isolated_fault", SV_ISOLATED_FAULT), ("accommodation_step", SV_ACCOMMODATION_STEP),
                   ("failed_segment", SV_FAILED_SEGMENT), ("n_reconfigurations", SV_N_RECONF),
                   ("unaccommodated_fault", SV_UNACCOMMODATED)):
        assert sv[i] == getattr(batch, key)[0], key
    # the cases that exercise each kind of decision (measured)
    if name in ("paper/beta-bias", "b747-like/beta-bias", "tracking/beta-bias"):
        assert batch.isolated_fault[0] == 0 and batch.accommodation_step[0] > 0
    if name in ("paper/aileron-float", "b747-like/aileron-hardover", "scheduled/aileron-float"):
        assert batch.failed_segment[0] >= 0
    if name == "air-data/kcas-bias":
        assert batch.air_switched[0] == 1 and batch.air_switch_step[0] >= 300
    if name == "bank-limit/none":
        assert code == CODE_BANK
    if name == "state-limit/none":  # the paper's own case banks to 1.53 rad
        assert code == CODE_STATE_LIMIT
    if name == "false-alarm/beta-bias":
        assert 0 <= batch.first_detection_step[0] < 300
    if name == "paper/aileron-hardover":  # the paper's actuators have no stop
        assert code in (CODE_NON_FINITE, CODE_STATE_LIMIT)
    if name.startswith("pair/"):  # the pair's vote names the failed sensor of the pair
        f = case.spec.fault
        assert batch.isolated_fault[0] == sensor_index(d.model, f.component)
        if f.redundant:  # the primary stays in use: nothing switched
            assert batch.pair_vote[0] == 0 and batch.accommodation_step[0] == -1
        else:
            assert batch.pair_vote[0] == 1 and batch.accommodation_step[0] > 0
    if name.startswith("monitor/"):  # the monitor detects and names the actuator at once
        assert batch.isolation_step[0] == batch.first_detection_step[0] >= 300
        assert batch.failed_segment[0] >= 0


def test_observers_start_at_the_trim_with_no_start_up_transient():
    # Issue 13. (1) A fault-free residual peak that was the same at every flight condition and
    # for every design came from the first sample: the observers started at z = 0, so the
    # first residual was My y0, the first sample's sensor noise. (2) Starting them at the
    # state that matches the first measurement (z = R0 y0, x_hat = y0) made that residual
    # zero but put the sample's noise into the estimate: a transient over the first 0.5 s up
    # to 0.76 x threshold at 35,000 ft, against 0.25 x afterwards, and early CUSUM false
    # alarms. Now the estimate starts at the trim the run starts at (x_hat = 0, z = -H S y0)
    # and the filter at 0: the first half second is like any other half second.
    # the paper's model at rest (u0 = 0: the run starts at an equilibrium and stays there but
    # for the noise; with the paper's u0 = [1, 1] the plant leaves its start and the noise-free
    # residuals are not zero)
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").without_faults()
    design, _ = build_design(sc.with_overrides({"evaluation.filter_tau_s": 0.2,
                                                "controller.u0": [0.0, 0.0]}))
    dt = design.dt
    std = np.radians([0.1, 0.03, 0.03, 0.05])
    n_w = int(round(0.5 / dt))
    runs = [RunSpec(s, None) for s in range(1, 41)]
    b = simulate_linear(design, runs, 12 * n_w, noise_std=std)
    norms = b.series["norms"]  # (steps, runs, residuals)
    first = norms[:n_w].max(axis=0)
    later = np.stack([norms[k * n_w:(k + 1) * n_w].max(axis=0) for k in range(4, 12)])
    # over 40 seeds the first window's peak is not above the later windows', and no first-window peak is beyond the later windows' largest
    assert (first.mean(axis=0) <= 1.1 * later.mean(axis=(0, 1))).all(), (
        first.mean(axis=0), later.mean(axis=(0, 1)))
    assert (first.max(axis=0) <= later.max(axis=(0, 1))).all()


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
    from ftfc.experiment.profiles import reference_profile

    b = simulate_linear(design, [RunSpec(1, None)], sc.n_steps, reference=reference_profile(sc),
                        limits=limits)
    assert b.diverged[0] and 0 < b.diverged_step[0] < sc.n_steps
    assert b.diverged_code[0] == CODE_BANK
    # the last sample computed is just inside the limit (the plant step after it left it)
    phi = np.degrees(np.abs(b.series["x"][:, 0, 3]))
    assert 59.0 < phi[b.diverged_step[0] - 1] <= 60.0


def test_the_batch_warm_up_compiles_the_signature_simulate_linear_uses():
    """``batch.warm_up`` names ``run_batch``'s argument types by hand: every recording mode,
    with and without noise and a schedule-free plant, must reuse that one compiled signature
    (a mismatch would compile the whole driver again on first use)."""
    from ftfc.loop import batch

    batch.warm_up()
    design = _paper()
    std = np.full(design.model.n_outputs, 1e-3)
    for record in (True, False, "none"):
        for noise in (None, std):
            simulate_linear(design, [RunSpec(1, None)], 20, noise_std=noise, record=record)
    assert len(batch.run_batch.signatures) == 1, batch.run_batch.signatures


def test_a_designs_packed_constants_are_made_once_and_cannot_be_changed_through_a_run():
    # pack keeps each design's packed constants (tiles, pseudo-inverses) for the runs that
    # follow: the second pack must give the same arrays as the first, a run writing its own
    # copy must not reach the kept ones, they must be read-only, and they must go with the design.
    import gc

    from ftfc.loop import layout

    design = _paper()
    spec = StepSpec(50, np.zeros(4), np.zeros(2), RunLimits(state_limit=1e3))
    b1, ip1 = pack(design, spec)
    first = b1.copy()
    b1[:] = np.nan  # a run's own array: its writes stay there
    b2, ip2 = pack(design, spec)
    assert np.array_equal(ip1, ip2) and np.array_equal(b2, first)
    W = layout.schedulable_values(design)["W"]
    with pytest.raises(ValueError, match="read-only"):
        W[0] = 1.0
    n = len(layout._MADE)
    del design, W
    gc.collect()
    assert len(layout._MADE) < n


def test_runs_side_by_side_in_lanes_fly_as_they_fly_alone():
    """The batch driver flies its runs LANES to a group (ftfc.core.jit.LANES), each run in its
    own lane of every field: nine runs with different faults (sensor and actuator, noise,
    stuck, drift, hard-over), seeds and onsets, two of them stopping at a bank limit, in one
    batch, give each run's outcome and record bit for bit as the run flown alone (in lane 0 of
    a group of its own, the other lanes unused), in every recording mode: no lane reads
    another's values, a run that stops leaves its state as it stopped and the others flying,
    and the group's last, partly filled, is handled. (Found this way: a stopped run's peaks
    were taken after its group's next sample.)"""
    from dataclasses import replace

    design = _paper(SETTINGS)
    faults = [None, *FAULTS[1:7], FAULTS[9], FAULTS[8]]
    specs = [RunSpec(11 + i, None if f is None else replace(f, onset_s=1.0 + 0.25 * i))
             for i, f in enumerate(faults)]
    assert len(specs) % LANES != 0  # the last group partly filled
    assert 4 // LANES == 5 // LANES == 6 // LANES == 7 // LANES  # runs 4-7 in one group
    std = np.radians([0.1, 0.03, 0.03, 0.05])
    exc = np.zeros((600, 2))
    exc[20:60, 0] = 0.05
    limits = RunLimits(3, 0.9, np.inf, 1e3)  # a bank limit two runs reach
    for record in (True, False, "none"):
        together = simulate_linear(design, specs, 600, noise_std=std, excitation=exc,
                                   record=record, limits=limits)
        for r, sp in enumerate(specs):
            alone = simulate_linear(design, [sp], 600, noise_std=std, excitation=exc,
                                    record=record, limits=limits)
            for key, v in vars(alone).items():
                w = getattr(together, key)
                if isinstance(v, np.ndarray):
                    axis = 1 if key == "track_sq_cumsum" else 0
                    np.testing.assert_array_equal(np.take(w, [r], axis=axis), v, key)
                elif isinstance(v, dict):
                    for name, s in v.items():
                        np.testing.assert_array_equal(w[name][:, r:r + 1], s, f"{key}/{name}")
    # two runs of one group stopped at the bank limit, at different samples, beside two of
    # their group flying on to the end
    assert list(together.diverged_code[4:8]) == [0, CODE_BANK, 0, CODE_BANK]
    assert together.diverged_step[5] != together.diverged_step[7]
    assert np.any(together.accommodation_step >= 0) and np.any(together.failed_segment >= 0)
