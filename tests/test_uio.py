"""Unknown input observer, procedure 2.2.1: defining properties first, then published examples.

Defining properties of a UIO (paper eq. 15-19): (HC - I) E = 0, T = I - HC, F stable,
F T - T A + K C = 0 (so the error obeys e' = F e, eq. 7), and hence the transfer from the known
and the unknown inputs to the residual is identically zero.
"""

import numpy as np
import pytest
import scipy.integrate
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftfc.fdi.uio import design_uio
from ftfc.core.errors import DesignError
from ftfc.core.models import PAPER_A, PAPER_B

# Tolerances: the design is a handful of O(1..100) matrix products and one pole placement; the
# identities hold to round-off, 1e-8 relative to the matrix sizes leaves ample room.
TOL = 1e-8


def _random_system(seed, n, p, q):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    C = rng.normal(size=(p, n))
    E = rng.normal(size=(n, q))
    B = rng.normal(size=(n, 2))
    return A, B, C, E


# derandomize: the same 60 systems on every machine (a seeded property test, not a lottery)
@settings(max_examples=60, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(2, 6), data=st.data())
def test_defining_properties_on_random_systems(seed, n, data):
    p = data.draw(st.integers(1, n))
    q = data.draw(st.integers(0, p))
    A, B, C, E = _random_system(seed, n, p, q)
    poles = -np.linspace(2.0, 6.0, n)
    try:
        obs, info = design_uio(A, C, E, poles)
    except DesignError as exc:
        # Refusals must be for one of the paper's two reasons (rank or unstable hidden mode) or
        # a placement failure, and say so.
        assert any(w in str(exc) for w in ("rank(CE)", "unobservable", "placement")), str(exc)
        return
    I = np.eye(n)
    assert np.linalg.norm((obs.H @ C - I) @ E) <= TOL * max(1, np.linalg.norm(E))  # eq. (15)
    np.testing.assert_allclose(obs.T, I - obs.H @ C, atol=TOL)  # eq. (16)
    assert np.all(np.linalg.eigvals(obs.F).real < 0)  # F Hurwitz
    # F T - T A + K C = 0 (eq. 5 for the UIO form): with it, e' = F e whatever u and d are.
    scale = max(1.0, np.linalg.norm(obs.F) * np.linalg.norm(obs.T) + np.linalg.norm(obs.K))
    assert np.linalg.norm(obs.F @ obs.T - obs.T @ A + obs.K @ C) <= 1e-7 * scale
    # The transfer (u, d) -> r of plant + observer is identically zero: its Markov parameters
    # C A^k B vanish (an algebraic check, no simulation, valid for unstable A too), relative to
    # the size ||C|| ||A||^k ||B|| of the products formed. Ill-conditioned placements (one output,
    # six poles) leave up to 2.3e-8 of it (measured over 200 seeds x all shapes); 1e-6 keeps a
    # margin and is still six orders below a real coupling (relative size ~1).
    Acl = np.block([[A, np.zeros((n, n))], [obs.K @ C, obs.F]])
    Bcl = np.block([[B, E], [obs.T @ B, np.zeros((n, E.shape[1]))]])
    Ccl = np.hstack([C - C @ obs.H @ C, -C])
    nA, bound = np.linalg.norm(Acl, 2), np.linalg.norm(Ccl, 2) * np.linalg.norm(Bcl, 2)
    M = Bcl
    for k in range(2 * n):
        assert np.linalg.norm(Ccl @ M) <= 1e-6 * bound * nA ** k + 1e-12
        M = Acl @ M
    assert info.observability_rank <= n and len(info.placed_poles) == n


