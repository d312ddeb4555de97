"""The per-run table of a campaign: one row per run, its columns, and the tables made of rows.

:func:`make_row` turns a run's summary (or its failure) into the row that goes to the row log
(:mod:`ftfc.experiment.rowlog`) and into ``runs.csv``; :data:`RUN_COLUMNS` are its columns in
order; :func:`runs_table` makes the table from rows, :func:`twin_table` sets each JSBSim run next
to its linear twin and :func:`summary_text` says the counts for the terminal. Times in s,
altitudes in ft, airspeeds in kt (KCAS), angles in rad unless a column says ``_deg``; a fault's
magnitude is ``fault_magnitude_si`` in the unit named by ``fault_magnitude_unit``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from typing import Any

import pandas as pd

from ftfc import __version__
from ftfc.experiment.campaign_file import canonical
from ftfc.experiment.plan import PlannedRun
from ftfc.experiment.scenarios import magnitude_unit

__all__ = ["RUN_COLUMNS", "make_row", "runs_table", "twin_table", "counts", "summary_text",
           "check_table", "RENAMED"]

#: Columns of the per-run table, in order (those :mod:`ftfc.analysis.aggregates` needs and more).
RUN_COLUMNS = (
    "run_id", "index", "campaign", "replicate", "scenario", "mode", "seed", "scenario_hash",
    "ftfc_version", "twin_of", "overrides",
    "altitude_ft", "kcas", "turbulence", "fault_class", "fault_kind", "fault_component",
    "fault_segment", "fault_magnitude_si", "fault_magnitude_unit", "onset_time_s", "dt_s", "duration_s",
    "status", "reason", "attempts", "diverged",
    "first_detection_time_s", "detected", "detected_time_s", "detection_delay_s",
    "isolated_component", "isolated_time_s", "isolation_delay_s", "isolation_correct",
    "false_alarm", "false_alarm_time_s", "missed_detection", "accommodated_time_s",
    "accommodation", "tracking_window_start_s", "tracking_rms_rad", "tracking_fault_free_rms_rad",
    "tracking_ratio", "thresholds", "residual_peak_before_fault", "residual_peak_after_fault",
    "extra", "design_id",
)
_JSON_COLUMNS = ("overrides", "thresholds", "residual_peak_before_fault",
                 "residual_peak_after_fault", "extra")


_SUMMARY_KEYS = {
    "scenario", "scenario_path", "scenario_hash", "ftfc_version", "mode", "seed", "dt_s",
    "iterations", "duration_s", "fault", "fault_onset_step", "fault_onset_time_s",
    "first_detection_step", "first_detection_time_s", "detected_step", "detected_time_s",
    "isolated", "isolated_fault", "isolated_step", "isolated_time_s", "isolation_correct",
    "accommodated_step", "accommodated_time_s", "accommodation", "false_alarm",
    "missed_detection", "thresholds", "residual_peak_before_fault", "residual_peak_after_fault",
    "diverged", "diverged_reason", "metrics", "tracking", "design",
    "deviation_from_fault_free_last_20pct",
}


def _num(v: Any) -> float:
    return math.nan if v is None else float(v)


def make_row(run: PlannedRun, campaign: str, summary: dict | None, error: str | None = None) -> dict:
    """The run's row of the per-run table (JSON-ready; NaN for absent numbers)."""
    sc = run.scenario
    # the banks' fault names the row; engine failures flown beside it are in ``overrides``
    banks = [x for x in sc.faults if x.target != "engine"]
    f = banks[0] if banks else (sc.faults[0] if sc.faults else None)
    flight = sc.section("flight")
    row: dict[str, Any] = {
        "run_id": run.run_id, "index": run.index, "campaign": campaign,
        "replicate": run.replicate, "scenario": sc.name, "mode": sc.mode, "seed": run.seed,
        "scenario_hash": sc.digest(), "ftfc_version": __version__, "twin_of": run.twin_of,
        "overrides": canonical(run.overrides),
        "altitude_ft": float(flight["altitude_ft"]), "kcas": float(flight["kcas"]),
        "turbulence": sc.section("turbulence")["kind"],
        "fault_class": f.target if f else "none", "fault_kind": f.kind if f else "none",
        "fault_component": f.component if f else "none",
        "fault_segment": f.segment + 1 if f else 0,
        "fault_magnitude_si": float(f.magnitude) if f else math.nan,
        "fault_magnitude_unit": magnitude_unit(sc.raw, f) if f else "",
        "onset_time_s": float(f.onset_s) if f else math.nan,
        "dt_s": sc.dt_s, "duration_s": sc.n_steps * sc.dt_s,
    }
    nan = math.nan
    metrics = {"first_detection_time_s": nan, "detected": False, "detected_time_s": nan,
               "detection_delay_s": nan, "isolated_component": "", "isolated_time_s": nan,
               "isolation_delay_s": nan, "isolation_correct": False, "false_alarm": False,
               "false_alarm_time_s": nan, "missed_detection": False, "accommodated_time_s": nan}
    if summary is None:
        row.update(status="error", reason=error or "unknown error", diverged=False, **metrics,
                   accommodation="", tracking_window_start_s=nan, tracking_rms_rad=nan,
                   tracking_fault_free_rms_rad=nan, tracking_ratio=nan, thresholds="{}",
                   residual_peak_before_fault="{}", residual_peak_after_fault="{}", extra="{}")
        return _finite(row)
    m = summary.get("metrics") or {}
    metrics.update({k: m[k] for k in metrics if k in m})
    diverged = bool(summary.get("diverged"))
    acc = summary.get("accommodation")
    tr = summary.get("tracking") or {}
    extra = {k: v for k, v in summary.items() if k not in _SUMMARY_KEYS}
    if f is not None and summary.get("fault_onset_time_s") is not None:
        row["onset_time_s"] = float(summary["fault_onset_time_s"])  # the onset step's time
    row.update(
        status="diverged" if diverged else "ok",
        reason=(summary.get("diverged_reason") or "diverged") if diverged else "",
        diverged=diverged,
        duration_s=float(summary.get("duration_s", row["duration_s"])),
        **{k: (_num(v) if k.endswith("_s") else v) for k, v in metrics.items()},
        accommodation="" if not acc else str(acc.get("kind", acc)) + (
            f" ({acc['failed_actuator']})" if isinstance(acc, dict) and acc.get("failed_actuator") else ""),
        tracking_window_start_s=_num(tr.get("window_start_s")),
        tracking_rms_rad=_num(tr.get("rms_rad")),
        tracking_fault_free_rms_rad=_num(tr.get("fault_free_rms_rad")),
        tracking_ratio=_num(tr.get("ratio_to_fault_free")),
        thresholds=canonical(summary.get("thresholds") or {}),
        residual_peak_before_fault=canonical(summary.get("residual_peak_before_fault") or {}),
        residual_peak_after_fault=canonical(summary.get("residual_peak_after_fault") or {}),
        extra=canonical(_jsonable(extra)),
    )
    row["isolated_component"] = row["isolated_component"] or ""
    return _finite(row)


