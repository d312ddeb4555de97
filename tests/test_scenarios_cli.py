"""Scenario files and the command line: bad input is one line, exit status 2, no traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from ftfc.core.errors import ScenarioError
from ftfc.experiment.profiles import reference_profile
from ftfc.experiment.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "scenarios/paper_sensor_fault.toml").read_text()


def _ftfc(*args):
    return subprocess.run([sys.executable, "-m", "ftfc.cli", *args], capture_output=True, text=True)


@pytest.mark.parametrize("change, words", [
    (("dt_s = 0.01", "dtt_s = 0.01"), "[simulation]: unknown key 'dtt_s'"),
    (("dt_s = 0.01", "dt_s = -0.01"), "simulation.dt_s = -0.01 must be > 0"),
    (('kind = "bias"', 'kind = "explode"'), "faults[1].kind = 'explode' is not a sensor fault kind"),
    (("onset_step = 600", "onset_step = 6000"), "onset_step = 6000 (onset 60 s) is not before the end"),
    (('gain = "paper"', 'gain = "pid"'), "controller.gain = 'pid'"),
    (("thresholds = { sensor = 0.07, actuator = 0.005 }", "thresholds = { sensor = -1 }"),
     "evaluation.thresholds.sensor = -1"),
    (('source = "paper"', 'source = "wind tunnel"'), "model.source = 'wind tunnel'"),
    (("[observers]", "[observer]"), "unknown key or section 'observer'"),
])
def test_bad_scenarios_name_file_and_key(tmp_path, change, words):
    path = tmp_path / "bad.toml"
    path.write_text(PAPER.replace(*change, 1))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert str(path) in str(exc.value) and words in str(exc.value)


def test_cli_bad_scenario_is_one_line_exit_2(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(PAPER.replace("iterations = 1000", "iterations = 'many'"))
    proc = _ftfc("run", str(path), "-o", str(tmp_path / "out"))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ftfc: error:") and "iterations" in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("args, words", [
    (("run", "no/such/file.toml", "-o", "x"), "no such scenario file"),
    (("trim", "--altitude-ft", "35000", "--kcas", "400"), "Mach"),
    (("design", "scenarios/paper_sensor_fault.toml", "-o", "x.txt"), ".txt"),
])
def test_cli_errors(args, words, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "ftfc.cli", *args], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and words in proc.stderr and "Traceback" not in proc.stderr


def test_help_on_every_subcommand():
    proc = _ftfc("--help")
    assert proc.returncode == 0
    for sub in ("run", "design", "trim", "linearize"):
        p = _ftfc(sub, "--help")
        assert p.returncode == 0 and "usage: ftfc " + sub in p.stdout


def test_base_include_and_overrides():
    sc = load_scenario(ROOT / "scenarios/b747_aileron_stuck.toml")
    assert sc.mode == "jsbsim" and sc.section("flight")["kcas"] == 300.0
    assert sc.faults[0].component == "aileron" and sc.faults[0].segment == 0
    nominal = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    assert sc.without_faults().section("sensors") == nominal.section("sensors")
    faster = sc.with_overrides({"flight.kcas": 250.0})
    assert faster.section("flight")["kcas"] == 250.0 and faster.digest() != sc.digest()
    with pytest.raises(ScenarioError, match="kcass"):
        sc.with_overrides({"flight.kcass": 250.0})


def test_reference_profile_doublet_and_filter():
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    ref = reference_profile(sc)[:, 0]
    t = lambda s: int(round(s * 120))  # noqa: E731
    assert ref[t(20)] == 0.0
    # first-order filter, tau 1 s: 5 s after the +15 deg step, 1 - e^-5 of it (to 1e-3)
    assert ref[t(29.99)] == pytest.approx(0.2618 * (1 - 2.718281828 ** -5), rel=2e-3)
    assert ref[t(34.99)] < 0


def test_thresholds_file_named_by_flight_condition():
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    assert sc.thresholds_path().name == "b747_20000_300.json" and sc.thresholds_path().exists()
    assert sc.with_overrides({"flight.kcas": 250.0}).thresholds_path().name == "b747_20000_250.json"
    with pytest.raises(ScenarioError, match="placeholder"):  # refused when the scenario is read
        sc.with_overrides({"evaluation.thresholds_file": "t_{mach}.json"})


def test_flight_bounds_are_those_of_the_trim():
    """The scenario schema refuses what FlightCondition would refuse at trim time, no more."""
    from ftfc.core.errors import TrimError
    from ftfc.experiment.schema import SCHEMA
    from ftfc.plant.jsbsim.trim import FlightCondition

    for key in ("altitude_ft", "kcas", "gamma_deg"):
        b = SCHEMA["flight"][key][2]
        base = {"altitude_ft": 20000.0, "kcas": 300.0, "gamma_deg": 0.0}
        for v in (b.lo, b.hi):
            FlightCondition(**{**base, key: v})  # the bounds themselves trim-checkable
        for v in (b.lo - 1e-6, b.hi + 1e-6):
            with pytest.raises(TrimError):
                FlightCondition(**{**base, key: v})


def test_a_relative_thresholds_file_is_read_from_the_file_that_names_it(tmp_path):
    elsewhere = tmp_path / "mine.toml"
    elsewhere.write_text(f'base = "{ROOT / "scenarios/b747_beta_bias.toml"}"\nname = "mine"\n')
    sc = load_scenario(elsewhere)
    assert sc.thresholds_path() == ROOT / "scenarios/thresholds/b747_20000_300.json"
    assert sc.with_overrides({"flight.kcas": 250.0}).thresholds_path().name == "b747_20000_250.json"
    # a thresholds_file given here (or by an override) is relative to this file
    assert sc.with_overrides({"evaluation.thresholds_file": "t.json"}).thresholds_path() == \
        tmp_path / "t.json"


def test_run_refuses_a_used_folder_and_force_replaces_it(tmp_path):
    from ftfc.cli.main import main

    out = tmp_path / "out"
    sc = ROOT / "scenarios/paper_sensor_fault.toml"
    assert main(["run", str(sc), "-o", str(out), "--no-figures", "--no-progress",
                 "--duration", "7"]) == 0
    assert (out / "twin_timeseries.csv").exists()
    first = (out / "summary.json").read_text()
    assert main(["run", str(sc), "-o", str(out), "--no-figures", "--no-progress"]) == 2
    assert (out / "summary.json").read_text() == first  # refused, untouched
    # --force owns the folder: the new run without a twin leaves no twin file of the old one
    assert main(["run", str(sc), "-o", str(out), "--no-figures", "--no-progress", "--force",
                 "--no-twin", "--set", "faults.0.magnitude=0.2", "--duration", "8"]) == 0
    assert not (out / "twin_timeseries.csv").exists()
    import json

    summary = json.loads((out / "summary.json").read_text())
    assert summary["fault"]["magnitude_si"] == 0.2 and summary["duration_s"] == pytest.approx(8.0)
    (out / "notes.txt").write_text("mine\n")  # a file ftfc did not write: never replaced
    assert main(["run", str(sc), "-o", str(out), "--force", "--no-progress"]) == 2
    assert (out / "notes.txt").exists()
