"""Detection thresholds calibrated on fault-free runs.

On the linear model the residuals of a fault-free run are zero up to noise and thresholds can be
set by hand; against JSBSim they are not (model mismatch, turbulence, sensor noise), so the
thresholds of the nonlinear runs come from a campaign of fault-free runs. Each run contributes
its *peak* per residual (the largest value of the residual norm over the run, after the start-up
transient): a table with one row per run and one column per residual (``"sensor:p"``,
``"actuator:rudder"``, ...). Two rules turn it into :class:`Thresholds`:

- :func:`thresholds_from_peaks`: a stated margin times the largest fault-free peak;
- :func:`thresholds_for_false_alarm_rate`: the extreme-value (Gumbel) quantile that meets a
  target false-alarm rate per flight hour for the whole bank.

:class:`Thresholds` records how it was obtained (method, parameters, number of runs, seeds,
source scenario) and is stored as JSON with the format tag ``"ftfc-thresholds/1"``.

References
----------
.. [1] E. J. Gumbel, *Statistics of Extremes*, Columbia University Press, 1958.
.. [2] S. Coles, *An Introduction to Statistical Modeling of Extreme Values*, Springer, 2001,
   sec. 3.3 (maximum-likelihood fit and return levels of the extreme value distributions).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pandas as pd
import scipy.stats

from ftfc.core.errors import CampaignError, ScenarioError

__all__ = [
    "Thresholds",
    "thresholds_from_peaks",
    "thresholds_for_false_alarm_rate",
    "THRESHOLDS_FORMAT",
    "DEFAULT_MARGIN",
    "MIN_RUNS_GUMBEL",
    "rule_problem",
]

#: Format tag of a thresholds JSON file.
THRESHOLDS_FORMAT = "ftfc-thresholds/1"

#: Default margin of :func:`thresholds_from_peaks` [-]. An engineering margin, not a statistical
#: guarantee: the largest of N fault-free peaks is exceeded by the next fault-free run with
#: probability 1/(N + 1) (exchangeable runs), so margin 1 would alarm in about one run in N + 1;
#: 50 % headroom also covers the flight conditions and seeds the calibration did not fly, at the
#: price of a detection threshold 1.5 times higher. Use
#: :func:`thresholds_for_false_alarm_rate` when a rate must be met.
DEFAULT_MARGIN = 1.5

#: Default fewest runs for the Gumbel fit. With N runs the maximum-likelihood scale has an
#: asymptotic relative standard error of sqrt(0.6079 / N) (Gumbel Fisher information), 14 % at
#: N = 30; fewer runs make the extrapolated quantile too uncertain to promise a rate.
MIN_RUNS_GUMBEL = 30

# Asymptotic covariance of the Gumbel MLE (loc, scale), in units of scale**2 / N: the inverse
# Fisher information of one observation [2]. Used for the standard error of the threshold.
_GUMBEL_COV = np.array([[1.1087, 0.2570], [0.2570, 0.6079]])

_KEYS = ("format", "thresholds", "method", "parameters", "n_runs", "seeds", "source_scenario",
         "details", "conditions", "cusum")


def _finite_float(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class Thresholds:
    """Detection thresholds per residual, with how they were obtained.

    Attributes
    ----------
    values : mapping of str to float
        Residual name (``"sensor:p"``, ``"actuator:rudder"``) -> threshold on the residual norm
        (units of the residual), > 0.
    method : str
        ``"max-peak-margin"``, ``"gumbel-false-alarm-rate"``, or a name of your own for
        thresholds set by hand.
    parameters : mapping of str to float
        The method's parameters (``margin``; or ``target_per_hour``, ``run_duration_s``, ...).
    n_runs : int
        Number of fault-free runs calibrated on.
    seeds : tuple of int
        Their seeds (empty if not known).
    source_scenario : str
        Scenario or campaign the runs came from.
    details : mapping of str to mapping of str to float
        Per residual, what the calibration found (largest peak, fitted parameters, ...).
    conditions : mapping of str to str or float
        What the calibration runs flew in: flight condition and atmosphere (``altitude_ft``,
        ``kcas``, ``turbulence_kind``, ``turbulence_severity``, ``windspeed_20ft_kt``), so a
        file says which turbulence its thresholds hold in.
    cusum_reference : float
        The CUSUM reference level (fraction of the threshold) the levels are calibrated for
        (0: no CUSUM levels).
    cusum_levels : mapping of str to float
        Per residual, the CUSUM decision level [threshold-seconds] (``ftfc calibrate --cusum``:
        margin x the largest fault-free CUSUM statistic).
    """

    values: Mapping[str, float]
    method: str
    parameters: Mapping[str, float] = field(default_factory=dict)
    n_runs: int = 0
    seeds: tuple[int, ...] = ()
    source_scenario: str = ""
    details: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    conditions: Mapping[str, Any] = field(default_factory=dict)
    cusum_reference: float = 0.0
    cusum_levels: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        problem = _problem(
            {"thresholds": self.values, "method": self.method, "parameters": self.parameters,
             "n_runs": self.n_runs, "seeds": list(self.seeds),
             "source_scenario": self.source_scenario, "details": self.details,
             "conditions": self.conditions,
             "cusum": {"reference": self.cusum_reference, "levels": self.cusum_levels}}
        )
        if problem is not None:
            key, what = problem
            raise ScenarioError(f"Thresholds: {key} {what}")
        # frozen in depth: copy the mappings so the caller's dicts cannot change them
        object.__setattr__(self, "values",
                           MappingProxyType({str(k): float(v) for k, v in self.values.items()}))
        object.__setattr__(self, "parameters",
                           MappingProxyType({str(k): float(v) for k, v in self.parameters.items()}))
        object.__setattr__(self, "seeds", tuple(int(s) for s in self.seeds))
        object.__setattr__(self, "details", MappingProxyType(
            {str(r): MappingProxyType({str(k): float(v) for k, v in d.items()})
             for r, d in self.details.items()}))
        object.__setattr__(self, "conditions", MappingProxyType(dict(self.conditions)))
        object.__setattr__(self, "cusum_levels", MappingProxyType(
            {str(k): float(v) for k, v in self.cusum_levels.items()}))
        object.__setattr__(self, "cusum_reference", float(self.cusum_reference))

    def __getitem__(self, residual: str) -> float:
        try:
            return self.values[residual]
        except KeyError:
            raise ScenarioError(
                f"no threshold for residual {residual!r}; thresholds exist for "
                f"{sorted(self.values)}"
            ) from None

    def to_json_dict(self) -> dict[str, Any]:
        """The JSON document :meth:`save` writes."""
        return {
            "format": THRESHOLDS_FORMAT,
            "thresholds": dict(self.values),
            "method": self.method,
            "parameters": dict(self.parameters),
            "n_runs": self.n_runs,
            "seeds": list(self.seeds),
            "source_scenario": self.source_scenario,
            "details": {r: dict(d) for r, d in self.details.items()},
            **({"conditions": dict(self.conditions)} if self.conditions else {}),
            **({"cusum": {"reference": self.cusum_reference, "levels": dict(self.cusum_levels)}}
               if self.cusum_levels else {}),
        }

    def save(self, path: str | Path) -> Path:
        """Write the thresholds as JSON (format ``"ftfc-thresholds/1"``); returns the path."""
        p = Path(path)
        p.write_text(json.dumps(self.to_json_dict(), indent=2, allow_nan=False) + "\n",
                     encoding="utf-8")
        return p

    @classmethod
    def load(cls, path: str | Path) -> Thresholds:
        """Read thresholds written by :meth:`save`.

        Raises
        ------
        ScenarioError
            The file is missing, not JSON, has another format tag, or a key is missing, unknown
            or of the wrong type; the message names the file and the key.
        """
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ScenarioError(
                f"thresholds file {p}: cannot be read ({exc.strerror or exc}); check the path"
            ) from None
        except UnicodeDecodeError:
            raise ScenarioError(
                f"thresholds file {p}: not a text file (not UTF-8); write it with Thresholds.save"
            ) from None
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ScenarioError(
                f"thresholds file {p}: not valid JSON (line {exc.lineno}: {exc.msg}); "
                "write it with Thresholds.save"
            ) from None
        if not isinstance(doc, dict):
            raise ScenarioError(f"thresholds file {p}: top level must be a JSON object")
        if doc.get("format") != THRESHOLDS_FORMAT:
            raise ScenarioError(
                f"thresholds file {p}: key 'format' is {doc.get('format')!r}, expected "
                f"{THRESHOLDS_FORMAT!r}; write it with Thresholds.save"
            )
        unknown = sorted(set(doc) - set(_KEYS))
        if unknown:
            raise ScenarioError(
                f"thresholds file {p}: unknown key {unknown[0]!r}; allowed keys are {list(_KEYS)}"
            )
        for key in ("thresholds", "method"):
            if key not in doc:
                raise ScenarioError(f"thresholds file {p}: key {key!r} is missing")
        problem = _problem(doc)
        if problem is not None:
            key, what = problem
            raise ScenarioError(f"thresholds file {p}: key {key!r} {what}")
        return cls(
            values=doc["thresholds"],
            method=doc["method"],
            parameters=doc.get("parameters", {}),
            n_runs=doc.get("n_runs", 0),
            seeds=tuple(doc.get("seeds", ())),
            source_scenario=doc.get("source_scenario", ""),
            details=doc.get("details", {}),
            conditions=doc.get("conditions", {}),
            cusum_reference=(doc.get("cusum") or {}).get("reference", 0.0),
            cusum_levels=(doc.get("cusum") or {}).get("levels", {}),
        )


def rule_problem(runs: Any, margin: Any = None, false_alarm_per_hour: Any = None,
                 min_runs: int = MIN_RUNS_GUMBEL) -> tuple[str, str] | None:
    """The first problem of a calibration's options as ``(option, what is wrong)``, or None.

    Checked before any run flies: ``runs`` a whole number >= 1 (>= ``min_runs`` for the Gumbel
    rule), ``margin`` (:func:`thresholds_from_peaks`) a finite number > 1,
    ``false_alarm_per_hour`` (:func:`thresholds_for_false_alarm_rate`) a finite rate > 0, not
    both rules at once.
    """
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        return "runs", f"{runs!r} must be a whole number >= 1"
    if margin is not None and false_alarm_per_hour is not None:
        return "margin", "cannot be given with a false-alarm rate: they are two rules; give one"
    if margin is not None:
        m = _finite_float(margin)
        if m is None or m <= 1.0:
            return "margin", (f"{margin!r} must be a finite number > 1 (the calibration runs "
                              "themselves would alarm at 1); e.g. 1.5")
    if false_alarm_per_hour is not None:
        r = _finite_float(false_alarm_per_hour)
        if r is None or r <= 0:
            return "false_alarm_per_hour", (f"{false_alarm_per_hour!r} must be a rate [1/h] > 0, "
                                            "e.g. 0.01")
        if runs < min_runs:
            return "runs", (f"{runs} runs are too few for the Gumbel fit of a false-alarm rate; "
                            f"give at least {min_runs}")
    return None


def _problem(doc: Mapping[str, Any]) -> tuple[str, str] | None:
    """First problem of a thresholds document as (key, what is wrong), or None."""
    values = doc.get("thresholds")
    if not isinstance(values, Mapping) or not values:
        return "thresholds", "must be a non-empty mapping of residual name to threshold"
    for name, v in values.items():
        if not isinstance(name, str) or not name:
            return "thresholds", f"has residual name {name!r}; names are non-empty strings"
        fv = _finite_float(v)
        if fv is None or fv <= 0:
            return f"thresholds.{name}", f"is {v!r}; a threshold is a finite number > 0"
    if not isinstance(doc.get("method"), str) or not doc["method"]:
        return "method", f"is {doc.get('method')!r}; give the calibration method as a string"
    params = doc.get("parameters", {})
    if not isinstance(params, Mapping):
        return "parameters", "must be a mapping of name to number"
    for name, v in params.items():
        if _finite_float(v) is None:
            return f"parameters.{name}", f"is {v!r}; parameters are finite numbers"
    n_runs = doc.get("n_runs", 0)
    if isinstance(n_runs, bool) or not isinstance(n_runs, (int, np.integer)) or n_runs < 0:
        return "n_runs", f"is {n_runs!r}; give the number of runs as an integer >= 0"
    seeds = doc.get("seeds", [])
    if not isinstance(seeds, (list, tuple)) or any(
        isinstance(s, bool) or not isinstance(s, (int, np.integer)) for s in seeds
    ):
        return "seeds", f"is {seeds!r}; give the seeds as a list of integers"
    if not isinstance(doc.get("source_scenario", ""), str):
        return "source_scenario", "must be a string"
    details = doc.get("details", {})
    if not isinstance(details, Mapping):
        return "details", "must be a mapping of residual name to a mapping of numbers"
    for name, d in details.items():
        if not isinstance(d, Mapping) or any(
            isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer))
            for v in d.values()
        ):
            return f"details.{name}", "must be a mapping of name to number"
    cond = doc.get("conditions", {})
    if not isinstance(cond, Mapping) or any(
            not isinstance(v, (str, int, float)) or isinstance(v, bool) for v in cond.values()):
        return "conditions", "must be a mapping of name to a string or a number"
    cus = doc.get("cusum", {"reference": 0.0, "levels": {}})
    if not isinstance(cus, Mapping) or set(cus) != {"reference", "levels"}:
        return "cusum", "must be a mapping with 'reference' and 'levels'"
    ref = _finite_float(cus["reference"])
    if ref is None or not 0 <= ref <= 1:
        return "cusum.reference", f"is {cus['reference']!r}; a fraction of the threshold in (0, 1]"
    if not isinstance(cus["levels"], Mapping):
        return "cusum.levels", "must be a mapping of residual name to level"
    for name, v in cus["levels"].items():
        fv = _finite_float(v)
        if fv is None or fv <= 0:
            return f"cusum.levels.{name}", f"is {v!r}; a CUSUM level is a finite number > 0"
    if cus["levels"] and ref == 0:
        return "cusum.reference", "is 0 with CUSUM levels; give the reference they were calibrated for"
    return None


def _check_peaks(peaks: Any, what: str) -> pd.DataFrame:
    if not isinstance(peaks, pd.DataFrame):
        raise CampaignError(
            f"{what}: peaks must be a DataFrame (rows = runs, columns = residual names), got "
            f"{type(peaks).__name__}"
        )
    if peaks.shape[0] == 0 or peaks.shape[1] == 0:
        raise CampaignError(
            f"{what}: peaks table is empty ({peaks.shape[0]} runs x {peaks.shape[1]} residuals); "
            "run the fault-free calibration campaign first"
        )
    names = list(peaks.columns)
    if any(not isinstance(n, str) or not n for n in names) or len(set(names)) != len(names):
        raise CampaignError(
            f"{what}: peaks columns must be distinct residual names like 'sensor:p', got {names}"
        )
    try:
        values = peaks.to_numpy(dtype=float)
    except (TypeError, ValueError):
        raise CampaignError(f"{what}: peaks must be numbers") from None
    bad = ~np.isfinite(values) | (values < 0)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise CampaignError(
            f"{what}: peak of {names[c]!r} in run {peaks.index[r]!r} is {values[r, c]}; peaks of "
            "residual norms are finite and >= 0 (a diverged run is no calibration run)"
        )
    zero = [n for n, col in zip(names, values.T) if col.max() == 0.0]
    if zero:
        raise CampaignError(
            f"{what}: residual {zero[0]!r} is exactly zero in all {len(peaks)} runs, so any "
            "threshold would alarm on round-off; calibrate on runs with noise or set it by hand"
        )
    return pd.DataFrame(values, index=peaks.index, columns=names)


def _seeds(peaks: pd.DataFrame, seeds: Sequence[int] | None, what: str) -> tuple[int, ...]:
    if seeds is None:
        if peaks.index.name != "seed":
            return ()
        seeds = list(peaks.index)
    try:
        out = tuple(int(s) for s in seeds)
    except (TypeError, ValueError):
        raise CampaignError(f"{what}: seeds must be integers, got {list(seeds)}") from None
    if len(out) != len(peaks):
        raise CampaignError(
            f"{what}: {len(out)} seeds for {len(peaks)} runs; give one seed per row of peaks"
        )
    return out


def thresholds_from_peaks(
    peaks: pd.DataFrame,
    margin: float = DEFAULT_MARGIN,
    *,
    seeds: Sequence[int] | None = None,
    source_scenario: str = "",
) -> Thresholds:
    """Thresholds as a margin times the largest fault-free peak, per residual.

    Parameters
    ----------
    peaks : pandas.DataFrame
        Rows = fault-free runs, columns = residual names; the peak residual norm of each run.
    margin : float, optional
        Factor on the largest peak [-], > 1 (a residual fires at or above its threshold, so
        margin 1 would alarm on the calibration run with the largest peak); default 1.5 (see
        :data:`DEFAULT_MARGIN` for why).
    seeds : sequence of int, optional
        Seed of each row; by default the index if it is named ``"seed"``, else none recorded.
    source_scenario : str, optional
        Scenario the runs came from, recorded in the result.

    Returns
    -------
    Thresholds
        Method ``"max-peak-margin"``, parameters ``{"margin": margin}``, details per residual
        ``{"max_peak": ...}``.

    Raises
    ------
    ScenarioError
        ``margin`` <= 1 (the calibration runs themselves would alarm) or not finite.
    CampaignError
        Empty or malformed peaks, or a residual that is zero in every run.
    """
    what = "thresholds_from_peaks"
    m = _finite_float(margin)
    if m is None or m <= 1.0:
        raise ScenarioError(
            f"{what}: margin {margin!r} must be a finite number > 1, or the calibration runs "
            "themselves would alarm; use e.g. 1.5"
        )
    p = _check_peaks(peaks, what)
    max_peak = p.max(axis=0)
    return Thresholds(
        values={n: m * float(v) for n, v in max_peak.items()},
        method="max-peak-margin",
        parameters={"margin": m},
        n_runs=len(p),
        seeds=_seeds(p, seeds, what),
        source_scenario=source_scenario,
        details={n: {"max_peak": float(v)} for n, v in max_peak.items()},
    )


def thresholds_for_false_alarm_rate(
    peaks: pd.DataFrame,
    run_duration_s: float,
    target_per_hour: float,
    *,
    min_runs: int = MIN_RUNS_GUMBEL,
    seeds: Sequence[int] | None = None,
    source_scenario: str = "",
) -> Thresholds:
    """Thresholds meeting a false-alarm rate per flight hour for the whole bank (Gumbel fit).

    Method, per residual i of the m residuals in ``peaks``:

    1. Budget (Bonferroni): the bank alarms when any residual does, and P(any) <= sum of
       P(each), so each residual gets ``target_per_hour / m``. Conservative when the residuals
       are correlated (they share the sensors), exact to first order when they are independent.
    2. Per-run exceedance: false alarms of residual i as a Poisson process of that rate give a
       probability that a fault-free run of ``run_duration_s`` has a peak above the threshold of
       ``p = 1 - exp(-(target_per_hour / m) * run_duration_s / 3600)`` (about budget x duration
       / 3600 for small values).
    3. Fit a Gumbel (extreme value type I) distribution to the per-run peaks by maximum
       likelihood (``scipy.stats.gumbel_r.fit``) and take its ``1 - p`` quantile (the return
       level, [2]_): ``loc - scale * ln(-ln(1 - p))``.
    4. Never go below the largest observed peak: a threshold the calibration runs themselves
       exceed would contradict the data the fit came from. The floor is the next float above
       that peak, since a residual fires at or above its threshold (``ftfc.fdi.evaluation``).

    The Gumbel is the limit law of maxima of light-tailed processes (e.g. residuals driven by
    Gaussian noise and turbulence) [1]_; for Gaussian maxima it slightly overstates the far tail,
    so the thresholds err on the safe side. The peaks must come from runs of
    ``run_duration_s`` of fault-free flight; the prediction is for runs like them (flight
    conditions, noise, turbulence). When ``p`` is far below 1/N the quantile is an extrapolation;
    ``details`` gives its asymptotic standard error ``threshold_se`` so you can judge it.

    Parameters
    ----------
    peaks : pandas.DataFrame
        Rows = fault-free runs, columns = residual names; the peak residual norm of each run.
    run_duration_s : float
        Fault-free flight time each peak was taken over [s], > 0.
    target_per_hour : float
        Target false-alarm rate of the whole bank [1/h], > 0.
    min_runs : int, optional
        Fewest runs accepted, default :data:`MIN_RUNS_GUMBEL` (30); at least 3.
    seeds : sequence of int, optional
        Seed of each row; by default the index if it is named ``"seed"``.
    source_scenario : str, optional
        Scenario the runs came from.

    Returns
    -------
    Thresholds
        Method ``"gumbel-false-alarm-rate"``; parameters ``target_per_hour``,
        ``run_duration_s``, ``per_residual_exceedance_per_run`` (p) and ``min_runs``; details
        per residual ``max_peak``, ``gumbel_loc``, ``gumbel_scale``, ``quantile``,
        ``threshold_se`` and ``clamped_to_max_peak`` (1.0 if step 4 applied, else 0.0).

    Raises
    ------
    CampaignError
        Fewer than ``min_runs`` runs, malformed peaks, or a residual without spread.
    ScenarioError
        Non-positive duration or target, or ``min_runs`` < 3.
    """
    what = "thresholds_for_false_alarm_rate"
    duration = _finite_float(run_duration_s)
    target = _finite_float(target_per_hour)
    if duration is None or duration <= 0:
        raise ScenarioError(f"{what}: run_duration_s {run_duration_s!r} must be a time [s] > 0")
    if target is None or target <= 0:
        raise ScenarioError(
            f"{what}: target_per_hour {target_per_hour!r} must be a rate [1/h] > 0; e.g. 1e-3"
        )
    if isinstance(min_runs, bool) or not isinstance(min_runs, (int, np.integer)) or min_runs < 3:
        raise ScenarioError(
            f"{what}: min_runs {min_runs!r} must be an integer >= 3 (a two-parameter fit); "
            f"the default {MIN_RUNS_GUMBEL} is advised"
        )
    p = _check_peaks(peaks, what)
    if len(p) < min_runs:
        raise CampaignError(
            f"{what}: {len(p)} fault-free runs are too few for a Gumbel fit; at least {min_runs} "
            "are needed, run more seeds (or use thresholds_from_peaks)"
        )
    m = p.shape[1]
    exceedance = -math.expm1(-(target / m) * duration / 3600.0)
    y = -math.log(-math.log1p(-exceedance))  # reduced Gumbel variate of the 1 - p quantile
    values: dict[str, float] = {}
    details: dict[str, dict[str, float]] = {}
    for name in p.columns:
        x = p[name].to_numpy()
        if np.ptp(x) == 0.0:
            raise CampaignError(
                f"{what}: residual {name!r} has the same peak {x[0]} in all {len(x)} runs; a "
                "Gumbel fit needs spread, check the runs differ (seeds, noise)"
            )
        loc, scale = scipy.stats.gumbel_r.fit(x)
        quantile = float(loc + scale * y)
        grad = np.array([1.0, y])
        se = float(scale * math.sqrt(grad @ _GUMBEL_COV @ grad / len(x)))
        max_peak = float(x.max())
        floor = float(np.nextafter(max_peak, math.inf))
        values[name] = max(quantile, floor)
        details[name] = {
            "max_peak": max_peak,
            "gumbel_loc": float(loc),
            "gumbel_scale": float(scale),
            "quantile": quantile,
            "threshold_se": se,
            "clamped_to_max_peak": float(quantile < floor),
        }
    return Thresholds(
        values=values,
        method="gumbel-false-alarm-rate",
        parameters={
            "target_per_hour": target,
            "run_duration_s": duration,
            "per_residual_exceedance_per_run": exceedance,
            "min_runs": float(min_runs),
        },
        n_runs=len(p),
        seeds=_seeds(p, seeds, what),
        source_scenario=source_scenario,
        details=details,
    )
