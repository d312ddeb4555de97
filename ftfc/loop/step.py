"""The per-sample step of the fault-tolerant closed loop: written once, compiled, any plant.

:func:`step` does, for ONE run and ONE sample, everything the closed loop computes between two
plant steps, for any numbers of outputs, inputs, actuators and observers:

1. it finishes the previous sample with what the plant reached: the measured actuator
   positions and effective deflections go into the previous record row, the actuator position
   monitor compares them with the healthy replica (:mod:`ftfc.ftc.accommodation`), and the
   divergence limits are checked (bank angle, altitude loss, non-finite or far out of range);
2. the sensors (:func:`ftfc.plant.sensors.measure`: seeded noise, the sensor fault on the
   primary), the sensor-pair comparison, the selection of primary or redundant readings, and
   by option the pair as a detector voted by analytical redundancy (:func:`pair_vote`);
3. the controller ``u = u0 - K y + G r (+ excitation)`` on deviations from the trim point;
4. the segment commands ``a_k u_i`` and the healthy actuator replica
   (:func:`ftfc.plant.actuators.actuator_step`), summed per channel: the input the observers
   take as known, so only a deviation from healthy actuator behaviour shows in the residuals;
   beside it the measured inputs the plant reports (``B_measured`` of the model: the yaw
   moment of the engines' thrust), as deviations from their trim values;
5. both observer banks, the residual filter and norms (:func:`ftfc.fdi.residuals.bank_step`);
6. the options adaptive thresholds and CUSUM (:func:`ftfc.fdi.evaluation.accumulate`),
   thresholds and persistence (:func:`ftfc.fdi.evaluation.evaluate`), the residual peaks
   before and after the fault onset;
7. the supervisor (:func:`ftfc.ftc.accommodation.supervise`), stepped only when a residual
   fires, a decision is under way or, by option, a sensor pair or an actuator's position
   monitor flags (:func:`monitor_flag`); its reconfiguration acts from the next sample;
8. the tracking error and the record row.

Drivers decide how many runs and which plant: :mod:`ftfc.loop.batch` advances many runs of the
linear plant inside compiled code, :data:`ftfc.core.jit.LANES` runs side by side in each step
(lanes, below) and the groups in parallel; :mod:`ftfc.loop.jsbsim` advances one run of the
JSBSim plant from Python through :func:`advance` (one lane).

**Lanes.** The step computes ``L`` runs at once, each in its own lane of every field: value
``i`` of lane ``l`` of a field at offset ``o`` is ``b[(o + i) * L + l]`` (``L = 1``: a run's
plain array). ``L`` is a constant of each driver (1 for JSBSim, :data:`ftfc.core.jit.LANES`
for the batch), so every lane loop is unrolled, and since each reads its lanes before it
writes any (through a :func:`ftfc.core.jit.scratch`) the compiler packs the lanes' same
operation into vector instructions (LLVM's SLP vectoriser, turned on in :mod:`ftfc.core.jit`).
Each lane does exactly the operations one run does, in the same order, so a run's numbers are
the same to the bit in either driver and in any lane.
What differs per run (a fault's onset, whether the observers restart, which lanes fly on, whose
supervisor runs) is a per-lane value or a bit of a lane mask. A batch's lanes fly one design,
so unless it is scheduled the observers' matrices (480 values a lane for the paper's six) are
read once from a one-lane copy and broadcast to the lanes, not streamed from every lane at
every sample (1.17 x on 1,000 paper runs, measured 2026-12-25). The supervisor runs for one lane
at a time, on strided views of that lane's fields. A run's data live in one flat
float array (the fields of :data:`ftfc.loop.layout.FIELDS`, offsets in the shared integer array
``ip``; :func:`ftfc.loop.layout.pack` builds both), so the
design's matrices are plain inputs of the step: a driver may overwrite them between samples
(scheduled designs). The per-sample functions address vectors by offset into that array
(``b[o + i]``) rather than by array views: numba reference-counts every view it creates or
passes, which costs more than the arithmetic of a sample (measured: 1.7 us a sample with views,
against the arithmetic's few hundred ns). The supervisor, which runs only on the samples where
something fires, takes views.
"""

from __future__ import annotations

import numba
import numpy as np

from ftfc.core.jit import borrowed, fma, jit, lane_view, put, scratch, unchecked, unchecked_row
from ftfc.fdi.evaluation import accumulate, evaluate
from ftfc.fdi.isolation import pair_vote as vote_pairs
from ftfc.fdi.residuals import bank_step
from ftfc.ftc.accommodation import (SV_BLANK_UNTIL, SV_DETECTED, SV_IDLE, SV_LABEL, SV_PENDING,
                                    SV_QUIET_UNTIL, monitor_flagged, monitor_isolate,
                                    pair_detected, pair_isolate, supervise, supervisor_rest)