def _jsonable(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=str, allow_nan=True).replace("NaN", "null")
                      .replace("-Infinity", "null").replace("Infinity", "null"))


def _finite(row: dict) -> dict:
    """Non-finite floats as None: the JSON lines are strict JSON (None reads back as NaN)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


def runs_table(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The per-run table from rows, in plan order (``index``), columns :data:`RUN_COLUMNS`."""
    df = pd.DataFrame(list(rows))
    for old, new in RENAMED.items():  # a table written before the column was renamed
        if old in df.columns and new not in df.columns:
            df[new] = df[old]
    for c in RUN_COLUMNS:
        if c not in df.columns:
            df[c] = None
    df = df[list(RUN_COLUMNS)]
    if len(df):
        df = df.sort_values("index", kind="stable").reset_index(drop=True)
    for c in df.columns:
        if c.endswith("_s") or c in ("fault_magnitude_si", "tracking_rms_rad", "tracking_ratio",
                                     "tracking_fault_free_rms_rad", "altitude_ft", "kcas"):
            df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    for c in ("reason", "twin_of", "isolated_component", "accommodation", "fault_magnitude_unit"):
        df[c] = df[c].astype(object).where(df[c].notna(), "").astype(str)
    return df


#: Columns renamed for their units (old name -> new): a table written before is read with the
#: new name (:func:`runs_table`, :func:`check_table`).
RENAMED = {"fault_magnitude": "fault_magnitude_si"}



