"""Tests of ftfc.analysis.run_metrics, .intervals and .aggregates: per-run metrics on hand-made
decision series, aggregates on a hand-made per-run table with known counts, and the exact
intervals against their closed forms.

Tolerances: times built as k * dt carry round-off of a few ulp of the time (~1e-15 s at t ~ 1 s),
so time comparisons use abs=1e-12 s; quantiles of scipy distributions are computed by iterative
inversion good to ~1e-12 relative, so interval checks use rel=1e-9 unless a published 4-digit table
is the reference.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from ftfc.core.errors import CampaignError, FtfcError, ScenarioError
from ftfc.analysis.aggregates import (
    AGGREGATES_FORMAT,
    REQUIRED_COLUMNS,
    aggregate,
    by_flight_condition,
    confusion_matrix,
    detection_delay_percentiles,
    failed_runs,
    false_alarm_rate,
    isolation_accuracy,
    missed_detection_rate,
    write_aggregates,
)
from ftfc.analysis.intervals import clopper_pearson_interval, garwood_interval
from ftfc.analysis.run_metrics import RunMetrics, summarise_decisions, tracking_ratio

DT = 0.01
T = np.arange(300) * DT  # 0 .. 2.99 s
TIME_ABS = 1e-12  # round-off of k * dt, see module docstring


def series(detect_from=None, isolate_from=None, label="p", detect_until=None):
    """Detected flag set on [detect_from, detect_until), label on [isolate_from, end)."""
    det = np.zeros(T.size, dtype=bool)
    if detect_from is not None:
        stop = T.size if detect_until is None else int(round(detect_until / DT))
        det[int(round(detect_from / DT)):stop] = True
    iso = np.full(T.size, "", dtype=object)
    if isolate_from is not None:
        iso[int(round(isolate_from / DT)):] = label
    return det, iso


# ---------------------------------------------------------------------------- summarise_decisions


def test_detection_quarter_second_after_onset():
    # onset 1.00 s, flag from step 125 (1.25 s): delay exactly 0.25 s, isolation at 1.40 s
    det, iso = series(detect_from=1.25, isolate_from=1.40, label="p")
    m = summarise_decisions(T, det, iso, 1.0, "p", accommodated_time_s=1.5)
    assert m.detected and not m.missed_detection and not m.false_alarm
    assert m.detected_time_s == pytest.approx(1.25, abs=TIME_ABS)
    assert m.first_detection_time_s == pytest.approx(1.25, abs=TIME_ABS)
    assert m.detection_delay_s == pytest.approx(0.25, abs=TIME_ABS)
    assert m.isolated_component == "p" and m.isolation_correct
    assert m.isolation_delay_s == pytest.approx(0.40, abs=TIME_ABS)
    assert m.accommodated_time_s == 1.5
    assert math.isnan(m.false_alarm_time_s)


def test_false_alarm_before_onset_then_detection():
    # alarm on [0.50, 0.60) s, fault at 1.00 s detected at 1.10 s
    det, iso = series(detect_from=0.5, detect_until=0.6)
    det[110:] = True
    m = summarise_decisions(T, det, iso, 1.0, "r")
    assert m.false_alarm
    assert m.false_alarm_time_s == pytest.approx(0.5, abs=TIME_ABS)
    assert m.first_detection_time_s == pytest.approx(0.5, abs=TIME_ABS)
    assert m.detected and m.detection_delay_s == pytest.approx(0.1, abs=TIME_ABS)


def test_latched_false_alarm_counts_as_detection_at_onset():
    # documented choice: a flag set from 0.5 s through the onset is a detection with delay 0
    det, iso = series(detect_from=0.5)
    m = summarise_decisions(T, det, iso, 1.0, "r")
    assert m.false_alarm and m.detected
    assert m.detection_delay_s == 0.0


def test_fault_free_run_without_alarm():
    det, iso = series()
    m = summarise_decisions(T, det, iso, None, "none")
    assert not (m.detected or m.false_alarm or m.missed_detection)
    assert m.isolation_correct and m.isolated_component == ""
    for name in ("first_detection_time_s", "detected_time_s", "detection_delay_s",
                 "isolated_time_s", "isolation_delay_s", "false_alarm_time_s",
                 "accommodated_time_s"):
        assert math.isnan(getattr(m, name)), name


def test_fault_free_run_with_alarm_and_isolation():
    det, iso = series(detect_from=2.0, isolate_from=2.1, label="beta")
    m = summarise_decisions(T, det, iso, float("nan"), "none")  # NaN onset = fault-free
    assert m.false_alarm and not m.detected and not m.missed_detection
    assert m.false_alarm_time_s == pytest.approx(2.0, abs=TIME_ABS)
    assert m.isolated_component == "beta" and not m.isolation_correct
    assert math.isnan(m.isolation_delay_s)


def test_wrong_isolation():
    det, iso = series(detect_from=1.2, isolate_from=1.3, label="r")
    m = summarise_decisions(T, det, iso, 1.0, "p")
    assert m.detected and m.isolated_component == "r" and not m.isolation_correct


def test_first_isolation_after_onset_counts():
    # a label before the onset is ignored; the first label after it is "phi" even if "p" follows
    det, iso = series(detect_from=1.2)
    iso[50:60] = "beta"
    iso[130:150] = "phi"
    iso[150:] = "p"
    m = summarise_decisions(T, det, iso, 1.0, "p")
    assert m.isolated_component == "phi" and not m.isolation_correct
    assert m.isolated_time_s == pytest.approx(1.3, abs=TIME_ABS)


def test_never_isolates():
    det, iso = series(detect_from=1.2)
    m = summarise_decisions(T, det, iso, 1.0, "aileron")
    assert m.detected and m.isolated_component == "" and not m.isolation_correct
    assert math.isnan(m.isolated_time_s) and math.isnan(m.isolation_delay_s)


def test_missed_detection():
    det, iso = series()
    m = summarise_decisions(T, det, iso, 1.0, "rudder")
    assert m.missed_detection and not m.detected and not m.false_alarm
    assert math.isnan(m.detection_delay_s)


def test_onset_between_samples():
    # onset 1.005 s, first sample at or after it is 1.01 s: delay 0.005 s
    det, iso = series(detect_from=1.01)
    m = summarise_decisions(T, det, iso, 1.005, "p")
    assert m.detection_delay_s == pytest.approx(0.005, abs=TIME_ABS)
    assert not m.false_alarm


def test_onset_round_off_is_at_onset():
    # ten accumulated steps of 0.1 s give t[10] = 0.9999999999999999 < 1.0; still "at the onset"
    t = np.concatenate([[0.0], np.cumsum(np.full(29, 0.1))])
    assert t[10] < 1.0
    det = np.zeros(30, dtype=bool)
    det[10:] = True
    m = summarise_decisions(t, det, [""] * 30, 1.0, "p")
    assert not m.false_alarm and m.detected and m.detection_delay_s == 0.0


def test_as_dict_has_the_table_columns():
    det, iso = series()
    d = summarise_decisions(T, det, iso, None, "none").as_dict()
    assert list(d) == list(RunMetrics.__dataclass_fields__)
    assert set(d) <= set(REQUIRED_COLUMNS)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(t_s=T[::-1]), "increase strictly"),
        (dict(t_s=np.r_[T[:10], T[9:299]]), "increase strictly"),
        (dict(t_s=T.reshape(2, 150)), "1-D"),
        (dict(t_s=[]), "1-D"),
        (dict(t_s=np.r_[T[:-1], np.nan]), "non-finite"),
        (dict(detected=np.zeros(300)), "boolean"),
        (dict(detected=np.zeros(299, dtype=bool)), "one entry per step"),
        (dict(isolated=[""] * 299), "one entry per step"),
        (dict(isolated=[None] * 300), "strings"),
        (dict(onset_time_s=None), "fault-free run"),
        (dict(true_component="none"), "fault-free run"),
        (dict(true_component=""), "component name"),
        (dict(onset_time_s=math.inf), "infinite"),
        (dict(accommodated_time_s="soon"), "time"),
    ],
)
def test_summarise_decisions_rejects_bad_input(kwargs, match):
    args = dict(t_s=T, detected=np.zeros(300, dtype=bool), isolated=[""] * 300,
                onset_time_s=1.0, true_component="p")
    args.update(kwargs)
    with pytest.raises(FtfcError, match=match):
        summarise_decisions(**args)


@settings(max_examples=200, deadline=None)
@given(
    flags=st.lists(st.booleans(), min_size=1, max_size=60),
    onset_step=st.integers(min_value=-5, max_value=70),
)
def test_delay_never_negative_and_outcomes_consistent(flags, onset_step):
    t = np.arange(len(flags)) * DT
    det = np.array(flags, dtype=bool)
    onset = onset_step * DT
    m = summarise_decisions(t, det, [""] * len(flags), onset, "p")
    assert m.detected != m.missed_detection
    if m.detected:
        assert m.detection_delay_s >= 0.0
        assert m.detected_time_s >= onset - 1e-9
    else:
        assert math.isnan(m.detection_delay_s)
    # a false alarm is a detection strictly before the onset, and then it is the first detection
    assert m.false_alarm == bool(np.any(det & (t < onset - 1e-9)))
    if m.false_alarm:
        assert m.false_alarm_time_s == m.first_detection_time_s < onset


# ---------------------------------------------------------------------------- tracking_ratio


def test_tracking_ratio_known_value():
    # after 1.0 s the faulty error is exactly twice the reference: ratio 2 (round-off only).
    # Before 1.0 s the faulty error is huge and must not count.
    ref = np.sin(2 * np.pi * T) + 0.1
    err = np.where(T >= 1.0, 2 * ref, 100.0)
    assert tracking_ratio(T, err, ref, 1.0) == pytest.approx(2.0, rel=1e-12)


def test_tracking_ratio_degenerate_cases():
    ref = np.ones(T.size)
    assert math.isnan(tracking_ratio(T, ref, ref, None))  # never accommodated
    assert math.isnan(tracking_ratio(T, ref, ref, float("nan")))
    assert math.isnan(tracking_ratio(T, ref, ref, 5.0))  # window after the end: empty
    zero = np.zeros(T.size)
    assert tracking_ratio(T, zero, zero, 1.0) == 1.0  # both perfect
    assert tracking_ratio(T, ref, zero, 1.0) == math.inf  # reference perfect, faulty not
    assert tracking_ratio(T, zero, ref, 1.0) == 0.0


def test_tracking_ratio_rejects_bad_input():
    with pytest.raises(FtfcError, match="one entry per step"):
        tracking_ratio(T, np.zeros(10), np.zeros(T.size), 1.0)
    with pytest.raises(FtfcError, match="finite"):
        tracking_ratio(T, np.full(T.size, np.nan), np.zeros(T.size), 1.0)


# ---------------------------------------------------------------------------- exact intervals


def test_garwood_zero_events_closed_form():
    # k = 0: P(X = 0; mu) = exp(-mu) = a/2 gives upper = -ln(0.025) / T, lower = 0
    lo, hi = garwood_interval(0, 2.0, 0.95)
    assert lo == 0.0
    assert hi == pytest.approx(-math.log(0.025) / 2.0, rel=1e-9)
    assert math.isfinite(hi)


def test_garwood_three_events():
    # published 95 % limits for k = 3 (e.g. Garwood 1936; Ulm 1990 tables): 0.6187, 8.7673
    lo, hi = garwood_interval(3, 1.0, 0.95)
    assert lo == pytest.approx(0.6187, abs=5e-5)  # table printed to 4 decimals
    assert hi == pytest.approx(8.7673, abs=5e-5)
    # defining property: P(X >= 3; lo) = P(X <= 3; hi) = 0.025, and scales as 1/T
    assert scipy.stats.poisson.sf(2, lo) == pytest.approx(0.025, rel=1e-9)
    assert scipy.stats.poisson.cdf(3, hi) == pytest.approx(0.025, rel=1e-9)
    lo10, hi10 = garwood_interval(3, 10.0, 0.95)
    assert (lo10, hi10) == pytest.approx((lo / 10, hi / 10), rel=1e-12)


def test_garwood_zero_exposure_is_nan():
    assert all(math.isnan(v) for v in garwood_interval(0, 0.0))


@pytest.mark.parametrize("k, n", [(0, 5), (1, 5), (3, 10), (10, 10), (17, 40)])
def test_clopper_pearson_matches_binomtest(k, n):
    ref = scipy.stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
    lo, hi = clopper_pearson_interval(k, n, 0.95)
    assert lo == pytest.approx(ref.low, rel=1e-9, abs=1e-15)
    assert hi == pytest.approx(ref.high, rel=1e-9, abs=1e-15)


def test_clopper_pearson_edges_closed_form():
    # k = 0: upper = 1 - (a/2)^(1/n); k = n: lower = (a/2)^(1/n)
    assert clopper_pearson_interval(0, 4)[1] == pytest.approx(1 - 0.025 ** 0.25, rel=1e-9)
    assert clopper_pearson_interval(4, 4)[0] == pytest.approx(0.025 ** 0.25, rel=1e-9)
    assert all(math.isnan(v) for v in clopper_pearson_interval(0, 0))


@pytest.mark.parametrize("confidence", [0.0, 1.0, 1.5, -0.1])
def test_bad_confidence(confidence):
    with pytest.raises(ScenarioError, match="confidence"):
        garwood_interval(1, 1.0, confidence)


# ---------------------------------------------------------------------------- hand-made table


def row(run_id, *, kind="none", component="none", fclass="none", magnitude=0.0, onset=math.nan,
        duration=120.0, status="ok", alt=10000.0, mode="linear", detected=False, delay=math.nan,
        isolated="", iso_delay=math.nan, fa_time=math.nan, reason=""):
    """One per-run row; the metric fields are filled consistently from the few given."""
    faulty = kind != "none"
    correct = (isolated == component) if faulty else (isolated == "")
    return {
        "run_id": run_id, "seed": run_id, "mode": mode, "altitude_ft": alt, "kcas": 250.0,
        "fault_class": fclass, "fault_kind": kind, "fault_component": component,
        "fault_magnitude_si": magnitude, "onset_time_s": onset, "duration_s": duration,
        "status": status, "reason": reason,
        "first_detection_time_s": fa_time if not math.isnan(fa_time) else onset + delay,
        "detected": detected, "detected_time_s": onset + delay, "detection_delay_s": delay,
        "isolated_component": isolated, "isolated_time_s": onset + iso_delay,
        "isolation_delay_s": iso_delay, "isolation_correct": correct,
        "false_alarm": not math.isnan(fa_time), "false_alarm_time_s": fa_time,
        "missed_detection": faulty and not detected, "accommodated_time_s": math.nan,
    }


def table():
    """Eight runs: six ok (two fault-free, four faulty), one diverged, one error.

    Known answers:
    - confusion: none->none 1, none->beta 1, p->p 2, p->r 1, rudder->none 1;
    - false alarms 2 (runs 2 and 6) over 3600 + 1800 + 3 * 60 + 30 s = 5610 s of exposure
      (run 2 stops at its alarm at 1800 s, run 6 at 30 s; faulty runs count their 60 s before
      onset);
    - bias delays [0.25, 0.5, 0.0] s; the loe run is missed.
    """
    return pd.DataFrame([
        row(1, duration=3600.0),
        row(2, duration=3600.0, fa_time=1800.0, isolated="beta"),
        row(3, kind="bias", component="p", fclass="sensor", magnitude=0.01, onset=60.0,
            detected=True, delay=0.25, isolated="p", iso_delay=0.5),
        row(4, kind="bias", component="p", fclass="sensor", magnitude=0.01, onset=60.0,
            detected=True, delay=0.5, isolated="r", iso_delay=0.75),
        row(5, kind="loe", component="rudder", fclass="actuator", magnitude=0.5, onset=60.0,
            alt=30000.0),
        row(6, kind="bias", component="p", fclass="sensor", magnitude=0.02, onset=60.0,
            detected=True, delay=0.0, isolated="p", iso_delay=1.0, fa_time=30.0),
        row(7, kind="stuck", component="r", fclass="sensor", magnitude=0.0, onset=60.0,
            status="diverged", reason="phi beyond 90 deg"),
        row(8, kind="drift", component="phi", fclass="sensor", magnitude=0.1, onset=60.0,
            status="error", reason="JSBSim trim failed"),
    ])


def test_confusion_matrix_counts():
    cm = confusion_matrix(table())
    assert list(cm.columns) == ["true_component", "isolated_component", "runs"]
    counts = {(a, b): n for a, b, n in cm.itertuples(index=False) if n}
    assert counts == {("none", "none"): 1, ("none", "beta"): 1, ("p", "p"): 2, ("p", "r"): 1,
                      ("rudder", "none"): 1}
    assert cm["runs"].sum() == 6  # ok runs only: the diverged and error runs are not counted
    labels = {"none", "beta", "p", "r", "rudder"}
    assert len(cm) == len(labels) ** 2  # full square grid, zeros included
    square = cm.pivot(index="true_component", columns="isolated_component", values="runs")
    assert square.shape == (5, 5)


def test_false_alarm_rate_known_exposure():
    fa = false_alarm_rate(table())
    assert len(fa) == 1
    r = fa.iloc[0]
    exposure_h = 5610.0 / 3600.0
    assert r["runs"] == 6 and r["false_alarm_runs"] == 2
    assert r["exposure_h"] == pytest.approx(exposure_h, rel=1e-12)
    assert r["false_alarm_rate_per_h"] == pytest.approx(2 / exposure_h, rel=1e-12)
    lo, hi = garwood_interval(2, exposure_h)
    # same formula, exposure summed in another order: equal to round-off
    assert r["false_alarm_rate_lower_per_h"] == pytest.approx(lo, rel=1e-12)
    assert r["false_alarm_rate_upper_per_h"] == pytest.approx(hi, rel=1e-12)


def test_false_alarm_rate_zero_events_finite_upper():
    df = pd.DataFrame([row(1, duration=3600.0), row(2, duration=7200.0)])
    r = false_alarm_rate(df).iloc[0]
    assert r["false_alarm_runs"] == 0 and r["false_alarm_rate_per_h"] == 0.0
    assert r["false_alarm_rate_upper_per_h"] == pytest.approx(-math.log(0.025) / 3.0, rel=1e-9)


def test_false_alarm_rate_by_group():
    fa = false_alarm_rate(table(), by=("altitude_ft",))
    assert list(fa["altitude_ft"]) == [10000.0, 30000.0]
    assert list(fa["false_alarm_runs"]) == [2, 0]
    assert fa["exposure_h"].iloc[1] == pytest.approx(60.0 / 3600.0, rel=1e-12)


def test_detection_delay_percentiles_known():
    dd = detection_delay_percentiles(table())
    assert list(dd.columns) == ["fault_kind", "runs", "detected_runs", "detection_delay_p50_s",
                                "detection_delay_p90_s", "detection_delay_p95_s",
                                "detection_delay_p99_s"]
    bias = dd.set_index("fault_kind").loc["bias"]
    assert bias["runs"] == 3 and bias["detected_runs"] == 3
    # sorted [0, 0.25, 0.5], linear interpolation: p50 = 0.25, p90 at rank 1.8 -> 0.45
    assert bias["detection_delay_p50_s"] == pytest.approx(0.25, abs=1e-12)
    assert bias["detection_delay_p90_s"] == pytest.approx(0.45, abs=1e-12)
    loe = dd.set_index("fault_kind").loc["loe"]
    assert loe["runs"] == 1 and loe["detected_runs"] == 0
    assert math.isnan(loe["detection_delay_p50_s"])
    assert "none" not in set(dd["fault_kind"])  # fault-free runs have no delay


def test_detection_delay_bad_percentile():
    with pytest.raises(ScenarioError, match="percentiles"):
        detection_delay_percentiles(table(), q=(50, 101))


def test_missed_detection_rate_known():
    md = missed_detection_rate(table()).set_index(["fault_kind", "fault_magnitude_si"])
    b = md.loc[("bias", 0.01)]
    assert b["runs"] == 2 and b["missed_detection_runs"] == 0
    assert b["missed_detection_rate"] == 0.0 and b["missed_detection_rate_lower"] == 0.0
    assert b["missed_detection_rate_upper"] == pytest.approx(1 - 0.025 ** 0.5, rel=1e-9)
    loe = md.loc[("loe", 0.5)]
    assert loe["runs"] == 1 and loe["missed_detection_rate"] == 1.0
    assert loe["missed_detection_rate_lower"] == pytest.approx(0.025, rel=1e-9)  # (a/2)^(1/1)
    assert ("stuck", 0.0) not in md.index  # diverged run excluded


def test_isolation_accuracy_known():
    ia = isolation_accuracy(table()).set_index(["fault_class", "fault_component"])
    p = ia.loc[("sensor", "p")]
    assert (p["runs"], p["isolated_runs"], p["isolation_correct_runs"]) == (3, 3, 2)
    assert p["isolation_correct_rate"] == pytest.approx(2 / 3, rel=1e-12)
    ref = scipy.stats.binomtest(2, 3).proportion_ci(method="exact")
    assert p["isolation_correct_rate_lower"] == pytest.approx(ref.low, rel=1e-9)
    assert p["isolation_delay_median_s"] == pytest.approx(0.75, abs=1e-12)  # median of 0.5, 1.0
    rud = ia.loc[("actuator", "rudder")]
    assert (rud["runs"], rud["isolated_runs"], rud["isolation_correct_runs"]) == (1, 0, 0)
    assert math.isnan(rud["isolation_delay_median_s"])


def test_by_flight_condition_known():
    fc = by_flight_condition(table()).set_index(["altitude_ft", "kcas"])
    low = fc.loc[(10000.0, 250.0)]
    assert (low["runs"], low["faulty_runs"], low["false_alarm_runs"]) == (5, 3, 2)
    assert low["missed_detection_rate"] == 0.0
    assert low["isolation_correct_rate"] == pytest.approx(2 / 3, rel=1e-12)
    high = fc.loc[(30000.0, 250.0)]
    assert (high["runs"], high["faulty_runs"], high["missed_detection_rate"]) == (1, 1, 1.0)
    assert math.isnan(high["detection_delay_median_s"])


def test_failed_runs_listed_with_reason():
    fr = failed_runs(table())
    assert list(fr["run_id"]) == [7, 8]
    assert list(fr["status"]) == ["diverged", "error"]
    assert list(fr["reason"]) == ["phi beyond 90 deg", "JSBSim trim failed"]
    assert "reason" not in failed_runs(table().drop(columns="reason")).columns


def test_aggregate_splits_by_mode():
    jsb = pd.DataFrame([row(100, mode="jsbsim", duration=1800.0, fa_time=900.0)])
    df = pd.concat([table(), jsb], ignore_index=True)
    agg = aggregate(df)
    assert set(agg) == {"confusion_matrix", "detection_delay_percentiles", "false_alarm_rate",
                        "missed_detection_rate", "isolation_accuracy", "by_flight_condition",
                        "by_swept_key", "failed_runs"}
    fa = agg["false_alarm_rate"].set_index("mode")
    assert fa.loc["jsbsim", "false_alarm_runs"] == 1
    assert fa.loc["jsbsim", "exposure_h"] == pytest.approx(0.25, rel=1e-12)  # stops at 900 s
    linear = false_alarm_rate(table()).iloc[0]
    assert fa.loc["linear", "false_alarm_rate_per_h"] == linear["false_alarm_rate_per_h"]
    cm = agg["confusion_matrix"]
    assert cm.loc[cm["mode"] == "jsbsim", "runs"].sum() == 1


def test_write_aggregates_round_trip(tmp_path):
    agg = aggregate(table())
    written = write_aggregates(agg, tmp_path / "out")
    assert set(written) == set(agg) | {"json"}
    for name, t in agg.items():
        back = pd.read_csv(written[name])
        assert list(back.columns) == list(t.columns) and len(back) == len(t)

    def no_nan(token):
        raise AssertionError(f"non-standard JSON constant {token}")

    doc = json.loads(written["json"].read_text(), parse_constant=no_nan)
    assert doc["format"] == AGGREGATES_FORMAT
    dd = {r["fault_kind"]: r for r in doc["tables"]["detection_delay_percentiles"]}
    assert dd["loe"]["detection_delay_p50_s"] is None  # NaN -> null
    assert dd["bias"]["detection_delay_p50_s"] == pytest.approx(0.25, abs=1e-12)
    assert isinstance(doc["tables"]["false_alarm_rate"][0]["exposure_h"], float)
    assert doc["tables"]["false_alarm_rate"][0]["false_alarm_runs"] == 2


def test_per_run_table_survives_csv(tmp_path):
    # a CSV round trip turns "" into NaN and may change dtypes; the results must not change
    path = tmp_path / "runs.csv"
    table().to_csv(path, index=False)
    back = pd.read_csv(path)
    pd.testing.assert_frame_equal(confusion_matrix(back), confusion_matrix(table()))
    pd.testing.assert_frame_equal(false_alarm_rate(back), false_alarm_rate(table()))


def test_write_aggregates_bad_name(tmp_path):
    with pytest.raises(CampaignError, match="file name"):
        write_aggregates({"../x": pd.DataFrame()}, tmp_path)


@pytest.mark.parametrize(
    "change, match",
    [
        (lambda d: d.drop(columns="duration_s"), "lacks columns"),
        (lambda d: d.assign(status="crashed"), "unknown status"),
        (lambda d: d.assign(fault_kind="gremlin"), "unknown fault_kind"),
        (lambda d: d.assign(onset_time_s=5.0), "disagree"),
        (lambda d: d.assign(duration_s=-1.0), "duration_s"),
        (lambda d: d.assign(detected="maybe"), "boolean"),
    ],
)
def test_bad_table(change, match):
    with pytest.raises(CampaignError, match=match):
        false_alarm_rate(change(table()))


def test_bad_group_column():
    with pytest.raises(CampaignError, match="not columns"):
        false_alarm_rate(table(), by=("weather",))


def test_not_a_dataframe():
    with pytest.raises(CampaignError, match="DataFrame"):
        confusion_matrix([{"run_id": 1}])


run_strategy = st.tuples(
    st.booleans(),  # faulty
    st.floats(min_value=1.0, max_value=7200.0),  # duration
    st.one_of(st.none(), st.floats(min_value=0.0, max_value=1.0)),  # alarm at fraction of window
)


@settings(max_examples=60, deadline=None)
@given(runs=st.lists(run_strategy, min_size=1, max_size=8),
       extra=st.floats(min_value=1.0, max_value=7200.0))
def test_adding_quiet_fault_free_run_never_increases_rate(runs, extra):
    rows = []
    for i, (faulty, duration, alarm) in enumerate(runs):
        onset = duration / 2 if faulty else math.nan
        window = onset if faulty else duration
        fa_time = math.nan if alarm is None else alarm * window * 0.999
        if faulty:
            rows.append(row(i, kind="bias", component="p", fclass="sensor", onset=onset,
                            duration=duration, fa_time=fa_time, detected=True, delay=0.1))
        else:
            rows.append(row(i, duration=duration, fa_time=fa_time))
    before = false_alarm_rate(pd.DataFrame(rows)).iloc[0]
    after = false_alarm_rate(pd.DataFrame(rows + [row(99, duration=extra)])).iloc[0]
    assert after["false_alarm_runs"] == before["false_alarm_runs"]
    if before["exposure_h"] > 0:
        assert after["false_alarm_rate_per_h"] <= before["false_alarm_rate_per_h"]
        assert after["false_alarm_rate_upper_per_h"] <= before["false_alarm_rate_upper_per_h"]
