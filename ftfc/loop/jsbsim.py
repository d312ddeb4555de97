"""The JSBSim driver: one run of the closed loop against the nonlinear JSBSim plant.

The design (LQR, both UIO banks, thresholds) is made on the aircraft linearised at the run's
flight condition; here it flies the nonlinear composed aircraft
(:class:`ftfc.plant.jsbsim.plant.JsbsimPlant`) with real actuator dynamics, seeded turbulence
and seeded sensor noise. Every ``rate_divisor`` JSBSim steps (120 Hz by default) the driver
reads the outputs, the air data, the effective deflections, the segment positions and the
measured inputs of the design model (the engines' yaw moment), and the longitudinal hold's
inputs, through bound property nodes in one packed read into the run's exchange field and
the hold's array, makes one call of the compiled per-sample step
(:func:`ftfc.loop.step.advance`, the same step the batch driver uses) with the hold's update
(:func:`ftfc.plant.jsbsim.hold.hold_update`) in the same compiled call (:func:`advance_held`),
and a second one (:func:`ftfc.loop.step.decide_sample`) only on the samples where a residual
fires or a decision is under way; it writes the channel and hold commands, drives the real
actuators' allocation with the supervisor's gains after a reconfiguration, and steps JSBSim.
"""

from __future__ import annotations

import gc
import math
from dataclasses import dataclass

import numpy as np

from ftfc.core.faults import FaultSpec
from ftfc.core.jit import direct, jit
from ftfc.ftc.accommodation import SV_N_RECONF
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.loop.outcome import (AIR_NOISE_SEED_OFFSET, FAULT_NOISE_SEED_OFFSET, BatchResult,
                               collect, draw_noise, sensor_index, series_from_record)
from ftfc.loop.layout import (CODE_ALTITUDE, CODE_BANK, CODE_DECIDE, CODE_OK, CODE_STATE_LIMIT,
                              CODE_STEP_FAILED, F_CMD, F_INP, I_CR, I_N, I_P, NO_AXES, NO_GRID,
                              O_F, RunLimits, ScheduleData, StepSpec, field, pack, set_run)
from ftfc.loop.step import (PACKED_SIGNATURE, advance_packed, decide_packed, packed_offset,
                            packed_run)
from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.hold import N_IN, hold_update

__all__ = ["JsbsimRun", "fly_jsbsim", "LATERAL_STATES", "LATERAL_INPUTS", "warm_up"]

#: The lateral model the JSBSim loop flies (outputs = states, in this order) and its inputs.
LATERAL_STATES = ("beta", "p", "r", "phi")
LATERAL_INPUTS = ("aileron", "rudder")


@dataclass(frozen=True)
class JsbsimRun:
    """One built JSBSim run: what the driver needs besides the plant.

    Attributes
    ----------
    design : ClosedLoopDesign
    n_steps : int
        Control samples.
    seed : int
        Sensor noise (and the plant's turbulence, set when the plant was built).
    fault : FaultSpec or None
        The sensor or actuator fault (the banks' business).
    engine_faults : tuple of FaultSpec
        Engine failures, each injected at its onset (conditions flown through).
    noise_std : ndarray (p,) or None
        Sensor noise standard deviations [output units].
    reference : ndarray (n_steps, q) or None
        References of the tracked outputs [rad].
    excitation : ndarray (n_steps, m) or None
        Open-loop channel inputs [rad].
    rate_divisor : int
        JSBSim steps per control sample.
    max_bank_rad : float
    max_altitude_loss_ft : float
    lowest_commanded_altitude_ft : float, optional
        Altitude losses count from the lower of the start and this (a commanded descent is
        no loss).
    air_noise_std, air_monitor_threshold : ndarray (3,) or None
        The air-data sensors' noise [ft, kt, -] and the pair disagreement that switches one to
        its redundant twin.
    schedule : ScheduleData or None
        A scheduled design (:class:`ftfc.loop.layout.ScheduleData`).
    """

    design: ClosedLoopDesign
    n_steps: int
    seed: int
    fault: FaultSpec | None
    engine_faults: tuple[FaultSpec, ...]
    noise_std: np.ndarray | None
    reference: np.ndarray | None
    excitation: np.ndarray | None
    rate_divisor: int
    max_bank_rad: float
    max_altitude_loss_ft: float
    lowest_commanded_altitude_ft: float = math.inf
    air_noise_std: np.ndarray | None = None
    air_monitor_threshold: np.ndarray | None = None
    schedule: ScheduleData | None = None