def test_residual_is_zero_after_transient_for_arbitrary_inputs():
    # Simulate plant and observer in continuous time with a smooth arbitrary u(t) and d(t): the
    # residual decays like exp(F t) from its initial value and then stays at the integrator's
    # tolerance. The paper's actuator-bank observer (aileron unknown) is the system.
    A, b = PAPER_A, PAPER_B[:, [0]]
    C = np.eye(4)
    obs, _ = design_uio(A, C, b, [-10.0] * 4)
    Bk = PAPER_B[:, [1]]
    u = lambda t: np.array([np.sin(1.3 * t) + 0.3])          # noqa: E731 (known rudder)
    d = lambda t: np.array([np.cos(0.7 * t) * 2.0 + t / 5])  # noqa: E731 (unknown aileron)

    def rhs(t, s):
        x, z = s[:4], s[4:]
        y = C @ x
        return np.concatenate([A @ x + Bk @ u(t) + b @ d(t), obs.F @ z + obs.T @ Bk @ u(t) + obs.K @ y])

    x0 = np.array([0.1, -0.2, 0.05, 0.3])
    sol = scipy.integrate.solve_ivp(rhs, (0, 6), np.concatenate([x0, np.zeros(4)]), rtol=1e-11,
                                    atol=1e-13, dense_output=True)
    for t in (3.0, 4.5, 6.0):  # >= 30 time constants of the -10 poles
        s = sol.sol(t)
        y = C @ s[:4]
        r = (np.eye(4) - C @ obs.H) @ y - C @ s[4:]
        assert np.linalg.norm(r) < 1e-8
    # ... while the same observer without the unknown input decoupled does see d:
    plain, _ = design_uio(A, C, None, [-10.0] * 4)
    assert np.linalg.norm(plain.H) == 0


def test_chen_patton_book_example():
    """Chen and Patton, Robust Model-Based Fault Diagnosis for Dynamic Systems (Kluwer, 1999),
    the three-state UIO example (as reproduced in S. Nazari's open "Unknown Input Observer
    Review and Examples", bookEx.m): A, C, E = B below, poles (-2, -10, -5).

    By hand: CE = [-1, 0]^T, so H = E (CE)^T = [[1, 0], [0, 0], [0, 0]], T = diag(0, 1, 1),
    A1 = T A = [[0, 0, 0], [-1, 0, 0], [0, -1, -1]], and (C, A1) is observable (rank 3).
    """
    A = np.array([[-1.0, 1, 0], [-1, 0, 0], [0, -1, -1]])
    E = np.array([[-1.0], [0], [0]])
    C = np.array([[1.0, 0, 0], [0, 0, 1]])
    obs, info = design_uio(A, C, E, [-2.0, -10.0, -5.0])
    np.testing.assert_allclose(obs.H, [[1, 0], [0, 0], [0, 0]], atol=1e-15)
    np.testing.assert_allclose(obs.T, np.diag([0.0, 1, 1]), atol=1e-15)
    np.testing.assert_allclose(obs.T @ A, [[0, 0, 0], [-1, 0, 0], [0, -1, -1]], atol=1e-15)
    assert info.observable and info.observability_rank == 3
    assert info.rank_E == info.rank_CE == 1
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(obs.F).real), [-10, -5, -2], atol=1e-9)
    np.testing.assert_allclose(obs.K, obs.K1 + obs.F @ obs.H, atol=1e-12)  # eq. (19), K2 = F H


def test_paper_actuator_observer_gets_exactly_minus_ten_identity():
    # Paper eq. (32) asks F = -10 I. With C = I (the actuator bank) K1 = A1 + 10 I achieves it.
    obs, info = design_uio(PAPER_A, np.eye(4), PAPER_B[:, [0]], [-10.0] * 4)
    np.testing.assert_allclose(obs.F, -10 * np.eye(4), atol=1e-9)
    b = PAPER_B[:, [0]]
    np.testing.assert_allclose(obs.H, b @ b.T / (b.T @ b), atol=1e-14)
    assert info.notes == ()


def test_sensor_observer_says_what_it_placed():
    # Three outputs allow a pole at most 3 times (place_poles builds a diagonalisable F): the
    # fourth -10 is moved to -10.5 and the info says so.
    obs, info = design_uio(PAPER_A, np.eye(4)[1:], None, [-10.0] * 4)
    np.testing.assert_allclose(np.sort(info.placed_poles.real), [-10.5, -10, -10, -10], atol=1e-7)
    assert "rank(C) = 3" in info.notes[0] and "-10.5" in info.notes[0]


