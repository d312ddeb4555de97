"""A run's data as the compiled step reads them: the layout of its arrays, and packing a design
and a run into it.

The per-sample step (:mod:`ftfc.loop.step`) keeps everything of one run in one flat float array
(the fields of :data:`FIELDS`: the plant exchange, the state of the sensors, observers,
evaluation and supervisor, the design's constants, the run's own parameters) and one integer
array ``ip`` shared by every run of a design (the dimensions and switches of the header
``I_*``, the offsets of the fields, the integer fields: channel of each actuator, tracked
outputs, the observers' block table, the record row's blocks). :func:`pack` builds both from a
:class:`~ftfc.ftc.closed_loop.ClosedLoopDesign` and a :class:`StepSpec`, :func:`set_run` writes a
run's own fault and onset; :data:`RECORD` names the blocks of a record row, ``CODE_*`` why a
step stopped. The step and its drivers (:mod:`ftfc.loop.batch`, :mod:`ftfc.loop.jsbsim`) and
the readers of a run's outcome (:mod:`ftfc.loop.outcome`) share these names; the constants are
compiled into the step, so this file is one of :data:`ftfc.core.jit.JIT_SOURCES`.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from ftfc.fdi.isolation import RULE_CODES, pair_step_state
from ftfc.fdi.residuals import (output_estimates, output_inverse, pack_blocks, restart_matrix,
                                work_size)
from ftfc.ftc.accommodation import initial_state
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.plant.actuators import ActuatorModel
from ftfc.plant.sensors import SENSOR_FAULT_CODES

__all__ = ["CODE_OK", "CODE_DECIDE", "CODE_STEP_FAILED", "CODE_BANK", "CODE_ALTITUDE",
           "CODE_NON_FINITE", "CODE_STATE_LIMIT", "DIVERGED_REASONS", "FIELDS", "SCHEDULED",
           "AIR_DATA", "AIR_UNITS", "RECORD", "record_columns", "RunLimits", "StepSpec",
           "ScheduleData", "NO_GRID", "NO_AXES", "pack", "schedulable_values",
           "schedulable_block", "field", "set_run", "set_runs"]

# step() return codes
CODE_OK = 0  # sample k computed
CODE_DECIDE = 1  # sample k computed up to the evaluation: call decide() before the plant steps
CODE_STEP_FAILED = 2  # the plant step after sample k - 1 failed (k not computed)
CODE_BANK = 3  # after sample k - 1: bank angle beyond the limit
CODE_ALTITUDE = 4  # after sample k - 1: altitude loss beyond the limit
CODE_NON_FINITE = 5  # after sample k - 1: an output is not finite
CODE_STATE_LIMIT = 6  # after sample k - 1: an output far beyond any linear range
#: why a run stopped, by code
DIVERGED_REASONS = {CODE_STEP_FAILED: "plant step failed", CODE_BANK: "bank angle beyond the limit",
                    CODE_ALTITUDE: "altitude loss beyond the limit",
                    CODE_NON_FINITE: "non-finite output (left any linear range)",
                    CODE_STATE_LIMIT: "output beyond the state limit (left any linear range)"}

#: Fields of a run's float array, in order: the plant exchange (``inp``: step ok, outputs,
#: air data, effective deflections, segment positions, measured inputs; ``cmd``: channel
#: commands), the state
#: (``act``: the healthy replica's lag input, lag output, rate output and output, S each; the
#: air-data sensors ``air_*``: true, primary, redundant, used, pair mismatch, switched, 3 each;
#: ``thr_eff`` the thresholds tested this sample, ``ms`` the norms' moving mean square, ``cg``
#: the CUSUM statistics and ``cg_peak`` their largest value before the onset, one a residual),
#: the supervisor's state, the design's constants (the schedulable block ``W`` .. ``step_peak``,
#: contiguous, which a scheduled run rewrites from its grid; ``act_coef``: ca, cb, has_lag,
#: max_step, limit, S each) and the run's own parameters and accumulators (``misc``).
FIELDS = (
    "inp", "cmd",
    "z", "work", "fz", "act", "mism", "smism", "vote_p", "vote_r", "vote_n", "est_ms", "count",
    "fired", "norms", "peak_before", "peak_after", "y_true", "y_p", "y_r", "y_u", "u", "u_known",
    "seg", "held", "cos", "sv",
    "union", "wmax", "handled", "gains", "switched", "air_true", "air_p", "air_r", "air_u",
    "air_mism", "air_switched", "misc", "thr_eff", "ms", "cg", "cg_peak",
    "W", "K", "G", "R0", "u0", "thr", "est", "step_peak",
    "y_trim", "ueff_trim", "d_trim", "act_coef", "sens", "own", "s_thr", "air_thr", "scal", "cusum_h",
    "cp", "has_est", "pair_step",
)
(F_INP, F_CMD, F_Z, F_WORK, F_FZ, F_ACT, F_MISM, F_SMISM, F_VOTE_P, F_VOTE_R, F_VOTE_N, F_EST_MS,
 F_COUNT,
 F_FIRED, F_NORMS, F_PEAK_BEFORE, F_PEAK_AFTER, F_Y_TRUE, F_Y_P, F_Y_R, F_Y_U, F_U, F_U_KNOWN, F_SEG, F_HELD,
 F_COS, F_SV, F_UNION, F_WMAX, F_HANDLED, F_GAINS, F_SWITCHED, F_AIR_TRUE, F_AIR_P, F_AIR_R,
 F_AIR_U, F_AIR_MISM, F_AIR_SWITCHED, F_MISC, F_THR_EFF, F_MS, F_CG, F_CG_PEAK, F_W, F_K, F_G, F_R0, F_U0, F_THR, F_EST, F_STEP_PEAK,
 F_Y_TRIM, F_UEFF_TRIM, F_D_TRIM, F_ACT_COEF, F_SENS, F_OWN, F_S_THR, F_AIR_THR, F_SCAL,
 F_CUSUM_H, F_CP, F_HAS_EST, F_PAIR_STEP) = range(len(FIELDS))
#: The schedulable block: these fields, contiguous in a run's float array.
SCHEDULED = ("W", "K", "G", "R0", "u0", "thr", "est", "step_peak")
#: The air-data sensors, in the order of the ``inp`` field and of the air-data fields.
AIR_DATA = ("altitude", "kcas", "mach")
AIR_UNITS = ("ft", "kt", "-")

# "misc": run parameters and accumulators (M_STOP: why the run stopped, a CODE_*; M_FIRED:
# this sample's fired pattern)
(M_FSTART, M_RUNSUM, M_DET_AFTER, M_ISO_AFTER, M_ISO_AFTER_FAULT, M_S_CODE, M_S_J, M_S_ONSET,
 M_S_MAG, M_ONSET, M_H0, M_AIR_SWITCH_STEP, M_AIR_SWITCHED, M_PAIR, M_PAIR_PRIMARY, M_PAIR_NEW,
 M_PAIR_VOTE, M_PAIR_VOTE_SENSOR, M_S_REDUNDANT, M_ACT_FLAG, M_STOP, M_FIRED) = range(22)
N_MISC = 22
# "scal": design and run scalars
(S_DT, S_F_ALPHA, S_M_ALPHA, S_MON_THR, S_MAX_BANK, S_MAX_LOSS, S_STATE_LIMIT, S_AD_ALPHA,
 S_AD_K, S_C_REF, S_V_ALPHA) = range(11)
N_SCAL = 11

# ip header: dimensions, switches, then the offsets of FIELDS (len + 1), then integer fields
(I_P, I_M, I_NO, I_NZ, I_NR, I_S, I_Q, I_NF, I_NSENS, I_N, I_IDEAL, I_RATE, I_FILTER,
 I_PERSIST, I_RULE, I_WINDOW, I_ISO_PERSIST, I_SETTLE, I_ENABLED, I_USE_SMON, I_RESTART,
 I_BANK, I_ALT, I_NOISY, I_HAS_REF, I_HAS_EXC, I_CI, I_CR, I_SCHED_EVERY, I_NA, I_NV,
 I_AIR_NOISY, I_AIR_MON, I_ADAPTIVE, I_CUSUM, I_ND, I_PAIR, I_PAIR_N, I_ACT_MON) = range(39)
N_HEAD = 39
O_F = N_HEAD  # offset table of FIELDS
INT_FIELDS = ("ch_of", "tracked", "blocks", "rec")
O_INT = O_F + len(FIELDS) + 1  # offset table of INT_FIELDS
N_FAULTY_INPUT = 1  # the fault-noise column of an input row
#: the blocks of a record row, in order (their first columns are the int field "rec")
RECORD = ("y_true", "y_used", "y_primary", "y_redundant", "u_cmd", "u_known", "norms",
          "reference", "segments", "u_eff", "air", "air_used", "bank_abs_rad", "track",
          "fired_bits", "detected", "label", "gains", "switched")
(R_Y_TRUE, R_Y_USED, R_Y_PRIMARY, R_Y_REDUNDANT, R_U_CMD, R_U_KNOWN, R_NORMS, R_REFERENCE,
 R_SEGMENTS, R_U_EFF, R_AIR, R_AIR_USED, R_BANK, R_TRACK, R_FIRED_BITS, R_DETECTED, R_LABEL,
 R_GAINS, R_SWITCHED) = range(len(RECORD))


def record_columns(p: int, m: int, n_res: int, S: int, q: int) -> dict[str, int]:
    """The record row's blocks (:data:`RECORD`) in order, with their widths."""
    w = {"y_true": p, "y_used": p, "y_primary": p, "y_redundant": p, "u_cmd": m,
         "u_known": m, "norms": n_res, "reference": q, "segments": S, "u_eff": m, "air": 3,
         "air_used": 3, "bank_abs_rad": 1, "track": 1, "fired_bits": 1, "detected": 1,
         "label": 1, "gains": S, "switched": p}
    return {name: w[name] for name in RECORD}


