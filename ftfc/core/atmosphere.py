"""The standard atmosphere where the testbed needs it outside JSBSim: Mach from altitude and
calibrated airspeed (ICAO standard atmosphere, troposphere and lower stratosphere).

Used to give the linear plant, which has no longitudinal motion, the air data of a flight
profile (a scheduled linear twin flies the condition its JSBSim run is commanded through).
"""

from __future__ import annotations

import numpy as np

__all__ = ["pressure_ratio", "mach_from_kcas"]

_A0_KT = 661.4786  # speed of sound at sea level, ISA [kt]
_TROPOPAUSE_FT = 36089.24


def pressure_ratio(altitude_ft):
    """Static pressure over sea-level pressure at pressure altitude ``altitude_ft`` [ft]."""
    h = np.asarray(altitude_ft, dtype=float)
    tropo = (1.0 - 6.875586e-6 * h) ** 5.255876
    strato = 0.2233609 * np.exp(-4.806346e-5 * (h - _TROPOPAUSE_FT))
    return np.where(h <= _TROPOPAUSE_FT, tropo, strato)


def mach_from_kcas(altitude_ft, kcas):
    """Mach number at pressure altitude ``altitude_ft`` [ft] and calibrated airspeed ``kcas``
    [kt] (subsonic compressible flow: impact pressure from KCAS at sea level, then Mach from it
    at the static pressure of the altitude)."""
    qc_p0 = (1.0 + 0.2 * (np.asarray(kcas, dtype=float) / _A0_KT) ** 2) ** 3.5 - 1.0
    qc_p = qc_p0 / pressure_ratio(altitude_ft)
    return np.sqrt(5.0 * ((qc_p + 1.0) ** (2.0 / 7.0) - 1.0))
