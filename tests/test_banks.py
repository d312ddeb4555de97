"""Observer banks (eq. 20-27) and the fault signature table derived from them."""

import numpy as np
import pytest

from ftfc.core.actuators import SegmentLayout
from ftfc.fdi.banks import actuator_bank, sensor_bank, stack_observers
from ftfc.ftc.closed_loop import design_closed_loop
from ftfc.ftc.lqr import state_feedback
from ftfc.fdi.signature import fault_signature
from ftfc.core.errors import DesignError
from ftfc.core.faults import FaultSpec
from ftfc.core.models import PAPER_K_LQR, PAPER_U, LinearModel, paper_model, zoh
from ftfc.loop.batch import simulate_linear
from ftfc.loop.outcome import RunSpec


def test_sensor_bank_observer_j_ignores_output_j():
    m = paper_model()
    bank, info = sensor_bank(m, -10.0)
    assert bank.residual_names == ("sensor:beta", "sensor:p", "sensor:r", "sensor:phi")
    for j, o in enumerate(bank.observers):
        assert j not in o.outputs and len(o.outputs) == 3
        # eq. (21a, b): output j enters neither the observer update nor the residual
        assert np.all(o.Gy[:, j] == 0) and np.all(o.My[:, j] == 0)
        assert o.known_inputs == (0, 1)


def test_actuator_bank_observer_i_treats_input_i_as_unknown():
    m = paper_model()
    bank, _ = actuator_bank(m, -10.0)
    for i, o in enumerate(bank.observers):
        assert o.known_inputs == tuple(k for k in range(2) if k != i)
        assert np.all(o.Gu[:, i] == 0)  # eq. (26a): input i is not used
        # T b_i = 0: the channel is decoupled (eq. 25)
        np.testing.assert_allclose(o.observer.T @ m.B[:, i], 0, atol=1e-13)


def test_paper_signature_is_the_generalized_observer_scheme():
    m = paper_model()
    sig = fault_signature([sensor_bank(m, -10.0)[0], actuator_bank(m, -10.0)[0]])
    expected = np.ones((6, 6), dtype=bool)
    np.fill_diagonal(expected, False)  # each residual blind to exactly its own component
    np.testing.assert_array_equal(sig.sensitive, expected)
    assert sig.not_isolable_pairs() == []
    # exact-match isolation of each row finds its fault
    from ftfc.fdi.isolation import match_pattern

    none = np.zeros(6)
    for f in range(6):
        assert match_pattern(expected[f].astype(float), sig.sensitive.astype(float).ravel(),
                             sig.own_bank.astype(float).ravel(), True, none) == f


def test_signature_confirmed_by_simulation():
    """Inject each fault in the linear closed loop: a residual moves iff the table says so.

    The banks are designed on the exact ZOH model of the plant (discrete-time UIOs, the same
    procedure), so decoupling holds to round-off along any trajectory; a continuous design
    discretised by ZOH would leave an O(dt) floor that changes with the trajectory.
    """
    dt = 0.001
    m = paper_model()
    md = m.discretise(dt)
    ctrl = state_feedback(md, PAPER_K_LQR, PAPER_U)
    lay = SegmentLayout.uniform(m.input_names, 1)
    design, _ = design_closed_loop(md, ctrl, np.exp(-10.0 * dt), {"sensor": 1e9, "actuator": 1e9},
                                   lay, dt)
    faults = [FaultSpec("sensor", n, "bias", 0.5, 0.05) for n in m.output_names] + [
        FaultSpec("actuator", n, "bias", 0.5, 0.05) for n in m.input_names]
    specs = [RunSpec(0, None)] + [RunSpec(0, f) for f in faults]
    res = simulate_linear(design, specs, 1000, plant=m)
    base = res.series["norms"][:, 0]
    for i, f in enumerate(faults, start=1):
        change = np.max(np.abs(res.series["norms"][:, i] - base), axis=0)
        # "responds": at least 1e-4 of the fault size; "does not": below 1e-9 (round-off of
        # the decoupling over 1000 steps)
        sens = design.signature.sensitive[i - 1]
        assert np.all(change[sens] > 1e-4 * 0.05), (f.name, change)
        assert np.all(change[~sens] < 1e-9), (f.name, change)