def counts(df: pd.DataFrame) -> dict[str, Any]:
    out: dict[str, Any] = {"runs": int(len(df))}
    for status in ("ok", "diverged", "error"):
        out[status] = int((df["status"] == status).sum())
    per_mode = {}
    for mode, g in df.groupby("mode", sort=True):
        ok = g[g["status"] == "ok"]
        ff = ok[ok["fault_kind"] == "none"]
        faulty = ok[ok["fault_kind"] != "none"]
        per_mode[str(mode)] = {
            "runs": int(len(g)), "ok": int(len(ok)), "fault_free_runs": int(len(ff)),
            "false_alarms": int(ok["false_alarm"].astype(bool).sum()),
            "false_alarms_fault_free": int(ff["false_alarm"].astype(bool).sum()),
            "faulty_runs": int(len(faulty)),
            "detected": int(faulty["detected"].astype(bool).sum()),
            "isolated_correctly": int(faulty["isolation_correct"].astype(bool).sum()),
            "diverged": int((g["status"] == "diverged").sum()),
            "error": int((g["status"] == "error").sum()),
        }
    out["by_mode"] = per_mode
    return out



def twin_table(df: pd.DataFrame) -> pd.DataFrame:
    """Each JSBSim run next to its linear twin: where the verdicts of the two plants differ."""
    cols = ["status", "detected", "detection_delay_s", "isolated_component", "isolation_correct",
            "false_alarm", "tracking_ratio"]
    twins = df.loc[df["twin_of"] != "", ["run_id", "twin_of", *cols]]
    nonlinear = df[["run_id", "fault_class", "fault_kind", "fault_component", *cols]]
    out = nonlinear.merge(twins.rename(columns={"run_id": "linear_run_id"}), left_on="run_id",
                          right_on="twin_of", suffixes=("", "_linear"))
    out = out.drop(columns="twin_of").rename(columns={"run_id": "jsbsim_run_id"})
    out["verdicts_agree"] = ((out["detected"] == out["detected_linear"])
                             & (out["isolated_component"] == out["isolated_component_linear"])
                             & (out["false_alarm"] == out["false_alarm_linear"]))
    return out


def summary_text(table: pd.DataFrame, name: str = "", wall_time_s: float | None = None,
                 executor: str = "", max_exceptions: int = 12) -> str:
    """A few lines for the terminal: counts, false alarms, isolation per mode, the exceptions."""
    c = counts(table)
    head = f"{name}: " if name else ""
    when = f" in {wall_time_s:.1f} s" if wall_time_s is not None else ""
    on = f" on {executor}" if executor else ""
    lines = [f"{head}{c['runs']} runs ({c['ok']} ok, {c['diverged']} diverged, {c['error']} "
             f"error){when}{on}"]
    for mode, m in c["by_mode"].items():
        pct = 100.0 * m["isolated_correctly"] / m["faulty_runs"] if m["faulty_runs"] else math.nan
        lines.append(
            f"  {mode}: {m['fault_free_runs']} fault-free runs, {m['false_alarms_fault_free']} with a "
            f"false alarm ({m['false_alarms']} false alarms in all ok runs); {m['faulty_runs']} faulty "
            f"runs, {m['detected']} detected, {m['isolated_correctly']} isolated correctly "
            f"({pct:.1f} %)")
    bad = table[(table["status"] != "ok") | table["false_alarm"].astype(bool)
                | ~table["isolation_correct"].astype(bool)]
    if len(bad):
        lines.append(f"  exceptions ({len(bad)}):")
        for _, r in bad.head(max_exceptions).iterrows():
            what = "fault-free" if r["fault_kind"] == "none" else \
                f"{r['fault_class']}:{r['fault_component']} {r['fault_kind']}"
            if r["status"] != "ok":
                verdict = f"{r['status']}: {r['reason']}"
            else:
                verdict = ", ".join(x for x in (
                    "false alarm" if r["false_alarm"] else "",
                    "not detected" if r["missed_detection"] else "",
                    f"isolated {r['isolated_component'] or 'nothing'}") if x)
            lines.append(f"    {r['run_id']} {r['mode']} {what}: {verdict}")
        if len(bad) > max_exceptions:
            lines.append(f"    ... and {len(bad) - max_exceptions} more (runs.csv)")
    return "\n".join(lines)



