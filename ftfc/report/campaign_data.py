"""A campaign folder as stored, read for its report (no design, no flight).

:func:`read_campaign` reads ``campaign.json``, the per-run table (``runs.csv``, or the rows of
``runs.jsonl`` for a campaign that never finished), the stored aggregates, ``twins.csv`` and the
design records ``designs/<design_id>.json`` (:mod:`ftfc.experiment.records`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from ftfc.core.errors import FtfcError, ReportError
from ftfc.experiment.records import DESIGNS_DIR, read_design_record

__all__ = ["CampaignData", "read_campaign", "json_cell", "extra_of"]

_TEXT_COLUMNS = ("run_id", "reason", "twin_of", "isolated_component", "accommodation",
                 "fault_component", "thresholds", "residual_peak_before_fault",
                 "residual_peak_after_fault", "extra", "overrides", "design_id",
                 "fault_magnitude_unit")


@dataclass(frozen=True)
class CampaignData:
    """A campaign folder as stored: what :func:`ftfc.report.campaign_report.campaign_report` reads.

    Attributes
    ----------
    folder : Path
    meta : dict
        ``campaign.json``.
    table : pandas.DataFrame
        ``runs.csv`` (or, for a campaign that never finished, the rows of ``runs.jsonl``).
    aggregates : mapping of str to DataFrame
        ``aggregates/aggregates.json``; recomputed from the table with
        :func:`ftfc.analysis.aggregates.aggregate` when absent (``aggregates_recomputed`` is then True).
    twins : pandas.DataFrame or None
        ``twins.csv`` (each JSBSim run next to its linear twin), None without twins.
    base_raw : dict
        ``base_scenario.json``: the base scenario as flown, defaults filled in.
    designs : mapping of str to dict
        The design records by ``design_id`` (empty for a campaign made before they were stored).
    aggregates_recomputed : bool
    """

    folder: Path
    meta: dict
    table: pd.DataFrame
    aggregates: Mapping[str, pd.DataFrame]
    twins: pd.DataFrame | None
    base_raw: dict
    designs: Mapping[str, dict] = field(default_factory=dict)
    aggregates_recomputed: bool = False


def json_cell(text: Any) -> dict:
    """A JSON-object cell of the per-run table as a dict ({} when empty or not an object)."""
    try:
        v = json.loads(text) if isinstance(text, str) and text else {}
    except json.JSONDecodeError:
        return {}
    return v if isinstance(v, dict) else {}


def extra_of(df: pd.DataFrame) -> list[dict]:
    """The ``extra`` column (summary keys without a column of their own), parsed, per row."""
    return [json_cell(v) for v in df["extra"]] if "extra" in df.columns else [{}] * len(df)


def read_campaign(folder: str | Path) -> CampaignData:
    """Read a campaign folder written by ``ftfc campaign``.

    Raises
    ------
    ReportError
        The folder does not exist, is not a campaign's (no ``campaign.json``) or holds no run.
    """
    from ftfc.analysis.aggregates import aggregate
    from ftfc.experiment.campaign import CAMPAIGN_FORMAT, read_rows, runs_table, twin_table

    folder = Path(folder)
    meta_path = folder / "campaign.json"
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder; give a campaign folder made by "
                          "`ftfc campaign FILE -o DIR`")
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ReportError(f"{folder}: not a campaign folder (no campaign.json); make one with "
                          "`ftfc campaign FILE -o DIR`") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ReportError(f"{meta_path}: cannot be read ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != CAMPAIGN_FORMAT:
        raise ReportError(f"{meta_path}: format is not {CAMPAIGN_FORMAT!r}; not a campaign folder")
    csv = folder / "runs.csv"
    if csv.exists():
        # text columns as text: an all-empty column would otherwise read as float NaN
        df = pd.read_csv(csv, keep_default_na=False, na_values=[""],
                         dtype={c: str for c in _TEXT_COLUMNS})
        present = [c for c in _TEXT_COLUMNS if c in df.columns]
        df[present] = df[present].fillna("")
        table = runs_table(df.to_dict(orient="records"))
    else:
        table = runs_table(read_rows(folder / "runs.jsonl"))
    if table.empty:
        raise ReportError(f"{folder}: the campaign has no finished run yet (no rows in runs.csv "
                          "or runs.jsonl); finish it with `ftfc campaign FILE -o DIR --resume`")
    if "design_id" in table.columns:
        table["design_id"] = table["design_id"].fillna("").astype(str)
    agg_path = folder / "aggregates" / "aggregates.json"
    recomputed = False
    if agg_path.exists() and csv.exists():
        try:
            bundle = json.loads(agg_path.read_text(encoding="utf-8"))
            aggs = {k: pd.DataFrame(v) for k, v in bundle["tables"].items()}
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
            raise ReportError(f"{agg_path}: cannot be read ({exc}); delete it to have the report "
                              "recompute the aggregates from runs.csv") from None
        if not aggs["confusion_matrix"].empty and "mode" not in aggs["confusion_matrix"]:
            raise ReportError(f"{agg_path}: tables are not split by mode; not written by "
                              "ftfc.analysis.aggregates.aggregate")
    else:
        try:
            aggs = aggregate(table)
        except FtfcError as exc:
            raise ReportError(f"{folder}: the aggregates cannot be computed ({exc})") from None
        recomputed = True
    twins_path = folder / "twins.csv"
    twins = None
    if twins_path.exists():
        twins = pd.read_csv(twins_path, keep_default_na=False, na_values=[""])
    elif (table["twin_of"] != "").any():
        twins = twin_table(table)
    try:
        base_raw = json.loads((folder / "base_scenario.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        base_raw = {}
    designs: dict[str, dict] = {}
    for p in sorted((folder / DESIGNS_DIR).glob("*.json")):
        rec = read_design_record(p)
        if rec is not None:
            designs[str(rec.get("design_id", p.stem))] = rec
    return CampaignData(folder, meta, table, aggs, twins, base_raw, designs, recomputed)