from ftfc.ftc.schedule import blend
from ftfc.loop.layout import (CODE_ALTITUDE, CODE_BANK, CODE_DECIDE, CODE_NON_FINITE, CODE_OK,
                              CODE_STATE_LIMIT, CODE_STEP_FAILED, F_ACT, F_ACT_COEF, F_AIR_MISM,
                              F_AIR_P, F_AIR_R, F_AIR_SWITCHED, F_AIR_THR, F_AIR_TRUE, F_AIR_U,
                              F_CG, F_CG_PEAK, F_CMD, F_COS, F_COUNT, F_CP, F_CUSUM_H, F_D_TRIM,
                              F_EST, F_EST_MS, F_FIRED, F_FZ, F_G, F_GAINS, F_HANDLED, F_HAS_EST,
                              F_HELD, F_INP, F_K, F_MISC, F_MISM, F_MS, F_NORMS, F_OWN,
                              F_PAIR_STEP, F_PEAK_AFTER, F_PEAK_BEFORE, F_R0, F_SCAL, F_SEG,
                              F_SENS, F_SMISM, F_STEP_PEAK, F_SV, F_SWITCHED, F_S_THR, F_THR,
                              F_THR_EFF, F_U, F_U0, F_UEFF_TRIM, F_UNION, F_U_KNOWN, F_VOTE_N,
                              F_VOTE_P, F_VOTE_R, F_W, F_WMAX, F_WORK, F_Y_P, F_Y_R, F_Y_TRIM,
                              F_Y_TRUE, F_Y_U, F_Z, I_ACT_MON, I_ADAPTIVE, I_AIR_MON, I_AIR_NOISY,
                              I_ALT, I_BANK, I_CUSUM, I_ENABLED, I_FILTER, I_HAS_EXC, I_HAS_REF,
                              I_IDEAL, I_ISO_PERSIST, I_M, I_N, I_NA, I_ND, I_NO, I_NOISY, I_NSENS,
                              I_NV, I_NZ, I_P, I_PAIR, I_PAIR_N, I_PERSIST, I_Q, I_RATE, I_RESTART,
                              I_RULE, I_S, I_SCHED_EVERY, I_SETTLE, I_USE_SMON, I_WINDOW,
                              M_ACT_FLAG, M_AIR_SWITCHED, M_AIR_SWITCH_STEP, M_DET_AFTER, M_FIRED,
                              M_H0, M_ISO_AFTER, M_ISO_AFTER_FAULT, M_ONSET, M_PAIR, M_PAIR_NEW,
                              M_PAIR_PRIMARY, M_PAIR_VOTE, M_PAIR_VOTE_SENSOR, M_RUNSUM, M_STOP,
                              M_S_CODE, M_S_J, M_S_MAG, M_S_ONSET, M_S_REDUNDANT, NO_AXES, O_F,
                              O_INT, R_AIR, R_AIR_USED, R_BANK, R_DETECTED, R_FIRED_BITS, R_GAINS,
                              R_LABEL, R_NORMS, R_REFERENCE, R_SEGMENTS, R_SWITCHED, R_TRACK,
                              R_U_CMD, R_U_EFF, R_U_KNOWN, R_Y_PRIMARY, R_Y_REDUNDANT, R_Y_USED,
                              S_AD_ALPHA, S_AD_K, S_C_REF, S_DT, S_F_ALPHA, S_MAX_BANK, S_MAX_LOSS,
                              S_MON_THR, S_M_ALPHA, S_STATE_LIMIT, S_V_ALPHA)
from ftfc.plant.actuators import actuator_step
from ftfc.plant.sensors import measure

__all__ = ["step", "decide", "conclude", "advance", "decide_sample", "packed_run",
           "advance_packed", "decide_packed", "packed_offset", "PACKED_PARTS", "N_TAIL",
           "PACKED_SIGNATURE", "fv"]


@jit(inline="always")
def fv(b, ip, f, L, l):
    """Field ``f`` (an ``F_*`` index) of lane ``l`` of a run's float array of ``L`` lanes, as
    a strided view (for the supervisor) that holds no reference to the array
    (:func:`ftfc.core.jit.lane_view`)."""
    lo = ip[O_F + f]
    return lane_view(b, lo * L + l, ip[O_F + f + 1] - lo, L)


@jit(inline="always")
def _rc(ip, block):
    """First column of record block ``block`` (an ``R_*`` index)."""
    return ip[ip[O_INT + 3] + block]


@jit(inline="always")
def limits(b, ip, p, L, l):
    """The divergence limits of lane ``l`` after a plant step (the plant's reads in the
    ``inp`` field): ``CODE_OK`` or why the run stops (the step failed; an output not finite or
    beyond the state limit; the bank angle; the altitude loss)."""
    o = O_F
    inp, scal, misc, y_trim = ip[o + F_INP], ip[o + F_SCAL], ip[o + F_MISC], ip[o + F_Y_TRIM]
    if b[inp * L + l] == 0.0:
        return CODE_STEP_FAILED
    for i in range(p):
        y = b[(inp + 1 + i) * L + l]
        if not np.isfinite(y):
            return CODE_NON_FINITE
        if abs(y - b[(y_trim + i) * L + l]) > b[(scal + S_STATE_LIMIT) * L + l]:
            return CODE_STATE_LIMIT
    bank = ip[I_BANK]
    if bank >= 0 and abs(b[(inp + 1 + bank) * L + l]) > b[(scal + S_MAX_BANK) * L + l]:
        return CODE_BANK
    if ip[I_ALT] != 0 and (b[(misc + M_H0) * L + l] - b[(inp + 1 + p) * L + l]
                           > b[(scal + S_MAX_LOSS) * L + l]):
        return CODE_ALTITUDE
    return CODE_OK