def test_canonical_decomposition_keeps_a_stable_unobservable_mode():
    # x3 only feeds itself and is not measured: (C, A1) is unobservable, its mode -3 is stable,
    # so step 4 places the observable part and keeps -3 (Kp2 = 0).
    A = np.array([[-1.0, 1.0, 0.0], [0.5, -2.0, 0.0], [0.0, 0.0, -3.0]])
    C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    obs, info = design_uio(A, C, None, [-6.0, -7.0, -8.0])
    assert not info.observable and info.observability_rank == 2
    np.testing.assert_allclose(info.unobservable_modes.real, [-3.0], atol=1e-12)
    np.testing.assert_allclose(np.sort(info.placed_poles.real), [-7, -6, -3], atol=1e-9)
    assert any("not observable" in n for n in info.notes)


def test_refuses_an_unstable_unobservable_mode_and_names_it():
    # Sensor observer without beta that decouples a side-gust E = A[:, beta]: the decoupling
    # hides a mode at 0 (a pure integrator), which no gain can move. Procedure step 4 refuses.
    with pytest.raises(DesignError) as exc:
        design_uio(PAPER_A, np.eye(4)[1:], PAPER_A[:, [0]], [-10.0] * 4,
                   state_names=("beta", "p", "r", "phi"))
    msg = str(exc.value)
    assert "unobservable mode" in msg and "non-negative real part" in msg and "(mostly" in msg


def test_refuses_rank_condition():
    # E enters a state no output sees: rank(CE) = 0 < rank(E) = 1, step 1 fails.
    with pytest.raises(DesignError, match=r"rank\(CE\) = 0 < rank\(E\) = 1"):
        design_uio(PAPER_A, np.eye(4)[[1, 2, 3]], np.array([[1.0], [0], [0], [0]]), [-10.0] * 4)


def test_dependent_columns_of_E_use_its_column_space():
    b = PAPER_B[:, [0]]
    obs, info = design_uio(PAPER_A, np.eye(4), np.hstack([b, 2 * b]), [-10.0] * 4)
    assert info.rank_E == 1 and any("dependent" in n for n in info.notes)
    np.testing.assert_allclose((obs.H - np.eye(4)) @ b, 0, atol=1e-12)


def test_discrete_time_design_is_schur():
    from ftfc.core.models import zoh

    Ad, Bd = zoh(PAPER_A, PAPER_B, 0.01)
    obs, info = design_uio(Ad, np.eye(4), Bd[:, [0]], [np.exp(-0.1)] * 4, dt=0.01)
    assert np.all(np.abs(np.linalg.eigvals(obs.F)) < 1)


@pytest.mark.parametrize("poles", [[-1.0] * 3, [-1.0, 0.5, -2.0, -3.0]])
def test_bad_poles(poles):
    with pytest.raises(DesignError):
        design_uio(PAPER_A, np.eye(4), None, poles)


# ---------------------------------------------------------------------------------------------
# Review defects (issue 12): each test below fails on the code before the fix.
# ---------------------------------------------------------------------------------------------
def _markov_decoupled(obs, A, B, C, E, rtol=1e-6):
    """The transfer (u, d) -> r of plant + observer vanishes: all Markov parameters of the
    augmented system are zero relative to the size of the products formed (as in the
    random-systems test above)."""
    n = A.shape[0]
    Acl = np.block([[A, np.zeros((n, n))], [obs.K @ C, obs.F]])
    Bcl = np.block([[B, E], [obs.T @ B, np.zeros((n, E.shape[1]))]])
    Ccl = np.hstack([C - C @ obs.H @ C, -C])
    nA, bound = np.linalg.norm(Acl, 2), np.linalg.norm(Ccl, 2) * np.linalg.norm(Bcl, 2)
    M = Bcl
    for k in range(2 * n):
        assert np.linalg.norm(Ccl @ M) <= rtol * bound * nA ** k + 1e-12
        M = Acl @ M


