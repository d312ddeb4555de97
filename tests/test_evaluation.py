"""Evaluation: thresholds, persistence, filter, isolation rules; accommodation logic."""

import numpy as np
import pytest

from ftfc.core.settings import AccommodationSettings, EvaluationSettings
from ftfc.ftc.accommodation import Supervisor, redistribute
from ftfc.core.actuators import SegmentLayout
from ftfc.fdi.banks import actuator_bank, sensor_bank
from ftfc.fdi.signature import fault_signature
from ftfc.core.errors import ScenarioError
from ftfc.fdi.evaluation import ResidualEvaluator, ResidualFilter
from ftfc.core.models import paper_model


@pytest.fixture(scope="module")
def sig():
    m = paper_model()
    return fault_signature([sensor_bank(m, -10.0)[0], actuator_bank(m, -10.0)[0]])


def _settings(sig, **kw):
    return EvaluationSettings({n: 1.0 for n in sig.residuals}, **kw)


def test_persistence_counts_consecutive_samples(sig):
    ev = ResidualEvaluator(_settings(sig, persistence=3), sig, 0.01)
    seq = [2, 2, 0, 2, 2, 2, 2]
    fired = [bool(ev.step(np.full((1, 6), v, dtype=float))[0, 0]) for v in seq]
    assert fired == [False, False, False, False, False, True, True]


def test_filter_is_exact_first_order():
    f = ResidualFilter(0.1, 0.01, (1, 1))
    f.step(np.zeros((1, 1)))
    out = [float(f.step(np.ones((1, 1)))[0, 0]) for _ in range(10)]
    alpha = 1 - np.exp(-0.1)
    np.testing.assert_allclose(out, [1 - (1 - alpha) ** k for k in range(1, 11)], rtol=1e-12)


def test_bankwise_rule_reads_each_bank_against_its_own_rows(sig):
    # The paper's actuator case: the actuator bank shows eq. (27) for the aileron while the sensor
    # residuals stay below their (larger) threshold. Strict matching finds nothing; bankwise
    # finds the aileron.
    pattern = np.array([[0, 0, 0, 0, 0, 1]], dtype=bool)
    assert sig.match(pattern, "strict")[0] == -1
    assert sig.faults[sig.match(pattern, "bankwise")[0]] == "actuator:aileron"
    # a residual insensitive to the fault fired: not that fault
    assert sig.match(np.array([[1, 1, 1, 1, 1, 1]], dtype=bool), "bankwise")[0] == -1


def test_directional_rule_picks_the_aligned_fault(sig):
    thr = np.ones(6)
    f = sig.faults.index("sensor:r")
    ratio = 3.0 * sig.step_peak[f][None, :]
    assert sig.match_direction(ratio, thr)[0] == f
    # a direction half-way between two faults is not isolated
    g = sig.faults.index("sensor:p")
    mixed = (sig.step_peak[f] / np.linalg.norm(sig.step_peak[f])
             + sig.step_peak[g] / np.linalg.norm(sig.step_peak[g]))[None, :] * 0.4
    assert sig.match_direction(mixed, thr)[0] == -1


@pytest.mark.parametrize("n, failed, expected", [
    (2, 0, [0.0, 1.0]), (3, 1, [0.5, 0.0, 0.5]), (4, 3, [1 / 3, 1 / 3, 1 / 3, 0.0]),
])
def test_redistribution_is_one_over_n_minus_one(n, failed, expected):
    # Section 3.1: a_k = 1/n healthy; a_j = 0 and the others 1/(n-1) after a fault of j.
    lay = SegmentLayout.uniform(("aileron", "rudder"), n)
    g = lay.default_gains()
    np.testing.assert_allclose(g[:n], 1.0 / n)
    redistribute(g, lay, failed)
    np.testing.assert_allclose(g[:n], expected)
    np.testing.assert_allclose(g[n:], 1.0 / n)  # the other channel is untouched


def test_second_failure_in_a_channel_goes_to_one_over_n_minus_two():
    lay = SegmentLayout.uniform(("aileron", "rudder"), 3)
    g = lay.default_gains()
    redistribute(g, lay, 0)
    redistribute(g, lay, 2)
    np.testing.assert_allclose(g[:3], [0.0, 1.0, 0.0])


def test_supervisor_switches_once_and_does_not_chatter(sig):
    ev = ResidualEvaluator(_settings(sig), sig, 0.01)
    lay = SegmentLayout.uniform(("aileron", "rudder"), 2)
    sup = Supervisor(sig, ev, lay, AccommodationSettings(settle_s=0.05), 0.01)
    beta = np.array([[0, 1, 1, 1, 1, 1]], dtype=bool)
    quiet = np.zeros((1, 6), dtype=bool)
    iso = sup.step(0, beta)
    assert iso.tolist() == [0] and sup.sensor_switched[0, 0]
    assert sup.accommodation_step[0] == 1 and sup.isolation_step[0] == 0
    # during the settling time nothing counts; afterwards the same pattern again changes nothing
    for k in range(1, 30):
        sup.step(k, beta if k % 2 else quiet)
    assert sup.n_reconfigurations[0] == 1 and sup.sensor_switched[0].tolist() == [True, False, False, False]


