"""The sensor-pair comparison as a detector, voted by in-line tests and analytical redundancy
(issue 13).

``[accommodation] sensor_pair_detection``: a primary/redundant pair whose smoothed disagreement
exceeds its threshold is a detection; which of the two failed is voted first by in-line tests
of each reading against its own past (a freeze, a step off its trend), then by the output's
estimate from the sensor bank's observer that does not use that output
(:func:`ftfc.fdi.residuals.output_estimates`). Defining properties: the estimate is the output
itself when the observer's state estimate is exact, and no reading of its own sensor enters
it; the in-line tests name the reading that stepped or froze once the vote has lasted
``pair_vote_s`` and leave a drift alone; the vote blames the reading outside the estimate's
error band while the other is inside, and waits otherwise; its two outcomes reconfigure as
they say. On the real JSBSim B747 in light turbulence: a 0.3 deg/s roll-rate bias, which the
residuals miss, is detected and isolated within 1 s, and the same bias of the redundant
yaw-rate gyro is named as the redundant's; a 2 deg side-slip bias of the primary or of the
redundant vane is detected and the vote names the faulty vane within 1 s (the primary switched
out, or kept); the fault-free run raises nothing.
"""

from pathlib import Path

import numpy as np
import pytest

from ftfc.core.errors import ScenarioError
from ftfc.experiment.build import build_design
from ftfc.experiment.runner import run_scenario
from ftfc.experiment.scenarios import load_scenario
from ftfc.fdi.isolation import STEP_MARGIN
from ftfc.fdi.residuals import output_estimates
from ftfc.ftc.accommodation import (SV_ACCOMMODATION_STEP, SV_BLANK_UNTIL, SV_FIRST_DETECTION,
                                    SV_ISOLATED_FAULT, SV_PENDING, initial_state, pair_isolate)

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"


def test_each_outputs_estimate_without_its_own_sensor_is_exact_when_the_observer_is():
    """``y_hat_j = E_j [y; z]`` with every observer at the state that makes its estimate exact
    (``z = x - H S y``, eq. 12) is ``C_j x`` for any state; column j of the ``y`` part is zero."""
    design, _ = build_design(load_scenario(SC / "b747_nominal.toml").without_faults())
    obs = design.sensor_bank.observers + design.actuator_bank.observers
    C = design.model.C
    p, n = C.shape
    E, has = output_estimates(C, obs, design.model.output_names)
    assert has.tolist() == [1.0] * p  # every output has a sensor-bank observer without it
    rng = np.random.default_rng(3)
    eye = np.eye(p)
    for _ in range(5):
        x = rng.standard_normal(n)
        y = C @ x
        z = np.concatenate([x - o.observer.H @ eye[list(o.outputs)] @ y for o in obs])
        assert np.allclose(E @ np.concatenate([y, z]), y, atol=1e-9)
    for j in range(p):
        assert E[j, j] == 0.0  # its own sensor does not enter
        nonzero = np.flatnonzero(E[j, p:])
        k = [i for i, o in enumerate(obs) if o.name == f"sensor:{design.model.output_names[j]}"][0]
        assert nonzero.min() >= k * n and nonzero.max() < (k + 1) * n  # that observer's state only


def _voting_run(vote_s=0.2):
    """The B747 design's packed run, pair detection on, and a setter of one sample's readings
    (observers' state and readings in use at zero: every estimate is 0)."""
    from ftfc.loop import layout, step

    sc = load_scenario(SC / "b747_nominal.toml").without_faults().with_overrides(
        {"accommodation.sensor_pair_detection": True, "accommodation.pair_vote_s": vote_s})
    design, _ = build_design(sc)
    p = design.model.n_outputs
    spec = layout.StepSpec(100, np.zeros(p), np.zeros(design.model.n_inputs), layout.RunLimits())
    b, ip = layout.pack(design, spec)
    f = lambda name: layout.field(b, ip, name)  # noqa: E731
    f("s_thr")[:] = 0.01
    f("est_ms")[:] = 0.1 ** 2  # the estimate's fault-free RMS error: 0.1, its band 0.3

    def sample(k, yp, yr, agree=False, live=True):
        if live:  # live sensors never read exactly the same twice (else: frozen, to the vote)
            yp, yr = yp + 1e-9 * (k % 3 - 1), yr + 1e-9 * (k % 2 - 0.5)
        f("y_p")[0], f("y_r")[0] = yp, yr
        f("smism")[0] = 0.0 if agree else abs(yp - yr)
        step.pair_vote(k, b, ip, False, p)
        m = f("misc")
        return int(m[layout.M_PAIR]), m[layout.M_PAIR_PRIMARY], int(m[layout.M_PAIR_NEW])

    return design, sample, int(ip[layout.I_PAIR_N])


