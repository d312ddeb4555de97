"""The controller the loop flies, ``u = u0 + G r - K y`` (ftfc.ftc.lqr): closed-form cases
first, then the issue's counter-example, then tracking on outputs.

Issue 12, defect 1: the loop flies ``u = u0 - K y`` while the LQR designed K on the states and
reported eig(A - B K); on a model with C != I the reported closed loop was not the flown one.
Every test marked "fails before the fix" failed on the code before it.
"""

import math

import numpy as np
import pytest

from ftfc.core.errors import DesignError
from ftfc.core.models import LATERAL_INPUTS, LATERAL_STATES, PAPER_A, PAPER_B, LinearModel, paper_model
from ftfc.experiment.build import DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R
from ftfc.ftc.lqr import lqr_design, output_feedback, output_gain, state_feedback, tracking_feedforward


def _sorted(ev):
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((ev.imag, np.round(ev.real, 9)))]


def _steady_outputs(model, ctrl, r):
    """Outputs at the equilibrium of x' = A x + B (G r - K C x) (u0 = 0): the closed loop is
    stable, so this is where every trajectory goes."""
    Acl = model.A - model.B @ ctrl.K @ model.C
    x = np.linalg.solve(Acl, -model.B @ ctrl.reference_gain @ r)
    return model.C @ x


# --------------------------------------------------------------------------------- closed form
@pytest.mark.parametrize("c", [1.0, 2.0, -0.5])
def test_scalar_lqr_on_a_scaled_output(c):
    # x' = u, y = c x, J = int(q x^2 + r u^2): the Riccati equation gives P = sqrt(q r), state gain
    # K_x = sqrt(q / r), closed loop -sqrt(q / r). Flown on y: K_y = K_x / c. Before the fix K was
    # K_x, flying the pole -c sqrt(q / r) while reporting -sqrt(q / r) (fails for c != 1).
    q, r = 4.0, 1.0
    m = LinearModel([[0.0]], [[1.0]], [[c]])
    ctrl = lqr_design(m, [q], [r])
    assert ctrl.K.shape == (1, 1)
    assert ctrl.K[0, 0] == pytest.approx(math.sqrt(q / r) / c, rel=1e-12)
    np.testing.assert_allclose(ctrl.closed_loop_poles, [-math.sqrt(q / r)], rtol=1e-12)
    np.testing.assert_allclose(ctrl.K_state, [[math.sqrt(q / r)]], rtol=1e-12)


def test_double_integrator_lqr_flown_through_a_mixing_C():
    # x1' = x2, x2' = u, Q = diag(1, 0), R = 1: P = [[sqrt2, 1], [1, sqrt2]], K_x = [1, sqrt2],
    # closed loop s^2 + sqrt2 s + 1, poles (-1 +/- j) / sqrt2 (the textbook double-integrator LQR,
    # e.g. Anderson and Moore, Optimal Control, 1990, section 3.3). Outputs y = (x1, x1 + x2):
    # K_y = K_x C^-1 = [1 - sqrt2, sqrt2]. Round-off of a 2 x 2 Riccati solve: 1e-12.
    s2 = math.sqrt(2.0)
    m = LinearModel([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0], [1.0, 1.0]])
    ctrl = lqr_design(m, [1.0, 0.0], [1.0])
    np.testing.assert_allclose(ctrl.K, [[1.0 - s2, s2]], atol=1e-12)
    np.testing.assert_allclose(ctrl.K @ m.C, [[1.0, s2]], atol=1e-12)
    np.testing.assert_allclose(_sorted(ctrl.closed_loop_poles),
                               _sorted([(-1 - 1j) / s2, (-1 + 1j) / s2]), atol=1e-12)