@dataclass(frozen=True)
class RunLimits:
    """When a run stops as diverged (the same rules for every plant).

    Attributes
    ----------
    bank_output : int
        Index of the bank-angle output (-1: no bank limit).
    max_bank_rad : float
        Largest absolute bank angle [rad].
    max_altitude_loss_ft : float
        Largest altitude loss from the start [ft] (checked where the plant gives air data).
    state_limit : float
        Largest absolute output deviation (a linear run beyond it has left any range the
        model means anything in) [output unit].
    """

    bank_output: int = -1
    max_bank_rad: float = np.inf
    max_altitude_loss_ft: float = np.inf
    state_limit: float = np.inf


@dataclass(frozen=True)
class StepSpec:
    """What :func:`pack` needs besides the design: the run's length, inputs and limits.

    ``air_noise_std`` (3,): the air-data sensors' noise [ft, kt, -] (None: noise-free);
    ``air_monitor_threshold`` (3,): the smoothed primary-redundant disagreement above which an
    air-data sensor is declared faulty and its redundant twin used (None: no monitor);
    ``schedule_every`` > 0: a scheduled run, its constants re-interpolated every that many
    samples on the grid of ``schedule_axes`` (altitudes [ft], airspeeds [kt]);
    ``measured_trim`` (nd,): the measured inputs at the trim point (the model's
    ``B_measured`` columns; default zeros), which the plant writes in the ``inp`` field after
    the segment positions.
    """

    n_steps: int
    y_trim: np.ndarray
    ueff_trim: np.ndarray
    limits: RunLimits
    noisy: bool = False
    has_reference: bool = False
    has_excitation: bool = False
    has_air_data: bool = False
    air_noise_std: np.ndarray | None = None
    air_monitor_threshold: np.ndarray | None = None
    schedule_every: int = 0
    schedule_axes: tuple[tuple[float, ...], tuple[float, ...]] = ((), ())
    measured_trim: np.ndarray | None = None


