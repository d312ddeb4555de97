"""Designs from elsewhere, the design axis of campaigns and the robustness map (issue 10, items
3-5), on the real JSBSim B747.

Measured (2026-12-21, these runs): the point design of 20,000 ft / 300 KCAS flown at 15,000 ft
/ 250 KCAS false-alarms within seconds of a bank doublet (residuals 1.3-1.8 x threshold, the
mismatch the issue measured), the design of the flown condition stays below 1; the assertions
below test the properties (keys, which model is flown, that the report's ratio is the
stored peak over the stored threshold, that designs share seeds), not those numbers.
"""

import json
import math
from pathlib import Path

import pytest

from ftfc.core.errors import ScenarioError
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
THRESHOLDS = str(ROOT / "scenarios" / "thresholds" / "b747_{altitude_ft:.0f}_{kcas:.0f}.json")
CAMPAIGNS = ROOT / "scenarios" / "campaigns"


@pytest.fixture(scope="module")
def nominal():
    return load_scenario(ROOT / "scenarios/b747_nominal.toml").with_overrides(
        {"evaluation.thresholds_file": THRESHOLDS, "simulation.duration_s": 3.0,
         "reference": [{"kind": "doublet", "start_s": 0.5, "amplitude_deg": 15.0,
                        "width_s": 1.0}]})


def test_a_design_from_elsewhere_keys_and_flies_as_the_design_made_there(nominal):
    from ftfc.experiment.build import build_model, design_key, flight_model
    from ftfc.experiment.runner import run_scenario

    there = nominal.with_overrides({"flight.altitude_ft": 15000.0, "flight.kcas": 250.0})
    away = nominal.with_overrides({"design.altitude_ft": 15000.0, "design.kcas": 250.0})
    # the key is the design's: not that of the flown condition's design, but that of the
    # design made at 15,000 / 250 (one design, whichever condition flies it)
    assert design_key(away) != design_key(nominal)
    assert design_key(away) == design_key(there)
    assert design_key(away.with_overrides({"design.kcas": 260.0})) != design_key(away)
    # the thresholds file is the design condition's
    assert away.thresholds_path().name == "b747_15000_250.json"
    model = build_model(away)
    assert model.trim["altitude_ft"] == 15000.0 and model.trim["kcas_kt"] == 250.0
    assert flight_model(away).trim["kcas_kt"] == 300.0  # what its linear twin flies
    s = run_scenario(away, twin=False).summary
    assert s["design_condition"] == {"altitude_ft": 15000.0, "kcas": 250.0, "gamma_deg": 0.0}
    assert s["trim"]["kcas_kt"] == 250.0  # the design's trim point
    assert abs(s["flight_envelope_seen"]["altitude_min_ft"] - 20000.0) < 200.0  # flown at [flight]
    # the observers see deviations from the flown trim; the design's lateral trim is symmetric
    # flight (all 0), and so is the flown one, to round-off
    assert max(abs(v) for v in s["flown_lateral_trim"].values()) < 1e-9
    # the robustness measure is the stored peak over the stored (constant) threshold
    ratio = s["residual_peak_over_threshold_before_fault"]
    for k, v in ratio.items():
        assert v == pytest.approx(s["residual_peak_before_fault"][k] / s["thresholds"][k],
                                  rel=1e-12)
    # the linear twin flies the aircraft linearised at [flight], not the design model: the same
    # seed flown with the design at home gives other residuals
    lin_away = run_scenario(away.in_mode("linear"), twin=False).summary
    lin_there = run_scenario(there.in_mode("linear"), twin=False).summary
    assert lin_away["residual_peak_before_fault"] != lin_there["residual_peak_before_fault"]


@pytest.mark.parametrize("over, words", [
    ({"design.altitude_ft": 15000.0}, "needs both altitude_ft and kcas"),
    ({"design.altitude_ft": 15000.0, "design.kcas": 250.0, "schedule.altitudes_ft": [15000.0],
      "schedule.kcas": [250.0, 300.0]}, "remove one"),
    ({"design.altitude_ft": 500.0, "design.kcas": 250.0}, "design.altitude_ft"),
])
def test_bad_designs_from_elsewhere_are_refused_in_one_line(nominal, over, words):
    with pytest.raises(ScenarioError, match=words) as exc:
        nominal.with_overrides(over)
    assert "\n" not in str(exc.value)


def test_an_untrimmable_design_condition_is_refused_in_one_line(nominal):
    from ftfc.experiment.build import build_model

    away = nominal.with_overrides({"design.altitude_ft": 35000.0, "design.kcas": 450.0})
    with pytest.raises(ScenarioError, match=r"\[design\] 35000 ft / 450 KCAS cannot be trimmed") as exc:
        build_model(away)
    assert "\n" not in str(exc.value)


def test_calibrate_refuses_a_design_from_elsewhere(tmp_path, nominal):
    from ftfc.experiment.calibrate import calibrate

    p = tmp_path / "away.toml"
    p.write_text(f'base = "{ROOT / "scenarios/b747_nominal.toml"}"\nname = "away"\n'
                 "[design]\naltitude_ft = 15000.0\nkcas = 250.0\n")
    with pytest.raises(ScenarioError, match="calibrate its thresholds at the design condition"):
        calibrate(p, 2, progress=False)


@pytest.mark.parametrize("name", ["robustness_map", "transitions", "transitions_quick",
                                  "accelerate_seeds"])