def test_scalar_tracking_feedforward_on_an_output():
    # x' = a x + b u, y = c x, track y: steady state x_s = r / c, u_s = -a r / (b c), so
    # G = Nu + K_y C Nx = -a / (b c) + K_y, and the closed loop settles at y = r exactly.
    a, b, c = 0.5, 2.0, 3.0
    m = LinearModel([[a]], [[b]], [[c]], output_names=["y"])
    ctrl = lqr_design(m, [1.0], [1.0], tracked=["y"])
    np.testing.assert_allclose(ctrl.Nx, [[1.0 / c]], rtol=1e-12)
    np.testing.assert_allclose(ctrl.Nu, [[-a / (b * c)]], rtol=1e-12)
    np.testing.assert_allclose(ctrl.reference_gain, [[-a / (b * c) + ctrl.K[0, 0]]], rtol=1e-12)
    np.testing.assert_allclose(_steady_outputs(m, ctrl, np.array([0.7])), [0.7], rtol=1e-12)


def test_discrete_tracking_feedforward_is_the_discrete_steady_state():
    # x[k+1] = a x[k] + b u[k], y = c x: the steady state is x = a x + b u (not 0 = a x + b u),
    # so x_s = r / c and u_s = (1 - a) r / (b c).
    a, b, c = 0.9, 0.5, 2.0
    m = LinearModel([[a]], [[b]], [[c]], output_names=["y"], dt=0.1)
    Nx, Nu = tracking_feedforward(m, ["y"])
    np.testing.assert_allclose([Nx[0, 0], Nu[0, 0]], [1.0 / c, (1.0 - a) / (b * c)], rtol=1e-12)


# ---------------------------------------------------------------------- the issue's counter-example
def _issue_model():
    """Issue 12's counter-example: the paper's A and B (eq. 30), the bank-angle sensor reading
    phi + 0.5 p (C = I but C[phi, p] = 0.5), LQR with the default lateral (Bryson) weights."""
    C = np.eye(4)
    C[3, 1] = 0.5
    return LinearModel(PAPER_A, PAPER_B, C, None, LATERAL_STATES, LATERAL_INPUTS,
                       ("beta", "p", "r", "phi_sensor"))


def test_issue_model_reports_the_closed_loop_it_flies():
    # Fails before the fix: the reported closed loop was eig(A - B K_x) = -0.80 +/- 0.85j,
    # -0.73 +/- 0.41j while u = -K y flew eig(A - B K_x C) = -0.85 +/- 1.00j, -0.60, -0.94.
    m = _issue_model()
    ctrl = lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R)
    flown = np.linalg.eigvals(m.A - m.B @ ctrl.K @ m.C)
    np.testing.assert_allclose(_sorted(ctrl.closed_loop_poles), _sorted(flown), atol=1e-12)
    # ... and it is the LQR's closed loop (K_y C = K_x), the issue's numbers to their 2 decimals
    np.testing.assert_allclose(ctrl.K @ m.C, ctrl.K_state, atol=1e-12)
    np.testing.assert_allclose(_sorted(flown), _sorted([-0.80 - 0.85j, -0.80 + 0.85j,
                                                        -0.73 - 0.41j, -0.73 + 0.41j]), atol=6e-3)


def test_issue_model_flown_by_the_linear_loop_decays_like_the_reported_poles():
    # The loop itself (ftfc.loop.batch, u = u0 + G r - K y at dt = 0.01 s, no actuator lag):
    # from an initial state, fit the one-step map x[k+1] = M x[k] by least squares and compare
    # log(eig M) / dt with the reported poles. The ZOH-sampled loop's poles differ from the
    # continuous ones by O(dt |s|^2) = 0.01 * 1.4 = 0.014; 0.03 allows for it. Before the fix the
    # fit found -0.60 and -0.94 where -0.73 +/- 0.41j were reported.
    from ftfc.core.actuators import SegmentLayout
    from ftfc.ftc.closed_loop import design_closed_loop
    from ftfc.loop.batch import simulate_linear
    from ftfc.loop.outcome import RunSpec

    m = _issue_model()
    ctrl = lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R)
    dt = 0.01
    design, _ = design_closed_loop(m, ctrl, -10.0, {"sensor": 1e9, "actuator": 1e9},
                                   SegmentLayout.uniform(m.input_names, 1), dt)
    res = simulate_linear(design, [RunSpec(0, None)], 400, plant=m,
                          x0=np.array([0.05, 0.02, -0.03, 0.1]))
    X = res.series["x"][:, 0, :].T
    M = X[:, 1:] @ np.linalg.pinv(X[:, :-1])
    fitted = np.log(np.linalg.eigvals(M).astype(complex)) / dt
    np.testing.assert_allclose(_sorted(fitted), _sorted(ctrl.closed_loop_poles), atol=0.03)


