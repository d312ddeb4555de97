"""A campaign's tables: detection, isolation and false-alarm rates over its per-run table.

The campaign stores one row per run (the run's seed, configuration and status, plus the fields of
:class:`ftfc.analysis.run_metrics.RunMetrics`, computed in one place,
:func:`ftfc.analysis.run_metrics.summarise_decisions`); the functions below only read that table
(exact intervals from :mod:`ftfc.analysis.intervals`):

- :func:`confusion_matrix`: true component x isolated component, counts;
- :func:`detection_delay_percentiles`: detection delay [s] percentiles;
- :func:`false_alarm_rate`: false alarms per flight hour, exact Poisson (Garwood) interval;
- :func:`missed_detection_rate`: the detectability curve, exact binomial (Clopper-Pearson) interval;
- :func:`isolation_accuracy`: correct isolations, exact binomial interval;
- :func:`by_flight_condition`: the main rates per (altitude, calibrated airspeed), and
  :func:`rates_by` the same rates split by any columns;
- :func:`swept_keys`, :func:`by_swept_key`: the campaign's swept scenario keys (read from the
  rows' ``overrides``) and the main rates per value of each (turbulence severity, magnitude, ...);
- :func:`failed_runs`: the runs that did not finish with status ``"ok"``.

Only runs with status ``"ok"`` enter the rates: a diverged or crashed run has no meaningful
decisions after it failed, and counting it either way would bias the rates. Failed runs are listed
by :func:`failed_runs` instead. :func:`aggregate` bundles all tables (split by ``mode``, since the
linear and JSBSim runs use different plants and thresholds) and :func:`write_aggregates` stores
them as CSV and as one JSON file.

Times are in s, rates per flight hour [1/h], altitudes in ft, speeds in kt (KCAS).

References
----------
.. [1] F. Garwood, "Fiducial limits for the Poisson distribution", Biometrika 28, 1936.
.. [2] C. J. Clopper, E. S. Pearson, "The use of confidence or fiducial limits illustrated in the
   case of the binomial", Biometrika 26, 1934.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ftfc.core.errors import CampaignError, ScenarioError
from ftfc.analysis.intervals import check_confidence, clopper_pearson_interval, garwood_interval
from ftfc.analysis.run_metrics import NO_COMPONENT, RunMetrics

__all__ = [
    "REQUIRED_COLUMNS",
    "FAULT_KINDS",
    "RUN_STATUSES",
    "confusion_matrix",
    "detection_delay_percentiles",
    "false_alarm_rate",
    "missed_detection_rate",
    "isolation_accuracy",
    "by_flight_condition",
    "rates_by",
    "swept_keys",
    "with_swept_columns",
    "by_swept_key",
    "NOT_SWEPT",
    "failed_runs",
    "aggregate",
    "write_aggregates",
    "AGGREGATES_FORMAT",
]

#: Fault kinds a run can carry; ``"none"`` is a fault-free run.
FAULT_KINDS = ("none", "bias", "drift", "stuck", "noise", "float", "loe", "hardover", "out")

#: Final states of a run; only ``"ok"`` runs enter the rates.
RUN_STATUSES = ("ok", "diverged", "error")

#: Format tag of the JSON written by :func:`write_aggregates`.
AGGREGATES_FORMAT = "ftfc-aggregates/1"


# --------------------------------------------------------------------------------------------
# Per-run table
# --------------------------------------------------------------------------------------------

#: Columns the per-run table must have (the run's identity and configuration, then RunMetrics).
REQUIRED_COLUMNS = (
    "run_id",
    "seed",
    "mode",
    "altitude_ft",
    "kcas",
    "fault_class",
    "fault_kind",
    "fault_component",
    "fault_magnitude_si",
    "onset_time_s",
    "duration_s",
    "status",
    *RunMetrics.__dataclass_fields__,
)

_BOOL_COLUMNS = ("detected", "isolation_correct", "false_alarm", "missed_detection")


def _as_bool(series: pd.Series, name: str) -> pd.Series:
    mapping = {True: True, False: False, "True": True, "False": False, "true": True,
               "false": False}  # 1 and 0 are the same keys as True and False
    try:
        out = series.map(lambda v: mapping[v.item() if hasattr(v, "item") else v])
    except (KeyError, TypeError) as exc:
        raise CampaignError(
            f"per-run table: column {name!r} must be boolean, found {exc.args[0]!r}; "
            "store the RunMetrics fields as produced by summarise_decisions"
        ) from None
    return out.astype(bool)


def _prepare(df: pd.DataFrame) -> pd.DataFrame:
    """Check the per-run table and normalise its types; returns a copy with a ``true_component``
    column and a ``fault_free`` column."""
    if not isinstance(df, pd.DataFrame):
        raise CampaignError(f"per-run table must be a pandas DataFrame, got {type(df).__name__}")
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise CampaignError(
            f"per-run table lacks columns {missing}; store one row per run with the run's "
            "configuration and RunMetrics.as_dict()"
        )
    out = df.copy()
    bad_status = sorted(set(out["status"].astype(str)) - set(RUN_STATUSES))
    if bad_status:
        raise CampaignError(
            f"per-run table: unknown status {bad_status}; use one of {list(RUN_STATUSES)}"
        )
    out["status"] = out["status"].astype(str)
    bad_kind = sorted(set(out["fault_kind"].astype(str)) - set(FAULT_KINDS))
    if bad_kind:
        raise CampaignError(
            f"per-run table: unknown fault_kind {bad_kind}; use one of {list(FAULT_KINDS)}"
        )
    for c in ("onset_time_s", "duration_s", *(f for f in RunMetrics.__dataclass_fields__
                                              if f.endswith("_s"))):
        out[c] = pd.to_numeric(out[c], errors="coerce").astype(float)
    # CSV round trips turn "" into NaN
    out["isolated_component"] = out["isolated_component"].fillna("").astype(str)
    out["fault_component"] = out["fault_component"].fillna(NO_COMPONENT).astype(str)
    for c in _BOOL_COLUMNS:
        out[c] = _as_bool(out[c], c)
    out["fault_free"] = out["fault_kind"].astype(str) == "none"
    ok = out["status"] == "ok"
    no_onset = out["onset_time_s"].isna()
    inconsistent = ok & (out["fault_free"] != no_onset)
    if inconsistent.any():
        rid = out.loc[inconsistent, "run_id"].iloc[0]
        raise CampaignError(
            f"per-run table: run {rid!r} has fault_kind and onset_time_s that disagree; a "
            "fault-free run has fault_kind 'none' and onset NaN, a faulty run has an onset"
        )
    bad_duration = ok & ~(out["duration_s"] >= 0)
    if bad_duration.any():
        rid, value = out.loc[bad_duration, ["run_id", "duration_s"]].iloc[0]
        raise CampaignError(
            f"per-run table: run {rid!r} has duration_s {value}; store the flown time [s], >= 0"
        )
    out["true_component"] = np.where(out["fault_free"], NO_COMPONENT, out["fault_component"])
    return out


def _ok(df: pd.DataFrame) -> pd.DataFrame:
    return df[df["status"] == "ok"]


def _by(by: Sequence[str] | str | None) -> list[str]:
    if by is None:
        return []
    if isinstance(by, str):
        return [by]
    return list(by)


def _groups(df: pd.DataFrame, by: list[str]) -> Iterator[tuple[dict[str, Any], pd.DataFrame]]:
    """Yield (group labels, rows). With no ``by`` there is one group, even for an empty table."""
    if not by:
        yield {}, df
        return
    missing = [c for c in by if c not in df.columns]
    if missing:
        raise CampaignError(
            f"cannot group by {missing}: not columns of the per-run table; "
            f"use some of {list(df.columns)}"
        )
    for key, rows in df.groupby(by, dropna=False, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        yield dict(zip(by, key)), rows


def _table(rows: list[dict[str, Any]], columns: list[str]) -> pd.DataFrame:
    return pd.DataFrame(rows, columns=columns)


def _exposure_h(rows: pd.DataFrame) -> pd.Series:
    """Fault-free time at risk of a false alarm per run [h]; see :func:`false_alarm_rate`."""
    window_s = np.where(
        rows["fault_free"],
        rows["duration_s"],
        np.minimum(rows["onset_time_s"].clip(lower=0.0), rows["duration_s"]),
    )
    fa_time = rows["false_alarm_time_s"].to_numpy(dtype=float)
    stop = rows["false_alarm"].to_numpy() & np.isfinite(fa_time)
    at_risk_s = np.where(stop, np.minimum(np.clip(fa_time, 0.0, None), window_s), window_s)
    return pd.Series(at_risk_s / 3600.0, index=rows.index)


def confusion_matrix(df: pd.DataFrame, by: Sequence[str] | None = None) -> pd.DataFrame:
    """Counts of true component x isolated component, ok runs only.

    The true component is ``"none"`` for fault-free runs; the isolated component is ``"none"``
    for runs that never isolated (and, for faulty runs, is the first isolation at or after the
    onset, see :class:`RunMetrics`). Runs with status other than ``"ok"`` are not counted; see
    :func:`failed_runs`. Every (true, isolated) pair over the labels seen is listed, zeros
    included, so the table pivots to a square matrix.

    Parameters
    ----------
    df : pandas.DataFrame
        Per-run table with :data:`REQUIRED_COLUMNS`.
    by : sequence of str, optional
        Columns to split by (e.g. ``("mode",)``).

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "true_component", "isolated_component", "runs"]``.
    """
    by_ = _by(by)
    ok = _ok(_prepare(df))
    iso = ok["isolated_component"].where(ok["isolated_component"] != "", NO_COMPONENT)
    ok = ok.assign(isolated_label=iso)
    labels = sorted(set(ok["true_component"]) | set(ok["isolated_label"]) | {NO_COMPONENT},
                    key=lambda s: (s != NO_COMPONENT, s))
    rows = []
    for key, g in _groups(ok, by_):
        counts = g.groupby(["true_component", "isolated_label"]).size()
        for true in labels:
            for named in labels:
                rows.append({**key, "true_component": true, "isolated_component": named,
                             "runs": int(counts.get((true, named), 0))})
    return _table(rows, [*by_, "true_component", "isolated_component", "runs"])


def detection_delay_percentiles(
    df: pd.DataFrame,
    by: Sequence[str] | None = ("fault_kind",),
    q: Sequence[float] = (50, 90, 95, 99),
) -> pd.DataFrame:
    """Percentiles of the detection delay [s] of detected faults, ok faulty runs only.

    The percentiles are over the detected runs (numpy's default linear interpolation between
    order statistics); missed detections are not in them but are counted, so the reader sees
    what the percentiles are conditional on. With few detected runs the high percentiles are
    close to the largest delay and say little; look at ``detected_runs``.

    Parameters
    ----------
    df : pandas.DataFrame
        Per-run table.
    by : sequence of str, optional
        Columns to split by, default ``("fault_kind",)``.
    q : sequence of float, optional
        Percentiles in [0, 100], default (50, 90, 95, 99).

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "runs", "detected_runs", "detection_delay_p50_s", ...]`` (one column
        ``detection_delay_p<q>_s`` per percentile; NaN with no detected run).
    """
    by_ = _by(by)
    qs = [float(v) for v in q]
    if not qs or any(not 0.0 <= v <= 100.0 for v in qs):
        raise ScenarioError(
            f"percentiles q={list(q)} must be in [0, 100]; use e.g. (50, 90, 95, 99)"
        )
    names = [f"detection_delay_p{v:g}_s" for v in qs]
    ok = _ok(_prepare(df))
    faulty = ok[~ok["fault_free"]]
    rows = []
    for key, g in _groups(faulty, by_):
        delays = g.loc[g["detected"], "detection_delay_s"].dropna().to_numpy(dtype=float)
        pct = np.percentile(delays, qs) if delays.size else [math.nan] * len(qs)
        rows.append({**key, "runs": len(g), "detected_runs": int(delays.size),
                     **{n: float(v) for n, v in zip(names, pct)}})
    return _table(rows, [*by_, "runs", "detected_runs", *names])


def false_alarm_rate(
    df: pd.DataFrame, by: Sequence[str] | None = None, confidence: float = 0.95
) -> pd.DataFrame:
    """False alarms per flight hour, with an exact Poisson (Garwood) confidence interval.

    Events are the ok runs with a false alarm: at most one is counted per run, because after
    the first the run is reconfigured and is no longer the nominal system. Exposure is the
    fault-free flight time at risk: the whole duration of a fault-free run and the pre-onset
    time of a faulty run (runs start at t = 0), in both cases stopped at the run's first false
    alarm, since no second one can be counted after it. Stopping there makes ``events /
    exposure`` the maximum-likelihood rate of a constant-rate process observed until its first
    event; counting the time after it would bias the rate low when alarms are frequent.

    Parameters
    ----------
    df : pandas.DataFrame
        Per-run table.
    by : sequence of str, optional
        Columns to split by; None for one overall row.
    confidence : float, optional
        Two-sided confidence level of the interval, default 0.95.

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "runs", "false_alarm_runs", "exposure_h", "false_alarm_rate_per_h",
        "false_alarm_rate_lower_per_h", "false_alarm_rate_upper_per_h", "confidence"]``. With
        zero events the lower bound is 0 and the upper bound ``-ln((1 - confidence)/2) /
        exposure_h``, finite; with zero exposure, rate and bounds are NaN.
    """
    c = check_confidence(confidence)
    by_ = _by(by)
    ok = _ok(_prepare(df))
    ok = ok.assign(exposure_h=_exposure_h(ok))
    rows = []
    for key, g in _groups(ok, by_):
        k = int(g["false_alarm"].sum())
        t_h = float(g["exposure_h"].sum())
        lo, hi = garwood_interval(k, t_h, c)
        rows.append({**key, "runs": len(g), "false_alarm_runs": k, "exposure_h": t_h,
                     "false_alarm_rate_per_h": k / t_h if t_h > 0 else math.nan,
                     "false_alarm_rate_lower_per_h": lo, "false_alarm_rate_upper_per_h": hi,
                     "confidence": c})
    return _table(rows, [*by_, "runs", "false_alarm_runs", "exposure_h", "false_alarm_rate_per_h",
                         "false_alarm_rate_lower_per_h", "false_alarm_rate_upper_per_h",
                         "confidence"])


def _binomial_rows(
    groups: Iterator[tuple[dict[str, Any], pd.DataFrame]], column: str, name: str, c: float
) -> list[dict[str, Any]]:
    rows = []
    for key, g in groups:
        n = len(g)
        k = int(g[column].sum())
        lo, hi = clopper_pearson_interval(k, n, c)
        rows.append({**key, "runs": n, f"{name}_runs": k,
                     name + "_rate": k / n if n else math.nan,
                     name + "_rate_lower": lo, name + "_rate_upper": hi, "confidence": c})
    return rows


def missed_detection_rate(
    df: pd.DataFrame,
    by: Sequence[str] | None = ("fault_kind", "fault_magnitude_si"),
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Fraction of faults never detected, with an exact Clopper-Pearson interval.

    Over ok faulty runs; split by kind and magnitude it is the detectability curve (the missed
    detection rate falls as the magnitude grows). A run is a Bernoulli trial: missed or not.

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "runs", "missed_detection_runs", "missed_detection_rate",
        "missed_detection_rate_lower", "missed_detection_rate_upper", "confidence"]``.
    """
    c = check_confidence(confidence)
    by_ = _by(by)
    ok = _ok(_prepare(df))
    faulty = ok[~ok["fault_free"]]
    name = "missed_detection"
    return _table(
        _binomial_rows(_groups(faulty, by_), "missed_detection", name, c),
        [*by_, "runs", f"{name}_runs", f"{name}_rate", f"{name}_rate_lower",
         f"{name}_rate_upper", "confidence"],
    )