def test_the_vote_blames_the_reading_outside_the_estimates_band_and_waits_otherwise():
    for yp, yr, blamed in ((1.0, 0.05, 1.0), (0.05, 1.0, 0.0)):
        _, sample, n = _voting_run()
        assert sample(0, yp, yr) == (-1, 1.0, 0)  # the disagreement's first sample: a detection
        for k in range(1, n - 1):
            assert sample(k, yp, yr)[:1] == (-1,)  # no vote before pair_vote_s
        pair, primary, new = sample(n - 1, yp, yr)
        assert (pair, primary, new) == (0, blamed, -1)
    # both readings inside the band (a fault smaller than the estimate's error) or both outside
    # (the estimate is off): detected, never isolated
    for yp, yr in ((0.2, -0.05), (1.0, 2.0)):
        _, sample, n = _voting_run()
        assert all(sample(k, yp, yr)[0] == -1 for k in range(3 * n))
    # a pair that agrees again starts afresh: its next disagreement is a new detection and a
    # new vote of its own length
    _, sample, n = _voting_run()
    for k in range(n - 2):
        sample(k, 1.0, 0.0)
    sample(n - 2, 0.0, 0.0, agree=True)
    assert sample(n - 1, 1.0, 0.0)[2] == 0
    assert all(sample(n + k, 1.0, 0.0)[0] == -1 for k in range(n - 2))
    assert sample(2 * n - 2, 1.0, 0.0)[0] == 0


def test_the_in_line_tests_name_a_reading_that_stepped_or_froze_and_leave_a_drift_alone():
    """Both readings follow the same smooth motion with their own noise (sd 1e-3). A step of one
    reading by 0.02 (20 sd, as a 0.3 deg/s bias on a 0.015 deg/s gyro), the disagreement found 6
    samples later: named once the vote has lasted ``pair_vote_s``, primary or redundant alike.
    A reading that freezes (holds its value exactly) while the aircraft starts to move (a slope
    of 4 sd a sample from the onset: the healthy reading leaves its trend, so the step test
    alone would blame it), the smoothed comparison still below its threshold: the freeze is a
    detection by itself once it has lasted ``pair_vote_s``, and names the frozen one at once.
    A drift (2e-4 a sample: neither a step nor a freeze) is named by neither test; the
    estimates here are both inside the band, so the vote waits."""
    rng = np.random.default_rng(11)

    def fly(which, kind):
        _, sample, n = _voting_run()
        k0, delay = 480, 6  # the in-line tests' variances learnt by 2 s
        out, held = [], 0.0
        for k in range(k0 + 3 * n):
            truth = 0.05 * np.sin(2 * np.pi * 0.3 * k / 120.0)
            if kind == "freeze" and k >= k0:
                truth += 4e-3 * (k - k0)
            yp, yr = truth + 1e-3 * rng.standard_normal(), truth + 1e-3 * rng.standard_normal()
            f = 0.0 if k < k0 else (0.02 if kind == "step" else 2e-4 * (k - k0))
            yp, yr = (yp + f, yr) if which == "primary" else (yp, yr + f)
            agree = k < k0 + delay
            if kind == "freeze":
                held = (yp if which == "primary" else yr) if k <= k0 else held
                yp, yr = (held, yr) if which == "primary" else (yp, held)
                agree = True
            out.append(sample(k, yp, yr, agree=agree, live=False))
        return out, k0, delay, n

    for which, blamed in (("primary", 1.0), ("redundant", 0.0)):
        votes, k0, delay, n = fly(which, "step")
        assert all(v == (-1, 1.0, -1) for v in votes[:k0 + delay])
        assert votes[k0 + delay] == (-1, 1.0, 0)  # the disagreement's first sample: a detection
        assert all(v[0] == -1 for v in votes[k0 + delay + 1:k0 + delay + n - 1])
        assert votes[k0 + delay + n - 1] == (0, blamed, -1)  # named after pair_vote_s
        votes, k0, _, n = fly(which, "freeze")
        assert all(v == (-1, 1.0, -1) for v in votes[:k0 + n])
        assert votes[k0 + n] == (0, blamed, 0)  # unchanged over pair_vote_s: detected, named
        votes, _, _, _ = fly(which, "drift")
        assert all(v[0] == -1 for v in votes) and any(v[2] == 0 for v in votes)  # detected only


def test_the_vote_switches_a_failed_primary_out_and_keeps_it_when_the_redundant_failed():
    for primary_failed in (True, False):
        sv, handled, switched, count = initial_state(), np.zeros(6), np.zeros(4), np.ones(6)
        assert pair_isolate(100, 2, primary_failed, 60, True, sv, handled, switched, count) == 2
        assert sv[SV_FIRST_DETECTION] == 100 and sv[SV_ISOLATED_FAULT] == 2
        assert handled.tolist() == [0, 0, 1, 0, 0, 0]  # never compared again
        if primary_failed:
            assert switched.tolist() == [0, 0, 1, 0]
            assert sv[SV_ACCOMMODATION_STEP] == 101 and sv[SV_PENDING] == 1.0
            assert sv[SV_BLANK_UNTIL] == 161 and not count.any()
        else:  # the primary in use is the healthy one: nothing to reconfigure
            assert not switched.any() and sv[SV_ACCOMMODATION_STEP] == -1.0
            assert sv[SV_PENDING] == 0.0 and count.all()
    # accommodation off: isolated, never switched
    sv, handled, switched = initial_state(), np.zeros(6), np.zeros(4)
    pair_isolate(5, 1, True, 60, False, sv, handled, switched, np.zeros(6))
    assert handled[1] == 1.0 and not switched.any()


