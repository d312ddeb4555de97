"""The composed JSBSim aircraft: nothing vendored, loads, segments and fault hooks act as stated.

Everything flies the real JSBSim B747 of the installed jsbsim package. Tolerances: with actuator
dynamics off the FCS is pure arithmetic on doubles, so effective deflections are compared to
1e-12 rad (round-off of a few additions and products); where an aero evaluation or FGLinearization
is involved the tolerance is stated at the assertion.
"""

from __future__ import annotations

import hashlib
import math
import re

import numpy as np
import pytest

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import CHANNELS, compose_aircraft, load_stock, manifest_path
from ftfc.core.errors import AircraftError
from ftfc.plant.jsbsim.trim import FlightCondition, trim

COND = FlightCondition(20000, 300)


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("aircraft-cache")


def _strip_fcs(text: str) -> str:
    return re.sub(r"<flight_control\b.*?</flight_control>", "", text, flags=re.S)


def test_no_vendored_jsbsim_files_and_only_fcs_replaced(cache):
    """aircraft/ holds our manifest only; the composed file is the installed B747 outside <flight_control>."""
    folder = manifest_path().parent
    for path in folder.rglob("*"):
        if path.is_file():
            text = path.read_text(errors="replace")
            assert "<aerodynamics" not in text and "<fdm_config" not in text, path
            assert path.suffix in {".toml", ".md", ".xml"}, path
    ac = compose_aircraft(cache_dir=cache)
    stock = jsb.stock_aircraft_xml("B747").read_text()
    assert _strip_fcs(ac.xml_path.read_text()) == _strip_fcs(stock)


def test_composition_is_cached_by_settings(cache):
    """Same settings -> same folder, file not rewritten; other settings -> another key."""
    a = compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=cache)
    mtime = a.xml_path.stat().st_mtime_ns
    b = compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=cache)
    assert (a.folder, a.key) == (b.folder, b.key) and b.xml_path.stat().st_mtime_ns == mtime
    c = compose_aircraft({"aileron": 3}, cache_dir=cache)
    assert c.key != a.key