def test_stacked_observers_match_each_observer():
    m = paper_model()
    sb, _ = sensor_bank(m, -10.0)
    st = stack_observers(sb.observers, 0.01)
    o = sb.observers[2]
    Ad, Bd = zoh(o.observer.F, np.hstack([o.Gu, o.Gy]), 0.01)
    sl = st.state_slices[2]
    np.testing.assert_allclose(st.Ad[sl, sl], Ad, atol=1e-14)
    np.testing.assert_allclose(st.Bu[sl], Bd[:, :2], atol=1e-14)
    assert st.groups.sum(axis=0).tolist() == [3, 3, 3, 3]


def test_bank_design_error_names_the_observer():
    # A 2-state model where output 2 alone cannot see the unknown input of state 1.
    m = LinearModel(np.array([[-1.0, 0.0], [0.0, -2.0]]), np.eye(2), np.eye(2))
    with pytest.raises(DesignError, match="sensor bank, observer for 'y1'"):
        sensor_bank(m, -5.0, E=np.array([[1.0], [0.0]]))


def test_deadbeat_discrete_banks_have_a_step_peak_for_every_sensitive_fault():
    # Issue 12, defect 4: a discrete design with every pole at z = 0 (deadbeat) made the step
    # count of the signature 10 / (-log 0) = 0 steps, so step_peak was 0 (the feedthrough only)
    # for faults the table marks sensitive, and the directional rule could never isolate them.
    dt = 0.01
    md = paper_model().discretise(dt)
    sb, sinfo = sensor_bank(md, 0.0)     # rank(C) = 3 < 4 copies of z = 0: one is spread
    ab, _ = actuator_bank(md, 0.0)
    assert all(any("0.05" in n for n in i.notes) for i in sinfo.observers.values())
    sig = fault_signature([sb, ab])
    assert sig.sensitive.any()
    # every sensitive entry has a positive expected peak (the smallest measured is 8e-5: the
    # aileron's weak coupling into the p sensor residual; 1e-6 is far above round-off), every
    # insensitive one is exactly 0
    assert np.all(sig.step_peak[sig.sensitive] > 1e-6)
    assert np.all(sig.step_peak[~sig.sensitive] == 0)
    # and the directional rule points at each fault when it sees that fault's own expected
    # direction (the paper's thresholds, eq. 32): cosine 1, the largest of all faults. Before the
    # fix the actuator faults' expected direction was the zero vector: cosine 0 for any
    # observation. (Whether the best beats the second by the rule's margin is a property of the
    # design: the aileron fault and the p sensor fault point within 0.002 of each other here.)
    thr = np.array([0.07] * 4 + [0.005] * 2)
    from ftfc.fdi.isolation import direction_cosines

    for f in range(len(sig.faults)):
        cos = np.zeros(len(sig.faults))
        direction_cosines(sig.step_peak[f] / thr, sig.step_peak.ravel(), thr,
                          sig.sensitive.astype(float).ravel(), cos)
        assert cos[f] == pytest.approx(1.0, abs=1e-12) and np.argmax(cos) == f, sig.faults[f]


def test_not_isolable_pairs_names_the_faults_with_one_signature():
    # Issue 12, defect 6: the method was called isolable() but returned the pairs that can NOT
    # be isolated. A table where two faults share a row: exactly that pair is returned.
    from ftfc.fdi.signature import SignatureTable

    sens = np.array([[1, 0, 1], [0, 1, 1], [1, 0, 1], [1, 1, 0]], dtype=bool)
    z = np.zeros(sens.shape)
    sig = SignatureTable(("sensor:a", "sensor:b", "actuator:c", "actuator:d"),
                         ("sensor:a", "sensor:b", "actuator:c"), sens, z, z, z)
    assert sig.not_isolable_pairs() == [("sensor:a", "actuator:c")]
    assert not hasattr(sig, "isolable")
    # on a real design: two inputs with the same column of B cannot be told apart
    m = LinearModel(paper_model().A, paper_model().B[:, [0, 0]], np.eye(4),
                    input_names=("left", "right"))
    table = fault_signature([sensor_bank(m, -10.0)[0], actuator_bank(m, -10.0)[0]])
    assert table.not_isolable_pairs() == [("actuator:left", "actuator:right")]