@pytest.mark.parametrize("unknown", [None, "aileron"])
def test_dependent_rows_of_C_design_and_take_the_full_output(unknown):
    # Issue 12, defect 2: C = [e1; e2; e1] (beta measured twice, p once) describes the same
    # information as [e1; e2], which places; before the fix it gave "pole placement failed"
    # (place_poles sees rank(C^T) = 2 < 3 columns). Designed on the row space of C, the gains
    # are mapped back so the observer reads all three outputs.
    I = np.eye(4)
    C = I[[0, 1, 0]]
    E = np.zeros((4, 0)) if unknown is None else PAPER_B[:, [0]]
    poles = [-10.0, -11.0, -12.0, -13.0]
    obs, info = design_uio(PAPER_A, C, None if unknown is None else E, poles)
    assert obs.H.shape == (4, 3) and obs.K.shape == (4, 3) and obs.K1.shape == (4, 3)
    assert info.n_outputs == 3 and any("dependent rows" in n for n in info.notes)
    # defining properties (eq. 15-19), to round-off (TOL, as above)
    assert np.linalg.norm((obs.H @ C - I) @ E) <= TOL                       # eq. (15)
    np.testing.assert_allclose(obs.T, I - obs.H @ C, atol=TOL)              # eq. (16)
    np.testing.assert_allclose(obs.F, obs.T @ PAPER_A - obs.K1 @ C, atol=TOL)  # eq. (17)
    np.testing.assert_allclose(obs.K, obs.K1 + obs.F @ obs.H, atol=TOL)     # eq. (18-19)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(obs.F).real), sorted(poles), atol=1e-7)
    _markov_decoupled(obs, PAPER_A, PAPER_B[:, [1]] if unknown else PAPER_B, C, E)
    # the same observer as the design on the independent rows: duplicated beta readings are
    # averaged, so for consistent outputs y = C x the estimates agree
    ref, _ = design_uio(PAPER_A, I[[0, 1]], None if unknown is None else E, poles)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(ref.F)),
                               np.sort_complex(np.linalg.eigvals(obs.F)), atol=1e-7)
    x = np.array([0.1, -0.2, 0.3, 0.05])
    np.testing.assert_allclose(obs.H @ (C @ x), ref.H @ (I[[0, 1]] @ x), atol=1e-12)


def test_dependent_rows_residual_stays_zero_under_unknown_input():
    # Simulated, not only algebraic: plant + observer with C = [e1; e2; e1] and the aileron as
    # unknown input; the residual decays like exp(F t) and stays at the integrator's tolerance.
    A, b, Bk = PAPER_A, PAPER_B[:, [0]], PAPER_B[:, [1]]
    C = np.eye(4)[[0, 1, 0]]
    obs, _ = design_uio(A, C, b, [-10.0, -11.0, -12.0, -13.0])
    u = lambda t: np.array([np.sin(1.3 * t) + 0.3])          # noqa: E731 (known rudder)
    d = lambda t: np.array([np.cos(0.7 * t) * 2.0 + t / 5])  # noqa: E731 (unknown aileron)

    def rhs(t, s):
        x, z = s[:4], s[4:]
        return np.concatenate([A @ x + Bk @ u(t) + b @ d(t),
                               obs.F @ z + obs.T @ Bk @ u(t) + obs.K @ (C @ x)])

    sol = scipy.integrate.solve_ivp(rhs, (0, 6), np.r_[0.1, -0.2, 0.05, 0.3, np.zeros(4)],
                                    rtol=1e-11, atol=1e-13, dense_output=True)
    for t in (3.0, 4.5, 6.0):  # >= 30 time constants of the slowest pole (-10)
        s = sol.sol(t)
        y = C @ s[:4]
        assert np.linalg.norm((np.eye(3) - C @ obs.H) @ y - C @ s[4:]) < 1e-8


