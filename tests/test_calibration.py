"""Tests of ftfc.analysis.calibration: the max-peak rule on hand-made peaks, the Gumbel false-alarm-rate
rule on peaks drawn from a known Gumbel distribution (fixed seed), error paths and the JSON file.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st

from ftfc.analysis.calibration import (
    DEFAULT_MARGIN,
    MIN_RUNS_GUMBEL,
    THRESHOLDS_FORMAT,
    Thresholds,
    thresholds_for_false_alarm_rate,
    thresholds_from_peaks,
)
from ftfc.core.errors import CampaignError, ScenarioError

RESIDUALS = ["sensor:p", "actuator:rudder"]


def hand_peaks():
    return pd.DataFrame(
        {"sensor:p": [0.1, 0.4, 0.2], "actuator:rudder": [2.0, 1.0, 3.0]},
        index=pd.Index([11, 12, 13], name="seed"),
    )


def gumbel_peaks(n, loc=(1.0, 5.0), scale=(0.1, 0.5), seed=20240611):
    rng = np.random.default_rng(seed)
    return pd.DataFrame(
        {name: scipy.stats.gumbel_r.rvs(loc=l, scale=s, size=n, random_state=rng)
         for name, l, s in zip(RESIDUALS, loc, scale)}
    )


# ---------------------------------------------------------------------------- max-peak rule


def test_thresholds_from_peaks_known():
    th = thresholds_from_peaks(hand_peaks(), source_scenario="calib-fl100")
    # 1.5 x the largest peak: 1.5 * 0.4 and 1.5 * 3.0 (one multiplication, round-off only)
    assert th.values == pytest.approx({"sensor:p": 0.6, "actuator:rudder": 4.5}, rel=1e-15)
    assert th["sensor:p"] == th.values["sensor:p"]
    assert th.method == "max-peak-margin"
    assert th.parameters == {"margin": DEFAULT_MARGIN} and DEFAULT_MARGIN == 1.5
    assert th.n_runs == 3 and th.seeds == (11, 12, 13)  # seeds from the index named "seed"
    assert th.source_scenario == "calib-fl100"
    assert th.details["actuator:rudder"]["max_peak"] == 3.0


def test_thresholds_from_peaks_seeds():
    p = hand_peaks().reset_index(drop=True)
    assert thresholds_from_peaks(p).seeds == ()
    assert thresholds_from_peaks(p, seeds=[1, 2, 3]).seeds == (1, 2, 3)
    with pytest.raises(CampaignError, match="one seed per row"):
        thresholds_from_peaks(p, seeds=[1, 2])


@pytest.mark.parametrize("margin", [0.9, 1.0, math.nan, math.inf, "big"])
def test_bad_margin(margin):
    with pytest.raises(ScenarioError, match="margin"):
        thresholds_from_peaks(hand_peaks(), margin=margin)


@pytest.mark.parametrize(
    "peaks, match",
    [
        (pd.DataFrame(), "empty"),
        ([[0.1]], "DataFrame"),
        (pd.DataFrame({"sensor:p": [0.1, np.nan]}), "finite"),
        (pd.DataFrame({"sensor:p": [0.1, -0.2]}), ">= 0"),
        (pd.DataFrame({"sensor:p": [0.0, 0.0]}), "exactly zero"),
        (pd.DataFrame({0: [0.1, 0.2]}), "residual names"),
    ],
)
def test_bad_peaks(peaks, match):
    with pytest.raises(CampaignError, match=match):
        thresholds_from_peaks(peaks)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(min_value=1e-6, max_value=1e6), min_size=1, max_size=30),
       st.floats(min_value=1.001, max_value=10.0))
def test_margin_threshold_never_alarms_on_calibration_runs(values, margin):
    # a residual fires at or above its threshold: the threshold must be strictly above
    th = thresholds_from_peaks(pd.DataFrame({"sensor:r": values}), margin=margin)
    assert th["sensor:r"] > max(values)


# ---------------------------------------------------------------------------- Gumbel rule


def test_gumbel_threshold_near_true_quantile():
    # Peaks from Gumbel(1.0, 0.1) and Gumbel(5.0, 0.5), 200 runs of 600 s, bank target 1.2e-3/h.
    # Bonferroni: 6e-4/h per residual -> p = 1 - exp(-6e-4 * 600 / 3600) = 1 - exp(-1e-4), an
    # extrapolation well beyond 1/200.
    n, duration, target = 200, 600.0, 1.2e-3
    th = thresholds_for_false_alarm_rate(gumbel_peaks(n), duration, target, seeds=range(n))
    p = -math.expm1(-1e-4)
    assert th.parameters["per_residual_exceedance_per_run"] == pytest.approx(p, rel=1e-12)
    y = -math.log(-math.log1p(-p))  # reduced variate, about 9.21
    for name, loc, scale in zip(RESIDUALS, (1.0, 5.0), (0.1, 0.5)):
        d = th.details[name]
        true_q = loc + scale * y
        # Tolerance: 3 asymptotic standard errors of the MLE quantile, computed from the true
        # parameters (inverse Fisher information of the Gumbel): another seed passes with
        # ~99.7 % probability, so the test checks the method, not this seed's luck.
        se = scale * math.sqrt((1.1087 + 2 * 0.2570 * y + 0.6079 * y * y) / n)
        assert d["quantile"] == pytest.approx(true_q, abs=3 * se)
        # the reported se uses the fitted scale, within 20 % of the true one (3 se of the
        # scale at n = 200 is 3 * sqrt(0.6079 / 200) = 17 %)
        assert d["threshold_se"] == pytest.approx(se, rel=0.2)
        # the quantile is the fitted distribution's 1 - p quantile (inversion to round-off)
        sf = scipy.stats.gumbel_r.sf(d["quantile"], loc=d["gumbel_loc"], scale=d["gumbel_scale"])
        assert sf == pytest.approx(p, rel=1e-9)
        # and the threshold is that quantile, raised just above the largest peak if below it
        # (evaluation fires at >= threshold, so the floor is the next float). With this
        # seed one sensor:p draw is a 1-in-7700 peak (1.896) above the fitted quantile,
        # so that residual is clamped: the rule at work, not an accident of the test.
        floor = np.nextafter(d["max_peak"], np.inf)
        assert th[name] == max(d["quantile"], floor)
        assert d["clamped_to_max_peak"] == float(d["quantile"] < floor)
    assert th.details["sensor:p"]["clamped_to_max_peak"] == 1.0
    assert th.details["actuator:rudder"]["clamped_to_max_peak"] == 0.0
    assert th.method == "gumbel-false-alarm-rate" and th.n_runs == n
    assert th.seeds == tuple(range(n))


def test_gumbel_bank_rate_meets_target():
    # Predicted bank rate from the fitted tails, union bound: sum of -ln(1 - sf) * 3600 / D.
    # Unclamped quantiles meet the target exactly (round-off only); clamping only lowers it.
    duration, target = 300.0, 1e-2
    th = thresholds_for_false_alarm_rate(gumbel_peaks(60), duration, target)

    def rate(level):
        return sum(
            -math.log1p(-scipy.stats.gumbel_r.sf(level(r), th.details[r]["gumbel_loc"],
                                                 th.details[r]["gumbel_scale"])) * 3600 / duration
            for r in RESIDUALS
        )

    assert rate(lambda r: th.details[r]["quantile"]) == pytest.approx(target, rel=1e-9)
    assert rate(lambda r: th[r]) <= target


def test_gumbel_never_below_largest_peak():
    # a huge target puts the quantile inside the data: the threshold is the next float above
    # the largest peak, so no calibration run fires (evaluation fires at >= threshold)
    peaks = gumbel_peaks(40)
    th = thresholds_for_false_alarm_rate(peaks, 3600.0, 50.0)
    for name in RESIDUALS:
        assert th[name] == np.nextafter(peaks[name].max(), np.inf)
        assert th[name] > peaks[name].max()
        assert th.details[name]["clamped_to_max_peak"] == 1.0
        assert th.details[name]["quantile"] < th[name]


def test_gumbel_too_few_runs():
    with pytest.raises(CampaignError, match=f"at least {MIN_RUNS_GUMBEL}"):
        thresholds_for_false_alarm_rate(gumbel_peaks(MIN_RUNS_GUMBEL - 1), 600.0, 1e-3)
    # lowering min_runs is allowed, down to 3
    th = thresholds_for_false_alarm_rate(gumbel_peaks(10), 600.0, 1e-3, min_runs=10)
    assert th.parameters["min_runs"] == 10.0
    with pytest.raises(ScenarioError, match="min_runs"):
        thresholds_for_false_alarm_rate(gumbel_peaks(10), 600.0, 1e-3, min_runs=2)


@pytest.mark.parametrize("duration, target", [(0.0, 1e-3), (-1.0, 1e-3), (600.0, 0.0),
                                              (600.0, math.nan), (math.inf, 1e-3)])
def test_gumbel_bad_parameters(duration, target):
    with pytest.raises(ScenarioError):
        thresholds_for_false_alarm_rate(gumbel_peaks(40), duration, target)


def test_gumbel_constant_residual():
    peaks = gumbel_peaks(40).assign(**{"sensor:beta": 0.3})
    with pytest.raises(CampaignError, match="sensor:beta"):
        thresholds_for_false_alarm_rate(peaks, 600.0, 1e-3)


@settings(max_examples=20, deadline=None)
@given(st.lists(st.floats(min_value=0.01, max_value=100.0), min_size=30, max_size=40,
                unique=True),
       st.floats(min_value=1e-4, max_value=100.0))
def test_gumbel_threshold_never_below_largest_peak(values, target):
    th = thresholds_for_false_alarm_rate(pd.DataFrame({"sensor:phi": values}), 600.0, target)
    assert th["sensor:phi"] > max(values)


# ---------------------------------------------------------------------------- Thresholds file


def test_save_load_round_trip(tmp_path):
    th = thresholds_for_false_alarm_rate(gumbel_peaks(40), 600.0, 1e-3, seeds=range(40),
                                         source_scenario="scenarios/calib.toml")
    path = th.save(tmp_path / "thresholds.json")
    doc = json.loads(path.read_text())
    assert doc["format"] == THRESHOLDS_FORMAT
    back = Thresholds.load(path)
    assert back == th  # floats survive JSON exactly (repr round trip)
    th2 = thresholds_from_peaks(hand_peaks())
    assert Thresholds.load(th2.save(tmp_path / "t2.json")) == th2


def test_thresholds_are_immutable():
    th = thresholds_from_peaks(hand_peaks())
    with pytest.raises(AttributeError):
        th.method = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        th.values["sensor:p"] = 0.0  # type: ignore[index]
    src = {"sensor:p": 1.0}
    t = Thresholds(values=src, method="by hand")
    src["sensor:p"] = 2.0
    assert t["sensor:p"] == 1.0


def test_unknown_residual():
    with pytest.raises(ScenarioError, match="sensor:q"):
        thresholds_from_peaks(hand_peaks())["sensor:q"]


def test_bad_thresholds_object():
    with pytest.raises(ScenarioError, match="thresholds.sensor:p"):
        Thresholds(values={"sensor:p": -1.0}, method="by hand")
    with pytest.raises(ScenarioError, match="method"):
        Thresholds(values={"sensor:p": 1.0}, method="")


def _write(tmp_path, doc):
    path = tmp_path / "bad.json"
    path.write_text(doc if isinstance(doc, str) else json.dumps(doc))
    return path


GOOD = {"format": THRESHOLDS_FORMAT, "thresholds": {"sensor:p": 0.5}, "method": "by hand"}


@pytest.mark.parametrize(
    "doc, key",
    [
        ("{not json", "not valid JSON"),
        ("[1, 2]", "top level"),
        ({**GOOD, "format": "ftfc-thresholds/0"}, "'format'"),
        ({k: v for k, v in GOOD.items() if k != "format"}, "'format'"),
        ({k: v for k, v in GOOD.items() if k != "thresholds"}, "'thresholds'"),
        ({k: v for k, v in GOOD.items() if k != "method"}, "'method'"),
        ({**GOOD, "thresholds": {"sensor:p": "high"}}, "'thresholds.sensor:p'"),
        ({**GOOD, "thresholds": {"sensor:p": 0.0}}, "'thresholds.sensor:p'"),
        ({**GOOD, "thresholds": {}}, "'thresholds'"),
        ({**GOOD, "seeds": [1, "two"]}, "'seeds'"),
        ({**GOOD, "n_runs": -3}, "'n_runs'"),
        ({**GOOD, "parameters": {"margin": None}}, "'parameters.margin'"),
        ({**GOOD, "treshold": 1}, "'treshold'"),
    ],
)
def test_load_bad_file(tmp_path, doc, key):
    path = _write(tmp_path, doc)
    with pytest.raises(ScenarioError) as info:
        Thresholds.load(path)
    msg = str(info.value)
    assert str(path) in msg and key in msg and "\n" not in msg


def test_load_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="nowhere.json"):
        Thresholds.load(tmp_path / "nowhere.json")


def test_load_minimal_file(tmp_path):
    th = Thresholds.load(_write(tmp_path, GOOD))
    assert th.values == {"sensor:p": 0.5} and th.n_runs == 0 and th.seeds == ()


# ------------------------------------------------- issue 13: the calibration artefact is gone

SHIPPED = sorted((Path(__file__).resolve().parents[1] / "scenarios" / "thresholds").glob("b747_*.json"))


def test_shipped_thresholds_depend_on_the_flight_condition():
    # Before the fix, 10 of the 16 shipped files had the same sensor:beta threshold
    # (0.004104716206444178) and 10 the same sensor:p one: a first-sample peak that did not
    # depend on the aircraft, the condition or the design. Recalibrated, every value differs.
    assert len(SHIPPED) == 16
    by_residual: dict[str, list[float]] = {}
    for path in SHIPPED:
        for name, value in Thresholds.load(path).values.items():
            by_residual.setdefault(name, []).append(value)
    for name, values in by_residual.items():
        assert len(set(values)) == len(values), (name, values)


def test_calibrated_peaks_depend_on_the_flight_condition(tmp_path):
    # Real JSBSim: two seeded fault-free runs at two conditions give different largest peaks for
    # every residual. On the code before the fix, sensor:beta was 0.0020724817483829625 at both
    # (25,000 ft / 250 KCAS and 35,000 ft / 300 KCAS): the first sample's sensor noise.
    from ftfc.experiment.calibrate import calibrate

    root = Path(__file__).resolve().parents[1]
    peaks = []
    for h, v in ((25000.0, 250.0), (35000.0, 300.0)):
        out = tmp_path / f"th_{h:.0f}_{v:.0f}.json"
        calibrate(root / "scenarios" / "b747_nominal.toml", 2, output=out, progress=False,
                  workers=1, overrides={"flight.altitude_ft": h, "flight.kcas": v,
                                        "simulation.duration_s": 10.0})
        doc = json.loads(out.read_text())
        peaks.append({k: d["max_peak"] for k, d in doc["details"].items()})
    for name in peaks[0]:
        assert peaks[0][name] != peaks[1][name], name
    assert peaks[0]["sensor:beta"] != 0.0020724817483829625


def test_shipped_cusum_levels_come_from_hours_of_flight():
    # The light-turbulence files' CUSUM levels were 1.5 x the largest statistic of 1.7 h of
    # flight (20 runs of 300 s) until 2026-12-22, and false-alarmed 3 times in 2 held-out hours
    # at 20,000 ft / 300 KCAS (scenarios/campaigns/cusum_light_hours.toml): the largest CUSUM
    # statistic grows with the exposure. Every shipped file's levels now come from 40 fault-free
    # runs of 600 s (6.7 h) with the turbulence_hours doublets, and none is below its floor.
    for path in SHIPPED:
        doc = json.loads(path.read_text())
        cond = doc["conditions"]
        assert cond["cusum_flight_hours"] >= 6.6, (path.name, cond["cusum_flight_hours"])
        assert cond["cusum_n_runs"] == 40 and cond["cusum_run_duration_s"] == 600.0, path.name
        for name, level in doc["cusum"]["levels"].items():
            largest = doc["details"][name]["cusum_max_peak_s"]
            assert level >= cond["cusum_margin"] * largest * (1 - 1e-12), (path.name, name)