@dataclass(frozen=True)
class ScheduleData:
    """A scheduled design as the step takes it (built by :mod:`ftfc.experiment.schedule`).

    Attributes
    ----------
    grid : ndarray (n_nodes, L)
        Each node's schedulable constants (:func:`schedulable_block`); node ``i * nv + j`` is
        altitude ``i``, airspeed ``j``.
    axes : ndarray (na + nv,)
        The grid's altitudes [ft] then airspeeds [kt], increasing.
    na, nv : int
    every : int
        Samples between two interpolations.
    plant_grid : ndarray (n_nodes, n * n + n * m) or None
        For a linear run: each node's discretised plant (Ad then Bd, row-major), interpolated
        on the true air data the same way (the linear twin flies the scheduled models).
    """

    grid: np.ndarray
    axes: np.ndarray
    na: int
    nv: int
    every: int
    plant_grid: np.ndarray | None = None


#: No schedule: the arguments a point design's step takes in their place.
NO_GRID = np.zeros((0, 0))
NO_AXES = np.zeros(0)


def pack(design: ClosedLoopDesign, spec: StepSpec) -> tuple[np.ndarray, np.ndarray]:
    """A run's float array (zeros where the state starts at zero) and the integer array ``ip``.

    Every run of one design shares ``ip``; its float array is copied per run, and a run's own
    sensor fault and onset are set with :func:`set_run`.
    """
    obs = design.observers
    c = design.controller
    layout = design.layout
    sig = design.signature
    ev, acc = design.evaluation, design.accommodation
    p, m = obs.My.shape[1], design.model.n_inputs
    nd = obs.Bu.shape[1] - m  # the measured inputs the observers take beside the channels
    nz, nr, no = obs.Ad.shape[0], obs.My.shape[0], obs.n_observers
    S = layout.n_segments
    q = len(c.reference_names)
    nf = len(sig.faults)
    n_sens = sum(f.startswith("sensor:") for f in sig.faults)
    if np.asarray(spec.y_trim).size != p or np.asarray(spec.ueff_trim).size != m:
        raise ValueError("y_trim needs one value per output, ueff_trim one per input")
    d_trim = np.zeros(nd) if spec.measured_trim is None else np.asarray(spec.measured_trim, float)
    if d_trim.size != nd:
        raise ValueError(f"measured_trim needs one value per measured input ({nd})")
    act = ActuatorModel.from_layout(layout, design.dt)
    sched, blocks, has_est, cp = _schedulable(design)
    R0 = sched["R0"] if sched["R0"].size else None
    s_thr = acc.sensor_monitor_threshold
    dt = design.dt
    scal = np.zeros(N_SCAL)
    scal[S_DT] = dt
    scal[S_F_ALPHA] = 1.0 - np.exp(-dt / ev.filter_tau_s) if ev.filter_tau_s > 0 else 1.0
    scal[S_M_ALPHA] = 1.0 - np.exp(-dt / acc.monitor_tau_s) if acc.monitor_tau_s > 0 else 1.0
    scal[S_MON_THR] = acc.monitor_threshold_rad
    scal[S_AD_ALPHA] = 1.0 - np.exp(-dt / ev.adaptive_tau_s)
    scal[S_AD_K] = ev.adaptive_k
    scal[S_C_REF] = ev.cusum_reference
    scal[S_V_ALPHA] = 1.0 - np.exp(-dt / acc.pair_vote_s)
    lim = spec.limits
    scal[S_MAX_BANK], scal[S_MAX_LOSS], scal[S_STATE_LIMIT] = (
        lim.max_bank_rad, lim.max_altitude_loss_ft, lim.state_limit)
    misc = np.zeros(N_MISC)
    misc[[M_DET_AFTER, M_ISO_AFTER, M_ISO_AFTER_FAULT]] = -1.0
    misc[M_ONSET] = misc[M_S_ONSET] = spec.n_steps
    misc[M_AIR_SWITCH_STEP] = misc[M_AIR_SWITCHED] = -1.0
    misc[M_PAIR] = misc[M_PAIR_NEW] = misc[M_PAIR_VOTE] = misc[M_PAIR_VOTE_SENSOR] = -1.0
    misc[M_ACT_FLAG] = -1.0
    work = work_size(blocks)
    values = {
        "inp": np.concatenate([[1.0], np.zeros(p + 3 + m + S + nd)]), "cmd": m,
        "z": nz, "work": work, "fz": nr, "act": 4 * S, "mism": S, "smism": p, "vote_p": np.full(p, -1.0),
        "vote_r": np.full(p, -1.0), "vote_n": p, "est_ms": p, "count": no,
        "fired": no, "norms": no, "peak_before": no, "peak_after": no, "y_true": p, "y_p": p,
        "y_r": p, "y_u": p, "u": m, "u_known": m + nd, "seg": S, "held": 2, "cos": nf,
        "sv": initial_state(), "union": no, "wmax": no, "handled": nf,
        "gains": layout.default_gains(), "switched": p, "air_true": 3, "air_p": 3, "air_r": 3,
        "air_u": 3, "air_mism": 3, "air_switched": 3, "misc": misc,
        "thr_eff": no, "ms": no, "cg": no, "cg_peak": no,
        **sched,
        "y_trim": spec.y_trim, "ueff_trim": spec.ueff_trim, "d_trim": d_trim,
        "act_coef": np.concatenate([act.ca, act.cb, act.has_lag, act.max_step, act.limit]),
        "sens": sig.sensitive.astype(float), "own": sig.own_bank.astype(float),
        "s_thr": np.zeros(p) if s_thr is None else np.asarray(s_thr, dtype=float),
        "air_thr": (np.zeros(3) if spec.air_monitor_threshold is None
                    else np.asarray(spec.air_monitor_threshold, dtype=float)),
        "scal": scal, "cusum_h": ev.cusum_vector(sig.residuals),
        # C^+ (n x p): the observers' first state is (R0 - C^+) y0, x_hat = the trim
        "cp": cp if cp is not None else 0,
        "has_est": has_est, "pair_step": pair_step_state(p),
    }
    arrays = [np.zeros(v) if isinstance(v, int) else np.ravel(np.asarray(v, dtype=float))
              for v in (values[f] for f in FIELDS)]
    off = np.cumsum([0] + [a.size for a in arrays])
    buf = np.concatenate(arrays)
    tracked = [design.model.index("output", n) for n in c.reference_names]
    widths = list(record_columns(p, m, no, S, q).values())
    rec_off = np.cumsum([0] + widths[:-1])
    ints = [np.asarray(layout.channel_of, dtype=np.int64), np.asarray(tracked, dtype=np.int64),
            blocks.ravel(), rec_off.astype(np.int64)]
    head = np.zeros(N_HEAD, dtype=np.int64)
    head[[I_P, I_M, I_NO, I_NZ, I_NR, I_S, I_Q, I_NF, I_NSENS, I_N]] = (
        p, m, no, nz, nr, S, q, nf, n_sens, spec.n_steps)
    head[I_IDEAL], head[I_RATE] = int(act.ideal), int(act.rate_limited)
    head[I_FILTER] = int(ev.filter_tau_s > 0)
    head[I_PERSIST] = int(ev.persistence)
    head[I_RULE] = RULE_CODES[ev.isolation_rule]
    head[I_WINDOW] = int(round(ev.isolation_window_s / dt)) if ev.isolation_window_s > 0 else 0
    head[I_ISO_PERSIST] = int(ev.isolation_persistence)
    head[I_SETTLE] = int(round(acc.settle_s / dt))
    head[I_ENABLED] = int(acc.enabled)
    head[I_USE_SMON] = int(s_thr is not None)
    head[I_RESTART] = int(R0 is not None)
    head[I_BANK] = lim.bank_output
    head[I_ALT] = int(spec.has_air_data)
    head[I_NOISY], head[I_HAS_REF], head[I_HAS_EXC] = (
        int(spec.noisy), int(spec.has_reference), int(spec.has_excitation))
    head[I_CI] = 2 * p + 6 + q + m + N_FAULTY_INPUT
    head[I_CR] = sum(widths)
    head[I_SCHED_EVERY] = int(spec.schedule_every)
    head[I_NA], head[I_NV] = len(spec.schedule_axes[0]), len(spec.schedule_axes[1])
    head[I_AIR_NOISY] = int(spec.air_noise_std is not None and bool(np.any(spec.air_noise_std)))
    head[I_AIR_MON] = int(spec.air_monitor_threshold is not None)
    head[I_ADAPTIVE] = int(ev.adaptive_k > 0)
    head[I_CUSUM] = int(ev.cusum)
    head[I_ND] = nd
    head[I_PAIR] = int(acc.sensor_pair_detection and s_thr is not None)
    head[I_PAIR_N] = max(1, int(round(acc.pair_vote_s / dt)))
    head[I_ACT_MON] = int(acc.actuator_monitor_detection)
    int_off = np.cumsum([O_INT + len(INT_FIELDS) + 1] + [a.size for a in ints])
    ip = np.concatenate([head, off, int_off, *ints]).astype(np.int64)
    return buf, ip