def test_repeated_deadbeat_pole_is_spread():
    # Issue 12, defect 4: z = 0 four times with rank(C) = 3 must be spread, but the spreading
    # multiplied the pole (0 * 1.05 = 0) and place_poles refused. A deadbeat copy goes to a small
    # radius instead, and the info says where.
    from ftfc.core.models import zoh

    Ad, _ = zoh(PAPER_A, PAPER_B, 0.01)
    obs, info = design_uio(Ad, np.eye(4)[1:], None, [0.0] * 4, dt=0.01)
    ev = np.sort(np.abs(np.linalg.eigvals(obs.F)))
    # three at 0 (place_poles puts them to ~1e-9: a diagonalisable F with a triple pole at 0
    # is met to the accuracy of the placement), one at the spread radius 0.05
    np.testing.assert_allclose(ev, [0, 0, 0, 0.05], atol=1e-6)
    assert any("0.05" in n for n in info.notes)


def _ill_conditioned(seed, cond, through):
    """E (4 x 2) and C with cond(C E) = ``cond``: made weak in C (E orthonormal, C sees one
    direction of range(E) ``cond`` times less) or in E itself (C = I)."""
    import scipy.linalg

    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(4, 2)))
    V, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    if through == "E":
        return np.eye(4), Q @ np.diag([1.0, 1.0 / cond]) @ V.T
    U, _ = np.linalg.qr(rng.normal(size=(3, 2)))
    C = U @ np.diag([1.0, 1.0 / cond]) @ V.T @ Q.T + rng.normal(size=(3, 2)) @ scipy.linalg.null_space(Q.T).T
    return C, Q


def _normal_equations_H(C, E):
    CE = C @ E
    return E @ np.linalg.solve(CE.T @ CE, CE.T)  # the pre-fix form: squares cond(CE)


@pytest.mark.parametrize("seed", range(3))
def test_ill_conditioned_CE_keeps_decoupling(seed):
    # Issue 12, defect 6: H through the normal equations E [(CE)^T CE]^-1 (CE)^T (Chen and
    # Patton 1999, section 3.2; paper eq. 15) squares the condition number. With cond(CE) = 1e8
    # (a direction of the unknown input the outputs see 1e8 times less), cond((CE)^T CE) = 1e16
    # and the normal-equation H violates (HC - I) E = 0 by O(0.1) (measured 0.05 to 2.5 over
    # seeds 0-4); H = E (CE)^+ from the SVD of CE, the same matrix in exact arithmetic, leaves
    # about eps * cond(CE) = 2e-8 (measured 7e-9 to 2e-8).
    from ftfc.fdi.uio import decoupling_gain

    C, E = _ill_conditioned(seed, 1e8, "C")
    H, cond = decoupling_gain(C, E)
    assert cond == pytest.approx(1e8, rel=1e-6)
    ours = np.linalg.norm((H @ C - np.eye(4)) @ E)
    normal = np.linalg.norm((_normal_equations_H(C, E) @ C - np.eye(4)) @ E)
    assert ours < 1e-6                 # 50 x eps * cond(CE)
    assert normal > 1e3 * ours


@pytest.mark.parametrize("seed", range(3))
def test_ill_conditioned_E_design_keeps_decoupling(seed):
    # The same through design_uio, where the design can go on: C = I and E itself has
    # cond 1e8, so H is the projector on range(E) (norm 1) and F places. Before the fix the
    # normal equations left ||(HC - I) E|| at 4e-10 to 2e-9 (seeds 0-4), a fifth of the size of
    # E's weak direction (1e-8): that direction of the unknown input was decoupled to 20 %
    # only; the SVD form leaves round-off (measured 4e-17 to 7e-16).
    # 1e-13 below: 100 x the largest measured round-off.
    C, E = _ill_conditioned(seed, 1e8, "E")
    obs, info = design_uio(PAPER_A, C, E, [-10.0, -11.0, -12.0, -13.0])
    normal = np.linalg.norm((_normal_equations_H(C, E) @ C - np.eye(4)) @ E)
    assert info.decoupling_residual < 1e-13
    assert normal > 1e3 * info.decoupling_residual
    assert info.condition_CE == pytest.approx(1e8, rel=1e-6)
    assert np.all(np.linalg.eigvals(obs.F).real < 0)