def test_pair_detection_needs_the_comparison_and_says_so():
    sc = load_scenario(SC / "b747_nominal.toml").with_overrides(
        {"accommodation.sensor_pair_detection": True, "accommodation.sensor_monitor_sigma": 0.0})
    with pytest.raises(ScenarioError, match="sensor_pair_detection needs the sensor-pair comparison"):
        build_design(sc)


def test_the_pair_detects_what_the_residuals_miss_and_isolates_only_what_its_vote_can_tell():
    # 20,000 ft / 300 KCAS, light turbulence, sensor noise, the doublet, faults at 12 s on the
    # primary sensor. A 0.3 deg/s roll-rate gyro bias (noise 0.03 deg/s): the residuals miss it
    # (measured in scenarios/campaigns/slow_faults.toml: none of 5 runs), the pair detects it
    # and the step test names the primary within 1 s (the roll-rate estimate without the gyro
    # errs by about a third of it: the estimate alone could not tell); the same on the
    # redundant yaw-rate gyro names the redundant one. A side-slip vane bias: detected, voted
    # against the primary, switched out, within 1 s.
    def fly(component, magnitude_deg, pair, segment=1):
        sc = load_scenario(SC / "b747_turbulence.toml").with_overrides(
            {"simulation.duration_s": 20.0, "accommodation.sensor_pair_detection": pair,
             "faults": [{"target": "sensor", "component": component, "kind": "bias",
                         "magnitude_deg": magnitude_deg, "onset_s": 12.0,
                         "segment": segment}]})
        return sc, run_scenario(sc, twin=False).summary

    _, off = fly("p", 0.3, False)
    assert off["first_detection_step"] is None and not off["false_alarm"]
    sc, s = fly("p", 0.3, True)
    assert not s["diverged"] and not s["false_alarm"]
    assert 0.0 <= s["detected_time_s"] - 12.0 <= s["isolated_time_s"] - 12.0 < 1.0
    assert s["isolated"] == "p" and s["isolation_correct"] and s["sensor_pair_vote"] == "primary"
    step = s["sensor_pair_step"]  # the step test's statistic: it named the gyro that stepped
    assert step["at_first_disagreement"]["p"] >= STEP_MARGIN == step["margin"]
    assert max(step["peak_before_onset"].values()) < STEP_MARGIN
    _, s = fly("r", 0.3, True, segment=2)
    assert not s["diverged"] and not s["false_alarm"]
    assert s["isolated"] == "r (redundant)" and s["isolation_correct"]
    assert s["sensor_pair_vote"] == "redundant" and 0.0 <= s["isolated_time_s"] - 12.0 < 1.0
    _, s = fly("beta", 2.0, True)
    assert not s["diverged"] and not s["false_alarm"]
    assert s["isolated_fault"] == "sensor:beta" and s["isolation_correct"]
    assert s["sensor_pair_vote"] == "primary"
    assert 0.0 <= s["detected_time_s"] - 12.0 <= s["isolated_time_s"] - 12.0 < 1.0
    assert s["accommodated_step"] == s["isolated_step"] + 1  # the primary switched out
    # the same bias on the redundant vane (segment 2): the residuals cannot see it (the primary
    # is in use), the pair detects it and its vote names the redundant vane; nothing switched
    _, s = fly("beta", 2.0, True, segment=2)
    assert not s["diverged"] and not s["false_alarm"]
    assert s["sensor_pair_vote"] == "redundant"
    assert s["isolated"] == "beta (redundant)" and s["isolation_correct"]
    assert 0.0 <= s["isolated_time_s"] - 12.0 < 1.0 and s["accommodated_step"] is None
    free = run_scenario(sc.without_faults(), twin=False).summary
    assert free["first_detection_step"] is None and not free["false_alarm"]
    assert set(free["sensor_pair_step"]["at_first_disagreement"].values()) == {None}
    assert 0.0 < max(free["sensor_pair_step"]["peak_before_onset"].values()) < STEP_MARGIN


def test_a_sensor_faults_segment_names_one_sensor_of_the_pair():
    from ftfc.core.faults import FaultSpec

    assert FaultSpec("sensor", "p", "bias", 1.0, 0.01, 1).redundant
    assert not FaultSpec("sensor", "p", "bias", 1.0, 0.01).redundant
    assert not FaultSpec("actuator", "aileron", "bias", 1.0, 0.01, 1).redundant
    with pytest.raises(ScenarioError, match="which sensor of the pair, 1 .* or 2"):
        FaultSpec("sensor", "p", "bias", 1.0, 0.01, 2)
    sc = load_scenario(SC / "b747_nominal.toml")
    with pytest.raises(ScenarioError, match="redundant air-data sensor is not modelled"):
        sc.with_overrides({"faults": [{"target": "sensor", "component": "kcas", "kind": "bias",
                                       "magnitude": 5.0, "onset_s": 1.0, "segment": 2}]})
