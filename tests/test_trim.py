"""Trim of the real JSBSim B747 (composed with our FCS): checked state, failures in the user's words."""

from __future__ import annotations

import math

import pytest

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import compose_aircraft
from ftfc.core.errors import FtfcError, TrimError
from ftfc.plant.jsbsim.trim import FlightCondition, TrimPoint, trim


@pytest.fixture(scope="module")
def fdm(tmp_path_factory):
    return compose_aircraft(cache_dir=tmp_path_factory.mktemp("cache")).load()


def test_trim_20k_300_is_steady_level_gear_up(fdm):
    """20,000 ft / 300 KCAS trims level, gear up, with residual accelerations near zero.

    Reference values are JSBSim's own at this point (JSBSIM_NOTES.md: pitch trim about -0.19);
    tolerances are 2e-3 on Mach (ISA 20k ft, 300 KCAS is Mach 0.651) and 0.05 deg on alpha, which
    only catch a different trim, not solver noise.
    """
    tp = trim(fdm, FlightCondition(20000, 300))
    assert isinstance(tp, TrimPoint)
    assert tp.mach == pytest.approx(0.651, abs=2e-3)
    assert math.degrees(tp.alpha_rad) == pytest.approx(1.967, abs=0.05)
    assert tp.theta_rad == pytest.approx(tp.alpha_rad, abs=1e-6)  # level flight: gamma = 0
    assert tp.pitch_trim_cmd_norm == pytest.approx(-0.198, abs=5e-3)
    assert 0.3 < tp.throttle < 0.9
    assert tp.residual_accel_ft_s2 < 0.05 and tp.residual_angular_accel_rad_s2 < 1e-3
    assert jsb.get(fdm, jsb.GEAR_POS_NORM) == 0.0
    assert jsb.get(fdm, jsb.ALTITUDE) == pytest.approx(20000, abs=1.0)
    assert jsb.get(fdm, jsb.VC) == pytest.approx(300, abs=0.5)
    d = tp.as_dict()
    for key in ("altitude_ft", "kcas_kt", "mach", "alpha_rad", "theta_rad", "throttle_norm",
                "pitch_trim_cmd_norm", "vt_fps"):
        assert key in d and isinstance(d[key], float)
    assert d["altitude_ft"] == 20000.0 and d["kcas_kt"] == 300.0


def test_trim_flies_steady(fdm):
    """After trim, 5 s of free flight change altitude by < 5 ft and speed by < 0.5 kt."""
    trim(fdm, FlightCondition(20000, 300))
    for _ in range(600):
        fdm.run()
    assert jsb.get(fdm, jsb.ALTITUDE) == pytest.approx(20000, abs=5.0)
    assert jsb.get(fdm, jsb.VC) == pytest.approx(300, abs=0.5)


def test_trim_35k_400_fails_with_mach_and_jsbsim_words(fdm, capfd):
    """35,000 ft / 400 KCAS is Mach 1.12 (checked): TrimError, one line, nothing on stdout."""
    with pytest.raises(TrimError) as err:
        trim(fdm, FlightCondition(35000, 400))
    msg = str(err.value)
    assert "\n" not in msg
    assert "35,000 ft / 400 KCAS" in msg and "Mach 1.12" in msg
    assert "udot doesn't appear to be trimmable" in msg  # JSBSim's own words, captured
    assert "lower airspeed or altitude" in msg
    out, _ = capfd.readouterr()
    assert out == ""


def test_trim_after_failure_recovers(fdm):
    """A failed trim leaves the FDM usable: the next good condition trims normally."""
    with pytest.raises(TrimError):
        trim(fdm, FlightCondition(35000, 400))
    assert trim(fdm, FlightCondition(20000, 300)).mach == pytest.approx(0.651, abs=2e-3)


@pytest.mark.parametrize("kwargs", [dict(altitude_ft=-5, kcas=300), dict(altitude_ft=20000, kcas=900),
                                    dict(altitude_ft=20000, kcas=float("nan")),
                                    dict(altitude_ft=20000, kcas=300, gamma_deg=30)])
def test_flight_condition_validation(kwargs):
    with pytest.raises(TrimError) as err:
        FlightCondition(**kwargs)
    assert isinstance(err.value, FtfcError)


def test_flight_condition_is_frozen():
    c = FlightCondition(20000, 300)
    with pytest.raises(AttributeError):
        c.kcas = 250  # type: ignore[misc]
    assert c.gamma_rad == 0.0 and str(c) == "20,000 ft / 300 KCAS"


def test_cli_trim_prints_degrees_with_units(tmp_path, monkeypatch, capsys):
    """``ftfc trim`` handler: prints the trimmed state, angles in degrees, units labelled."""
    import argparse

    from ftfc.cli.jsbsim import register_trim

    monkeypatch.setenv("FTFC_CACHE_DIR", str(tmp_path))
    parser = argparse.ArgumentParser(prog="ftfc")
    register_trim(parser.add_subparsers())
    args = parser.parse_args(["trim", "--altitude-ft", "20000", "--kcas", "300"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "angle of attack" in out and "1.9668  [deg]" in out and "Mach" in out
    args = parser.parse_args(["trim", "--altitude-ft", "35000", "--kcas", "400"])
    with pytest.raises(TrimError, match="Mach 1.12"):
        args.func(args)
