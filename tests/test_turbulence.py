"""Robustness to the atmosphere on the real JSBSim B747 (issue 13, item 2).

* Calibration over the turbulence the user states: ``--set turbulence.severity=4`` flies the
  calibration runs in moderate turbulence and the thresholds file records it; ``--cusum`` adds
  the CUSUM levels to that file and a scenario with ``evaluation.cusum`` flies with them.
* One moderate-turbulence (Milspec 4) fault-free run at 20,000 ft / 300 KCAS without a false
  alarm, with the means chosen as the default (see the README, "Turbulence and slow faults").
* The side gust as an unknown input (``observers.unknown_input``): the B747's side-slip observer
  has no gust-decoupling UIO (one line naming the unobservable mode); ``gust_where_possible``
  decouples it in every other observer.
"""

from pathlib import Path

import pytest

from ftfc.analysis.calibration import Thresholds
from ftfc.core.errors import DesignError, ScenarioError
from ftfc.experiment.build import build_design
from ftfc.experiment.calibrate import calibrate
from ftfc.experiment.runner import run_scenario
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"


def test_calibration_in_stated_turbulence_records_it_and_calibrates_the_cusum(tmp_path):
    out = tmp_path / "thr.json"
    sets = {"turbulence.severity": 4, "simulation.duration_s": 10.0}
    th, path, table = calibrate(SC / "b747_nominal.toml", 2, output=out, workers=1,
                                progress=False, overrides=sets)
    assert path == out and len(table) == 2 and (table["status"] == "ok").all()
    back = Thresholds.load(out)
    assert back.conditions["turbulence_kind"] == "milspec"
    assert back.conditions["turbulence_severity"] == 4
    assert back.conditions["altitude_ft"] == 20000.0 and back.conditions["kcas"] == 300.0
    # the exposure it saw: a level calibrated on minutes need not hold for hours
    assert back.conditions["run_duration_s"] == 10.0
    assert back.conditions["flight_hours"] == pytest.approx(2 * 10.0 / 3600.0, abs=1e-4)
    assert not back.cusum_levels
    th2, _, _ = calibrate(SC / "b747_nominal.toml", 2, output=out, workers=1, progress=False,
                          overrides=sets, cusum=True)
    back = Thresholds.load(out)
    assert dict(back.values) == dict(th.values)  # the thresholds are kept
    assert back.cusum_reference == 0.5 and set(back.cusum_levels) == set(th.values)
    assert back.conditions["cusum_flight_hours"] == pytest.approx(2 * 10.0 / 3600.0, abs=1e-4)
    for name, level in back.cusum_levels.items():  # margin x the largest fault-free statistic
        peak = back.details[name]["cusum_max_peak_s"]
        assert level == pytest.approx(1.5 * max(peak, 1 / 120))
    # a scenario with the CUSUM on flies with these levels; another reference is refused
    sc = load_scenario(SC / "b747_nominal.toml").with_overrides(
        {**sets, "evaluation.thresholds_file": str(out), "evaluation.cusum": True})
    design, _ = build_design(sc)
    assert dict(design.evaluation.cusum_h) == dict(back.cusum_levels)
    with pytest.raises(ScenarioError, match="cusum_reference"):
        build_design(sc.with_overrides({"evaluation.cusum_reference": 0.3}))


def test_gust_decoupling_exists_everywhere_but_in_the_side_slip_observer():
    sc = load_scenario(SC / "b747_nominal.toml")
    with pytest.raises(DesignError, match=r"observer for 'beta'.*unobservable mode 0 \(mostly beta\)"):
        build_design(sc.with_overrides({"observers.unknown_input": "gust"}))
    design, info = build_design(sc.with_overrides({"observers.unknown_input": "gust_where_possible"}))
    sinfo = info["sensor_bank"]
    notes = str(sinfo)
    assert "not decoupled here" in notes
    for o in design.sensor_bank.observers + design.actuator_bank.observers:
        decoupled = o.info.n_unknown_inputs == (1 if o.bank == "sensor" else 2)
        assert decoupled == (o.name != "sensor:beta"), o.name


def test_moderate_turbulence_run_without_false_alarm_with_thresholds_calibrated_in_it():
    # 20,000 ft / 300 KCAS, Milspec 4, the scenario's seed, 120 s fault-free: with the
    # thresholds calibrated in severity 4 no residual fires; the same run with the thresholds of
    # light turbulence (severity 3) false-alarms (measured: scenarios/campaigns/turbulence.toml)
    sc = load_scenario(SC / "b747_turbulence.toml").with_overrides({"turbulence.severity": 4})
    s = run_scenario(sc).summary
    assert s["thresholds"] == dict(Thresholds.load(sc.thresholds_path()).values)
    assert "sev4" in sc.thresholds_path().name
    assert not s["diverged"] and not s["false_alarm"] and s["first_detection_step"] is None
    light = sc.with_overrides({"evaluation.thresholds_file":
                               "thresholds/turbulence/b747_{altitude_ft:.0f}_{kcas:.0f}_sev3.json"})
    assert run_scenario(light).summary["false_alarm"]
