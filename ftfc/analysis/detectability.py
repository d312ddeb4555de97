"""Detectability: the smallest fault the banks see, predicted from the design and measured.

**Predicted.** For one observer of either bank the fault-to-residual system does not depend on
the inputs, the unknown input or the state (:func:`ftfc.fdi.signature.fault_to_residual`, from
eq. (12) and (15)-(19) of the paper; for the actuator bank eq. (26)):

    eps' = F eps + K S_y f_s - T B f_a,      r = -C_s eps + (I - C_s H) S_y f_s.

A fault of size ``m`` enters it as ``m * phi(t)``, a unit *fault signal* ``phi`` given by the
fault's kind (:func:`unit_fault_signal`): a step for a bias, a ramp for a drift, minus the
faulty segment's healthy output ``v(t)`` for a loss of effectiveness (``k v = v - (1 - k) v``,
so the size is the loss ``1 - k``), ``v(t0) - v(t)`` for a stuck segment, ``-v(t)`` for a
floating one. The residual vector is low-pass filtered as at run time (``alpha = 1 -
exp(-dt / tau)``, :func:`ftfc.fdi.residuals.bank_step`), its norm must stay at or above the
threshold for ``persistence`` samples (:func:`ftfc.fdi.evaluation.evaluate`); everything is
linear in ``m``, so the *gain* of residual ``k`` is the largest filtered norm it reaches, held
over ``persistence`` samples, in the window after the onset, for ``m = 1``, and

    predicted minimum detectable size = min over residuals k of  threshold_k / gain_k.

What this assumes, and so what it predicts: the fault response alone reaches the threshold
(1.5 x the largest fault-free peak, ``ftfc calibrate``); the fault-free floor of noise,
turbulence and linearisation error is left out. Since over the seconds after the onset the
floor adds to the fault's residual with either sign, a fault this size is detected in (almost)
every run: this is the prediction of the *measured* minimum (detected in at least
:data:`DETECTION_RATE` of the runs, :func:`measured_minimum`). With the floor at its largest
fault-free peak and aligned with the fault's residual, detection becomes possible from
``(threshold - peak) / gain`` (``floor_size``): with a 1.5 margin, a third of the prediction.
For a bias after its transient the gain is the signature table's DC gain; a transient peak
(the sensor bias's direct feedthrough) counts only as far as the filter lets it through. For
kinds acting on the surface's motion (loss of effectiveness, stuck, float) the gain depends on
the command history, i.e. on the manoeuvre: the caller passes the fault-free history of the
faulty segment's healthy output.

**Measured** (:func:`measured_minimum`): over a magnitude sweep, the smallest swept size from
which every larger swept size is detected in at least :data:`DETECTION_RATE` of its ok runs.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
import pandas as pd
import scipy.signal

from ftfc.core.errors import FtfcError
from ftfc.core.models import zoh
from ftfc.fdi.signature import fault_to_residual
from ftfc.ftc.closed_loop import ClosedLoopDesign

__all__ = ["DETECTION_RATE", "SIZED_KINDS", "Prediction", "fault_size", "unit_fault_signal",
           "residual_gains", "predict_detectability", "measured_minimum", "compare"]

#: A magnitude is *detectable* (measured) when at least this fraction of its runs detect it.
#: The one place this is defined.
DETECTION_RATE = 0.95

#: Kinds whose effect scales with a magnitude: (target, kind) -> what the size is.
SIZED_KINDS = {
    ("sensor", "bias"): "bias [rad or rad/s]",
    ("sensor", "drift"): "drift rate [rad/s or rad/s^2]",
    ("actuator", "bias"): "bias [rad]",
    ("actuator", "loe"): "loss of effectiveness 1 - k [-]",
}
#: Kinds without a magnitude: the prediction is the margin, largest residual / threshold.
UNSIZED_KINDS = {("sensor", "stuck"), ("actuator", "stuck"), ("actuator", "float")}


def fault_size(kind: str, magnitude: float) -> float:
    """The size of a fault of the given kind: what grows with the fault.

    A loss of effectiveness's ``magnitude`` is the fraction left, ``k``; its size is the loss
    ``1 - k``. Every other sized kind: ``|magnitude|`` (in SI units).
    """
    if kind == "loe":
        return 1.0 - float(magnitude)
    return abs(float(magnitude))


def unit_fault_signal(target: str, kind: str, t_s: np.ndarray, onset_s: float,
                      history: np.ndarray | None = None) -> np.ndarray:
    """The fault as it enters the fault-to-residual system, per unit size, at times ``t_s``.

    Parameters
    ----------
    target, kind : str
        As in :class:`ftfc.core.faults.FaultSpec`.
    t_s : ndarray (n,)
        Sample times [s].
    onset_s : float
        Fault onset [s].
    history : ndarray (n,), optional
        Fault-free history of what the fault acts on: the faulty segment's healthy output
        [rad] (actuator loe, stuck, float) or the measured variable (sensor stuck). Required
        for those kinds.

    Returns
    -------
    ndarray (n,)
        Zero before the onset. Bias: 1; drift: ``t - t0``; loe: ``-v(t)``; stuck:
        ``v(t0) - v(t)``; float: ``-v(t)``.
    """
    t = np.asarray(t_s, dtype=float)
    on = t >= onset_s - 1e-9
    if not on.any():
        raise FtfcError(f"fault onset {onset_s} s is after the last sample {t[-1]} s; give an "
                        "onset inside the window")
    phi = np.zeros_like(t)
    if kind == "bias":
        phi[on] = 1.0
        return phi
    if kind == "drift":
        phi[on] = t[on] - onset_s
        return phi
    needs = (target, kind) in UNSIZED_KINDS or (target, kind) == ("actuator", "loe")
    if not needs:
        raise FtfcError(f"no fault signal for {target} {kind}; predicted kinds: "
                        f"{sorted(SIZED_KINDS) + sorted(UNSIZED_KINDS)}")
    if history is None:
        raise FtfcError(f"{target} {kind}: the prediction needs the fault-free history of the "
                        "faulty segment's output (or the sensor's variable)")
    v = np.asarray(history, dtype=float)
    if v.shape != t.shape:
        raise FtfcError(f"history has shape {v.shape}, the times {t.shape}; give one value per "
                        "sample")
    if kind in ("loe", "float"):
        phi[on] = -v[on]
    else:  # stuck: held at the onset value
        phi[on] = v[int(np.argmax(on))] - v[on]
    return phi


def _filtered_norms(design: ClosedLoopDesign, column: int, phi: np.ndarray) -> np.ndarray:
    """(n, n_residuals): filtered residual norms of every observer of both banks for the fault
    signal ``phi`` on fault column ``column`` (outputs first, then input channels)."""
    model = design.model
    dt = design.dt
    ev = design.evaluation
    alpha = 1.0 - math.exp(-dt / ev.filter_tau_s) if ev.filter_tau_s > 0 else 1.0
    observers = [o for b in (design.sensor_bank, design.actuator_bank) for o in b.observers]
    out = np.zeros((phi.size, len(observers)))
    for j, obs in enumerate(observers):
        F, Bf, Cf, Df = fault_to_residual(obs, model.n_outputs, model.B)
        b = Bf[:, column:column + 1]
        d = Df[:, column]
        if model.dt:  # designed on the discrete model: F is already the step matrix
            Ad, Bd = F, b
        else:  # continuous design, the fault held over a sample (exact for a bias)
            Ad, Bd = zoh(F, b, dt)
        # eps[k+1] = Ad eps[k] + Bd f[k], r[k] = Cf eps[k] + d f[k]; the low-pass as at run
        # time, fz[k] = fz[k-1] + alpha (r[k] - fz[k-1]) (zero before the onset, so its start
        # at the first residual does not matter)
        _, r, _ = scipy.signal.dlsim((Ad, Bd, Cf, d[:, None], dt), phi)
        fz = scipy.signal.lfilter([alpha], [1.0, alpha - 1.0], np.atleast_2d(r.T).T, axis=0)
        out[:, j] = np.linalg.norm(fz, axis=1)
    return out


def _held(norms: np.ndarray, persistence: int) -> np.ndarray:
    """Per residual, the largest value the norm stays at or above for ``persistence`` samples."""
    if persistence <= 1 or norms.shape[0] < persistence:
        return norms.max(axis=0)
    win = np.lib.stride_tricks.sliding_window_view(norms, persistence, axis=0)
    return win.min(axis=-1).max(axis=0)


def residual_gains(design: ClosedLoopDesign, target: str, component: str, kind: str,
                   t_s: np.ndarray, onset_s: float, history: np.ndarray | None = None
                   ) -> dict[str, float]:
    """Per residual: its gain for a unit fault (see the module), over the window ``t_s``.

    The column of a sensor fault is its output; of an actuator fault, its input channel.
    """
    model = design.model
    if target == "sensor":
        names = list(model.output_names)
        col = names.index(component) if component in names else -1
    elif target == "actuator":
        names = list(model.input_names)
        col = model.n_outputs + names.index(component) if component in names else -1
    else:
        raise FtfcError(f"fault target {target!r}: the banks watch sensors and actuators only")
    if col < 0:
        raise FtfcError(f"{target} {component!r} is not in the design model; it has {names}")
    phi = unit_fault_signal(target, kind, np.asarray(t_s, float), onset_s, history)
    norms = _filtered_norms(design, col, phi)
    held = _held(norms, int(design.evaluation.persistence))
    residuals = [o.name for b in (design.sensor_bank, design.actuator_bank) for o in b.observers]
    return dict(zip(residuals, (float(g) for g in held)))


@dataclass(frozen=True)
class Prediction:
    """The predicted detectability of one fault kind on one component.

    Attributes
    ----------
    fault : str
        ``"sensor:beta"``, ``"actuator:aileron"``.
    kind : str
    residual : str
        The residual that sees it soonest in size (largest gain over threshold).
    gain : float
        Its gain [residual unit per unit size].
    threshold : float
        Its threshold [residual unit].
    min_size : float
        ``threshold / gain`` [unit of the size, :func:`fault_size`]; inf if no residual sees
        it; NaN for kinds without a magnitude.
    floor_size : float
        ``(threshold - fault-free peak) / gain``: where detection becomes possible with the
        fault-free floor at its peak and aligned (NaN when the peak is not known).
    margin : float
        Kinds without a magnitude: the largest gain over threshold (> 1: predicted detected).
    basis : str
        What the gain is taken over.
    """

    fault: str
    kind: str
    residual: str
    gain: float
    threshold: float
    min_size: float
    floor_size: float
    margin: float
    basis: str

    def as_dict(self) -> dict:
        return asdict(self)


def predict_detectability(design: ClosedLoopDesign, target: str, component: str, kind: str,
                          t_s: np.ndarray, onset_s: float, history: np.ndarray | None = None,
                          floor: Mapping[str, float] | None = None) -> Prediction:
    """Predict the minimum detectable size of one fault (see the module for the assumptions).

    Parameters
    ----------
    design : ClosedLoopDesign
        Its thresholds, filter and persistence are those used.
    target, component, kind : str
    t_s : ndarray
        The window: sample times [s] from before the onset to the end of the run, spaced by
        the design's sample time.
    onset_s : float
    history : ndarray, optional
        See :func:`unit_fault_signal`.
    floor : mapping, optional
        Per residual, the largest fault-free peak (the thresholds file's ``max_peak``).
    """
    gains = residual_gains(design, target, component, kind, t_s, onset_s, history)
    thr = design.evaluation.thresholds
    ratio = {k: g / thr[k] for k, g in gains.items() if k in thr}
    best = max(ratio, key=ratio.get)
    g, th = gains[best], float(thr[best])
    sized = (target, kind) in SIZED_KINDS
    if sized:
        min_size = th / g if g > 0 else math.inf
        peak = None if floor is None else floor.get(best)
        floor_size = (th - peak) / g if peak is not None and g > 0 else math.nan
        margin = math.nan
    else:
        min_size = floor_size = math.nan
        margin = ratio[best]
    window = f"{t_s[-1] - onset_s:.4g} s after the onset"
    basis = {"bias": f"step: largest filtered residual over {window} (transient and steady "
                     "state)",
             "drift": f"ramp: largest filtered residual over {window}",
             "loe": f"minus the fault-free segment output, over {window} (the manoeuvre's)",
             "stuck": f"held value minus the fault-free history, over {window}",
             "float": f"minus the fault-free segment output, over {window}"}[kind]
    return Prediction(f"{target}:{component}", kind, best, float(g), th, float(min_size),
                      float(floor_size), float(margin), basis)


def measured_minimum(df: pd.DataFrame, rate: float = DETECTION_RATE,
                     by: Sequence[str] = ("mode",)) -> pd.DataFrame:
    """The measured minimum detectable size per plant, fault class, kind and component.

    Over ok faulty runs of sized kinds, grouped by ``(*by, fault_class, fault_kind,
    fault_component)`` (components never pooled): the detection rate of each swept size
    (:func:`fault_size` of ``fault_magnitude_si``); the measured minimum is the smallest swept
    size from which every larger swept size is detected in at least ``rate`` of its runs.

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "fault_class", "fault_kind", "fault_component", "sizes",
        "runs_per_size", "measured_min_size", "largest_missed_size", "status"]``: ``status``
        is ``"bracketed"`` (the minimum lies in ``(largest_missed_size, measured_min_size]``),
        ``"at or below sweep"`` (even the smallest size passed) or ``"above sweep"`` (NaN:
        the largest failed).
    """
    if not 0.0 < rate <= 1.0:
        raise FtfcError(f"detection rate {rate} must be in (0, 1]; e.g. 0.95")
    keys = [*by, "fault_class", "fault_kind", "fault_component"]
    ok = df[(df["status"] == "ok") & (df["fault_kind"] != "none")].copy()
    ok = ok[[(c, k) in SIZED_KINDS for c, k in zip(ok["fault_class"], ok["fault_kind"])]]
    rows = []
    if ok.empty:
        return pd.DataFrame(columns=[*keys, "sizes", "runs_per_size", "detection_rates",
                                     "measured_min_size", "largest_missed_size", "status"])
    ok["size"] = [fault_size(k, m) for k, m in zip(ok["fault_kind"], ok["fault_magnitude_si"])]
    ok["detected"] = ok["detected"].astype(bool)
    for key, g in ok.groupby(keys, sort=True):
        per = g.groupby("size")["detected"].agg(["mean", "size"]).sort_index()
        sizes = per.index.to_numpy(float)
        passed = per["mean"].to_numpy(float) >= rate - 1e-12
        # smallest index from which every larger size passes
        i = len(sizes)
        while i > 0 and passed[i - 1]:
            i -= 1
        if i == len(sizes):
            status, m, miss = "above sweep", math.nan, float(sizes[-1])
        elif i == 0:
            status, m, miss = "at or below sweep", float(sizes[0]), math.nan
        else:
            status, m, miss = "bracketed", float(sizes[i]), float(sizes[i - 1])
        rows.append({**dict(zip(keys, key)), "sizes": [float(s) for s in sizes],
                     "runs_per_size": [int(n) for n in per["size"]],
                     "detection_rates": [float(v) for v in per["mean"]],
                     "measured_min_size": m, "largest_missed_size": miss, "status": status})
    return pd.DataFrame(rows)


def compare(predicted: pd.DataFrame, measured: pd.DataFrame) -> pd.DataFrame:
    """Predicted against measured minimum detectable size, one row per plant and fault.

    ``predicted`` has columns ``fault_class, fault_kind, fault_component, min_size,
    floor_size``. ``ratio`` is predicted / measured minimum; the measured minimum is only
    known to lie in ``(largest_missed_size, measured_min_size]`` (the sweep's resolution), so
    ``ratio_best_in_bracket`` is predicted over the nearest point of that bracket (1 inside
    it), and ``within_1_5`` says whether that is within a factor 1.5 either way; ``agrees``
    also holds where both say the fault is not detectable within the sweep.
    """
    on = [c for c in ("altitude_ft", "kcas", "fault_class", "fault_kind", "fault_component")
          if c in predicted.columns and c in measured.columns]
    m = measured.merge(predicted, on=on, how="left")
    m["ratio"] = m["min_size"] / m["measured_min_size"]
    # the measured minimum lies in (lo, hi]: the ratio to the nearest point of that bracket
    hi = m["measured_min_size"]
    lo = m["largest_missed_size"].where(m["status"] == "bracketed", hi)
    pred = m["min_size"]
    r = np.where(pred > hi, pred / hi, np.where(pred > lo, 1.0, pred / lo))
    m["ratio_best_in_bracket"] = r
    m["within_1_5"] = (r <= 1.5) & (r >= 1 / 1.5) & np.isfinite(m["measured_min_size"])
    # both say "not detectable in the sweep": the prediction is beyond the largest size flown,
    # and no swept size was detected often enough
    m["agrees"] = m["within_1_5"] | ((m["status"] == "above sweep") &
                                     (pred > m["largest_missed_size"]))
    return m