@jit(inline="always")
def finish(k, b, ip, prev, p, m, S, L, live):
    """Finish sample ``k - 1`` with what the plant reached (in the ``inp`` field): its record
    row ``prev`` gets the measured segment positions and effective deflections, the
    actuator position monitor compares them with the healthy replica, and the divergence
    limits are checked (:func:`limits`) for the lanes in ``live`` (bit ``l``: lane ``l``).
    Returns the lanes that stop (their ``CODE_*`` in ``misc[M_STOP]``). ``p, m, S``: the
    numbers of outputs, inputs and actuators (as ``ip`` holds them); ``L`` lanes."""
    o = O_F
    inp, scal, misc = ip[o + F_INP], ip[o + F_SCAL], ip[o + F_MISC]
    mism, expected = ip[o + F_MISM], ip[o + F_ACT] + 3 * S
    ueff_trim = ip[o + F_UEFF_TRIM]
    c_ueff = inp + 1 + p + 3
    c_seg = c_ueff + m
    r_seg, r_eff = _rc(ip, R_SEGMENTS), _rc(ip, R_U_EFF)
    a = b[(scal + S_M_ALPHA) * L]
    t = scratch()  # each loop reads into it, then writes (see ftfc.core.jit.scratch)
    for i in range(S):
        mi = (mism + i) * L
        for l in range(L):
            x = b[(c_seg + i) * L + l]
            t[l] = x
            t[L + l] = fma(a, abs(x - b[(expected + i) * L + l]) - b[mi + l], b[mi + l])
        put(prev, (r_seg + i) * L, t, 0, L)
        put(b, mi, t, 1, L)
    for i in range(m):
        for l in range(L):
            t[l] = b[(c_ueff + i) * L + l] - b[(ueff_trim + i) * L + l]
        put(prev, (r_eff + i) * L, t, 0, L)
    stopped = 0
    for l in range(L):
        if (live >> l) & 1:
            code = limits(b, ip, p, L, l)
            if code != CODE_OK:
                b[(misc + M_STOP) * L + l] = code
                stopped |= 1 << l
    return stopped


@jit(inline="always")
def pair_vote(k, b, ip, fresh, p, L=1, l=0):
    """The sensor-pair comparison as a detector (``[accommodation] sensor_pair_detection``):
    :func:`ftfc.fdi.isolation.pair_vote` on lane ``l``'s fields, its decision in ``misc``
    (``M_PAIR``, ``M_PAIR_PRIMARY``, ``M_PAIR_NEW``). ``fresh``: the observers restart at
    this sample (their state is no estimate yet)."""
    o = O_F
    misc, scal = ip[o + F_MISC], ip[o + F_SCAL]
    pair, primary, new = vote_pairs(
        k, b, ip[o + F_Y_P], ip[o + F_Y_R], ip[o + F_Y_U], ip[o + F_Z], ip[o + F_SMISM],
        ip[o + F_S_THR], ip[o + F_VOTE_P], ip[o + F_VOTE_R], ip[o + F_VOTE_N],
        ip[o + F_EST_MS], ip[o + F_EST], ip[o + F_HAS_EST], ip[o + F_HANDLED], ip[o + F_PAIR_STEP],
        p, ip[I_NZ],
        ip[I_PAIR_N], b[(scal + S_AD_ALPHA) * L + l], b[(scal + S_V_ALPHA) * L + l],
        k >= b[(ip[o + F_SV] + SV_BLANK_UNTIL) * L + l], fresh, k < b[(misc + M_ONSET) * L + l],
        L, l)
    b[(misc + M_PAIR) * L + l] = pair
    b[(misc + M_PAIR_PRIMARY) * L + l] = primary
    b[(misc + M_PAIR_NEW) * L + l] = new


@jit(inline="always")
def monitor_flag(k, b, ip, S, L=1, l=0):
    """The actuator position monitor as a detector (``[accommodation]
    actuator_monitor_detection``): :func:`ftfc.ftc.accommodation.monitor_flagged` outside a
    settling time, in lane ``l``'s ``misc[M_ACT_FLAG]`` (-1: none)."""
    o = O_F
    flag = -1
    if k >= b[(ip[o + F_SV] + SV_BLANK_UNTIL) * L + l]:
        flag = monitor_flagged(b, ip[o + F_GAINS], ip[o + F_HANDLED] + ip[I_NSENS],
                               ip[o + F_MISM], ip, ip[O_INT], S,
                               b[(ip[o + F_SCAL] + S_MON_THR) * L + l], L, l)
    b[(ip[o + F_MISC] + M_ACT_FLAG) * L + l] = flag


