"""Manoeuvres that leave the trim point, and engine failures, on the real JSBSim B747.

Three groups: the reference profiles themselves (pure maths, exact), the scenario format (bad
input is one line naming the file and the key, checked before anything flies), and short
flights of the composed B747 (seconds, calm air): a climb and a speed change tracked by the
longitudinal hold, engine failures that make the rudder work.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftfc.core.errors import ScenarioError, SimulationError
from ftfc.core.faults import FaultSpec
from ftfc.core.manoeuvres import Manoeuvre, plan_profile
from ftfc.experiment.profiles import longitudinal_profile
from ftfc.experiment.scenarios import load_scenario
from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import compose_aircraft
from ftfc.plant.jsbsim.plant import HoldGains, JsbsimPlant
from ftfc.plant.jsbsim.trim import FlightCondition

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"
FPM = 1.0 / 60.0  # ft/s per ft/min


# -- the profiles ------------------------------------------------------------------------------
def test_profile_trapezoid_reaches_target_at_the_stated_rate():
    """A climb 20,000 -> 21,000 ft at 1,500 ft/min with 10 s corners: the rate never exceeds
    the stated one, builds up linearly over 10 s, the value is the integral of the rate (trapezoid
    rule on 1 ms samples: 1e-3 ft), and the target is reached at start + 1,000/25 + 10 s."""
    p = plan_profile([Manoeuvre("altitude", 5.0, 21000.0, 1500 * FPM, 10.0)], 20000.0, 300.0)
    t = np.arange(0.0, 80.0, 1e-3)
    h, hd = p.altitude(t)
    assert p.end_s == pytest.approx(5.0 + 1000.0 / 25.0 + 10.0)
    assert hd.max() == pytest.approx(25.0) and hd.min() == 0.0
    assert np.all(h[t < 5.0] == 20000.0) and np.all(h[t >= p.end_s] == 21000.0)
    assert hd[np.searchsorted(t, 10.0)] == pytest.approx(12.5, abs=1e-2)  # half-way up the ramp
    integral = 20000.0 + np.concatenate([[0.0], np.cumsum(0.5 * (hd[1:] + hd[:-1]) * 1e-3)])
    assert np.abs(integral - h).max() < 1e-3
    v, vd = p.airspeed(t)  # untouched
    assert np.all(v == 300.0) and np.all(vd == 0.0)


def test_profile_triangle_sharp_corners_and_sequences():
    """Too small a change for the full rate gives a triangle (peak sqrt(d r / T)); T = 0 gives a
    pure ramp; manoeuvres of one kind follow each other, each from the last target."""
    p = plan_profile([Manoeuvre("airspeed", 0.0, 302.0, 1.0, 10.0)], 20000.0, 300.0)
    v, vd = p.airspeed(np.linspace(0.0, 30.0, 30001))
    assert vd.max() == pytest.approx(math.sqrt(2.0 * 1.0 / 10.0), rel=1e-3) and v[-1] == 302.0
    ramp = plan_profile([Manoeuvre("airspeed", 1.0, 290.0, 2.0, 0.0)], 20000.0, 300.0)
    v, vd = ramp.airspeed(np.array([0.5, 1.0, 3.0, 5.99, 6.0, 9.0]))
    assert np.allclose(v, [300.0, 300.0, 296.0, 290.02, 290.0, 290.0]) and vd[2] == -2.0
    seq = plan_profile([Manoeuvre("altitude", 0.0, 21000.0, 50.0, 0.0),
                        Manoeuvre("airspeed", 0.0, 310.0, 1.0, 0.0),
                        Manoeuvre("altitude", 30.0, 20500.0, 25.0, 0.0)], 20000.0, 300.0)
    h, _ = seq.altitude(np.array([20.0, 30.0, 40.0, 60.0]))
    assert np.allclose(h, [21000.0, 21000.0, 20750.0, 20500.0])
    assert seq.lowest_altitude_ft == 20000.0 and seq.end_s == pytest.approx(50.0)
    s = seq.sample(0.5)
    assert s["altitude_ft"].size == 101 and s["kcas"][-1] == 310.0


@pytest.mark.parametrize("mans, words", [
    ([Manoeuvre("altitude", 0.0, 25000.0, 25.0), Manoeuvre("altitude", 30.0, 20000.0, 25.0)],
     "manoeuvre[2].start_s = 30 is before manoeuvre[1] reaches its target"),
    ([Manoeuvre("airspeed", 0.0, 300.0, 1.0)], "manoeuvre[1].target_kcas = 300 is where"),
])
def test_profile_refuses_overlaps_and_no_change(mans, words):
    with pytest.raises(ScenarioError, match=None) as exc:
        plan_profile(mans, 20000.0, 300.0)
    assert words in str(exc.value)


# -- the scenario format -----------------------------------------------------------------------
CLIMB = """
[[manoeuvre]]
kind = "altitude"
start_s = 10.0
target_ft = 21000.0
rate_ft_min = 1500.0
"""


def _nominal_with(tmp_path, text: str, name: str = "bad.toml") -> Path:
    path = tmp_path / name
    thresholds = SC / "thresholds" / "b747_{altitude_ft:.0f}_{kcas:.0f}.json"
    path.write_text(f'base = "{SC / "b747_nominal.toml"}"\nname = "t"\n' + text
                    + f'\n[evaluation]\nthresholds_file = "{thresholds}"\n')
    return path


def test_scenario_manoeuvres_parse_into_the_profile(tmp_path):
    """File units (ft/min, kt/s) become per-second rates; the profile starts at [flight]."""
    sc = load_scenario(_nominal_with(tmp_path, CLIMB + """
