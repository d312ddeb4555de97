"""Evaluation, isolation and accommodation: the compiled functions of the per-sample step.

Each test calls the compiled function itself (the one code path of both plants) on a state it
sets up, so the defining behaviour is checked without flying anything: persistence, the paper's
isolation rules (eq. 22, 27), the directional rule and its monitors, redistribution (section
3.1), no chattering, and the two supervisor defects of issue 12 (a handled fault masked before
the choice; no healthy actuator switched off when no position monitor flags one).
"""

import numpy as np
import pytest

from ftfc.core.actuators import SegmentLayout
from ftfc.core.errors import ScenarioError
from ftfc.core.models import paper_model
from ftfc.core.settings import EvaluationSettings
from ftfc.fdi.banks import actuator_bank, sensor_bank
from ftfc.fdi.evaluation import evaluate
from ftfc.fdi.isolation import RULE_CODES, decide_direction, match_pattern
from ftfc.fdi.signature import fault_signature
from ftfc.ftc.accommodation import (SV_ACCOMMODATION_STEP, SV_FAILED_SEGMENT, SV_ISOLATED_FAULT,
                                    SV_ISOLATION_STEP, SV_N_RECONF, SV_UNACCOMMODATED,
                                    initial_state, redistribute, supervise)


@pytest.fixture(scope="module")
def sig():
    m = paper_model()
    return fault_signature([sensor_bank(m, -10.0)[0], actuator_bank(m, -10.0)[0]])


def _flat(sig):
    return (sig.sensitive.astype(float).ravel(), sig.own_bank.astype(float).ravel(),
            sig.step_peak.ravel())


class Sup:
    """One run's supervisor state and its compiled step, as the per-sample step holds them."""

    def __init__(self, sig, rule="bankwise", window=0, iso_persistence=1, settle=50,
                 enabled=True, monitor_threshold=0.0035, sensor_threshold=None, n_per=2):
        self.sig = sig
        self.sens, self.own, self.peak = _flat(sig)
        self.layout = SegmentLayout.uniform(("aileron", "rudder"), n_per)
        self.ch_of = self.layout.channel_of.astype(np.int64)
        n_r, n_f, S = len(sig.residuals), len(sig.faults), self.layout.n_segments
        self.thr = np.ones(n_r)
        self.sv = initial_state()
        self.union, self.wmax = np.zeros(n_r), np.zeros(n_r)
        self.handled = np.zeros(n_f)
        self.gains = self.layout.default_gains()
        self.switched = np.zeros(4)
        self.mismatch, self.sensor_mismatch = np.zeros(S), np.zeros(4)
        self.count, self.cos = np.zeros(n_r), np.zeros(n_f)
        self.rule, self.window, self.iso_p, self.settle = RULE_CODES[rule], window, iso_persistence, settle
        self.enabled, self.mon = enabled, monitor_threshold
        self.use_smon = sensor_threshold is not None
        self.s_thr = np.zeros(4) if sensor_threshold is None else np.asarray(sensor_threshold, float)

    def step(self, k, fired, norms=None):
        fired = np.asarray(fired, dtype=float)
        norms = fired * 2.0 if norms is None else np.asarray(norms, dtype=float)
        code = int(sum(1 << i for i in range(fired.size) if fired[i]))
        return supervise(k, fired, code, norms, self.thr, self.sens, self.own, self.peak, 4,
                         self.ch_of, self.rule, self.window, self.iso_p, self.settle,
                         self.enabled, self.mon, self.use_smon, self.s_thr, self.sv, self.union,
                         self.wmax, self.handled, self.gains, self.switched, self.mismatch,
                         self.sensor_mismatch, self.count, self.cos)


def test_persistence_counts_consecutive_samples():
    b = np.zeros(4 * 6)  # norms, thresholds, counts, fired (6 each)
    b[6:12] = 1.0
    fired = []
    for v in [2, 2, 0, 2, 2, 2, 2]:
        b[0:6] = v
        fired.append(evaluate(b, 0, 6, 12, 18, 6, 3) != 0)
    assert fired == [False, False, False, False, False, True, True]
    assert evaluate(b, 0, 6, 12, 18, 6, 1) == 0b111111  # the fired pattern's bits


