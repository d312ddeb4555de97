"""Result folders: one run's time series, summary and design record on disk.

A run folder holds ``timeseries.csv`` (one row per iteration), ``twin_timeseries.csv`` (the
fault-free twin), ``unaccommodated_timeseries.csv`` (linear runs with a fault: the same fault with
accommodation off), ``summary.json``, ``design.json`` (the design's info records),
``scenario.json`` (the scenario as flown, defaults filled in, with its hash and seed) and the
figures. Reports read these files and never re-run a simulation.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from ftfc.core.errors import ReportError
from ftfc.core.jsonio import json_ready
from ftfc.experiment.outputs import RUN_FILES

__all__ = ["write_run", "write_run_record", "read_run", "write_json", "RUN_RECORD_NAME"]


def write_json(path: Path, obj: Any) -> Path:
    """Write strict, indented JSON."""
    path.write_text(json.dumps(json_ready(obj), indent=2, allow_nan=False) + "\n")
    return path


def write_run(result, folder: str | Path) -> Path:
    """Write a :class:`ftfc.experiment.runner.RunResult` into ``folder`` (created if needed):
    the data; its figures are the report layer's (:func:`ftfc.report.figures.write_run_folder`).

    The files of an earlier run in ``folder`` (:data:`ftfc.experiment.outputs.RUN_FILES` and
    its figures) are removed first, so that no file of another run (a twin's time series that
    this run does not have, say) is left beside this run's and read as its own.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    stale = [folder / n for n in RUN_FILES]
    if (folder / "scenario.json").exists():
        stale += list(folder.glob("*.png"))
    for path in stale:
        path.unlink(missing_ok=True)
    result.timeseries.to_csv(folder / "timeseries.csv", index=False)
    if result.twin is not None:
        result.twin.to_csv(folder / "twin_timeseries.csv", index=False)
    if result.unaccommodated is not None:
        result.unaccommodated.to_csv(folder / "unaccommodated_timeseries.csv", index=False)
    write_json(folder / "summary.json", result.summary)
    write_json(folder / "design.json", result.design_info)
    write_json(folder / "scenario.json", {"path": result.scenario.path, "hash": result.scenario.digest(),
                                          "scenario": result.scenario.raw})
    write_run_record(result, folder)
    return folder


#: The design record of a run folder (:mod:`ftfc.experiment.records`), read by its report.
RUN_RECORD_NAME = "design_record.json"


def write_run_record(result, folder: str | Path) -> Path:
    """Write the design record of a run into its folder (``design_record.json``).

    What the run report needs beyond the summary and the time series: the signature table,
    thresholds and their origin, settings (persistence, decision window, monitor thresholds),
    the actuator layout (segment limits, for saturation), trim point and linear model modes.
    The design is the one the run flew (the process's design cache,
    :func:`ftfc.experiment.build.cached_design`, holds it).
    """
    from ftfc.experiment.records import design_id, design_record, thresholds_origin, write_design_record
    from ftfc.experiment.build import cached_design

    design, info = cached_design(result.scenario)
    rec = design_record(design, info)
    rec["design_id"] = design_id(result.scenario)
    rec["thresholds_origin"] = thresholds_origin(result.scenario)
    return write_design_record(Path(folder) / RUN_RECORD_NAME, rec)


def read_run(folder: str | Path) -> tuple[dict, pd.DataFrame, pd.DataFrame | None]:
    """Read a run folder: ``(summary, timeseries, twin timeseries or None)``."""
    folder = Path(folder)
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReportError(f"{folder}: not a run folder (summary.json missing); make one with "
                          "`ftfc run SCENARIO -o FOLDER`") from None
    except (OSError, ValueError) as exc:  # ValueError: not JSON, not UTF-8
        raise ReportError(f"{folder / 'summary.json'}: cannot be read ({_why(exc)}); fly the run "
                          "again") from None
    if not isinstance(summary, dict):
        raise ReportError(f"{folder / 'summary.json'}: is not a JSON object; fly the run again")
    ts = _read_csv(folder / "timeseries.csv", required=True,
                   keep_default_na=False, na_values=[""])
    twin = _read_csv(folder / "twin_timeseries.csv", required=False)
    return summary, ts, twin


def _why(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:160]


def _read_csv(path: Path, required: bool, **kw: Any) -> pd.DataFrame | None:
    if not path.exists():
        if required:
            raise ReportError(f"{path.parent}: not a run folder ({path.name} missing); make one "
                              "with `ftfc run SCENARIO -o FOLDER`")
        return None
    try:
        return pd.read_csv(path, **kw)
    except (OSError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise ReportError(f"{path}: cannot be read as a table ({_why(exc)}); fly the run "
                          "again") from None
