"""Longitudinal manoeuvres: altitude and airspeed references that leave the trim point.

A :class:`Manoeuvre` moves one longitudinal reference, altitude [ft] or calibrated airspeed
[kt], from wherever it is at ``start_s`` to a target at a stated rate: a climb or descent at a
vertical speed, an acceleration or deceleration at a rate of KCAS, i.e. a step of the reference
through a rate limit. Its corners are rounded over ``transition_s``: the rate builds up linearly
in that time and washes out again before the target (a trapezoidal rate profile; a change too
small to reach the full rate gives a triangular one). The rounding is what an autopilot's
vertical-speed or speed mode does when it captures (a bounded vertical acceleration); with
``transition_s = 0`` the reference is a pure rate-limited step.

:func:`plan_profile` puts a sequence of manoeuvres (of either kind, in any order; those of one
kind must not overlap) after a trimmed start into a :class:`LongitudinalProfile`, which gives
the reference and its rate at any time, vectorised. The JSBSim plant samples it once per JSBSim
step for its longitudinal hold (:class:`ftfc.plant.jsbsim.plant.LongitudinalHold`).

Units: altitude ft, vertical speed ft/s inside (ft/min in files), airspeed kt (KCAS), its rate
kt/s, times s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ftfc.core.errors import ScenarioError

__all__ = ["Manoeuvre", "LongitudinalProfile", "plan_profile", "MANOEUVRE_KINDS", "LIMITS"]

#: Manoeuvre kinds and the reference each moves.
MANOEUVRE_KINDS = ("altitude", "airspeed")
#: Accepted ranges: targets as the trim module accepts flight conditions (altitude 1,000-45,000
#: ft, 100-500 KCAS), rates up to 6,000 ft/min and 5 kt/s (beyond what a transport flies),
#: transitions up to 60 s.
LIMITS = {
    "altitude_ft": (1000.0, 45000.0),
    "kcas": (100.0, 500.0),
    "rate_ft_min": (0.0, 6000.0),
    "rate_kt_s": (0.0, 5.0),
    "transition_s": (0.0, 60.0),
}


@dataclass(frozen=True)
class Manoeuvre:
    """One change of a longitudinal reference.

    Parameters
    ----------
    kind : {"altitude", "airspeed"}
        Which reference moves.
    start_s : float
        When it starts [s] from the start of the run, >= 0.
    target : float
        Where it goes: altitude [ft] or calibrated airspeed [kt].
    rate_per_s : float
        Magnitude of the rate once built up: vertical speed [ft/s] or KCAS rate [kt/s], > 0;
        the sign follows from the target.
    transition_s : float
        Time over which the rate builds up and washes out [s]; 0 gives sharp corners.

    Raises
    ------
    ScenarioError
        A value outside :data:`LIMITS` (the message names the key as a file gives it).
    """

    kind: str
    start_s: float
    target: float
    rate_per_s: float
    transition_s: float = 10.0

    def __post_init__(self) -> None:
        if self.kind not in MANOEUVRE_KINDS:
            raise ScenarioError(f"kind = {self.kind!r} is unknown; use one of {list(MANOEUVRE_KINDS)}")
        for name in ("start_s", "target", "rate_per_s", "transition_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScenarioError(f"{name} = {v!r} must be a finite number")
            object.__setattr__(self, name, float(v))
        if self.start_s < 0:
            raise ScenarioError(f"start_s = {self.start_s:g} must be a time >= 0 s")
        alt = self.kind == "altitude"
        key, lo_hi = ("target_ft", LIMITS["altitude_ft"]) if alt else ("target_kcas", LIMITS["kcas"])
        if not lo_hi[0] <= self.target <= lo_hi[1]:
            raise ScenarioError(f"{key} = {self.target:g} is outside {lo_hi[0]:g}..{lo_hi[1]:g}; "
                                "the B747 model is not meant to be flown there")
        rate = self.rate_per_s * 60.0 if alt else self.rate_per_s
        key, (lo, hi) = ("rate_ft_min", LIMITS["rate_ft_min"]) if alt else ("rate_kt_s", LIMITS["rate_kt_s"])
        if not lo < rate <= hi:
            raise ScenarioError(f"{key} = {rate:g} must be positive and at most {hi:g} (the sign "
                                "follows from the target)")
        lo, hi = LIMITS["transition_s"]
        if not lo <= self.transition_s <= hi:
            raise ScenarioError(f"transition_s = {self.transition_s:g} must be in {lo:g}..{hi:g} s")

    @property
    def unit(self) -> str:
        """Unit of :attr:`target`: ``"ft"`` or ``"kt"``."""
        return "ft" if self.kind == "altitude" else "kt"


@dataclass(frozen=True)
class _Segment:
    """One planned manoeuvre: from ``x0`` at ``t0`` to ``x1``, trapezoidal rate (sign ``s``,
    peak ``peak``, build-up slope ``accel``, build-up time ``t_up``, time at peak ``t_flat``)."""

    t0: float
    x0: float
    x1: float
    s: float
    peak: float
    accel: float
    t_up: float
    t_flat: float

    @property
    def t_end(self) -> float:
        return self.t0 + 2.0 * self.t_up + self.t_flat

    @classmethod
    def plan(cls, t0: float, x0: float, m: Manoeuvre) -> _Segment:
        d = abs(m.target - x0)
        s = 1.0 if m.target >= x0 else -1.0
        r, tr = m.rate_per_s, m.transition_s
        if tr == 0.0:  # a pure rate-limited step: infinite build-up slope
            return cls(t0, x0, m.target, s, r, math.inf, 0.0, d / r)
        accel = r / tr
        if d >= r * tr:  # trapezoid: reaches the full rate
            return cls(t0, x0, m.target, s, r, accel, tr, d / r - tr)
        t_up = math.sqrt(d / accel)  # triangle: the change is over before the full rate
        return cls(t0, x0, m.target, s, accel * t_up, accel, t_up, 0.0)

    def evaluate(self, t: np.ndarray, x: np.ndarray, xdot: np.ndarray) -> None:
        """Write value and rate at the times ``t`` of this segment's span into ``x``, ``xdot``."""
        tau = t - self.t0
        a, tu, tf, pk, s = self.accel, self.t_up, self.t_flat, self.peak, self.s
        up = (tau >= 0) & (tau < tu)
        flat = (tau >= tu) & (tau < tu + tf)
        down = (tau >= tu + tf) & (tau < 2 * tu + tf)
        after = tau >= 2 * tu + tf
        x_up = 0.5 * pk * tu if tu > 0 else 0.0  # covered while building up
        if up.any():
            x[up] = self.x0 + s * 0.5 * a * tau[up] ** 2
            xdot[up] = s * a * tau[up]
        x[flat] = self.x0 + s * (x_up + pk * (tau[flat] - tu))
        xdot[flat] = s * pk
        if down.any():
            t2 = tau[down] - tu - tf
            x[down] = self.x0 + s * (x_up + pk * tf + pk * t2 - 0.5 * a * t2 ** 2)
            xdot[down] = s * (pk - a * t2)
        x[after] = self.x1
        xdot[after] = 0.0