def test_bankwise_rule_reads_each_bank_against_its_own_rows(sig):
    # The paper's actuator case: the actuator bank shows eq. (27) for the aileron while the sensor
    # residuals stay below their (larger) threshold. Strict matching finds nothing; bankwise
    # finds the aileron.
    sens, own, _ = _flat(sig)
    none = np.zeros(6)
    pattern = np.array([0, 0, 0, 0, 0, 1.0])
    assert match_pattern(pattern, sens, own, True, none) == -1
    assert sig.faults[match_pattern(pattern, sens, own, False, none)] == "actuator:aileron"
    # a residual insensitive to the fault fired: not that fault; a quiet pattern names nothing
    assert match_pattern(np.ones(6), sens, own, False, none) == -1
    assert match_pattern(np.zeros(6), sens, own, False, none) == -1


def test_directional_rule_picks_the_aligned_fault(sig):
    sens, _, peak = _flat(sig)
    thr, cos, none = np.ones(6), np.zeros(6), np.zeros(6)
    ch_of = np.array([0, 0, 1, 1])
    healthy = np.zeros(4)  # no actuator monitor flags: the sensor hypotheses compete

    def decide(ratio):
        return decide_direction(ratio, peak, thr, sens, 4, ch_of, healthy, 0.5, np.zeros(4),
                                np.zeros(4), False, none, cos)

    f = sig.faults.index("sensor:r")
    assert decide(3.0 * sig.step_peak[f]) == f
    # a direction half-way between two faults is not isolated
    g = sig.faults.index("sensor:beta")
    mixed = (sig.step_peak[f] / np.linalg.norm(sig.step_peak[f])
             + sig.step_peak[g] / np.linalg.norm(sig.step_peak[g])) * 0.4
    assert decide(mixed) == -1


@pytest.mark.parametrize("n, failed, expected", [
    (2, 0, [0.0, 1.0]), (3, 1, [0.5, 0.0, 0.5]), (4, 3, [1 / 3, 1 / 3, 1 / 3, 0.0]),
])
def test_redistribution_is_one_over_n_minus_one(n, failed, expected):
    # Section 3.1: a_k = 1/n healthy; a_j = 0 and the others 1/(n-1) after a fault of j.
    lay = SegmentLayout.uniform(("aileron", "rudder"), n)
    g = lay.default_gains()
    np.testing.assert_allclose(g[:n], 1.0 / n)
    redistribute(g, lay.channel_of, failed)
    np.testing.assert_allclose(g[:n], expected)
    np.testing.assert_allclose(g[n:], 1.0 / n)  # the other channel is untouched


def test_second_failure_in_a_channel_goes_to_one_over_n_minus_two():
    lay = SegmentLayout.uniform(("aileron", "rudder"), 3)
    g = lay.default_gains()
    redistribute(g, lay.channel_of, 0)
    redistribute(g, lay.channel_of, 2)
    np.testing.assert_allclose(g[:3], [0.0, 1.0, 0.0])


def test_supervisor_switches_once_and_does_not_chatter(sig):
    sup = Sup(sig, settle=5)
    beta = [0, 1, 1, 1, 1, 1]
    assert sup.step(0, beta) == 0 and sup.switched[0] == 1.0
    assert sup.sv[SV_ACCOMMODATION_STEP] == 1 and sup.sv[SV_ISOLATION_STEP] == 0
    # during the settling time nothing counts; afterwards the same pattern changes nothing
    for k in range(1, 30):
        sup.step(k, beta if k % 2 else [0] * 6)
    assert sup.sv[SV_N_RECONF] == 1 and sup.switched.tolist() == [1, 0, 0, 0]


def test_supervisor_names_the_actuator_by_position_monitoring(sig):
    sup = Sup(sig)
    sup.mismatch[:] = [0.0, 0.1, 0.0, 0.0]  # segment 2 of the aileron misbehaves
    sup.step(0, [1, 1, 1, 1, 0, 1])
    assert sup.sv[SV_FAILED_SEGMENT] == 1
    np.testing.assert_allclose(sup.gains, [1.0, 0.0, 0.5, 0.5])


def test_no_healthy_actuator_is_switched_off_without_a_flag(sig):
    # Issue 12, defect 5: the aileron channel isolated while no position monitor exceeds its
    # threshold (a false isolation, or an actuator fault the monitor cannot see): no actuator is
    # declared failed, nothing is redistributed, the run says so. Before the fix the arg-max
    # of the (sub-threshold) mismatches switched a healthy actuator off.
    sup = Sup(sig)
    sup.mismatch[:] = [0.001, 0.002, 0.0, 0.0]  # below the 0.0035 rad monitor threshold
    assert sup.step(0, [1, 1, 1, 1, 0, 1]) == 4  # the aileron channel is isolated
    assert sup.sv[SV_FAILED_SEGMENT] == -1 and sup.sv[SV_UNACCOMMODATED] == 4
    np.testing.assert_allclose(sup.gains, [0.5, 0.5, 0.5, 0.5])
    assert sup.sv[SV_ACCOMMODATION_STEP] == -1


