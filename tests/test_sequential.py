"""Adaptive thresholds and the CUSUM beside the instantaneous test (issue 13, items 2 and 3).

The defining properties on the compiled functions of the step (:mod:`ftfc.fdi.evaluation`):
the CUSUM stays at zero on zero input and below its reference level, fires on a held level
``x`` after exactly ``ceil(h / (dt (x - c)))`` samples (Page's recursion), restarts at zero,
is later the higher the reference (drift) level; the adaptive threshold never falls below the
calibrated one and settles at ``k`` times the RMS of a held level. Then one linear run of the
paper's model through the whole step: a step bias below the instantaneous threshold, seen by
the CUSUM at the sample its recursion on the recorded norms predicts.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FaultSpec
from ftfc.core.settings import EvaluationSettings
from ftfc.experiment.build import build_design
from ftfc.experiment.scenarios import load_scenario
from ftfc.fdi.evaluation import accumulate, evaluate
from ftfc.loop.batch import simulate_linear
from ftfc.loop.outcome import RunSpec

ROOT = Path(__file__).resolve().parents[1]
N_RES = 3
# flat layout of the test's state: norms, thresholds, effective thresholds, mean squares,
# CUSUM, CUSUM peaks, levels, counts, fired (N_RES each)
O_NORM, O_THR, O_EFF, O_MS, O_G, O_GP, O_H, O_CNT, O_FIRED = (N_RES * i for i in range(9))


def _state(thr=1.0, h=0.1):
    b = np.zeros(9 * N_RES)
    b[O_THR:O_THR + N_RES] = thr
    b[O_H:O_H + N_RES] = h
    return b


def _sample(b, norms, *, adaptive=False, a_alpha=0.0, a_k=0.0, cusum=True, c=0.5, dt=0.01,
            restart=False, persistence=1):
    b[O_NORM:O_NORM + N_RES] = norms
    accumulate(b, O_NORM, O_THR, O_EFF, O_MS, O_G, O_GP, N_RES, adaptive, a_alpha, a_k, cusum, c,
               dt, restart, True)
    return evaluate(b, O_NORM, O_EFF, O_CNT, O_FIRED, N_RES, persistence, cusum, O_G, O_H)


def _first_fire(level, c, h, dt=0.01, n=2000):
    b = _state(h=h)
    for k in range(n):
        if _sample(b, [level, 0.0, 0.0], c=c, dt=dt) & 1:
            return k + 1  # samples
    return None


def test_cusum_is_zero_on_zero_input_and_below_its_reference():
    b = _state()
    for _ in range(500):
        assert _sample(b, [0.0, 0.3, 0.49]) == 0
    np.testing.assert_array_equal(b[O_G:O_G + N_RES], 0.0)


@pytest.mark.parametrize("level, c, h", [(0.8, 0.5, 0.1), (0.6, 0.5, 0.0205), (0.95, 0.3, 0.5)])
def test_cusum_fires_on_a_held_level_after_the_expected_samples(level, c, h):
    # below the threshold (level < 1): the instantaneous test never fires; g_k = k dt (x - c)
    dt = 0.01
    expect = math.ceil(h / (dt * (level - c)))  # h chosen off the sample grid
    assert _first_fire(level, c, h, dt) == expect


def test_cusum_reference_is_a_drift_the_sum_forgets():
    # the higher the reference (drift) level, the later a given level fires; at or above the
    # level it never does
    got = [_first_fire(0.8, c, 0.1) for c in (0.2, 0.4, 0.6, 0.8)]
    assert got[0] < got[1] < got[2] and got[3] is None


def test_cusum_restarts_at_zero_and_falls_back_below_the_level():
    b = _state(h=0.1)
    for _ in range(30):
        _sample(b, [0.9, 0.9, 0.9])
    assert b[O_G] == pytest.approx(30 * 0.01 * 0.4)
    assert b[O_GP] == pytest.approx(b[O_G])  # the peak before the onset follows it
    _sample(b, [0.9, 0.9, 0.9], restart=True)
    assert b[O_G] == pytest.approx(0.01 * 0.4)  # restarted, then this sample's increment
    for _ in range(5):
        _sample(b, [0.0, 0.0, 0.0])
    assert b[O_G] == 0.0  # floored at zero: a quiet spell does not store credit
    assert b[O_GP] == pytest.approx(30 * 0.01 * 0.4)


def test_adaptive_threshold_follows_the_rms_and_never_falls_below_the_calibrated_one():
    b = _state(thr=1.0)
    a = 1 - math.exp(-0.01 / 0.5)
    for _ in range(1000):
        _sample(b, [0.5, 0.1, 0.0], adaptive=True, a_alpha=a, a_k=4.0, cusum=False)
    eff = b[O_EFF:O_EFF + N_RES]
    assert eff[0] == pytest.approx(2.0, rel=1e-6)  # 4 x RMS of a held 0.5
    assert eff[1] == 1.0 and eff[2] == 1.0  # 4 x 0.1 < 1: the calibrated threshold
    # a level the fixed threshold fires on is quiet under the raised one
    assert _sample(b, [1.5, 0.0, 0.0], adaptive=True, a_alpha=a, a_k=4.0, cusum=False) == 0


def test_settings_refuse_a_cusum_without_levels():
    with pytest.raises(ScenarioError, match="cusum"):
        EvaluationSettings({"sensor:beta": 1.0}, cusum=True).cusum_vector(["sensor:beta"])
    with pytest.raises(ScenarioError, match="cusum_reference"):
        EvaluationSettings({"sensor:beta": 1.0}, cusum_reference=0.0)


def test_cusum_in_the_step_detects_a_bias_below_the_threshold_where_its_recursion_says():
    # The paper's sensor case, noise-free, a side-slip bias of 0.05 rad at 3 s. Thresholds at
    # 1.0 rad: the instantaneous test cannot fire; the CUSUM (c = 0.01, h = 0.0005 s) does, at
    # the first sample where Page's recursion on the recorded norms reaches h.
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").without_faults()
    c, h = 0.01, 0.0005
    design, _ = build_design(sc.with_overrides({
        "evaluation.thresholds": {"sensor": 1.0, "actuator": 1.0}, "evaluation.cusum": True,
        "evaluation.cusum_reference": c, "evaluation.cusum_h_s": h}))
    fault = FaultSpec("sensor", "beta", "bias", 3.0, 0.05)
    b = simulate_linear(design, [RunSpec(1, fault)], 600)
    norms = b.series["norms"][:, 0, :]
    assert norms.max() < 1.0  # far below the instantaneous threshold
    g = np.zeros(norms.shape[1])
    expect = None
    for k in range(norms.shape[0]):
        g = np.maximum(0.0, (0.0 if k == 0 else g) + design.dt * (norms[k] / 1.0 - c))
        if expect is None and np.any(g >= h):
            expect = k
    assert expect is not None and expect >= 300
    assert b.first_detection_step[0] == expect
