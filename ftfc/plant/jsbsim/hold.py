"""The longitudinal hold of the JSBSim plant: elevator and autothrottle (and speedbrake).

:class:`LongitudinalHold` keeps the trim altitude and calibrated airspeed, or follows a profile
of altitude, vertical-speed and airspeed references (:mod:`ftfc.core.manoeuvres`), one update
per JSBSim step, called by :meth:`ftfc.plant.jsbsim.plant.JsbsimPlant.step` before every
``run()``. It is the cheapest part of the loop it can be (a closure over bound property nodes
and local constants; :meth:`LongitudinalHold.state` reads its state when asked), because it
runs at 120 Hz for every minute of every JSBSim run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ftfc.core.errors import SimulationError
from ftfc.core.manoeuvres import LongitudinalProfile, plan_profile
from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.trim import TrimPoint

__all__ = ["HoldGains", "LongitudinalHold"]


@dataclass(frozen=True)
class HoldGains:
    """Gains of the longitudinal hold (one set for the whole envelope, see the README).

    Pitch (elevator, positive pitches nose down)::

        de        = k_theta e_theta + k_theta_i int(e_theta) + k_q q,  e_theta = theta - theta_cmd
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