# ---------------------------------------------------------------------------------------------
# checking a stored table (runs.csv as a person may have edited it)
# ---------------------------------------------------------------------------------------------
_INT_COLUMNS = ("index", "replicate", "seed", "fault_segment")
_BOOL_COLUMNS = ("diverged", "detected", "isolation_correct", "false_alarm", "missed_detection")
_JSON_OBJECT_COLUMNS = ("overrides", "thresholds", "residual_peak_before_fault",
                        "residual_peak_after_fault", "extra")
_WORDS = {
    "mode": ("linear", "jsbsim"),
    "status": ("ok", "diverged", "error"),
    # engine: a run with an engine failure and no fault of the banks (row named by the engine)
    "fault_class": ("none", "sensor", "actuator", "engine"),
    "fault_kind": ("none", "bias", "drift", "stuck", "noise", "float", "loe", "hardover", "out"),
}
_BOOL_TEXT = {"true": True, "false": False, "1": True, "0": False}


def check_table(df: pd.DataFrame, origin: str) -> None:
    """Check a stored per-run table cell by cell before anything reads it.

    Every column of :data:`RUN_COLUMNS` present; whole numbers, finite numbers, true/false,
    known words and JSON objects where the campaign wrote them; run ids distinct; a twin's
    ``twin_of`` names a run of the table. The first bad cell is reported.

    Raises
    ------
    CampaignError
        ``"<origin>: row <n> (run <id>): column '<c>' = <value>: <what>"``, with what to do.
    """
    from ftfc.core.errors import CampaignError

    fix = ("; was the file edited by hand? Delete runs.csv to report from runs.jsonl, or fly "
           "the campaign again")
    legacy = {new for old, new in RENAMED.items() if old in df.columns}
    optional = {"attempts", "fault_magnitude_unit"} | legacy  # absent from older campaigns
    missing = [c for c in RUN_COLUMNS if c not in df.columns and c not in optional]
    if missing:
        more = f" (and {len(missing) - 1} more of its {len(RUN_COLUMNS)})" if len(missing) > 1 else ""
        raise CampaignError(f"{origin}: column {missing[0]!r} is missing{more}{fix}")
    if df.empty:
        return

    def bad(i: int, col: str, value: Any, what: str) -> CampaignError:
        rid = df["run_id"].iloc[i]
        shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
        return CampaignError(f"{origin}: row {i + 1} (run {rid!r}): column {col!r} = {shown}: "
                             f"{what}{fix}")

    def text(v: Any) -> str:
        return "" if v is None or (isinstance(v, float) and math.isnan(v)) else str(v).strip()

    ids = [text(v) for v in df["run_id"]]
    seen: set[str] = set()
    for i, rid in enumerate(ids):
        if not rid:
            raise bad(i, "run_id", rid, "is empty")
        if rid in seen:
            raise bad(i, "run_id", rid, "appears twice")
        seen.add(rid)
    for col in df.columns:
        if col not in RUN_COLUMNS:
            continue
        for i, v in enumerate(df[col]):
            t = text(v)
            if col in _INT_COLUMNS:
                try:
                    ok = float(t).is_integer() and float(t) >= 0
                except ValueError:
                    ok = False
                if not ok:
                    raise bad(i, col, v, "must be a whole number >= 0")
            elif col in _BOOL_COLUMNS:
                if t.lower() not in _BOOL_TEXT:
                    raise bad(i, col, v, "must be True or False")
            elif col in _WORDS:
                if t not in _WORDS[col]:
                    raise bad(i, col, v, f"use one of {', '.join(_WORDS[col])}")
            elif col in _JSON_OBJECT_COLUMNS:
                try:
                    ok = isinstance(json.loads(t or "{}"), dict)
                except ValueError:
                    ok = False
                if not ok:
                    raise bad(i, col, v, "must be a JSON object")
            elif col.endswith(("_s", "_ft", "_rad")) or col in ("kcas", "tracking_ratio",
                                                                "fault_magnitude_si",
                                                                *RENAMED):
                if t == "" and col not in ("altitude_ft", "kcas", "dt_s", "duration_s"):
                    continue
                try:
                    x = float(t)
                except ValueError:
                    x = math.nan
                if not math.isfinite(x) and not (t.lower() in ("inf", "nan")
                                                  and col == "tracking_ratio"):
                    raise bad(i, col, v, "must be a finite number")
                if col in ("dt_s", "duration_s") and not x > 0:
                    raise bad(i, col, v, "must be a time > 0 [s]")
            elif col == "twin_of":
                if t and t not in seen:
                    raise bad(i, col, v, "names no run of the table")
