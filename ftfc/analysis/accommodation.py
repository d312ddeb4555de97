"""Accommodation quality of one run against its fault-free twin: one definition, pure.

What a fault cost the flight, measured the same way for every run whatever happened to it
(accommodated early, late or never, detected or missed), so that campaign tables and reports
can compare runs:

- the window is fixed: from the fault onset for :data:`WINDOW_S` seconds (cut at the end of
  the run, or where it diverged), the same for the run and its twin. (The old ratio took its
  window from the accommodation time to the end, so a late accommodation left a fraction of a
  second and a fault-free RMS near zero: ratios of 10^4-10^5 for aircraft sitting at 60 deg of
  bank.)
- tracking errors are relative to the manoeuvre's stated amplitude (a number of the scenario,
  never a measured one, so the ratio cannot blow up), and the fault-free twin's over the same
  window is given beside it: ``tracking_excess_rms_over_amplitude`` is what the fault added;
- the worst bank angle and side-slip reached in the window, the twin's, and the largest
  difference from the twin's sample by sample;
- the time the tracking error spent outside a stated tolerance (:data:`TOLERANCE_FRACTION` of
  the amplitude by default), and the twin's;
- per surface: RMS and largest deflection, and the time at its position limit (saturation);
- the time from onset to accommodation.

:func:`accommodation_quality` takes plain arrays (a run's stored time series and its twin's);
:func:`tracking_error_from_integral` turns the running integral of the squared tracking error
that both closed loops keep into the error's magnitude per sample. Angles in rad inside; every
key carrying a unit says it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = [
    "WINDOW_S",
    "TOLERANCE_FRACTION",
    "RATIO_FLOOR_FRACTION",
    "SATURATION_RTOL",
    "accommodation_quality",
    "tracking_error_from_integral",
    "DEFINITION",
]

#: Length of the judged window after the onset [s]. 30 s holds the B747 scenarios' doublet
#: reversal and the settling after it (the quick campaign flies 30 s after its onsets).
WINDOW_S = 30.0
#: Default tolerance on the tracking error, as a fraction of the manoeuvre amplitude [-]
#: (a 15 deg bank doublet: 3 deg).
TOLERANCE_FRACTION = 0.2
#: ``tracking_ratio_to_fault_free`` is given only where the twin's RMS over the window is at
#: least this fraction of the amplitude [-] (else None): below it the ratio measures noise.
RATIO_FLOOR_FRACTION = 0.01
#: A surface counts as saturated within this fraction of its position limit [-] (JSBSim clips
#: at the limit exactly; the margin absorbs the lag's approach in floating point).
SATURATION_RTOL = 1e-3

#: One sentence for reports.
DEFINITION = (
    f"Accommodation quality is judged over a fixed window: {WINDOW_S:g} s from the fault onset "
    "(cut at the end of the run or where it diverged), the same window for the run and its "
    "fault-free twin (same seed, noise, turbulence and manoeuvre). Tracking errors are RMS over "
    "the window relative to the manoeuvre's stated amplitude; the excess is the run's minus "
    "the twin's. 'Outside tolerance' is the time the tracking error exceeded "
    f"{TOLERANCE_FRACTION:g} x the amplitude. Worst bank and side-slip are the largest "
    "deviations from trim in the window; saturation is the time a surface sat at its position "
    "limit.")


def tracking_error_from_integral(integral: Any, dt_s: float) -> np.ndarray:
    """Magnitude of the tracking error per sample from its running squared integral.

    Parameters
    ----------
    integral : array_like (n,)
        ``sum_{i <= k} e_i^2 dt`` at every sample k [rad^2 s], as both closed loops keep it
        (``track_sq_cumsum``).
    dt_s : float
        Sample time [s].

    Returns
    -------
    ndarray (n,)
        ``|e_k|`` [rad]. (Differences of a running sum lose about 1e-16 of the sum: far below
        any error that matters; negative round-off is clipped to 0.)
    """
    s = np.asarray(integral, dtype=float)
    d = np.diff(s, prepend=0.0) / float(dt_s)
    return np.sqrt(np.maximum(d, 0.0))


def _none(v: float) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def _rms(v: np.ndarray) -> float:
    return float(np.sqrt(np.mean(v * v))) if v.size else math.nan


def _absmax(v: np.ndarray) -> float:
    return float(np.max(np.abs(v))) if v.size else math.nan


def accommodation_quality(
    dt_s: float,
    onset_step: int | None,
    tracking_error_rad: Any,
    twin_tracking_error_rad: Any = None,
    *,
    accommodation_step: int | None = None,
    end_step: int | None = None,
    twin_end_step: int | None = None,
    amplitude_rad: float | None = None,
    tolerance_rad: float | None = None,
    window_s: float = WINDOW_S,
    bank_rad: Any = None,
    twin_bank_rad: Any = None,
    sideslip_rad: Any = None,
    twin_sideslip_rad: Any = None,
    surfaces_rad: Mapping[str, Any] | None = None,
    surface_limits_rad: Mapping[str, float | None] | None = None,
) -> dict[str, Any] | None:
    """What a fault cost a run, against its fault-free twin, over a fixed window after onset.

    Parameters
    ----------
    dt_s : float
        Sample time [s]; sample k is at ``k dt_s``.
    onset_step : int or None
        Sample of the fault onset; None (fault-free run) gives None.
    tracking_error_rad : array_like (n,)
        Tracking error of the run per sample [rad]: tracked variable minus its reference (or
        its magnitude, :func:`tracking_error_from_integral`).
    twin_tracking_error_rad : array_like (n,), optional
        The fault-free twin's, on the same time grid.
    accommodation_step : int, optional
        Sample of the (first) reconfiguration; None if never accommodated.
    end_step, twin_end_step : int, optional
        Samples flown (a diverged run stops there; its later samples mean nothing). Default n.
    amplitude_rad : float, optional
        The manoeuvre's stated amplitude [rad] (e.g. 15 deg of bank doublet). None or 0: the
        relative measures are None.
    tolerance_rad : float, optional
        Tolerance on the tracking error [rad]; default :data:`TOLERANCE_FRACTION` x amplitude
        (None without an amplitude: no time-outside measure).
    window_s : float
        Window length after the onset [s].
    bank_rad, twin_bank_rad, sideslip_rad, twin_sideslip_rad : array_like (n,), optional
        Bank angle and side-slip (deviations from trim) [rad].
    surfaces_rad : mapping of str to array_like (n,), optional
        Each surface's (or actuator segment's) position [rad].
    surface_limits_rad : mapping of str to float, optional
        Each surface's position limit [rad] (None or inf: no limit, no saturation measure).

    Returns
    -------
    dict or None
        None for a fault-free run. Otherwise (None where an input is missing):

        - ``window_start_s``, ``window_end_s``, ``window_s`` [s], ``window_cut`` (bool: shorter
          than asked, by the end of the run or a divergence);
        - ``accommodation_delay_s`` [s] (onset to reconfiguration), ``accommodated`` (bool);
        - ``manoeuvre_amplitude_rad``, ``tolerance_rad`` [rad];
        - ``tracking_rms_rad``, ``fault_free_tracking_rms_rad``, ``tracking_max_rad``,
          ``fault_free_tracking_max_rad`` [rad];
        - ``tracking_rms_over_amplitude``, ``fault_free_tracking_rms_over_amplitude``,
          ``tracking_excess_rms_over_amplitude`` [-];
        - ``tracking_ratio_to_fault_free`` [-]: run RMS / twin RMS over the window, only where
          the twin's RMS is at least :data:`RATIO_FLOOR_FRACTION` x amplitude (> 0 without an
          amplitude);
        - ``time_outside_tolerance_s``, ``fault_free_time_outside_tolerance_s`` [s];
        - ``bank_max_rad``, ``fault_free_bank_max_rad``, ``sideslip_max_rad``,
          ``fault_free_sideslip_max_rad`` [rad]; ``bank_deviation_from_fault_free_max_rad``,
          ``sideslip_deviation_from_fault_free_max_rad`` [rad]: the largest difference from the
          twin, sample by sample;
        - ``surface_rms_rad``, ``surface_max_rad`` and ``saturation_time_s``: per surface.

    Raises
    ------
    ValueError
        Arrays of different lengths, or a non-positive sample time or window.
    """
    if onset_step is None:
        return None
    if not (dt_s > 0 and window_s > 0):
        raise ValueError(f"accommodation_quality: dt_s {dt_s} and window_s {window_s} must be > 0")
    e = np.asarray(tracking_error_rad, dtype=float)
    n = e.size

    def arr(v: Any, what: str) -> np.ndarray | None:
        if v is None:
            return None
        a = np.asarray(v, dtype=float)
        if a.shape != (n,):
            raise ValueError(f"accommodation_quality: {what} has shape {a.shape}, expected ({n},)")
        return a

    e_t = arr(twin_tracking_error_rad, "twin_tracking_error_rad")
    onset = int(onset_step)
    want = int(round(window_s / dt_s))
    flown = n if end_step is None else min(int(end_step), n)
    if e_t is not None and twin_end_step is not None:
        flown = min(flown, int(twin_end_step))
    stop = min(onset + want, flown)
    w = slice(onset, max(stop, onset))
    amp = None if not amplitude_rad else abs(float(amplitude_rad))
    tol = tolerance_rad if tolerance_rad is not None else (
        None if amp is None else TOLERANCE_FRACTION * amp)
    out: dict[str, Any] = {
        "window_start_s": onset * dt_s,
        "window_end_s": max(stop, onset) * dt_s,
        "window_s": max(stop - onset, 0) * dt_s,
        "window_cut": bool(stop - onset < want),
        "accommodated": accommodation_step is not None and accommodation_step >= 0,
        "accommodation_delay_s": (None if accommodation_step is None or accommodation_step < 0
                                  else (int(accommodation_step) - onset) * dt_s),
        "manoeuvre_amplitude_rad": amp,
        "tolerance_rad": tol,
    }
    ew = np.abs(e[w])
    ew_t = None if e_t is None else np.abs(e_t[w])
    rms, rms_t = _rms(ew), (math.nan if ew_t is None else _rms(ew_t))
    out["tracking_rms_rad"] = _none(rms)
    out["fault_free_tracking_rms_rad"] = _none(rms_t)
    out["tracking_max_rad"] = _none(_absmax(ew))
    out["fault_free_tracking_max_rad"] = _none(math.nan if ew_t is None else _absmax(ew_t))
    rel = (lambda v: _none(v / amp)) if amp else (lambda v: None)  # noqa: E731
    out["tracking_rms_over_amplitude"] = rel(rms)
    out["fault_free_tracking_rms_over_amplitude"] = rel(rms_t)
    out["tracking_excess_rms_over_amplitude"] = rel(rms - rms_t)
    floor = RATIO_FLOOR_FRACTION * amp if amp else 0.0
    out["tracking_ratio_to_fault_free"] = (
        _none(rms / rms_t) if math.isfinite(rms_t) and rms_t > floor else None)
    if tol is not None and ew.size:
        out["time_outside_tolerance_s"] = float(np.count_nonzero(ew > tol) * dt_s)
        out["fault_free_time_outside_tolerance_s"] = (
            None if ew_t is None else float(np.count_nonzero(ew_t > tol) * dt_s))
    else:
        out["time_outside_tolerance_s"] = out["fault_free_time_outside_tolerance_s"] = None
    for key, v, v_t in (("bank", bank_rad, twin_bank_rad), ("sideslip", sideslip_rad, twin_sideslip_rad)):
        a, a_t = arr(v, f"{key}_rad"), arr(v_t, f"twin_{key}_rad")
        out[f"{key}_max_rad"] = None if a is None else _none(_absmax(a[w]))
        out[f"fault_free_{key}_max_rad"] = None if a_t is None else _none(_absmax(a_t[w]))
        out[f"{key}_deviation_from_fault_free_max_rad"] = (
            None if a is None or a_t is None else _none(_absmax(a[w] - a_t[w])))
    surf_rms: dict[str, float | None] = {}
    surf_max: dict[str, float | None] = {}
    sat: dict[str, float | None] = {}
    limits = dict(surface_limits_rad or {})
    for name, v in (surfaces_rad or {}).items():
        a = arr(v, f"surfaces_rad[{name!r}]")[w]
        surf_rms[name] = _none(_rms(a))
        surf_max[name] = _none(_absmax(a))
        lim = limits.get(name)
        if lim is None or not math.isfinite(lim) or lim <= 0:
            sat[name] = None
        else:
            sat[name] = float(np.count_nonzero(np.abs(a) >= lim * (1.0 - SATURATION_RTOL)) * dt_s)
    out["surface_rms_rad"] = surf_rms or None
    out["surface_max_rad"] = surf_max or None
    out["saturation_time_s"] = sat or None
    return out