@jit
def sample(k, b, ip, noise, shared, cs, fault_noise, c_fault, row, grid, axes, common, p, m, no,
           S, q, L, live):
    """Sample ``k`` of ``L`` lanes from the plant's reads in the ``inp`` field (see the module
    docstring): ``noise`` (2p + 6 a lane, laid out like the run's array) this sample's scaled
    noise of the primary and redundant sensors, then of the primary and redundant air-data
    sensors, ``shared[cs:]`` (q + m, ...) its reference and excitation (the same for every
    lane), ``fault_noise[c_fault + l]`` lane ``l``'s standard-normal draw of a noise fault,
    ``row`` its record row (rows of the drivers' arrays, :func:`step`; column ``c`` of lane
    ``l`` at ``c * L + l``); ``grid`` and ``axes``: a scheduled run's grid
    (:mod:`ftfc.ftc.schedule`). The channel commands are left in the ``cmd`` field. Returns
    the lanes of ``live`` whose supervisor must run (bit ``l``: then :func:`decide` finishes
    lane ``l``'s sample); the others are concluded. ``common``: the run's float array as packed
    (one lane) when every lane flies the same design constants (a batch of one design, not
    scheduled: the observers then read their matrices there, once for all lanes,
    :func:`ftfc.core.jit.tile_common`), else empty; the JSBSim driver (one lane) passes its
    run's array. ``p, m, no, S, q``: the numbers of outputs, inputs, residuals, actuators and
    tracked outputs.

    Its own compiled function, one for each number of lanes (``L`` a literal constant, so its
    lane loops unroll as they did inlined): inlined into its callers, numba copied its whole
    intermediate code at each level of inlining, about 30 s a level (the JSBSim driver's
    entry point compiled in 2 minutes, 94 s of it inlining; measured 2026-12-24)."""
    numba.literally(L)
    o = O_F
    inp, scal, misc, sv = ip[o + F_INP], ip[o + F_SCAL], ip[o + F_MISC], ip[o + F_SV]
    y_true, y_p, y_r, y_u = ip[o + F_Y_TRUE], ip[o + F_Y_P], ip[o + F_Y_R], ip[o + F_Y_U]
    dt = b[(scal + S_DT) * L]
    ch_of = ip[O_INT]
    a = b[(scal + S_M_ALPHA) * L]
    first = k == 0
    fresh = 0  # the lanes whose observers restart at this sample
    before = 0  # the lanes before their fault's onset
    for l in range(L):
        if first or b[(sv + SV_PENDING) * L + l] != 0.0:
            fresh |= 1 << l
        if k < b[(misc + M_ONSET) * L + l]:
            before |= 1 << l
    t = scratch()  # each lane loop reads into it, then writes (see ftfc.core.jit.scratch)
    # ---- air-data sensors (altitude, KCAS, Mach: a primary and a redundant each; a fault of
    # air-data sensor i is sensor fault p + i), their pair monitor, the readings in use
    air_t, air_p, air_r, air_u = ip[o + F_AIR_TRUE], ip[o + F_AIR_P], ip[o + F_AIR_R], ip[o + F_AIR_U]
    air_mism, air_sw, air_thr = ip[o + F_AIR_MISM], ip[o + F_AIR_SWITCHED], ip[o + F_AIR_THR]
    for i in range(3):
        for l in range(L):
            t[l] = b[(inp + 1 + p + i) * L + l]
        put(b, (air_t + i) * L, t, 0, L)
    measure(k, b, air_t, air_p, air_r, ip[o + F_HELD] + 1, 3, noise, 2 * p,
            ip[I_AIR_NOISY] != 0, misc + M_S_CODE, misc + M_S_J, misc + M_S_ONSET,
            misc + M_S_MAG, -1, p, fault_noise, c_fault, dt, L)
    r_air_u = _rc(ip, R_AIR_USED)
    air_mon = ip[I_AIR_MON] != 0
    for i in range(3):
        mi, sw = (air_mism + i) * L, (air_sw + i) * L
        for l in range(L):
            ap, ar = b[(air_p + i) * L + l], b[(air_r + i) * L + l]
            t[l] = fma(a, abs(ap - ar) - b[mi + l], b[mi + l])
        put(b, mi, t, 0, L)
        if air_mon:
            for l in range(L):
                if (b[sw + l] == 0.0 and b[mi + l] > b[(air_thr + i) * L + l]
                        and b[(misc + M_AIR_SWITCH_STEP) * L + l] < 0.0):
                    b[sw + l] = 1.0  # the pair disagrees: the redundant air-data sensor from now
                    b[(misc + M_AIR_SWITCH_STEP) * L + l] = k
                    b[(misc + M_AIR_SWITCHED) * L + l] = i
        for l in range(L):
            t[l] = b[(air_r + i) * L + l] if b[sw + l] != 0.0 else b[(air_p + i) * L + l]
        put(b, (air_u + i) * L, t, 0, L)
        put(row, (r_air_u + i) * L, t, 0, L)
    # ---- a scheduled design: its constants interpolated on the air data in use
    every = ip[I_SCHED_EVERY]
    if every > 0 and k % every == 0:
        o_w = ip[o + F_W]
        for l in range(L):
            blend(b, o_w, ip[o + F_STEP_PEAK + 1] - o_w, grid, axes, ip[I_NA], ip[I_NV],
                  b[air_u * L + l], b[(air_u + 1) * L + l], L, l)
    # ---- sensors, sensor-pair comparison, selection
    y_trim, smism, switched = ip[o + F_Y_TRIM], ip[o + F_SMISM], ip[o + F_SWITCHED]
    r_yu, r_yp, r_yr = _rc(ip, R_Y_USED), _rc(ip, R_Y_PRIMARY), _rc(ip, R_Y_REDUNDANT)
    for i in range(p):
        for l in range(L):
            t[l] = b[(inp + 1 + i) * L + l] - b[(y_trim + i) * L + l]
        put(b, (y_true + i) * L, t, 0, L)
        put(row, i * L, t, 0, L)
    measure(k, b, y_true, y_p, y_r, ip[o + F_HELD], p, noise, 0, ip[I_NOISY] != 0,
            misc + M_S_CODE, misc + M_S_J, misc + M_S_ONSET, misc + M_S_MAG,
            misc + M_S_REDUNDANT, 0, fault_noise, c_fault, dt, L)
    for i in range(p):
        si = (smism + i) * L
        for l in range(L):
            yp, yr = b[(y_p + i) * L + l], b[(y_r + i) * L + l]
            t[l] = fma(a, abs(yp - yr) - b[si + l], b[si + l])
            t[L + l] = yr if b[(switched + i) * L + l] != 0.0 else yp
            t[2 * L + l] = yp
            t[3 * L + l] = yr
        put(b, si, t, 0, L)
        put(b, (y_u + i) * L, t, 1, L)
        put(row, (r_yu + i) * L, t, 1, L)
        put(row, (r_yp + i) * L, t, 2, L)
        put(row, (r_yr + i) * L, t, 3, L)
    if ip[I_PAIR] != 0:
        for l in range(L):
            pair_vote(k, b, ip, (fresh >> l) & 1 != 0, p, L, l)
    # ---- controller: u = u0 - K y + G r (+ excitation)
    K, G, u, u0, cmd = ip[o + F_K], ip[o + F_G], ip[o + F_U], ip[o + F_U0], ip[o + F_CMD]
    has_ref, has_exc = ip[I_HAS_REF] != 0, ip[I_HAS_EXC] != 0
    r_u, r_ref = _rc(ip, R_U_CMD), _rc(ip, R_REFERENCE)
    for i in range(m):
        ui, ci = (u + i) * L, (cmd + i) * L
        for l in range(L):
            t[l] = 0.0  # K y
        for j in range(p):
            yj, kij = (y_u + j) * L, (K + i * p + j) * L
            for l in range(L):
                t[l] = fma(b[yj + l], b[kij + l], t[l])
        for l in range(L):
            t[l] = b[(u0 + i) * L + l] - t[l]
        if has_ref and q > 0:
            for l in range(L):
                t[L + l] = 0.0  # G r
            for j in range(q):
                rj, gij = shared[cs + j], (G + i * q + j) * L
                for l in range(L):
                    t[L + l] = fma(rj, b[gij + l], t[L + l])
            for l in range(L):
                t[l] = t[l] + t[L + l]
        if has_exc:
            e = shared[cs + q + i]
            for l in range(L):
                t[l] = t[l] + e
        put(b, ui, t, 0, L)
        put(b, ci, t, 0, L)
        put(row, (r_u + i) * L, t, 0, L)
    for j in range(q):
        x = shared[cs + j] if has_ref else 0.0
        for l in range(L):
            row[(r_ref + j) * L + l] = x
    # ---- segment commands a_k u_i, healthy replica, known channel input
    seg, gains, act, uk = ip[o + F_SEG], ip[o + F_GAINS], ip[o + F_ACT], ip[o + F_U_KNOWN]
    for i in range(S):
        ui, gi = (u + ip[ch_of + i]) * L, (gains + i) * L
        for l in range(L):
            t[l] = b[ui + l] * b[gi + l]
        put(b, (seg + i) * L, t, 0, L)
    actuator_step(b, seg, b, act, b, ip[o + F_ACT_COEF], S, ip[I_IDEAL] != 0, ip[I_RATE] != 0,
                  L)
    expected = act + 3 * S
    for i in range(m):
        for l in range(L):
            b[(uk + i) * L + l] = 0.0
    for i in range(S):
        ki, ei = (uk + ip[ch_of + i]) * L, (expected + i) * L
        for l in range(L):
            t[l] = b[ki + l] + b[ei + l]
        put(b, ki, t, 0, L)
    nd = ip[I_ND]  # the measured inputs (in ``inp`` after the segments), known to the observers
    d_trim = ip[o + F_D_TRIM]
    for j in range(nd):
        for l in range(L):
            t[l] = b[(inp + 1 + p + 3 + m + S + j) * L + l] - b[(d_trim + j) * L + l]
        put(b, (uk + m + j) * L, t, 0, L)
    r_uk = _rc(ip, R_U_KNOWN)
    for i in range(m):
        for l in range(L):
            t[l] = b[(uk + i) * L + l]
        put(row, (r_uk + i) * L, t, 0, L)
    # ---- both banks: residual norms, observer update. At the first sample the observers
    # start at the trim the run starts at (x_hat = 0: z = -H S y0) and the filter at 0, its
    # fault-free mean, so the residual is the steady fault-free one from the first sample
    # (starting from the first measurement, x_hat = y0, put that sample's sensor noise into the
    # estimate: a start-up transient up to 0.76 x threshold at 35,000 ft, issue 13). After a
    # reconfiguration they restart from the state that matches the measurements now in use
    # (z = R0 y: the residual starts at zero) and the filter from the residual.
    norms = ip[o + F_NORMS]
    bank_step(b, y_u, uk, ip[o + F_Z], ip[o + F_W], ip[o + F_R0], ip[o + F_FZ],
              ip[o + F_WORK], norms, ip, ip[O_INT + 2], no, p, m + nd,
              fresh if ip[I_RESTART] != 0 else 0, 0 if first else fresh, ip[I_FILTER] != 0,
              b[(scal + S_F_ALPHA) * L], ip[o + F_CP], first, L, unchecked(common),
              common.size > 0)
    for l in range(L):
        b[(sv + SV_PENDING) * L + l] = 0.0
    # ---- evaluation: adaptive thresholds and CUSUM (options), thresholds, persistence, peaks
    thr_eff, cg, cusum = ip[o + F_THR_EFF], ip[o + F_CG], ip[I_CUSUM] != 0
    accumulate(b, norms, ip[o + F_THR], thr_eff, ip[o + F_MS], cg, ip[o + F_CG_PEAK], no,
               ip[I_ADAPTIVE] != 0, b[(scal + S_AD_ALPHA) * L], b[(scal + S_AD_K) * L], cusum,
               b[(scal + S_C_REF) * L], dt, fresh, before, L)
    evaluate(b, norms, thr_eff, ip[o + F_COUNT], ip[o + F_FIRED], no, ip[I_PERSIST], cusum, cg,
             ip[o + F_CUSUM_H], L, misc + M_FIRED)
    pk_after, pk_before = ip[o + F_PEAK_AFTER], ip[o + F_PEAK_BEFORE]
    r_norm = _rc(ip, R_NORMS)
    for i in range(no):
        for l in range(L):
            x = b[(norms + i) * L + l]
            pi = ((pk_before if (before >> l) & 1 else pk_after) + i) * L + l
            t[l] = x
            t[L + l] = x if x > b[pi] else b[pi]
        put(row, (r_norm + i) * L, t, 0, L)
        for l in range(L):
            b[((pk_before if (before >> l) & 1 else pk_after) + i) * L + l] = t[L + l]
    r_bits = _rc(ip, R_FIRED_BITS)
    for l in range(L):
        t[l] = b[(misc + M_FIRED) * L + l]
    put(row, r_bits * L, t, 0, L)
    conclude(k, b, ip, shared, cs, row, p, S, q, L)
    # ---- the supervisor only when something fires or a decision is under way
    if ip[I_ACT_MON] != 0:
        for l in range(L):
            monitor_flag(k, b, ip, S, L, l)
    r_det, r_label = _rc(ip, R_DETECTED), _rc(ip, R_LABEL)
    decide_lanes = 0
    for l in range(L):
        if ((live >> l) & 1 and (
                b[(misc + M_FIRED) * L + l] != 0.0 or b[(sv + SV_IDLE) * L + l] == 0.0
                or b[(misc + M_PAIR) * L + l] >= 0.0 or b[(misc + M_PAIR_NEW) * L + l] >= 0.0
                or b[(misc + M_ACT_FLAG) * L + l] >= 0.0)
                and k >= b[(sv + SV_QUIET_UNTIL) * L + l]):
            decide_lanes |= 1 << l
    for l in range(L):
        row[r_det * L + l] = 0.0
    for l in range(L):
        row[r_label * L + l] = -1.0
    return decide_lanes