def isolation_accuracy(
    df: pd.DataFrame,
    by: Sequence[str] | None = ("fault_class", "fault_component"),
    confidence: float = 0.95,
) -> pd.DataFrame:
    """Fraction of faults isolated to the right component, with a Clopper-Pearson interval.

    Over ok faulty runs; a run that never isolated counts as not correct (fault-free runs are in
    :func:`confusion_matrix` and :func:`false_alarm_rate` instead). Also gives how many runs
    isolated anything and the median isolation delay [s] of the correct ones.

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "runs", "isolated_runs", "isolation_correct_runs",
        "isolation_correct_rate", "isolation_correct_rate_lower",
        "isolation_correct_rate_upper", "confidence", "isolation_delay_median_s"]``.
    """
    c = check_confidence(confidence)
    by_ = _by(by)
    ok = _ok(_prepare(df))
    faulty = ok[~ok["fault_free"]]
    name = "isolation_correct"
    groups = list(_groups(faulty, by_))
    rows = _binomial_rows(iter(groups), "isolation_correct", name, c)
    for row, (_, g) in zip(rows, groups):
        row["isolated_runs"] = int((g["isolated_component"] != "").sum())
        d = g.loc[g["isolation_correct"], "isolation_delay_s"].dropna()
        row["isolation_delay_median_s"] = float(d.median()) if len(d) else math.nan
    return _table(rows, [*by_, "runs", "isolated_runs", f"{name}_runs", f"{name}_rate",
                         f"{name}_rate_lower", f"{name}_rate_upper", "confidence",
                         "isolation_delay_median_s"])


