"""The longitudinal hold of the JSBSim plant: elevator and autothrottle (and speedbrake).

:class:`LongitudinalHold` keeps the trim altitude and calibrated airspeed, or follows a profile
of altitude, vertical-speed and airspeed references (:mod:`ftfc.core.manoeuvres`), one update
per JSBSim step, called by :meth:`ftfc.plant.jsbsim.plant.JsbsimPlant.step` before every
``run()``. It is the cheapest part of the loop it can be (a closure over bound property nodes
and local constants; :meth:`LongitudinalHold.state` reads its state when asked), because it
runs at 120 Hz for every minute of every JSBSim run: its arithmetic is one compiled function
(:func:`hold_update`) on a flat array of constants, state, references and inputs
(:data:`HOLD_LAYOUT`), which the closed loop's JSBSim driver also calls inside its compiled
per-sample call (:mod:`ftfc.loop.jsbsim`), so the hold costs no Python arithmetic there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from ftfc.core.errors import SimulationError
from ftfc.core.jit import jit
from ftfc.core.manoeuvres import LongitudinalProfile, plan_profile
from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.trim import TrimPoint

__all__ = ["HoldGains", "LongitudinalHold", "hold_update", "HOLD_LAYOUT",
           "HOLD_IN", "N_CONST", "N_STATE", "N_IN", "X_DE", "X_THR", "X_SB", "X_SB_SET"]

#: The hold's float array: ``N_CONST`` constants (``C_*``), ``N_STATE`` state values (``X_*``,
#: the commands of the last update among them; ``X_I`` the updates made, which selects the
#: row of references in use), the references ``(n, 4)`` (altitude [ft], vertical speed [ft/s],
#: KCAS [kt], KCAS rate [kt/s], one row a JSBSim step, the last held), then ``N_IN``
#: inputs (``IN_*``, :data:`HOLD_IN`), read before every update (a caller whose own reads hold
#: the altitude and the calibrated airspeed gives their offsets to :func:`hold_update` and
#: fills the last ``N_IN - 2``).
HOLD_LAYOUT = ("const", "state", "references", "inputs")
(C_A_F, C_A_V, C_K_THETA, C_K_THI, C_K_Q, C_K_H, C_K_HI, C_K_HDOT, C_LIM, C_K_V, C_K_VI,
 C_K_VDOT, C_K_GAMMA, C_QBAR0, C_SCH_MAX, C_DE_LO, C_DE_HI, C_U_REF, C_INV_U_SB, C_GAMMA_0,
 C_DT, C_N) = range(22)
N_CONST = 22
(X_I, X_ALPHA_F, X_VC_F, X_INT_H, X_INT_V, X_INT_TH, X_DE, X_THR, X_SB, X_SB_SET) = range(10)
N_STATE = 10
#: The hold's inputs, in the order of its input block (JSBSim properties of the adapter).
HOLD_IN = ("altitude", "vc", "alpha", "vt", "hdot", "theta", "qbar", "q", "udot")
(IN_H, IN_VC, IN_ALPHA, IN_VT, IN_HDOT, IN_THETA, IN_QBAR, IN_Q, IN_UDOT) = range(9)
N_IN = 9
#: :meth:`LongitudinalHold.state` keys: the references in use (columns of the references) and
#: the state values.
_REF_KEYS = ("altitude_ref_ft", "hdot_ref_fps", "kcas_ref_kt", "kcas_rate_ref_kt_s")
_STATE_KEYS = (("int_h_ft_s", X_INT_H), ("int_v_kt_s", X_INT_V), ("int_theta_rad_s", X_INT_TH),
               ("alpha_filtered_rad", X_ALPHA_F), ("elevator_rad", X_DE), ("throttle", X_THR),
               ("speedbrake", X_SB))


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
        self._ref = np.column_stack([np.asarray(ref[k], dtype=float) for k in (
            "altitude_ft", "hdot_fps", "kcas", "kcas_rate_kt_s")])
        self.theta_ref = trim_point.theta_rad
        self.alpha_trim = trim_point.alpha_rad
        self.thr_ref = trim_point.throttle
        props = dict(alpha=jsb.ALPHA, altitude=jsb.ALTITUDE, vt=jsb.VT, hdot=jsb.HDOT,
                     theta=jsb.THETA, qbar=jsb.QBAR, q=jsb.Q, vc=jsb.VC, udot=jsb.UDOT)
        self._get = {name: jsb.getter(fdm, props[name]) for name in HOLD_IN}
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
        self.array = self._pack()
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

    # -- the compiled update and its array -------------------------------------------------
    def _pack(self) -> np.ndarray:
        """The hold's float array (:data:`HOLD_LAYOUT`): constants, state at the profile's
        start, the references (n, 4) and the input block."""
        k, dt = self.gains, self.dt
        n = len(self._ref)
        a = np.zeros(N_CONST + N_STATE + 4 * n + N_IN)
        a[:N_CONST] = (1.0 - math.exp(-dt / k.alpha_tau_s), 1.0 - math.exp(-dt / k.kcas_tau_s),
                       k.k_theta, k.k_theta_i, k.k_q, k.k_h, k.k_hi, k.k_hdot, k.theta_cmd_limit,
                       k.k_v, k.k_vi, k.k_vdot, k.k_gamma, k.qbar_ref_psf, k.schedule_max,
                       *self.elevator_range_rad, self.thr_ref ** 2,
                       1.0 / k.u_speedbrake if k.u_speedbrake > 0 else 0.0,
                       self.theta_ref - self.alpha_trim,  # theta - alpha of the (wings-level) trim
                       dt, n)
        s = N_CONST
        a[s + X_ALPHA_F], a[s + X_THR], a[s + X_VC_F] = self.alpha_trim, self.thr_ref, self.profile.kcas
        a[N_CONST + N_STATE:N_CONST + N_STATE + 4 * n] = np.ravel(self._ref)
        return a

    def _stepper(self):
        """:meth:`step` (and a reader of its state) as closures over the hold's array and its
        bound property nodes: it runs at every JSBSim step, and attribute look-ups were a third
        of its cost when it was written in Python."""
        a = self.array
        reads = jsb.input_reader(self.getters(), a, a.size - N_IN)
        mv = memoryview(a)
        write = self.command_writer(a, 0)
        s = N_CONST
        o_h, o_vc = a.size - N_IN + IN_H, a.size - N_IN + IN_VC

        def step() -> None:
            """One update of elevator, throttle and speedbrake from the current state."""
            reads()
            hold_update(a, 0, o_h, o_vc)
            write()

        n = len(self._ref)

        def state() -> dict[str, float]:
            row = s + N_STATE + 4 * _ref_row(int(mv[s + X_I]), n)
            refs = {name: mv[row + j] for j, name in enumerate(_REF_KEYS)}
            return {**refs, **{name: mv[s + i] for name, i in _STATE_KEYS}}

        return step, state

    def command_writer(self, buf: np.ndarray, o: int, first=None):
        """A function writing the commands of the last :func:`hold_update` on the hold's array
        at ``buf[o]`` (its own, or the closed loop's copy of it) to JSBSim: elevator, the
        throttle of every engine driven, the speedbrake when it changed. ``first``: two
        ``(setter, index)`` pairs written before them from ``buf`` (the closed loop's aileron
        and rudder commands: every write of a sample in one Python call)."""
        mv = memoryview(buf)
        set_de, set_thr, set_sb = self._de, self._set_thr, self._sb
        s = o + N_CONST
        i_de, i_thr, i_sb, i_sb_set = s + X_DE, s + X_THR, s + X_SB, s + X_SB_SET
        lateral = first is not None
        (set_a, i_a), (set_b, i_b) = first if lateral else ((None, 0), (None, 0))

        def write() -> None:
            if lateral:
                set_a(mv[i_a])
                set_b(mv[i_b])
            set_de(mv[i_de])
            thr = mv[i_thr]
            for w in set_thr:  # the list release_engine changes in place
                w(thr)
            if mv[i_sb_set]:
                set_sb(mv[i_sb])

        return write

    def getters(self) -> tuple:
        """Bound readers of the hold's inputs, in the order of its input block (:data:`HOLD_IN`)."""
        return tuple(self._get[name] for name in HOLD_IN)


@jit(inline="always")
def _ref_row(i, n):
    """The row of references in use after ``i`` updates (of ``n`` rows): row ``i - 1``, the
    first before any update, the last held after the last."""
    return 0 if i == 0 else (i - 1 if i <= n else n - 1)


@jit(fastmath=False)
def hold_update(b, o, o_h, o_vc):
    """One update of the hold whose array starts at ``b[o]`` (:data:`HOLD_LAYOUT`), from the
    reads in its input block and the altitude [ft] and KCAS [kt] at ``b[o_h]``, ``b[o_vc]``: the elevator, throttle and speedbrake commands are left in its
    state (``X_SB_SET``: whether the speedbrake must be written). The arithmetic of
    :class:`HoldGains` in the order written there; compiled without contraction of
    multiply-adds, so it gives bit for bit what the same lines give in Python."""
    s = o + N_CONST
    n = int(b[o + C_N])
    i = int(b[s + X_I])
    if i < n:
        i += 1
        b[s + X_I] = i
    r = s + N_STATE + 4 * _ref_row(i, n)
    x = s + N_STATE + 4 * n
    h_r, hd_r, v_r, vd_r = b[r], b[r + 1], b[r + 2], b[r + 3]
    dt, lim = b[o + C_DT], b[o + C_LIM]
    int_h, int_v, int_th, sb = b[s + X_INT_H], b[s + X_INT_V], b[s + X_INT_TH], b[s + X_SB]
    # pitch: flight-path command from the altitude error, then the attitude loop
    alpha_f = b[s + X_ALPHA_F]
    alpha_f += b[o + C_A_F] * (b[x + IN_ALPHA] - alpha_f)
    e_h = h_r - b[o_h]
    inv_vt = 1.0 / b[x + IN_VT]
    gamma_ff = hd_r * inv_vt
    raw = (gamma_ff + b[o + C_K_H] * e_h + b[o + C_K_HI] * int_h
           + b[o + C_K_HDOT] * (hd_r - b[x + IN_HDOT]))
    dth = lim if raw > lim else -lim if raw < -lim else raw
    if dth == raw:
        int_h += e_h * dt
    e_th = b[x + IN_THETA] - alpha_f - b[o + C_GAMMA_0] - dth
    sch = b[o + C_QBAR0] / b[x + IN_QBAR]  # elevator power scales with qbar
    if sch > b[o + C_SCH_MAX]:
        sch = b[o + C_SCH_MAX]
    de = sch * (b[o + C_K_THETA] * e_th + b[o + C_K_THI] * int_th + b[o + C_K_Q] * b[x + IN_Q])
    de_lo, de_hi = b[o + C_DE_LO], b[o + C_DE_HI]
    if de_lo < de < de_hi:
        int_th += e_th * dt
    else:  # the elevator is at a stop: anti-windup
        de = de_hi if de >= de_hi else de_lo
    # autothrottle, and the speedbrake for what idle cannot do
    vc = b[o_vc]
    vc_f = b[s + X_VC_F]
    vc_f += b[o + C_A_V] * (vc - vc_f) + vc * inv_vt * b[x + IN_UDOT] * dt
    e_v = v_r - vc_f
    u = (b[o + C_U_REF] + b[o + C_K_V] * e_v + b[o + C_K_VI] * int_v + b[o + C_K_VDOT] * vd_r
         + b[o + C_K_GAMMA] * gamma_ff)
    inv_u_sb = b[o + C_INV_U_SB]
    sb_set = 0.0
    if u > 0.0:
        if u < 1.0:
            int_v += e_v * dt
            thr = math.sqrt(u)
        else:
            thr = 1.0
        if sb != 0.0:
            sb = 0.0
            sb_set = 1.0
    else:  # below idle: the rest of the command extends the speedbrake (split range)
        thr = 0.0
        sb = -u * inv_u_sb
        if sb >= 1.0 or inv_u_sb == 0.0:  # saturated (or no speedbrake): anti-windup
            sb = 1.0 if inv_u_sb != 0.0 else 0.0
        else:
            int_v += e_v * dt
        sb_set = 1.0
    b[s + X_ALPHA_F], b[s + X_VC_F] = alpha_f, vc_f
    b[s + X_INT_H], b[s + X_INT_V], b[s + X_INT_TH] = int_h, int_v, int_th
    b[s + X_DE], b[s + X_THR], b[s + X_SB], b[s + X_SB_SET] = de, thr, sb, sb_set