def schedulable_values(design: ClosedLoopDesign) -> dict[str, np.ndarray]:
    """A design's schedulable constants (:data:`SCHEDULED`), as :func:`pack` stores them
    (read-only arrays, kept for the design's next runs; the dict is the caller's own)."""
    return dict(_schedulable(design)[0])


#: The design constants :func:`_schedulable` made, by design (see there).
_MADE: dict[int, tuple[weakref.ref, tuple]] = {}


def _schedulable(design: ClosedLoopDesign) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray,
                                                    np.ndarray | None]:
    """The schedulable constants, the observers' block layout, which outputs have an estimate
    without their own sensor (the sensor-pair vote, :func:`ftfc.fdi.residuals.output_estimates`
    over the stacked observers) and ``C^+`` (None without full column rank), made once per
    design: a design is immutable and flies many runs, and making these (pseudo-inverses,
    ranks, the packed tiles) was 1.3-1.7 ms of every JSBSim run's set-up (measured 2026-12-22,
    about 1 % of a 60 s run). The arrays are read-only: :func:`pack` copies them into each run."""
    hit = _MADE.get(id(design))
    if hit is not None and hit[0]() is design:
        return hit[1]
    c = design.controller
    q = len(c.reference_names)
    m = design.model.n_inputs
    W, blocks = pack_blocks(design.observers)
    stacked = design.sensor_bank.observers + design.actuator_bank.observers
    R0 = restart_matrix(design.model.C, stacked)
    est, has_est = output_estimates(design.model.C, stacked, design.model.output_names)
    values = {"W": W, "K": np.array(c.K, dtype=float),
              "G": np.array(c.reference_gain, dtype=float) if q else np.zeros(0),
              "R0": R0 if R0 is not None else np.zeros(0),
              "u0": np.array(np.broadcast_to(np.asarray(c.u0, dtype=float), (m,))),
              "thr": np.array(design.evaluation.vector(design.signature.residuals), dtype=float),
              "est": est,
              "step_peak": np.array(design.signature.step_peak, dtype=float)}
    cp = output_inverse(design.model.C) if R0 is not None else None
    for a in (*values.values(), blocks, has_est) + (() if cp is None else (cp,)):
        a.setflags(write=False)
    made = (values, blocks, has_est, cp)
    key = id(design)
    _MADE[key] = (weakref.ref(design, lambda _, key=key: _MADE.pop(key, None)), made)
    return made


