"""The nonlinear plant: the composed JSBSim B747, trimmed, stepped from Python.

:class:`JsbsimPlant` loads a :class:`ftfc.plant.jsbsim.aircraft.ComposedAircraft`, trims it (gear up) at a
:class:`ftfc.plant.jsbsim.trim.FlightCondition`, switches on seeded turbulence and then offers a small,
allocation-free run-time interface: lateral channel commands in rad of effective deflection,
allocation gains, actuator faults, one JSBSim step at a time, and cheap reads of the state.
Every hot-loop access goes through JSBSim property nodes bound at construction (no string
look-ups, no pandas).

The lateral axis is the caller's (the LQR and the UIO banks); the longitudinal axis is held here
(:class:`LongitudinalHold`, stepped inside :meth:`JsbsimPlant.step` before every JSBSim step) so
that minutes of lateral manoeuvring stay near the trim point.

Seeds: JSBSim's turbulence generator is reseeded whenever ``simulation/randomseed`` or
``atmosphere/randomseed`` is written (the last write wins; measured on jsbsim 1.3.3), so the
plant writes both, after the trim. JSBSim maps its seeds 0, 1, -1 and 2**31 - 1 to one stream
(a multiplicative congruential generator), so the plant passes ``seed + 1`` and accepts seeds
0 .. 2**31 - 3: distinct ftfc seeds give distinct turbulence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import ComposedAircraft
from ftfc.core.errors import SimulationError
from ftfc.plant.jsbsim.trim import FlightCondition, TrimPoint, trim
from ftfc.core.manoeuvres import LongitudinalProfile, Manoeuvre, plan_profile

__all__ = ["Turbulence", "HoldGains", "LongitudinalHold", "JsbsimPlant", "FAULT_KINDS",
           "ENGINE_FAULT_KINDS"]

#: Actuator fault kinds of :meth:`JsbsimPlant.inject_actuator_fault`.
FAULT_KINDS = ("stuck", "float", "hardover", "loe", "bias")
#: Engine fault kinds of :meth:`JsbsimPlant.inject_engine_fault`.
ENGINE_FAULT_KINDS = ("out", "stuck")
_TURB_TYPES = {"none": 0, "milspec": 3, "tustin": 4}
_MAX_SEED = 2**31 - 3


@dataclass(frozen=True)
class Turbulence:
    """Atmospheric turbulence of JSBSim (MIL-F-8785C / MIL-HDBK-1797 forms).

    Parameters
    ----------
    kind : {"none", "milspec", "tustin"}
        JSBSim ``atmosphere/turb-type`` 0, 3 (Dryden-like Milspec) or 4 (Tustin).
    severity : int
        Probability-of-exceedance level 1..7 (3 light, 4 moderate, 6 severe) [-].
    windspeed_20ft_fps : float
        Mean wind at 20 ft above ground, which scales the low-altitude intensities [ft/s].
    """

    kind: str = "none"
    severity: int = 3
    windspeed_20ft_fps: float = 30.0

    def __post_init__(self) -> None:
        if self.kind not in _TURB_TYPES:
            raise SimulationError(f"turbulence kind {self.kind!r} is unknown; use one of "
                                  f"{sorted(_TURB_TYPES)}")
        if isinstance(self.severity, bool) or self.severity not in range(1, 8):
            raise SimulationError(f"turbulence severity {self.severity!r} is not 1..7; "
                                  "use 3 (light), 4 (moderate) or 6 (severe)")
        w = self.windspeed_20ft_fps
        if not (isinstance(w, (int, float)) and math.isfinite(w) and 0 <= w <= 200):
            raise SimulationError(f"turbulence windspeed_20ft_fps={w!r} is not in 0..200 ft/s")


@dataclass(frozen=True)
class HoldGains:
    """Gains of the longitudinal hold (one set for the whole envelope, see the README).

    Pitch (elevator, positive pitches nose down)::

        de        = k_theta (theta - theta_cmd) + k_q q                                  [rad]
        theta_cmd = alpha_f + gamma_0 + clip(gamma_ff + k_h e_h + k_hi int(e_h)
                                             + k_hdot e_hdot, +/-theta_cmd_limit)
        e_h = h_ref - h [ft],  e_hdot = hdot_ref - hdot [ft/s],  gamma_ff = hdot_ref / V_t [rad]

    ``alpha_f`` is the angle of attack low-passed over ``alpha_tau_s`` and ``gamma_0`` the trim's
    theta - alpha: the pitch command follows the angle of attack the current speed needs, so
    the attitude loop holds a flight path and a speed change does not become an altitude error
    (with the trim attitude instead, a deceleration 300 -> 200 KCAS at 1 kt/s lost 1,040 ft).

    Pitch gains are scheduled on dynamic pressure (x ``qbar_ref_psf / qbar``, at most
    ``schedule_max``), the elevator power scaling with it; the pitch integrator stops while the
    elevator is at a stop.

    Autothrottle (thrust fraction ``u``, ``throttle = sqrt(u)``)::

        u = throttle_trim^2 + k_v e_v + k_vi int(e_v) + k_vdot vdot_ref + k_gamma gamma_ff
        e_v = kcas_ref - kcas_f [kt],  vdot_ref [kt/s]

    ``kcas_f`` is the calibrated airspeed through a complementary filter: low-passed over
    ``kcas_tau_s``, with the inertial acceleration ``udot`` (x KCAS/TAS) filling in the fast
    part, so gusts do not drive the throttle but a real speed change does without lag (in light
    turbulence the throttle moved 0.17 RMS on the raw airspeed, 0.05 filtered).

    JSBSim's turbine gives a steady thrust idle + (max - idle) throttle^2, so ``u`` is linear in
    thrust. The feedforwards put the thrust of the reference's acceleration and climb angle in
    at once (about W (vdot/g + gamma) / (4 dT/du) at 20,000 ft / 300 KCAS). Below idle (u < 0)
    the rest of the command extends the speedbrake, full at ``u = -u_speedbrake`` (idle alone
    does not decelerate a B747 at 2 kt/s from 350 KCAS at 5,000 ft).

    Tuned on the JSBSim B747 over 5,000-35,000 ft and 200-350 KCAS (README, "Manoeuvres").
    """

    k_theta: float = 2.0            # rad/rad
    k_q: float = 1.5                # rad/(rad/s)
    k_theta_i: float = 0.5          # rad/(rad s)
    k_h: float = 5.0e-4             # rad/ft
    k_hi: float = 5.0e-6            # rad/(ft s)
    k_hdot: float = 5.0e-3          # rad/(ft/s)
    theta_cmd_limit: float = 0.1    # rad of flight-path command about the trim's
    alpha_tau_s: float = 1.0        # s
    kcas_tau_s: float = 5.0         # s
    k_v: float = 0.12               # 1/kt
    k_vi: float = 0.008             # 1/(kt s)
    k_vdot: float = 0.18            # 1/(kt/s)
    k_gamma: float = 3.5            # 1/rad
    u_speedbrake: float = 0.2       # thrust fraction of full speedbrake; 0 never extends it
    qbar_ref_psf: float = 289.0     # lbf/ft^2, where k_theta, k_theta_i, k_q hold as given
    schedule_max: float = 3.0       # - largest gain factor qbar_ref / qbar

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise SimulationError(f"hold gain {f.name}={v!r} must be a finite number >= 0")
        for name in ("alpha_tau_s", "kcas_tau_s", "qbar_ref_psf", "schedule_max"):
            if getattr(self, name) <= 0:
                raise SimulationError(f"hold gain {name}={getattr(self, name)!r} must be positive")


class LongitudinalHold:
    """Pitch-attitude/altitude hold on the elevator and autothrottle on calibrated airspeed.

    Without a profile it holds the trim altitude and airspeed; with one
    (:class:`ftfc.core.manoeuvres.LongitudinalProfile`) it follows its altitude, vertical-speed
    and airspeed references, sampled once per JSBSim step from the start of the run (the last
    sample holds after the last manoeuvre). Stepped once per JSBSim step by
    :meth:`JsbsimPlant.step`; its integrators are anti-wound (frozen while the command they
    feed is clipped). The autothrottle drives every engine it has not been told to leave alone
    (:meth:`release_engine`: a failed engine).
    """

    def __init__(self, fdm: Any, trim_point: TrimPoint, gains: HoldGains, dt: float,
                 profile: LongitudinalProfile | None = None,
                 elevator_limits_rad: tuple[float, float] = (-0.35, 0.175)) -> None:
        self.gains, self.dt = gains, dt
        # the command is a deviation from the trim deflection: its room is what trim leaves
        lo, hi = elevator_limits_rad
        self.elevator_range_rad = (lo - trim_point.elevator_rad, hi - trim_point.elevator_rad)
        c = trim_point.condition
        self.profile = profile if profile is not None else plan_profile((), c.altitude_ft, c.kcas)
        if abs(self.profile.altitude_ft - c.altitude_ft) > 1e-6 or abs(self.profile.kcas - c.kcas) > 1e-6:
            raise SimulationError(
                f"the profile starts at {self.profile.altitude_ft:g} ft / {self.profile.kcas:g} KCAS, "
                f"the trim at {c}; plan it from the trim condition")
        ref = self.profile.sample(dt)
        # one list of plain tuples: one index and an unpack per step, cheaper than four arrays
        self._ref = list(zip(*(ref[k].tolist() for k in ("altitude_ft", "hdot_fps", "kcas",
                                                        "kcas_rate_kt_s"))))
        self.theta_ref = trim_point.theta_rad
        self.alpha_trim = trim_point.alpha_rad
        self.thr_ref = trim_point.throttle
        g = lambda p: jsb.getter(fdm, p)  # noqa: E731
        self._h, self._hdot, self._vc = g(jsb.ALTITUDE), g(jsb.HDOT), g(jsb.VC)
        self._theta, self._q, self._vt, self._alpha = g(jsb.THETA), g(jsb.Q), g(jsb.VT), g(jsb.ALPHA)
        self._qbar, self._udot = g(jsb.QBAR), g(jsb.UDOT)
        self._de = jsb.setter(fdm, jsb.FTFC_ELEVATOR_CMD)
        self._sb = jsb.setter(fdm, jsb.SPEEDBRAKE_CMD_NORM)
        thr = [jsb.THROTTLE_CMD.format(k=k) for k in range(jsb.N_ENGINES_MAX)]
        self._thr_all = tuple(jsb.setter(fdm, p) for p in thr if jsb.has_property(fdm, p))
        self.reset()

    @property
    def n_engines(self) -> int:
        """Number of engines (throttles) of the model."""
        return len(self._thr_all)

    def reset(self) -> None:
        """Zero the integrators and the elevator deviation, back to the profile's start, every
        engine driven again."""
        self.released: set[int] = set()
        self._set_thr = list(self._thr_all)  # the step closure iterates this very list
        self._de(0.0)
        self._sb(0.0)
        self.step, self._state = self._stepper()

    def state(self) -> dict[str, float]:
        """The hold's internal state: references now, integrators, last commands.

        Keys: ``altitude_ref_ft``, ``hdot_ref_fps``, ``kcas_ref_kt``, ``kcas_rate_ref_kt_s``,
        ``int_h_ft_s``, ``int_v_kt_s``, ``int_theta_rad_s``, ``alpha_filtered_rad``,
        ``elevator_rad`` (deviation from trim), ``throttle`` (0..1, of the driven engines),
        ``speedbrake`` (0..1).
        """
        return self._state()

    @property
    def throttle(self) -> float:
        """Throttle of the engines the autothrottle drives, last command [0..1]."""
        return self._state()["throttle"]

    @property
    def elevator_rad(self) -> float:
        """Elevator command, deviation from the trim deflection [rad]."""
        return self._state()["elevator_rad"]

    def release_engine(self, k: int) -> None:
        """Stop commanding engine ``k`` (from 0); its throttle stays where it was last set."""
        if isinstance(k, bool) or not (isinstance(k, (int, np.integer)) and 0 <= k < self.n_engines):
            raise SimulationError(f"engine index {k!r} does not exist; use 0..{self.n_engines - 1}")
        if k not in self.released:
            self.released.add(int(k))
            self._set_thr.remove(self._thr_all[k])  # in place: the closure sees it

    def _stepper(self):
        """:meth:`step` (and a reader of its state) as closures over local constants and
        nonlocal state: it runs at every JSBSim step, and attribute look-ups were a third of its
        cost."""
        k, dt = self.gains, self.dt
        k_theta, k_thi, k_q = k.k_theta, k.k_theta_i, k.k_q
        k_h, k_hi, k_hdot, lim = k.k_h, k.k_hi, k.k_hdot, k.theta_cmd_limit
        k_v, k_vi, k_vdot, k_gamma = k.k_v, k.k_vi, k.k_vdot, k.k_gamma
        qbar_0, sch_max = k.qbar_ref_psf, k.schedule_max
        a_f = 1.0 - math.exp(-dt / k.alpha_tau_s)
        a_v = 1.0 - math.exp(-dt / k.kcas_tau_s)
        de_lo, de_hi = self.elevator_range_rad
        # The autothrottle commands u = throttle^2: the steady thrust of JSBSim's turbine is
        # idle + (max - idle) * throttle^2 (FGTurbine::Run via N2), so the loop is linear in
        # thrust and keeps its gain near idle, where throttle-linear gains fade.
        u_ref, sqrt = self.thr_ref ** 2, math.sqrt
        inv_u_sb = 1.0 / k.u_speedbrake if k.u_speedbrake > 0 else 0.0
        get_h, get_hdot, get_vc, get_vt = self._h, self._hdot, self._vc, self._vt
        get_theta, get_q, get_alpha, get_qbar = self._theta, self._q, self._alpha, self._qbar
        get_udot = self._udot
        set_de, set_thr, set_sb = self._de, self._set_thr, self._sb
        R = self._ref
        n = len(R)
        gamma_0 = self.theta_ref - self.alpha_trim  # theta - alpha of the (wings-level) trim
        i = 0
        h_r, hd_r, v_r, vd_r = R[0]
        int_h = int_v = int_th = de = sb = 0.0
        alpha_f, thr, vc_f = self.alpha_trim, self.thr_ref, self.profile.kcas

        def step() -> None:
            """One update of elevator, throttle and speedbrake from the current state."""
            nonlocal i, h_r, hd_r, v_r, vd_r, alpha_f, vc_f, int_h, int_v, int_th, de, thr, sb
            if i < n:
                h_r, hd_r, v_r, vd_r = R[i]
                i += 1
            # pitch: flight-path command from the altitude error, then the attitude loop
            alpha_f += a_f * (get_alpha() - alpha_f)
            e_h = h_r - get_h()
            inv_vt = 1.0 / get_vt()
            gamma_ff = hd_r * inv_vt
            raw = gamma_ff + k_h * e_h + k_hi * int_h + k_hdot * (hd_r - get_hdot())
            dth = lim if raw > lim else -lim if raw < -lim else raw
            if dth == raw:
                int_h += e_h * dt
            e_th = get_theta() - alpha_f - gamma_0 - dth
            sch = qbar_0 / get_qbar()  # elevator power scales with qbar
            if sch > sch_max:
                sch = sch_max
            de = sch * (k_theta * e_th + k_thi * int_th + k_q * get_q())
            if de_lo < de < de_hi:
                int_th += e_th * dt
            else:  # the elevator is at a stop: anti-windup
                de = de_hi if de >= de_hi else de_lo
            set_de(de)
            # autothrottle, and the speedbrake for what idle cannot do
            vc = get_vc()
            vc_f += a_v * (vc - vc_f) + vc * inv_vt * get_udot() * dt
            e_v = v_r - vc_f
            u = u_ref + k_v * e_v + k_vi * int_v + k_vdot * vd_r + k_gamma * gamma_ff
            if u > 0.0:
                if u < 1.0:
                    int_v += e_v * dt
                    thr = sqrt(u)
                else:
                    thr = 1.0
                if sb:
                    sb = 0.0
                    set_sb(0.0)
            else:  # below idle: the rest of the command extends the speedbrake (split range)
                thr = 0.0
                sb = -u * inv_u_sb
                if sb >= 1.0 or not inv_u_sb:  # saturated (or no speedbrake): anti-windup
                    sb = 1.0 if inv_u_sb else 0.0
                else:
                    int_v += e_v * dt
                set_sb(sb)
            for s in set_thr:
                s(thr)

        def state() -> dict[str, float]:
            return {"altitude_ref_ft": h_r, "hdot_ref_fps": hd_r, "kcas_ref_kt": v_r,
                    "kcas_rate_ref_kt_s": vd_r, "int_h_ft_s": int_h, "int_v_kt_s": int_v,
                    "int_theta_rad_s": int_th, "alpha_filtered_rad": alpha_f, "elevator_rad": de,
                    "throttle": thr, "speedbrake": sb}

        return step, state


class JsbsimPlant:
    """The composed JSBSim B747, trimmed at a flight condition, stepped one JSBSim step at a time.

    Parameters
    ----------
    aircraft : ComposedAircraft
        The composition to fly (usually with actuator dynamics).
    condition : FlightCondition
        Trim condition.
    dt_s : float
        JSBSim time step [s]; default 1/120 (the caller runs slower loops at integer divisors).
    seed : int
        Turbulence seed, 0 .. 2**31 - 3 (passed to JSBSim as ``seed + 1``, see module notes).
    turbulence : Turbulence
        Turbulence model; default none.
    longitudinal_hold : bool
        Hold pitch/altitude and airspeed inside :meth:`step` (default True).
    hold_gains : HoldGains, optional
        Gains of the hold.

    Attributes
    ----------
    fdm : jsbsim.FGFDMExec
        The JSBSim model (use with care: the plant binds property nodes to it).
    trim_point : TrimPoint
        The trimmed state flown from.
    dt_s : float
        Time step [s].
    failure_reason : str
        Why :meth:`step` returned False ("" while healthy).

    Raises
    ------
    AircraftError, TrimError, SimulationError
        Loading fails, the condition does not trim, or the settings are invalid.
    """

    def __init__(self, aircraft: ComposedAircraft, condition: FlightCondition, dt_s: float = 1 / 120,
                 seed: int = 0, turbulence: Turbulence | None = None, longitudinal_hold: bool = True,
                 hold_gains: HoldGains | None = None, manoeuvres: Sequence[Manoeuvre] = ()) -> None:
        if not isinstance(aircraft, ComposedAircraft):
            raise SimulationError(f"JsbsimPlant needs a ComposedAircraft, got {type(aircraft).__name__}")
        if not (isinstance(dt_s, (int, float)) and 0 < dt_s <= 0.05):
            raise SimulationError(f"dt_s={dt_s!r} is not a time step in (0, 0.05] s; use 1/120")
        self.aircraft = aircraft
        self.condition = condition
        self.dt_s = float(dt_s)
        self.turbulence = turbulence if turbulence is not None else Turbulence()
        if not isinstance(self.turbulence, Turbulence):
            raise SimulationError(f"turbulence must be a Turbulence, got {type(turbulence).__name__}")
        self._use_hold = bool(longitudinal_hold)
        self._hold_gains = hold_gains or HoldGains()
        if manoeuvres and not self._use_hold:
            raise SimulationError("manoeuvres are flown by the longitudinal hold; "
                                  "give longitudinal_hold=True")
        # planned once: the references of every reset are the same
        self.profile = plan_profile(tuple(manoeuvres), condition.altitude_ft, condition.kcas)
        self.hold: LongitudinalHold | None = None
        self.reset(seed)

    # -- set-up ------------------------------------------------------------------------------
    def _bind(self) -> None:
        f, g, s = self.fdm, jsb.getter, jsb.setter
        self._run = f.run
        self._beta, self._p, self._r, self._phi = g(f, jsb.BETA), g(f, jsb.P), g(f, jsb.R), g(f, jsb.PHI)
        self._h, self._vc, self._mach = g(f, jsb.ALTITUDE), g(f, jsb.VC), g(f, jsb.MACH)
        self._theta, self._t = g(f, jsb.THETA), g(f, jsb.SIM_TIME)
        self._vt, self._agl = g(f, jsb.VT), g(f, jsb.ALTITUDE_AGL)
        self._cmd = {ch.name: s(f, ch.command) for ch in self.aircraft.channels}
        self._set_ail, self._set_rud = self._cmd["aileron"], self._cmd["rudder"]
        self._eff = {"aileron": g(f, jsb.LEFT_AILERON_POS), "rudder": g(f, jsb.RUDDER_POS)}
        self._eff_ail, self._eff_rud = self._eff["aileron"], self._eff["rudder"]
        thrust = [jsb.ENGINE_THRUST.format(k=k) for k in range(jsb.N_ENGINES_MAX)]
        self._thrust = tuple(g(f, p) for p in thrust if jsb.has_property(f, p))
        self._seg_out = {ch.name: tuple(g(f, sg.output) for sg in ch.segments)
                         for ch in self.aircraft.channels}
        self._seg_set = {ch.name: tuple({
            "allocation": s(f, sg.allocation), "bias": s(f, sg.bias),
            "effectiveness": s(f, sg.effectiveness), "stuck": s(f, sg.fail_stuck),
            "float": s(f, sg.fail_zero), "hardover": s(f, sg.fail_hardover)}
            for sg in ch.segments) for ch in self.aircraft.channels}

    def reset(self, seed: int | None = None) -> TrimPoint:
        """A fresh start: reload the aircraft, trim, clear faults and commands, (re)seed.

        The FDM is reloaded (about 10 ms with the trim) rather than re-initialised, because
        JSBSim keeps actuator, engine and turbulence-filter states over ``run_ic``; so a reset
        with a seed gives bit for bit the run of a new plant with that seed. Property nodes are
        bound anew: getters taken from the old FDM must not be kept.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
                    or not 0 <= seed <= _MAX_SEED:
                raise SimulationError(f"seed={seed!r} is not an integer 0..{_MAX_SEED}")
            self.seed = int(seed)
        self.fdm = self.aircraft.load()
        self.fdm.set_dt(self.dt_s)
        self._bind()
        self.trim_point = trim(self.fdm, self.condition)
        f = self.fdm
        jsb.put(f, jsb.RANDOM_SEED, self.seed + 1)  # reseeds the turbulence generator now
        jsb.put(f, jsb.ATMOSPHERE_SEED, self.seed + 1)  # ... and so does this one: keep them equal
        tb = self.turbulence
        jsb.put(f, jsb.TURB_SEVERITY, tb.severity)
        jsb.put(f, jsb.TURB_WINDSPEED_20FT, tb.windspeed_20ft_fps)
        jsb.put(f, jsb.TURB_TYPE, _TURB_TYPES[tb.kind])
        self.hold = (LongitudinalHold(f, self.trim_point, self._hold_gains, self.dt_s, self.profile)
                     if self._use_hold else None)
        self._hold_step = self.hold.step if self.hold is not None else None
        self.failure_reason = ""
        self.engine_faults: dict[int, str] = {}  # the reload above cleared JSBSim's
        self._t_start = self._t()
        self._step = self._make_step()
        return self.trim_point

    # -- commands and faults -----------------------------------------------------------------
    def set_lateral_command(self, aileron_rad: float, rudder_rad: float) -> None:
        """Python-side channel commands [rad of effective deflection], added to the trim."""
        self._set_ail(aileron_rad)
        self._set_rud(rudder_rad)

    def set_yaw_damper(self, engaged: bool) -> None:
        """Engage (True) or release the stock yaw damper law in the rudder channel at run time."""
        jsb.put(self.fdm, self.aircraft.yaw_damper_engage, 1.0 if engaged else 0.0)

    def _segments(self, channel: str) -> tuple[dict[str, Any], ...]:
        try:
            return self._seg_set[channel]
        except KeyError:
            raise SimulationError(f"no channel {channel!r}; the plant has "
                                  f"{sorted(self._seg_set)}") from None

    def set_allocation(self, channel: str, gains: Sequence[float]) -> None:
        """Allocation gains a_k of the segments of ``channel`` (healthy default 1/n each)."""
        segs = self._segments(channel)
        if len(gains) != len(segs):
            raise SimulationError(f"{channel} has {len(segs)} segments, {len(gains)} gains given")
        for sg, a in zip(segs, gains):
            sg["allocation"](float(a))

    def reset_allocation(self) -> None:
        """All allocation gains back to 1/n."""
        for segs in self._seg_set.values():
            for sg in segs:
                sg["allocation"](1.0 / len(segs))

    def inject_actuator_fault(self, channel: str, segment_index: int, kind: str,
                              value: float | None = None) -> None:
        """Fault one actuator segment.

        Parameters
        ----------
        channel : str
            ``"aileron"`` or ``"rudder"``.
        segment_index : int
            Segment, from 0.
        kind : str
            ``"stuck"`` (JSBSim fail_stuck: holds its last output), ``"float"`` (fail_zero:
            the input becomes 0, the output follows through lag and rate limit),
            ``"hardover"`` (see ``value``), ``"loe"`` (effectiveness gain = ``value``, e.g. 0.5),
            ``"bias"`` (``value`` rad added at the segment command).
        value : float, optional
            Needed for ``"loe"`` and ``"bias"``. For ``"hardover"``: None uses JSBSim's
            fail_hardover, which drives the segment to its clip limit with the sign of its input
            EVERY frame (it follows the command across zero, and at a zero command the sign of
            round-off decides); +1 or -1 instead runs the segment to that stop and keeps it there
            (a bias of 10 x the segment limit at its command, so lag and rate limit still apply).
        """
        segs = self._segments(channel)
        if not (isinstance(segment_index, (int, np.integer)) and 0 <= segment_index < len(segs)):
            raise SimulationError(f"{channel} segment {segment_index!r} does not exist; "
                                  f"use 0..{len(segs) - 1}")
        sg = segs[segment_index]
        if kind == "hardover" and value is not None:
            if value not in (1, -1):
                raise SimulationError(f"hardover direction {value!r} must be +1, -1 or None "
                                      "(None: JSBSim's sign-following fail_hardover)")
            ch = self.aircraft.channel(channel)
            sg["bias"](10.0 * value * ch.limit_rad / ch.n_segments)
        elif kind in ("stuck", "float", "hardover"):
            sg[kind](1.0)
        elif kind in ("loe", "bias"):
            if value is None or not math.isfinite(value):
                raise SimulationError(f"fault {kind!r} needs a finite value "
                                      f"({'effectiveness, e.g. 0.5' if kind == 'loe' else 'bias [rad]'})")
            sg["effectiveness" if kind == "loe" else "bias"](float(value))
        else:
            raise SimulationError(f"actuator fault kind {kind!r} is unknown; use one of {list(FAULT_KINDS)}")

    def clear_actuator_faults(self) -> None:
        """Clear malfunction flags, biases and losses of effectiveness (allocation untouched).

        JSBSim keeps malfunction flags over a reset, hence this explicit clear.
        """
        for segs in self._seg_set.values():
            for sg in segs:
                sg["stuck"](0.0)
                sg["float"](0.0)
                sg["hardover"](0.0)
                sg["bias"](0.0)
                sg["effectiveness"](1.0)

    # -- engines -----------------------------------------------------------------------------
    @property
    def n_engines(self) -> int:
        """Number of engines of the model (4 for the B747)."""
        return len(self._thrust)

    def engine_thrust_lbs(self, k: int) -> float:
        """Thrust of engine ``k`` (from 0, left wing tip first) [lbf]."""
        return self._thrust[self._engine_index(k)]()

    def throttle_position(self, k: int) -> float:
        """Throttle position engine ``k`` reads [0..1]."""
        return jsb.get(self.fdm, jsb.THROTTLE_POS.format(k=self._engine_index(k)))

    def _engine_index(self, k: int) -> int:
        if isinstance(k, bool) or not (isinstance(k, (int, np.integer)) and 0 <= k < self.n_engines):
            raise SimulationError(f"engine {k!r} does not exist; the model has engines "
                                  f"0..{self.n_engines - 1} (engine_1..engine_{self.n_engines} in files)")
        return int(k)

    def inject_engine_fault(self, k: int, kind: str) -> None:
        """Fail engine ``k`` (from 0, left wing tip first; ``engine_{k+1}`` in files).

        Parameters
        ----------
        k : int
            Engine index.
        kind : {"out", "stuck"}
            ``"out"``: thrust lost (fuel cut off, the engine spools down to windmilling and does
            not relight; JSBSim models no windmill drag, so its thrust is 0). ``"stuck"``: the
            engine ignores its throttle and stays at the position it has now (its thrust then
            changes only with Mach and altitude, as the engine tables say: at a steady flight
            condition it is the thrust at onset). Either way the autothrottle drives the other
            engines from now on.

        Raises
        ------
        SimulationError
            Unknown engine or kind, or a cut-off asked before the first step after the trim
            (JSBSim's end-of-trim logic would silently clear it).
        """
        k = self._engine_index(k)
        if kind not in ENGINE_FAULT_KINDS:
            raise SimulationError(f"engine fault kind {kind!r} is unknown; use one of "
                                  f"{list(ENGINE_FAULT_KINDS)}")
        if kind == "out":
            if not self._t() > self._t_start:
                raise SimulationError("an engine cut-off before the first step after the trim is "
                                      "undone by JSBSim; step the plant once first (onset > 0)")
            # the cutoff command acts on the active engine only; -1 afterwards is "all" again,
            # which reads back as the AND over the engines (0) and writes nothing
            jsb.put(self.fdm, jsb.ACTIVE_ENGINE, k)
            jsb.put(self.fdm, jsb.CUTOFF_CMD, 1)
            jsb.put(self.fdm, jsb.ACTIVE_ENGINE, -1)
        if self.hold is not None:
            self.hold.release_engine(k)
        self.engine_faults[k] = kind

    # -- stepping ----------------------------------------------------------------------------
    def step(self) -> bool:
        """Advance one JSBSim step (the longitudinal hold first, when on).

        Returns
        -------
        bool
            False when JSBSim fails, a state is not finite or the aircraft is below 100 ft above
            ground; :attr:`failure_reason` says which, and further calls return False.
        """
        return self._step()

    def stepper(self):
        """:meth:`step` as a plain function (bound to the current FDM; take it again after a
        :meth:`reset`), for loops that call it at every JSBSim step."""
        return self._step

    def _make_step(self):
        hold, run, get_vt, get_phi, get_agl, get_t = (self._hold_step, self._run, self._vt,
                                                      self._phi, self._agl, self._t)
        plant = self

        def step() -> bool:
            if plant.failure_reason:
                return False
            if hold is not None:
                hold()
            if not run():
                plant.failure_reason = f"JSBSim run() failed at t = {get_t():.3f} s"
                return False
            vt, phi = get_vt(), get_phi()
            if not (vt == vt and phi == phi and abs(vt) < 1e5):  # NaN / blow-up
                plant.failure_reason = f"non-finite state at t = {get_t():.3f} s"
                return False
            if get_agl() < 100.0:
                plant.failure_reason = f"below 100 ft above ground at t = {get_t():.3f} s"
                return False
            return True

        return step

    # -- reads -------------------------------------------------------------------------------
    def lateral_state(self, out: np.ndarray) -> np.ndarray:
        """Fill ``out[:4]`` with the true ``[beta, p, r, phi]`` [rad, rad/s, rad/s, rad]."""
        out[0] = self._beta()
        out[1] = self._p()
        out[2] = self._r()
        out[3] = self._phi()
        return out

    @property
    def time_s(self) -> float:
        """Simulation time [s]."""
        return self._t()

    @property
    def start_time_s(self) -> float:
        """Simulation time of the trimmed start [s]: the profile's time 0 (its sample k is the
        reference of the step from ``start_time_s + k dt_s``)."""
        return self._t_start

    @property
    def altitude_ft(self) -> float:
        """Altitude above sea level [ft]."""
        return self._h()

    @property
    def kcas(self) -> float:
        """Calibrated airspeed [kt]."""
        return self._vc()

    @property
    def mach(self) -> float:
        """Mach number [-]."""
        return self._mach()

    @property
    def theta_rad(self) -> float:
        """Pitch attitude [rad]."""
        return self._theta()

    @property
    def aileron_rad(self) -> float:
        """Effective aileron deflection, the sum of its segments [rad]."""
        return self._eff_ail()

    @property
    def rudder_rad(self) -> float:
        """Effective rudder deflection, the sum of its segments [rad]."""
        return self._eff_rud()

    def effective_deflection(self, channel: str) -> float:
        """Effective deflection of ``channel`` [rad]."""
        return self._eff[channel]()

    def segment_outputs(self, channel: str, out: np.ndarray) -> np.ndarray:
        """Fill ``out[:n]`` with each segment's contribution to the effective deflection [rad]."""
        for i, g in enumerate(self._seg_out[channel]):
            out[i] = g()
        return out

    def hot_getters(self) -> tuple:
        """Bound readers for a hot loop, in this order: beta, p, r, phi [rad, rad/s], altitude
        [ft], calibrated airspeed [kt], Mach, effective aileron and rudder [rad]."""
        return (self._beta, self._p, self._r, self._phi, self._h, self._vc, self._mach,
                self._eff_ail, self._eff_rud)

    def segment_getters(self, channel: str) -> tuple:
        """Bound readers of each segment's contribution to ``channel``'s deflection [rad]."""
        self._segments(channel)
        return self._seg_out[channel]

    def command_setters(self) -> tuple:
        """Bound writers of the aileron and rudder channel commands [rad] (as
        :meth:`set_lateral_command`)."""
        return self._set_ail, self._set_rud

    def n_segments(self, channel: str) -> int:
        """Number of segments of ``channel``."""
        return len(self._segments(channel))