def by_flight_condition(
    df: pd.DataFrame,
    by: Sequence[str] | None = ("altitude_ft", "kcas"),
    confidence: float = 0.95,
) -> pd.DataFrame:
    """The main rates per flight condition (altitude [ft], calibrated airspeed [kt]):
    :func:`rates_by` with that default ``by``."""
    return rates_by(df, by, confidence)


def rates_by(
    df: pd.DataFrame,
    by: Sequence[str] | None,
    confidence: float = 0.95,
) -> pd.DataFrame:
    """The main rates per group of runs, split by any columns of the per-run table.

    Point estimates and exact intervals as in :func:`false_alarm_rate`,
    :func:`missed_detection_rate` and :func:`isolation_accuracy`, plus the median detection
    delay [s]; ok runs only.

    Returns
    -------
    pandas.DataFrame
        Columns ``[*by, "runs", "faulty_runs", "false_alarm_runs", "exposure_h",
        "false_alarm_rate_per_h", "false_alarm_rate_upper_per_h", "missed_detection_rate",
        "missed_detection_rate_upper", "isolation_correct_rate",
        "isolation_correct_rate_lower", "detection_delay_median_s", "confidence"]``.
    """
    c = check_confidence(confidence)
    by_ = _by(by)
    ok = _ok(_prepare(df))
    ok = ok.assign(exposure_h=_exposure_h(ok))
    rows = []
    for key, g in _groups(ok, by_):
        faulty = g[~g["fault_free"]]
        n_f = len(faulty)
        k_fa = int(g["false_alarm"].sum())
        t_h = float(g["exposure_h"].sum())
        k_md = int(faulty["missed_detection"].sum())
        k_ic = int(faulty["isolation_correct"].sum())
        delays = faulty.loc[faulty["detected"], "detection_delay_s"].dropna()
        rows.append({
            **key, "runs": len(g), "faulty_runs": n_f, "false_alarm_runs": k_fa,
            "exposure_h": t_h,
            "false_alarm_rate_per_h": k_fa / t_h if t_h > 0 else math.nan,
            "false_alarm_rate_upper_per_h": garwood_interval(k_fa, t_h, c)[1],
            "missed_detection_rate": k_md / n_f if n_f else math.nan,
            "missed_detection_rate_upper": clopper_pearson_interval(k_md, n_f, c)[1],
            "isolation_correct_rate": k_ic / n_f if n_f else math.nan,
            "isolation_correct_rate_lower": clopper_pearson_interval(k_ic, n_f, c)[0],
            "detection_delay_median_s": float(delays.median()) if len(delays) else math.nan,
            "confidence": c,
        })
    return _table(rows, [*by_, "runs", "faulty_runs", "false_alarm_runs", "exposure_h",
                         "false_alarm_rate_per_h", "false_alarm_rate_upper_per_h",
                         "missed_detection_rate", "missed_detection_rate_upper",
                         "isolation_correct_rate", "isolation_correct_rate_lower",
                         "detection_delay_median_s", "confidence"])


