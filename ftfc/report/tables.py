"""Report tables and numbers formatted for people.

A report table is a plain dict (``title``, ``columns``, ``units``, ``rows``, ``note``) that
``report.json`` stores and the HTML renders cell by cell with :func:`format_cell`, so the two
cannot disagree. Numbers keep their full value in the JSON and are printed with 4 significant
digits, in fixed notation for the magnitudes flight data has (``30.07``, ``20,000``,
``0.0026``), scientific only outside 1e-4 .. 1e7.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ftfc.core.errors import ReportError

__all__ = [
    "RAD2DEG",
    "format_cell",
    "format_number",
    "format_time",
    "make_table",
    "frame_table",
    "plain",
    "magnitude_for_display",
    "magnitude_column",
    "fault_label",
    "fault_of_row",
    "quantity",
    "deg_unit",
    "as_bool",
    "as_str",
    "MODE_NAME",
    "modes_of",
]

RAD2DEG = 180.0 / math.pi

MODE_NAME = {"jsbsim": "nonlinear (JSBSim)", "linear": "linear"}


def format_number(v: float, digits: int = 4) -> str:
    """A float for people: ``digits`` significant digits, fixed notation, thousands separated.

    ``30.066666666666666`` -> ``30.07``; ``20000.0`` -> ``20,000``; ``0.0026`` -> ``0.0026``;
    ``1.5e-07`` -> ``1.5e-07`` (below 1e-4 or from 1e7 on, scientific).
    """
    if math.isnan(v):
        return "-"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if v == 0:
        return "0"
    a = abs(v)
    if a < 1e-4 or a >= 1e7:
        text = f"{v:.{digits - 1}e}"
        mant, exp = text.split("e")
        mant = mant.rstrip("0").rstrip(".") if "." in mant else mant
        return f"{mant}e{exp}"
    exp10 = math.floor(math.log10(a))
    decimals = max(digits - 1 - exp10, 0)
    r = round(v, decimals)
    text = f"{r:,.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def format_cell(value: Any) -> str:
    """How a table cell shows a JSON value.

    Numbers with 4 significant digits (:func:`format_number`), ``-`` for None or NaN,
    ``yes``/``no`` for booleans, integers in full with thousands separated, text as it is.
    """
    if value is None:
        return "-"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return f"{int(value):,}"
    if isinstance(value, (float, np.floating)):
        return format_number(float(value))
    return str(value)


def format_time(t_s: float | None, dt_s: float | None = None, by_step: bool = False) -> str:
    """A time for a sentence: ``30.07 s``; with ``by_step`` also the step (``4.7 s (step 470)``)."""
    if t_s is None or (isinstance(t_s, float) and math.isnan(t_s)):
        return "-"
    text = f"{format_number(float(t_s))} s"
    if by_step and dt_s:
        text += f" (step {int(round(float(t_s) / dt_s)):,})"
    return text


def plain(v: Any) -> Any:
    """A pandas/numpy cell as a plain Python value (None for NaN and NA)."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and math.isnan(v):
        return None
    if v is pd.NA or v is pd.NaT:
        return None
    return v


def _ready(v: Any) -> Any:
    v = plain(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_ready(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _ready(x) for k, x in v.items()}
    return v


def make_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[Any]],
               units: Sequence[str] | None = None, note: str = "") -> dict:
    """A report table: what ``report.json`` stores and the HTML renders."""
    units = list(units) if units is not None else [""] * len(columns)
    if len(units) != len(columns):
        raise ReportError(f"table {title!r}: {len(units)} units for {len(columns)} columns")
    rows = [[_ready(v) for v in r] for r in rows]
    for r in rows:
        if len(r) != len(columns):
            raise ReportError(f"table {title!r}: a row has {len(r)} cells for {len(columns)} columns")
    return {"title": title, "columns": list(columns), "units": units, "rows": rows, "note": note}


