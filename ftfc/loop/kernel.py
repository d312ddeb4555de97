"""The per-sample work of one closed-loop run, compiled: the JSBSim loop's run-time kernel.

One call of :func:`advance` does everything the closed loop computes between two JSBSim steps
for ONE run: it finishes sample ``k - 1`` with what JSBSim reached (the record row, the
actuator position monitor, the divergence checks), then, for sample ``k``, the sensors
(seeded noise, the sensor fault, the redundant-sensor selection), the controller
``u = u0 - K y + G r (+ excitation)``, the segment allocation, the healthy actuator replica
(JSBSim's Tustin lag, rate limit and clip), the stacked observer banks (residual ``r = My y - Cz
z`` and update ``z' = Ad z + Bu u_known + By y``, eq. 12 and 20-27), the optional residual
filter, the residual norms and the threshold/persistence evaluation. The supervisor
(:class:`ftfc.ftc.accommodation.Supervisor`) stays in Python: the kernel reports a sample on which
a residual fires or a decision is under way, the caller steps the supervisor and writes its
gains and sensor selection back (:class:`KernelRun`).

These are the operations of the batch runtime (:class:`ftfc.loop.runtime.FdiRuntime`,
:class:`ftfc.loop.runtime.Sensors`, :class:`ftfc.core.actuators.ActuatorDynamics`) in the same order
for one run, written as loops so that numba compiles them to machine code: about 0.85 us per
sample (0.3 us of it numba's call) against about 30 us for the same work as small numpy
products driven from Python, next to JSBSim's own 7 us step. Sums run in index order (with
reassociation allowed, so that LLVM may vectorise), so results agree with numpy's to rounding:
``tests/test_runtime_paths.py`` keeps the two paths' numbers within 1e-10 relative and their
decisions equal.

All data travel in two flat arrays built once per run by :class:`KernelRun`, because numba's
call cost grows with every argument (7 arrays cost 0.95 us a call, 2 cost 0.37 us): ``buf``
holds the fields of :data:`FIELDS` (the exchange buffer ``io`` with what the caller read from
JSBSim and the commands it gets back, the mutable state, the constant matrices and
coefficients, the per-sample inputs ``inp``: scaled sensor noise, reference, excitation,
sensor-fault noise, and the record ``rec``, one row per sample); ``ipar`` holds the sample
counter, the dimensions and switches, the offsets of those fields and the integer fields
(channel of each segment, observer of each residual row, tracked outputs).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["advance", "KernelRun", "CODE_OK", "CODE_DECIDE", "CODE_STEP_FAILED",
           "CODE_BANK", "CODE_ALTITUDE", "CODE_NON_FINITE", "SENSOR_KINDS"]

# return codes of advance()
CODE_OK = 0  # sample k computed, nothing to decide
CODE_DECIDE = 1  # sample k computed; a residual fires or a decision is under way: step the supervisor
CODE_STEP_FAILED = 2  # sample k - 1 ended with a failed JSBSim step (k not computed)
CODE_BANK = 3  # sample k - 1: bank angle beyond the limit
CODE_ALTITUDE = 4  # sample k - 1: altitude loss beyond the limit
CODE_NON_FINITE = 5  # sample k - 1: a lateral state is not finite

#: sensor fault kinds of the kernel (index = code; 0 = none)
SENSOR_KINDS = ("none", "bias", "drift", "stuck", "noise")

# ipar: the sample counter, dimensions and switches, then the offset table of the fields of
# ``buf`` (one entry more than fields), then the integer fields and their offset table
I_K, I_P, I_M, I_NZ, I_NR, I_NO, I_S, I_Q = 0, 1, 2, 3, 4, 5, 6, 7
I_PERSIST, I_ONSET, I_SJ, I_SKIND, I_IDEAL, I_RATE, I_FILTER = 8, 9, 10, 11, 12, 13, 14
I_HAS_REF, I_HAS_EXC, I_HAS_NOISE, I_RESTART, I_N, I_CI, I_CR = 15, 16, 17, 18, 19, 20, 21
N_IPAR_HEAD = 22
#: fields of ``buf``, in order: the exchange buffer, the mutable state, the constants, the
#: per-sample inputs (n_steps rows) and the record (n_steps rows)
FIELDS = ("io",
          "z", "zt", "fz", "lag_in", "lag_out", "rate_out", "mism", "smism", "gains", "switched",
          "count", "fired", "peak_before", "peak_after", "x_abs", "expected", "y", "misc",
          "W", "K", "G", "R0", "u0", "thr", "trim", "ca", "cb", "max_step", "lim", "has_lag",
          "scal",
          "inp", "rec")
(F_IO,
 F_Z, F_ZT, F_FZ, F_LAGIN, F_LAGOUT, F_RATEOUT, F_MISM, F_SMISM, F_GAINS, F_SWITCHED, F_COUNT,
 F_FIRED,
 F_PEAKB, F_PEAKA, F_XABS, F_EXPECTED, F_Y, F_MISC,
 F_W, F_K, F_G, F_R0, F_U0, F_THR, F_TRIM, F_CA, F_CB, F_MAXSTEP, F_LIM, F_HASLAG, F_SCAL,
 F_INP, F_REC) = range(len(FIELDS))
#: integer fields (after the offset table in ``ipar``), in order
INT_FIELDS = ("ch_of", "grp", "tracked")
N_CH_OF, N_GRP, N_TRACKED = range(len(INT_FIELDS))
O_F = N_IPAR_HEAD  # offsets of FIELDS in buf
O_INT = O_F + len(FIELDS) + 1  # offsets of INT_FIELDS in ipar
# par "scal": dt, filter alpha, monitor alpha, sensor-fault magnitude, max bank, max altitude
# loss, altitude at trim, aileron and rudder deflections at trim
S_DT, S_ALPHA, S_MON, S_SMAG, S_BANK, S_LOSS, S_H0, S_AIL0, S_RUD0 = range(9)
N_SCAL = 9
# "misc": pending restart, filter started, supervisor idle, held stuck value, running tracking
# sum, quiet until (the supervisor changes nothing on the samples before it)
M_PENDING, M_FSTART, M_IDLE, M_HELD, M_RUNSUM, M_QUIET = range(6)
N_MISC = 6
# io: the JSBSim step's success, then what the caller read after it (the state of sample k
# included), the S segment positions, then the m channel commands of sample k [rad]
IO_OK, IO_BETA, IO_P, IO_R, IO_PHI, IO_H, IO_KCAS, IO_MACH, IO_AIL, IO_RUD = range(10)
IO_SEG = 10


@njit(cache=True, nogil=True, fastmath={"reassoc", "contract"})
def advance(buf, ipar):
    """One sample: finish sample ``k - 1`` (if ``k > 0``) from the reads in ``io``, then
    compute sample ``k`` (if ``k < n_steps``), ``k`` being the counter ``ipar[I_K]``, which
    this call increments. Returns a ``CODE_*``; the channel commands of sample k are in ``io``
    after the segment positions, record row k holds its signals."""
    k = ipar[I_K]
    ipar[I_K] = k + 1
    p, m, nz, nr, no, S, q = (ipar[I_P], ipar[I_M], ipar[I_NZ], ipar[I_NR], ipar[I_NO],
                              ipar[I_S], ipar[I_Q])
    io = buf[ipar[O_F + F_IO]:ipar[O_F + F_IO + 1]]
    o_inp, ci = ipar[O_F + F_INP], ipar[I_CI]
    o_rec, cr = ipar[O_F + F_REC], ipar[I_CR]
    scal = buf[ipar[O_F + F_SCAL]:ipar[O_F + F_SCAL + 1]]
    dt = scal[S_DT]
    misc = buf[ipar[O_F + F_MISC]:ipar[O_F + F_MISC + 1]]
    x_abs = buf[ipar[O_F + F_XABS]:ipar[O_F + F_XABS + 1]]
    expected = buf[ipar[O_F + F_EXPECTED]:ipar[O_F + F_EXPECTED + 1]]
    # record columns: x, y_used, y_primary, y_redundant (p each), u, u_known (m each), norms
    # (no), reference (q), segments (S), u_eff (2), altitude, kcas, mach, |phi|, tracking
    # sum, the fired pattern (bit i = residual i)
    c_yu, c_yp, c_yr = p, 2 * p, 3 * p
    c_u = 4 * p
    c_uk = c_u + m
    c_norm = c_uk + m
    c_ref = c_norm + no
    c_seg = c_ref + q
    c_eff = c_seg + S
    c_h = c_eff + 2
    if k > 0:
        # ---- finish sample k - 1 with what JSBSim reached
        row = buf[o_rec + (k - 1) * cr:o_rec + k * cr]
        for i in range(S):
            row[c_seg + i] = io[IO_SEG + i]
        row[c_eff] = io[IO_AIL] - scal[S_AIL0]
        row[c_eff + 1] = io[IO_RUD] - scal[S_RUD0]
        row[c_h] = io[IO_H]
        row[c_h + 1] = io[IO_KCAS]
        row[c_h + 2] = io[IO_MACH]
        row[c_h + 3] = x_abs[3]
        row[c_h + 4] = misc[M_RUNSUM]
        # actuator position monitor: smoothed |measured - expected| (Supervisor.monitor)
        mism = buf[ipar[O_F + F_MISM]:ipar[O_F + F_MISM + 1]]
        a = scal[S_MON]
        for i in range(S):
            mism[i] += a * (abs(io[IO_SEG + i] - expected[i]) - mism[i])
        if io[IO_OK] == 0.0:
            return CODE_STEP_FAILED
        if abs(x_abs[3]) > scal[S_BANK]:
            return CODE_BANK
        if scal[S_H0] - io[IO_H] > scal[S_LOSS]:
            return CODE_ALTITUDE
        for i in range(4):
            if not np.isfinite(x_abs[i]):
                return CODE_NON_FINITE
    if k >= ipar[I_N]:
        return CODE_OK
    # ---- sample k: sensors (Sensors.measure with SensorFaults.apply)
    row = buf[o_rec + k * cr:o_rec + (k + 1) * cr]
    trim = buf[ipar[O_F + F_TRIM]:ipar[O_F + F_TRIM + 1]]
    xin = buf[o_inp + k * ci:o_inp + (k + 1) * ci]  # scaled noise of the primary and redundant sensors, reference, excitation,
    c_in_ref = 2 * p  # the sensor fault's noise
    c_in_exc = c_in_ref + q
    c_in_fn = c_in_exc + m
    for i in range(4):
        x_abs[i] = io[IO_BETA + i]
        row[i] = x_abs[i] - trim[i]
    noisy = ipar[I_HAS_NOISE] != 0
    for i in range(p):
        row[c_yp + i] = xin[i] + row[i] if noisy else row[i]
        row[c_yr + i] = xin[p + i] + row[i] if noisy else row[i]
    onset = ipar[I_ONSET]
    kind = ipar[I_SKIND]
    if kind != 0 and k >= onset:
        j = c_yp + ipar[I_SJ]
        v = row[j]
        mag = scal[S_SMAG]
        if kind == 1:  # bias
            row[j] = v + mag
        elif kind == 2:  # drift
            row[j] = v + mag * ((k - onset) * dt)
        elif kind == 3:  # stuck at the value of the onset sample
            if k == onset:
                misc[M_HELD] = v
            row[j] = misc[M_HELD]
        else:  # noise
            row[j] = v + mag * xin[c_in_fn]
    # sensor-pair comparison: smoothed |primary - redundant| (Supervisor.monitor_sensors)
    smism = buf[ipar[O_F + F_SMISM]:ipar[O_F + F_SMISM + 1]]
    a_mon = scal[S_MON]
    for i in range(p):
        smism[i] += a_mon * (abs(row[c_yp + i] - row[c_yr + i]) - smism[i])
    switched = buf[ipar[O_F + F_SWITCHED]:ipar[O_F + F_SWITCHED + 1]]
    y = buf[ipar[O_F + F_Y]:ipar[O_F + F_Y + 1]]
    for i in range(p):
        y[i] = row[c_yr + i] if switched[i] != 0.0 else row[c_yp + i]
        row[c_yu + i] = y[i]
    # ---- controller: u = u0 - K y + G r (+ excitation)
    K = buf[ipar[O_F + F_K]:ipar[O_F + F_K + 1]]
    G = buf[ipar[O_F + F_G]:ipar[O_F + F_G + 1]]
    u0 = buf[ipar[O_F + F_U0]:ipar[O_F + F_U0 + 1]]
    has_ref = ipar[I_HAS_REF] != 0
    for i in range(m):
        Ki = K[i * p:(i + 1) * p]  # row slices: index arithmetic LLVM can vectorise
        acc = 0.0
        for j in range(p):
            acc += y[j] * Ki[j]
        ui = u0[i] - acc
        if has_ref and q > 0:
            g = 0.0
            for j in range(q):
                g += xin[c_in_ref + j] * G[i * q + j]
            ui = ui + g
        if ipar[I_HAS_EXC] != 0:
            ui = ui + xin[c_in_exc + i]
        row[c_u + i] = ui
        io[IO_SEG + S + i] = ui
    for j in range(q):
        row[c_ref + j] = xin[c_in_ref + j] if has_ref else 0.0
    # ---- segment commands a_k u_i and the healthy replica (ActuatorDynamics.step)
    gains = buf[ipar[O_F + F_GAINS]:ipar[O_F + F_GAINS + 1]]
    ch_of = ipar[ipar[O_INT + N_CH_OF]:ipar[O_INT + N_CH_OF + 1]]
    lag_in = buf[ipar[O_F + F_LAGIN]:ipar[O_F + F_LAGIN + 1]]
    lag_out = buf[ipar[O_F + F_LAGOUT]:ipar[O_F + F_LAGOUT + 1]]
    rate_out = buf[ipar[O_F + F_RATEOUT]:ipar[O_F + F_RATEOUT + 1]]
    ca, cb = buf[ipar[O_F + F_CA]:ipar[O_F + F_CA + 1]], buf[ipar[O_F + F_CB]:ipar[O_F + F_CB + 1]]
    max_step, lim = buf[ipar[O_F + F_MAXSTEP]:ipar[O_F + F_MAXSTEP + 1]], buf[ipar[O_F + F_LIM]:ipar[O_F + F_LIM + 1]]
    has_lag = buf[ipar[O_F + F_HASLAG]:ipar[O_F + F_HASLAG + 1]]
    ideal, rate_lim = ipar[I_IDEAL] != 0, ipar[I_RATE] != 0
    for i in range(S):
        c = row[c_u + ch_of[i]] * gains[i]
        if ideal:
            expected[i] = c
            continue
        lo = ca[i] * (c + lag_in[i]) + cb[i] * lag_out[i] if has_lag[i] != 0.0 else c
        lag_in[i] = c
        lag_out[i] = lo
        d = lo - rate_out[i]
        if rate_lim:
            ms = max_step[i]
            d = -ms if d < -ms else (ms if d > ms else d)
        ro = rate_out[i] + d
        rate_out[i] = ro
        li = lim[i]
        expected[i] = -li if ro < -li else (li if ro > li else ro)
    for i in range(m):
        row[c_uk + i] = 0.0
    for i in range(S):  # u_known: what healthy actuators deliver per channel
        row[c_uk + ch_of[i]] += expected[i]
    # ---- observer banks (FdiRuntime.monitor): W = [[My, -Cz, 0], [By, Ad, Bu]] over
    # [y, z, u_known] gives the residuals and the next states
    z = buf[ipar[O_F + F_Z]:ipar[O_F + F_Z + 1]]
    zt = buf[ipar[O_F + F_ZT]:ipar[O_F + F_ZT + 1]]
    W = buf[ipar[O_F + F_W]:ipar[O_F + F_W + 1]]
    nc = p + nz + m
    pending = misc[M_PENDING] != 0.0
    if pending and ipar[I_RESTART] != 0:
        R0 = buf[ipar[O_F + F_R0]:ipar[O_F + F_R0 + 1]]  # observer restart z = R0 y after a reconfiguration
        for i in range(nz):
            Ri = R0[i * p:(i + 1) * p]
            acc = 0.0
            for j in range(p):
                acc += Ri[j] * y[j]
            z[i] = acc
    fz = buf[ipar[O_F + F_FZ]:ipar[O_F + F_FZ + 1]]
    filt = ipar[I_FILTER] != 0
    alpha = scal[S_ALPHA]
    grp = ipar[ipar[O_INT + N_GRP]:ipar[O_INT + N_GRP + 1]]
    for i in range(no):
        row[c_norm + i] = 0.0
    for i in range(nr):
        Wy = W[i * nc:i * nc + p]
        Wz = W[i * nc + p:i * nc + p + nz]
        acc = 0.0
        for j in range(p):
            acc += Wy[j] * y[j]
        for j in range(nz):
            acc += Wz[j] * z[j]
        r = acc
        if filt:  # ResidualFilter, restarted at r after a reconfiguration
            if misc[M_FSTART] == 0.0 or pending:
                fz[i] = r
            else:
                fz[i] += alpha * (r - fz[i])
            r = fz[i]
        row[c_norm + grp[i]] += r * r
    if filt:
        misc[M_FSTART] = 1.0
    uk = row[c_uk:c_uk + m]
    for i in range(nz):
        base = (nr + i) * nc
        Wy = W[base:base + p]
        Wz = W[base + p:base + p + nz]
        Wu = W[base + p + nz:base + nc]
        acc = 0.0
        for j in range(p):
            acc += Wy[j] * y[j]
        for j in range(nz):
            acc += Wz[j] * z[j]
        for j in range(m):
            acc += Wu[j] * uk[j]
        zt[i] = acc
    for i in range(nz):
        z[i] = zt[i]
    misc[M_PENDING] = 0.0
    # ---- evaluation (ResidualEvaluator.step): Euclidean norms, threshold and persistence
    thr = buf[ipar[O_F + F_THR]:ipar[O_F + F_THR + 1]]
    count = buf[ipar[O_F + F_COUNT]:ipar[O_F + F_COUNT + 1]]
    fired = buf[ipar[O_F + F_FIRED]:ipar[O_F + F_FIRED + 1]]
    persist = ipar[I_PERSIST]
    fired_any = False
    bits = 0.0
    bit = 1.0
    t_pk = F_PEAKA if k >= onset else F_PEAKB
    pk = buf[ipar[O_F + t_pk]:ipar[O_F + t_pk + 1]]
    for i in range(no):
        nv = np.sqrt(row[c_norm + i])
        row[c_norm + i] = nv
        if nv > pk[i]:
            pk[i] = nv
        if nv >= thr[i]:
            count[i] += 1.0
        else:
            count[i] = 0.0
        fired[i] = 1.0 if count[i] >= persist else 0.0
        if fired[i] != 0.0:
            fired_any = True
            bits += bit
        bit *= 2.0
    row[c_h + 5] = bits
    # ---- tracking error, integrated
    tracked = ipar[ipar[O_INT + N_TRACKED]:ipar[O_INT + N_TRACKED + 1]]
    acc = 0.0
    if has_ref:
        for j in range(q):
            e = row[tracked[j]] - xin[c_in_ref + j]
            acc += e * e
    else:
        for j in range(4):
            acc += row[j] * row[j]
    misc[M_RUNSUM] += acc * dt
    decided = (fired_any or misc[M_IDLE] == 0.0) and k >= misc[M_QUIET]
    return CODE_DECIDE if decided else CODE_OK


class KernelRun:
    """One closed-loop run stepped by :func:`advance`: its packed data and the supervisor glue.

    Parameters
    ----------
    design : ClosedLoopDesign
        Controller, banks, thresholds, layout.
    n_steps : int
        Samples of the run.
    trim : sequence of 4 floats
        ``[beta, p, r, phi]`` at trim: the controller and banks run on deviations from it.
    noise : ndarray (n_steps, 2p) or None
        Scaled sensor noise of the primary then the redundant sensors [output units].
    reference, excitation : ndarray (n_steps, q) / (n_steps, m) or None
        Tracked reference and input excitation per sample.
    sensor_fault : tuple (output index, kind, magnitude, noise) or None
        The primary sensor's fault: kind one of :data:`SENSOR_KINDS`; ``noise`` (n_steps,)
        standard-normal draws for a ``"noise"`` fault.
    onset : int
        Fault onset sample (``n_steps`` for a fault-free run); splits the residual peaks.
    limits : tuple (max bank [rad], max altitude loss [ft], altitude [ft], aileron, rudder [rad])
        Divergence limits and the trimmed altitude and effective deflections.

    Per sample: write what JSBSim reached into :attr:`io` (``IO_*`` order, segment positions
    from ``IO_SEG``), call :meth:`advance` (or :func:`advance` on :attr:`args`), and after a
    :data:`CODE_DECIDE` call :meth:`decide`: it steps the
    :class:`~ftfc.ftc.accommodation.Supervisor` (shared with the batch path) and writes its
    decisions back into the kernel's state.
    """

    def __init__(self, design, n_steps: int, trim, noise=None, reference=None, excitation=None,
                 sensor_fault=None, onset: int | None = None,
                 limits=(np.inf, np.inf, 0.0, 0.0, 0.0)) -> None:
        from ftfc.core.actuators import ActuatorDynamics
        from ftfc.loop.runtime import FdiRuntime

        rt = FdiRuntime(design, 1)
        self.supervisor = sup = rt.supervisor
        self.evaluator = ev = rt.evaluator
        obs = design.observers
        layout = design.layout
        c = design.controller
        p, m = obs.My.shape[1], obs.Bu.shape[1]
        nz, nr, no = obs.Ad.shape[0], obs.My.shape[0], obs.n_observers
        S = layout.n_segments
        q = len(c.reference_names)
        N = int(n_steps)
        self.n_steps = N
        self.dims = dict(p=p, m=m, nz=nz, nr=nr, no=no, S=S, q=q)
        W = np.zeros((nr + nz, p + nz + m))
        W[:nr, :p], W[:nr, p:p + nz] = obs.My, -obs.Cz
        W[nr:, :p], W[nr:, p:p + nz], W[nr:, p + nz:] = obs.By, obs.Ad, obs.Bu
        rep = ActuatorDynamics(layout, design.dt, 1)  # the healthy replica's coefficients
        max_bank, max_loss, h0, ail0, rud0 = limits
        f_mag = 0.0 if sensor_fault is None else float(sensor_fault[2])
        scal = np.zeros(N_SCAL)
        scal[[S_DT, S_ALPHA, S_MON, S_SMAG, S_BANK, S_LOSS, S_H0, S_AIL0, S_RUD0]] = (
            design.dt, rt.filter.alpha, sup.mon_alpha, f_mag, max_bank, max_loss, h0, ail0, rud0)
        ci = 2 * p + q + m + 1
        cr = sum(self.columns().values())
        const = {
            "W": W, "K": c.K, "G": c.reference_gain if q else np.zeros((m, 0)),
            "R0": rt.R0T.T if rt.R0 is not None else np.zeros((nz, p)),
            "u0": np.broadcast_to(np.asarray(c.u0, dtype=float), (m,)),
            "thr": ev.threshold, "trim": np.asarray(trim, dtype=float),
            "ca": rep.ca, "cb": rep.cb, "max_step": rep.max_step, "lim": rep.limit,
            "has_lag": rep.has_lag.astype(float), "scal": scal}
        sizes = {"io": IO_SEG + S + m, "z": nz, "zt": nz, "fz": nr, "lag_in": S, "lag_out": S,
                 "rate_out": S, "mism": S, "smism": p, "gains": S, "switched": p, "count": no,
                 "fired": no, "peak_before": no, "peak_after": no, "x_abs": 4, "expected": S,
                 "y": p, "misc": N_MISC, "inp": N * ci, "rec": N * cr}
        sizes.update({name: np.size(v) for name, v in const.items()})
        off = np.cumsum([0] + [sizes[name] for name in FIELDS]).tolist()
        #: the kernel's one float array: every field of :data:`FIELDS`, flat (zeros at start)
        self.buf = np.zeros(off[-1])
        self._view = v = {name: self.buf[off[i]:off[i + 1]] for i, name in enumerate(FIELDS)}
        for name, value in const.items():
            v[name][:] = np.ravel(value)
        v["gains"][:] = sup.gains[0]
        v["switched"][:] = sup.sensor_switched[0]
        v["misc"][M_IDLE] = 1.0
        v["io"][IO_OK] = 1.0
        inp = v["inp"].reshape(N, ci)
        if noise is not None:
            inp[:, :2 * p] = noise
        if reference is not None:
            inp[:, 2 * p:2 * p + q] = reference
        if excitation is not None:
            inp[:, 2 * p + q:2 * p + q + m] = excitation
        if sensor_fault is not None and sensor_fault[3] is not None:
            inp[:, -1] = sensor_fault[3]
        ints = {"ch_of": layout.channel_of,
                "grp": np.argmax(obs.groups, axis=1),
                "tracked": [design.model.index("output", n) for n in c.reference_names]}
        int_parts = [np.asarray(ints[n], dtype=np.int64).ravel() for n in INT_FIELDS]
        s_j, s_kind = (0, 0) if sensor_fault is None else (
            int(sensor_fault[0]), SENSOR_KINDS.index(sensor_fault[1]))
        head = [0, p, m, nz, nr, no, S, q, ev.persistence, N if onset is None else int(onset),
                s_j, s_kind, int(rep.ideal), int(rep.rate_limited), int(rt.filter.alpha != 1.0),
                int(reference is not None), int(excitation is not None), int(noise is not None),
                int(rt.R0 is not None), N, ci, cr]
        if len(head) != N_IPAR_HEAD:
            raise AssertionError("kernel header out of step with the I_* indices")
        tail0 = N_IPAR_HEAD + len(FIELDS) + 1 + len(INT_FIELDS) + 1
        int_off = np.cumsum([tail0] + [a.size for a in int_parts]).tolist()
        #: the kernel's integers: sample counter, dimensions, switches, offsets, index fields
        self.ipar = np.array(head + off + int_off + [int(v) for a in int_parts for v in a],
                             dtype=np.int64)
        #: exchange buffer: the JSBSim reads in, the channel commands out
        self.io = self._view["io"]
        #: record, one row per sample (columns: :meth:`columns`)
        self.rec = self._view["rec"].reshape(N, cr)
        #: the arguments of :func:`advance`
        self.args = (self.buf, self.ipar)
        self.detected = self.isolated = False

    def columns(self) -> dict[str, int]:
        """Record columns in order, with their widths."""
        d = self.dims
        return {"x": d["p"], "y_used": d["p"], "y_primary": d["p"], "y_redundant": d["p"],
                "u_cmd": d["m"], "u_known": d["m"], "norms": d["no"], "reference": d["q"],
                "segments": d["S"], "u_eff": 2, "altitude_ft": 1, "kcas": 1, "mach": 1,
                "phi_abs_rad": 1, "track": 1, "fired_bits": 1}

    def state(self, name: str) -> np.ndarray:
        """A view of one field of the kernel's buffer (see :data:`FIELDS`)."""
        return self._view[name]

    def advance(self) -> int:
        """:func:`advance` on this run: finishes the last sample, computes the next."""
        return advance(self.buf, self.ipar)

    @property
    def commands(self) -> tuple[float, ...]:
        """The channel commands of the last sample [rad]."""
        return tuple(self.io[IO_SEG + self.dims["S"]:].tolist())

    @property
    def gains(self) -> list[float]:
        """Current allocation gains of the segments."""
        return self._view["gains"].tolist()

    def decide(self, k: int) -> bool:
        """Step the supervisor on sample ``k`` (after :data:`CODE_DECIDE`); True when it
        reconfigured (new gains or sensor selection act from sample k + 1)."""
        sup, ev = self.supervisor, self.evaluator
        v = self._view
        fired = (v["fired"] != 0.0)[None, :]
        norms = self.rec[k, self._c_norm():self._c_norm() + self.dims["no"]][None, :]
        sup.mismatch[0] = v["mism"]
        sup.sensor_mismatch[0] = v["smism"]
        ev.fired = fired
        self.isolated = bool(sup.step(k, fired, norms).size)
        self.detected = bool(sup.detected[0])
        reconfigured = bool(sup.reconfigured_rows.size)
        misc = v["misc"]
        if reconfigured:
            misc[M_PENDING] = 1.0
            v["count"][:] = 0.0
            v["gains"][:] = sup.gains[0]
            v["switched"][:] = sup.sensor_switched[0]
        idle, quiet_until = sup.rest(k)  # which later samples the supervisor may skip
        misc[M_IDLE] = 1.0 if idle else 0.0
        misc[M_QUIET] = float(quiet_until)
        return reconfigured

    def _c_norm(self) -> int:
        d = self.dims
        return 4 * d["p"] + 2 * d["m"]


def warm_up() -> None:
    """Load the compiled :func:`advance` now (from numba's on-disk cache, or compile it on the
    first use after an install), e.g. in a new worker process before its first run."""
    ipar = np.zeros(N_IPAR_HEAD + len(FIELDS) + 1 + len(INT_FIELDS) + 1, dtype=np.int64)
    advance(np.zeros(64), ipar)  # n_steps = 0 and k = 0: returns at once
