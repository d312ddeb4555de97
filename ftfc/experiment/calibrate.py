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

from ftfc.core.errors import CampaignError, OutputError, ScenarioError
from ftfc.experiment.campaign_file import DEFAULT_CHUNK_SIZE, CampaignSpec, FaultCase
from ftfc.experiment.execute import check_scheduler_address, default_workers, execute
from ftfc.experiment.outputs import check_file, check_folder
from ftfc.experiment.plan import Task, check_plan_memory, plan_campaign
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
              overrides: Mapping[str, Any] | None = None, cusum: bool = False):
    """Fly N seeded fault-free runs of a scenario and write thresholds from their peaks.

    ``overrides`` (dotted scenario keys, e.g. ``{"flight.kcas": 250.0}``) calibrate the scenario
    at another condition; with a thresholds file named by condition
    (``thresholds/b747_{altitude_ft:.0f}_{kcas:.0f}.json``) the result goes to that condition's
    file. Everything (options, scenario, output) is checked before the first run flies.

    Where the thresholds go, and what may be replaced: ``output`` if given (a new file, or a
    thresholds file written by ftfc, in an existing folder); otherwise the scenario's
    ``evaluation.thresholds_file``, but only if it lies in the folder of the scenario file that
    names it (or below it: ``thresholds/...`` beside the scenario) and is new or a thresholds
    file written by ftfc. Nothing else is ever overwritten.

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
        Thresholds file; see above for the default.
    cusum : bool
        Calibrate the CUSUM decision levels instead (:mod:`ftfc.fdi.evaluation`): the
        thresholds file must exist (calibrated first); the runs fly with its thresholds, the
        CUSUM on (reference ``evaluation.cusum_reference``) and accommodation off (so firing
        changes nothing of the flight), and each residual's level is the margin times the
        largest CUSUM statistic of the runs (at least the margin times one sample ``dt``). The
        file keeps its thresholds and gets the levels.

    The file records the conditions the runs flew in (``conditions``: altitude, KCAS and the
    turbulence: kind, severity, wind at 20 ft), so ``--set turbulence.severity=4`` calibrates in
    moderate turbulence and the file says so.

    Returns
    -------
    (Thresholds, Path, pandas.DataFrame)
        The thresholds, the file written and the per-run table of the calibration runs.

    Raises
    ------
    ScenarioError
        Bad scenario or option, no output and no ``thresholds_file``.
    OutputError
        The output cannot be written or holds a file that is not an ftfc thresholds file.
    CampaignError
        No calibration run finished ok.
    """
    from ftfc.analysis.calibration import (DEFAULT_MARGIN, rule_problem,
                                           thresholds_for_false_alarm_rate, thresholds_from_peaks)
    from ftfc.experiment.scenarios import load_scenario

    path = Path(scenario)
    problem = rule_problem(runs, margin, false_alarm_per_hour)
    if problem is not None:
        option, what = problem
        raise ScenarioError(f"calibrate {path}: --{option.replace('_', '-')} {what}")
    if scheduler is not None:
        check_scheduler_address(scheduler)
    if cusum and false_alarm_per_hour is not None:
        raise ScenarioError(f"calibrate {path}: --cusum takes --margin (the max-peak rule), not "
                            "--false-alarm-per-hour")
    sc = load_scenario(path)
    if overrides:
        sc = sc.with_overrides(overrides)
    from ftfc.experiment.scenarios import design_given

    if design_given(sc.raw):
        # thresholds belong to the design: calibrated where it is made, not where it is flown
        raise ScenarioError(f"calibrate {path}: [design] flies a design made elsewhere; calibrate "
                            "its thresholds at the design condition, on a scenario without "
                            "[design] (--set flight.altitude_ft=H --set flight.kcas=V)")
    target = _target(sc, path, output)
    if cusum:
        from ftfc.analysis.calibration import Thresholds

        if not target.exists():
            raise ScenarioError(f"calibrate {path}: --cusum needs the thresholds first: {target} "
                                f"does not exist; run `ftfc calibrate {path} --runs N` (same --set) "
                                "first")
        base_th = Thresholds.load(target)
        fly = {"evaluation.thresholds_file": None, "evaluation.thresholds": dict(base_th.values),
               "evaluation.cusum": True, "evaluation.cusum_h_s": 3600.0,
               "accommodation.enabled": False}
    else:
        fly = {"evaluation.thresholds_file": None,
               "evaluation.thresholds": {"sensor": _NEVER, "actuator": _NEVER}}
    spec = CampaignSpec(
        name=f"calibrate {sc.name}", origin=str(path),
        base=load_scenario(path.resolve()).with_overrides(dict(overrides or {})),
        master_seed=sc.seed, runs_per_point=runs, chunk_size=chunk_size,
        set=fly, faults=(FaultCase("none", None),))
    plan = plan_campaign(spec)
    n_workers = workers or default_workers()
    check_plan_memory(plan, 1 if scheduler else n_workers)
    rows: list[dict] = []
    bar = ProgressBar(len(plan.runs), sum(t.cost for t in plan.tasks), stream, progress)

    def on_rows(task: Task, new: list[dict]) -> None:
        rows.extend(new)
        bar.update(len(new), sum(1 for r in new if r["status"] != "ok"), task.cost)

    execute(plan.tasks, on_rows, n_workers, scheduler, f"ftfc-cal-{plan.digest[:8]}")
    table = runs_table(rows)
    ok = table[table["status"] == "ok"]
    if ok.empty:
        reasons = "; ".join(sorted(set(table["reason"]))[:3])
        raise CampaignError(f"calibrate {path}: none of the {len(table)} fault-free runs finished "
                            f"ok ({reasons}); fix the scenario first")
    source = f"{path} ({len(ok)} fault-free runs, master seed {sc.seed})"
    conditions = _conditions(sc)
    if cusum:
        import dataclasses

        import numpy as np

        g = pd.DataFrame([json.loads(e)["cusum_peak_before_fault"] for e in ok["extra"]],
                         index=pd.Index(ok["seed"].astype(int), name="seed"))
        m = DEFAULT_MARGIN if margin is None else float(margin)
        floor = sc.dt_s
        levels = {n: m * max(float(v), floor) for n, v in g.max(axis=0).items()}
        details = {n: {**dict(base_th.details.get(n, {})), "cusum_max_peak_s": float(v)}
                   for n, v in g.max(axis=0).items()}
        th = dataclasses.replace(
            base_th, details=details, cusum_reference=float(sc.section("evaluation")["cusum_reference"]),
            cusum_levels=levels,
            conditions={**dict(base_th.conditions),
                        **{f"cusum_{k}": v for k, v in conditions.items()},
                        "cusum_margin": m, "cusum_n_runs": len(ok),
                        "cusum_flight_hours": _flight_hours(ok),
                        "cusum_source": source})
        assert np.all(np.isfinite(list(levels.values())))
        th.save(target)
        return th, target, table
    peaks = pd.DataFrame([json.loads(p) for p in ok["residual_peak_before_fault"]],
                         index=pd.Index(ok["seed"].astype(int), name="seed"))
    if false_alarm_per_hour is not None:
        th = thresholds_for_false_alarm_rate(peaks, sc.n_steps * sc.dt_s, false_alarm_per_hour,
                                             source_scenario=source)
    else:
        th = thresholds_from_peaks(peaks, DEFAULT_MARGIN if margin is None else margin,
                                   source_scenario=source)
    import dataclasses

    th = dataclasses.replace(th, conditions={**conditions, "flight_hours": _flight_hours(ok)})
    target.parent.mkdir(parents=True, exist_ok=True)
    th.save(target)
    return th, target, table


