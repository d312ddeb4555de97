"""The closed loop against the real nonlinear JSBSim B747 (no mock anywhere).

Scenarios as shipped: 20,000 ft / 300 KCAS, light Milspec turbulence, sensor noise, a 15 deg
bank doublet, 120 s, fault at 30 s, thresholds calibrated from 20 fault-free runs.
"""

from pathlib import Path

import numpy as np
import pytest

from ftfc.experiment.runner import run_scenario
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"


def _run(name, **overrides):
    sc = load_scenario(SC / f"{name}.toml")
    if overrides:
        sc = sc.with_overrides(overrides)
    return run_scenario(sc)


@pytest.fixture(scope="module")
def nominal():
    return _run("b747_nominal")


def test_nominal_flies_120_s_without_detection(nominal):
    s = nominal.summary
    assert not s["diverged"] and s["first_detection_step"] is None and not s["false_alarm"]
    # the longitudinal hold keeps the aircraft near its trim point through the doublet
    env = s["flight_envelope_seen"]
    assert env["altitude_max_ft"] - env["altitude_min_ft"] < 300
    assert env["kcas_max_kt"] - env["kcas_min_kt"] < 15
    assert 14 < env["bank_max_deg"] < 20  # the 15 deg doublet was flown
    ts = nominal.timeseries
    assert {"altitude_ft", "kcas_kt", "mach", "actuator_aileron_1_rad", "actuator_rudder_2_rad"} <= set(ts)
    # tracking: the bank angle follows the filtered command to a few degrees RMS
    err = np.degrees(np.sqrt(np.mean((ts.phi_rad - ts.ref_phi_rad) ** 2)))
    assert err < 4.0


@pytest.mark.parametrize("name, component, kind", [
    ("b747_beta_bias", "beta", "sensor"),
    ("b747_p_stuck", "p", "sensor"),
    ("b747_aileron_stuck", "aileron", "actuator"),
    ("b747_aileron_loe", "aileron", "actuator"),
    ("b747_rudder_hardover", "rudder", "actuator"),
])
def test_fault_detected_isolated_accommodated(name, component, kind):
    s = _run(name).summary
    assert not s["diverged"], s["diverged_reason"]
    assert not s["false_alarm"]
    onset = s["fault_onset_time_s"]
    assert s["detected_time_s"] is not None and s["detected_time_s"] - onset <= 1.0
    assert s["isolated"] == component and s["isolation_correct"]
    assert s["isolated_time_s"] - onset <= 1.0
    assert s["accommodated_time_s"] is not None
    if kind == "sensor":
        assert s["accommodation"]["kind"] == "switch to the redundant sensor"
    else:
        assert s["accommodation"]["failed_actuator"] == f"{component}_1"
    if name != "b747_rudder_hardover":
        # bank-angle tracking after accommodation within 1.5 x the same seed's fault-free run
        assert s["tracking"]["ratio_to_fault_free"] <= 1.5
    else:
        # the severe case stays controllable: inside the run limits (60 deg bank, 2000 ft)
        assert s["flight_envelope_seen"]["bank_max_deg"] < 30


def test_rudder_float_is_benign_and_not_misisolated():
    # Documented exception: half the rudder floating costs nothing in coordinated flight (the
    # LQR uses well under a degree of rudder and makes up the rest), so its residuals stay
    # below thresholds calibrated for noise and turbulence. What must hold: no wrong isolation,
    # no wrong reconfiguration, tracking unchanged.
    s = _run("b747_rudder_float").summary
    assert s["isolated"] in (None, "rudder")
    assert s["tracking"]["ratio_to_fault_free"] < 1.05
    assert not s["false_alarm"] and not s["diverged"]


def test_same_seed_bit_identical_other_seed_differs():
    a = _run("b747_nominal", **{"simulation.duration_s": 15.0}).timeseries
    b = _run("b747_nominal", **{"simulation.duration_s": 15.0}).timeseries
    c = _run("b747_nominal", **{"simulation.duration_s": 15.0, "simulation.seed": 2}).timeseries
    assert a.equals(b)
    assert not np.array_equal(a.beta_rad.values, c.beta_rad.values)