# ------------------------------------------------------------------------------ refusals, shapes
def test_state_gain_without_every_state_measured_is_refused():
    # phi not measured: C (3 x 4) has rank 3 < 4; a state gain cannot be flown on y. Before the
    # fix the LQR gain was returned and flown on the wrong vector.
    m = paper_model().with_outputs(np.eye(4)[:3], ("beta", "p", "r"), ("rad", "rad/s", "rad/s"))
    with pytest.raises(DesignError) as exc:
        lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R)
    msg = str(exc.value)
    assert "C (3 x 4" in msg and "rank 3 < 4" in msg and "'given'" in msg and "2 x 3" in msg
    with pytest.raises(DesignError, match="rank 3 < 4"):
        state_feedback(m, np.zeros((2, 4)))


def test_given_output_gain_has_the_shape_of_the_outputs():
    # A given K multiplies y: (inputs x outputs). Before the fix it had to be (inputs x states),
    # so an output gain for three sensors (2 x 3) was refused.
    m = paper_model().with_outputs(np.eye(4)[[0, 2, 3]], ("beta", "r", "phi"), ("rad", "rad/s", "rad"))
    K = np.array([[-6.19, 6.39, 0.41], [2.77, -3.43, -0.01]])
    ctrl = output_feedback(m, K)
    np.testing.assert_array_equal(ctrl.K, K)
    np.testing.assert_allclose(_sorted(ctrl.closed_loop_poles),
                               _sorted(np.linalg.eigvals(m.A - m.B @ K @ m.C)), atol=1e-12)
    assert ctrl.K_state is None
    with pytest.raises(DesignError, match=r"expected \(2, 3\) \(inputs x outputs"):
        output_feedback(m, np.zeros((2, 4)))


def test_redundant_outputs_use_the_left_inverse():
    # Four states seen by five outputs (phi twice): C has full column rank, K_y = K_x C^+ with
    # K_y C = K_x exactly, so the flown loop is the LQR's.
    m = paper_model().with_outputs(np.eye(4)[[0, 1, 2, 3, 3]], ("beta", "p", "r", "phi", "phi2"),
                                   ("rad", "rad/s", "rad/s", "rad", "rad"))
    ctrl = lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R)
    assert ctrl.K.shape == (2, 5)
    np.testing.assert_allclose(ctrl.K @ m.C, ctrl.K_state, atol=1e-12)


def test_paper_gain_on_the_paper_model_is_unchanged():
    # C = I: the output gain is the state gain (eq. 31) bit for bit, and so is G.
    from ftfc.core.models import PAPER_K_LQR

    ctrl = state_feedback(paper_model(), PAPER_K_LQR, tracked=["phi"], held_zero=["beta"])
    np.testing.assert_array_equal(ctrl.K, PAPER_K_LQR)
    np.testing.assert_array_equal(ctrl.reference_gain, ctrl.Nu + PAPER_K_LQR @ ctrl.Nx)


# ------------------------------------------------------------------------------ tracking outputs
def test_tracked_output_is_an_output_not_a_state():
    # The bank-angle sensor reads phi + 0.3 r (a sensor that also sees yaw rate), output named
    # "phi": the steady state must put that OUTPUT at the reference with output beta at 0. In a
    # steady turn r != 0 (r = 0.039 phi from the beta row of eq. 30a), so state and output differ.
    # Before the fix the feedforward held the STATE phi at r (and flew K_x on y): the output
    # settled elsewhere.
    C = np.eye(4)
    C[3, 2] = 0.3
    m = LinearModel(PAPER_A, PAPER_B, C, None, LATERAL_STATES, LATERAL_INPUTS, LATERAL_STATES)
    ctrl = lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R, tracked=["phi"], held_zero=["beta"])
    y = _steady_outputs(m, ctrl, np.array([0.2]))
    assert y[3] == pytest.approx(0.2, abs=1e-12) and y[0] == pytest.approx(0.0, abs=1e-12)


