"""Tests of ftfc.analysis.accommodation: the one definition of accommodation quality.

Defining properties first (a run equal to its twin costs nothing; the window is fixed after the
onset whatever the accommodation time, so a late accommodation cannot shrink it; the relative
measures divide by the stated amplitude, never by a measured near-zero RMS), then exact values
on constructed series, then the stored run summary against the same function applied to the
stored time series.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ftfc.analysis.accommodation import (RATIO_FLOOR_FRACTION, TOLERANCE_FRACTION, WINDOW_S,
                                         accommodation_quality, tracking_error_from_integral)

ROOT = Path(__file__).resolve().parents[1]
DT = 0.01


def test_fault_free_run_has_no_quality():
    assert accommodation_quality(DT, None, np.zeros(10)) is None


def test_run_equal_to_its_twin_costs_nothing():
    rng = np.random.default_rng(0)
    e = rng.normal(0.0, 0.05, 5000)
    q = accommodation_quality(DT, 1000, e, e.copy(), amplitude_rad=0.25, accommodation_step=1100)
    assert q["tracking_excess_rms_over_amplitude"] == 0.0
    assert q["tracking_ratio_to_fault_free"] == 1.0
    assert q["time_outside_tolerance_s"] == q["fault_free_time_outside_tolerance_s"]
    assert q["accommodation_delay_s"] == pytest.approx(1.0, abs=1e-12)


def test_window_is_fixed_after_onset_whatever_the_accommodation_time():
    # the old ratio took its window from accommodation to the end: a late accommodation left a
    # few samples and a twin RMS near 0, so the ratio exploded. Here the window does not move.
    n, onset = 6000, 1000
    e = np.zeros(n)
    e[onset:onset + 500] = 0.2  # the fault's transient
    twin = np.full(n, 1e-6)  # a twin tracking almost perfectly
    early = accommodation_quality(DT, onset, e, twin, accommodation_step=onset + 10, amplitude_rad=0.25)
    late = accommodation_quality(DT, onset, e, twin, accommodation_step=n - 2, amplitude_rad=0.25)
    for key in ("window_start_s", "window_end_s", "tracking_rms_rad", "tracking_excess_rms_over_amplitude"):
        assert early[key] == late[key], key
    assert early["window_s"] == pytest.approx(WINDOW_S)
    # RMS over the 30 s window of 5 s at 0.2 rad: 0.2 sqrt(5/30); relative to 0.25 rad
    assert early["tracking_rms_rad"] == pytest.approx(0.2 * math.sqrt(5 / 30), rel=1e-12)
    assert early["tracking_rms_over_amplitude"] == pytest.approx(0.8 * math.sqrt(5 / 30), rel=1e-12)
    # the twin's RMS (1e-6) is under 1 % of the amplitude: no ratio rather than a huge one
    assert early["tracking_ratio_to_fault_free"] is None
    assert RATIO_FLOOR_FRACTION * 0.25 > 1e-6


def test_exact_values_on_constructed_series():
    n, onset = 4000, 1000
    e = np.zeros(n)
    e[onset + 100:onset + 300] = -0.1  # 2 s at -0.1 rad: outside a tolerance of 0.05
    bank = np.zeros(n)
    bank[onset + 50] = -0.7
    surf = np.zeros(n)
    surf[onset:onset + 150] = 0.175  # at its limit for 1.5 s
    q = accommodation_quality(DT, onset, e, np.zeros(n), amplitude_rad=0.25, bank_rad=bank,
                              twin_bank_rad=np.zeros(n), surfaces_rad={"aileron_1": surf},
                              surface_limits_rad={"aileron_1": 0.175})
    assert not q["window_cut"] and q["window_s"] == pytest.approx(30.0)  # 3000 samples left: exact
    assert q["tolerance_rad"] == pytest.approx(TOLERANCE_FRACTION * 0.25)
    assert q["time_outside_tolerance_s"] == pytest.approx(2.0)
    assert q["fault_free_time_outside_tolerance_s"] == 0.0
    assert q["tracking_max_rad"] == pytest.approx(0.1)
    assert q["bank_max_rad"] == pytest.approx(0.7) and q["fault_free_bank_max_rad"] == 0.0
    assert q["saturation_time_s"] == {"aileron_1": pytest.approx(1.5)}
    assert q["surface_max_rad"] == {"aileron_1": pytest.approx(0.175)}


def test_divergence_cuts_the_window_and_no_amplitude_gives_no_relative_measure():
    n, onset = 5000, 1000
    e = np.ones(n)
    q = accommodation_quality(DT, onset, e, np.ones(n), end_step=1500)
    assert q["window_end_s"] == pytest.approx(15.0) and q["window_cut"]
    assert q["tracking_rms_over_amplitude"] is None and q["time_outside_tolerance_s"] is None
    assert q["tracking_ratio_to_fault_free"] == 1.0  # no amplitude: guarded by > 0 only
    with pytest.raises(ValueError, match="shape"):
        accommodation_quality(DT, onset, e, np.ones(n - 1))


def test_tracking_error_from_its_running_integral():
    e = np.array([0.0, 0.1, -0.2, 0.05, 0.0])
    integral = np.cumsum(e ** 2) * DT
    assert np.allclose(tracking_error_from_integral(integral, DT), np.abs(e), rtol=0, atol=1e-12)


def test_stored_summary_is_the_definition_on_the_stored_series():
    from ftfc.experiment.runner import run_scenario
    from ftfc.experiment.scenarios import load_scenario

    r = run_scenario(load_scenario(ROOT / "scenarios" / "paper_actuator_fault.toml"))
    s, ts, tw = r.summary, r.timeseries, r.twin
    states = ["beta_rad", "p_rad_s", "r_rad_s", "phi_rad"]
    # nothing tracked in the paper's case: the error is the output vector's norm (C = I)
    err = np.sqrt(np.sum(ts[states].to_numpy() ** 2, axis=1))
    err_t = np.sqrt(np.sum(tw[states].to_numpy() ** 2, axis=1))
    segs = [c[len("actuator_"):-len("_rad")] for c in ts.columns if c.startswith("actuator_")]
    q = accommodation_quality(s["dt_s"], s["fault_onset_step"], err, err_t,
                              accommodation_step=s["accommodated_step"], bank_rad=ts["phi_rad"],
                              twin_bank_rad=tw["phi_rad"], sideslip_rad=ts["beta_rad"],
                              twin_sideslip_rad=tw["beta_rad"],
                              surfaces_rad={g: ts[f"actuator_{g}_rad"] for g in segs})
    stored = s["accommodation_quality"]
    for key, v in q.items():
        if isinstance(v, float):
            # the stored one differences a running sum: round-off far below 1e-9 relative
            assert stored[key] == pytest.approx(v, rel=1e-9), key
        elif isinstance(v, dict):
            assert stored[key].keys() == v.keys(), key
    assert s["tracking"]["ratio_to_fault_free"] == stored["tracking_ratio_to_fault_free"]