@jit(inline="always")
def conclude(k, b, ip, shared, cs, row, p, S, q, L):
    """The end of sample ``k`` of every lane: the tracking error (of the tracked outputs, else
    of every output; references ``shared[cs:]``) and the rest of the record row ``row`` (the
    gains and switched sensors as they are before the supervisor: :func:`decide` writes them
    again for its lane)."""
    o = O_F
    inp, scal, misc = ip[o + F_INP], ip[o + F_SCAL], ip[o + F_MISC]
    y_true = ip[o + F_Y_TRUE]
    tracked = ip[O_INT + 1]
    t = scratch()
    for l in range(L):
        t[l] = 0.0
    if ip[I_HAS_REF] != 0:
        for j in range(q):
            yj, rj = (y_true + ip[tracked + j]) * L, shared[cs + j]
            for l in range(L):
                e = b[yj + l] - rj
                t[l] = fma(e, e, t[l])
    else:
        for j in range(p):
            yj = (y_true + j) * L
            for l in range(L):
                y = b[yj + l]
                t[l] = fma(y, y, t[l])
    rs = (misc + M_RUNSUM) * L
    dt = b[(scal + S_DT) * L]
    for l in range(L):
        t[l] = fma(t[l], dt, b[rs + l])
    put(b, rs, t, 0, L)
    r_track = _rc(ip, R_TRACK)
    put(row, r_track * L, t, 0, L)
    r_air = _rc(ip, R_AIR)
    for i in range(3):
        for l in range(L):
            t[l] = b[(inp + 1 + p + i) * L + l]
        put(row, (r_air + i) * L, t, 0, L)
    bank = ip[I_BANK]
    r_bank = _rc(ip, R_BANK)
    for l in range(L):
        t[l] = b[(inp + 1 + bank) * L + l] if bank >= 0 else 0.0
    put(row, r_bank * L, t, 0, L)
    record_accommodation(b, ip, row, p, S, L, 0, L)


