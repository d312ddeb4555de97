"""Trimmed flight conditions of the JSBSim aircraft.

:func:`trim` puts a loaded FDM into steady, wings-level flight at a :class:`FlightCondition`
with JSBSim's full trim (mode 1), the gear UP (the stock B747 starts with it down), and then
checks the trimmed state itself (accelerations near zero, altitude and airspeed as asked, not on
the ground) rather than trusting JSBSim's return value: modes that "succeed" without trimming
exist, and a failed trim falls back to the initial conditions. The result is a frozen
:class:`TrimPoint` whose :meth:`TrimPoint.as_dict` carries units in its keys, as the ``trim``
record of a :class:`ftfc.core.models.LinearModel`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.core.errors import TrimError

__all__ = ["FlightCondition", "TrimPoint", "trim", "TRIM_TOLERANCES"]

#: Largest residuals accepted in a trimmed state: translational accelerations [ft/s^2],
#: angular accelerations [rad/s^2], altitude [ft], calibrated airspeed [kt]. JSBSim's own trim
#: tolerances are 1e-3 ft/s^2 and 1e-4 rad/s^2 on its targets; these are a little looser so that
#: they only catch a trim that did not happen.
TRIM_TOLERANCES = {
    "accel_ft_s2": 0.05,
    "angular_accel_rad_s2": 1e-3,
    "altitude_ft": 1.0,
    "kcas_kt": 0.5,
}
_MAX_ENGINES = 4  # the B747; engines beyond what the model has are skipped


@dataclass(frozen=True)
class FlightCondition:
    """A steady, wings-level flight condition.

    Parameters
    ----------
    altitude_ft : float
        Altitude above sea level [ft], 1,000 to 45,000.
    kcas : float
        Calibrated airspeed [kt], 100 to 500.
    gamma_deg : float
        Flight-path angle [deg], -10 to 10; 0 is level flight.
    """

    altitude_ft: float
    kcas: float
    gamma_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, hi in (("altitude_ft", 1000.0, 45000.0), ("kcas", 100.0, 500.0),
                             ("gamma_deg", -10.0, 10.0)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise TrimError(f"flight condition {name}={value!r} is not a finite number; "
                                f"give a number from {lo:g} to {hi:g}")
            if not lo <= value <= hi:
                raise TrimError(f"flight condition {name}={value:g} is outside {lo:g}..{hi:g}; "
                                "the B747 model is not meant to be flown there")
            object.__setattr__(self, name, float(value))

    @property
    def gamma_rad(self) -> float:
        """Flight-path angle [rad]."""
        return math.radians(self.gamma_deg)

    def __str__(self) -> str:
        g = f", gamma {self.gamma_deg:g} deg" if self.gamma_deg else ""
        return f"{self.altitude_ft:,.0f} ft / {self.kcas:g} KCAS{g}"


@dataclass(frozen=True)
class TrimPoint:
    """A trimmed state of the JSBSim aircraft (radians inside).

    Attributes
    ----------
    condition : FlightCondition
        What was asked.
    mach : float
        Mach number [-].
    vt_fps : float
        True airspeed [ft/s].
    qbar_psf : float
        Dynamic pressure [lbf/ft^2].
    alpha_rad, theta_rad, beta_rad, phi_rad : float
        Angle of attack, pitch attitude, sideslip, bank [rad].
    throttle : float
        Throttle command of each engine, all equal [0..1].
    elevator_cmd_norm, pitch_trim_cmd_norm : float
        Stock elevator command and the pitch trim JSBSim's trim wrote [-1..1].
    aileron_trim_cmd_norm, rudder_trim_cmd_norm : float
        Aileron and rudder commands JSBSim's trim wrote (``fcs/aileron-cmd-norm``,
        ``fcs/rudder-cmd-norm``) [-1..1].
    elevator_rad, aileron_rad, rudder_rad : float
        Effective surface deflections at trim [rad].
    residual_accel_ft_s2, residual_angular_accel_rad_s2 : float
        Largest |udot, vdot, wdot| [ft/s^2] and |pdot, qdot, rdot| [rad/s^2] in the trimmed
        state (the check :func:`trim` made).
    """

    condition: FlightCondition
    mach: float
    vt_fps: float
    qbar_psf: float
    alpha_rad: float
    theta_rad: float
    beta_rad: float
    phi_rad: float
    throttle: float
    elevator_cmd_norm: float
    pitch_trim_cmd_norm: float
    aileron_trim_cmd_norm: float
    rudder_trim_cmd_norm: float
    elevator_rad: float
    aileron_rad: float
    rudder_rad: float
    residual_accel_ft_s2: float
    residual_angular_accel_rad_s2: float

    def as_dict(self) -> dict[str, float]:
        """Flat ``{name_unit: value}``, e.g. ``altitude_ft``, ``kcas_kt``, ``alpha_rad``."""
        out = {
            "altitude_ft": self.condition.altitude_ft,
            "kcas_kt": self.condition.kcas,
            "gamma_rad": self.condition.gamma_rad,
        }
        unit_free = {"mach": "mach", "throttle": "throttle_norm"}
        for f in fields(self):
            if f.name == "condition":
                continue
            out[unit_free.get(f.name, f.name)] = float(getattr(self, f.name))
        return out

    def __str__(self) -> str:
        d = math.degrees
        return (f"{self.condition}: Mach {self.mach:.3f}, alpha {d(self.alpha_rad):.3f} deg, "
                f"theta {d(self.theta_rad):.3f} deg, throttle {self.throttle:.3f}, "
                f"pitch trim {self.pitch_trim_cmd_norm:.4f}")


def _fdm_of(target: Any) -> Any:
    """An FDM from an FDM or any object holding one as ``.fdm`` (e.g. a JsbsimPlant)."""
    return getattr(target, "fdm", target)


def trim(target: Any, condition: FlightCondition) -> TrimPoint:
    """Trim the aircraft at ``condition`` (gear up, full trim) and check the result.

    Parameters
    ----------
    target : FDM or object with an ``fdm`` attribute
        A loaded JSBSim FDM (see :meth:`ftfc.plant.jsbsim.aircraft.ComposedAircraft.load`) or a plant.
    condition : FlightCondition

    Returns
    -------
    TrimPoint
        The FDM is left in the trimmed state, with the gear up and turbulence switched OFF
        (``atmosphere/turb-type = 0``; switch it on again after the trim).

    Raises
    ------
    TrimError
        JSBSim's trim failed, or its result does not pass the checks of
        :data:`TRIM_TOLERANCES`; the message names the condition, the Mach number and JSBSim's
        own words.
    """
    if not isinstance(condition, FlightCondition):
        raise TrimError(f"trim needs a FlightCondition, got {type(condition).__name__}")
    fdm = _fdm_of(target)
    put = jsb.put
    # a trim in turbulence is meaningless (and misses the airspeed): switch it off; the caller
    # (e.g. JsbsimPlant) switches it on again after the trim
    put(fdm, jsb.TURB_TYPE, 0)
    put(fdm, jsb.IC_TERRAIN, 0.0)
    put(fdm, jsb.IC_ALTITUDE, condition.altitude_ft)
    put(fdm, jsb.IC_VC, condition.kcas)
    put(fdm, jsb.IC_GAMMA, condition.gamma_rad)
    put(fdm, jsb.IC_PSI, 0.0)
    for p in (jsb.IC_BETA, jsb.IC_PHI, jsb.IC_P, jsb.IC_Q, jsb.IC_R):
        put(fdm, p, 0.0)
    # the stock model starts with the gear down: command it up and put it up
    put(fdm, jsb.GEAR_CMD_NORM, 0.0)
    put(fdm, jsb.GEAR_POS_NORM, 0.0)
    ok, msgs = jsb.run_ic(fdm)
    mach = jsb.get(fdm, jsb.MACH)
    where = f"trim at {condition} (Mach {mach:.3f})"
    if not ok:
        raise TrimError(f"{where}: JSBSim could not initialise: {_words(msgs)}; "
                        "check the flight condition")
    put(fdm, jsb.SET_RUNNING, -1)
    put(fdm, jsb.GEAR_CMD_NORM, 0.0)
    put(fdm, jsb.GEAR_POS_NORM, 0.0)
    ok, msgs = jsb.do_trim(fdm, 1)
    hint = ("try a lower airspeed or altitude" if mach > 0.85 else
            "try a higher airspeed" if condition.kcas < 200 else
            "try another airspeed, altitude or flight-path angle")
    if not ok:
        raise TrimError(f"{where} failed: JSBSim says {_words(msgs)}; {hint}")
    point = _read_trim_point(fdm, condition)
    problems = _check(fdm, point)
    if problems:
        raise TrimError(f"{where} returned a state that is not trimmed ({'; '.join(problems)}); "
                        f"JSBSim says {_words(msgs)}; {hint}")
    return point


def _words(msgs: list[str]) -> str:
    return " | ".join(msgs[-3:]) if msgs else "nothing"


def _read_trim_point(fdm: Any, condition: FlightCondition) -> TrimPoint:
    g = lambda p: jsb.get(fdm, p)  # noqa: E731
    thr = [g(jsb.THROTTLE_CMD.format(k=k)) for k in range(_MAX_ENGINES)
           if jsb.has_property(fdm, jsb.THROTTLE_CMD.format(k=k))]
    acc = max(abs(g(p)) for p in (jsb.UDOT, jsb.VDOT, jsb.WDOT))
    ang = max(abs(g(p)) for p in (jsb.PDOT, jsb.QDOT, jsb.RDOT))
    return TrimPoint(
        condition=condition, mach=g(jsb.MACH), vt_fps=g(jsb.VT), qbar_psf=g(jsb.QBAR),
        alpha_rad=g(jsb.ALPHA), theta_rad=g(jsb.THETA), beta_rad=g(jsb.BETA), phi_rad=g(jsb.PHI),
        throttle=sum(thr) / len(thr) if thr else float("nan"),
        elevator_cmd_norm=g(jsb.ELEVATOR_CMD_NORM), pitch_trim_cmd_norm=g(jsb.PITCH_TRIM_CMD_NORM),
        aileron_trim_cmd_norm=g(jsb.AILERON_CMD_NORM), rudder_trim_cmd_norm=g(jsb.RUDDER_CMD_NORM),
        elevator_rad=g(jsb.ELEVATOR_POS), aileron_rad=g(jsb.LEFT_AILERON_POS),
        rudder_rad=g(jsb.RUDDER_POS), residual_accel_ft_s2=acc, residual_angular_accel_rad_s2=ang,
    )


def _check(fdm: Any, tp: TrimPoint) -> list[str]:
    tol = TRIM_TOLERANCES
    out = []
    if not tp.residual_accel_ft_s2 <= tol["accel_ft_s2"]:
        out.append(f"acceleration {tp.residual_accel_ft_s2:.3g} ft/s^2")
    if not tp.residual_angular_accel_rad_s2 <= tol["angular_accel_rad_s2"]:
        out.append(f"angular acceleration {tp.residual_angular_accel_rad_s2:.3g} rad/s^2")
    h = jsb.get(fdm, jsb.ALTITUDE)
    if not abs(h - tp.condition.altitude_ft) <= tol["altitude_ft"]:
        out.append(f"altitude {h:.1f} ft")
    vc = jsb.get(fdm, jsb.VC)
    if not abs(vc - tp.condition.kcas) <= tol["kcas_kt"]:
        out.append(f"airspeed {vc:.2f} KCAS")
    wow = [jsb.GEAR_WOW.format(k=k) for k in range(3)]
    if jsb.get(fdm, jsb.ALTITUDE_AGL) < 100.0 or any(
            jsb.has_property(fdm, p) and jsb.get(fdm, p) > 0 for p in wow):
        out.append("on the ground")
    if jsb.get(fdm, jsb.GEAR_POS_NORM) > 0.0:
        out.append("gear not up")
    if not all(math.isfinite(x) for x in (tp.alpha_rad, tp.theta_rad, tp.throttle)):
        out.append("non-finite state")
    return out