def _inject(plant, fault: FaultSpec) -> None:
    if fault.target == "engine":
        plant.inject_engine_fault(fault.engine_index, fault.kind)
    elif fault.kind == "hardover":
        plant.inject_actuator_fault(fault.component, fault.segment, "hardover",
                                    -1.0 if fault.magnitude < 0 else 1.0)
    elif fault.kind in ("loe", "bias"):
        plant.inject_actuator_fault(fault.component, fault.segment, fault.kind, fault.magnitude)
    else:
        plant.inject_actuator_fault(fault.component, fault.segment, fault.kind)


@jit
def advance_held(k, big, ipx):
    """:func:`ftfc.loop.step.advance_packed` and then, when the run goes on to a plant step,
    the longitudinal hold's update (:func:`ftfc.plant.jsbsim.hold.hold_update`) on its array at
    the start of ``big``: one compiled call for both (the hold's inputs are read with the
    loop's, which hold the altitude and KCAS it needs)."""
    code = advance_packed(k, big, ipx)
    if (code == CODE_OK or code == CODE_DECIDE) and k < ipx[I_N]:
        # the run's altitude read: its exchange field is outputs, then altitude, KCAS, Mach
        o_alt = packed_offset(ipx, 1) + ipx[O_F + F_INP] + 1 + ipx[I_P]
        hold_update(big, 0, o_alt, o_alt + 1)
    return code


def _fly(big, ipx, N, sv, gains, channels, layout, plant, write, injections, run, div, reads,
         advance, decide, DECIDE=CODE_DECIDE, OK=CODE_OK, N_RECONF=SV_N_RECONF):
    """The per-sample loop of :func:`fly_jsbsim`, every name a local. ``write``: writes the
    sample's commands that ``advance`` computed (the channels', and the hold's when it runs
    inside ``advance``); ``run``: one JSBSim step (with the hold when it does not);
    ``advance`` and ``decide``: the compiled packed entry points, called directly. Returns the
    last code and the sample it stopped at."""
    k = 0
    while True:
        code = advance(k, big, ipx)
        if code == DECIDE:
            n_reconf = sv[N_RECONF]
            decide(k, big, ipx)
            if sv[N_RECONF] != n_reconf:  # the new allocation drives the actuators from now
                for i, c in enumerate(channels):
                    plant.set_allocation(c, gains[layout.channel_of == i])
        elif code != OK or k >= N:
            return code, k
        if k in injections:  # flags JSBSim reads in its next step, as the commands after
            for f in injections[k]:
                _inject(plant, f)
        write()
        if div == 1:
            ok = run()
        else:
            ok = True
            for _ in range(div):
                if not run():
                    ok = False
                    break
        reads(1.0 if ok else 0.0)
        k += 1


def _reason(code: int, t: float, phi: float, loss: float, run: JsbsimRun, plant) -> str:
    if code == CODE_STEP_FAILED:
        if not plant.failure_reason:
            plant.note_step_failure()
        return plant.failure_reason
    if code == CODE_BANK:
        return (f"bank angle {math.degrees(phi):.1f} deg beyond the limit "
                f"{math.degrees(run.max_bank_rad):.0f} deg at t = {t:.2f} s")
    if code == CODE_ALTITUDE:
        return (f"altitude loss {loss:.0f} ft beyond the limit {run.max_altitude_loss_ft:.0f} ft "
                f"at t = {t:.2f} s")
    if code == CODE_STATE_LIMIT:
        return f"a lateral state left any linear range at t = {t:.2f} s"
    return f"non-finite state at t = {t:.2f} s"


