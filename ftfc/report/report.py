"""Reports from stored results: the campaign report and the linear-versus-nonlinear comparison.

Two reports, each one self-contained HTML file (figures embedded as base64 PNG, tables as HTML
tables, no outside resource, so it opens offline), the figures again as PNG files, and a
machine-readable summary ``report.json`` whose tables are the ones the HTML shows, cell for cell:

- :func:`campaign_report` reads a campaign folder (``ftfc campaign FILE -o DIR``) and shows the
  confusion matrix, detection-delay distributions per fault kind, false alarms per flight hour
  with their exact interval, detectability curves (missed-detection rate against magnitude),
  envelope maps (the rates over altitude x airspeed), the fault signature table of the banks,
  the thresholds used and where they came from, where the linear twins' verdicts differ from the
  JSBSim runs', and the failed or diverged runs with their reasons.
- :func:`compare_report` reads a JSBSim run folder and the run folder of its linear twin (the
  B747 linearised at the same trim point; same fault, seed, noise and manoeuvre) and shows both
  overlaid: states, outputs, residual norms, detection and isolation timelines; their mismatch
  (RMS and peak); the fault-free residual floor each plant produces against the thresholds
  (what linearisation error, turbulence and actuator nonlinearity alone cost the nonlinear
  aircraft); and the linear model's modes and trim point. :func:`compare_scenario` is the one
  function here that flies: it runs both modes, stores both folders with
  :func:`ftfc.experiment.results.write_run`, then builds the report from those folders only.

Reports never re-run a simulation (habit 7 of the style guide). The one computation beyond
reading is the fault signature table of the campaign report: a *design* (trim, linearisation,
observer synthesis; no time is simulated) rebuilt from the stored base scenario and each flight
condition's stored overrides, since campaigns do not store designs.

Every number the HTML shows comes from ``report.json``: a table cell is the JSON value printed
by :func:`format_cell` (4 significant digits; ``-`` for a missing value). Angles are stored in
rad inside ftfc; the reports show degrees (deg, deg/s), and say so in every header.
"""

from __future__ import annotations

import base64
import html
import json
import math
import string
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from ftfc import __version__  # noqa: E402
from ftfc.core.errors import FtfcError, ReportError  # noqa: E402
from ftfc.report.figures import RAD2DEG, to_display  # noqa: E402
from ftfc.experiment.results import json_ready, read_run, write_json  # noqa: E402