@jit(inline="always")
def record_accommodation(b, ip, row, p, S, L, lo, hi):
    """The record row's gains of the actuators and switched sensors, of lanes ``lo`` to
    ``hi - 1``."""
    gains, switched = ip[O_F + F_GAINS], ip[O_F + F_SWITCHED]
    r_gain, r_sw = _rc(ip, R_GAINS), _rc(ip, R_SWITCHED)
    t = scratch()
    for i in range(S):
        for l in range(lo, hi):
            t[l] = b[(gains + i) * L + l]
        for l in range(lo, hi):
            row[(r_gain + i) * L + l] = t[l]
    for i in range(p):
        for l in range(lo, hi):
            t[l] = b[(switched + i) * L + l]
        for l in range(lo, hi):
            row[(r_sw + i) * L + l] = t[l]


@jit
def decide(k, b, ip, rec, rk, L, l):
    """The supervisor of lane ``l`` of ``L`` at sample ``k`` (after :func:`sample` asked for
    it), then :func:`conclude`. Its own compiled function: it is called only on the samples
    where something fires, and takes strided views of the lane's fields (:func:`fv`: views
    that count no reference: a call 240 -> 174 ns, measured 2026-12-22 in a compiled loop on
    a paper run)."""
    sv, misc = fv(b, ip, F_SV, L, l), fv(b, ip, F_MISC, L, l)
    ch_of = borrowed(ip, ip[O_INT], ip[O_INT + 1])  # each segment's channel
    code = int(rec[rk, _rc(ip, R_FIRED_BITS) * L + l])
    iso = supervise(k, fv(b, ip, F_FIRED, L, l), code, fv(b, ip, F_NORMS, L, l),
                    fv(b, ip, F_THR, L, l), fv(b, ip, F_SENS, L, l), fv(b, ip, F_OWN, L, l),
                    fv(b, ip, F_STEP_PEAK, L, l), ip[I_NSENS],
                    ch_of, ip[I_RULE], ip[I_WINDOW], ip[I_ISO_PERSIST],
                    ip[I_SETTLE], ip[I_ENABLED] != 0, b[(ip[O_F + F_SCAL] + S_MON_THR) * L + l],
                    ip[I_USE_SMON] != 0, fv(b, ip, F_S_THR, L, l), sv, fv(b, ip, F_UNION, L, l),
                    fv(b, ip, F_WMAX, L, l), fv(b, ip, F_HANDLED, L, l), fv(b, ip, F_GAINS, L, l),
                    fv(b, ip, F_SWITCHED, L, l), fv(b, ip, F_MISM, L, l),
                    fv(b, ip, F_SMISM, L, l), fv(b, ip, F_COUNT, L, l), fv(b, ip, F_COS, L, l))
    if misc[M_PAIR_NEW] >= 0.0 or misc[M_PAIR] >= 0.0:  # a sensor pair disagrees: detected
        pair_detected(k, sv)
    if misc[M_PAIR] >= 0.0 and iso < 0:  # ... and its vote decided: isolated
        primary = misc[M_PAIR_PRIMARY] != 0.0
        iso = pair_isolate(k, int(misc[M_PAIR]), primary, ip[I_SETTLE], ip[I_ENABLED] != 0, sv,
                           fv(b, ip, F_HANDLED, L, l), fv(b, ip, F_SWITCHED, L, l),
                           fv(b, ip, F_COUNT, L, l))
        if misc[M_PAIR_VOTE] < 0.0:  # the first vote, for the run's summary
            misc[M_PAIR_VOTE] = 1.0 if primary else 0.0
            misc[M_PAIR_VOTE_SENSOR] = iso
    if misc[M_ACT_FLAG] >= 0.0 and iso < 0:  # an actuator's position monitor flags it
        iso = monitor_isolate(k, int(misc[M_ACT_FLAG]), ch_of, ip[I_NSENS],
                              ip[I_SETTLE], ip[I_ENABLED] != 0, sv, fv(b, ip, F_HANDLED, L, l),
                              fv(b, ip, F_GAINS, L, l), fv(b, ip, F_COUNT, L, l))
    misc[M_PAIR] = misc[M_PAIR_NEW] = misc[M_ACT_FLAG] = -1.0
    supervisor_rest(k, sv)
    if k >= misc[M_ONSET]:
        if misc[M_DET_AFTER] < 0.0 and sv[SV_DETECTED] != 0.0:
            misc[M_DET_AFTER] = k
        if misc[M_ISO_AFTER] < 0.0 and iso >= 0:
            misc[M_ISO_AFTER] = k
            misc[M_ISO_AFTER_FAULT] = iso
    rec[rk, _rc(ip, R_DETECTED) * L + l] = sv[SV_DETECTED]
    rec[rk, _rc(ip, R_LABEL) * L + l] = sv[SV_LABEL]
    record_accommodation(unchecked(b), unchecked(ip), unchecked_row(rec, rk), ip[I_P], ip[I_S],
                         L, l, l + 1)