def test_supervisor_names_the_actuator_by_position_monitoring(sig):
    ev = ResidualEvaluator(_settings(sig), sig, 0.01)
    lay = SegmentLayout.uniform(("aileron", "rudder"), 2)
    sup = Supervisor(sig, ev, lay, AccommodationSettings(monitor_tau_s=0.0), 0.01)
    expected = np.array([[0.1, 0.1, 0.0, 0.0]])
    sup.monitor(expected, np.array([[0.1, 0.0, 0.0, 0.0]]))  # segment 2 of the aileron is at 0
    sup.step(0, np.array([[1, 1, 1, 1, 0, 1]], dtype=bool))
    assert sup.failed_segment[0] == 1
    np.testing.assert_allclose(sup.gains[0], [1.0, 0.0, 0.5, 0.5])


def test_disabled_accommodation_isolates_without_reconfiguring(sig):
    ev = ResidualEvaluator(_settings(sig), sig, 0.01)
    lay = SegmentLayout.uniform(("aileron", "rudder"), 2)
    sup = Supervisor(sig, ev, lay, AccommodationSettings(enabled=False), 0.01)
    sup.step(0, np.array([[0, 1, 1, 1, 1, 1]], dtype=bool))
    assert sup.isolated_fault[0] == 0 and sup.accommodation_step[0] == -1
    assert not sup.sensor_switched.any()


@pytest.mark.parametrize("kw, words", [
    ({"persistence": 0}, "persistence"), ({"filter_tau_s": -1.0}, "filter_tau_s"),
    ({"isolation_rule": "vote"}, "isolation_rule"),
    ({"isolation_rule": "directional"}, "isolation_window_s"),
])
def test_bad_settings(kw, words):
    with pytest.raises(ScenarioError, match=words):
        EvaluationSettings({"a": 1.0}, **kw)


def test_missing_threshold_is_named(sig):
    with pytest.raises(ScenarioError, match="sensor:phi"):
        EvaluationSettings({n: 1.0 for n in sig.residuals if n != "sensor:phi"}).vector(sig.residuals)


def test_directional_rule_needs_the_monitor_to_confirm_an_actuator(sig):
    # Norms pointing exactly along the aileron's expected direction: isolated as the aileron
    # only if the aileron position monitor flags an actuator; with healthy-looking actuators the
    # actuator hypothesis is out (a sensor fault leaves the actuators healthy) and the best
    # remaining one, the roll-rate sensor (cosine 0.97 on the paper's design), is taken.
    lay = SegmentLayout.uniform(("aileron", "rudder"), 2)
    f = sig.faults.index("actuator:aileron")
    norms = (3.0 * sig.step_peak[f] / np.max(sig.step_peak[f]))[None, :]
    fired = norms >= 1.0
    for flagged, expected in ((True, f), (False, sig.faults.index("sensor:p"))):
        ev = ResidualEvaluator(_settings(sig, isolation_rule="directional", isolation_window_s=0.02),
                               sig, 0.01)
        sup = Supervisor(sig, ev, lay, AccommodationSettings(monitor_tau_s=0.0), 0.01)
        mismatch = np.array([[0.01 if flagged else 0.0, 0.0, 0.0, 0.0]])
        sup.monitor(np.zeros((1, 4)), mismatch)
        for k in range(4):
            sup.step(k, fired, norms)
        assert sup.isolated_fault[0] == expected


def test_directional_rule_with_the_sensor_comparison(sig):
    # Norms along the aileron's direction, actuators healthy: without the sensor comparison the
    # roll-rate sensor is taken (see above); with it, only while the p pair disagrees, and if no
    # pair disagrees nothing is isolated.
    lay = SegmentLayout.uniform(("aileron", "rudder"), 2)
    f = sig.faults.index("actuator:aileron")
    p_idx = sig.faults.index("sensor:p")
    norms = (3.0 * sig.step_peak[f] / np.max(sig.step_peak[f]))[None, :]
    fired = norms >= 1.0
    for p_disagrees, expected in ((False, -1), (True, p_idx)):
        ev = ResidualEvaluator(_settings(sig, isolation_rule="directional", isolation_window_s=0.02),
                               sig, 0.01)
        acc = AccommodationSettings(monitor_tau_s=0.0, sensor_monitor_threshold=(0.01,) * 4)
        sup = Supervisor(sig, ev, lay, acc, 0.01)
        primary = np.array([[0.0, 0.05 if p_disagrees else 0.005, 0.0, 0.0]])
        sup.monitor_sensors(primary, np.zeros((1, 4)))
        for k in range(4):
            sup.step(k, fired, norms)
        assert sup.isolated_fault[0] == expected
        assert sup.sensor_switched[0].tolist() == [False, p_disagrees, False, False]


def test_sensor_comparison_threshold_follows_the_noise():
    from pathlib import Path

    from ftfc.experiment.runner import _sensor_monitor_threshold, build_model
    from ftfc.experiment.scenarios import DEG, load_scenario

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "scenarios/paper_sensor_fault.toml")
    assert _sensor_monitor_threshold(sc, build_model(sc)) is None  # off in the paper's cases
    sc = sc.with_overrides({"accommodation.sensor_monitor_sigma": 4.0,
                            "sensors.noise_std_deg": {"beta": 0.1, "p": 0.03}})
    thr = _sensor_monitor_threshold(sc, build_model(sc))
    np.testing.assert_allclose(thr, [0.4 * DEG, 0.12 * DEG, 0.0, 0.0])
    with pytest.raises(ScenarioError, match="sensor_monitor_sigma"):
        _sensor_monitor_threshold(sc.with_overrides({"accommodation.sensor_monitor_sigma": -1.0}),
                                  build_model(sc))
