"""Tracking several outputs from a scenario file: ``track = ["phi", "beta"]`` and
``[[reference]] variable = ...`` (issue 12, defect 1: tracked variables are outputs, found by
name everywhere; a side-slip manoeuvre needs beta tracked while phi is held)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftfc.core.errors import ScenarioError
from ftfc.experiment.build import build_controller, build_model
from ftfc.experiment.runner import run_scenario
from ftfc.experiment.profiles import reference_profile, tracked_outputs
from ftfc.experiment.scenarios import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]

SIDESLIP = """
name = "paper_sideslip"
mode = "linear"
[model]
source = "paper"
[simulation]
dt_s = 0.01
iterations = 2000
[controller]
gain = "lqr"
track = ["phi", "beta"]
[[reference]]
variable = "beta"
kind = "step"
start_s = 1.0
amplitude_deg = 2.0
[[reference]]
variable = "phi"
kind = "step"
start_s = 1.0
amplitude_deg = 3.0
[observers]
poles = [-10.0]
[evaluation]
thresholds = { sensor = 1.0, actuator = 1.0 }
"""


def _write(tmp_path, text, name="s.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_two_references_by_variable(tmp_path):
    # Fails before the fix: track had to be one string ("must be a string").
    sc = load_scenario(_write(tmp_path, SIDESLIP))
    assert tracked_outputs(sc) == ("phi", "beta")
    ref = reference_profile(sc)
    assert ref.shape == (2000, 2)
    deg = np.pi / 180
    assert ref[150, 0] == pytest.approx(3.0 * deg) and ref[150, 1] == pytest.approx(2.0 * deg)
    assert ref[50].tolist() == [0.0, 0.0]
    ctrl = build_controller(sc, build_model(sc))
    assert ctrl.reference_names == ("phi", "beta") and ctrl.held_zero == ()


def test_side_slip_manoeuvre_settles_on_both_references(tmp_path):
    # The linear loop flies it: 19 s after the steps (the slowest closed-loop pole of the default
    # lateral LQR is -0.73 1/s, so e^-14 of the transient is left), both outputs sit on their
    # references (1e-6 rad: the remaining transient is 1e-7 of a 0.05 rad step).
    res = run_scenario(load_scenario(_write(tmp_path, SIDESLIP)))
    ts = res.timeseries
    last = ts.iloc[-1]
    assert last["y_phi_rad"] == pytest.approx(last["ref_phi_rad"], abs=1e-6)
    assert last["y_beta_rad"] == pytest.approx(last["ref_beta_rad"], abs=1e-6)
    assert last["ref_beta_rad"] == pytest.approx(2.0 * np.pi / 180)


def test_one_tracked_output_needs_no_variable():
    # The shipped form: track = "phi" and references without a variable (they command phi),
    # beta held at zero by default.
    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    assert tracked_outputs(sc) == ("phi",)
    assert [r["variable"] for r in sc.raw["reference"]] == ["phi"]
    assert reference_profile(sc).shape == (sc.n_steps, 1)


@pytest.mark.parametrize("change, words", [
    (('variable = "beta"\n', ''), "reference[1].variable: give which tracked output"),
    (('variable = "beta"', 'variable = "r"'), "reference[1].variable = 'r' is not tracked"),
    (('track = ["phi", "beta"]', 'track = ["phi", "phi"]'), "controller.track"),
    (('track = ["phi", "beta"]', 'track = []'), "controller.track = [] must be a name"),
    (('track = ["phi", "beta"]', 'track = 3'), "controller.track = 3 must be a name"),
])
def test_bad_tracking_names_file_and_key(tmp_path, change, words):
    path = _write(tmp_path, SIDESLIP.replace(*change, 1))
    with pytest.raises(ScenarioError) as exc:
        load_scenario(path)
    assert str(path) in str(exc.value) and words in str(exc.value), str(exc.value)


def test_tracking_an_unknown_output_is_a_scenario_error(tmp_path):
    path = _write(tmp_path, SIDESLIP.replace('track = ["phi", "beta"]', 'track = ["phi", "gamma"]')
                  .replace('variable = "beta"', 'variable = "gamma"'))
    # refused when the file is read, before anything is designed
    with pytest.raises(ScenarioError, match=r"controller.track = \['phi', 'gamma'\] names 'gamma', "
                                            "which is not an output"):
        load_scenario(path)


def test_cli_bad_reference_variable_is_one_line(tmp_path):
    path = _write(tmp_path, SIDESLIP.replace('variable = "beta"', 'variable = "q"'))
    proc = subprocess.run([sys.executable, "-m", "ftfc.cli", "run", str(path), "-o",
                           str(tmp_path / "out")], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ftfc: error:") and "reference[1].variable" in lines[0]
    assert not (tmp_path / "out").exists()


def test_parse_keeps_a_single_name_as_given():
    # raw keeps what the file said (a string stays a string): stored scenarios read back alike.
    sc = parse_scenario({"name": "x", "simulation": {"iterations": 10},
                         "controller": {"track": "phi"},
                         "evaluation": {"thresholds": {"sensor": 1.0, "actuator": 1.0}}})
    assert sc.raw["controller"]["track"] == "phi" and tracked_outputs(sc) == ("phi",)