def fly_jsbsim(run: JsbsimRun, plant) -> tuple[BatchResult, dict[str, np.ndarray], str | None]:
    """Fly one run of the nonlinear closed loop on a fresh, trimmed ``plant``.

    Returns ``(batch, extra, diverged_reason)``: a one-run :class:`BatchResult` (recorded
    series included) as the batch driver gives, the JSBSim-side series (altitude, airspeed,
    Mach, absolute bank angle, the trim point, the steps flown), and why the run diverged
    (None if it did not).
    """
    design = run.design
    model = design.model
    if model.output_names != LATERAL_STATES or model.input_names != LATERAL_INPUTS:
        raise ValueError("the JSBSim loop flies the lateral model [beta, p, r, phi] x "
                         "[aileron, rudder]")
    N, dt, fault = int(run.n_steps), design.dt, run.fault
    p, m = model.n_outputs, model.n_inputs
    layout = design.layout
    S = layout.n_segments
    q = len(design.controller.reference_names)
    x_abs = np.zeros(p)
    plant.lateral_state(x_abs)
    h0 = min(plant.altitude_ft, run.lowest_commanded_altitude_ft)
    std = run.noise_std
    noisy = std is not None and bool(np.any(std))
    air_std = run.air_noise_std
    air_noisy = air_std is not None and bool(np.any(air_std))
    sch = run.schedule
    measured = plant.measured_getters(model.measured_names)
    spec = StepSpec(N, x_abs.copy(), np.array([plant.aileron_rad, plant.rudder_rad]),
                    RunLimits(LATERAL_STATES.index("phi"), run.max_bank_rad,
                              run.max_altitude_loss_ft, 1e3),
                    noisy=noisy, has_reference=run.reference is not None,
                    has_excitation=run.excitation is not None, has_air_data=True,
                    air_noise_std=air_std, air_monitor_threshold=run.air_monitor_threshold,
                    schedule_every=0 if sch is None else sch.every,
                    schedule_axes=((), ()) if sch is None else (tuple(sch.axes[:sch.na]),
                                                                tuple(sch.axes[sch.na:])),
                    measured_trim=np.array([g() for g in measured]))
    buf, ip = pack(design, spec)
    onset = N if fault is None else int(round(fault.onset_s / dt))
    s_fault = None
    if fault is not None and fault.target == "sensor":
        s_fault = (sensor_index(model, fault.component), fault.kind, float(fault.magnitude),
                   fault.redundant)
    set_run(buf, ip, onset, s_fault, h0)
    c = 2 * p + 6  # the inputs: the sensors' noise, the air-data sensors', reference, excitation
    inputs = np.zeros((N, c + q + m + 1))
    if noisy:
        inputs[:, :2 * p] = draw_noise([run.seed], N, 2 * p, np.concatenate([std, std]))[0]
    if air_noisy:
        inputs[:, 2 * p:c] = draw_noise([run.seed + AIR_NOISE_SEED_OFFSET], N, 6,
                                        np.concatenate([air_std, air_std]))[0]
    if run.reference is not None:
        inputs[:, c:c + q] = run.reference
    if run.excitation is not None:
        inputs[:, c + q:c + q + m] = run.excitation
    if s_fault is not None and fault.kind == "noise":
        inputs[:, -1] = draw_noise([run.seed + FAULT_NOISE_SEED_OFFSET], N, 1)[0, :, 0]
    n_cols = int(ip[I_CR])
    injections: dict[int, list[FaultSpec]] = {}
    for f in ((fault,) if fault is not None and fault.target == "actuator" else ()) + tuple(
            run.engine_faults):
        injections.setdefault(int(round(f.onset_s / dt)), []).append(f)
    grid, axes = (NO_GRID, NO_AXES) if sch is None else (sch.grid, sch.axes)
    # The longitudinal hold is updated inside the compiled call of each sample when every
    # sample is one JSBSim step (its array first in the run's, its inputs read with the loop's);
    # else the plant's step runs it before every JSBSim step. The same compiled update either way.
    hold = plant.hold
    inside = hold is not None and int(run.rate_divisor) == 1
    prefix = hold.array if inside else NO_AXES
    nh = prefix.size
    # the run's arrays as one (three arguments per compiled call), views into it
    big, ipx = packed_run(buf, ip, inputs, n_cols, grid, axes, prefix)
    L = buf.size
    b = big[nh:nh + L]
    o_rec = nh + L + inputs.size
    record = big[o_rec:o_rec + (N + 1) * n_cols].reshape((N + 1, n_cols))
    inp = field(b, ip, "inp")
    sv, gains = field(b, ip, "sv"), field(b, ip, "gains")
    buf = b
    channels = layout.channels
    getters = (plant.hot_getters() + tuple(g for c in channels for g in plant.segment_getters(c))
               + measured)
    # inp[1:]: beta, p, r, phi, h, kcas, mach, aileron, rudder, segments, measured inputs
    n_read = len(getters)
    if n_read != p + 3 + m + S + model.n_measured:
        raise ValueError("the plant's reads do not match the exchange field")
    if int(ip[O_F + F_INP]) != 0 or not inp.flags.c_contiguous:
        raise ValueError("the exchange field must come first in the run's array, contiguous")
    set_ail, set_rud = plant.command_setters()
    o_cmd = nh + int(ip[O_F + F_CMD])  # the channel commands in the packed run
    if inside:
        # one read: the hold's inputs but altitude and KCAS (which the loop's reads hold; the
        # end of its array), the step-ok flag, the loop's; one write: the channels', the hold's
        reads = jsb.input_reader(hold.getters()[2:] + getters, big, nh - N_IN + 2,
                                 flag_at=N_IN - 2)
        write = hold.command_writer(big, 0, first=((set_ail, o_cmd), (set_rud, o_cmd + 1)))
        step, advance = plant.stepper(checked=False, hold=False), advance_held
    else:
        reads = jsb.input_reader(getters, big, nh, flag_at=0)
        advance = advance_packed
        mv = memoryview(big)

        def write() -> None:
            set_ail(mv[o_cmd])
            set_rud(mv[o_cmd + 1])

        # the step's own checks (non-finite outputs, bank, altitude loss) replace the plant's
        step = plant.stepper(checked=False)
    # The compiled functions called directly (ftfc.core.jit.direct), in their one signature,
    # which the arrays of packed_run have (checked here, since a direct call checks nothing).
    if not (big.dtype == np.float64 and ipx.dtype == np.int64 and big.flags.c_contiguous
            and ipx.flags.c_contiguous and big.ndim == ipx.ndim == 1):
        raise ValueError("the packed run must be 1-D contiguous float64 and int64 arrays")
    advance, decide = direct(advance, PACKED_SIGNATURE), direct(decide_packed, PACKED_SIGNATURE)
    reads(1.0)
    # The loop makes no reference cycles: the cyclic garbage collector, which its allocations
    # would otherwise wake every few hundred samples, is paused for the flight (measured: 8 %
    # of the loop's time went to gc_collect_main).
    gc_was_on = gc.isenabled()
    gc.disable()
    try:
        code, last = _fly(big, ipx, N, sv, gains, channels, layout, plant, write, injections,
                          step, int(run.rate_divisor), reads, advance, decide)
    finally:
        if gc_was_on:
            gc.enable()
        if inside:
            hold.array[:] = big[:nh]  # the hold's state after the flight, for hold.state()
    k = last
    reason = None
    if code != CODE_OK:
        reason = _reason(code, (k - 1) * dt, float(inp[1 + 3]), h0 - float(inp[1 + p]), run,
                         plant)
    dims = dict(p=p, m=m, no=design.observers.n_observers, S=S, q=q)
    series = series_from_record(record[None, :N], None, np.array([last]), dims)
    track = series.pop("track")
    air = series.pop("air")[:, 0, :]
    air_used = series["air_used"][:, 0, :]
    bank = series.pop("bank_abs_rad")[:, 0]
    batch = collect(buf[None, :], ip, dt, N, np.array([code]), np.array([last]), track, series)
    extra = {"altitude_ft": np.full(N, np.nan), "kcas": np.full(N, np.nan),
             "mach": np.full(N, np.nan), "phi_abs_rad": np.full(N, np.nan)}
    extra["altitude_ft"][:last] = air[:last, 0]
    extra["kcas"][:last] = air[:last, 1]
    extra["mach"][:last] = air[:last, 2]
    extra["phi_abs_rad"][:last] = bank[:last]
    extra["altitude_used_ft"] = air_used[:, 0]
    extra["kcas_used"] = air_used[:, 1]
    extra["trim"] = spec.y_trim
    extra["ueff_trim"] = np.asarray(spec.ueff_trim, dtype=float)
    extra["steps_flown"] = np.array(last)
    return batch, extra, reason


def warm_up() -> None:
    """Load this driver's compiled code now (from the on-disk cache, or compile it on the
    first use after an install), for the types :func:`fly_jsbsim` gives it:
    :func:`advance_held`, the step's packed entry points (a run of several JSBSim steps a
    sample calls them directly) and the hold's update the plant's own step calls."""
    from numba import types

    from ftfc.loop import step

    step.warm_up()
    advance_held.compile(PACKED_SIGNATURE)
    hold_update.compile((types.float64[::1], types.int64, types.int64, types.int64))
