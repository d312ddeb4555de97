"""LinearModel: labels, validation, storage; the exact ZOH; the paper's model (eq. 30)."""

import numpy as np
import pytest

from ftfc.core.errors import ModelError
from ftfc.core.models import PAPER_A, PAPER_B, LinearModel, paper_model, zoh


def test_zoh_scalar_closed_form():
    # x' = a x + b u held over dt: Ad = e^(a dt), Bd = (e^(a dt) - 1) / a * b, exactly.
    a, b, dt = -0.7, 2.0, 0.05
    Ad, Bd = zoh(np.array([[a]]), np.array([[b]]), dt)
    assert Ad[0, 0] == pytest.approx(np.exp(a * dt), rel=1e-14)
    assert Bd[0, 0] == pytest.approx((np.exp(a * dt) - 1) / a * b, rel=1e-12)


def test_zoh_integrator_double():
    # Double integrator: Ad = [[1, dt], [0, 1]], Bd = [dt^2/2, dt] (textbook closed form).
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    Ad, Bd = zoh(A, B, 0.1)
    np.testing.assert_allclose(Ad, [[1, 0.1], [0, 1]], atol=1e-15)
    np.testing.assert_allclose(Bd, [[0.005], [0.1]], atol=1e-15)


def test_paper_model_labels_and_spiral_pole():
    m = paper_model()
    assert m.state_names == ("beta", "p", "r", "phi")
    assert m.input_names == ("aileron", "rudder")
    assert m.state_units == ("rad", "rad/s", "rad/s", "rad")
    np.testing.assert_array_equal(m.A, PAPER_A)
    np.testing.assert_array_equal(m.B, PAPER_B)
    # The open loop is unstable (the paper: "Since the system is unstable"): one real pole > 0.
    assert np.max(m.poles().real) == pytest.approx(0.011978, abs=1e-6)
    modes = m.lateral_modes()
    assert set(modes) == {"dutch_roll", "roll", "spiral"}
    assert modes["spiral"]["real_1_s"] > 0


@pytest.mark.parametrize("suffix", [".npz", ".mat"])
def test_save_load_round_trip(tmp_path, suffix):
    m = LinearModel(np.diag([-1.0, -2.0]), [[1.0], [0.5]], state_names=["a", "b"],
                    state_units=["rad", "rad/s"], input_names=["u"], input_units=["rad"],
                    output_names=["a", "b"], output_units=["rad", "rad/s"],
                    trim={"altitude_ft": 20000.0, "kcas_kt": 300.0}, name="two states")
    path = m.save(tmp_path / f"m{suffix}")
    back = LinearModel.load(path)
    np.testing.assert_array_equal(back.A, m.A)
    np.testing.assert_array_equal(back.B, m.B)
    assert back.state_names == m.state_names and back.state_units == m.state_units
    assert back.trim == m.trim and back.name == m.name


@pytest.mark.parametrize("kwargs, words", [
    (dict(A=np.ones((2, 3)), B=np.ones((2, 1))), "square"),
    (dict(A=np.eye(2), B=np.ones((3, 1))), "rows"),
    (dict(A=np.eye(2), B=np.ones((2, 1)), state_names=["x"]), "state_names"),
    (dict(A=np.eye(2), B=np.ones((2, 1)), state_names=["x", "x"]), "unique"),
    (dict(A=[[np.nan, 0], [0, 1]], B=np.ones((2, 1))), "non-finite"),
])
def test_bad_models_are_named_errors(kwargs, words):
    with pytest.raises(ModelError, match=words):
        LinearModel(**kwargs)


def test_unknown_file_type(tmp_path):
    with pytest.raises(ModelError, match=".txt"):
        paper_model().save(tmp_path / "m.txt")
