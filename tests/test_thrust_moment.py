"""Measured inputs known to the observers: the yaw moment of the engines' thrust (issue 10).

An engine failure is a yaw moment the lateral model does not command. The engines report their
thrust, so the model carries it as a measured input (``LinearModel.B_measured``) and every
observer takes it as known beside the actuator channels (``Gu = [T B S_u' S_u, T B_measured]``).
Tested here: the model carries the column through its transformations and storage; the defining
property of a known input (an observer driven by it has a residual that does not respond to
it, one that ignores it does); the column JSBSim gives (the inverse inertia's yaw column) against
the aircraft's response to an engine cut; and on the real JSBSim an engine failure with and
without the column.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from ftfc.core.models import LinearModel, paper_model
from ftfc.fdi.banks import actuator_bank, sensor_bank, stack_observers
from ftfc.fdi.residuals import restart_matrix

#: A yaw-moment-like measured input for the paper's model: roll and yaw accelerations only.
BM = np.array([[0.0], [0.02], [0.3], [0.0]])


def _paper_with_measured() -> LinearModel:
    m = paper_model()
    return LinearModel(m.A, m.B, m.C, None, m.state_names, m.input_names, m.output_names,
                       m.state_units, m.input_units, m.output_units, name="paper + d",
                       B_measured=BM, measured_names=("yaw_moment",), measured_units=("N m",))


def test_a_model_carries_its_measured_inputs(tmp_path):
    plain = paper_model()
    assert plain.n_measured == 0 and plain.B_measured.shape == (4, 0)
    m = _paper_with_measured()
    assert m.n_measured == 1 and m.measured_names == ("yaw_moment",)
    d = m.discretise(0.01)
    # the measured column is discretised on its own: B is bit for bit the plain model's
    np.testing.assert_array_equal(d.B, plain.discretise(0.01).B)
    # ZOH of a constant input: x[k+1] = Ad x + Bm_d d with Bm_d = int_0^dt e^{A s} ds Bm
    s = np.linspace(0.0, 0.01, 20001)
    integral = np.trapezoid([scipy.linalg.expm(m.A * t) for t in s], s, axis=0)
    np.testing.assert_allclose(d.B_measured, integral @ BM, rtol=1e-8, atol=1e-14)
    assert d.measured_names == m.measured_names and d.A.shape == (4, 4)
    w = m.with_outputs(np.eye(4)[:3], ("beta", "p", "r"), ("rad", "rad/s", "rad/s"))
    np.testing.assert_array_equal(w.B_measured, BM)
    back = LinearModel.load(m.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(back.B_measured, BM)
    assert back.measured_names == ("yaw_moment",) and back.measured_units == ("N m",)
    assert LinearModel.load(plain.save(tmp_path / "p.npz")).n_measured == 0


def test_a_known_measured_input_leaves_the_residuals_at_zero():
    """Defining property: every observer of both banks, driven by the measured input, has a
    residual that stays at round-off while that input steps from 0 to 1 and the channels move;
    the same observers fed d = 0 (the input unmodelled) respond to it. Discrete-time design
    on the exact ZOH model, so the decoupling holds along any trajectory."""
    dt = 0.01
    md = _paper_with_measured().discretise(dt)
    sb, _ = sensor_bank(md, 0.9)
    ab, _ = actuator_bank(md, 0.9)
    obs = sb.observers + ab.observers
    assert all(o.Gu.shape[1] == 3 for o in obs)  # the 2 channels, then the measured input
    st = stack_observers(obs, dt)
    R0 = restart_matrix(md.C, obs)
    rng = np.random.default_rng(7)
    N = 600
    u = np.cumsum(rng.normal(0.0, 0.01, (N, 2)), axis=0)
    d = np.where(np.arange(N) >= 100, 1.0, 0.0)
    peaks = {}
    for known in (True, False):
        x = np.zeros(4)
        z = R0 @ (md.C @ x)
        peak = np.zeros(len(obs))
        for k in range(N):
            y = md.C @ x
            r = st.My @ y - st.Cz @ z
            peak = np.maximum(peak, np.sqrt((r ** 2) @ st.groups))
            uk = np.concatenate([u[k], [d[k] if known else 0.0]])
            z = st.Ad @ z + st.Bu @ uk + st.By @ y
            x = md.A @ x + md.B @ u[k] + md.B_measured[:, 0] * d[k]
        peaks[known] = peak
    assert np.all(peaks[True] < 1e-12), peaks[True]
    # unmodelled, the step of d reaches every residual (the smallest measured is 2e-3)
    assert np.all(peaks[False] > 1e-4), peaks[False]


# -- the real JSBSim B747 ------------------------------------------------------------------------
@pytest.fixture(scope="module")
def lateral():
    from ftfc.plant.jsbsim.linearise import linearise_lateral
    from ftfc.plant.jsbsim.trim import FlightCondition

    return linearise_lateral(FlightCondition(20000.0, 300.0))


def test_jsbsim_thrust_column_is_the_inverse_inertia_yaw_column(lateral):
    """The column is measured from one engine cut in the linearisation; checked here against
    the flying aircraft: the plant's response to an engine cut one step after the trim, and the
    properties of an inverse inertia column (no side force, no bank-rate entry, yaw
    acceleration per moment of the order of 1 / Izz of a 747, roll entry from I_xz)."""
    from ftfc.plant.jsbsim import adapter as jsb
    from ftfc.plant.jsbsim.aircraft import compose_aircraft
    from ftfc.plant.jsbsim.plant import JsbsimPlant
    from ftfc.plant.jsbsim.trim import FlightCondition

    col = lateral.B_measured[:, 0]
    assert lateral.measured_names == ("thrust_yaw_moment",)
    assert lateral.measured_units == ("lbf*ft",)
    assert abs(col[0]) < 1e-15 and abs(col[3]) < 1e-15  # beta, phi: no direct effect
    # 1 / Izz of a 747 is about 1 / (3e7 .. 6e7 slug ft^2)
    assert 1e-8 < col[2] < 5e-8 and 0 < col[1] < 0.2 * col[2]
    plant = JsbsimPlant(compose_aircraft(), FlightCondition(20000.0, 300.0))
    step = plant.stepper(checked=False)
    assert step()
    f = plant.fdm
    before = (f["accelerations/pdot-rad_sec2"], f["accelerations/rdot-rad_sec2"],
              jsb.get(f, jsb.N_PROP))
    plant.inject_engine_fault(3, "out")  # the other side this time: the moment's sign flips
    assert step()
    after = (f["accelerations/pdot-rad_sec2"], f["accelerations/rdot-rad_sec2"],
             jsb.get(f, jsb.N_PROP))
    dn = after[2] - before[2]
    assert dn > 1e5  # engine 4 (right outboard) out: the left engines yaw the nose right
    np.testing.assert_allclose([(after[0] - before[0]) / dn, (after[1] - before[1]) / dn],
                               col[1:3], rtol=2e-3)


@pytest.mark.parametrize("known", [True, False])
def test_engine_failure_with_the_thrust_moment_known_or_not(known):
    """``b747_engine_out`` (engine 1 out at 30 s, 20,000 ft / 300 KCAS, light turbulence, the
    nominal doublet), flown 80 s in JSBSim. The LQR holds the yaw moment with a steady rudder;
    with the moment unmodelled the observers take that rudder for a deviation from healthy
    behaviour (measured: the side-slip sensor residual at 0.94 x its threshold, 0.995 x over
    120 s); with the measured moment known the side-slip residual is at 0.42 x and the largest
    residual 0.51 x, the fault-free level. No false alarm either way at this condition (the
    engine-out transitions of the README are where it fired)."""
    from ftfc.experiment.runner import run_scenario
    from ftfc.experiment.scenarios import load_scenario
    from pathlib import Path

    sc = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "b747_engine_out.toml")
    s = run_scenario(sc.with_overrides({"model.thrust_moment": known,
                                        "simulation.duration_s": 80.0}), twin=False).summary
    assert not s["diverged"] and not s["false_alarm"] and s["first_detection_step"] is None
    worst = max(s["residual_peak_over_threshold_before_fault"].values())
    beta = s["residual_peak_over_threshold_before_fault"]["sensor:beta"]
    if known:
        assert worst < 0.7, s["residual_peak_over_threshold_before_fault"]
    else:
        assert beta > 0.85, s["residual_peak_over_threshold_before_fault"]