@jit(inline="always")
def step(k, b, ip, noise, kn, shared, ks, cs, fault_noise, kf, c_fault, rec, rk, rprev, grid,
         axes, common, p, m, no, S, q, L, live):
    """One step of ``L`` lanes (runs side by side) of which ``live`` fly on (bit ``l``: lane
    ``l``): :func:`finish` sample ``k - 1`` (if ``k > 0``, into record row ``rec[rprev]``),
    then :func:`sample` ``k`` (if ``k < n_steps`` and a lane flies on, into row ``rec[rk]``,
    with its noise ``noise[kn]``, its reference and excitation from column ``cs`` of
    ``shared[ks]`` and its fault noise from column ``c_fault`` of ``fault_noise[kf]``; the rows
    are C-contiguous 2-D arrays). Returns ``(stopped, decide)``: the lanes that stopped
    (their ``CODE_*`` in ``misc[M_STOP]``) and those whose supervisor must run
    (:func:`decide`, before the plant steps). ``p, m, no, S, q``: the dimensions (as ``ip``
    holds them). Both drivers pass them as run-time integers, so one compiled step serves
    every model shape: compiled with them as literal constants the batch flew 1.4-1.5 x
    faster on 2026-12-22 (before the vectoriser was on, four lanes), no faster on 2026-12-25
    (sixteen lanes; 1,000 paper runs). ``common``: the lanes' common values (one lane, see
    :func:`sample`). ``L`` is a constant of each
    driver (1: the JSBSim driver; :data:`ftfc.core.jit.LANES`: the batch driver), so the
    compiler unrolls each lane loop into vector instructions. The run's float array, ``ip``
    and the rows are read through raw pointers (:func:`ftfc.core.jit.unchecked`: no
    wrap-around of negative indices, none of which the step ever forms)."""
    stopped = step_finish(k, b, ip, rec, rprev, p, m, S, L, live)
    return stopped, step_sample(k, b, ip, noise, kn, shared, ks, cs, fault_noise, kf, c_fault,
                                rec, rk, grid, axes, common, p, m, no, S, q, L, live & ~stopped)


@jit(inline="always")
def step_finish(k, b, ip, rec, rprev, p, m, S, L, live):
    """The first half of :func:`step`: :func:`finish` sample ``k - 1`` (nothing at ``k = 0``);
    returns the lanes that stop. A driver of several lanes takes a stopped run's state here,
    before :func:`step_sample` computes the sample of the lanes flying on."""
    if k == 0:
        return 0
    return finish(k, unchecked(b), unchecked(ip), unchecked_row(rec, rprev), p, m, S, L, live)


