"""Scheduled designs (issue 10): a grid of point designs interpolated in the step on measured
air data, on the real JSBSim B747.

Measured (2026-12-15, these runs): flying 15,000 ft, 250 -> 330 KCAS at 2 kt/s with a 15 deg
bank doublet at 330 KCAS, the point design of the start condition false-alarms (its residuals
reach about 2 x threshold, the case issue 10 measured) and the design scheduled on KCAS over
250/300/350 KCAS stays near 0.6 x threshold; a 2 deg side-slip bias during the change is still
isolated within a second; a climb across a two-altitude grid flies without a false alarm; a
30 kt bias of the primary airspeed sensor is caught by the air-data pair monitor at once. The
bounds below leave margin on those numbers and are said at each assert.
"""

from pathlib import Path

import numpy as np
import pytest

from ftfc.core.errors import ScenarioError
from ftfc.experiment.runner import run_scenario
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
THRESHOLDS = str(ROOT / "scenarios" / "thresholds" / "b747_{altitude_ft:.0f}_{kcas:.0f}.json")
GRID = {"schedule.altitudes_ft": [15000.0], "schedule.kcas": [250.0, 300.0, 350.0],
        "schedule.every_s": 1 / 12, "evaluation.thresholds_file": THRESHOLDS,
        "sensors.air_data_noise": {"altitude_ft": 10.0, "kcas_kt": 0.5, "mach": 0.001},
        "accommodation.air_data_monitor_sigma": 6.0}
SPEED = {"simulation.duration_s": 70.0, "flight.altitude_ft": 15000.0, "flight.kcas": 250.0,
         "manoeuvre": [{"kind": "airspeed", "start_s": 5.0, "target_kcas": 330.0,
                        "rate_kt_s": 2.0}],
         "reference": [{"kind": "doublet", "start_s": 55.0, "amplitude_deg": 15.0,
                        "width_s": 5.0}]}


def _worst(summary, key="residual_peak_before_fault"):
    return max(v / summary["thresholds"][k] for k, v in summary[key].items())


@pytest.fixture(scope="module")
def speed_change():
    return load_scenario(ROOT / "scenarios/b747_nominal.toml").with_overrides(
        {**SPEED, "evaluation.thresholds_file": THRESHOLDS})


def test_a_scheduled_design_holds_a_speed_change_the_point_design_does_not(speed_change):
    point = run_scenario(speed_change, twin=False).summary
    sched = run_scenario(speed_change.with_overrides(GRID), twin=False).summary
    assert point["false_alarm"] and _worst(point) > 1.3  # measured about 2
    assert not sched["false_alarm"] and _worst(sched) < 0.9  # measured about 0.6
    assert sched["air_data_switch"] is None  # healthy air data: the monitor stays quiet


def test_a_fault_during_the_speed_change_is_isolated(speed_change):
    sc = speed_change.with_overrides({**GRID, "faults": [
        {"target": "sensor", "component": "beta", "kind": "bias", "magnitude_deg": 2.0,
         "onset_s": 30.0}]})
    s = run_scenario(sc).summary
    assert s["isolated"] == "beta" and s["metrics"]["isolation_correct"]
    assert s["isolated_time_s"] - 30.0 < 1.0  # the point design at its own condition: 0.45 s
    assert not s["false_alarm"]


def test_a_faulty_airspeed_sensor_is_switched_before_it_mis_schedules(speed_change):
    sc = speed_change.with_overrides({**GRID, "faults": [
        {"target": "sensor", "component": "kcas", "kind": "bias", "magnitude": 30.0,
         "onset_s": 20.0}]})
    r = run_scenario(sc, twin=False)
    s = r.summary
    assert s["isolated"] == "kcas" and s["metrics"]["isolation_correct"]
    assert s["air_data_switch"]["sensor"] == "kcas" and s["detected_time_s"] - 20.0 < 0.1
    assert not s["false_alarm"] and _worst(s, "residual_peak_after_fault") < 0.9
    # from the switch on the design is scheduled on the healthy redundant sensor
    ts = r.timeseries
    late = ts["time_s"] > 25.0
    assert np.max(np.abs(ts["kcas_used_kt"][late] - ts["kcas_kt"][late])) < 5.0