def test_an_edited_or_damaged_cached_aircraft_is_composed_again(tmp_path, capfd):
    """The cached XML is checked against its recorded SHA-256: another actuator lag written into
    it, or a cut file, is never flown; it is composed again and one line on stderr says so."""
    a = compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=tmp_path)
    good = a.xml_path.read_bytes()
    record = (a.folder / "composition.json").read_text()
    assert hashlib.sha256(good).hexdigest() in record
    capfd.readouterr()
    a.xml_path.write_bytes(good.replace(b"<lag>15.0</lag>", b"<lag>5.0</lag>"))
    b = compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=tmp_path)
    assert b.xml_path.read_bytes() == good
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not match its recorded SHA-256" in err[0]
    a.xml_path.write_bytes(good[: len(good) // 2])  # torn
    fdm = compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=tmp_path).load()
    assert fdm is not None and a.xml_path.read_bytes() == good
    assert "composing it again" in capfd.readouterr().err


@pytest.mark.parametrize("n_ail, n_rud", [(1, 1), (3, 2)])
def test_segment_count_is_configurable(cache, n_ail, n_rud):
    """n segments exist as properties (0..n-1), segment n does not; defaults a_k = 1/n, e_k = 1."""
    ac = compose_aircraft({"aileron": n_ail, "rudder": n_rud}, cache_dir=cache)
    fdm = ac.load()
    for ch, n in (("aileron", n_ail), ("rudder", n_rud)):
        assert ac.n_segments(ch) == n
        for seg in ac.channel(ch).segments:
            assert jsb.get(fdm, seg.allocation) == pytest.approx(1.0 / n, abs=1e-15)
            assert jsb.get(fdm, seg.effectiveness) == 1.0
            assert jsb.has_property(fdm, seg.fail_zero)
        assert not jsb.has_property(fdm, jsb.SEG_ALLOCATION.format(channel=ch, k=n))


def test_bad_settings_raise_aircraft_error(cache):
    with pytest.raises(AircraftError, match="elevator"):
        compose_aircraft({"elevator": 2}, cache_dir=cache)
    with pytest.raises(AircraftError, match="1 to 8"):
        compose_aircraft({"aileron": 0}, cache_dir=cache)


@pytest.fixture(scope="module")
def instant(cache):
    """Two segments per channel, no actuator dynamics, trimmed at 20k/300."""
    ac = compose_aircraft({"aileron": 2, "rudder": 2}, actuator_dynamics=False, cache_dir=cache)
    fdm = ac.load()
    trim(fdm, COND)
    return ac, fdm


def _apply(fdm, ac, channel, cmd):
    jsb.put(fdm, ac.channel(channel).command, cmd)
    fdm.run()  # one FCS pass; instantaneous actuators


def _effective(fdm, ac, channel):
    return jsb.get(fdm, jsb.LEFT_AILERON_POS if channel == "aileron" else jsb.RUDDER_POS)


def _clear(fdm, ac):
    for ch in ac.channels:
        jsb.put(fdm, ch.command, 0.0)
        for s in ch.segments:
            jsb.put(fdm, s.allocation, 1.0 / ch.n_segments)
            jsb.put(fdm, s.bias, 0.0)
            jsb.put(fdm, s.effectiveness, 1.0)
            for flag in (s.fail_zero, s.fail_stuck, s.fail_hardover):
                jsb.put(fdm, flag, 0.0)


@pytest.mark.parametrize("channel", CHANNELS)
def test_fault_hooks_act_on_the_effective_deflection(instant, channel):
    """Allocation, LOE, bias and JSBSim's malfunction flags do what the FCS docstring says."""
    ac, fdm = instant
    seg0, seg1 = ac.channel(channel).segments
    cmd = 0.1  # rad, well inside each segment's clip of 0.175 rad
    trim_defl = _effective(fdm, ac, channel)  # ~1e-17 at a symmetric trim
    _clear(fdm, ac)
    _apply(fdm, ac, channel, cmd)
    assert _effective(fdm, ac, channel) - trim_defl == pytest.approx(cmd, abs=1e-12)
    if channel == "aileron":  # the roll table reads the left aileron; the right one mirrors it
        assert jsb.get(fdm, jsb.RIGHT_AILERON_POS) == pytest.approx(-_effective(fdm, ac, channel),
                                                                    abs=1e-15)
    # fail_zero (float) on one of two segments halves the effective deflection
    jsb.put(fdm, seg0.fail_zero, 1)
    _apply(fdm, ac, channel, cmd)
    assert _effective(fdm, ac, channel) - trim_defl == pytest.approx(cmd / 2, abs=1e-12)
    # re-allocating a = [0, 1] doubles the remaining segment and restores the command
    jsb.put(fdm, seg0.allocation, 0.0)
    jsb.put(fdm, seg1.allocation, 1.0)
    _apply(fdm, ac, channel, cmd)
    assert jsb.get(fdm, seg1.output) == pytest.approx(cmd, abs=1e-12)
    assert _effective(fdm, ac, channel) - trim_defl == pytest.approx(cmd, abs=1e-12)
    _clear(fdm, ac)
    # loss of effectiveness 0.5 on segment 0: 0.5*0.05 + 0.05
    jsb.put(fdm, seg0.effectiveness, 0.5)
    _apply(fdm, ac, channel, cmd)
    assert _effective(fdm, ac, channel) - trim_defl == pytest.approx(0.075, abs=1e-12)
    _clear(fdm, ac)
    # bias 0.02 rad at the segment command adds 0.02 rad
    jsb.put(fdm, seg0.bias, 0.02)
    _apply(fdm, ac, channel, cmd)
    assert _effective(fdm, ac, channel) - trim_defl == pytest.approx(cmd + 0.02, abs=1e-12)
    _clear(fdm, ac)
    # hardover: the segment goes to its clip (0.35/2) with the sign of its input
    jsb.put(fdm, seg0.fail_hardover, 1)
    _apply(fdm, ac, channel, -cmd)
    assert jsb.get(fdm, seg0.output) == pytest.approx(-0.175, abs=1e-12)
    _clear(fdm, ac)
    # stuck: the segment holds its last output while the command changes
    _apply(fdm, ac, channel, cmd)
    jsb.put(fdm, seg0.fail_stuck, 1)
    _apply(fdm, ac, channel, -cmd)
    assert jsb.get(fdm, seg0.output) == pytest.approx(cmd / 2, abs=1e-12)
    assert jsb.get(fdm, seg1.output) == pytest.approx(-cmd / 2, abs=1e-12)
    _clear(fdm, ac)
    _apply(fdm, ac, channel, 0.0)


def test_segment_clip_limits_the_channel_to_the_stock_range(instant):
    """n healthy segments together reach the stock +/-0.35 rad and no more."""
    ac, fdm = instant
    _clear(fdm, ac)
    _apply(fdm, ac, "aileron", 1.0)
    assert _effective(fdm, ac, "aileron") == pytest.approx(0.35, abs=1e-12)
    _apply(fdm, ac, "aileron", 0.0)


def test_actuator_dynamics_lag_and_rate_limit(cache):
    """With dynamics on, a 0.1 rad aileron step is rate limited first, then settles (lag)."""
    ac = compose_aircraft({"aileron": 2, "rudder": 2}, actuator_dynamics=True, cache_dir=cache)
    fdm = ac.load()
    trim(fdm, COND)
    ch = ac.channel("aileron")
    jsb.put(fdm, ch.command, 0.1)
    fdm.run()
    dt = fdm.get_delta_t()
    # each of 2 segments moves at most rate/2 per second: effective at most rate*dt after 1 step
    first = _effective(fdm, ac, "aileron")
    assert 0 < first <= ch.rate_limit_rad_s * dt * (1 + 1e-9)
    for _ in range(int(1.0 / dt)):
        fdm.run()
    # after 1 s (15 time constants of the lag) it has settled to the command
    assert _effective(fdm, ac, "aileron") == pytest.approx(0.1, abs=1e-6)


def test_stock_equivalence_of_the_composed_model(cache):
    """n = 1, yaw damper on, no dynamics: FGLinearization of composed and stock B747 agree.

    The same equations are evaluated in the same order, so the tolerance is round-off (1e-9).
    """
    ac = compose_aircraft({"aileron": 1, "rudder": 1}, yaw_damper=True, actuator_dynamics=False,
                          cache_dir=cache)
    mats = []
    for fdm in (ac.load(), load_stock("B747")):
        trim(fdm, COND)
        lin = jsb.fg_linearization(fdm)
        mats.append(lin)
    for key in ("A", "B", "C", "D"):
        np.testing.assert_allclose(mats[0][key], mats[1][key], rtol=0, atol=1e-9)
    # and the stock damper gain is there: A[r, r] of the damped aircraft is -0.638 (notes)
    assert mats[0]["A"][8, 8] == pytest.approx(-0.6383, abs=5e-4)


def test_loading_is_quiet(cache, capfd):
    """Composing and loading print nothing (JSBSIM_DEBUG=0, log records captured)."""
    ac = compose_aircraft({"aileron": 2}, cache_dir=cache)
    fdm = ac.load()
    trim(fdm, COND)
    out, _err = capfd.readouterr()
    assert out == ""
    assert math.isclose(fdm.get_delta_t(), 1 / 120)
