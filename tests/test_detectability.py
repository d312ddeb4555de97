"""Detectability predicted from the design and measured over runs; rates by a swept key.

The prediction (``ftfc.analysis.detectability``) is checked on the paper's linear lateral model
(eq. 30-32, ``scenarios/paper_sensor_fault.toml``: no filter, persistence 1, noise-free): a
sensor bias just above the predicted minimum is detected by the linear batch driver (the real
run-time step) and one just below it is not. The aggregation by swept key and the measured
minimum are checked on small synthetic per-run tables with known answers.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from ftfc.analysis.detectability import (DETECTION_RATE, compare, fault_size, measured_minimum,
                                         predict_detectability, residual_gains)
from ftfc.analysis.aggregates import aggregate, by_swept_key, swept_keys


# --------------------------------------------------------------------------------------------
# predicted: the paper's model, against the linear batch driver
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper():
    from ftfc.experiment.build import cached_design
    from ftfc.experiment.scenarios import load_scenario

    base = load_scenario("scenarios/paper_sensor_fault.toml").with_overrides(
        {"accommodation.enabled": False})
    design, _ = cached_design(base)
    return base, design


def test_bias_gain_is_the_signature_step_peak(paper):
    """No filter, persistence 1: the gain of a bias is the largest residual norm after a unit
    step, which the signature table also computes (on its own time grid: ten time constants in
    400 steps, against dt = 0.01 s here, so equal to 1e-3 relative), and never below the DC
    gain."""
    base, design = paper
    t = np.arange(base.n_steps) * base.dt_s
    sig = design.signature
    for j, comp in enumerate(design.model.output_names):
        g = residual_gains(design, "sensor", comp, "bias", t, 6.0)
        for k, res in enumerate(sig.residuals):
            assert g[res] == pytest.approx(sig.step_peak[j, k], rel=1e-3, abs=1e-9)
            assert g[res] >= sig.dc_gain[j, k] * (1 - 1e-6)


def test_predicted_bias_threshold_matches_the_linear_runs(paper):
    """3 % below the predicted minimum: missed; 3 % above: detected (noise-free linear runs of
    the paper's model). 3 %: the O(dt) fault-free floor of the discretised observers stays
    below that on these residuals; a bank-angle bias banks the aircraft and its floor is
    larger (16 % of the threshold), so phi is left out."""
    from ftfc.experiment.runner import run_linear_batch

    base, design = paper
    t = np.arange(base.n_steps) * base.dt_s
    scenarios, expect = [], []
    for comp in ("beta", "p", "r"):
        p = predict_detectability(design, "sensor", comp, "bias", t, 6.0)
        assert 0 < p.min_size < 0.1
        for factor, detected in ((0.97, False), (1.03, True)):
            scenarios.append(base.with_overrides({"faults.0.component": comp,
                                                  "faults.0.magnitude": factor * p.min_size}))
            expect.append((comp, factor, detected))
    got = [bool(s["metrics"]["detected"]) for s in run_linear_batch(scenarios, design)]
    assert got == [e[2] for e in expect], list(zip(expect, got))


# --------------------------------------------------------------------------------------------
# measured: synthetic per-run tables
# --------------------------------------------------------------------------------------------
def _rows(kind, comp, fclass, detections, mode="jsbsim", sev=3):
    """One row per run: ``detections`` maps magnitude -> list of detected flags."""
    rows = []
    for mag, flags in detections.items():
        for i, d in enumerate(flags):
            rows.append({
                "run_id": f"{comp}-{mag}-{i}-{mode}-{sev}", "seed": i, "mode": mode,
                "altitude_ft": 20000.0, "kcas": 300.0, "fault_class": fclass, "fault_kind": kind,
                "fault_component": comp, "fault_magnitude_si": mag, "onset_time_s": 30.0,
                "duration_s": 45.0, "status": "ok", "first_detection_time_s": 30.5 if d else math.nan,
                "detected": d, "detected_time_s": 30.5 if d else math.nan,
                "detection_delay_s": 0.5 if d else math.nan, "isolated_component": comp if d else "",
                "isolated_time_s": 31.0 if d else math.nan, "isolation_delay_s": 1.0 if d else math.nan,
                "isolation_correct": d, "false_alarm": False, "false_alarm_time_s": math.nan,
                "missed_detection": not d, "accommodated_time_s": math.nan,
                "overrides": json.dumps({"turbulence.severity": sev, "simulation.seed": i,
                                         "faults.0.onset_s": 30.0 + 0.1 * i}),
            })
    return rows


def test_measured_minimum_known():
    n = 20
    ok, one_miss, two_miss = [True] * n, [False] + [True] * (n - 1), [False] * 2 + [True] * (n - 2)
    df = pd.DataFrame(
        _rows("bias", "beta", "sensor", {0.01: two_miss, 0.02: ok, 0.03: one_miss, 0.04: ok})
        + _rows("bias", "p", "sensor", {0.01: ok, 0.02: ok})
        + _rows("bias", "r", "sensor", {0.01: two_miss, 0.02: two_miss})
        # loe: magnitude is the fraction left, the size the loss 1 - k
        + _rows("loe", "aileron", "actuator", {0.9: two_miss, 0.7: ok, 0.5: ok}))
    m = measured_minimum(df).set_index("fault_component")
    # 19/20 = 95 % passes, 18/20 does not: beta's minimum is 0.02 (0.01 missed twice)
    assert DETECTION_RATE == 0.95
    assert m.loc["beta", "measured_min_size"] == 0.02
    assert m.loc["beta", "largest_missed_size"] == 0.01
    assert m.loc["beta", "status"] == "bracketed"
    assert m.loc["p", "status"] == "at or below sweep" and m.loc["p", "measured_min_size"] == 0.01
    assert m.loc["r", "status"] == "above sweep" and math.isnan(m.loc["r", "measured_min_size"])
    assert m.loc["aileron", "measured_min_size"] == pytest.approx(0.3)
    assert m.loc["aileron", "largest_missed_size"] == pytest.approx(0.1)
    assert fault_size("loe", 0.75) == pytest.approx(0.25) and fault_size("bias", -0.02) == 0.02
    # a non-monotone curve: a miss above a pass moves the minimum up
    df2 = pd.DataFrame(_rows("bias", "beta", "sensor", {0.01: ok, 0.02: two_miss, 0.03: ok}))
    assert measured_minimum(df2)["measured_min_size"].iloc[0] == 0.03
    # predicted against measured: inside the bracket the ratio is 1; outside, to its nearest end
    pred = pd.DataFrame({"fault_class": ["sensor"] * 3, "fault_kind": ["bias"] * 3,
                         "fault_component": ["beta", "p", "r"], "min_size": [0.015, 0.02, 0.05]})
    c = compare(pred, m.reset_index()).set_index("fault_component")
    assert c.loc["beta", "ratio_best_in_bracket"] == 1.0 and c.loc["beta", "within_1_5"]
    assert c.loc["p", "ratio_best_in_bracket"] == pytest.approx(2.0)
    assert not c.loc["p", "within_1_5"] and not c.loc["r", "within_1_5"]
    # r: never detected in the sweep and predicted beyond it: both say "not detectable"
    assert c.loc["r", "agrees"] and not c.loc["p", "agrees"]


def test_rates_by_swept_key_known():
    n = 10
    df = pd.DataFrame(
        _rows("bias", "beta", "sensor", {0.01: [False] * n, 0.02: [True] * n}, sev=3)
        + _rows("bias", "beta", "sensor", {0.01: [False] * 5 + [True] * 5, 0.02: [True] * n},
                sev=4)
        + _rows("bias", "p", "sensor", {0.01: [True] * n}, sev=4))
    # the severity and the magnitude are swept; the seed is every run's own, the onset drawn
    assert swept_keys(df, exclude=("faults.0.onset_s",)) == ["turbulence.severity",
                                                             "fault_magnitude_si"]
    assert "faults.0.onset_s" in swept_keys(df)  # not excluded: it varies
    t = by_swept_key(df, swept_keys(df, exclude=("faults.0.onset_s",)))
    sev = t[t["swept_key"] == "turbulence.severity"].set_index("value")
    assert list(sev.index) == [3, 4]
    assert sev.loc[3, "faulty_runs"] == 20 and sev.loc[3, "missed_detection_rate"] == 0.5
    assert sev.loc[4, "faulty_runs"] == 30
    assert sev.loc[4, "missed_detection_rate"] == pytest.approx(5 / 30)
    assert sev["runs"].sum() == len(df)  # every run in exactly one value
    mag = t[t["swept_key"] == "fault_magnitude_si"]
    # the magnitude is split per component: beta at 0.01 pools both severities, p is its own
    beta = mag[mag["fault_component"] == "beta"].set_index("value")
    assert beta.loc[0.01, "faulty_runs"] == 20
    assert beta.loc[0.01, "missed_detection_rate"] == pytest.approx(15 / 20)
    p = mag[mag["fault_component"] == "p"]
    assert len(p) == 1 and p["missed_detection_rate"].iloc[0] == 0.0
    agg = aggregate(df, not_swept=("faults.0.onset_s",))
    assert set(agg["by_swept_key"]["swept_key"]) == {"turbulence.severity", "fault_magnitude_si"}


def test_report_sections_show_swept_keys_and_prediction(tmp_path):
    """The campaign report's tables: rates per swept key (Monte Carlo keys of campaign.json
    left out) and predicted against measured per component, with its figure."""
    from ftfc.report.campaign_sweeps import section_predicted_detectability, section_swept_keys
    from ftfc.report.html import Page

    n = 20
    df = pd.DataFrame(
        _rows("bias", "beta", "sensor", {0.01: [False] * n, 0.02: [True] * n}, sev=3)
        + _rows("bias", "beta", "sensor", {0.01: [True] * n, 0.02: [True] * n}, sev=4))
    page = Page("campaign", "t", "", tmp_path / "report")
    section_swept_keys(page, df, {"expansion": {"monte_carlo": {"faults.0.onset_s": {}}}})
    table = page.tables["by_swept_key"]
    keys = {r[0] for r in table["rows"]}
    assert keys == {"turbulence.severity", "fault_magnitude_si"}
    sev = {r[1]: r for r in table["rows"] if r[0] == "turbulence.severity"}
    assert set(sev) == {3, 4} and sev[3][11] == 0.5 and sev[4][11] == 0.0  # missed fraction
    (tmp_path / "detectability").mkdir()
    m = measured_minimum(df)
    pred = pd.DataFrame({"fault_class": ["sensor"], "fault_kind": ["bias"],
                         "fault_component": ["beta"], "min_size": [0.018],
                         "residual": ["sensor:p"]})
    compare(pred, m).to_csv(tmp_path / "detectability" / "comparison.csv", index=False)
    section_predicted_detectability(page, tmp_path)
    rows = page.tables["detectability_predicted"]["rows"]
    assert len(rows) == 1 and rows[0][2] == "beta" and rows[0][9] == 1.0 and rows[0][10] is True
    assert (tmp_path / "report" / "figures" / "detectability_predicted.png").stat().st_size > 0