def _flight_hours(ok: pd.DataFrame) -> float:
    """The fault-free exposure a calibration saw [h]: the runs that finished, each for the
    time it flew (a level calibrated on 40 minutes need not hold 2 hours)."""
    return round(float(ok["duration_s"].sum()) / 3600.0, 4)


def _conditions(sc: Any) -> dict[str, Any]:
    """What a calibration's runs flew in: flight condition, atmosphere and run length."""
    out: dict[str, Any] = {"mode": sc.raw["mode"], "run_duration_s": float(sc.n_steps * sc.dt_s)}
    if sc.raw["mode"] == "jsbsim":
        fl = sc.section("flight")
        out.update(altitude_ft=float(fl["altitude_ft"]), kcas=float(fl["kcas"]))
        tu = sc.section("turbulence")
        out.update(turbulence_kind=str(tu["kind"]))
        if tu["kind"] != "none":
            out.update(turbulence_severity=int(tu["severity"]),
                       windspeed_20ft_kt=float(tu["windspeed_20ft_kt"]))
    return out


def _target(sc: Any, path: Path, output: str | Path | None) -> Path:
    """Where the thresholds go (see :func:`calibrate`), checked before anything flies."""
    from ftfc.analysis.calibration import Thresholds

    if output is not None:
        target = check_file(output, "-o")
        option = f"-o {target}"
    else:
        if sc.section("evaluation")["thresholds_file"] is None:
            raise ScenarioError(f"calibrate {path}: the scenario has no evaluation.thresholds_file; "
                                "give -o FILE (and reference it from the scenario)")
        target = sc.thresholds_path()
        home = Path(sc.thresholds_dir if sc.thresholds_dir is not None else Path(sc.path).parent)
        full, root = target.resolve(), home.resolve()
        if root not in full.parents:
            raise OutputError(f"calibrate {path}: evaluation.thresholds_file resolves to {target}, "
                              f"outside {home} (the folder of the scenario file that names it); "
                              "give -o FILE to write there")
        check_folder(_existing_parent(full, root), "thresholds folder", create=False)
        option = f"evaluation.thresholds_file {target}"
    if target.exists():
        try:
            Thresholds.load(target)
        except ScenarioError:
            raise OutputError(f"calibrate {path}: {option} exists and is not a thresholds file "
                              "written by ftfc; it is not replaced: give a new file name (-o) or "
                              "move that file") from None
    return target


def _existing_parent(full: Path, root: Path) -> Path:
    cur = full.parent
    while not cur.exists() and cur != root:
        cur = cur.parent
    return cur