def test_a_handled_fault_no_longer_wins_the_choice(sig):
    # Issue 12, defect 5: after the beta sensor was isolated and switched its pair still
    # disagrees and its direction may still win; a second fault (roll-rate sensor) must be
    # isolated all the same. Directional rule with the sensor comparison on, window 2 samples.
    sup = Sup(sig, rule="directional", window=2, settle=0, sensor_threshold=[0.01] * 4)
    f_beta, f_p = sig.faults.index("sensor:beta"), sig.faults.index("sensor:p")
    beta_dir = 3.0 * sig.step_peak[f_beta] / np.max(sig.step_peak[f_beta])
    sup.sensor_mismatch[:] = [0.05, 0.0, 0.0, 0.0]
    for k in range(3):
        sup.step(k, beta_dir >= 1.0, beta_dir)
    assert sup.sv[SV_ISOLATED_FAULT] == f_beta and sup.switched[0] == 1.0
    # now the p sensor also disagrees and the residuals point half-way between beta's and p's
    # directions (neither one's blind residual fires: both hypotheses stay allowed, a tie).
    # beta is handled, so p, the only candidate left, is taken; before the fix beta stayed a
    # candidate, the tie isolated nothing and the p fault was dropped.
    sup.sensor_mismatch[:] = [0.05, 0.05, 0.0, 0.0]
    b, p = sig.step_peak[f_beta], sig.step_peak[f_p]
    mixed = b / np.linalg.norm(b) + p / np.linalg.norm(p)
    mixed *= 1.8 / mixed.max()
    assert mixed[f_beta] < 1.0 and mixed[f_p] < 1.0  # the two blind residuals stay quiet
    new = [sup.step(k, mixed >= 1.0, mixed) for k in range(3, 8)]
    assert f_p in new and sup.switched[1] == 1.0 and sup.sv[SV_N_RECONF] == 2


def test_disabled_accommodation_isolates_without_reconfiguring(sig):
    sup = Sup(sig, enabled=False)
    sup.step(0, [0, 1, 1, 1, 1, 1])
    assert sup.sv[SV_ISOLATED_FAULT] == 0 and sup.sv[SV_ACCOMMODATION_STEP] == -1
    assert not sup.switched.any()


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
    f = sig.faults.index("actuator:aileron")
    norms = 3.0 * sig.step_peak[f] / np.max(sig.step_peak[f])
    for flagged, expected in ((True, f), (False, sig.faults.index("sensor:p"))):
        sup = Sup(sig, rule="directional", window=2)
        sup.mismatch[:] = [0.01 if flagged else 0.0, 0.0, 0.0, 0.0]
        for k in range(4):
            sup.step(k, norms >= 1.0, norms)
        assert sup.sv[SV_ISOLATED_FAULT] == expected


def test_directional_rule_with_the_sensor_comparison(sig):
    # Norms along the aileron's direction, actuators healthy: without the sensor comparison the
    # roll-rate sensor is taken (see above); with it, only while the p pair disagrees, and if no
    # pair disagrees nothing is isolated.
    f = sig.faults.index("actuator:aileron")
    p_idx = sig.faults.index("sensor:p")
    norms = 3.0 * sig.step_peak[f] / np.max(sig.step_peak[f])
    for p_disagrees, expected in ((False, -1), (True, p_idx)):
        sup = Sup(sig, rule="directional", window=2, sensor_threshold=[0.01] * 4)
        sup.sensor_mismatch[:] = [0.0, 0.05 if p_disagrees else 0.005, 0.0, 0.0]
        for k in range(4):
            sup.step(k, norms >= 1.0, norms)
        assert sup.sv[SV_ISOLATED_FAULT] == expected
        assert sup.switched.tolist() == [0, float(p_disagrees), 0, 0]


def test_sensor_comparison_threshold_follows_the_noise():
    from pathlib import Path

    from ftfc.experiment.build import _sensor_monitor_threshold, build_model
    from ftfc.experiment.scenarios import load_scenario
    from ftfc.experiment.schema import DEG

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
