"""The JSBSim plant: trimmed start, seeded turbulence, faults, the longitudinal hold, failure.

All runs fly the real JSBSim B747 (composed, with actuator dynamics) for a few seconds to two
minutes of simulated time; JSBSim runs ~100k steps/s here, so the whole file takes seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ftfc.plant.jsbsim.aircraft import compose_aircraft
from ftfc.core.errors import SimulationError
from ftfc.plant.jsbsim.plant import HoldGains, JsbsimPlant, Turbulence
from ftfc.plant.jsbsim.trim import FlightCondition

COND = FlightCondition(20000, 300)


@pytest.fixture(scope="module")
def aircraft(tmp_path_factory):
    return compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=tmp_path_factory.mktemp("cache"))


def _history(plant: JsbsimPlant, seconds: float) -> np.ndarray:
    n = int(round(seconds / plant.dt_s))
    out = np.zeros((n, 4))
    for i in range(n):
        assert plant.step(), plant.failure_reason
        plant.lateral_state(out[i])
    return out


def test_construction_trims_and_steps_at_120_hz(aircraft):
    plant = JsbsimPlant(aircraft, COND)
    assert plant.dt_s == pytest.approx(1 / 120)
    assert plant.trim_point.mach == pytest.approx(0.651, abs=2e-3)
    t0 = plant.time_s
    for _ in range(120):
        assert plant.step()
    assert plant.time_s == pytest.approx(t0 + 1.0, abs=1e-9)
    assert plant.altitude_ft == pytest.approx(20000, abs=2.0)
    assert plant.kcas == pytest.approx(300, abs=0.2)
    x = plant.lateral_state(np.empty(4))
    assert np.abs(x).max() < 1e-6  # calm air, no command: stays wings level at trim


def test_same_seed_bit_identical_different_seed_differs(aircraft):
    """10 s of Milspec turbulence: same seed -> identical bits; seeds 0 and 1 differ (JSBSim's
    generator maps its own seeds 0 and 1 to one stream, hence the plant's seed + 1); a reset
    with a seed reproduces a new plant exactly."""
    turb = Turbulence("milspec", severity=4, windspeed_20ft_fps=30.0)
    a = _history(JsbsimPlant(aircraft, COND, seed=0, turbulence=turb), 10.0)
    b = _history(JsbsimPlant(aircraft, COND, seed=0, turbulence=turb), 10.0)
    c = _history(JsbsimPlant(aircraft, COND, seed=1, turbulence=turb), 10.0)
    assert np.array_equal(a, b)
    assert np.abs(a - c).max() > 1e-3  # turbulence alone moves beta by ~1e-2 rad
    p = JsbsimPlant(aircraft, COND, seed=5, turbulence=turb)
    _history(p, 2.0)
    p.inject_actuator_fault("aileron", 0, "stuck")
    p.reset(seed=0)
    assert np.array_equal(_history(p, 10.0), a)


@pytest.mark.parametrize("kind", ["milspec", "tustin"])
def test_turbulence_excites_the_lateral_axis(aircraft, kind):
    """Moderate turbulence (severity 4, 30 ft/s): beta RMS of order 1e-2 rad (notes: 0.012)."""
    h = _history(JsbsimPlant(aircraft, COND, seed=3, turbulence=Turbulence(kind, 4, 30.0)), 20.0)
    rms_beta = h[:, 0].std()
    assert 2e-3 < rms_beta < 5e-2


def test_actuator_faults_through_the_plant(aircraft):
    """float on one of two aileron segments halves the effective deflection once the actuators
    have settled (1 s = 15 lag time constants, hence 1e-5 rad); allocation [0, 1] restores it."""
    plant = JsbsimPlant(aircraft, COND, longitudinal_hold=True)
    seg = np.zeros(2)
    cmd = 0.02

    def settle():
        for _ in range(120):
            plant.set_lateral_command(cmd, 0.0)
            assert plant.step()

    a0 = plant.aileron_rad
    settle()
    assert plant.aileron_rad - a0 == pytest.approx(cmd, abs=1e-5)
    plant.inject_actuator_fault("aileron", 0, "float")
    settle()
    assert plant.aileron_rad - a0 == pytest.approx(cmd / 2, abs=1e-5)
    plant.set_allocation("aileron", [0.0, 1.0])
    settle()
    plant.segment_outputs("aileron", seg)
    assert seg[0] == pytest.approx(0.0, abs=1e-9)  # fail_zero goes to 0 through the lag
    assert seg[1] - a0 == pytest.approx(cmd, abs=1e-5)
    plant.clear_actuator_faults()
    plant.reset_allocation()
    plant.inject_actuator_fault("rudder", 1, "loe", 0.5)
    plant.inject_actuator_fault("rudder", 0, "bias", 0.01)
    for _ in range(120):
        plant.set_lateral_command(0.0, 0.0)
        assert plant.step()
    assert plant.rudder_rad == pytest.approx(0.01, abs=1e-4)
    for bad in (("elevator", 0, "stuck"), ("aileron", 2, "stuck"), ("aileron", 0, "jam"),
                ("aileron", 0, "loe")):
        with pytest.raises(SimulationError):
            plant.inject_actuator_fault(*bad)


def _bank_doublets(plant: JsbsimPlant, seconds: float, bank_deg: float) -> tuple[float, float]:
    """Fly +/-bank_deg every 20 s with a simple PD roll law and r-feedback on the rudder;
    return the largest |altitude - trim| [ft] and |kcas - trim| [kt]."""
    x = np.zeros(4)
    dh = dv = 0.0
    h0, v0 = plant.condition.altitude_ft, plant.condition.kcas
    for i in range(int(seconds / plant.dt_s)):
        t = i * plant.dt_s
        phi_cmd = 0.0 if t < 10 else math.radians(bank_deg) * (1 if int((t - 10) // 20) % 2 == 0 else -1)
        plant.lateral_state(x)
        plant.set_lateral_command(1.0 * (phi_cmd - x[3]) - 1.0 * x[1], 1.0 * x[2])
        assert plant.step(), plant.failure_reason
        dh = max(dh, abs(plant.altitude_ft - h0))
        dv = max(dv, abs(plant.kcas - v0))
    assert abs(math.degrees(x[3])) == pytest.approx(bank_deg, abs=2.0)  # it did bank
    return dh, dv


def test_longitudinal_hold_keeps_trim_through_bank_doublets(aircraft):
    """120 s of +/-20 deg bank doublets in calm air: altitude within 60 ft, speed within 1 kt
    (measured ~25 ft and ~0.2 kt; the bounds leave margin for other conditions' tuning)."""
    dh, dv = _bank_doublets(JsbsimPlant(aircraft, COND), 120.0, 20.0)
    assert dh < 60.0 and dv < 1.0


def test_without_the_hold_the_aircraft_drifts(aircraft):
    """The same manoeuvre without the hold loses far more altitude: the hold is doing the work."""
    dh, _ = _bank_doublets(JsbsimPlant(aircraft, COND, longitudinal_hold=False), 60.0, 20.0)
    assert dh > 150.0


def test_step_reports_a_non_finite_state(aircraft):
    """A NaN command makes the state NaN: step() returns False with the reason, and stays False."""
    plant = JsbsimPlant(aircraft, COND)
    assert plant.step()
    plant.set_lateral_command(float("nan"), 0.0)
    ok = True
    for _ in range(5):
        ok = plant.step()
        if not ok:
            break
    assert not ok and "non-finite" in plant.failure_reason
    assert not plant.step()


def test_bad_settings():
    with pytest.raises(SimulationError):
        Turbulence("culp")
    with pytest.raises(SimulationError):
        Turbulence("milspec", severity=9)
    with pytest.raises(SimulationError):
        HoldGains() and JsbsimPlant(object(), COND)  # type: ignore[arg-type]


def test_hardover_kinds(aircraft):
    """JSBSim's fail_hardover follows the sign of the segment input every frame; a directed
    hardover (value=+1) runs to the + stop at the segment rate limit and stays against the
    command. 2 s covers 0.175 rad at 22.5 deg/s (0.45 s) plus the lag settling; 1e-4 rad."""
    plant = JsbsimPlant(aircraft, COND)
    seg = np.zeros(2)
    lim = aircraft.channel("aileron").limit_rad / 2
    plant.inject_actuator_fault("aileron", 0, "hardover")
    for cmd in (0.01, -0.01):
        for _ in range(240):
            plant.set_lateral_command(cmd, 0.0)
            assert plant.step()
        plant.segment_outputs("aileron", seg)
        assert seg[0] == pytest.approx(math.copysign(lim, cmd), abs=1e-4)
    plant.clear_actuator_faults()
    plant.inject_actuator_fault("aileron", 0, "hardover", +1)
    for _ in range(240):
        plant.set_lateral_command(-0.02, 0.0)
        assert plant.step()
    plant.segment_outputs("aileron", seg)
    assert seg[0] == pytest.approx(lim, abs=1e-4)
