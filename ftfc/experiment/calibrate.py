"""Threshold calibration at campaign scale: N seeded fault-free runs of one scenario, the peak of
every residual over each run, and the thresholds file made from them
(:mod:`ftfc.analysis.calibration`). The runs go through the campaign machinery
(:mod:`ftfc.experiment.plan`, :mod:`ftfc.experiment.execute`) without a campaign folder.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

import pandas as pd

from ftfc.core.errors import CampaignError, ScenarioError
from ftfc.experiment.campaign_file import DEFAULT_CHUNK_SIZE, CampaignSpec, FaultCase
from ftfc.experiment.execute import default_workers, execute
from ftfc.experiment.plan import Task, plan_campaign
from ftfc.experiment.progress import ProgressBar
from ftfc.experiment.rows import runs_table

__all__ = ["calibrate"]

# Placeholder thresholds of calibration runs: nothing fires, so nothing reconfigures and the
# peaks are those of the nominal loop; the scenario's own thresholds (or file) may not exist yet.
_NEVER = 1e300


def calibrate(scenario: str | Path, runs: int, *, margin: float | None = None,
              false_alarm_per_hour: float | None = None, output: str | Path | None = None,
              workers: int | None = None, scheduler: str | None = None, progress: bool = True,
              stream: TextIO | None = None, chunk_size: int = DEFAULT_CHUNK_SIZE,
              overrides: Mapping[str, Any] | None = None):
    """Fly N seeded fault-free runs of a scenario and write thresholds from their peaks.

    ``overrides`` (dotted scenario keys, e.g. ``{"flight.kcas": 250.0}``) calibrate the scenario
    at another condition; with a thresholds file named by condition
    (``thresholds/b747_{altitude_ft:.0f}_{kcas:.0f}.json``) the result goes to that condition's
    file.

    Parameters
    ----------
    scenario : str or Path
        Scenario file (either mode); its faults are dropped and its seed is the master seed.
    runs : int
        Number of fault-free runs, >= 1 (>= 30 for ``false_alarm_per_hour``).
    margin : float, optional
        Max-peak rule (the default, margin :data:`ftfc.analysis.calibration.DEFAULT_MARGIN`).
    false_alarm_per_hour : float, optional
        Gumbel rule for this bank false-alarm rate [1/h]; exclusive with ``margin``.
    output : str or Path, optional
        Thresholds file; default the scenario's ``evaluation.thresholds_file`` (relative to the
        scenario file).

    Returns
    -------
    (Thresholds, Path, pandas.DataFrame)
        The thresholds, the file written and the per-run table of the calibration runs.

    Raises
    ------
    ScenarioError
        Bad scenario, both rules asked for, no output and no ``thresholds_file``.
    CampaignError
        No calibration run finished ok.
    """
    from ftfc.analysis.calibration import DEFAULT_MARGIN, thresholds_for_false_alarm_rate, thresholds_from_peaks
    from ftfc.experiment.scenarios import load_scenario

    path = Path(scenario)
    sc = load_scenario(path)
    if overrides:
        sc = sc.with_overrides(overrides)
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise ScenarioError(f"calibrate {path}: --runs {runs!r} must be a whole number >= 1")
    if margin is not None and false_alarm_per_hour is not None:
        raise ScenarioError(f"calibrate {path}: give --margin or --false-alarm-per-hour, not both")
    ev = sc.section("evaluation")
    if output is None:
        if ev["thresholds_file"] is None:
            raise ScenarioError(f"calibrate {path}: the scenario has no evaluation.thresholds_file; "
                                "give -o FILE (and reference it from the scenario)")
        target = sc.thresholds_path()
    else:
        target = Path(output)
    spec = CampaignSpec(
        name=f"calibrate {sc.name}", origin=str(path),
        base=load_scenario(path.resolve()).with_overrides(dict(overrides or {})),
        master_seed=sc.seed, runs_per_point=runs, chunk_size=chunk_size,
        set={"evaluation.thresholds_file": None,
             "evaluation.thresholds": {"sensor": _NEVER, "actuator": _NEVER}},
        faults=(FaultCase("none", None),))
    plan = plan_campaign(spec)
    rows: list[dict] = []
    bar = ProgressBar(len(plan.runs), sum(t.cost for t in plan.tasks), stream, progress)

    def on_rows(task: Task, new: list[dict]) -> None:
        rows.extend(new)
        bar.update(len(new), sum(1 for r in new if r["status"] != "ok"), task.cost)

    execute(plan.tasks, on_rows, workers or default_workers(), scheduler,
             f"ftfc-cal-{plan.digest[:8]}")
    table = runs_table(rows)
    ok = table[table["status"] == "ok"]
    if ok.empty:
        reasons = "; ".join(sorted(set(table["reason"]))[:3])
        raise CampaignError(f"calibrate {path}: none of the {len(table)} fault-free runs finished "
                            f"ok ({reasons}); fix the scenario first")
    peaks = pd.DataFrame([json.loads(p) for p in ok["residual_peak_before_fault"]],
                         index=pd.Index(ok["seed"].astype(int), name="seed"))
    source = f"{path} ({len(ok)} fault-free runs, master seed {sc.seed})"
    if false_alarm_per_hour is not None:
        th = thresholds_for_false_alarm_rate(peaks, sc.n_steps * sc.dt_s, false_alarm_per_hour,
                                             source_scenario=source)
    else:
        th = thresholds_from_peaks(peaks, DEFAULT_MARGIN if margin is None else margin,
                                   source_scenario=source)
    target.parent.mkdir(parents=True, exist_ok=True)
    th.save(target)
    return th, target, table
