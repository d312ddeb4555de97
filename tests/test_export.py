"""Tests of the design export (``ftfc design SCENARIO -o FILE``, ftfc.ftc.closed_loop.export_design):
what a user needs to rebuild the loop elsewhere, names as MATLAB cell arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from ftfc.experiment.build import build_design
from ftfc.experiment.scenarios import load_scenario
from ftfc.ftc.closed_loop import export_design

ROOT = Path(__file__).resolve().parents[1]


def _cell(v) -> list[str]:
    """A .mat cell array of strings as loadmat returns it: a (1, n) object array of arrays."""
    assert v.dtype == object, "names must be a cell array, not a padded char matrix"
    return [str(np.squeeze(x)) for x in np.ravel(v)]


@pytest.mark.parametrize("suffix", [".mat", ".npz"])
def test_export_has_thresholds_units_sample_time_and_names(tmp_path, suffix):
    design, _ = build_design(load_scenario(ROOT / "scenarios" / "paper_sensor_fault.toml"))
    out = export_design(design, tmp_path / f"d{suffix}")
    data = scipy.io.loadmat(out) if suffix == ".mat" else dict(np.load(out))
    names = _cell if suffix == ".mat" else (lambda v: [str(x) for x in v])
    assert names(data["state_names"]) == ["beta", "p", "r", "phi"]
    assert names(data["input_units"]) == ["rad", "rad"]
    assert names(data["output_units"]) == ["rad", "rad/s", "rad/s", "rad"]
    assert names(data["threshold_names"]) == list(design.signature.residuals)
    thr = np.ravel(data["thresholds"])
    assert thr[0] == pytest.approx(0.07) and thr[-1] == pytest.approx(0.005)  # paper: 0.07, 0.005
    assert float(np.squeeze(data["dt_s"])) == pytest.approx(0.01)
    assert np.ravel(data["trim_values"]).size == 0  # the paper's model has no trim point
    np.testing.assert_allclose(data["actuator_1_F"], -10 * np.eye(4), atol=1e-9)


def test_b747_export_carries_its_trim_point(tmp_path):
    pytest.importorskip("jsbsim")
    design, _ = build_design(load_scenario(ROOT / "scenarios" / "b747_nominal.toml"))
    data = scipy.io.loadmat(export_design(design, tmp_path / "b747.mat"))
    trim = dict(zip(_cell(data["trim_names"]), np.ravel(data["trim_values"])))
    assert trim["altitude_ft"] == pytest.approx(20000.0, abs=1.0)
    assert float(np.squeeze(data["dt_s"])) == pytest.approx(1.0 / 120.0)