def frame_table(title: str, df: pd.DataFrame, columns: Sequence[str] | None = None,
                units: Mapping[str, str] | None = None, rename: Mapping[str, str] | None = None,
                note: str = "") -> dict:
    """A report table from DataFrame columns (renamed for people, units by column)."""
    cols = [c for c in (list(columns) if columns is not None else list(df.columns)) if c in df.columns]
    units = units or {}
    rename = rename or {}
    rows = [[plain(v) for v in rec] for rec in df[cols].itertuples(index=False, name=None)]
    return make_table(title, [rename.get(c, c) for c in cols], rows, [units.get(c, "") for c in cols], note)


def deg_unit(unit: str) -> str:
    """The unit a report shows for a stored angle unit (rad -> deg)."""
    return {"rad": "deg", "rad/s": "deg/s", "rad/s2": "deg/s2", "rad/s^2": "deg/s^2"}.get(unit, unit)


def magnitude_column(df: pd.DataFrame) -> str:
    """The per-run table's fault magnitude column: ``fault_magnitude_si`` (newer tables, unit in
    ``fault_magnitude_unit``) or ``fault_magnitude`` (older ones, SI units)."""
    return "fault_magnitude_si" if "fault_magnitude_si" in df.columns else "fault_magnitude"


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


def fault_label(f: Mapping[str, Any] | None) -> str:
    """A run summary's fault in words: ``sensor beta bias 2 deg at 30 s``."""
    if not f:
        return "no fault"
    mag, unit = magnitude_for_display(f["target"], f["kind"], f["component"], f.get("magnitude_si", f.get("magnitude")))
    size = "" if mag is None else f" {format_cell(mag)} {unit}"
    seg = f" (segment {f['segment']})" if f.get("target") == "actuator" and f.get("segment") else ""
    return f"{f['target']} {f['component']}{seg} {f['kind']}{size} at {format_time(f.get('onset_s'))}"


def fault_of_row(r: Mapping[str, Any]) -> str:
    """A per-run table row's fault in words."""
    if r["fault_kind"] == "none":
        return "none"
    mcol = "fault_magnitude_si" if "fault_magnitude_si" in r else "fault_magnitude"
    mag, unit = magnitude_for_display(r["fault_class"], r["fault_kind"], r["fault_component"],
                                      plain(r.get(mcol)))
    size = "" if mag is None else f" {format_cell(mag)} {unit}"
    return f"{r['fault_class']} {r['fault_component']} {r['fault_kind']}{size}"


def quantity(key: str, v: float) -> tuple[str, float, str]:
    """A stored key with a unit suffix as ``(name, value, unit)`` for people (angles in deg)."""
    for suf, unit, f in (("_rad_s2", "deg/s2", RAD2DEG), ("_rad_s", "deg/s", RAD2DEG),
                         ("_rad", "deg", RAD2DEG), ("_ft_s2", "ft/s2", 1.0), ("_fps", "ft/s", 1.0),
                         ("_psf", "lbf/ft2", 1.0), ("_ft", "ft", 1.0), ("_kts", "kt", 1.0),
                         ("_kt", "kt", 1.0), ("_norm", "-", 1.0), ("_s", "s", 1.0)):
        if key.endswith(suf):
            return key[: -len(suf)], v * f, unit
    return key, v, "-"


def as_bool(series: pd.Series) -> pd.Series:
    """A column of booleans however it was stored (True, 1, 'true')."""
    return series.map(lambda v: v is True or v == 1 or str(v).lower() == "true").astype(bool)


def as_str(series: pd.Series) -> pd.Series:
    """A column of text, empty for missing."""
    return series.fillna("").astype(str)


def modes_of(df: pd.DataFrame) -> list[str]:
    """The plants of a table, JSBSim first."""
    order = {"jsbsim": 0, "linear": 1}
    return sorted(set(df["mode"].astype(str)), key=lambda m: (order.get(m, 2), m))