def test_two_tracked_outputs_bank_and_side_slip():
    # A side-slip manoeuvre: beta tracked while phi is held at its own reference. Square steady
    # state (4 equations + 2 tracked = 4 states + 2 inputs). Equilibrium outputs equal r.
    m = paper_model()
    ctrl = lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R, tracked=["phi", "beta"])
    assert ctrl.reference_names == ("phi", "beta") and ctrl.reference_gain.shape == (2, 2)
    r = np.array([0.05, 0.02])
    y = _steady_outputs(m, ctrl, r)
    np.testing.assert_allclose(y[[3, 0]], r, atol=1e-12)
    Nx, _ = tracking_feedforward(m, ["phi", "beta"])
    np.testing.assert_allclose(m.C[[3, 0]] @ Nx, np.eye(2), atol=1e-12)


def test_tracking_errors_name_the_outputs():
    m = _issue_model()
    with pytest.raises(DesignError, match=r"tracked output 'phi' is not an output.*phi_sensor"):
        tracking_feedforward(m, ["phi"])
    with pytest.raises(DesignError, match="both tracked and held"):
        tracking_feedforward(m, ["beta"], ["beta"])


def test_output_gain_rejects_a_wrong_state_gain_shape():
    with pytest.raises(DesignError, match="inputs x states"):
        output_gain(paper_model(), np.zeros((2, 3)))


# ------------------------------------------------------------------------------ python-control
def test_design_functions_take_a_python_control_statespace():
    control = pytest.importorskip("control")
    m = _issue_model()
    sys_ = control.ss(m.A, m.B, m.C, 0, states=list(m.state_names), inputs=list(m.input_names),
                      outputs=list(m.output_names))
    a = lqr_design(sys_, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R, tracked=["phi_sensor"])
    b = lqr_design(m, DEFAULT_LATERAL_Q, DEFAULT_LATERAL_R, tracked=["phi_sensor"])
    np.testing.assert_array_equal(a.K, b.K)
    np.testing.assert_array_equal(a.reference_gain, b.reference_gain)
    np.testing.assert_array_equal(output_feedback(sys_, b.K).K, b.K)
    # discrete: dlqr, and the closed loop reported in the z-plane
    d = control.c2d(control.ss(PAPER_A, PAPER_B, np.eye(4), 0), 0.01)
    cd = lqr_design(d, [1.0] * 4, [1.0] * 2)
    assert np.all(np.abs(cd.closed_loop_poles) < 1)
    Kd, _, _ = control.dlqr(d.A, d.B, np.eye(4), np.eye(2))
    np.testing.assert_allclose(cd.K, Kd, atol=1e-12)


def test_statespace_conversion_keeps_labels_and_refuses_what_it_cannot_take():
    control = pytest.importorskip("control")
    from ftfc.core.errors import ModelError

    sys_ = control.ss(PAPER_A, PAPER_B, np.eye(4), 0, states=list(LATERAL_STATES),
                      inputs=list(LATERAL_INPUTS), outputs=list(LATERAL_STATES))
    m = LinearModel.from_statespace(sys_)
    assert m.state_names == LATERAL_STATES and m.input_names == LATERAL_INPUTS and m.dt == 0.0
    np.testing.assert_array_equal(m.A, PAPER_A)
    with pytest.raises(ModelError, match="unspecified sample time"):
        LinearModel.from_statespace(control.ss(PAPER_A, PAPER_B, np.eye(4), 0, True))
    with pytest.raises(ModelError, match="expected a LinearModel or a python-control StateSpace"):
        lqr_design((PAPER_A, PAPER_B), [1.0] * 4, [1.0] * 2)
