"""Predicted detectability of a scenario's or a campaign's faults, beside the measured one.

The prediction itself is :mod:`ftfc.analysis.detectability` (the design's fault-to-residual
gains against the thresholds). This module gives it what it needs: the scenario's design (the
cached one the runs fly) and, for faults acting on a surface's motion, the fault-free history of
that motion, from one noise-free flight of the scenario's linear twin (no fault, no noise, no
turbulence: the manoeuvre alone). :func:`campaign_detectability` predicts every fault of a
campaign folder's plan and compares with the measured minimum of its rows; it writes
``DIR/detectability/`` (``predicted.csv``, ``comparison.csv``, ``detectability.json``), which
``ftfc report DIR`` shows.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd

from ftfc.analysis.detectability import (DETECTION_RATE, SIZED_KINDS, UNSIZED_KINDS, compare,
                                         measured_minimum, predict_detectability)
from ftfc.core.errors import CampaignError
from ftfc.core.faults import FaultSpec
from ftfc.experiment.scenarios import Scenario

__all__ = ["fault_free_history", "predict_scenario_faults", "campaign_detectability",
           "DETECTABILITY_FORMAT"]

DETECTABILITY_FORMAT = "ftfc-detectability/1"


_HISTORIES: dict[str, pd.DataFrame] = {}


def fault_free_history(scenario: Scenario) -> pd.DataFrame:
    """The time series of the scenario's linear twin flown fault-free and noise-free (flown
    once per fault-free scenario in a process)."""
    from ftfc.experiment.runner import run_scenario

    names = list(scenario.section("sensors")["noise_std_deg"] or {}) or ["beta", "p", "r", "phi"]
    quiet = scenario.without_faults().in_mode("linear").with_overrides(
        {"sensors.noise_std_deg": {n: 0.0 for n in names}, "sensors.noise_std": None,
         "simulation.seed": 0})
    key = quiet.digest()
    if key not in _HISTORIES:
        _HISTORIES[key] = run_scenario(quiet, twin=False, counterfactual=False).timeseries
    return _HISTORIES[key]


def _history(ts: pd.DataFrame, f: FaultSpec) -> np.ndarray | None:
    if f.target == "actuator":
        col = f"actuator_{f.component}_{f.segment + 1}_rad"
    else:
        col = next((c for c in ts.columns if c.startswith(f"y_{f.component}_")), "")
    if col not in ts.columns:
        raise CampaignError(f"no fault-free history {col!r} for {f.name}")
    return ts[col].to_numpy(float)


def predict_scenario_faults(scenario: Scenario, faults: list[FaultSpec]) -> pd.DataFrame:
    """One row per fault: :class:`~ftfc.analysis.detectability.Prediction` and its keys.

    Faults of kinds without a prediction (noise, hard-over, engines) are left out.
    """
    from ftfc.experiment.build import cached_design
    from ftfc.experiment.records import thresholds_origin

    design, _ = cached_design(scenario)
    floor = thresholds_origin(scenario).get("calibration_peak") or None
    need = [f for f in faults if (f.target, f.kind) in SIZED_KINDS or (f.target, f.kind) in
            UNSIZED_KINDS]
    ts = fault_free_history(scenario) if any(f.kind not in ("bias", "drift") for f in need) else None
    t = np.arange(scenario.n_steps) * scenario.dt_s
    rows = []
    for f in need:
        hist = None if f.kind in ("bias", "drift") else _history(ts, f)
        p = predict_detectability(design, f.target, f.component, f.kind, t, f.onset_s, hist, floor)
        rows.append({"fault_class": f.target, "fault_kind": f.kind, "fault_component": f.component,
                     "fault_segment": f.segment + 1, "onset_time_s": f.onset_s, **p.as_dict()})
    return pd.DataFrame(rows)


def campaign_detectability(folder: str | Path, rate: float = DETECTION_RATE) -> dict:
    """Predict every fault of a campaign folder and compare with its measured minimum.

    The plan is made again from the campaign file named in ``campaign.json`` (refused if that
    file changed since), one representative JSBSim (else linear) run per flight condition and
    fault (class, kind, component) gives the scenario of the prediction.

    Returns
    -------
    dict
        ``predicted`` and ``comparison`` (DataFrames) and the paths written.
    """
    from ftfc.experiment.campaign_file import load_campaign
    from ftfc.experiment.plan import plan_campaign

    from ftfc.experiment.rowlog import read_rows
    from ftfc.experiment.rows import runs_table

    out = Path(folder)
    meta_path = out / "campaign.json"
    runs_path = out / "runs.csv"
    log_path = out / "runs.jsonl"
    if not meta_path.is_file() or not (runs_path.is_file() or log_path.is_file()):
        raise CampaignError(f"{out}: not a campaign folder (needs campaign.json and runs.csv "
                            "or runs.jsonl); run `ftfc campaign FILE -o DIR` first")
    meta = json.loads(meta_path.read_text(encoding="utf-8"))
    spec = load_campaign(meta["campaign_file"])
    if spec.text_digest != meta.get("files_digest"):
        raise CampaignError(f"{meta['campaign_file']} (or its base scenario) changed since the "
                            f"campaign in {out} flew; predict with the files it flew")
    plan = plan_campaign(spec)
    reps: dict[tuple, object] = {}
    for r in sorted(plan.runs, key=lambda r: r.mode != "jsbsim"):
        if not r.scenario.faults:
            continue
        f = r.scenario.faults[0]
        fl = r.scenario.section("flight")
        key = (fl["altitude_ft"], fl["kcas"], f.target, f.kind, f.component)
        reps.setdefault(key, r)
    frames = []
    for (alt, kcas, *_), r in reps.items():
        p = predict_scenario_faults(r.scenario, list(r.scenario.faults))
        if len(p):
            frames.append(p.assign(altitude_ft=alt, kcas=kcas))
    predicted = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()
    # a campaign that has not finished: the rows on disk (the table says how many runs)
    df = pd.read_csv(runs_path) if runs_path.is_file() else runs_table(read_rows(log_path))
    measured = measured_minimum(df, rate, by=("mode", "altitude_ft", "kcas"))
    sized = predicted[predicted["min_size"].notna()] if len(predicted) else predicted
    comparison = compare(sized.drop(columns=["onset_time_s"]), measured) if len(sized) else measured
    folder_out = out / "detectability"
    folder_out.mkdir(exist_ok=True)
    predicted.to_csv(folder_out / "predicted.csv", index=False)
    comparison.to_csv(folder_out / "comparison.csv", index=False)
    bundle = {"format": DETECTABILITY_FORMAT, "detection_rate": rate,
              "campaign_status": meta.get("status"), "runs_read": int(len(df)),
              "predicted": _records(predicted), "comparison": _records(comparison)}
    (folder_out / "detectability.json").write_text(json.dumps(bundle, indent=1) + "\n",
                                                   encoding="utf-8")
    return {"predicted": predicted, "comparison": comparison, "folder": folder_out}


def _records(df: pd.DataFrame) -> list[dict]:
    def plain(v):
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, float) and not math.isfinite(v):
            return None
        return v
    return [{k: plain(v) for k, v in row.items()} for row in df.to_dict(orient="records")]