@pytest.mark.parametrize("scale", [1e-10, 1e10])
def test_rank_decisions_are_relative_to_the_matrix_scale(scale):
    # Issue 12, defect 6: singular values were compared with 1e-9 * max(s_max, 1), an absolute
    # tolerance for small matrices: an unknown input given in small units (E scaled by 1e-10)
    # counted as rank 0 and was silently not decoupled. H = E (CE)^+ does not change when E is
    # scaled, nor does the design when C is (the gains scale inversely).
    b = PAPER_B[:, [0]]
    ref, rinfo = design_uio(PAPER_A, np.eye(4), b, [-10.0] * 4)
    obs, info = design_uio(PAPER_A, np.eye(4), scale * b, [-10.0] * 4)
    assert info.rank_E == info.rank_CE == 1
    np.testing.assert_allclose(obs.H, ref.H, atol=1e-12)
    obs_c, info_c = design_uio(PAPER_A, scale * np.eye(4)[1:], None, [-10.0] * 4)
    ref_c, _ = design_uio(PAPER_A, np.eye(4)[1:], None, [-10.0] * 4)
    np.testing.assert_allclose(obs_c.F, ref_c.F, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(scale * obs_c.K, ref_c.K, rtol=1e-9, atol=1e-9)


def test_design_uio_takes_a_python_control_statespace():
    # A, C and dt come from the system; the design equals the one on the matrices, bit for bit.
    control = pytest.importorskip("control")
    from ftfc.core.models import zoh

    C = np.eye(4)[1:]
    E = PAPER_B[:, [0]]
    ref, _ = design_uio(PAPER_A, C, E, [-10.0, -11.0, -12.0, -13.0])
    obs, _ = design_uio(control.ss(PAPER_A, PAPER_B, C, 0), None, E, [-10.0, -11.0, -12.0, -13.0])
    for M in "FTKH":
        np.testing.assert_array_equal(getattr(obs, M), getattr(ref, M))
    assert obs.dt == 0.0
    Ad, Bd = zoh(PAPER_A, PAPER_B, 0.01)
    z = np.exp(-0.1 * np.arange(1, 5))
    obs_d, _ = design_uio(control.ss(Ad, Bd, C, 0, 0.01), None, Bd[:, [0]], z)
    assert obs_d.dt == 0.01 and np.all(np.abs(np.linalg.eigvals(obs_d.F)) < 1)
    with pytest.raises(DesignError, match="dt=<sample time"):
        design_uio(control.ss(Ad, Bd, C, 0, True), None, None, z)
    assert design_uio(control.ss(Ad, Bd, C, 0, True), None, None, z, dt=0.01)[0].dt == 0.01
    with pytest.raises(DesignError, match="non-zero D"):
        design_uio(control.ss(PAPER_A, PAPER_B, C, np.ones((3, 2))), None, None, [-10.0] * 4)
    with pytest.raises(DesignError, match="carries its own C"):
        design_uio(control.ss(PAPER_A, PAPER_B, C, 0), C, None, [-10.0] * 4)
    with pytest.raises(DesignError, match="dt = 0.02 s given"):
        design_uio(control.ss(Ad, Bd, C, 0, 0.01), None, None, z, dt=0.02)


def test_importing_the_uio_module_does_not_import_python_control():
    # Campaign workers import the fdi layer and must stay light: python-control is not needed to
    # recognise a StateSpace (one exists only where python-control was imported).
    import subprocess
    import sys

    code = "import sys, ftfc.fdi.uio; print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