@dataclass(frozen=True)
class LongitudinalProfile:
    """Altitude and airspeed references over time, from a trimmed start through manoeuvres.

    Attributes
    ----------
    altitude_ft, kcas : float
        Start (trim) altitude [ft] and calibrated airspeed [kt].
    manoeuvres : tuple of Manoeuvre
        As given.
    end_s : float
        When the last manoeuvre reaches its target [s] (0 without any); the references hold
        their last values after it.
    """

    altitude_ft: float
    kcas: float
    manoeuvres: tuple[Manoeuvre, ...]
    _segments: tuple[tuple[_Segment, ...], tuple[_Segment, ...]]

    @property
    def end_s(self) -> float:
        ends = [sg.t_end for segs in self._segments for sg in segs]
        return max(ends) if ends else 0.0

    def _eval(self, which: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(t, dtype=float)
        x = np.full(t.shape, self.altitude_ft if which == 0 else self.kcas)
        xdot = np.zeros(t.shape)
        for sg in self._segments[which]:  # in time order: each later one overwrites its span on
            span = t >= sg.t0
            if span.any():
                xs, xds = x[span], xdot[span]
                sg.evaluate(t[span], xs, xds)
                x[span], xdot[span] = xs, xds
        return x, xdot

    def altitude(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Altitude reference [ft] and vertical speed reference [ft/s] at times ``t`` [s]."""
        return self._eval(0, t)

    def airspeed(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated-airspeed reference [kt] and its rate [kt/s] at times ``t`` [s]."""
        return self._eval(1, t)

    def sample(self, dt: float) -> dict[str, np.ndarray]:
        """The references at ``k dt`` for k = 0 .. until the last manoeuvre ends (at least one
        sample): ``altitude_ft``, ``hdot_fps``, ``kcas``, ``kcas_rate_kt_s``."""
        n = int(math.ceil(self.end_s / dt)) + 1
        t = np.arange(n) * dt
        h, hd = self.altitude(t)
        v, vd = self.airspeed(t)
        return {"altitude_ft": h, "hdot_fps": hd, "kcas": v, "kcas_rate_kt_s": vd}

    @property
    def lowest_altitude_ft(self) -> float:
        """The lowest altitude the reference reaches [ft] (the start or a target)."""
        return min([self.altitude_ft] + [sg.x1 for sg in self._segments[0]])

    @property
    def is_level(self) -> bool:
        """True without any manoeuvre (the references stay at the trim point)."""
        return not self.manoeuvres


def plan_profile(manoeuvres: Sequence[Manoeuvre], altitude_ft: float, kcas: float) -> LongitudinalProfile:
    """Plan manoeuvres after a trimmed start at ``altitude_ft`` [ft] and ``kcas`` [kt].

    Manoeuvres are taken in the given order within each kind; each starts from where its
    reference is at its ``start_s``.

    Raises
    ------
    ScenarioError
        A manoeuvre starts before the previous one of its kind has reached its target, or asks
        for no change; the message names it as ``manoeuvre[i]`` (counted from 1, in the given
        order).
    """
    segs: tuple[list[_Segment], list[_Segment]] = ([], [])
    where = [altitude_ft, kcas]
    last: list[tuple[int, float] | None] = [None, None]
    for i, m in enumerate(manoeuvres, start=1):
        if not isinstance(m, Manoeuvre):
            raise ScenarioError(f"manoeuvre[{i}] is a {type(m).__name__}, not a Manoeuvre")
        w = 0 if m.kind == "altitude" else 1
        prev = last[w]
        if prev is not None and m.start_s < prev[1] - 1e-9:
            raise ScenarioError(
                f"manoeuvre[{i}].start_s = {m.start_s:g} is before manoeuvre[{prev[0]}] reaches its "
                f"target (at {prev[1]:.1f} s); start it at {math.ceil(prev[1] * 10) / 10:g} s or later")
        if abs(m.target - where[w]) < 1e-9:
            key = "target_ft" if w == 0 else "target_kcas"
            raise ScenarioError(f"manoeuvre[{i}].{key} = {m.target:g} is where the reference already "
                                f"is at {m.start_s:g} s; give another target")
        sg = _Segment.plan(m.start_s, where[w], m)
        segs[w].append(sg)
        where[w] = m.target
        last[w] = (i, sg.t_end)
    return LongitudinalProfile(float(altitude_ft), float(kcas), tuple(manoeuvres),
                               (tuple(segs[0]), tuple(segs[1])))
