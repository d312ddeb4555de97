"""Metrics of fault detection, isolation and accommodation of one run.

A run's per-step decisions (the *detected* flag after persistence and the *isolated* label, see
eq. (22) and (27) of the paper for the logic that produces them) become its metrics in exactly one
place, :func:`summarise_decisions` (:func:`run_metrics` for the stepped loop's counters); the
campaign stores one row per run with the fields of :class:`RunMetrics`, and
:mod:`ftfc.analysis.aggregates` reads only that table. :func:`tracking_ratio` is the tracking RMS
of a run against a reference run's.

Times are in s.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ftfc.core.errors import FtfcError

__all__ = ["RunMetrics", "summarise_decisions", "run_metrics", "tracking_ratio", "NO_COMPONENT"]

#: Label of "no component": the true component of a fault-free run, and the isolated component of
#: a run that never isolated (in the tables; :class:`RunMetrics` uses ``""`` for the latter).
NO_COMPONENT = "none"

# Sample times built as k*dt may miss the onset time by round-off; a sample within this much of
# the onset counts as being at the onset. Far below any simulation step (>= 1e-4 s).
_TIME_TOL_S = 1e-9


@dataclass(frozen=True)
class RunMetrics:
    """Detection, isolation and accommodation metrics of one run.

    Times are simulation times [s] and NaN when the event did not happen; delays [s] are measured
    from the fault onset and are NaN for fault-free runs.

    Attributes
    ----------
    first_detection_time_s : float
        First step with the detected flag set, at any time [s].
    detected : bool
        The fault was detected: the detected flag is set at some step at or after the onset.
        Always False for a fault-free run (a detection there is a false alarm).
    detected_time_s : float
        First step at or after the onset with the detected flag set [s].
    detection_delay_s : float
        ``detected_time_s - onset`` [s], never negative.
    isolated_component : str
        First non-empty isolated label at or after the onset (in a fault-free run, at any time);
        ``""`` if none. The first decision counts because accommodation acts on it.
    isolated_time_s : float
        Step of that first label [s].
    isolation_delay_s : float
        ``isolated_time_s - onset`` [s].
    isolation_correct : bool
        ``isolated_component`` equals the true component; in a fault-free run, True when nothing
        was ever isolated.
    false_alarm : bool
        A detection before the onset, or any detection in a fault-free run.
    false_alarm_time_s : float
        First such detection [s].
    missed_detection : bool
        A faulty run with no detection at or after the onset.
    accommodated_time_s : float
        Time accommodation happened [s], as reported by the run.
    """

    first_detection_time_s: float
    detected: bool
    detected_time_s: float
    detection_delay_s: float
    isolated_component: str
    isolated_time_s: float
    isolation_delay_s: float
    isolation_correct: bool
    false_alarm: bool
    false_alarm_time_s: float
    missed_detection: bool
    accommodated_time_s: float

    def as_dict(self) -> dict[str, Any]:
        """Fields as a plain dict (field name -> value), ready for a row of the per-run table."""
        return asdict(self)


def _time_vector(t_s: Any, what: str) -> np.ndarray:
    t = np.asarray(t_s, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise FtfcError(
            f"{what}: t_s must be a non-empty 1-D array of times [s], got shape {t.shape}; "
            "pass one time per step"
        )
    if not np.all(np.isfinite(t)):
        raise FtfcError(f"{what}: t_s has non-finite entries; pass finite times [s]")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        k = int(np.argmin(np.diff(t) > 0))
        raise FtfcError(
            f"{what}: t_s must increase strictly, but t_s[{k + 1}] = {t[k + 1]} <= "
            f"t_s[{k}] = {t[k]}; pass the steps in time order without repeats"
        )
    return t


def _same_length(name: str, arr: np.ndarray, n: int, what: str) -> None:
    if arr.ndim != 1 or arr.shape[0] != n:
        raise FtfcError(
            f"{what}: {name} must be 1-D with one entry per step ({n}), got shape {arr.shape}"
        )


def _optional_time(name: str, value: float | None, what: str) -> float:
    """None or NaN -> NaN; anything else must be a finite number."""
    if value is None:
        return math.nan
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise FtfcError(f"{what}: {name} must be a time [s] or None, got {value!r}") from None
    if math.isinf(v):
        raise FtfcError(f"{what}: {name} is infinite; pass a finite time [s] or None")
    return v


def run_metrics(dt: float, onset_step: int | None, true_component: str,
                first_detection_step: int, detected_after_onset_step: int,
                isolated_after_onset_step: int, isolated_after_onset: str,
                first_isolated: str, first_isolation_step: int,
                accommodation_step: int) -> RunMetrics:
    """:class:`RunMetrics` from one run's decision steps (-1 where none): THE definition of
    every per-run metric, used for both plants and by :func:`summarise_decisions`.

    ``onset_step`` None: a fault-free run (any detection is a false alarm, an isolation a
    wrong one). ``true_component`` is the component the banks should name; an engine failure
    is not a sensor or actuator fault of the banks, so its runs count like fault-free ones
    after the onset too (``true_component`` "none").
    """
    nan = math.nan
    t = lambda s: nan if s is None or s < 0 else s * dt  # noqa: E731
    faulty = onset_step is not None
    if faulty:
        fa = 0 <= first_detection_step < onset_step
        det = detected_after_onset_step >= 0
        iso_comp, iso_step = (isolated_after_onset, isolated_after_onset_step) if \
            isolated_after_onset_step >= 0 else ("", -1)
    else:
        fa = first_detection_step >= 0
        det = False
        iso_comp = first_isolated
        iso_step = first_isolation_step
    return RunMetrics(
        first_detection_time_s=t(first_detection_step),
        detected=bool(det),
        detected_time_s=t(detected_after_onset_step) if faulty else nan,
        detection_delay_s=(detected_after_onset_step - onset_step) * dt if faulty and det else nan,
        isolated_component=iso_comp,
        isolated_time_s=t(iso_step),
        isolation_delay_s=(iso_step - onset_step) * dt if faulty and iso_step >= 0 else nan,
        isolation_correct=(iso_comp == true_component) if faulty else iso_comp == "",
        false_alarm=bool(fa),
        false_alarm_time_s=t(first_detection_step) if fa else nan,
        missed_detection=bool(faulty and not det),
        accommodated_time_s=t(accommodation_step),
    )


def summarise_decisions(
    t_s: Any,
    detected: Any,
    isolated: Any,
    onset_time_s: float | None,
    true_component: str,
    accommodated_time_s: float | None = None,
) -> RunMetrics:
    """Turn one run's per-step decisions into its :class:`RunMetrics`.

    Parameters
    ----------
    t_s : array_like of float, shape (n,)
        Step times [s], strictly increasing.
    detected : array_like of bool, shape (n,)
        Detected flag per step (some residual over its threshold, after persistence).
    isolated : array_like of str, shape (n,)
        Isolated component per step, ``""`` when the isolation logic names none.
    onset_time_s : float or None
        Fault onset [s]; None (or NaN) for a fault-free run. It may lie outside ``t_s``: then the
        whole run is before (or after) the onset.
    true_component : str
        Component the fault hits (``"p"``, ``"rudder"``, ...), or ``"none"`` for a fault-free run.
    accommodated_time_s : float or None, optional
        Time accommodation happened [s], None (or NaN) if it did not.

    Returns
    -------
    RunMetrics

    Raises
    ------
    FtfcError
        Arrays of the wrong shape, dtype or length, non-increasing times, or an onset that
        disagrees with ``true_component`` (a fault-free run has no onset, a faulty run has one).

    Notes
    -----
    A sample counts as "at the onset" when it is within 1e-9 s of it, so that times built as
    ``k * dt`` do not miss the onset by round-off. A detection latched from a false alarm before
    the onset and still set at the onset counts as a detection at the onset (delay 0); such runs
    also carry ``false_alarm=True``, so they can be told apart in the table.
    """
    what = "summarise_decisions"
    t = _time_vector(t_s, what)
    n = t.size
    det = np.asarray(detected)
    if det.dtype != bool:
        raise FtfcError(
            f"{what}: detected must be a boolean array, got dtype {det.dtype}; "
            "pass the detected flag per step as bool"
        )
    _same_length("detected", det, n, what)
    iso = np.asarray(isolated, dtype=object)
    _same_length("isolated", iso, n, what)
    bad = [k for k, v in enumerate(iso) if not isinstance(v, str)]
    if bad:
        raise FtfcError(
            f"{what}: isolated must hold strings ('' for none), but entry {bad[0]} is "
            f"{iso[bad[0]]!r}"
        )
    if not isinstance(true_component, str) or not true_component:
        raise FtfcError(
            f"{what}: true_component must be a component name or 'none', got {true_component!r}"
        )
    onset = _optional_time("onset_time_s", onset_time_s, what)
    fault_free = math.isnan(onset)
    if fault_free != (true_component == NO_COMPONENT):
        raise FtfcError(
            f"{what}: true_component={true_component!r} with onset_time_s={onset_time_s!r}; "
            "a fault-free run has true_component 'none' and no onset, a faulty run has both"
        )
    accommodated = _optional_time("accommodated_time_s", accommodated_time_s, what)

    # the decision steps of the time series, then the one definition (run_metrics)
    named = np.array([bool(v) for v in iso], dtype=bool)
    det_idx = np.flatnonzero(det)
    iso_idx = np.flatnonzero(named)
    if fault_free:
        onset_step = None
        det_after = iso_after = -1
    else:
        after = t >= onset - _TIME_TOL_S
        onset_step = int(np.argmax(after)) if after.any() else n
        post_det = np.flatnonzero(det & after)
        post_iso = np.flatnonzero(named & after)
        det_after = int(post_det[0]) if post_det.size else -1
        iso_after = int(post_iso[0]) if post_iso.size else -1
    m = run_metrics(1.0, onset_step, true_component, int(det_idx[0]) if det_idx.size else -1,
                    det_after, iso_after, str(iso[iso_after]) if iso_after >= 0 else "",
                    str(iso[iso_idx[0]]) if iso_idx.size else "",
                    int(iso_idx[0]) if iso_idx.size else -1, -1)
    # steps to the series' own times (they need not be evenly spaced)
    at = lambda s: float(t[s]) if s >= 0 else math.nan  # noqa: E731
    first = int(det_idx[0]) if det_idx.size else -1
    iso_step = iso_after if not fault_free else (int(iso_idx[0]) if iso_idx.size else -1)
    return RunMetrics(
        first_detection_time_s=at(first),
        detected=m.detected,
        detected_time_s=at(det_after) if not fault_free else math.nan,
        # max(0, .) only absorbs the round-off tolerance above
        detection_delay_s=max(0.0, at(det_after) - onset) if m.detected else math.nan,
        isolated_component=m.isolated_component,
        isolated_time_s=at(iso_step),
        isolation_delay_s=(max(0.0, at(iso_step) - onset) if not fault_free and iso_step >= 0
                           else math.nan),
        isolation_correct=m.isolation_correct,
        false_alarm=m.false_alarm,
        false_alarm_time_s=at(first) if m.false_alarm else math.nan,
        missed_detection=m.missed_detection,
        accommodated_time_s=accommodated,
    )


def tracking_ratio(t_s: Any, error: Any, error_reference: Any, t_from_s: float | None) -> float:
    """Accommodation quality: RMS tracking error after ``t_from_s`` relative to a reference run.

    ``RMS(error[t >= t_from_s]) / RMS(error_reference[t >= t_from_s])``, where ``error`` is the
    faulty run's bank-angle tracking error and ``error_reference`` the same seed's fault-free run
    on the same time grid. 1 means "as good as without the fault".

    Parameters
    ----------
    t_s : array_like of float, shape (n,)
        Step times [s], strictly increasing, shared by both runs.
    error, error_reference : array_like of float, shape (n,)
        Tracking errors [rad] (any unit, the same for both).
    t_from_s : float or None
        Start of the window [s], typically the accommodation time.

    Returns
    -------
    float
        The ratio [-]. Degenerate cases, chosen so the value can sit in the per-run table:

        - NaN if ``t_from_s`` is None or NaN (never accommodated) or the window holds no sample
          (accommodation at or after the end of the run): there is nothing to judge;
        - 1.0 if both RMS values are exactly zero (both track perfectly);
        - ``inf`` if only the reference RMS is zero.

    Raises
    ------
    FtfcError
        Shapes or lengths disagree, times do not increase, or the errors are not finite.
    """
    what = "tracking_ratio"
    t = _time_vector(t_s, what)
    e = np.asarray(error, dtype=float)
    e_ref = np.asarray(error_reference, dtype=float)
    _same_length("error", e, t.size, what)
    _same_length("error_reference", e_ref, t.size, what)
    if not (np.all(np.isfinite(e)) and np.all(np.isfinite(e_ref))):
        raise FtfcError(
            f"{what}: error and error_reference must be finite; a diverged run has no tracking "
            "ratio, mark it failed instead"
        )
    t_from = _optional_time("t_from_s", t_from_s, what)
    if math.isnan(t_from):
        return math.nan
    window = t >= t_from - _TIME_TOL_S
    if not window.any():
        return math.nan
    rms = float(np.sqrt(np.mean(e[window] ** 2)))
    rms_ref = float(np.sqrt(np.mean(e_ref[window] ** 2)))
    if rms_ref == 0.0:
        return 1.0 if rms == 0.0 else math.inf
    return rms / rms_ref