def schedulable_block(design: ClosedLoopDesign) -> np.ndarray:
    """The schedulable constants of a design as one flat row (a row of a schedule's grid)."""
    v = schedulable_values(design)
    return np.concatenate([np.ravel(np.asarray(v[f], dtype=float)) for f in SCHEDULED])


def field(buf: np.ndarray, ip: np.ndarray, name: str) -> np.ndarray:
    """A view of one field of a run's float array (of every run's, along the last axis of a
    batch's (R, L) array)."""
    i = FIELDS.index(name)
    return buf[..., ip[O_F + i]:ip[O_F + i + 1]]


def set_run(buf: np.ndarray, ip: np.ndarray, onset: int, sensor_fault=None,
            altitude_reference_ft: float = 0.0) -> None:
    """A run's own data (:func:`set_runs` for one run, into its float array ``buf``)."""
    set_runs(field(buf, ip, "misc")[np.newaxis], [onset], [sensor_fault], altitude_reference_ft)


def set_runs(misc: np.ndarray, onsets, sensor_faults, altitude_reference_ft: float = 0.0) -> None:
    """Each run's own data, into its row of ``misc`` (R, the ``misc`` field of its float
    array): the fault onset sample (splits residual peaks and decisions), the sensor fault
    ``(output index, kind, magnitude, redundant)`` (``redundant``: of the pair's redundant
    sensor, else of the primary) or None, and the altitude the altitude-loss limit counts from
    [ft] (where the plant gives air data)."""
    onsets = np.asarray(onsets, dtype=float)
    misc[:, M_ONSET] = onsets
    misc[:, M_H0] = altitude_reference_ft
    rows = [r for r, f in enumerate(sensor_faults) if f is not None]
    if rows:
        j, kind, mag, redundant = zip(*(sensor_faults[r] for r in rows))
        misc[rows, M_S_CODE] = [SENSOR_FAULT_CODES[k] for k in kind]
        misc[rows, M_S_J] = j
        misc[rows, M_S_ONSET] = onsets[rows]
        misc[rows, M_S_MAG] = mag
        misc[rows, M_S_REDUNDANT] = [1.0 if x else 0.0 for x in redundant]