@jit(inline="always")
def step_sample(k, b, ip, noise, kn, shared, ks, cs, fault_noise, kf, c_fault, rec, rk, grid,
                axes, common, p, m, no, S, q, L, live):
    """The second half of :func:`step`: :func:`sample` ``k`` of the lanes ``live`` (nothing
    after the last sample or when none flies on); returns the lanes whose supervisor must
    run."""
    ipp = unchecked(ip)
    if k >= ipp[I_N] or live == 0:
        return 0
    return sample(k, unchecked(b), ipp, unchecked_row(noise, kn), unchecked_row(shared, ks), cs,
                  unchecked_row(fault_noise, kf), c_fault, unchecked_row(rec, rk), grid, axes,
                  common, p, m, no, S, q, L, live)


@jit
def advance(k, b, ip, inputs, record, grid, axes):
    """:func:`step` for a driver in Python (the JSBSim loop), one lane: sample ``k`` of the run
    in ``b``, with its per-sample ``inputs`` (n_steps, ci: the scaled noise of the 2p sensors
    and of the 6 air-data sensors, the reference, the excitation, the fault noise), ``record``
    (n_steps + 1, cr; the last row is scratch) and a scheduled run's ``grid`` and ``axes``.
    Returns a ``CODE_*``; after :data:`CODE_DECIDE` call :func:`decide_sample`."""
    p, q, m, N = ip[I_P], ip[I_Q], ip[I_M], ip[I_N]
    kk = k if k < N else N - 1
    c = 2 * p + 6
    stopped, dec = step(k, b, ip, inputs, kk, inputs, kk, c, inputs, kk, c + q + m, record,
                        k if k < N else N, k - 1 if k > 0 else N, grid, axes, b, p, m,
                        ip[I_NO], ip[I_S], q, 1, 1)
    if stopped:
        return int(b[ip[O_F + F_MISC] + M_STOP])
    return CODE_DECIDE if dec else CODE_OK


#: The tail :func:`packed_run` appends to ``ip``: the 7 offsets of its parts in the packed array
#: (``PACKED_PARTS``, and the end), then the inputs' and the record's columns and the grid's shape.
PACKED_PARTS = ("prefix", "buf", "inputs", "record", "grid", "axes")
N_TAIL = len(PACKED_PARTS) + 1 + 4


@jit(inline="always")
def packed_offset(ipx, part):
    """Where part ``part`` (an index of :data:`PACKED_PARTS`; 6: the end) starts in a
    :func:`packed_run` array."""
    return ipx[ipx.size - N_TAIL + part]


def packed_run(buf: np.ndarray, ip: np.ndarray, inputs: np.ndarray, record_columns: int,
               grid: np.ndarray, axes: np.ndarray,
               prefix: np.ndarray = NO_AXES) -> tuple[np.ndarray, np.ndarray]:
    """One run's float array, inputs, record (``n_steps + 1`` rows of ``record_columns``, zero)
    and schedule as ONE array, and ``ip`` with their offsets appended, for
    :func:`advance_packed`: the call from Python then costs three arguments instead of seven
    (measured 0.23 against 0.43 us a call). ``prefix``: a driver's own array, placed first (the
    JSBSim plant's longitudinal hold: it ends right before the run's exchange field, so one
    read fills both). The record is left as the zero pages of the allocation (no copy)."""
    n = inputs.shape[0]
    parts = [prefix, buf, inputs.ravel(), (n + 1) * int(record_columns), grid.ravel(),
             axes.ravel()]
    sizes = [a if isinstance(a, int) else a.size for a in parts]
    off = np.cumsum([0] + sizes)
    big = np.zeros(int(off[-1]))
    for a, lo, hi in zip(parts, off[:-1], off[1:]):
        if not isinstance(a, int):
            big[lo:hi] = a
    tail = np.array([*off, inputs.shape[1], record_columns, grid.shape[0], grid.shape[1]],
                    dtype=np.int64)
    return big, np.concatenate([ip, tail]).astype(np.int64)


#: The one signature of the packed entry points (:func:`advance_packed`, :func:`decide_packed`
#: and a driver's own, e.g. the JSBSim driver's): sample, packed run, its integers.
PACKED_SIGNATURE = (numba.types.int64, numba.types.float64[::1], numba.types.int64[::1])


@jit
def advance_packed(k, big, ipx):
    """:func:`advance` on a :func:`packed_run` array; returns a ``CODE_*``."""
    t = ipx.size - N_TAIL
    o = ipx[t:t + 7]
    ci, cr, gr, gc = ipx[t + 7], ipx[t + 8], ipx[t + 9], ipx[t + 10]
    N = (o[3] - o[2]) // ci
    return advance(k, big[o[1]:o[2]], ipx, big[o[2]:o[3]].reshape((N, ci)),
                   big[o[3]:o[4]].reshape((N + 1, cr)), big[o[4]:o[5]].reshape((gr, gc)),
                   big[o[5]:o[6]])


@jit
def decide_packed(k, big, ipx):
    """:func:`decide_sample` on a :func:`packed_run` array."""
    t = ipx.size - N_TAIL
    o = ipx[t:t + 7]
    ci, cr = ipx[t + 7], ipx[t + 8]
    N = (o[3] - o[2]) // ci
    decide_sample(k, big[o[1]:o[2]], ipx, big[o[2]:o[3]].reshape((N, ci)),
                  big[o[3]:o[4]].reshape((N + 1, cr)))


@jit
def decide_sample(k, b, ip, inputs, record):
    """:func:`decide` for the run of :func:`advance` at sample ``k``."""
    decide(k, b, ip, record, k, 1, 0)


def warm_up() -> None:
    """Load the compiled :func:`advance_packed` and :func:`decide_packed` now (from the on-disk cache,
    or compile them on the first use after an install), e.g. in a new worker process before
    its first run."""
    advance_packed.compile(PACKED_SIGNATURE)
    decide_packed.compile(PACKED_SIGNATURE)