def test_shipped_campaigns_plan_and_each_design_flies_the_same_runs(name):
    from ftfc.experiment.campaign_file import load_campaign
    from ftfc.experiment.plan import plan_campaign

    plan = plan_campaign(load_campaign(CAMPAIGNS / f"{name}.toml"))
    js = [r for r in plan.runs if r.mode == "jsbsim"]
    by_design: dict = {}
    for r in js:
        ov = {k: v for k, v in r.overrides.items()
              if not k.startswith(("schedule.", "design."))}
        key = json.dumps(ov, sort_keys=True, default=str)  # seed and onset draw included
        by_design.setdefault(bool(r.overrides["schedule.enabled"]), set()).add(key)
    assert by_design[True] == by_design[False]  # the same runs, seed for seed
    if name.startswith("transitions"):
        # engine failures ride beside the banks' faults; faults.0 stays the banks' fault
        eo = [r for r in js if any(f.target == "engine" for f in r.scenario.faults)]
        assert eo and all(r.scenario.faults[-1].target == "engine" for r in eo)
        assert not any(r.twin_of in {e.run_id for e in eo} for r in plan.runs)


@pytest.mark.parametrize("text, words", [
    ('designs = [ { "flight.kcas" = 250.0 } ]', "design keys only"),
    ('group = [ { faults = [ { target = "sensor", component = "p", kind = "stuck" } ] } ]',
     "engine failures only"),
    ('group = [ { "flight.kcas" = 250.0 }, { "flight.kcas" = 250.0 } ]', "repeats"),
    ('group = [ { "flight.speed" = 250.0 } ]', "has no key 'speed'"),
])
def test_bad_design_and_group_axes_are_refused(tmp_path, text, words):
    from ftfc.experiment.campaign_file import load_campaign

    p = tmp_path / "c.toml"
    p.write_text(f'[campaign]\nname = "c"\nbase = "{ROOT / "scenarios/b747_nominal.toml"}"\n'
                 f"master_seed = 1\n[sweep]\n{text}\n")
    with pytest.raises(ScenarioError, match=words):
        load_campaign(p)


def test_transition_phases():
    from ftfc.report.campaign_robustness import phase_of, transition_end_s

    ov = {"flight.altitude_ft": 5000.0, "flight.kcas": 250.0,
          "manoeuvre": [{"kind": "altitude", "start_s": 40.0, "target_ft": 15000.0,
                         "rate_ft_min": 2500.0}]}
    assert transition_end_s(ov) == (40.0, 40.0 + 240.0 + 10.0)
    assert [phase_of(t, ov) for t in (25.0, 100.0, 300.0)] == ["before", "during", "after"]
    assert phase_of(5.0, {}) == "steady"


def test_the_robustness_map_of_a_tiny_campaign(tmp_path):
    from ftfc.experiment.campaign import run_campaign
    from ftfc.report.campaign_report import campaign_report

    p = tmp_path / "map.toml"
    p.write_text(f'''[campaign]
name = "tiny_map"
base = "{ROOT / "scenarios/b747_nominal.toml"}"
master_seed = 7
[set]
"simulation.duration_s" = 3.0
"evaluation.thresholds_file" = "{THRESHOLDS}"
reference = [ {{ kind = "doublet", start_s = 0.5, amplitude_deg = 15.0, width_s = 1.0 }} ]
"schedule.altitudes_ft" = [15000.0, 25000.0]
"schedule.kcas" = [250.0, 300.0]
[sweep]
flight = [ {{ altitude_ft = 20000.0, kcas = 300.0 }}, {{ altitude_ft = 15000.0, kcas = 250.0 }} ]
designs = [ {{ "schedule.enabled" = false, "design.altitude_ft" = 20000.0, "design.kcas" = 300.0 }},
            {{ "schedule.enabled" = true }} ]
[[faults]]
kind = "none"
''')
    res = run_campaign(p, tmp_path / "out", workers=1, progress=False)
    rep = campaign_report(res.folder)
    data = json.loads((Path(rep.folder) / "report.json").read_text())
    table = data["tables"]["robustness_map"]
    assert [r[:2] for r in table["rows"]] == [[15000.0, 250.0], [20000.0, 300.0]]
    assert all(isinstance(v, float) and math.isfinite(v) and v > 0 for r in table["rows"]
               for v in (r[2], r[4]))
    assert any(f["name"] == "robustness_map" for f in data["figures"])
    assert (Path(rep.folder) / "figures" / "robustness_map.png").stat().st_size > 1000
    assert data["robustness_map"]["designs"] == ["point 20,000 ft / 300 KCAS", "scheduled"]


def test_every_shipped_campaign_file_plans():
    """Each file under scenarios/campaigns/ (the commands the README names) validates and plans
    runs; e.g. aileron_loe25.toml: 10 seeds of the 25 % aileron loss in each half of its sweep."""
    from ftfc.experiment.campaign_file import load_campaign
    from ftfc.experiment.plan import plan_campaign

    files = sorted(CAMPAIGNS.glob("*.toml"))
    assert len(files) >= 14
    counts = {p.stem: len(plan_campaign(load_campaign(p)).runs) for p in files}
    assert all(n > 0 for n in counts.values()), counts
    assert counts["aileron_loe25"] == 20
    assert counts["cusum_light_hours"] == 24