def failed_runs(df: pd.DataFrame) -> pd.DataFrame:
    """Runs whose status is not ``"ok"``; they are left out of every rate.

    Returns
    -------
    pandas.DataFrame
        Columns ``["run_id", "seed", "mode", "fault_kind", "fault_component", "status"]``, plus
        ``"reason"`` when the per-run table has that column.
    """
    prepared = _prepare(df)
    columns = ["run_id", "seed", "mode", "fault_kind", "fault_component", "status"]
    if "reason" in prepared.columns:
        columns.append("reason")
    return prepared.loc[prepared["status"] != "ok", columns].reset_index(drop=True)


#: Override keys that vary between runs without being a swept axis: the seed (every run its
#: own), the plant (a JSBSim run and its linear twin), the twin's sample time and the fault
#: table (its swept keys are the fault columns of the table).
NOT_SWEPT = ("simulation.seed", "mode", "simulation.dt_s", "faults")

#: The fault magnitude as a swept key: grouped within each fault class, kind and component.
MAGNITUDE_KEY = "fault_magnitude_si"
_FAULT_KEYS = ("fault_class", "fault_kind", "fault_component")


def _overrides(df: pd.DataFrame) -> list[dict[str, Any]]:
    if "overrides" not in df.columns:
        return [{} for _ in range(len(df))]
    out = []
    for v in df["overrides"]:
        if isinstance(v, Mapping):
            out.append(dict(v))
        elif isinstance(v, str) and v.strip():
            try:
                d = json.loads(v)
            except json.JSONDecodeError:
                raise CampaignError(f"per-run table: overrides {v[:60]!r} is not JSON; store "
                                    "the run's overrides as canonical JSON") from None
            out.append(d if isinstance(d, dict) else {})
        else:
            out.append({})
    return out


