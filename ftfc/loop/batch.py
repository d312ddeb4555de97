"""The batch driver: many runs of the linear closed loop, inside compiled code, in parallel.

The plant ``x' = A x + B u_eff``, ``y = C x`` is discretised exactly for inputs held over the
sample (zero-order hold, :func:`ftfc.core.models.zoh`); its actuators are
:func:`ftfc.plant.actuators.actuator_step` with the run's actuator fault
(:func:`ftfc.plant.actuators.actuator_fault`) on their outputs. Runs fly sixteen to a group
(:data:`ftfc.core.jit.LANES`), side by side in the lanes of every field (see
:mod:`ftfc.loop.step`), so each operation of a sample is one vector operation for the group;
every sample of a group is :func:`ftfc.loop.step.step`, the same step the JSBSim driver calls
with one lane. Groups are independent, so :func:`run_batch` spreads them over the cores (numba
``prange``). Runs are counted in
iterations like the paper: iteration k is time ``k dt``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

from ftfc.core.errors import SimulationError
from ftfc.core.jit import LANES, jit, unchecked
from ftfc.core.models import LinearModel, zoh
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.ftc.schedule import blend
from ftfc.loop.outcome import (AIR_NOISE_SEED_OFFSET, FAULT_NOISE_SEED_OFFSET, BatchResult,
                               RunSpec, collect, draw_noise, record_starts, sensor_index,
                               series_from_record)
from ftfc.loop.layout import (F_ACT_COEF, F_INP, F_MISC, F_SEG, I_CR, I_IDEAL, I_M, I_N, I_NA,
                              I_NO, I_NV, I_P, I_Q, I_RATE, I_S, I_SCHED_EVERY, M_STOP, NO_AXES,
                              NO_GRID, O_F, O_INT, R_TRACK, RunLimits, ScheduleData, StepSpec,
                              field, pack, set_runs)
from ftfc.loop.step import decide, step_finish, step_sample
from ftfc.plant.actuators import ACTUATOR_FAULT_CODES, actuator_fault, actuator_step
from ftfc.plant.linear import plant_outputs, plant_update

__all__ = ["simulate_linear", "run_batch", "warm_up"]


@jit(parallel=True)
def run_batch(buf0, miscs, ip, pbs, Ad, Bd, C, noise, shared, fault_noise, act_fault, rec,
              x_rec, light_cols, light, final, track_end, codes, last, grid, axes, plant_grid,
              n_runs, P, M, NO, S_, Q):
    """Fly every run to its end or its divergence, :data:`LANES` runs side by side in each
    group (``G`` groups), the groups in parallel.

    Every run starts from the float array ``buf0`` (size) with its own ``misc`` field
    (:func:`ftfc.loop.layout.set_runs`). Every per-run array is laid out in lanes
    (value ``i`` of the group's lane ``l`` at ``i * LANES + l`` along its last axis): ``miscs``
    (G, LANES n_misc) the runs' ``misc`` fields, ``pbs`` (G, LANES (2n + 4S + 1)) each run's
    plant state (x, x next, its actuators, a stuck output held), ``noise``
    (G, N or 1, LANES (2p + 6)) scaled sensor and air-data sensor noise, ``fault_noise``
    (G, N or 1, LANES), ``rec`` (G, N + 1, LANES cr) when recording, else (G, 2, LANES cr)
    scratch, ``x_rec`` (G, N, LANES n) or (G, 0, ...), ``light`` (G, N, LANES len(light_cols))
    or (G, 0, ...): the record columns ``light_cols`` of every sample
    (kept when the whole record is not). ``shared`` (N or 1, q + m + 3): reference, excitation
    and the true air data of the linear plant (a profile of altitude [ft], KCAS [kt], Mach), the
    same for every run; ``act_fault`` (G LANES, 5): the plant actuator fault of each run
    (code, segment, magnitude, hard-over stop, onset); the plant's actuators have the design's
    actuator model (the replica's coefficients). ``grid``, ``axes``: a scheduled design
    (:class:`ftfc.loop.layout.ScheduleData`); ``plant_grid`` (n_nodes, n n + n m) or (0, 0): the
    scheduled plant, interpolated on the true air data every ``I_SCHED_EVERY`` samples.
    Out, per run (G LANES; the first ``n_runs`` are runs, the rest fill the last group):
    ``final`` (.., size) its float array after its last step, ``track_end`` its tracking
    integral then, ``codes`` (why it stopped, 0 = flew to the end) and ``last`` (its last
    step). ``P, M, NO, S_, Q``: the numbers of outputs, inputs, residuals, actuators and
    tracked outputs.

    Each group is :func:`fly_group`, its own compiled function: the parallel loop stays small,
    so numba's parallel passes do not analyse the whole inlined step (they took minutes to).
    """
    for g in numba.prange(miscs.shape[0]):
        # the parallel loop's own function gets the index unsigned: as a signed integer it
        # calls the fly_group compiled for this loop's first typing (compiled twice otherwise,
        # about 100 s each, measured 2026-12-24)
        fly_group(np.int64(g), buf0, miscs[g], ip, pbs[g], Ad, Bd, C, noise[g], shared,
                  fault_noise[g], act_fault, rec[g], x_rec[g], light_cols, light[g], final,
                  track_end, codes, last, grid, axes, plant_grid, n_runs, P, M, NO, S_, Q)


@jit
def fly_group(g, buf0, misc_g, ip_batch, pb_batch, Ad, Bd, C, nr_, shared, fn, af, rr, xr,
              light_cols, lr, final, track_end, codes, last, grid, axes, plant_grid, n_runs, P,
              M, NO, S_, Q):
    """Group ``g`` of :func:`run_batch` (its rows of the batch's arrays): its :data:`LANES`
    runs side by side, each sample one :func:`ftfc.loop.step.step` of all lanes, the
    supervisor (:func:`ftfc.loop.step.decide`) of each lane that asks for it, one plant step
    of all lanes. A run that stops leaves its lane: its float array and tracking integral are
    copied out at that step, its code and step stored; its lane computes on unrecorded (the
    records of a run after its last step are zeroed by the reader) until the group's last
    run stops.

    The group makes its lanes' float array (``buf0`` in every lane, then each run's ``misc``)
    and flies its own copy of ``ip``: :func:`decide` takes views of both, and a view counts a
    reference on its parent's allocation atomically, so views of rows of one batch array, taken
    by both threads at every decision sample, made the threads wait on each other (measured
    2026-12-22, 1,000 paper runs: 1.29 x from one thread to two, 1.76 x fault-free, where no
    decision runs). The supervisor's views now count no reference at all
    (:func:`ftfc.core.jit.lane_view`); the copies stay, so that no other access to a shared
    allocation can bring the wait back."""
    L = LANES
    ip = ip_batch.copy()
    size = buf0.size
    b = np.empty(size * L)
    for i in range(size):
        for l in range(L):
            b[i * L + l] = buf0[i]
    lo_misc = ip[O_F + F_MISC] * L
    for i in range(misc_g.size):
        b[lo_misc + i] = misc_g[i]
    pb = pb_batch.copy()
    N, p, m, S = ip[I_N], P, M, S_
    n = Ad.shape[0]
    recording = rr.shape[0] == N + 1
    inp, misc = ip[O_F + F_INP], ip[O_F + F_MISC]
    c_ueff = inp + 1 + p + 3
    c_seg = c_ueff + m
    ch_of = ip[O_INT]
    seg = ip[O_F + F_SEG]
    coef = ip[O_F + F_ACT_COEF]
    ideal, rate_limited = ip[I_IDEAL] != 0, ip[I_RATE] != 0
    o_act, o_held = 2 * n, 2 * n + 4 * S
    seg_out = o_act + 3 * S
    track = ip[ip[O_INT + 3] + R_TRACK]  # the record's column of the tracking integral
    scheduled_plant = plant_grid.shape[0] > 0
    every = ip[I_SCHED_EVERY]
    pm = np.empty(n * n + n * m)  # the plant's Ad, Bd (rewritten when scheduled)
    Ak = pm[:n * n].reshape((n, n))
    Bk = pm[n * n:].reshape((n, m))
    Ak[:, :] = Ad
    Bk[:, :] = Bd
    # a batch flies one design: its constants are buf0's in every lane unless scheduled (each
    # lane's interpolated on its own air data); the group's own copy, as for b and ip
    common = buf0.copy() if ip[I_SCHED_EVERY] == 0 else np.empty(0)
    r0 = g * L
    live = 0
    for l in range(L):
        if r0 + l < n_runs:
            live |= 1 << l
    # the plant's side through raw pointers too (see ftfc.loop.step.step)
    bp, ipp, pbp = unchecked(b), unchecked(ip), unchecked(pb)
    k = np.int64(0)  # not the literal 0: the step's functions would be compiled for k = 0 too
    while True:
        plant_outputs(C, pbp, 0, bp, inp + 1, L)  # deviations: the linear plant's trim is zero
        for i in range(m):
            for l in range(L):
                bp[(c_ueff + i) * L + l] = 0.0
        for i in range(S):
            ci = (c_ueff + ipp[ch_of + i]) * L
            for l in range(L):
                x = pbp[(seg_out + i) * L + l]
                bp[(c_seg + i) * L + l] = x
                bp[ci + l] += x
        kk = k if k < N else N - 1  # the last step only finishes sample N - 1
        ks_ = kk if shared.shape[0] > 1 else 0
        for i in range(3):  # the linear plant's true air data: its profile
            x = shared[ks_, shared.shape[1] - 3 + i]
            for l in range(L):
                bp[(inp + 1 + p + i) * L + l] = x
        if scheduled_plant and every > 0 and k % every == 0:
            blend(pm, 0, pm.size, plant_grid, axes, ipp[I_NA], ipp[I_NV],
                  shared[ks_, shared.shape[1] - 3], shared[ks_, shared.shape[1] - 2])
        if recording:
            rk, rprev = k, (k - 1 if k > 0 else N)
        else:
            rk, rprev = k & 1, (k - 1) & 1
        kn = kk if nr_.shape[0] > 1 else 0
        kf = kk if fn.shape[0] > 1 else 0
        stopped = step_finish(k, b, ip, rr, rprev, P, M, S_, L, live)
        done = live if k >= N else stopped
        if done:  # the runs that end here leave their lanes, as they are now
            for l in range(L):
                if (done >> l) & 1:
                    r = r0 + l
                    for i in range(size):
                        final[r, i] = bp[i * L + l]
                    codes[r] = int(bp[(misc + M_STOP) * L + l]) if (stopped >> l) & 1 else 0
                    last[r] = k
                    track_end[r] = rr[rprev, track * L + l] if k > 0 else 0.0
            live &= ~done
        if live == 0:
            break
        dec = step_sample(k, b, ip, nr_, kn, shared, ks_, 0, fn, kf, 0, rr, rk, grid, axes,
                          common, P, M, NO, S_, Q, L, live)
        while dec:  # error_model numpy keeps this call cheap to have here
            l = _lowest(dec)
            decide(k, b, ip, rr, rk, L, l)
            dec &= dec - 1
        if xr.shape[0] > 0:
            for j in range(n):
                for l in range(L):
                    xr[k, j * L + l] = pbp[j * L + l]
        if lr.shape[0] > 0:
            for j in range(light_cols.size):
                for l in range(L):
                    lr[k, j * L + l] = rr[rk, light_cols[j] * L + l]
        # the plant's actuators with each run's fault, then the plant
        actuator_step(bp, seg, pbp, o_act, bp, coef, S, ideal, rate_limited, L)
        for l in range(L):
            f = af[r0 + l]
            actuator_fault(k, int(f[4]), int(f[0]), int(f[1]), f[2], f[3], pbp, seg_out, o_held,
                           L, l)
        plant_update(Ak, Bk, pbp, 0, n, pbp, seg_out, ipp, ch_of, S, L)
        k += 1


@jit(inline="always")
def _lowest(mask):
    """The index of the lowest set bit of ``mask`` (> 0)."""
    l = 0
    while not (mask >> l) & 1:
        l += 1
    return l


def _lanes(a: np.ndarray, groups: int) -> np.ndarray:
    """Per-run rows ``a`` (R, ..., w) as lanes (G, ..., w LANES): value ``i`` of run
    ``g LANES + l`` at ``i LANES + l`` of group ``g``'s row; the rows after the last run repeat
    it (the lanes that fill the last group fly a copy, unrecorded)."""
    L = LANES
    R = a.shape[0]
    pad = groups * L - R
    if pad:
        a = np.concatenate([a, np.repeat(a[-1:], pad, axis=0)])
    a = a.reshape((groups, L) + a.shape[1:])
    return np.ascontiguousarray(np.moveaxis(a, 1, -1)).reshape(a.shape[:1] + a.shape[2:-1]
                                                              + (a.shape[-1] * L,))


def _runs(a: np.ndarray, n_runs: int) -> np.ndarray:
    """The inverse of :func:`_lanes`: (G, ..., w LANES) as per-run rows (n_runs, ..., w)."""
    L = LANES
    G = a.shape[0]
    a = a.reshape(a.shape[:-1] + (a.shape[-1] // L, L))
    a = np.moveaxis(a, -1, 1)
    return a.reshape((G * L,) + a.shape[2:])[:n_runs]


def _actuator_fault_table(specs: Sequence[RunSpec], model: LinearModel, design: ClosedLoopDesign,
                          dt: float, n_steps: int) -> np.ndarray:
    """(R, 5): code, flat segment, magnitude, hard-over stop, onset of each run's actuator fault."""
    layout = design.layout
    lim = layout.segment_limits()
    out = np.zeros((len(specs), 5))
    out[:, 4] = n_steps
    for r, sp in enumerate(specs):
        f = sp.fault
        if f is None or f.target != "actuator":
            continue
        seg = layout.flat_index(model.index("input", f.component), f.segment)
        stop = (-1.0 if f.magnitude < 0 else 1.0) * lim[seg]
        out[r] = (ACTUATOR_FAULT_CODES[f.kind], seg, f.magnitude, stop, int(round(f.onset_s / dt)))
    return out


def simulate_linear(
    design: ClosedLoopDesign,
    specs: Sequence[RunSpec],
    n_steps: int,
    *,
    plant: LinearModel | None = None,
    reference: np.ndarray | None = None,
    noise_std: np.ndarray | None = None,
    x0: np.ndarray | None = None,
    excitation: np.ndarray | None = None,
    record: bool | str = True,
    limits: RunLimits | None = None,
    air_data: np.ndarray | None = None,
    air_noise_std: np.ndarray | None = None,
    air_monitor_threshold: np.ndarray | None = None,
    schedule: ScheduleData | None = None,
) -> BatchResult:
    """Fly a batch of runs of the linear closed loop.

    Parameters
    ----------
    design : ClosedLoopDesign
    specs : sequence of RunSpec
        One per run (seed and fault).
    n_steps : int
        Iterations; time of iteration k is ``k * design.dt`` [s].
    plant : LinearModel, optional
        The plant flown (default: the design model), continuous time, same names.
    reference : ndarray (n_steps, q), optional
        Reference of the controller's tracked outputs (e.g. bank angle [rad]).
    noise_std : ndarray (p,), optional
        Sensor noise standard deviations [output units]; None = noise-free.
    x0 : ndarray (n,), optional
        Initial state (deviation from trim); default zero.
    excitation : ndarray (n_steps, m), optional
        Open-loop inputs added to the channel commands [input units].
    record : bool or "none"
        True: keep every time series (for few runs). False: keep only the per-run outcome
        and, per sample, the tracking integral, the true outputs and the commands
        (:attr:`BatchResult.light`: what accommodation metrics need). ``"none"``: only the
        outcome (the tracking integral at the end only).
    limits : RunLimits, optional
        When a run stops as diverged (default: an output beyond 1e3 of its unit, or not
        finite); a run that diverges stops there, its decisions end with it.
    air_data : ndarray (n_steps, 3), optional
        The flight condition the linear plant flies: altitude [ft], KCAS [kt], Mach (the
        lateral model has no longitudinal motion; a scheduled run follows it). Default zeros.
    air_noise_std, air_monitor_threshold : ndarray (3,), optional
        The air-data sensors' noise [ft, kt, -] and the pair disagreement that switches one
        to its redundant twin (see :class:`ftfc.loop.layout.StepSpec`).
    schedule : ScheduleData, optional
        A scheduled design (its grid's constants interpolated on the air data in use) and, with
        ``plant_grid``, a scheduled plant (interpolated on the true air data).

    Returns
    -------
    BatchResult
    """
    plant = plant or design.model
    if plant.dt:
        raise SimulationError("the plant must be a continuous-time model")
    dt, R, N = design.dt, len(specs), int(n_steps)
    if N < 1 or R < 1:
        raise SimulationError("need at least one run and one step")
    n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
    if plant.output_names != design.model.output_names or plant.input_names != design.model.input_names:
        raise SimulationError("the plant must have the design model's outputs and inputs")
    Ad, Bd = zoh(plant.A, plant.B, dt)
    limits = limits or RunLimits(state_limit=1e3)
    ref = None if reference is None else np.asarray(reference, dtype=float).reshape(N, -1)
    exc = None if excitation is None else np.asarray(excitation, dtype=float).reshape(N, m)
    std = np.zeros(p) if noise_std is None else np.asarray(noise_std, dtype=float)
    noisy = bool(np.any(std))
    air_std = None if air_noise_std is None else np.asarray(air_noise_std, dtype=float)
    air_noisy = air_std is not None and bool(np.any(air_std))
    spec = StepSpec(N, np.zeros(p), np.zeros(m), limits, noisy=noisy,
                    has_reference=ref is not None, has_excitation=exc is not None,
                    air_noise_std=air_std, air_monitor_threshold=air_monitor_threshold,
                    schedule_every=0 if schedule is None else schedule.every,
                    schedule_axes=((), ()) if schedule is None else (
                        tuple(schedule.axes[:schedule.na]), tuple(schedule.axes[schedule.na:])))
    buf0, ip = pack(design, spec)
    L = LANES
    G = -(-R // L)  # groups of LANES runs side by side
    # each run's own data (its misc field), in lanes (run r in lane r % L of group r // L); the
    # lanes after the last run fly a copy of it
    onsets, s_faults = [], []
    for sp in specs:
        f = sp.fault
        onsets.append(N if f is None else int(round(f.onset_s / dt)))
        s_faults.append(None if f is None or f.target != "sensor" else (
            sensor_index(plant, f.component), f.kind, float(f.magnitude), f.redundant))
    miscs = np.tile(field(buf0, ip, "misc"), (R, 1))
    set_runs(miscs, onsets, s_faults)
    miscs = _lanes(miscs, G)
    # per-sample inputs: scaled noise per run (drawn into its lane), shared reference and
    # excitation, fault noise
    c_n = 2 * p + 6
    noise = np.zeros((G, 1, c_n * L))
    if noisy or air_noisy:
        noise = np.zeros((G, N, c_n * L))
        lanes = noise.reshape((G, N, c_n, L))
        seeds = [sp.seed for sp in specs]
        for l in range(L):
            own = seeds[l::L]
            if noisy:
                draw_noise(own, N, 2 * p, np.concatenate([std, std]),
                           out=lanes[:len(own), :, :2 * p, l])
            if air_noisy:
                draw_noise([s + AIR_NOISE_SEED_OFFSET for s in own], N, 6,
                           np.concatenate([air_std, air_std]), out=lanes[:len(own), :, 2 * p:, l])
    q = len(design.controller.reference_names)
    shared = np.zeros((1, q + m + 3))
    if ref is not None or exc is not None or air_data is not None:
        shared = np.zeros((N, q + m + 3))
        if ref is not None:
            shared[:, :q] = ref
        if exc is not None:
            shared[:, q:q + m] = exc
        if air_data is not None:
            shared[:, q + m:] = np.asarray(air_data, dtype=float).reshape(N, 3)
    rows = [r for r, sp in enumerate(specs) if sp.fault is not None
            and sp.fault.target == "sensor" and sp.fault.kind == "noise"]
    fault_noise = np.zeros((G, 1, L))
    if rows:
        fault_noise = np.zeros((G, N, L))
        draws = draw_noise([specs[r].seed + FAULT_NOISE_SEED_OFFSET for r in rows], N, 1)
        at = np.array(rows)
        fault_noise[at // L, :, at % L] = draws[:, :, 0]
        pad = np.arange(R, G * L)  # the lanes after the last run fly a copy of it
        fault_noise[pad // L, :, pad % L] = fault_noise[(R - 1) // L, :, (R - 1) % L]
    cr = int(ip[I_CR])
    full = record is True
    q = len(design.controller.reference_names)
    dims = dict(p=p, m=m, no=design.observers.n_observers, S=design.layout.n_segments, q=q)
    starts = record_starts(dims)
    light_cols = np.concatenate([[starts["track"]], starts["y_true"] + np.arange(p),
                                 starts["u_cmd"] + np.arange(m)]).astype(np.int64)
    rec = np.zeros((G, N + 1 if full else 2, cr * L))
    x_rec = np.zeros((G, N if full else 0, n * L))
    light = np.zeros((G, N if record is False else 0, light_cols.size * L))
    codes, last = np.zeros(G * L, dtype=np.int64), np.zeros(G * L, dtype=np.int64)
    final, track_end = np.zeros((G * L, buf0.size)), np.zeros(G * L)
    pbs = np.zeros((R, 2 * n + 4 * dims["S"] + 1))
    if x0 is not None:
        pbs[:, :n] = np.asarray(x0, dtype=float)
    pbs = _lanes(pbs, G)
    act_fault = _actuator_fault_table(specs, plant, design, dt, N)
    act_fault = np.concatenate([act_fault, np.repeat(act_fault[-1:], G * L - R, axis=0)])
    C = np.array(plant.C, dtype=float, order="C")  # a writable copy: one compiled signature
    grid, axes = (NO_GRID, NO_AXES) if schedule is None else (schedule.grid, schedule.axes)
    plant_grid = NO_GRID if schedule is None or schedule.plant_grid is None else schedule.plant_grid
    run_batch(buf0, miscs, ip, pbs, Ad, Bd, C, noise, shared, fault_noise, act_fault, rec,
              x_rec, light_cols, light, final, track_end, codes, last, grid, axes, plant_grid, R,
              int(ip[I_P]), int(ip[I_M]), int(ip[I_NO]), int(ip[I_S]), int(ip[I_Q]))
    codes, last = codes[:R], last[:R]
    series, light_series = None, {}
    if full:
        series = series_from_record(_runs(rec, R)[:, :N], _runs(x_rec, R), last, dims)
        track = series.pop("track")
    elif record is False:
        light = _runs(light, R)
        _hold_after_stop(light, last)
        track = np.ascontiguousarray(light[:, :, 0].T)
        light_series = {"y_true": np.ascontiguousarray(np.swapaxes(light[:, :, 1:1 + p], 0, 1)),
                        "u_cmd": np.ascontiguousarray(np.swapaxes(light[:, :, 1 + p:], 0, 1))}
    else:
        # only the integral at the end is known: it stands for every sample (a read-only view)
        track = np.broadcast_to(track_end[:R].copy(), (N, R))
    out = collect(final[:R], ip, dt, N, codes, last, track, series)
    out.light = light_series
    return out


def _hold_after_stop(light: np.ndarray, last: np.ndarray) -> None:
    """After a run stopped early its tracking integral stays at its end, the rest is zero."""
    N = light.shape[1]
    for r in np.flatnonzero(last < N):
        k = int(last[r])
        light[r, k:, 0] = light[r, k - 1, 0] if k > 0 else 0.0
        light[r, k:, 1:] = 0.0


def warm_up() -> None:
    """Load the compiled :func:`run_batch` now (from the on-disk cache, or compile it on the
    first use after an install: about a minute), for the array types :func:`simulate_linear` gives
    it, e.g. in a new worker process before its first run."""
    from numba import types

    f1, f2, f3, i1 = (types.float64[::1], types.float64[:, ::1], types.float64[:, :, ::1],
                      types.int64[::1])
    run_batch.compile((f1, f2, i1, f2, f2, f2, f2, f3, f2, f3, f2, f3, f3, i1, f3, f2, f1, i1, i1,
                       f2, f1, f2, types.int64, types.int64, types.int64, types.int64, types.int64,
                       types.int64))