def test_divergence_is_a_result_not_a_crash():
    r = _run("b747_nominal", **{"simulation.duration_s": 40.0, "simulation.max_bank_deg": 10.0})
    s = r.summary
    assert s["diverged"] and "bank angle" in s["diverged_reason"]
    assert len(r.timeseries) == int(40 * 120)  # the table keeps its length; the rest is zeros


def test_linear_twin_is_one_key_apart():
    sc = load_scenario(SC / "b747_aileron_stuck.toml").with_overrides(
        {"mode": "linear", "simulation.duration_s": 40.0})
    s = run_scenario(sc).summary
    assert s["mode"] == "linear" and s["isolated"] == "aileron"


@pytest.mark.parametrize("kind, magnitude_deg", [("bias", 2.0), ("drift", 1.0), ("stuck", 0.0)])
def test_jsbsim_sensor_faults_match_the_fault_table(kind, magnitude_deg):
    # The JSBSim loop applies sensor faults in its compiled kernel (ftfc.loop.kernel); without
    # noise the primary reading minus the true value must be exactly the ftfc.core.faults definition.
    sc = load_scenario(SC / "b747_beta_bias.toml").with_overrides({
        "simulation.duration_s": 32.0, "sensors.noise_std_deg": None,
        "faults.0.kind": kind, "faults.0.magnitude_deg": magnitude_deg,
        "accommodation.enabled": False})
    ts = run_scenario(sc, twin=False).timeseries
    k0 = int(round(30.0 * 120))
    err = ts["y_primary_beta_rad"].values - ts["beta_rad"].values
    assert np.all(err[:k0] == 0.0)
    t = ts["time_s"].values[k0:] - 30.0
    mag = np.radians(magnitude_deg)
    if kind == "bias":
        np.testing.assert_allclose(err[k0:], mag, rtol=0, atol=1e-15)
    elif kind == "drift":
        np.testing.assert_allclose(err[k0:], mag * t, rtol=1e-12, atol=1e-15)
    else:
        held = ts["beta_rad"].values[k0]
        np.testing.assert_array_equal(ts["y_primary_beta_rad"].values[k0:], held)


def test_controller_and_banks_at_a_rate_divisor():
    """rate_divisor = 2: the design at 60 Hz, JSBSim stepped twice per sample (the hold still at
    every JSBSim step); the beta bias is still found."""
    sc = load_scenario(SC / "b747_beta_bias.toml").with_overrides(
        {"simulation.rate_divisor": 2, "simulation.dt_s": 1 / 60, "simulation.duration_s": 40.0})
    r = run_scenario(sc, twin=False)
    s = r.summary
    assert s["dt_s"] == pytest.approx(1 / 60)
    assert len(r.timeseries) == 2400
    assert s["isolated"] == "beta" and s["diverged_reason"] is None
    assert 30.0 < s["isolated_time_s"] < 31.5


@pytest.mark.parametrize("name", ["b747_aileron_stuck", "paper_sensor_fault"])
def test_a_campaigns_run_without_tables_has_the_same_summary(name):
    """A campaign keeps a run's summary only (``frames=False``: no time-series tables); the
    summary, the deviation from the fault-free twin included, is the one with the tables."""
    import json

    sc = load_scenario(SC / f"{name}.toml")
    if sc.mode == "jsbsim":
        sc = sc.with_overrides({"simulation.duration_s": 40.0})
    full = run_scenario(sc, twin=True)
    bare = run_scenario(sc, twin=True, frames=False)
    assert bare.timeseries is None and bare.twin is None and bare.unaccommodated is None
    assert full.timeseries is not None and full.twin is not None
    dev = full.summary["deviation_from_fault_free_last_20pct"]
    assert dev and any(v > 0 for v in dev.values())  # the fault moved the run off its twin
    assert json.dumps(bare.summary, sort_keys=True, default=str) == json.dumps(
        full.summary, sort_keys=True, default=str)