def _hashable(v: Any) -> Any:
    return json.dumps(v, sort_keys=True) if isinstance(v, (list, dict)) else v


def swept_keys(df: pd.DataFrame, exclude: Sequence[str] = ()) -> list[str]:
    """The campaign's swept keys, read from the per-run table alone.

    A scenario key is swept when the runs' ``overrides`` give it more than one value (keys in
    :data:`NOT_SWEPT` and in ``exclude``, e.g. the keys drawn by ``[monte_carlo]``, are not
    axes); the fault magnitude (``fault_magnitude_si``) is swept when one fault class, kind and
    component was flown at more than one magnitude. Keys in order of first appearance, the
    magnitude last.
    """
    seen: dict[str, set] = {}
    skip = set(NOT_SWEPT) | set(exclude)
    for ov in _overrides(df):
        for k, v in ov.items():
            if k not in skip:
                seen.setdefault(k, set()).add(_hashable(v))
    # a key that some runs do not set takes the base value there: count that as a value
    ovs = _overrides(df)
    keys = [k for k, vals in seen.items()
            if len(vals) + int(any(k not in ov for ov in ovs)) > 1]
    if MAGNITUDE_KEY in df.columns and all(c in df.columns for c in _FAULT_KEYS):
        faulty = df[df["fault_kind"].astype(str) != "none"]
        mags = faulty.groupby(list(_FAULT_KEYS))[MAGNITUDE_KEY].nunique()
        if len(mags) and int(mags.max()) > 1:
            keys.append(MAGNITUDE_KEY)
    return keys