def test_a_climb_across_the_grid(tmp_path):
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml").with_overrides({
        "simulation.duration_s": 100.0, "flight.altitude_ft": 15000.0, "flight.kcas": 300.0,
        "manoeuvre": [{"kind": "altitude", "start_s": 5.0, "target_ft": 18500.0,
                       "rate_ft_min": 2500.0}],
        **GRID, "schedule.altitudes_ft": [15000.0, 20000.0], "schedule.kcas": [300.0]})
    r = run_scenario(sc, twin=False)
    s = r.summary
    assert not s["false_alarm"] and _worst(s) < 0.9
    assert r.timeseries["altitude_ft"].iloc[-1] == pytest.approx(18500.0, abs=50.0)


def test_the_linear_twin_flies_the_scheduled_models(speed_change):
    # mode linear: the lateral linear model interpolated on the profile's air data (it has no
    # longitudinal motion of its own), the same scheduled design
    s = run_scenario(speed_change.with_overrides({**GRID, "mode": "linear"}), twin=False).summary
    assert not s["false_alarm"] and _worst(s) < 0.9


def test_interpolation_between_the_nodes(speed_change):
    # frozen-point checks at 275 and 325 KCAS (between the nodes) and at the nodes: stable
    # observers and closed loop, and the residual floor the approximate UIO conditions leave
    # (measured 0.29-0.33 of the threshold between the nodes, noise-free with a 15 deg doublet)
    from ftfc.experiment.schedule import check_interpolation

    r = check_interpolation(speed_change.with_overrides(GRID), between=1, duration_s=20.0)
    w = r["worst_between_nodes"]
    assert w["observer_spectral_radius"] < 1.0 and w["closed_loop_spectral_radius"] < 1.0
    assert w["residual_floor_over_threshold"] < 0.6
    assert len(r["points"]) == 5 and sum(p["node"] for p in r["points"]) == 3


def test_grid_designs_come_from_the_design_cache(speed_change, monkeypatch):
    from ftfc.experiment import build
    from ftfc.experiment.schedule import build_schedule

    sc = speed_change.with_overrides(GRID)
    build_schedule(sc)  # every node made (or loaded) once
    monkeypatch.setattr(build, "_DESIGN_CACHE", {})  # a new process: memory cache empty
    made = []
    real = build.build_design
    monkeypatch.setattr(build, "build_design", lambda *a, **k: made.append(1) or real(*a, **k))
    build_schedule(sc)
    assert made == []  # all three nodes from the on-disk cache


@pytest.mark.parametrize("over, words", [
    ({"schedule.kcas": [250.0, 300.0]}, ["schedule.kcas", "outside the grid"]),
    ({"schedule.kcas": [300.0, 250.0]}, ["schedule", "increasing"]),
    ({"schedule.altitudes_ft": None}, ["[schedule]", "altitudes_ft"]),
    # a node outside the trim's range: refused when the scenario is read, naming the key
    ({"schedule.kcas": [250.0, 300.0, 350.0, 700.0]}, ["schedule.kcas[4] = 700", "<= 500"]),
])
def test_bad_grids_are_refused_in_one_line(speed_change, over, words):
    with pytest.raises(ScenarioError) as err:
        run_scenario(speed_change.with_overrides({**GRID, **over}), twin=False)
    msg = str(err.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


def test_a_node_left_out_gives_its_weight_to_its_cell():
    # blend (the step's interpolation) on a 2 x 2 grid whose node (1, 1) is left out (a row of
    # NaN, [schedule] leave_out): the other three share its weight in proportion to theirs
    from ftfc.ftc.schedule import blend

    grid = np.array([[1.0, 10.0], [2.0, 20.0], [3.0, 30.0], [np.nan, np.nan]])
    axes = np.array([0.0, 1000.0, 200.0, 300.0])  # altitudes 0, 1000 ft; KCAS 200, 300
    out = np.zeros(2)
    blend(out, 0, 2, grid, axes, 2, 2, 500.0, 250.0)  # the centre: 1/4 each, 3/4 present
    np.testing.assert_allclose(out, [2.0, 20.0])
    blend(out, 0, 2, grid, axes, 2, 2, 0.0, 200.0)  # at node (0, 0): that node alone
    np.testing.assert_allclose(out, [1.0, 10.0])
    full = np.vstack([grid[:3], [4.0, 40.0]])
    blend(out, 0, 2, full, axes, 2, 2, 750.0, 225.0)  # bilinear where all four are there
    w = np.array([0.25 * 0.75, 0.25 * 0.25, 0.75 * 0.75, 0.75 * 0.25])
    np.testing.assert_allclose(out, w @ full)
