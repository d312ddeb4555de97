"""The paper's results in pure-linear mode (section 3.2, Figures 4-9), on its own matrices.

Paper: "after 600th iteration, the residuals r2, r3 and r4 exceed the threshold while r1 does
not ... 0.07"; "after 470th iteration, r2 exceeds the threshold whereas r1 does not ... 0.005".
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from ftfc.analysis.run_metrics import summarise_decisions
from ftfc.experiment.results import read_run
from ftfc.report.figures import write_run_folder as write_run
from ftfc.experiment.runner import run_scenario
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def sensor_case():
    return run_scenario(load_scenario(ROOT / "scenarios/paper_sensor_fault.toml"))


@pytest.fixture(scope="module")
def actuator_case():
    return run_scenario(load_scenario(ROOT / "scenarios/paper_actuator_fault.toml"))


def test_sensor_fault_residuals_follow_eq_22(sensor_case):
    ts, s = sensor_case.timeseries, sensor_case.summary
    after = ts.iteration >= 600
    assert ts.loc[after, "res_sensor:beta"].max() < 0.07            # r1 stays below
    for r in ("res_sensor:p", "res_sensor:r", "res_sensor:phi"):   # r2, r3, r4 exceed
        assert ts.loc[after, r].max() > 0.07
    assert ts.loc[~after, [c for c in ts if c.startswith("res_sensor:")]].to_numpy().max() < 0.07
    assert s["fault_onset_step"] == 600 and s["detected_step"] == 600
    assert s["isolated"] == "beta" and s["isolated_fault"] == "sensor:beta"
    assert s["accommodated_step"] == 601 and not s["false_alarm"]


def test_sensor_fault_outputs_return_to_fault_free_after_switching(sensor_case):
    ts, twin = sensor_case.timeseries, sensor_case.twin
    tail = ts.iteration >= 800
    # The switch removes the bias from the loop at once; what is left is the 0.6 s excursion's
    # after-effect, decaying with the closed loop (slowest pole -0.19 1/s): under 2e-3 rad
    # against states of 0.05-1.5 rad.
    for c in ("beta_rad", "p_rad_s", "r_rad_s", "phi_rad"):
        assert np.max(np.abs(ts.loc[tail, c].values - twin.loc[tail, c].values)) < 2e-3
    # without accommodation the beta loop keeps the 0.1 rad bias: far larger deviation
    un = sensor_case.unaccommodated
    assert np.max(np.abs(un.loc[tail, "phi_rad"].values - twin.loc[tail, "phi_rad"].values)) > 0.05


def test_actuator_fault_residuals_follow_eq_27(actuator_case):
    ts, s = actuator_case.timeseries, actuator_case.summary
    after = ts.iteration >= 470
    assert ts.loc[after, "res_actuator:aileron"].max() < 0.005      # r1 stays below
    assert ts.loc[after, "res_actuator:rudder"].max() > 0.005       # r2 exceeds
    assert ts.loc[~after, ["res_actuator:aileron", "res_actuator:rudder"]].to_numpy().max() < 0.005
    assert s["isolated"] == "aileron" and s["accommodation"]["failed_actuator"] == "aileron_1"
    assert 470 <= s["detected_step"] <= 480 and not s["false_alarm"]
    # gains go from 1/2 to 0 (failed) and 1 (the other)
    last = ts.iloc[-1]
    assert last["gain_aileron_1"] == 0.0 and last["gain_aileron_2"] == 1.0


def test_actuator_fault_outputs_return_close_to_fault_free(actuator_case):
    ts, twin, un = actuator_case.timeseries, actuator_case.twin, actuator_case.unaccommodated
    tail = ts.iteration >= 800
    dev = np.max(np.abs(ts.loc[tail, "phi_rad"].values - twin.loc[tail, "phi_rad"].values))
    dev_un = np.max(np.abs(un.loc[tail, "phi_rad"].values - twin.loc[tail, "phi_rad"].values))
    assert dev < 0.02 and dev < 0.1 * dev_un


def test_summary_and_files(sensor_case, tmp_path):
    folder = write_run(sensor_case, tmp_path / "run")
    for f in ("timeseries.csv", "twin_timeseries.csv", "summary.json", "design.json",
              "scenario.json", "outputs.png", "residuals_sensor_bank.png",
              "residuals_actuator_bank.png", "reconfiguration.png"):
        assert (folder / f).stat().st_size > 0, f
    summary, ts, twin = read_run(folder)
    for key in ("fault_onset_step", "detected_step", "isolated", "accommodated_step",
                "fault_onset_time_s", "detected_time_s", "isolated_time_s", "accommodated_time_s",
                "residual_peak_before_fault", "residual_peak_after_fault", "diverged",
                "diverged_reason", "seed", "scenario_hash"):
        assert key in summary, key
    assert summary["detected_time_s"] == pytest.approx(6.0)
    assert set(summary["residual_peak_after_fault"]) == {
        "sensor:beta", "sensor:p", "sensor:r", "sensor:phi", "actuator:aileron", "actuator:rudder"}
    assert {"iteration", "time_s", "beta_rad", "y_beta_rad", "u_cmd_aileron_rad",
            "res_sensor:beta", "detected", "isolated"} <= set(ts.columns)
    assert len(ts) == 1000


def test_step_metrics_agree_with_time_series_metrics(sensor_case, actuator_case):
    # The runner derives metrics from decision steps; ftfc.analysis.run_metrics from whole time series. Fed
    # the isolation events as a label series, both must give the same numbers.
    for case in (sensor_case, actuator_case):
        s, ts = case.summary, case.timeseries
        labels = np.full(len(ts), "", dtype=object)
        labels[s["isolated_step"]] = s["isolated"]
        m = summarise_decisions(ts.time_s.values, ts.detected.values.astype(bool), labels,
                                s["fault_onset_time_s"], s["fault"]["component"],
                                s["accommodated_time_s"])
        for k, v in m.as_dict().items():
            if isinstance(v, float) and np.isnan(v):
                assert s["metrics"][k] is None or np.isnan(s["metrics"][k]), k
            else:
                assert s["metrics"][k] == pytest.approx(v), k


def test_same_seed_same_numbers():
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").with_overrides(
        {"sensors.noise_std": {"beta": 0.001, "p": 0.001, "r": 0.001, "phi": 0.001}})
    a = run_scenario(sc).timeseries
    b = run_scenario(sc).timeseries
    c = run_scenario(sc.with_seed(2)).timeseries
    assert a.equals(b)
    assert not np.array_equal(a["y_beta_rad"].values, c["y_beta_rad"].values)


def test_design_export_names(tmp_path):
    for suffix in (".mat", ".npz"):
        out = tmp_path / f"d{suffix}"
        proc = subprocess.run([sys.executable, "-m", "ftfc.cli", "design",
                               str(ROOT / "scenarios/paper_sensor_fault.toml"), "-o", str(out)],
                              capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        data = scipy.io.loadmat(out) if suffix == ".mat" else dict(np.load(out))
        for name in ["A", "B", "C", "K_lqr"] + [f"sensor_{j}_{M}" for j in range(1, 5) for M in "FTKH"] \
                + [f"actuator_{i}_{M}" for i in (1, 2) for M in "FTKH"]:
            assert name in data, name
        np.testing.assert_allclose(data["actuator_1_F"], -10 * np.eye(4), atol=1e-9)