def with_swept_columns(df: pd.DataFrame, keys: Sequence[str]) -> pd.DataFrame:
    """A copy of the per-run table with one column per swept scenario key (named by the key,
    e.g. ``"turbulence.severity"``), its value from each run's overrides (None where a run does
    not set it: the base scenario's value)."""
    out = df.copy()
    ovs = _overrides(df)
    for k in keys:
        if k in out.columns:
            continue
        out[k] = [_hashable(ov.get(k)) for ov in ovs]
    return out


def by_swept_key(df: pd.DataFrame, keys: Sequence[str] | None = None,
                 by: Sequence[str] = ("mode",), confidence: float = 0.95) -> pd.DataFrame:
    """The main rates (:func:`rates_by`) per value of each swept key, one block per key.

    The fault magnitude is split within fault class, kind and component (magnitudes of
    different components are not comparable and are never pooled); any other key over all
    runs. ``keys`` default: :func:`swept_keys`.

    Returns
    -------
    pandas.DataFrame
        Columns ``["swept_key", "value", *by, "fault_class", "fault_kind", "fault_component",
        ...the columns of rates_by]``; the fault columns are "all" for a scenario key.
    """
    keys = swept_keys(df) if keys is None else list(keys)
    table = with_swept_columns(df, [k for k in keys if k != MAGNITUDE_KEY])
    frames = []
    for k in keys:
        if k == MAGNITUDE_KEY:
            faulty = table[table["fault_kind"].astype(str) != "none"]
            t = rates_by(faulty, [*by, *_FAULT_KEYS, k], confidence)
        else:
            t = rates_by(table, [*by, k], confidence)
            for c in _FAULT_KEYS:
                t.insert(len(by), c, "all")
        t = t.rename(columns={k: "value"})
        t.insert(0, "swept_key", k)
        frames.append(t)
    if not frames:
        return pd.DataFrame(columns=["swept_key", "value", *by, *_FAULT_KEYS])
    return pd.concat(frames, ignore_index=True)