[[manoeuvre]]
kind = "airspeed"
start_s = 20.0
target_kcas = 280.0
rate_kt_s = 0.5
transition_s = 0.0
""", "ok.toml"))
    p = longitudinal_profile(sc)
    assert p.altitude_ft == 20000.0 and p.kcas == 300.0
    assert p.manoeuvres[0].rate_per_s == pytest.approx(25.0)
    assert p.manoeuvres[1] == Manoeuvre("airspeed", 20.0, 280.0, 0.5, 0.0)
    assert p.airspeed(np.array([60.0]))[0][0] == 280.0


@pytest.mark.parametrize("text, words", [
    (CLIMB.replace('"altitude"', '"heading"'), "manoeuvre[1].kind = 'heading'"),
    (CLIMB.replace("target_ft = 21000.0\n", ""), "manoeuvre[1] (kind = 'altitude') needs target_ft"),
    (CLIMB.replace("target_ft", "target_kcas"), "manoeuvre[1].target_kcas belongs to kind = 'airspeed'"),
    (CLIMB.replace("21000.0", "50000.0"), "manoeuvre[1].target_ft = 50000 is outside 1000..45000"),
    (CLIMB.replace("1500.0", "-1500.0"), "manoeuvre[1].rate_ft_min = -1500 must be positive"),
    (CLIMB.replace("1500.0", "9000.0"), "manoeuvre[1].rate_ft_min = 9000 must be positive and at most 6000"),
    (CLIMB.replace("10.0", "500.0"), "manoeuvre[1].start_s = 500 is not before the end of the run"),
    (CLIMB.replace("rate_ft_min", "speed_ft_min"), "unknown key 'speed_ft_min'"),
    (CLIMB + CLIMB.replace("21000.0", "20000.0").replace("10.0", "40.0"),
     "manoeuvre[2].start_s = 40 is before manoeuvre[1] reaches its target (at 60.0 s)"),
    ("[flight]\ngamma_deg = -2.0\n" + CLIMB, "an altitude manoeuvre starts from level trimmed flight"),
    ('[[faults]]\ntarget = "engine"\ncomponent = "engine_5"\nkind = "out"\nonset_s = 5.0\n',
     "component = 'engine_5'; the B747 has engine_1 .. engine_4"),
    ('[[faults]]\ntarget = "engine"\ncomponent = "engine_1"\nkind = "hardover"\nonset_s = 5.0\n',
     "faults[1].kind = 'hardover' is not an engine fault kind"),
    ('[[faults]]\ntarget = "engine"\ncomponent = "engine_1"\nkind = "out"\nonset_s = 5.0\n'
     "magnitude = 0.5\n", "an engine fault takes no segment or magnitude"),
    ('[[faults]]\ntarget = "engine"\ncomponent = "engine_1"\nkind = "out"\nonset_s = 0.0\n',
     "an engine fault needs an onset after the start"),
    ('mode = "linear"\n[[faults]]\ntarget = "engine"\ncomponent = "engine_1"\nkind = "out"\n'
     "onset_s = 5.0\n", "an engine fault needs mode = 'jsbsim'"),
])
def test_bad_manoeuvres_and_engine_faults_name_file_and_key(tmp_path, text, words):
    path = _nominal_with(tmp_path, text)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and words in msg and "\n" not in msg


def test_cli_bad_manoeuvre_is_one_line_exit_2(tmp_path):
    path = _nominal_with(tmp_path, CLIMB.replace("1500.0", "0.0"))
    proc = subprocess.run([sys.executable, "-m", "ftfc.cli", "run", str(path), "-o",
                           str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ftfc: error:")
    assert "manoeuvre[1].rate_ft_min = 0 must be positive" in lines[0]


def test_engine_fault_spec():
    f = FaultSpec("engine", "engine_4", "stuck", 3.0)
    assert f.name == "engine:engine_4" and f.engine_index == 3
    for bad in (("engine", "engine_0", "out"), ("engine", "left", "out"), ("engine", "engine_01", "out"),
                ("engine", "engine_1", "float"), ("propeller", "engine_1", "out")):
        with pytest.raises(ScenarioError):
            FaultSpec(*bad, 3.0)


def test_shipped_manoeuvre_scenarios_load():
    for name in ("b747_climb", "b747_accelerate", "b747_engine_out"):
        sc = load_scenario(SC / f"{name}.toml")
        assert sc.mode == "jsbsim" and sc.raw["base"] == "b747_nominal.toml"
    assert longitudinal_profile(load_scenario(SC / "b747_climb.toml")).altitude(
        np.array([200.0]))[0][0] == 24000.0
    f = load_scenario(SC / "b747_engine_out.toml").faults[0]
    assert (f.target, f.component, f.kind, f.onset_s) == ("engine", "engine_1", "out", 30.0)


# -- flying the real JSBSim B747 -----------------------------------------------------------------
@pytest.fixture(scope="module")
def aircraft(tmp_path_factory):
    return compose_aircraft({"aileron": 2, "rudder": 2}, cache_dir=tmp_path_factory.mktemp("cache"))


def _fly(plant: JsbsimPlant, seconds: float, wings_level: bool = True) -> np.ndarray:
    """Fly ``seconds`` (a simple roll/yaw damper law keeps the wings level); rows of time,
    altitude, climb rate, KCAS, beta, phi and the effective rudder and aileron."""
    f, x = plant.fdm, np.zeros(4)
    out = np.zeros((int(round(seconds / plant.dt_s)), 8))
    for i in range(out.shape[0]):
        if wings_level:
            plant.lateral_state(x)
            plant.set_lateral_command(-1.0 * x[3] - 1.0 * x[1], 1.0 * x[2])
        assert plant.step(), plant.failure_reason
        out[i] = (plant.time_s, plant.altitude_ft, f["velocities/h-dot-fps"], plant.kcas,
                  f["aero/beta-rad"], f["attitude/phi-rad"], plant.rudder_rad, plant.aileron_rad)
    return out


def test_short_climb_is_tracked(aircraft):
    """20,000 -> 20,600 ft at 2,000 ft/min from 2 s, 10 s corners (0.1 g), calm air. Measured:
    altitude within 9 ft of the reference, vertical speed within 230 ft/min (the flight path
    lags the attitude at the corners), KCAS within 1.1 kt, 2 ft short 10 s after the
    reference arrived, no lateral motion at all; the bounds are about twice that."""
    man = [Manoeuvre("altitude", 2.0, 20600.0, 2000 * FPM, 10.0)]
    plant = JsbsimPlant(aircraft, FlightCondition(20000, 300), manoeuvres=man)
    r = _fly(plant, 40.0)
    h_ref, hd_ref = plant.profile.altitude(r[:, 0] - plant.start_time_s)
    assert plant.profile.end_s == pytest.approx(30.0)
    assert np.abs(r[:, 1] - h_ref).max() < 20.0
    assert np.abs(r[:, 2] - hd_ref).max() * 60 < 400.0
    assert np.abs(r[:, 3] - 300.0).max() < 2.0
    assert r[-1, 1] == pytest.approx(20600.0, abs=5.0)
    assert np.abs(r[:, 4]).max() < 1e-4 and np.abs(r[:, 5]).max() < 1e-4  # symmetric: no coupling


def test_short_speed_change_is_tracked(aircraft):
    """300 -> 312 KCAS at 1 kt/s from 2 s, back to 304 from 25 s (5 s corners), calm air.
    Measured: KCAS within 0.83 kt of the reference, altitude within 2.7 ft, 0.24 kt short 7 s
    after the reference arrived; bounds about twice that."""
    man = [Manoeuvre("airspeed", 2.0, 312.0, 1.0, 5.0), Manoeuvre("airspeed", 25.0, 304.0, 1.0, 5.0)]
    plant = JsbsimPlant(aircraft, FlightCondition(20000, 300), manoeuvres=man)
    r = _fly(plant, 45.0)
    v_ref, _ = plant.profile.airspeed(r[:, 0] - plant.start_time_s)
    assert np.abs(r[:, 3] - v_ref).max() < 1.5
    assert np.abs(r[:, 1] - 20000.0).max() < 6.0
    assert r[-1, 3] == pytest.approx(304.0, abs=0.5)


def _engine_out(aircraft, k: int, kind: str, seconds: float = 30.0):
    plant = JsbsimPlant(aircraft, FlightCondition(20000, 300))
    before = _fly(plant, 1.0)
    thrust0 = [plant.engine_thrust_lbs(j) for j in range(plant.n_engines)]
    plant.inject_engine_fault(k, kind)
    after = _fly(plant, seconds)
    return plant, before, after, thrust0


def test_engine_out_yaws_and_the_autothrottle_drives_the_others(aircraft):
    """Engine 1 (left outboard) cut off at 20,000 ft / 300 KCAS: its thrust is 0 from the next
    frame and stays 0, the three others make up the thrust (measured 17,500 lbf each, from
    11,300), the speed holds within 2 kt (measured 1.1); with only a yaw damper on the rudder
    the aircraft settles in a sideslip toward the dead engine (beta > 0, measured 1.2 deg)."""
    plant, _, after, thrust0 = _engine_out(aircraft, 0, "out")
    assert plant.engine_thrust_lbs(0) == 0.0 and plant.n_engines == 4
    # really out, not idling: no fuel, the core windmills (measured N2 19 %, from 84 %)
    assert jsb.get(plant.fdm, jsb.ENGINE_FUEL_FLOW.format(k=0)) == 0.0
    assert jsb.get(plant.fdm, jsb.ENGINE_N2.format(k=0)) < 25.0
    assert jsb.get(plant.fdm, jsb.ENGINE_RUNNING.format(k=0)) == 0.0
    others = [plant.engine_thrust_lbs(j) for j in (1, 2, 3)]
    assert min(others) > 1.2 * thrust0[1]
    assert np.abs(after[:, 3] - 300.0).max() < 2.0
    assert after[-120:, 4].mean() > math.radians(0.5)
    assert plant.engine_faults == {0: "out"} and plant.hold.released == {0}


def test_engine_stuck_ignores_the_autothrottle(aircraft):
    """Engine 2 stuck during a deceleration at 1 kt/s: its throttle stays at the onset value
    (the trim's 0.60) while the autothrottle pulls the others back (measured: to idle)."""
    plant = JsbsimPlant(aircraft, FlightCondition(20000, 300),
                        manoeuvres=[Manoeuvre("airspeed", 3.0, 290.0, 1.0, 2.0)])
    _fly(plant, 2.0)
    plant.inject_engine_fault(1, "stuck")
    held = plant.throttle_position(1)
    _fly(plant, 10.0)
    assert plant.throttle_position(1) == held
    assert plant.throttle_position(0) < held - 0.05
    assert plant.throttle_position(0) == plant.throttle_position(2) == plant.throttle_position(3)


def test_hold_gains_and_state(aircraft):
    for bad in ({"k_h": -1e-4}, {"kcas_tau_s": 0.0}, {"k_v": float("nan")}, {"qbar_ref_psf": 0.0}):
        with pytest.raises(SimulationError):
            HoldGains(**bad)
    plant = JsbsimPlant(aircraft, FlightCondition(20000, 300),
                        manoeuvres=[Manoeuvre("altitude", 0.0, 20100.0, 10.0, 0.0)])
    assert plant.hold.state()["altitude_ref_ft"] == 20000.0
    for _ in range(121):
        plant.step()
    st = plant.hold.state()  # the reference of the step from 1 s: 20,010 ft climbing at 10 ft/s
    assert st["altitude_ref_ft"] == pytest.approx(20010.0) and st["hdot_ref_fps"] == 10.0
    assert st["throttle"] == plant.hold.throttle == plant.throttle_position(2)


def test_engine_fault_refusals(aircraft):
    plant = JsbsimPlant(aircraft, FlightCondition(20000, 300))
    with pytest.raises(SimulationError, match="before the first step"):
        plant.inject_engine_fault(0, "out")  # JSBSim's end-of-trim frame would clear it
    assert plant.step()
    for k, kind in ((4, "out"), (-1, "out"), (True, "out"), (0, "flameout")):
        with pytest.raises(SimulationError):
            plant.inject_engine_fault(k, kind)
    with pytest.raises(SimulationError, match="longitudinal_hold"):
        JsbsimPlant(aircraft, FlightCondition(20000, 300), longitudinal_hold=False,
                    manoeuvres=[Manoeuvre("airspeed", 1.0, 310.0, 1.0)])


def test_engine_out_makes_the_lateral_lqr_use_the_rudder():
    """The shipped engine-out scenario, shortened (onset at 5 s, 35 s, calm air, no sensor
    noise), with the lateral LQR and both banks flying: a steady rudder of -0.97 deg and aileron
    of +0.97 deg over the last 5 s (measured 2026-12-15; before the failure both are 0.000 deg),
    the mirror image for engine 4, and no detection (the largest residual reaches 0.52 of its
    threshold: the banks see an unknown yaw moment). Bounds 0.6 and 1.3 deg: a third either side."""
    from ftfc.experiment.build import build_jsbsim_run, build_plant, cached_design
    from ftfc.loop.jsbsim import fly_jsbsim

    base = load_scenario(SC / "b747_engine_out.toml")
    quiet = {"simulation.duration_s": 35.0, "faults.0.onset_s": 5.0, "turbulence.kind": "none",
             "sensors.noise_std_deg": None, "reference": []}
    for comp, sign in (("engine_1", -1.0), ("engine_4", 1.0)):
        sc = base.with_overrides({**quiet, "faults.0.component": comp})
        design, _ = cached_design(sc)
        batch, extra, reason = fly_jsbsim(build_jsbsim_run(sc, design, None, (sc.faults[0],)),
                                          build_plant(sc, design))
        assert reason is None
        u = batch.series["u_eff"][-600:, 0, :]  # the last 5 s
        rudder, aileron = np.degrees(u[:, 1].mean()), np.degrees(u[:, 0].mean())
        assert 0.6 < sign * rudder < 1.3 and 0.6 < -sign * aileron < 1.3, (comp, rudder, aileron)
        assert batch.first_detection_step[0] < 0


def test_descent_beyond_the_altitude_loss_limit_is_not_a_divergence(tmp_path):
    """A commanded descent of 2,500 ft at 2,500 ft/min with the nominal's
    max_altitude_loss_ft = 2,000: the loop measures the loss below the lowest reference
    altitude, so the run is no divergence, and the hold gets there (within 20 ft; measured 3)."""
    from ftfc.experiment.build import build_jsbsim_run, build_plant, cached_design
    from ftfc.loop.jsbsim import fly_jsbsim

    sc = load_scenario(_nominal_with(tmp_path, """
[simulation]
duration_s = 75.0
[turbulence]
kind = "none"
[[manoeuvre]]
kind = "altitude"
start_s = 1.0
target_ft = 17500.0
rate_ft_min = 2500.0
transition_s = 5.0
""", "descent.toml"))
    assert sc.section("simulation")["max_altitude_loss_ft"] == 2000.0
    design, _ = cached_design(sc)
    batch, extra, reason = fly_jsbsim(build_jsbsim_run(sc, design, None), build_plant(sc, design))
    assert reason is None
    assert extra["altitude_ft"][-1] == pytest.approx(17500.0, abs=20.0)


def test_the_hold_inside_the_loops_compiled_call_flies_as_the_plants_own_step():
    """The JSBSim driver updates the longitudinal hold inside its compiled per-sample call
    (its inputs read with the loop's); the plant's own step updates it from Python. Both are
    :func:`ftfc.plant.jsbsim.hold.hold_update`: replaying a closed-loop climb's channel
    commands through ``plant.step()`` on a fresh plant of the same seed gives the same
    altitude, airspeed and Mach at every sample, bit for bit, and the same hold state at the
    end (a wrong offset of an input or a command would not)."""
    from ftfc.experiment.build import build_jsbsim_run, build_plant, cached_design
    from ftfc.loop.jsbsim import fly_jsbsim

    sc = load_scenario(SC / "b747_climb.toml").with_overrides(
        {"simulation.duration_s": 20.0, "manoeuvre.0.start_s": 2.0})
    design, _ = cached_design(sc)
    flown = build_plant(sc, design)
    batch, extra, reason = fly_jsbsim(build_jsbsim_run(sc, design, None), flown)
    assert reason is None
    u = batch.series["u_cmd"][:, 0, :]
    plant = build_plant(sc, design)
    set_ail, set_rud = plant.command_setters()
    n = u.shape[0]
    air = np.zeros((n, 3))
    for k in range(n):
        air[k] = plant.altitude_ft, plant.kcas, plant.mach
        set_ail(u[k, 0])
        set_rud(u[k, 1])
        assert plant.step()
    assert np.array_equal(air, np.column_stack([extra["altitude_ft"], extra["kcas"], extra["mach"]]))
    assert abs(air[-1, 0] - air[0, 0]) > 50.0  # it climbs: the references change
    assert plant.hold.state() == flown.hold.state()
