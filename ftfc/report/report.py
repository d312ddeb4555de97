"""Reports from stored results: the entry point.

:func:`build_report` writes the report of any stored result folder: a campaign
(:func:`ftfc.report.campaign_report.campaign_report`), a comparison made by ``ftfc compare``
(:func:`ftfc.report.compare_report.compare_report`) or one run
(:func:`ftfc.report.run_report.run_report`). Every report is one self-contained HTML file
(figures embedded, no outside resource: it opens offline), the figures again as PNG files, and a
machine-readable ``report.json`` whose tables are those of the HTML, cell for cell.

Reports read stored results only: they never trim, linearise, design or fly, so they work where
JSBSim is not installed. The one exception is :func:`ftfc.report.compare_report.compare_scenario`
(``ftfc compare``), which flies a scenario and its twin by definition, through the experiment
layer, stores both run folders and then reports from them.

The modules: :mod:`~ftfc.report.html` (the page), :mod:`~ftfc.report.tables` (tables and number
formatting), :mod:`~ftfc.report.figures` (a run's own figures), :mod:`~ftfc.report.campaign_data`
(reading a campaign folder), :mod:`~ftfc.report.campaign_report` and its sections
(``campaign_detection``, ``campaign_accommodation``, ``campaign_design``, ``campaign_twins``),
:mod:`~ftfc.report.compare_report`, :mod:`~ftfc.report.run_report`.
"""

from __future__ import annotations

from pathlib import Path

from ftfc.core.errors import ReportError
from ftfc.report.campaign_data import CampaignData, read_campaign
from ftfc.report.campaign_report import campaign_report
from ftfc.report.compare_report import compare_report, compare_scenario, residual_floor, signal_mismatch
from ftfc.report.html import FIGURES_DIR, HTML_NAME, JSON_NAME, REPORT_FORMAT, Report
from ftfc.report.run_report import is_run_folder, run_report
from ftfc.report.tables import format_cell, magnitude_for_display

__all__ = [
    "Report",
    "CampaignData",
    "read_campaign",
    "campaign_report",
    "compare_report",
    "compare_scenario",
    "run_report",
    "build_report",
    "signal_mismatch",
    "residual_floor",
    "magnitude_for_display",
    "format_cell",
    "REPORT_FORMAT",
    "HTML_NAME",
    "JSON_NAME",
    "FIGURES_DIR",
]


def build_report(folder: str | Path, output: str | Path | None = None, *,
                 signature: bool = True) -> Report:
    """The report of any stored result folder: a campaign, a comparison, or one run.

    A folder with ``campaign.json`` gets :func:`campaign_report`; one with ``nonlinear/`` and
    ``linear/`` run folders gets :func:`compare_report`; a run folder (``summary.json`` and
    ``timeseries.csv``) gets :func:`run_report`. The default output is ``folder/report``.

    Raises
    ------
    ReportError
        The folder is none of these.
    """
    folder = Path(folder)
    if (folder / "campaign.json").exists():
        return campaign_report(folder, output, signature=signature)
    if (folder / "nonlinear" / "summary.json").exists() and (folder / "linear" / "summary.json").exists():
        return compare_report(folder / "nonlinear", folder / "linear",
                              Path(output) if output is not None else folder / "report")
    if is_run_folder(folder):
        return run_report(folder, output)
    runs = sorted(p.name for p in folder.iterdir() if is_run_folder(p)) if folder.is_dir() else []
    if runs:
        raise ReportError(f"{folder}: a folder of {len(runs)} run folders ({', '.join(runs[:3])}"
                          f"{', ...' if len(runs) > 3 else ''}); give one of them, e.g. "
                          f"`ftfc report {folder / runs[0]}`")
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder; give a campaign folder (`ftfc campaign FILE "
                          "-o DIR`), a comparison folder (`ftfc compare SCENARIO -o DIR`) or a run "
                          "folder (`ftfc run SCENARIO -o DIR`)")
    raise ReportError(f"{folder}: neither a campaign folder (campaign.json), a comparison folder "
                      "(nonlinear/ and linear/ run folders) nor a run folder (summary.json and "
                      "timeseries.csv); make one with `ftfc campaign FILE -o DIR`, `ftfc compare "
                      "SCENARIO -o DIR` or `ftfc run SCENARIO -o DIR`")