def aggregate(df: pd.DataFrame, confidence: float = 0.95,
              not_swept: Sequence[str] = ()) -> dict[str, pd.DataFrame]:
    """All aggregate tables of a campaign, each split by ``mode`` first.

    The linear and JSBSim runs have different plants and thresholds, so their rates are never
    pooled.

    Returns
    -------
    dict of str to pandas.DataFrame
        Keys ``"confusion_matrix"``, ``"detection_delay_percentiles"`` (by mode, fault_kind),
        ``"false_alarm_rate"`` (by mode), ``"missed_detection_rate"`` (by mode, fault_kind,
        fault_magnitude_si), ``"isolation_accuracy"`` (by mode, fault_class, fault_component),
        ``"by_flight_condition"`` (by mode, altitude_ft, kcas), ``"by_swept_key"`` (by each
        key :func:`swept_keys` finds, ``not_swept`` left out: pass the Monte Carlo keys) and
        ``"failed_runs"``.
    """
    m = ("mode",)
    return {
        "confusion_matrix": confusion_matrix(df, by=m),
        "detection_delay_percentiles": detection_delay_percentiles(
            df, by=m + ("fault_class", "fault_kind")),
        "false_alarm_rate": false_alarm_rate(df, by=m, confidence=confidence),
        "missed_detection_rate": missed_detection_rate(
            df, by=m + ("fault_class", "fault_kind", "fault_magnitude_si"), confidence=confidence),
        "isolation_accuracy": isolation_accuracy(
            df, by=m + ("fault_class", "fault_component"), confidence=confidence),
        "by_flight_condition": by_flight_condition(
            df, by=m + ("altitude_ft", "kcas"), confidence=confidence),
        "by_swept_key": by_swept_key(df, swept_keys(df, not_swept), by=m, confidence=confidence),
        "failed_runs": failed_runs(df),
    }


def _plain(value: Any) -> Any:
    """A JSON-ready scalar: numpy scalars to Python, NaN and infinities to None."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is pd.NA or value is pd.NaT:
        return None
    return value


def write_aggregates(aggregates: Mapping[str, pd.DataFrame], folder: str | Path) -> dict[str, Path]:
    """Write each table as ``<name>.csv`` and all of them as ``aggregates.json`` in ``folder``.

    The JSON is ``{"format": "ftfc-aggregates/1", "tables": {name: [row, ...]}}`` with one
    object per row; numbers are plain JSON numbers and NaN is ``null`` (strict JSON, no NaN).

    Parameters
    ----------
    aggregates : mapping of str to pandas.DataFrame
        As returned by :func:`aggregate`.
    folder : str or Path
        Output folder, created if needed.

    Returns
    -------
    dict of str to Path
        The file written per table name, and ``"json"`` for the bundle.
    """
    out = Path(folder)
    for name, table in aggregates.items():
        if not isinstance(name, str) or not name or Path(name).name != name or name == "json":
            raise CampaignError(
                f"aggregate name {name!r} cannot be a file name; use a plain name like "
                "'false_alarm_rate'"
            )
        if not isinstance(table, pd.DataFrame):
            raise CampaignError(f"aggregate {name!r} is a {type(table).__name__}, not a DataFrame")
    out.mkdir(parents=True, exist_ok=True)
    written: dict[str, Path] = {}
    bundle: dict[str, Any] = {"format": AGGREGATES_FORMAT, "tables": {}}
    for name, table in aggregates.items():
        path = out / f"{name}.csv"
        table.to_csv(path, index=False)
        written[name] = path
        bundle["tables"][name] = [
            {str(k): _plain(v) for k, v in row.items()}
            for row in table.to_dict(orient="records")
        ]
    json_path = out / "aggregates.json"
    json_path.write_text(json.dumps(bundle, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    written["json"] = json_path
    return written
