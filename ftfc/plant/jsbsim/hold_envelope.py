"""How well the longitudinal hold follows manoeuvres over the envelope (the README's table).

``python -m ftfc.plant.jsbsim.hold_envelope`` flies each case of :data:`CASES` on the composed
JSBSim B747 in calm air (a wings-level roll law with a yaw damper holds the lateral axis; the
hold and autothrottle of :class:`ftfc.plant.jsbsim.plant.JsbsimPlant` fly the profile) and
prints the largest tracking errors of altitude, vertical speed and calibrated airspeed, and the
largest side-slip and bank the longitudinal manoeuvre caused. About 1 s of computing per case.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

from ftfc.core.manoeuvres import Manoeuvre
from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import compose_aircraft
from ftfc.plant.jsbsim.plant import JsbsimPlant
from ftfc.plant.jsbsim.trim import FlightCondition

__all__ = ["Case", "CASES", "fly_case", "main"]

_FPM = 1.0 / 60.0


@dataclass(frozen=True)
class Case:
    """One manoeuvre from a trimmed start, flown for ``duration_s`` [s]."""

    name: str
    altitude_ft: float
    kcas: float
    manoeuvres: tuple[Manoeuvre, ...]
    duration_s: float


def _climb(h0: float, v: float, h1: float, fpm: float) -> Case:
    what = "climb" if h1 > h0 else "descent"
    d = abs(h1 - h0) / (fpm * _FPM) + 10.0
    return Case(f"{what} {h0:,.0f} -> {h1:,.0f} ft at {fpm:,.0f} ft/min, {v:.0f} KCAS", h0, v,
                (Manoeuvre("altitude", 10.0, h1, fpm * _FPM, 10.0),), d + 50.0)


def _speed(h: float, v0: float, v1: float, rate: float) -> Case:
    what = "acceleration" if v1 > v0 else "deceleration"
    d = abs(v1 - v0) / rate + 10.0
    return Case(f"{what} {v0:.0f} -> {v1:.0f} KCAS at {rate:g} kt/s, {h:,.0f} ft", h, v0,
                (Manoeuvre("airspeed", 10.0, v1, rate, 10.0),), d + 50.0)


#: Climbs and descents between 5,000 and 35,000 ft at 1,000-2,500 ft/min, speed changes across
#: 200-350 KCAS at 0.5-2 kt/s (35,000 ft stops at 300 KCAS: Mach 0.87; 350 KCAS there is Mach
#: 1.0), and one climb with an acceleration at once.
CASES: tuple[Case, ...] = (
    _climb(5000, 250, 15000, 2500),
    _climb(15000, 300, 20000, 2500),
    _climb(30000, 250, 35000, 1000),
    _climb(30000, 200, 35000, 1500),
    _climb(35000, 300, 25000, 2500),
    _climb(15000, 250, 5000, 1500),
    _climb(10000, 200, 5000, 1000),
    _speed(5000, 200, 350, 2.0),
    _speed(5000, 350, 200, 2.0),
    _speed(15000, 250, 330, 1.0),
    _speed(20000, 250, 350, 1.0),
    _speed(25000, 350, 250, 1.0),
    _speed(35000, 200, 300, 0.5),
    _speed(35000, 300, 200, 1.0),
    _speed(35000, 300, 200, 2.0),
    Case("climb 10,000 -> 20,000 ft at 2,000 ft/min and 250 -> 300 KCAS at 0.5 kt/s", 10000, 250,
         (Manoeuvre("altitude", 10.0, 20000, 2000 * _FPM, 10.0),
          Manoeuvre("airspeed", 10.0, 300, 0.5, 10.0)), 370.0),
)


def fly_case(aircraft, case: Case) -> dict[str, float]:
    """Fly ``case``; the largest errors against the profile over the whole flight.

    Returns ``altitude_ft``, ``hdot_ft_min``, ``kcas_kt`` (largest |flown - reference|),
    ``beta_deg``, ``phi_deg`` (largest |value|), ``throttle_min``, ``throttle_max`` and
    ``speedbrake_max`` (of the hold's commands).
    """
    plant = JsbsimPlant(aircraft, FlightCondition(case.altitude_ft, case.kcas),
                        manoeuvres=case.manoeuvres)
    g = lambda p: jsb.getter(plant.fdm, p)  # noqa: E731
    get_hdot, get_beta, get_phi = g(jsb.HDOT), g(jsb.BETA), g(jsb.PHI)
    n = int(round(case.duration_s / plant.dt_s))
    rec = np.zeros((n, 8))
    x = np.zeros(4)
    for i in range(n):
        plant.lateral_state(x)
        plant.set_lateral_command(-x[3] - x[1], x[2])  # wings level, yaw damper
        if not plant.step():
            raise RuntimeError(f"{case.name}: {plant.failure_reason}")
        st = plant.hold.state()
        rec[i] = (plant.time_s, plant.altitude_ft, get_hdot(), plant.kcas, get_beta(), get_phi(),
                  st["throttle"], st["speedbrake"])
    t = rec[:, 0] - plant.start_time_s
    h_ref, hd_ref = plant.profile.altitude(t)
    v_ref, _ = plant.profile.airspeed(t)
    return {
        "altitude_ft": float(np.abs(rec[:, 1] - h_ref).max()),
        "hdot_ft_min": float(60.0 * np.abs(rec[:, 2] - hd_ref).max()),
        "kcas_kt": float(np.abs(rec[:, 3] - v_ref).max()),
        "beta_deg": math.degrees(float(np.abs(rec[:, 4]).max())),
        "phi_deg": math.degrees(float(np.abs(rec[:, 5]).max())),
        "throttle_min": float(rec[:, 6].min()), "throttle_max": float(rec[:, 6].max()),
        "speedbrake_max": float(rec[:, 7].max()),
    }


def main(argv: list[str] | None = None) -> int:
    """Print the table (Markdown) of every case, or of the cases whose name contains argv[0]."""
    pattern = (argv if argv is not None else sys.argv[1:]) or [""]
    aircraft = compose_aircraft({"aileron": 2, "rudder": 2})
    print("| manoeuvre | altitude [ft] | vertical speed [ft/min] | KCAS [kt] | beta, bank [deg] "
          "| throttle | speedbrake |")
    print("|---|---|---|---|---|---|---|")
    for case in CASES:
        if pattern[0] not in case.name:
            continue
        e = fly_case(aircraft, case)
        print(f"| {case.name} | {e['altitude_ft']:.1f} | {e['hdot_ft_min']:.0f} | {e['kcas_kt']:.2f} "
              f"| {max(e['beta_deg'], e['phi_deg']):.0e} | {e['throttle_min']:.2f}-{e['throttle_max']:.2f} "
              f"| {e['speedbrake_max']:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
