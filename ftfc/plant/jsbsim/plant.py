"""The nonlinear plant: the composed JSBSim B747, trimmed, stepped from Python.

:class:`JsbsimPlant` loads a :class:`ftfc.plant.jsbsim.aircraft.ComposedAircraft`, trims it (gear up) at a
:class:`ftfc.plant.jsbsim.trim.FlightCondition`, switches on seeded turbulence and then offers a small,
allocation-free run-time interface: lateral channel commands in rad of effective deflection,
allocation gains, actuator faults, one JSBSim step at a time, and cheap reads of the state.
Every hot-loop access goes through JSBSim property nodes bound at construction (no string
look-ups, no pandas).

The lateral axis is the caller's (the LQR and the UIO banks); the longitudinal axis is flown here
(:class:`LongitudinalHold`, stepped inside :meth:`JsbsimPlant.step` before every JSBSim step): it
holds the trim altitude and airspeed through minutes of lateral manoeuvring, or follows a
profile of altitude and airspeed references planned from the trim point
(:mod:`ftfc.core.manoeuvres`). Engines can fail (:meth:`JsbsimPlant.inject_engine_fault`); the
autothrottle then drives the others.

Engines, measured on jsbsim 1.3.3's B747 (four GE CF6-80C2 turbines): one engine is cut off with
``propulsion/active_engine = k`` then ``propulsion/cutoff_cmd = 1`` (the command acts on the
active engine only; ``active_engine = -1``, the default, means all). Thrust is 0 from the next
frame, N1/N2 spool down to windmilling (N2 about 19 %) and the engine does not relight: 30 s
later it is still out, and its throttle is ignored. A cut-off written before the first frame
after a trim is cleared by JSBSim (its end-of-trim step sets every running engine's Cutoff to
false), hence the plant refuses it. Writing ``propulsion/engine[k]/set-running = 0`` in flight
is no engine failure: one frame without thrust, then the engine relights (qbar above 30 psf and
N2 above 15 %). ``fcs/mixture-cmd-norm[k]`` does nothing to a turbine. An empty feed tank
(``propulsion/tank[k]/contents-lbs = 0``) starves the engine within 0.1 s (another flameout).
JSBSim's ``direct`` thruster has no windmill drag: a failed engine's thrust is exactly 0, the same
as an idle one at 20,000 ft / 300 KCAS, where the idle-thrust table gives 0.

Seeds: JSBSim's turbulence generator is reseeded whenever ``simulation/randomseed`` or
``atmosphere/randomseed`` is written (the last write wins; measured on jsbsim 1.3.3), so the
plant writes both, after the trim. JSBSim maps its seeds 0, 1, -1 and 2**31 - 1 to one stream
(a multiplicative congruential generator), so the plant passes ``seed + 1`` and accepts seeds
0 .. 2**31 - 3: distinct ftfc seeds give distinct turbulence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import ComposedAircraft
from ftfc.core.errors import SimulationError
from ftfc.core.manoeuvres import Manoeuvre, plan_profile
from ftfc.plant.jsbsim.hold import HoldGains, LongitudinalHold
from ftfc.plant.jsbsim.trim import FlightCondition, TrimPoint, trim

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
    manoeuvres : sequence of Manoeuvre
        Longitudinal manoeuvres from the trimmed start (:func:`ftfc.core.manoeuvres.plan_profile`
        plans them from ``condition``); none: the trim point is held. Needs the hold.

    Attributes
    ----------
    fdm : jsbsim.FGFDMExec
        The JSBSim model (use with care: the plant binds property nodes to it).
    trim_point : TrimPoint
        The trimmed state flown from.
    profile : LongitudinalProfile
        The altitude and airspeed references the hold follows (time 0 at :attr:`start_time_s`).
    engine_faults : dict of int to str
        Engines failed since the last reset (index from 0 -> kind).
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
            jsb.cut_engine(self.fdm, k)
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

    def stepper(self, checked: bool = True, hold: bool = True):
        """:meth:`step` as a plain function (bound to the current FDM; take it again after a
        :meth:`reset`), for loops that call it at every JSBSim step.

        ``checked=False``: the hold and JSBSim's step only, for a caller that checks the
        state itself every step (the closed loop checks non-finite outputs, bank angle and
        altitude loss in its per-sample step); a failed JSBSim step still returns False and
        sets :attr:`failure_reason`. Saves the three reads and tests of the checked step
        (0.9 us of a 7.9 us step measured on the B747). ``hold=False`` (with
        ``checked=False``): JSBSim's step alone, for a caller that updates the hold itself
        (:func:`ftfc.plant.jsbsim.hold.hold_update` on a copy of :attr:`hold`'s array, and
        ``hold.command_writer``) and calls :meth:`note_step_failure` when the step returns False.
        """
        if checked:
            return self._step
        if not hold:
            return self._run
        hold_step, run = self._hold_step, self._run
        note = self.note_step_failure

        def step() -> bool:
            if hold_step is not None:
                hold_step()
            if run():
                return True
            note()
            return False

        return step

    def note_step_failure(self) -> None:
        """Set :attr:`failure_reason` for a JSBSim step that returned False."""
        self.failure_reason = f"JSBSim run() failed at t = {self._t():.3f} s"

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

    def measured_getters(self, names: Sequence[str]) -> tuple:
        """Bound readers of the measured inputs ``names`` of a linear model of this aircraft
        (``LinearModel.measured_names``, :data:`ftfc.plant.jsbsim.adapter.MEASURED_INPUTS`)."""
        unknown = [n for n in names if n not in jsb.MEASURED_INPUTS]
        if unknown:
            raise SimulationError(f"the JSBSim plant measures no input {unknown[0]!r}; it has "
                                  f"{list(jsb.MEASURED_INPUTS)}")
        return tuple(jsb.getter(self.fdm, jsb.MEASURED_INPUTS[n]) for n in names)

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