__all__ = [
    "Report",
    "CampaignData",
    "read_campaign",
    "campaign_report",
    "compare_report",
    "compare_scenario",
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

#: Format tag of ``report.json``.
REPORT_FORMAT = "ftfc-report/1"
#: File names inside a report folder.
HTML_NAME = "report.html"
JSON_NAME = "report.json"
FIGURES_DIR = "figures"

_DPI = 110
_MODE_STYLE = {"jsbsim": dict(color="tab:blue", ls="-", label="nonlinear (JSBSim)"),
               "linear": dict(color="tab:orange", ls="--", label="linear twin")}
_MODE_NAME = {"jsbsim": "nonlinear (JSBSim)", "linear": "linear"}


# ---------------------------------------------------------------------------------------------
# types
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Report:
    """A written report.

    Attributes
    ----------
    folder : Path
        The report folder.
    html : Path
        ``report.html``: self-contained, figures embedded.
    json : Path
        ``report.json``: the tables and figures of the HTML (format :data:`REPORT_FORMAT`).
    figures : tuple of Path
        The PNG files in ``folder/figures``.
    summary : dict
        The content of ``report.json``.
    """

    folder: Path
    html: Path
    json: Path
    figures: tuple[Path, ...]
    summary: dict


@dataclass(frozen=True)
class CampaignData:
    """A campaign folder as stored: what :func:`campaign_report` reads.

    Attributes
    ----------
    folder : Path
    meta : dict
        ``campaign.json``.
    table : pandas.DataFrame
        ``runs.csv`` (or, for a campaign that never finished, the rows of ``runs.jsonl``),
        columns :data:`ftfc.experiment.campaign.RUN_COLUMNS`.
    aggregates : mapping of str to DataFrame
        ``aggregates/aggregates.json``; recomputed from the table with
        :func:`ftfc.analysis.metrics.aggregate` when absent (``aggregates_recomputed`` is then True).
    twins : pandas.DataFrame or None
        ``twins.csv`` (each JSBSim run next to its linear twin), None without twins.
    base_raw : dict
        ``base_scenario.json``: the base scenario as flown, defaults filled in.
    aggregates_recomputed : bool
    """

    folder: Path
    meta: dict
    table: pd.DataFrame
    aggregates: Mapping[str, pd.DataFrame]
    twins: pd.DataFrame | None
    base_raw: dict
    aggregates_recomputed: bool = False


# ---------------------------------------------------------------------------------------------
# formatting
# ---------------------------------------------------------------------------------------------
def format_cell(value: Any) -> str:
    """How a table cell shows a JSON value.

    Numbers with 4 significant digits (``'%.4g'``), ``-`` for None or NaN, ``yes``/``no`` for
    booleans, text as it is.
    """
    if value is None:
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if math.isnan(v):
            return "-"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = f"{v:.4g}"
        return "0" if text == "-0" else text
    return str(value)


def _deg_unit(unit: str) -> str:
    return {"rad": "deg", "rad/s": "deg/s", "rad/s2": "deg/s2", "rad/s^2": "deg/s^2"}.get(unit, unit)


def magnitude_for_display(fault_class: str, fault_kind: str, component: str,
                          magnitude: float | None) -> tuple[float | None, str]:
    """A fault magnitude as the reports show it: ``(value, unit)``.

    Magnitudes are stored in the unit of what the fault hits (rad, rad/s; a drift per second;
    :mod:`ftfc.core.faults`); angles are shown in degrees. Stuck and float faults have no magnitude
    (None); a loss of effectiveness is the fraction left [-]; a hard-over the side of the stop
    (+1 / -1).
    """
    if magnitude is None or (isinstance(magnitude, float) and math.isnan(magnitude)):
        return None, ""
    m = float(magnitude)
    if fault_kind in ("stuck", "float", "none"):
        return None, ""
    if fault_kind == "loe":
        return m, "effectiveness left [-]"
    if fault_kind == "hardover":
        return m, "stop side [-]"
    rate = component in ("p", "r")
    if fault_class == "sensor":
        if fault_kind == "drift":
            return m * RAD2DEG, "deg/s2" if rate else "deg/s"
        return m * RAD2DEG, "deg/s" if rate else "deg"
    return m * RAD2DEG, "deg"


def _fault_label(f: Mapping[str, Any] | None) -> str:
    if not f:
        return "no fault"
    mag, unit = magnitude_for_display(f["target"], f["kind"], f["component"], f.get("magnitude_si", f.get("magnitude")))
    size = "" if mag is None else f" {format_cell(mag)} {unit}"
    return f"{f['target']} {f['component']} {f['kind']}{size} at {format_cell(f.get('onset_s'))} s"


def _table(title: str, columns: Sequence[str], rows: Sequence[Sequence[Any]],
           units: Sequence[str] | None = None, note: str = "") -> dict:
    """A report table: what ``report.json`` stores and the HTML renders."""
    units = list(units) if units is not None else [""] * len(columns)
    if len(units) != len(columns):
        raise ReportError(f"table {title!r}: {len(units)} units for {len(columns)} columns")
    rows = [list(json_ready(list(r))) for r in rows]
    for r in rows:
        if len(r) != len(columns):
            raise ReportError(f"table {title!r}: a row has {len(r)} cells for {len(columns)} columns")
    return {"title": title, "columns": list(columns), "units": units, "rows": rows, "note": note}


def _frame_table(title: str, df: pd.DataFrame, columns: Sequence[str] | None = None,
                 units: Mapping[str, str] | None = None, rename: Mapping[str, str] | None = None,
                 note: str = "") -> dict:
    cols = list(columns) if columns is not None else list(df.columns)
    units = units or {}
    rename = rename or {}
    rows = [[_plain(v) for v in rec] for rec in df[cols].itertuples(index=False, name=None)]
    return _table(title, [rename.get(c, c) for c in cols], rows, [units.get(c, "") for c in cols], note)


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    if v is pd.NA or v is pd.NaT:
        return None
    return v


# ---------------------------------------------------------------------------------------------
# the page
# ---------------------------------------------------------------------------------------------
_PAGE = string.Template("""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>$title</title>
<style>
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; margin: 2em auto;
       max-width: 1100px; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em 0; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }
th { background: #f0f0f0; } td:first-child, th:first-child { text-align: left; }
caption { caption-side: top; text-align: left; font-weight: bold; padding: 0.3em 0; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.85em; color: #444; }
.note { font-size: 0.85em; color: #555; } .bad { color: #a00; } nav a { margin-right: 1em; }
code { background: #f6f6f6; padding: 0 0.2em; }
</style>
</head>
<body>
<h1>$title</h1>
<p class="note">$subtitle</p>
<nav>$nav</nav>
$body
<p class="note">Written by ftfc $version on $generated from stored results only; the tables
are those of <code>report.json</code>, the figures are also in <code>figures/</code>.</p>
</body>
</html>
""")


class _Page:
    """The HTML and the JSON of one report, built side by side so that they cannot disagree."""

    def __init__(self, kind: str, title: str, subtitle: str, folder: Path) -> None:
        self.kind = kind
        self.title = title
        self.subtitle = subtitle
        self.folder = folder
        self.fig_dir = folder / FIGURES_DIR
        self.fig_dir.mkdir(parents=True, exist_ok=True)
        self.parts: list[str] = []
        self.sections: list[tuple[str, str]] = []
        self.tables: dict[str, dict] = {}
        self.figures: list[dict] = []
        self.figure_paths: list[Path] = []
        self.notes: list[str] = []

    def section(self, anchor: str, heading: str) -> None:
        self.sections.append((anchor, heading))
        self.parts.append(f'<h2 id="{anchor}">{html.escape(heading)}</h2>')

    def text(self, text: str, cls: str = "") -> None:
        c = f' class="{cls}"' if cls else ""
        self.parts.append(f"<p{c}>{html.escape(text)}</p>")

    def table(self, table_id: str, table: dict) -> None:
        if table_id in self.tables:
            raise ReportError(f"two tables named {table_id!r} in one report")
        self.tables[table_id] = table
        head = "".join(
            f"<th>{html.escape(c)}{' [' + html.escape(u) + ']' if u else ''}</th>"
            for c, u in zip(table["columns"], table["units"]))
        body = "\n".join("<tr>" + "".join(f"<td>{html.escape(format_cell(v))}</td>" for v in r)
                         + "</tr>" for r in table["rows"])
        if not table["rows"]:
            body = f'<tr><td colspan="{len(table["columns"])}">(none)</td></tr>'
        self.parts.append(f'<table id="{table_id}"><caption>{html.escape(table["title"])}</caption>'
                          f"<thead><tr>{head}</tr></thead><tbody>\n{body}\n</tbody></table>")
        if table.get("note"):
            self.text(table["note"], "note")

    def figure(self, name: str, fig: plt.Figure, caption: str) -> Path:
        path = self.fig_dir / f"{name}.png"
        fig.savefig(path, dpi=_DPI)
        plt.close(fig)
        data = base64.b64encode(path.read_bytes()).decode("ascii")
        self.figures.append({"name": name, "file": f"{FIGURES_DIR}/{name}.png", "caption": caption})
        self.figure_paths.append(path)
        self.parts.append(f'<figure id="fig-{name}"><img alt="{html.escape(caption)}" '
                          f'src="data:image/png;base64,{data}"><figcaption>{html.escape(caption)}'
                          "</figcaption></figure>")
        return path

    def write(self, summary: dict) -> Report:
        nav = "".join(f'<a href="#{a}">{html.escape(h)}</a>' for a, h in self.sections)
        generated = time.strftime("%Y-%m-%d %H:%M:%S %Z")
        doc = _PAGE.substitute(title=html.escape(self.title), subtitle=html.escape(self.subtitle),
                               nav=nav, body="\n".join(self.parts), version=__version__,
                               generated=generated)
        out = {"format": REPORT_FORMAT, "kind": self.kind, "title": self.title,
               "ftfc_version": __version__, "generated": generated, **summary,
               "notes": self.notes, "tables": self.tables, "figures": self.figures}
        html_path = self.folder / HTML_NAME
        html_path.write_text(doc, encoding="utf-8")
        json_path = write_json(self.folder / JSON_NAME, out)
        return Report(self.folder, html_path, json_path, tuple(self.figure_paths),
                      json.loads(json_path.read_text()))


# ---------------------------------------------------------------------------------------------
# reading a campaign
# ---------------------------------------------------------------------------------------------
_TEXT_COLUMNS = ("run_id", "reason", "twin_of", "isolated_component", "accommodation",
                 "fault_component", "thresholds", "residual_peak_before_fault",
                 "residual_peak_after_fault", "extra", "overrides")


def read_campaign(folder: str | Path) -> CampaignData:
    """Read a campaign folder written by ``ftfc campaign``.

    Raises
    ------
    ReportError
        The folder does not exist, is not a campaign's (no ``campaign.json``) or holds no run.
    """
    from ftfc.experiment.campaign import CAMPAIGN_FORMAT, read_rows, runs_table
    from ftfc.analysis.metrics import aggregate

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
                              "ftfc.analysis.metrics.aggregate")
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
        twins = _twin_pairs(table)
    try:
        base_raw = json.loads((folder / "base_scenario.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        base_raw = {}
    return CampaignData(folder, meta, table, aggs, twins, base_raw, recomputed)


def _twin_pairs(df: pd.DataFrame) -> pd.DataFrame:
    """Each JSBSim run next to its linear twin (the definition of ``twins.csv``)."""
    from ftfc.experiment.campaign import twin_table

    return twin_table(df)


def _bool(series: pd.Series) -> pd.Series:
    return series.map(lambda v: v is True or v == 1 or str(v).lower() == "true").astype(bool)


def _str(series: pd.Series) -> pd.Series:
    return series.fillna("").astype(str)


# ---------------------------------------------------------------------------------------------
# the campaign report
# ---------------------------------------------------------------------------------------------
def campaign_report(folder: str | Path, output: str | Path | None = None, *,
                    signature: bool = True) -> Report:
    """Write the report of a campaign folder.

    Parameters
    ----------
    folder : str or Path
        A campaign folder (``ftfc campaign FILE -o DIR``).
    output : str or Path, optional
        Report folder; default ``folder/report``.
    signature : bool
        Rebuild the designs of the campaign's flight conditions for the fault signature table
        (a design, no simulation: about 2 s for the first B747 condition, 0.5 s for each next
        one). False leaves the section out.

    Returns
    -------
    Report

    Raises
    ------
    ReportError
        The folder is not a campaign folder, or holds no run.
    """
    data = read_campaign(folder)
    out = Path(output) if output is not None else data.folder / "report"
    meta = data.meta
    name = meta.get("name", data.folder.name)
    page = _Page("campaign", f"Campaign report: {name}",
                 f"{meta.get('description', '')} - folder {data.folder}, campaign file "
                 f"{meta.get('campaign_file', '?')}, base scenario {meta.get('base_scenario', '?')}, "
                 f"master seed {meta.get('master_seed', '?')}, ftfc {meta.get('ftfc_version', '?')}",
                 out)
    df = data.table
    summary: dict[str, Any] = {
        "source": {"campaign_folder": str(data.folder.resolve()), "campaign": name,
                   "campaign_file": meta.get("campaign_file"),
                   "base_scenario": meta.get("base_scenario"),
                   "master_seed": meta.get("master_seed"), "digest": meta.get("digest"),
                   "status": meta.get("status"), "campaign_ftfc_version": meta.get("ftfc_version"),
                   "wall_time_s": meta.get("wall_time_s"),
                   "aggregates": "recomputed from runs" if data.aggregates_recomputed
                   else "aggregates/aggregates.json"},
    }
    if meta.get("status") != "complete":
        page.notes.append(f"the campaign's status is {meta.get('status')!r}: the report shows the "
                          f"{len(df)} runs on disk of {meta.get('expansion', {}).get('runs', '?')}")
    if data.aggregates_recomputed:
        page.notes.append("aggregates/aggregates.json missing: the aggregates were recomputed "
                          "from the runs with ftfc.analysis.metrics.aggregate")
    for n in page.notes:
        page.text(n, "bad")
    _overview(page, df, summary)
    _confusion(page, data.aggregates["confusion_matrix"])
    _isolation(page, data.aggregates["isolation_accuracy"])
    _delays(page, df, data.aggregates["detection_delay_percentiles"])
    _false_alarms(page, data.aggregates["false_alarm_rate"], summary)
    _detectability(page, df)
    _envelope(page, df, data.aggregates["by_flight_condition"])
    if signature:
        _signature(page, data)
    _thresholds(page, data, summary)
    _twins(page, df, data.twins, summary)
    _failures(page, df)
    return page.write(summary)


def _modes(df: pd.DataFrame) -> list[str]:
    order = {"jsbsim": 0, "linear": 1}
    return sorted(set(df["mode"].astype(str)), key=lambda m: (order.get(m, 2), m))


def _overview(page: _Page, df: pd.DataFrame, summary: dict) -> None:
    page.section("overview", "Overview")
    rows = []
    headline = {}
    for mode in _modes(df):
        g = df[df["mode"] == mode]
        ok = g[g["status"] == "ok"]
        ff = ok[ok["fault_kind"] == "none"]
        faulty = ok[ok["fault_kind"] != "none"]
        det = int(_bool(faulty["detected"]).sum())
        iso = int(_bool(faulty["isolation_correct"]).sum())
        twins = int((g["twin_of"] != "").sum())
        row = [_MODE_NAME.get(mode, mode), len(g), len(ok), int((g["status"] == "diverged").sum()),
               int((g["status"] == "error").sum()), twins, len(ff), int(_bool(ok["false_alarm"]).sum()),
               len(faulty), det, iso, iso / len(faulty) if len(faulty) else None,
               float(g["duration_s"].fillna(0).sum()) / 3600.0]
        rows.append(row)
        headline[mode] = dict(zip(("runs", "ok", "diverged", "error", "linear_twins",
                                   "fault_free_runs", "false_alarms", "faulty_runs", "detected",
                                   "isolated_correctly", "isolation_correct_fraction",
                                   "flight_hours"), row[1:]))
    summary["headline"] = headline
    page.table("overview", _table(
        "Runs per plant (rates count only runs with status ok)",
        ["plant", "runs", "ok", "diverged", "error", "of which linear twins", "fault-free ok",
         "false alarms", "faulty ok", "detected", "isolated correctly", "isolated correctly",
         "flight time"],
        rows, ["", "", "", "", "", "", "", "", "", "", "", "fraction", "h"],
        "Linear rows include the linear twins of the JSBSim runs when the campaign asked for "
        "them; plants are never pooled (different plants, and in general different thresholds)."))


def _confusion(page: _Page, cm: pd.DataFrame) -> None:
    page.section("confusion", "Confusion matrix")
    page.text("Rows: the true faulty component ('none' = fault-free run); columns: the component "
              "the banks isolated first after the onset ('none' = nothing isolated). The "
              "diagonal is correct isolation; off the diagonal, 'none' columns are missed "
              "isolations and the 'none' row holds false isolations of fault-free runs.")
    if cm.empty:
        page.text("(no ok run)")
        return
    modes = _modes(cm)
    fig, axes = plt.subplots(1, len(modes), figsize=(5.2 * len(modes), 4.8), squeeze=False)
    for ax, mode in zip(axes[0], modes):
        g = cm[cm["mode"] == mode]
        labels = list(dict.fromkeys(g["true_component"]))
        piv = g.pivot_table(index="true_component", columns="isolated_component", values="runs",
                            aggfunc="sum", fill_value=0).reindex(index=labels, columns=labels,
                                                                 fill_value=0)
        page.table(f"confusion_{mode}", _table(
            f"{_MODE_NAME.get(mode, mode)}: true component (rows) x isolated component (columns), runs",
            ["true \\ isolated", *labels],
            [[t, *[int(piv.loc[t, i]) for i in labels]] for t in labels]))
        m = piv.to_numpy(dtype=float)
        share = m / np.maximum(m.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
        for (i, j), v in np.ndenumerate(m):
            if v:
                ax.text(j, i, int(v), ha="center", va="center",
                        color="white" if share[i, j] > 0.6 else "black", fontsize=9)
        ax.set_xticks(range(len(labels)), labels, rotation=45, ha="right")
        ax.set_yticks(range(len(labels)), labels)
        ax.set_xlabel("isolated component [-]")
        ax.set_ylabel("true component [-]")
        ax.set_title(f"{_MODE_NAME.get(mode, mode)} (colour: share of the row)", fontsize=10)
    fig.tight_layout()
    page.figure("confusion_matrix", fig, "Confusion matrices, counts of runs; colour = share of "
                "the true component's runs")


def _isolation(page: _Page, acc: pd.DataFrame) -> None:
    page.section("isolation", "Isolation accuracy")
    cols = ["mode", "fault_class", "fault_component", "runs", "isolated_runs",
            "isolation_correct_runs", "isolation_correct_rate", "isolation_correct_rate_lower",
            "isolation_correct_rate_upper", "isolation_delay_median_s"]
    page.table("isolation_accuracy", _frame_table(
        "Correct isolations of faulty runs, exact (Clopper-Pearson) interval", acc, cols,
        {"isolation_correct_rate": "fraction", "isolation_correct_rate_lower": "fraction",
         "isolation_correct_rate_upper": "fraction", "isolation_delay_median_s": "s"},
        {"fault_class": "class", "fault_component": "component", "isolated_runs": "isolated",
         "isolation_correct_runs": "correct", "isolation_correct_rate": "rate",
         "isolation_correct_rate_lower": "lower", "isolation_correct_rate_upper": "upper",
         "isolation_delay_median_s": "median isolation delay"},
        _confidence_note(acc)))


def _confidence_note(df: pd.DataFrame) -> str:
    if "confidence" in df and len(df):
        return f"Intervals at {format_cell(float(df['confidence'].iloc[0]))} confidence, two-sided."
    return ""


def _delays(page: _Page, df: pd.DataFrame, pct: pd.DataFrame) -> None:
    page.section("delays", "Detection delays")
    ok = df[(df["status"] == "ok") & (df["fault_kind"] != "none")]
    det = ok[_bool(ok["detected"]) & ok["detection_delay_s"].notna()]
    modes = _modes(df)
    cases = sorted({(c, k) for c, k in zip(ok["fault_class"], ok["fault_kind"])})
    if cases:
        fig, axes = plt.subplots(len(modes), 1, figsize=(9, 2.9 * len(modes) + 0.6),
                                 squeeze=False, sharex=True)
        for ax, mode in zip(axes[:, 0], modes):
            for i, (c, k) in enumerate(cases):
                d = det[(det["mode"] == mode) & (det["fault_class"] == c) & (det["fault_kind"] == k)]
                v = d["detection_delay_s"].to_numpy(float)
                n_all = int(((ok["mode"] == mode) & (ok["fault_class"] == c) & (ok["fault_kind"] == k)).sum())
                if v.size >= 3:
                    ax.boxplot([v], positions=[i], widths=0.5, showfliers=False)
                if v.size:
                    jitter = (np.arange(v.size) - (v.size - 1) / 2) * (0.3 / max(v.size, 1))
                    ax.plot(i + jitter, v, "o", ms=4, alpha=0.7, color="tab:blue")
                ax.text(i, 1.02, f"{v.size}/{n_all}", transform=ax.get_xaxis_transform(),
                        ha="center", fontsize=7)
            ax.set_yscale("log")
            ax.set_ylabel("detection delay [s]")
            ax.set_title(f"{_MODE_NAME.get(mode, mode)} (detected/runs above each kind)",
                         fontsize=9, loc="left", pad=12)
            ax.grid(alpha=0.3, which="both")
        axes[-1, 0].set_xticks(range(len(cases)), [f"{c}\n{k}" for c, k in cases], fontsize=8)
        axes[-1, 0].set_xlabel("fault class and kind [-]")
        fig.tight_layout()
        page.figure("detection_delays", fig, "Detection delay of each detected fault (points; "
                    "box plots from 3 detections on), log scale, per fault class and kind")
    names = [c for c in pct.columns if c.startswith("detection_delay_p")]
    page.table("detection_delay_percentiles", _frame_table(
        "Detection delay percentiles of detected faults, per fault kind", pct,
        ["mode", "fault_kind", "runs", "detected_runs", *names], {n: "s" for n in names},
        {"fault_kind": "kind", "detected_runs": "detected",
         **{n: n[len("detection_delay_"):-2] for n in names}},
        "Over the detected runs only (missed detections are counted, not in the percentiles); "
        "with few detections the high percentiles are the largest delay. As stored in "
        "aggregates (sensor and actuator faults of one kind pooled)."))


def _false_alarms(page: _Page, fa: pd.DataFrame, summary: dict) -> None:
    page.section("false-alarms", "False alarms per flight hour")
    cols = ["mode", "runs", "false_alarm_runs", "exposure_h", "false_alarm_rate_per_h",
            "false_alarm_rate_lower_per_h", "false_alarm_rate_upper_per_h"]
    page.table("false_alarm_rate", _frame_table(
        "False alarms per flight hour, exact Poisson (Garwood) interval", fa, cols,
        {"exposure_h": "h", "false_alarm_rate_per_h": "1/h", "false_alarm_rate_lower_per_h": "1/h",
         "false_alarm_rate_upper_per_h": "1/h"},
        {"false_alarm_runs": "runs with a false alarm", "exposure_h": "fault-free time at risk",
         "false_alarm_rate_per_h": "rate", "false_alarm_rate_lower_per_h": "lower",
         "false_alarm_rate_upper_per_h": "upper"},
        "Time at risk: all of a fault-free run and the pre-onset part of a faulty one, each up "
        "to its first false alarm. " + _confidence_note(fa)))
    summary["false_alarm_rate_per_h"] = {
        str(r["mode"]): {"rate": _plain(r["false_alarm_rate_per_h"]),
                         "lower": _plain(r["false_alarm_rate_lower_per_h"]),
                         "upper": _plain(r["false_alarm_rate_upper_per_h"]),
                         "exposure_h": _plain(r["exposure_h"])} for _, r in fa.iterrows()}
    if fa.empty:
        return
    fig, ax = plt.subplots(figsize=(6, 0.7 * len(fa) + 1.6))
    y = np.arange(len(fa))
    rate = fa["false_alarm_rate_per_h"].to_numpy(float)
    lo = fa["false_alarm_rate_lower_per_h"].to_numpy(float)
    hi = fa["false_alarm_rate_upper_per_h"].to_numpy(float)
    ax.errorbar(np.nan_to_num(rate), y, xerr=[np.nan_to_num(rate - lo), np.nan_to_num(hi - rate)],
                fmt="o", capsize=5, color="tab:red")
    for yi, r, h, e in zip(y, rate, hi, fa["exposure_h"]):
        ax.text(np.nan_to_num(h), yi + 0.15, f" {format_cell(float(r))} /h  (upper {format_cell(float(h))}, "
                f"{format_cell(float(e))} h)", fontsize=8)
    ax.set_yticks(y, [_MODE_NAME.get(m, m) for m in fa["mode"]])
    ax.set_ylim(-0.6, len(fa) - 0.4)
    ax.set_xlim(left=0, right=max(np.nanmax(np.nan_to_num(hi)) * 2.0, 1e-3))
    ax.set_xlabel("false alarms per flight hour [1/h]")
    ax.grid(alpha=0.3)
    ax.set_title(f"rate and {format_cell(float(fa['confidence'].iloc[0]))} interval", fontsize=9)
    fig.tight_layout()
    page.figure("false_alarm_rate", fig, "False alarms per flight hour with their exact interval "
                "(zero events: the interval is [0, upper])")


def _detectability(page: _Page, df: pd.DataFrame) -> None:
    from ftfc.analysis.metrics import missed_detection_rate

    page.section("detectability", "Detectability")
    ok = df[(df["status"] == "ok") & (df["fault_kind"] != "none")]
    if ok.empty:
        page.text("(no ok faulty run)")
        return
    md = missed_detection_rate(df, by=("mode", "fault_class", "fault_kind", "fault_magnitude"))
    rows = []
    for _, r in md.iterrows():
        comps = ok.loc[(ok["mode"] == r["mode"]) & (ok["fault_class"] == r["fault_class"])
                       & (ok["fault_kind"] == r["fault_kind"])
                       & _same(ok["fault_magnitude"], r["fault_magnitude"]), "fault_component"]
        mag, unit = magnitude_for_display(r["fault_class"], r["fault_kind"],
                                          str(comps.iloc[0]) if len(comps) else "",
                                          _plain(r["fault_magnitude"]))
        if r["fault_class"] == "sensor" and r["fault_kind"] in ("bias", "noise", "drift") and \
                len(set(comps) & {"p", "r"}) and len(set(comps) - {"p", "r"}):
            unit = {"deg": "deg (deg/s for p, r)", "deg/s": "deg/s (deg/s2 for p, r)"}.get(unit, unit)
        rows.append([r["mode"], r["fault_class"], r["fault_kind"], mag, unit, int(r["runs"]),
                     int(r["missed_detection_runs"]), _plain(r["missed_detection_rate"]),
                     _plain(r["missed_detection_rate_lower"]), _plain(r["missed_detection_rate_upper"])])
    page.table("detectability", _table(
        "Missed detections against fault magnitude, exact (Clopper-Pearson) interval",
        ["mode", "class", "kind", "magnitude", "magnitude unit", "runs", "missed", "rate",
         "lower", "upper"], rows, ["", "", "", "", "", "", "", "fraction", "fraction", "fraction"],
        "Split by fault class as well as kind (the stored aggregate pools sensor and actuator "
        "faults of one kind); components of a class and kind are pooled. Stuck and float "
        "faults have no magnitude. " + _confidence_note(md)))
    curves = sorted({(r[1], r[2]) for r in rows if r[3] is not None})
    if not curves:
        return
    ncol = min(3, len(curves))
    nrow = math.ceil(len(curves) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.0 * nrow + 0.4), squeeze=False)
    for ax, (c, k) in zip(axes.flat, curves):
        unit = ""
        for mode in _modes(df):
            pts = sorted((r[3], r[7], r[8], r[9]) for r in rows
                         if r[0] == mode and r[1] == c and r[2] == k and r[3] is not None)
            unit = next((r[4] for r in rows if r[1] == c and r[2] == k), "")
            if not pts:
                continue
            x, rate, lo, hi = (np.array(v, dtype=float) for v in zip(*pts))
            st = _MODE_STYLE.get(mode, {})
            ax.errorbar(x, rate, yerr=[rate - lo, hi - rate], marker="o", capsize=4,
                        color=st.get("color"), ls=st.get("ls", "-"), label=_MODE_NAME.get(mode, mode))
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlim(left=0.0, right=max(1.15 * max(r[3] for r in rows if r[1] == c and r[2] == k),
                                        1.0 if k == "loe" else 0.0))
        ax.set_xlabel(f"magnitude [{unit}]", fontsize=8)
        ax.set_ylabel("missed-detection rate [-]", fontsize=8)
        ax.set_title(f"{c} {k}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(curves):]:
        ax.set_visible(False)
    fig.tight_layout()
    page.figure("detectability", fig, "Detectability curves: missed-detection rate against fault "
                "magnitude with exact intervals, per fault class and kind")


def _same(series: pd.Series, value: Any) -> pd.Series:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return series.isna()
    return np.isclose(series.to_numpy(float), float(value), rtol=0, atol=0) & series.notna()


_ENVELOPE_METRICS = (
    ("false_alarm_rate_per_h", "false alarms", "1/h"),
    ("missed_detection_rate", "missed detections", "fraction"),
    ("isolation_correct_rate", "correct isolations", "fraction"),
    ("detection_delay_median_s", "median detection delay", "s"),
)


def _envelope(page: _Page, df: pd.DataFrame, fc: pd.DataFrame) -> None:
    page.section("envelope", "Over the flight envelope")
    cols = ["mode", "altitude_ft", "kcas", "runs", "faulty_runs", "false_alarm_runs", "exposure_h",
            "false_alarm_rate_per_h", "false_alarm_rate_upper_per_h", "missed_detection_rate",
            "missed_detection_rate_upper", "isolation_correct_rate", "isolation_correct_rate_lower",
            "detection_delay_median_s"]
    page.table("by_flight_condition", _frame_table(
        "Rates per flight condition", fc, cols,
        {"altitude_ft": "ft", "kcas": "kt", "exposure_h": "h", "false_alarm_rate_per_h": "1/h",
         "false_alarm_rate_upper_per_h": "1/h", "missed_detection_rate": "fraction",
         "missed_detection_rate_upper": "fraction", "isolation_correct_rate": "fraction",
         "isolation_correct_rate_lower": "fraction", "detection_delay_median_s": "s"},
        {"altitude_ft": "altitude", "kcas": "airspeed (KCAS)", "faulty_runs": "faulty",
         "false_alarm_runs": "false alarms", "exposure_h": "time at risk",
         "false_alarm_rate_per_h": "false alarm rate", "false_alarm_rate_upper_per_h": "upper",
         "missed_detection_rate": "missed", "missed_detection_rate_upper": "upper",
         "isolation_correct_rate": "correct isolation", "isolation_correct_rate_lower": "lower",
         "detection_delay_median_s": "median delay"}, _confidence_note(fc)))
    if not fc.empty:
        modes = _modes(fc)
        fig, axes = plt.subplots(len(modes), len(_ENVELOPE_METRICS),
                                 figsize=(3.6 * len(_ENVELOPE_METRICS), 3.1 * len(modes) + 0.4),
                                 squeeze=False)
        x_all = fc["kcas"].to_numpy(float)
        y_all = fc["altitude_ft"].to_numpy(float)
        dx = max(np.ptp(x_all) * 0.15, 25.0)
        dy = max(np.ptp(y_all) * 0.15, 3000.0)
        for i, mode in enumerate(modes):
            g = fc[fc["mode"] == mode]
            for j, (col, label, unit) in enumerate(_ENVELOPE_METRICS):
                ax = axes[i, j]
                v = g[col].to_numpy(float)
                finite = fc[col].to_numpy(float)
                finite = finite[np.isfinite(finite)]
                # a colour scale of at least 1 /h or 1 s: a zero rate must not fill the scale
                vmax = 1.0 if unit == "fraction" else max(float(finite.max()) if finite.size else 1.0, 1.0)
                sc = ax.scatter(g["kcas"], g["altitude_ft"], c=np.where(np.isfinite(v), v, np.nan),
                                cmap="viridis_r" if col == "isolation_correct_rate" else "viridis",
                                vmin=0.0, vmax=vmax, s=500, marker="s", plotnonfinite=True)
                for xk, ya, val in zip(g["kcas"], g["altitude_ft"], v):
                    ax.annotate(f"{float(val):.3g}" if np.isfinite(val) else "n/a", (xk, ya),
                                xytext=(0, -17), textcoords="offset points", ha="center",
                                va="top", fontsize=7)
                fig.colorbar(sc, ax=ax, label=f"{label} [{unit}]", shrink=0.85)
                ax.set_xlim(x_all.min() - dx, x_all.max() + dx)
                ax.set_ylim(y_all.min() - dy, y_all.max() + dy)
                ax.set_xlabel("airspeed [kt KCAS]", fontsize=8)
                ax.set_ylabel("altitude [ft]", fontsize=8)
                ax.set_title(f"{_MODE_NAME.get(mode, mode)}: {label}", fontsize=8)
                ax.grid(alpha=0.3)
        fig.tight_layout()
        page.figure("envelope_maps", fig, "Envelope maps: the rates of each flight condition over "
                    "altitude x calibrated airspeed (grey: no run to measure it)")
    # the linear models the JSBSim runs were designed on, from their stored rows
    rows = []
    jsb = df[(df["mode"] == "jsbsim") & (df["status"] != "error")]
    seen = set()
    for _, r in jsb.iterrows():
        key = (r["altitude_ft"], r["kcas"])
        if key in seen:
            continue
        try:
            extra = json.loads(r["extra"]) if isinstance(r["extra"], str) and r["extra"] else {}
        except json.JSONDecodeError:
            extra = {}
        modes_ = (extra.get("linear_model") or {}).get("modes") or {}
        if not modes_:
            continue
        seen.add(key)
        dr, roll, spiral = (modes_.get(k, {}) for k in ("dutch_roll", "roll", "spiral"))
        trim = extra.get("trim") or {}
        rows.append([r["altitude_ft"], r["kcas"], trim.get("mach"),
                     None if trim.get("alpha_rad") is None else trim["alpha_rad"] * RAD2DEG,
                     dr.get("natural_frequency_rad_s"), dr.get("damping"),
                     roll.get("time_constant_s"), spiral.get("real_1_s")])
    if rows:
        page.table("envelope_modes", _table(
            "The B747 linearised at each flight condition (from the stored JSBSim runs)",
            ["altitude", "airspeed (KCAS)", "Mach", "trim alpha", "dutch roll frequency",
             "dutch roll damping", "roll time constant", "spiral eigenvalue"], sorted(rows),
            ["ft", "kt", "-", "deg", "rad/s", "-", "s", "1/s"],
            "A positive spiral eigenvalue is an unstable (slowly divergent) spiral mode, usual "
            "for transports; the LQR stabilises it."))


def _scenario_of(data: CampaignData, row: pd.Series):
    """The stored scenario of a run: the base as flown plus the run's stored overrides."""
    from ftfc.experiment.scenarios import parse_scenario, strip_absent

    base = parse_scenario(strip_absent(data.base_raw), data.meta.get("base_scenario") or "<base>")
    ov = json.loads(row["overrides"]) if isinstance(row["overrides"], str) else {}
    ov["faults"] = []
    for key, other in (("simulation.duration_s", "simulation.iterations"),
                       ("simulation.iterations", "simulation.duration_s")):
        if key in ov and other not in ov:
            ov[other] = None
    return base.with_overrides(ov)


def _signature(page: _Page, data: CampaignData) -> None:
    from ftfc.experiment.build import build_design
    from ftfc.experiment.scenarios import DEG

    page.section("signature", "Fault signature of the banks")
    page.text("Which residual responds to which fault, from the designs (not from runs). Each "
              "bank's residual r_j is made insensitive to its own fault j (zero on the "
              "diagonal); the value is the largest residual norm after a 1 deg (1 deg/s for the "
              "rate sensors p, r) step fault, divided by the residual's threshold: above 1 an "
              "abrupt fault of that size alone trips the residual. Rebuilt at report time from "
              "the stored base scenario and each flight condition's overrides; a design, no "
              "simulation.")
    df = data.table
    if not data.base_raw:
        page.text("(base_scenario.json missing: no design to rebuild)", "bad")
        return
    ok = df[df["status"] == "ok"]
    conds = (ok if len(ok) else df).drop_duplicates(["altitude_ft", "kcas"]).sort_values(
        ["altitude_ft", "kcas"])
    first = None
    rows = []
    for _, r in conds.iterrows():
        # the thresholds the runs used (stored), not the file as it may be now
        used = _json_cell(r["thresholds"]) or None
        try:
            design, info = build_design(_scenario_of(data, r), threshold_values=used)
        except (FtfcError, ImportError, OSError) as exc:
            rows.append([r["altitude_ft"], r["kcas"], None, f"design failed: {' '.join(str(exc).split())}"])
            continue
        sig = design.signature
        pattern = sig.sensitive.astype(int)
        if first is None:
            first = (r, design)
            same = True
        else:
            same = bool(np.array_equal(pattern, first[1].signature.sensitive.astype(int)))
        pairs = "; ".join(" / ".join(p) for p in sig.not_isolable_pairs()) or "all isolable"
        rows.append([r["altitude_ft"], r["kcas"], same, pairs])
    if first is not None:
        r0, design = first
        sig = design.signature
        thr = design.evaluation.vector(sig.residuals)
        resp = sig.step_peak * DEG / thr[None, :]
        page.table("signature", _table(
            f"Residual peak / threshold for a 1 deg (deg/s) step fault, at "
            f"{format_cell(r0['altitude_ft'])} ft, {format_cell(r0['kcas'])} KCAS",
            ["fault \\ residual", *sig.residuals],
            [[f, *[float(v) if s else 0.0 for v, s in zip(resp[i], sig.sensitive[i])]]
             for i, f in enumerate(sig.faults)],
            note="0: structurally insensitive (the defining zero of eq. (22) / (27)). "
                 "Thresholds: those the runs at this condition used (stored with them)."))
        fig, ax = plt.subplots(figsize=(7, 4.6))
        with np.errstate(divide="ignore"):
            shown = np.where(sig.sensitive, np.log10(np.maximum(resp, 1e-6)), np.nan)
        im = ax.imshow(shown, cmap="magma_r", vmin=-2, vmax=2)
        for (i, j), v in np.ndenumerate(resp):
            ax.text(j, i, format_cell(float(v)) if sig.sensitive[i, j] else "0", ha="center",
                    va="center", fontsize=8, color="white" if sig.sensitive[i, j] and shown[i, j] > 0.8 else "black")
        ax.set_xticks(range(len(sig.residuals)), sig.residuals, rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(sig.faults)), sig.faults, fontsize=8)
        ax.set_xlabel("residual [-]")
        ax.set_ylabel("fault (1 deg or 1 deg/s step) [-]")
        fig.colorbar(im, ax=ax, label="log10(residual peak / threshold) [-]")
        ax.set_title("fault signature: residual peak / threshold (0 = insensitive)", fontsize=9)
        fig.tight_layout()
        page.figure("signature", fig, "Fault signature table of both banks (sensor bank r "
                    "'sensor:*', actuator bank 'actuator:*')")
    page.table("signature_conditions", _table(
        "Sensitivity pattern per flight condition", ["altitude", "airspeed (KCAS)",
                                                     "same pattern as the first", "not isolable"],
        rows, ["ft", "kt", "", ""]))


def _json_cell(text: Any) -> dict:
    try:
        v = json.loads(text) if isinstance(text, str) and text else {}
    except json.JSONDecodeError:
        return {}
    return v if isinstance(v, dict) else {}


def _thresholds(page: _Page, data: CampaignData, summary: dict) -> None:
    from ftfc.analysis.calibration import Thresholds

    page.section("thresholds", "Thresholds")
    df = data.table
    ok = df[df["status"] == "ok"]
    # where they came from: the base scenario's thresholds file at each flight condition, as it
    # is on disk now (the runs store the values they used, the file may have changed since)
    ev = data.base_raw.get("evaluation", {}) if data.base_raw else {}
    files: dict[tuple[float, float], dict[str, Any]] = {}
    loaded: dict[tuple[float, float], Any] = {}
    for _, r in df.drop_duplicates(["altitude_ft", "kcas"]).iterrows():
        key = (float(r["altitude_ft"]), float(r["kcas"]))
        entry: dict[str, Any] = {"altitude_ft": key[0], "kcas": key[1],
                                 "thresholds_file": ev.get("thresholds_file")}
        files[key] = entry
        if not ev.get("thresholds_file"):
            continue
        try:
            path = _scenario_of(data, r).thresholds_path()
            entry["path"] = str(path)
            th = Thresholds.load(path)
        except (FtfcError, OSError) as exc:
            entry["error"] = " ".join(str(exc).split())
            continue
        loaded[key] = th
        entry.update(method=th.method, parameters=dict(th.parameters), n_runs=th.n_runs,
                     n_seeds=len(th.seeds), source_scenario=th.source_scenario)
    summary["thresholds_origin"] = {"given_in_scenario": ev.get("thresholds"),
                                    "files": list(files.values())}
    if not ev.get("thresholds_file"):
        page.text("Thresholds given in the base scenario ([evaluation] thresholds), no file.")
    for e in files.values():
        where = f"At {format_cell(e['altitude_ft'])} ft, {format_cell(e['kcas'])} KCAS: "
        if "method" in e:
            page.text(where + f"thresholds file {e['path']}, method {e['method']} "
                      f"{e['parameters']}, calibrated on {e['n_runs']} fault-free runs "
                      f"({e['n_seeds']} seeds stored) of {e['source_scenario']}.")
        elif "error" in e:
            page.text(where + f"the thresholds file cannot be read now ({e['error']}); the "
                      "values below are those stored with the runs.", "bad")
    if ev.get("thresholds"):
        page.text(f"The base scenario overrides some thresholds by hand: {ev['thresholds']}.")
    # the thresholds the runs used, and this campaign's largest fault-free peaks
    groups: dict[tuple, dict[str, Any]] = {}
    for _, r in ok.iterrows():
        th = _json_cell(r["thresholds"])
        key = (r["mode"], float(r["altitude_ft"]), float(r["kcas"]), json.dumps(th, sort_keys=True))
        g = groups.setdefault(key, {"thresholds": th, "runs": 0, "peaks": {}})
        g["runs"] += 1
        for k, v in _json_cell(r["residual_peak_before_fault"]).items():
            if v is not None:
                g["peaks"][k] = max(g["peaks"].get(k, 0.0), float(v))
    rows = []
    for (mode, alt, kcas, _), g in sorted(groups.items(), key=lambda kv: kv[0]):
        fth = loaded.get((alt, kcas))
        for res, v in sorted(g["thresholds"].items()):
            fv = fth.values.get(res) if fth is not None else None
            cal = fth.details.get(res, {}).get("max_peak") if fth is not None else None
            pk = g["peaks"].get(res)
            rows.append([mode, alt, kcas, g["runs"], res, v, fv,
                         None if fv is None else bool(np.isclose(fv, v, rtol=1e-12, atol=0)),
                         cal, pk, None if pk is None or not v else pk / v])
    page.table("thresholds", _table(
        "Thresholds used by the runs, the file's now, and this campaign's fault-free peaks",
        ["mode", "altitude", "airspeed (KCAS)", "runs", "residual", "threshold used",
         "threshold in file now", "file unchanged", "largest calibration peak",
         "largest fault-free peak here", "peak here / threshold"],
        rows, ["", "ft", "kt", "", "", "-", "-", "", "-", "-", "-"],
        "Residual norms are dimensionless combinations of the observer errors (rad, rad/s). "
        "'Fault-free peak here' is the largest residual norm of the ok runs before any fault "
        "(fault-free runs whole, faulty runs before the onset); near 1 means false alarms are "
        "near."))


def _twins(page: _Page, df: pd.DataFrame, twins: pd.DataFrame | None, summary: dict) -> None:
    page.section("twins", "Linear versus nonlinear verdicts")
    if twins is None or twins.empty:
        page.text("The campaign has no linear twins; set twins = true in its [campaign] table to "
                  "fly the linear twin of every JSBSim run (the B747 linearised at the same trim "
                  "point; same fault, seed, noise and manoeuvre; no turbulence).")
        summary["twins"] = None
        return
    tw = twins.copy()
    for c in ("detected", "detected_linear", "false_alarm", "false_alarm_linear",
              "isolation_correct", "isolation_correct_linear", "verdicts_agree"):
        tw[c] = _bool(tw[c])
    for c in ("isolated_component", "isolated_component_linear"):
        tw[c] = _str(tw[c])
    agree = int(tw["verdicts_agree"].sum())
    summary["twins"] = {"pairs": len(tw), "agree": agree, "disagree": len(tw) - agree}
    page.text(f"{len(tw)} JSBSim runs with their linear twin: the verdicts (detected, isolated "
              f"component, false alarm) agree in {agree} and differ in {len(tw) - agree}.")
    dt = df.set_index("run_id")["dt_s"]
    pairs = tw[tw["jsbsim_run_id"].isin(dt.index) & tw["linear_run_id"].isin(dt.index)]
    off = pairs[~np.isclose(dt.loc[pairs["jsbsim_run_id"]].to_numpy(float),
                            dt.loc[pairs["linear_run_id"]].to_numpy(float), rtol=1e-9, atol=0)]
    if len(off):
        r = off.iloc[0]
        msg = (f"{len(off)} linear twins were flown at another sample time than their JSBSim run "
               f"(e.g. {format_cell(float(dt[r['linear_run_id']]))} s against "
               f"{format_cell(float(dt[r['jsbsim_run_id']]))} s): their observers and thresholds "
               "do not work at the rate they were designed and calibrated for")
        page.notes.append(msg)
        page.text(msg, "bad")
    rows = []
    cases = tw.groupby(["fault_class", "fault_kind"], sort=True)
    for (c, k), g in cases:
        rows.append([c, k, len(g), int(g["verdicts_agree"].sum()), int((~g["verdicts_agree"]).sum()),
                     int(g["isolation_correct"].sum()), int(g["isolation_correct_linear"].sum())])
    page.table("twin_agreement", _table(
        "Agreement per fault class and kind", ["class", "kind", "pairs", "agree", "disagree",
                                                "nonlinear correct", "linear correct"], rows))

    def verdict(r: pd.Series, sfx: str) -> str:
        if r.get("status" + sfx, "ok") != "ok":
            return str(r.get("status" + sfx))
        if r["false_alarm" + sfx]:
            return "false alarm"
        if r["fault_kind"] != "none" and not r["detected" + sfx]:
            return "missed"
        iso = r["isolated_component" + sfx] or "nothing"
        return f"isolated {iso}"

    dis = tw[~tw["verdicts_agree"]]
    page.table("twin_disagreements", _table(
        "Runs where the linear and nonlinear verdicts differ",
        ["JSBSim run", "linear run", "fault", "nonlinear verdict", "nonlinear delay",
         "linear verdict", "linear delay"],
        [[r["jsbsim_run_id"], r["linear_run_id"],
          "none" if r["fault_kind"] == "none" else f"{r['fault_class']} {r['fault_component']} {r['fault_kind']}",
          verdict(r, ""), _plain(r["detection_delay_s"]), verdict(r, "_linear"),
          _plain(r["detection_delay_s_linear"])] for _, r in dis.iterrows()],
        ["", "", "", "", "s", "", "s"],
        "Linear twins fly without turbulence and without the nonlinear aircraft's couplings; a "
        "difference here is what linear analysis would have got wrong about the aircraft."))
    # verdict map
    cases = [(f"{r['fault_class']} {r['fault_component']} {r['fault_kind']}"
              if r["fault_kind"] != "none" else "fault-free", r) for _, r in tw.iterrows()]
    labels = ["correct", "missed", "wrong isolation", "not isolated", "false alarm", "failed"]
    colours = ["#4caf50", "#9e9e9e", "#e53935", "#ffb300", "#8e24aa", "#000000"]

    def code(r: pd.Series, sfx: str) -> int:
        if r.get("status" + sfx, "ok") != "ok":
            return 5
        if r["false_alarm" + sfx]:
            return 4
        if r["fault_kind"] == "none":
            return 0 if not r["isolated_component" + sfx] else 2
        if not r["detected" + sfx]:
            return 1
        if r["isolation_correct" + sfx]:
            return 0
        return 3 if not r["isolated_component" + sfx] else 2

    m = np.array([[code(r, ""), code(r, "_linear")] for _, r in cases], dtype=float)
    fig, ax = plt.subplots(figsize=(6.5, 0.26 * len(cases) + 1.6))
    from matplotlib.colors import ListedColormap
    ax.imshow(m, cmap=ListedColormap(colours), vmin=-0.5, vmax=5.5, aspect="auto")
    for i, (_, r) in enumerate(cases):
        if not r["verdicts_agree"]:
            ax.text(1.6, i, "differs", va="center", fontsize=7, color="#a00")
    ax.set_yticks(np.arange(len(cases) + 1) - 0.5, minor=True)
    ax.grid(which="minor", color="white", lw=0.8)
    ax.tick_params(which="minor", length=0)
    ax.set_yticks(range(len(cases)), [f"{c} ({r['jsbsim_run_id'][:6]})" for c, r in cases], fontsize=7)
    ax.set_xticks([0, 1], ["JSBSim", "linear twin"], fontsize=8)
    ax.set_xlim(-0.5, 2.3)
    ax.set_xlabel("plant [-]", fontsize=8)
    handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in colours]
    ax.legend(handles, labels, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax.set_title("verdict of each run and of its linear twin", fontsize=9)
    fig.tight_layout()
    page.figure("twin_verdicts", fig, "Verdicts of each JSBSim run and of its linear twin")


def _failures(page: _Page, df: pd.DataFrame) -> None:
    page.section("failures", "Failed runs and wrong verdicts")
    bad = df[df["status"] != "ok"]
    page.table("failed_runs", _table(
        "Runs that did not finish ok (left out of every rate)",
        ["run", "seed", "mode", "fault", "status", "reason"],
        [[r["run_id"], int(r["seed"]), r["mode"], _fault_of(r), r["status"], r["reason"]]
         for _, r in bad.iterrows()]))
    ok = df[df["status"] == "ok"]
    wrong = ok[_bool(ok["false_alarm"]) | ~_bool(ok["isolation_correct"])]
    rows = []
    for _, r in wrong.iterrows():
        v = []
        if _bool(pd.Series([r["false_alarm"]])).iloc[0]:
            v.append(f"false alarm at {format_cell(_plain(r['false_alarm_time_s']))} s")
        if _bool(pd.Series([r["missed_detection"]])).iloc[0]:
            v.append("not detected")
        v.append(f"isolated {r['isolated_component'] or 'nothing'}")
        rows.append([r["run_id"], r["mode"], r["twin_of"] or "", _fault_of(r), "; ".join(v),
                     _plain(r["detection_delay_s"])])
    page.table("wrong_verdicts", _table(
        "Ok runs with a false alarm, a missed detection or a wrong or missing isolation",
        ["run", "mode", "twin of", "fault", "verdict", "detection delay"], rows,
        ["", "", "", "", "", "s"]))


def _fault_of(r: pd.Series) -> str:
    if r["fault_kind"] == "none":
        return "none"
    mag, unit = magnitude_for_display(r["fault_class"], r["fault_kind"], r["fault_component"],
                                      _plain(r["fault_magnitude"]))
    size = "" if mag is None else f" {format_cell(mag)} {unit}"
    return f"{r['fault_class']} {r['fault_component']} {r['fault_kind']}{size}"


# ---------------------------------------------------------------------------------------------
# linear versus nonlinear: the numbers
# ---------------------------------------------------------------------------------------------
def signal_mismatch(a: pd.DataFrame, b: pd.DataFrame, columns: Sequence[str],
                    n: int | None = None) -> dict[str, dict[str, float]]:
    """RMS and peak of ``a[c] - b[c]`` over the first ``n`` samples, per column.

    Parameters
    ----------
    a, b : pandas.DataFrame
        Time series on the same time grid (same sample time and start).
    columns : sequence of str
        Columns present in both.
    n : int, optional
        Samples to use; default the shorter length.

    Returns
    -------
    dict
        ``{column: {"rms": ..., "peak": ...}}`` in the columns' stored units.

    Raises
    ------
    ReportError
        A column is missing from either series.
    """
    n = min(len(a), len(b)) if n is None else min(n, len(a), len(b))
    out = {}
    for c in columns:
        if c not in a.columns or c not in b.columns:
            raise ReportError(f"column {c!r} is not in both time series; the two runs were not "
                              "flown with the same model")
        d = a[c].to_numpy(float)[:n] - b[c].to_numpy(float)[:n]
        d = d[np.isfinite(d)]
        out[c] = {"rms": float(np.sqrt(np.mean(d ** 2))) if d.size else math.nan,
                  "peak": float(np.max(np.abs(d))) if d.size else math.nan}
    return out


def residual_floor(nonlinear: pd.DataFrame, linear: pd.DataFrame, thresholds: Mapping[str, float],
                   n: int | None = None) -> dict[str, dict[str, float]]:
    """The fault-free residual floor of each plant against the thresholds.

    With no fault the residuals of the linear plant hold only what sensor noise puts in them;
    those of the nonlinear aircraft add turbulence, linearisation error and actuator
    nonlinearity. The difference of the two floors is what the linear design costs on the
    aircraft; a floor near its threshold means false alarms.

    Parameters
    ----------
    nonlinear, linear : pandas.DataFrame
        Fault-free time series of the two plants (``res_<residual>`` columns).
    thresholds : mapping of str to float
        Residual name -> threshold.
    n : int, optional
        Samples to use (e.g. those flown before a divergence); default all.

    Returns
    -------
    dict
        Per residual: ``threshold``, ``nonlinear_peak``, ``nonlinear_rms``, ``linear_peak``,
        ``linear_rms``, ``nonlinear_peak_over_threshold``, ``linear_peak_over_threshold`` and
        ``peak_ratio`` (nonlinear / linear peak), in the residual's units.
    """
    out = {}
    for name, thr in thresholds.items():
        col = f"res_{name}"
        if col not in nonlinear.columns or col not in linear.columns:
            continue
        vals = []
        for ts in (nonlinear, linear):
            v = ts[col].to_numpy(float)[:n]
            v = v[np.isfinite(v)]
            vals.append((float(v.max()) if v.size else math.nan,
                         float(np.sqrt(np.mean(v ** 2))) if v.size else math.nan))
        (pn, rn), (pl, rl) = vals
        out[name] = {"threshold": float(thr), "nonlinear_peak": pn, "nonlinear_rms": rn,
                     "linear_peak": pl, "linear_rms": rl,
                     "nonlinear_peak_over_threshold": pn / thr if thr else math.nan,
                     "linear_peak_over_threshold": pl / thr if thr else math.nan,
                     "peak_ratio": pn / pl if pl else math.nan}
    return out


def _state_columns(ts: pd.DataFrame) -> list[str]:
    known = ("beta_rad", "p_rad_s", "r_rad_s", "phi_rad")
    cols = [c for c in known if c in ts.columns]
    return cols


def _flown(summary: dict, ts: pd.DataFrame) -> int:
    """Samples flown: a run that diverged stops early and its series are zero after that."""
    if not summary.get("diverged"):
        return len(ts)
    cols = _state_columns(ts)
    if not cols:
        return len(ts)
    nz = np.flatnonzero(np.any(ts[cols].to_numpy(float) != 0.0, axis=1))
    return int(nz[-1] + 1) if nz.size else len(ts)


def _name_unit(col: str) -> tuple[str, str]:
    for suf, unit in (("_rad_s", "deg/s"), ("_rad", "deg")):
        if col.endswith(suf):
            return col[: -len(suf)], unit
    return col, "-"


# ---------------------------------------------------------------------------------------------
# the comparison report
# ---------------------------------------------------------------------------------------------
def compare_report(nonlinear_folder: str | Path, linear_folder: str | Path,
                   output: str | Path) -> Report:
    """Write the linear-versus-nonlinear report from two stored run folders.

    Parameters
    ----------
    nonlinear_folder : str or Path
        Run folder of the JSBSim-mode run (:func:`ftfc.experiment.results.write_run`).
    linear_folder : str or Path
        Run folder of its linear twin (the same scenario in linear mode).
    output : str or Path
        Report folder.

    Returns
    -------
    Report

    Raises
    ------
    ReportError
        A folder is not a run folder, the first is not a JSBSim run or the second not a linear
        one, or the two runs are not twins (different sample time, length, seed or fault).
    """
    s_nl, ts_nl, tw_nl = read_run(nonlinear_folder)
    s_li, ts_li, tw_li = read_run(linear_folder)
    if s_nl.get("mode") != "jsbsim":
        raise ReportError(f"{nonlinear_folder}: a {s_nl.get('mode')!r} run; the first folder must "
                          "hold the JSBSim (nonlinear) run")
    if s_li.get("mode") != "linear":
        raise ReportError(f"{linear_folder}: a {s_li.get('mode')!r} run; the second folder must "
                          "hold the linear twin")
    for key in ("dt_s", "iterations", "seed", "fault"):
        if s_nl.get(key) != s_li.get(key) and not (key == "dt_s" and math.isclose(
                s_nl.get(key) or 0, s_li.get(key) or 0, rel_tol=1e-12)):
            raise ReportError(f"{nonlinear_folder} and {linear_folder} are not twins: {key} "
                              f"{s_nl.get(key)!r} vs {s_li.get(key)!r}; fly them with `ftfc compare`")
    faulty = s_nl.get("fault") is not None
    # fault-free series of each plant: the twin of a faulty run, or the run itself
    ff_nl, ff_li = (tw_nl, tw_li) if faulty else (ts_nl, ts_li)
    out = Path(output)
    page = _Page("compare", f"Linear versus nonlinear: {s_nl.get('scenario')}",
                 f"{_fault_label(s_nl.get('fault'))}; seed {s_nl.get('seed')}; "
                 f"{format_cell(s_nl.get('duration_s'))} s at {format_cell(s_nl.get('dt_s'))} s; "
                 f"runs {Path(nonlinear_folder)} (JSBSim) and {Path(linear_folder)} (linear)", out)
    thr = s_nl.get("thresholds") or {}
    n = min(_flown(s_nl, ts_nl), _flown(s_li, ts_li))
    summary: dict[str, Any] = {
        "source": {"nonlinear_folder": str(Path(nonlinear_folder).resolve()),
                   "linear_folder": str(Path(linear_folder).resolve()),
                   "scenario": s_nl.get("scenario"), "scenario_hash": {
                       "jsbsim": s_nl.get("scenario_hash"), "linear": s_li.get("scenario_hash")},
                   "seed": s_nl.get("seed"), "fault": s_nl.get("fault"),
                   "samples_compared": n},
    }
    if n < len(ts_nl):
        page.notes.append(f"a run diverged: the mismatch is taken over the first {n} samples "
                          f"({format_cell(n * s_nl['dt_s'])} s) flown by both")
    if faulty and (ff_nl is None or ff_li is None):
        page.notes.append("a fault-free twin series is missing (flown with --no-twin): no "
                          "fault-free residual floor")
    for note in page.notes:
        page.text(note, "bad")
    _cmp_verdicts(page, s_nl, s_li, summary)
    _cmp_model(page, s_nl, summary)
    _cmp_overlays(page, s_nl, ts_nl, ts_li, thr, n)
    _cmp_mismatch(page, ts_nl, ts_li, ff_nl, ff_li, thr, n, faulty, summary)
    _cmp_floor(page, s_nl, ff_nl, ff_li, thr, n, summary)
    _cmp_timeline(page, s_nl, s_li, ts_nl, ts_li)
    return page.write(summary)


def _verdict_row(s: dict) -> dict[str, Any]:
    tr = s.get("tracking") or {}
    return {"fault onset": s.get("fault_onset_time_s"), "first detection": s.get("first_detection_time_s"),
            "detected after onset": s.get("detected_time_s"),
            "detection delay": (s["detected_time_s"] - s["fault_onset_time_s"]
                                if s.get("detected_time_s") is not None and s.get("fault_onset_time_s") is not None
                                else None),
            "isolated": s.get("isolated") or "nothing", "isolated at": s.get("isolated_time_s"),
            "accommodated at": s.get("accommodated_time_s"),
            "false alarm": bool(s.get("false_alarm")), "diverged": bool(s.get("diverged")),
            "tracking RMS": None if tr.get("rms_rad") is None else tr["rms_rad"] * RAD2DEG,
            "tracking ratio to fault-free": tr.get("ratio_to_fault_free")}


def _cmp_verdicts(page: _Page, s_nl: dict, s_li: dict, summary: dict) -> None:
    page.section("verdicts", "Verdicts")
    rows_ = {m: _verdict_row(s) for m, s in (("jsbsim", s_nl), ("linear", s_li))}
    cols = list(rows_["jsbsim"])
    units = ["s", "s", "s", "s", "", "s", "s", "", "", "deg", "-"]
    page.table("verdicts", _table("Detection, isolation and accommodation of both plants",
                                  ["plant", *cols],
                                  [[_MODE_NAME[m], *r.values()] for m, r in rows_.items()],
                                  ["", *units],
                                  "Tracking RMS: of the tracked bank angle from accommodation (or "
                                  "the onset) to the end, against the reference."))
    summary["verdicts"] = rows_
    for m, s in (("jsbsim", s_nl), ("linear", s_li)):
        if s.get("diverged"):
            page.text(f"{_MODE_NAME[m]} run diverged: {s.get('diverged_reason')}", "bad")


def _cmp_model(page: _Page, s_nl: dict, summary: dict) -> None:
    page.section("model", "Trim point and linear model")
    trim = s_nl.get("trim") or {}
    rows = []
    for k, v in trim.items():
        if v is None or isinstance(v, (dict, list, str)):
            continue
        name, val, unit = _quantity(k, float(v))
        rows.append([name, val, unit])
    page.table("trim", _table("Trim point of the B747 (JSBSim trim at the scenario's flight "
                              "condition)", ["quantity", "value", "unit"], rows))
    lm = s_nl.get("linear_model") or {}
    modes = lm.get("modes") or {}
    mrows = [[name, m.get("real_1_s"), m.get("imag_rad_s"), m.get("natural_frequency_rad_s"),
              m.get("damping"), m.get("time_constant_s"), (m.get("real_1_s") or 0) < 0]
             for name, m in modes.items()]
    page.table("modes", _table("Lateral modes of the linear model", [
        "mode", "real part", "imaginary part", "natural frequency", "damping", "time constant",
        "stable"], mrows, ["", "1/s", "rad/s", "rad/s", "-", "s", ""],
        "Time constant -1/real part; negative for an unstable mode (the spiral usually is)."))
    summary["modes"] = modes
    summary["trim"] = trim
    A, B = lm.get("A"), lm.get("B")
    if A and B:
        states = ["beta", "p", "r", "phi"][:len(A)]
        page.table("linear_model", _table(
            "Linear lateral model x' = A x + B u (states beta [rad], p [rad/s], r [rad/s], phi "
            "[rad]; inputs aileron, rudder [rad]); stored units",
            ["state", *[f"A: {s}" for s in states], "B: aileron", "B: rudder"][:1 + len(A) + len(B[0])],
            [[s, *a, *b] for s, a, b in zip(states, A, B)],
            note=f"Largest deviation from JSBSim's FGLinearization: A "
                 f"{format_cell(lm.get('fglinearization_max_abs_dev_A'))}, B "
                 f"{format_cell(lm.get('fglinearization_max_abs_dev_B'))}."))
    env = s_nl.get("flight_envelope_seen") or {}
    if env:
        page.table("envelope_seen", _table(
            "Flight envelope the nonlinear run went through", ["quantity", "value", "unit"],
            [["altitude min", env.get("altitude_min_ft"), "ft"],
             ["altitude max", env.get("altitude_max_ft"), "ft"],
             ["airspeed min", env.get("kcas_min_kt"), "kt"],
             ["airspeed max", env.get("kcas_max_kt"), "kt"],
             ["largest bank", env.get("bank_max_deg"), "deg"]]))


def _quantity(key: str, v: float) -> tuple[str, float, str]:
    for suf, unit, f in (("_rad_s2", "deg/s2", RAD2DEG), ("_rad_s", "deg/s", RAD2DEG),
                         ("_rad", "deg", RAD2DEG), ("_ft_s2", "ft/s2", 1.0), ("_fps", "ft/s", 1.0),
                         ("_psf", "lbf/ft2", 1.0), ("_ft", "ft", 1.0), ("_kt", "kt", 1.0),
                         ("_norm", "-", 1.0)):
        if key.endswith(suf):
            return key[: -len(suf)], v * f, unit
    return key, v, "-"


def _overlay(page: _Page, name: str, cols: Sequence[str], ts_nl: pd.DataFrame,
             ts_li: pd.DataFrame, s_nl: dict, n: int, caption: str, title: str,
             thresholds: Mapping[str, float] | None = None, log: bool = False) -> None:
    fig, axes = plt.subplots(len(cols), 1, figsize=(9, 1.75 * len(cols) + 0.8), sharex=True,
                             squeeze=False)
    t = ts_nl["time_s"].to_numpy(float)[:n]
    for ax, c in zip(axes[:, 0], cols):
        for mode, ts in (("jsbsim", ts_nl), ("linear", ts_li)):
            v, unit = to_display(c, ts[c].to_numpy(float)[:n])
            if thresholds is not None:
                unit = "-"
            ax.plot(t, v, lw=1.0, **_MODE_STYLE[mode])
        if thresholds is not None:
            res = c[len("res_"):]
            if res in thresholds:
                ax.axhline(thresholds[res], color="tab:red", lw=1.0, ls=":",
                           label=f"threshold {format_cell(thresholds[res])}")
            ax.set_ylabel(f"||{res}|| [{unit}]", fontsize=8)
            if log:
                ax.set_yscale("log")
                lo = thresholds.get(res, 1e-4) / 100
                ax.set_ylim(bottom=lo)
        else:
            nm, unit = _name_unit(c[2:] if c.startswith("y_") else c)
            ax.set_ylabel(f"{nm} [{unit}]", fontsize=8)
        if s_nl.get("fault_onset_time_s") is not None:
            ax.axvline(s_nl["fault_onset_time_s"], color="0.4", ls="-.", lw=0.8, label="fault onset")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper left", ncol=4)
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    page.figure(name, fig, caption)


def _cmp_overlays(page: _Page, s_nl: dict, ts_nl: pd.DataFrame, ts_li: pd.DataFrame,
                  thr: Mapping[str, float], n: int) -> None:
    page.section("overlays", "States, outputs and residuals of both plants")
    states = _state_columns(ts_nl)
    _overlay(page, "states", states, ts_nl, ts_li, s_nl, n,
             "States (deviations from trim) of the nonlinear aircraft and its linear twin",
             "states, deviation from trim")
    outputs = [c for c in ts_nl.columns if c.startswith("y_") and
               not c.startswith(("y_primary", "y_redundant"))]
    _overlay(page, "outputs", outputs, ts_nl, ts_li, s_nl, n,
             "Measured outputs (the sensors in use, noise included) of both plants",
             "measured outputs")
    res = [c for c in ts_nl.columns if c.startswith("res_")]
    _overlay(page, "residuals", res, ts_nl, ts_li, s_nl, n,
             "Residual norms of both banks with their thresholds (log scale; a residual fires at "
             "or above its threshold for the persistence time)", "residual norms",
             thresholds=thr, log=True)


def _cmp_mismatch(page: _Page, ts_nl, ts_li, ff_nl, ff_li, thr, n: int, faulty: bool,
                  summary: dict) -> None:
    page.section("mismatch", "Mismatch of the two plants")
    states = _state_columns(ts_nl)
    m = signal_mismatch(ts_nl, ts_li, states, n)
    m_ff = signal_mismatch(ff_nl, ff_li, states, n) if faulty and ff_nl is not None and \
        ff_li is not None else None
    rows = []
    for c in states:
        nm, unit = _name_unit(c)
        row = [nm, unit, m[c]["rms"] * RAD2DEG, m[c]["peak"] * RAD2DEG]
        if faulty:
            row += [None if m_ff is None else m_ff[c]["rms"] * RAD2DEG,
                    None if m_ff is None else m_ff[c]["peak"] * RAD2DEG]
        rows.append(row)
    cols = ["state", "unit", "RMS of difference", "peak of difference"]
    if faulty:
        cols = ["state", "unit", "RMS, with fault", "peak, with fault", "RMS, fault-free",
                "peak, fault-free"]
    page.table("state_mismatch", _table("States: nonlinear minus linear (deviations from trim), "
                                        "in the unit of each row", cols, rows))
    res = [c for c in ts_nl.columns if c.startswith("res_")]
    r = signal_mismatch(ts_nl, ts_li, res, n)
    rrows = []
    for c in res:
        name = c[len("res_"):]
        t = thr.get(name)
        rrows.append([name, t, r[c]["rms"], r[c]["peak"], None if not t else r[c]["peak"] / t])
    page.table("residual_mismatch", _table(
        "Residual norms: nonlinear minus linear, over the run" + (" with the fault" if faulty else ""),
        ["residual", "threshold", "RMS of difference", "peak of |difference|", "peak / threshold"],
        rrows, ["", "-", "-", "-", "-"]))
    summary["state_mismatch"] = {c: {"with_fault": m[c], "fault_free": None if m_ff is None else m_ff[c]}
                                 for c in states}
    summary["residual_mismatch"] = {c[len("res_"):]: r[c] for c in res}
    fig, axes = plt.subplots(len(states), 1, figsize=(9, 1.6 * len(states) + 0.8), sharex=True,
                             squeeze=False)
    t = ts_nl["time_s"].to_numpy(float)[:n]
    for ax, c in zip(axes[:, 0], states):
        d, unit = to_display(c, ts_nl[c].to_numpy(float)[:n] - ts_li[c].to_numpy(float)[:n])
        ax.plot(t, d, lw=1.0, color="tab:purple", label="with fault" if faulty else "run")
        if m_ff is not None:
            dff, _ = to_display(c, ff_nl[c].to_numpy(float)[:n] - ff_li[c].to_numpy(float)[:n])
            ax.plot(t, dff, lw=0.9, ls="--", color="0.3", label="fault-free twins")
        ax.set_ylabel(f"d{_name_unit(c)[0]} [{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle("state mismatch, nonlinear minus linear", fontsize=10)
    fig.tight_layout()
    page.figure("state_mismatch", fig, "State mismatch: nonlinear minus linear twin, with the "
                "fault and between the fault-free twins")


def _cmp_floor(page: _Page, s_nl: dict, ff_nl, ff_li, thr, n: int, summary: dict) -> None:
    page.section("floor", "Fault-free residual floor")
    if ff_nl is None or ff_li is None:
        page.text("(no fault-free series stored)")
        summary["residual_floor"] = None
        return
    fl = residual_floor(ff_nl, ff_li, thr, n)
    worst = max(fl, key=lambda k: fl[k]["nonlinear_peak_over_threshold"] or 0.0) if fl else None
    summary["residual_floor"] = fl
    summary["residual_floor_worst"] = None if worst is None else {
        "residual": worst, "nonlinear_peak_over_threshold": fl[worst]["nonlinear_peak_over_threshold"]}
    page.text("With no fault, the linear twin's residuals hold sensor noise only; the nonlinear "
              "aircraft's add turbulence, linearisation error and the actuators' nonlinearity. "
              "A nonlinear floor near its threshold (peak / threshold near 1) means false alarms; "
              "the ratio of the two peaks is what the linear design loses on the aircraft. "
              "Linear mode flies without turbulence.")
    page.table("residual_floor", _table(
        "Fault-free residual norms of both plants against the thresholds",
        ["residual", "threshold", "nonlinear peak", "nonlinear RMS", "linear peak", "linear RMS",
         "nonlinear peak / threshold", "linear peak / threshold", "nonlinear / linear peak"],
        [[k, v["threshold"], v["nonlinear_peak"], v["nonlinear_rms"], v["linear_peak"],
          v["linear_rms"], v["nonlinear_peak_over_threshold"], v["linear_peak_over_threshold"],
          v["peak_ratio"]] for k, v in fl.items()],
        ["", "-", "-", "-", "-", "-", "-", "-", "-"],
        "Over the whole fault-free run" + (f" (first {n} samples)" if n < len(ff_nl) else "") + "."))
    res = [f"res_{k}" for k in fl]
    _overlay(page, "residual_floor", res, ff_nl, ff_li, {**s_nl, "fault_onset_time_s": None}, n,
             "Fault-free residual norms of the nonlinear aircraft and of the linear twin, with "
             "the thresholds (log scale)", "fault-free residual floor", thresholds=thr, log=True)


def _cmp_timeline(page: _Page, s_nl: dict, s_li: dict, ts_nl: pd.DataFrame,
                  ts_li: pd.DataFrame) -> None:
    page.section("timeline", "Detection and isolation timelines")
    labels = sorted({str(v) for ts in (ts_nl, ts_li) for v in _str(ts["isolated"]) if v})
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 2.2 + 0.35 * max(len(labels), 2)),
                                   sharex=True, gridspec_kw={"height_ratios": [1, max(len(labels), 2) / 2]})
    for lane, (mode, ts, s) in enumerate((("jsbsim", ts_nl, s_nl), ("linear", ts_li, s_li))):
        y = 1 - lane
        t = ts["time_s"].to_numpy(float)
        det = _bool(ts["detected"]).to_numpy()
        st = _MODE_STYLE[mode]
        ax1.fill_between(t, y - 0.35, y + 0.35, where=det, color=st["color"], alpha=0.5,
                         step="post", lw=0)
        for key, marker, lab in (("first_detection_time_s", "v", "first detection"),
                                 ("isolated_time_s", "D", "isolated"),
                                 ("accommodated_time_s", "s", "accommodated")):
            if s.get(key) is not None:
                ax1.plot(s[key], y, marker, color="k", ms=6, label=lab if lane == 0 else None)
        if s.get("isolated_time_s") is not None:
            ax1.annotate(f" {s.get('isolated')}", (s["isolated_time_s"], y + 0.15), fontsize=7)
        iso = _str(ts["isolated"]).to_numpy()
        on = iso != ""
        code = np.array([labels.index(v) for v in iso[on]], dtype=float)
        ax2.plot(t[on], code + (0.1 if lane == 0 else -0.1), "|", ms=12, mew=2.0,
                 color=st["color"], label=st["label"])
    events = [s.get(k) for s in (s_nl, s_li) for k in ("first_detection_time_s", "isolated_time_s",
                                                         "accommodated_time_s")]
    events = [e for e in events if e is not None]
    onset = s_nl.get("fault_onset_time_s")
    t_end = float(ts_nl["time_s"].iloc[-1])
    if onset is not None:
        # the decisions take fractions of a second: zoom on them, the whole run is in the overlays
        lo, hi = max(onset - 1.0, 0.0), min(max(events + [onset]) + 1.0, t_end)
        zoom = f"; zoom {format_cell(lo)} s to {format_cell(hi)} s"
    else:
        lo, hi, zoom = 0.0, t_end, ""
    for ax in (ax1, ax2):
        if onset is not None:
            ax.axvline(onset, color="0.4", ls="-.", lw=0.8)
        ax.set_xlim(lo, hi)
        ax.grid(alpha=0.3)
    ax1.set_yticks([1, 0], [_MODE_NAME["jsbsim"], _MODE_NAME["linear"]], fontsize=8)
    ax1.set_ylim(-0.6, 1.6)
    ax1.set_title(f"shaded: detected flag set; dash-dot: fault onset{zoom}", fontsize=8, loc="left")
    ax1.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax2.set_yticks(range(len(labels)), labels or [], fontsize=8)
    ax2.set_ylim(-0.6, max(len(labels), 1) - 0.4)
    ax2.set_ylabel("isolated fault [-]", fontsize=8)
    ax2.set_title("isolation decisions (the label at the steps the banks isolate)", fontsize=8,
                  loc="left")
    ax2.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    ax2.set_xlabel("time [s]")
    fig.tight_layout()
    page.figure("timeline", fig, "Detection (shaded) and isolation decisions of both plants "
                "against time")


# ---------------------------------------------------------------------------------------------
# flying the comparison, and the report of any folder
# ---------------------------------------------------------------------------------------------
def compare_scenario(scenario, output: str | Path, *, figures: bool = True) -> Report:
    """Fly a JSBSim scenario and its linear twin, store both, and write their comparison.

    The only function of this module that flies: both modes with their fault-free twins
    (:func:`ftfc.experiment.runner.run_scenario`) into ``output/nonlinear`` and ``output/linear``
    (:func:`ftfc.experiment.results.write_run`), then :func:`compare_report` from those folders into
    ``output/report``.

    Parameters
    ----------
    scenario : Scenario or str or Path
        A JSBSim-mode scenario (or its file). Its linear twin is the scenario in linear mode at
        the same sample time: the B747 linearised at the same trim point, same seed, noise,
        manoeuvre and fault.
    output : str or Path
        Folder; its ``nonlinear``, ``linear`` and ``report`` sub-folders are (over)written.
    figures : bool
        Also write each run's own figures into its folder.

    Raises
    ------
    ReportError
        The scenario is not a JSBSim-mode scenario.
    """
    from ftfc.experiment.results import write_run
    from ftfc.experiment.runner import run_scenario
    from ftfc.experiment.scenarios import Scenario, load_scenario

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if sc.mode != "jsbsim":
        raise ReportError(f"{sc.path}: compare needs a JSBSim-mode scenario (mode = \"jsbsim\"); "
                          f"this one is {sc.mode!r}, and its linear twin is made from it")
    if sc.section("model")["source"] != "jsbsim":
        raise ReportError(f"{sc.path}: compare needs model.source = \"jsbsim\" (the linear twin "
                          "flies the B747 linearised at the scenario's trim point)")
    out = Path(output)
    # Scenario.in_mode("linear") alone re-derives the sample time from the linear default
    # (0.01 s) when the file leaves dt_s out; the twin must keep JSBSim's 1/120 s (rate_divisor)
    linear = sc.with_overrides({"mode": "linear", "simulation.dt_s": sc.dt_s,
                                "simulation.rate_divisor": None})
    nl = run_scenario(sc, twin=True)
    write_run(nl, out / "nonlinear", figures=figures)
    li = run_scenario(linear, twin=True)
    write_run(li, out / "linear", figures=figures)
    return compare_report(out / "nonlinear", out / "linear", out / "report")


def build_report(folder: str | Path, output: str | Path | None = None, *,
                 signature: bool = True) -> Report:
    """The report of any stored result folder: a campaign, or a comparison made by ``compare``.

    A folder with ``campaign.json`` gets :func:`campaign_report`; one with ``nonlinear/`` and
    ``linear/`` run folders gets :func:`compare_report` (default output ``folder/report``).

    Raises
    ------
    ReportError
        The folder is neither.
    """
    folder = Path(folder)
    if (folder / "campaign.json").exists():
        return campaign_report(folder, output, signature=signature)
    if (folder / "nonlinear" / "summary.json").exists() and (folder / "linear" / "summary.json").exists():
        return compare_report(folder / "nonlinear", folder / "linear",
                              Path(output) if output is not None else folder / "report")
    if not folder.is_dir():
        raise ReportError(f"{folder}: no such folder; give a campaign folder (`ftfc campaign FILE "
                          "-o DIR`) or a comparison folder (`ftfc compare SCENARIO -o DIR`)")
    raise ReportError(f"{folder}: neither a campaign folder (campaign.json) nor a comparison "
                      "folder (nonlinear/ and linear/ run folders); make one with `ftfc campaign "
                      "FILE -o DIR` or `ftfc compare SCENARIO -o DIR`")
