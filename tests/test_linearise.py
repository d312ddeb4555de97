"""Lateral (and longitudinal) linear models of the real JSBSim B747 by our central differences.

Checked against JSBSim's FGLinearization on the same composed model, and against the reference
numbers of JSBSIM_NOTES.md (printed to 4 decimals, hence 6e-4 there).
"""

from __future__ import annotations

import numpy as np
import pytest

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import compose_aircraft
from ftfc.plant.jsbsim.linearise import linearise_lateral, linearise_longitudinal
from ftfc.core.models import LinearModel
from ftfc.plant.jsbsim.trim import FlightCondition, trim

COND = FlightCondition(20000, 300)
# JSBSIM_NOTES.md, 20,000 ft / 300 KCAS, gear up, yaw damper ON
A_REF = np.array([[-0.1450, 0.0343, -0.9994, 0.0474],
                  [-1.8616, -1.1881, 0.5437, 0.0],
                  [0.9371, -0.0232, -0.6383, 0.0],
                  [0.0, 1.0, 0.0343, 0.0]])
B_REF = np.array([[0.0, 0.0], [1.4826, 0.1526], [0.0289, -0.6911], [0.0, 0.0]])


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def damped(cache):
    return linearise_lateral(COND, yaw_damper=True, cache_dir=cache)


@pytest.fixture(scope="module")
def undamped(cache):
    return linearise_lateral(COND, yaw_damper=False, cache_dir=cache)


def test_lateral_model_matches_fglinearization_within_1e_3(damped):
    """Every entry of A and B within 1e-3 of FGLinearization (we see ~1e-6 in A, ~1e-12 in B:
    both are central differences of the same smooth model, the gap is their step sizes)."""
    Af, Bf = damped.info["fglinearization_A"], damped.info["fglinearization_B"]
    assert np.abs(damped.A - Af).max() < 1e-3
    assert np.abs(damped.B - Bf).max() < 1e-3
    assert damped.info["fglinearization_max_abs_dev_A"] == pytest.approx(np.abs(damped.A - Af).max())
    assert damped.info["fglinearization_max_abs_dev_B"] == pytest.approx(np.abs(damped.B - Bf).max())


def test_lateral_model_matches_the_reference_numbers(damped):
    """The notes' reference model (4 decimals printed: 6e-4 covers rounding)."""
    np.testing.assert_allclose(damped.A, A_REF, atol=6e-4, rtol=0)
    np.testing.assert_allclose(damped.B, B_REF, atol=6e-4, rtol=0)
    modes = damped.lateral_modes()
    assert modes["spiral"]["real_1_s"] == pytest.approx(-0.0227, abs=5e-4)
    assert modes["roll"]["real_1_s"] == pytest.approx(-1.212, abs=1e-3)
    assert modes["dutch_roll"]["real_1_s"] == pytest.approx(-0.368, abs=1e-3)


def test_lateral_model_labels_units_and_trim(undamped):
    m = undamped
    assert isinstance(m, LinearModel)
    assert m.state_names == ("beta", "p", "r", "phi") and m.input_names == ("aileron", "rudder")
    assert m.state_units == ("rad", "rad/s", "rad/s", "rad") and m.input_units == ("rad", "rad")
    np.testing.assert_array_equal(m.C, np.eye(4))
    assert m.trim["altitude_ft"] == 20000.0 and m.trim["kcas_kt"] == 300.0
    assert m.trim["mach"] == pytest.approx(0.651, abs=2e-3)
    assert m.info["yaw_damper"] is False


def test_yaw_damper_off_leaves_an_unstable_spiral(undamped, damped):
    """Without the damper only the r column of the p and r rows changes, and the spiral is
    unstable (+0.006 1/s; the paper's model has +0.012), as the design expects."""
    d = np.abs(undamped.A - damped.A)
    d[1:3, 2] = 0.0
    assert d.max() < 1e-9
    assert undamped.A[1, 2] == pytest.approx(0.4368, abs=6e-4)
    assert undamped.A[2, 2] == pytest.approx(-0.1546, abs=6e-4)
    assert undamped.lateral_modes()["spiral"]["real_1_s"] == pytest.approx(0.0060, abs=3e-4)
    assert undamped.info["fglinearization_max_abs_dev_A"] < 1e-3


def test_segments_do_not_change_the_healthy_model(cache, undamped):
    """Three aileron segments with allocation 1/3 give the same model (round-off, 1e-9)."""
    m3 = linearise_lateral(COND, segments={"aileron": 3, "rudder": 1}, cross_check=False,
                           cache_dir=cache)
    np.testing.assert_allclose(m3.A, undamped.A, atol=1e-9, rtol=0)
    np.testing.assert_allclose(m3.B, undamped.B, atol=1e-9, rtol=0)


def test_dt_restored_after_fglinearization(cache):
    """FGLinearization leaves dt = 0 (JSBSim issue 989); the adapter restores it and time runs."""
    fdm = compose_aircraft(actuator_dynamics=False, cache_dir=cache).load()
    trim(fdm, COND)
    dt = fdm.get_delta_t()
    jsb.fg_linearization(fdm)
    assert fdm.get_delta_t() == dt
    t0 = fdm.get_sim_time()
    for _ in range(12):
        fdm.run()
    assert fdm.get_sim_time() == pytest.approx(t0 + 12 * dt, abs=1e-9)


def test_longitudinal_model(cache):
    """The longitudinal model agrees with FGLinearization (elevator per rad, throttle per unit)."""
    m = linearise_longitudinal(COND, cache_dir=cache)
    assert m.state_names == ("vt", "alpha", "q", "theta")
    assert m.info["fglinearization_max_abs_dev_A"] < 1e-3
    assert m.info["fglinearization_max_abs_dev_B"] < 1e-3
    assert m.B[2, 0] < 0  # elevator trailing edge down pitches nose down (Cm_de < 0)


def test_cli_linearize_writes_a_model_file(tmp_path, monkeypatch, capsys):
    """``ftfc linearize`` handler: writes A, B, names, units, trim and the FGLinearization
    deviation; a wrong suffix is a LinearisationError (an FtfcError: exit 2 in ftfc.cli.main)."""
    import argparse

    from ftfc.cli.jsbsim import register_linearize
    from ftfc.core.errors import LinearisationError
    from ftfc.core.models import load_arrays

    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    parser = argparse.ArgumentParser(prog="ftfc")
    register_linearize(parser.add_subparsers())
    path = tmp_path / "lat.npz"
    args = parser.parse_args(["linearize", "--altitude-ft", "20000", "--kcas", "300",
                              "--yaw-damper", "on", "--segments", "1", "-o", str(path)])
    assert args.func(args) == 0
    m = LinearModel.load(path)
    np.testing.assert_allclose(m.A, A_REF, atol=6e-4, rtol=0)
    assert m.state_units == ("rad", "rad/s", "rad/s", "rad") and m.trim["kcas_kt"] == 300.0
    extra = load_arrays(path)
    assert float(extra["fglinearization_max_abs_dev_A"]) < 1e-3
    assert "FGLinearization cross-check" in capsys.readouterr().out
    args = parser.parse_args(["linearize", "--altitude-ft", "20000", "--kcas", "300",
                              "-o", str(tmp_path / "lat.csv")])
    with pytest.raises(LinearisationError, match=".mat or .npz"):
        args.func(args)
