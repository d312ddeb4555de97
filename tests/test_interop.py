"""python-control in and out: LinearModel <-> control.StateSpace, banks designed from a
control.StateSpace, and every bank observer as a control.StateSpace residual generator.

The defining property of the generalized observer scheme, checked here through python-control
alone: connected to the plant (inputs [u; y], the plant's whole vectors), residual generator j
of the sensor bank is blind to a fault of sensor j and sees every other sensor fault (eq. 22);
actuator observer i is blind to a fault of channel i and sees the other channel (eq. 27). Blind
means the fault-to-residual transfer is zero at every frequency (checked at 7 frequencies to
1e-9 of the largest response, round-off of O(1) matrices); sees means above 1e-3 of it.
"""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from ftfc.core.models import LinearModel, paper_model  # noqa: E402
from ftfc.fdi.banks import actuator_bank, sensor_bank  # noqa: E402

FREQS = np.logspace(-2, 2, 7)  # [rad/s]


def test_linear_model_round_trips_through_python_control():
    m = paper_model()
    sys = m.to_statespace()
    assert isinstance(sys, control.StateSpace) and control.isctime(sys)
    assert list(sys.state_labels) == list(m.state_names)
    assert list(sys.input_labels) == list(m.input_names)
    back = LinearModel.from_statespace(sys, state_units=m.state_units, input_units=m.input_units,
                                       output_units=m.output_units)
    for M in ("A", "B", "C", "D"):
        assert np.array_equal(getattr(back, M), getattr(m, M))
    assert back.state_names == m.state_names and back.output_units == m.output_units
    d = LinearModel.from_statespace(control.c2d(sys, 0.01))
    assert d.dt == pytest.approx(0.01)
    assert np.allclose(d.A, m.discretise(0.01).A, rtol=0, atol=1e-12)  # both the exact ZOH


def test_from_statespace_refuses_an_unknown_sample_time():
    from ftfc.core.errors import ModelError

    with pytest.raises(ModelError, match="unspecified sample time"):
        LinearModel.from_statespace(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], True))
    with pytest.raises(ModelError, match="python-control StateSpace"):
        LinearModel.from_statespace(np.eye(2))


def _plant_with_faults(m: LinearModel):
    """The plant with fault inputs, outputs [u; y]: x' = A x + B (u + f_a), y = C x + f_s."""
    n, mi, p = m.n_states, m.n_inputs, m.n_outputs
    B = np.hstack([m.B, np.zeros((n, p)), m.B])
    C = np.vstack([np.zeros((mi, n)), m.C])
    D = np.block([[np.eye(mi), np.zeros((mi, p)), np.zeros((mi, mi))],
                  [np.zeros((p, mi)), np.eye(p), np.zeros((p, mi))]])
    ins = list(m.input_names) + [f"fs_{o}" for o in m.output_names] + [f"fa_{i}" for i in m.input_names]
    return control.ss(m.A, B, C, D, m.dt, inputs=ins,
                      outputs=list(m.input_names) + list(m.output_names))


def _fault_gains(bank, m: LinearModel, j: int) -> np.ndarray:
    """Largest |fault -> residual j| over FREQS, per fault input (sensors, then channels)."""
    plant = _plant_with_faults(m)
    res = bank.to_statespace(j)
    assert res.ninputs == m.n_inputs + m.n_outputs  # [u; y]: the plant's whole vectors
    loop = control.series(plant, res)  # residual generator after the plant
    faults = slice(m.n_inputs, loop.ninputs)
    out = np.zeros(loop.ninputs - m.n_inputs)
    for w in FREQS:
        s = np.exp(1j * w * m.dt) if m.dt else 1j * w
        G = np.atleast_2d(loop(s))[:, faults]
        out = np.maximum(out, np.abs(G).max(axis=0))
    return out


@pytest.mark.parametrize("discrete", [False, True])
def test_sensor_residual_generators_blind_to_their_own_sensor_only(discrete):
    m = paper_model()
    if discrete:
        m = m.discretise(0.01)  # designed on the discrete model: a discrete residual generator
    bank, _ = sensor_bank(m.to_statespace(), -10.0 if not discrete else 0.9)
    for j, name in enumerate(m.output_names):
        res = bank.to_statespace(j)
        assert res.dt == m.dt and control.isdtime(res) == discrete
        g = _fault_gains(bank, m, j)
        sensor = g[:m.n_outputs]
        big = g.max()
        assert sensor[j] <= 1e-9 * big, (name, sensor)
        assert all(sensor[k] > 1e-3 * big for k in range(m.n_outputs) if k != j), (name, sensor)


@pytest.mark.parametrize("discrete", [False, True])
def test_actuator_residual_generators_blind_to_their_own_channel_only(discrete):
    m = paper_model()
    if discrete:
        m = m.discretise(0.01)
    bank, _ = actuator_bank(m.to_statespace(), -10.0 if not discrete else 0.9)
    for i, name in enumerate(m.input_names):
        g = _fault_gains(bank, m, i)
        act = g[m.n_outputs:]
        big = g.max()
        assert act[i] <= 1e-9 * big, (name, act)
        assert all(act[k] > 1e-3 * big for k in range(m.n_inputs) if k != i), (name, act)


def test_whole_bank_as_one_system_and_by_name():
    m = paper_model()
    bank, _ = sensor_bank(m, -10.0)
    whole = bank.to_statespace()
    assert whole.ninputs == m.n_inputs + m.n_outputs
    assert whole.noutputs == sum(o.n_residuals for o in bank.observers)
    one = bank.to_statespace("sensor:beta")
    assert one.noutputs == bank.observers[0].n_residuals
    # the whole bank's first outputs are observer 0's residual, at any frequency
    for w in FREQS[:3]:
        assert np.allclose(np.atleast_2d(whole(1j * w))[:one.noutputs], np.atleast_2d(one(1j * w)),
                           rtol=1e-12, atol=1e-12)
