"""Design records: what a report needs to know about a design, stored with the results.

Reports read stored results only (they never trim, linearise, design or fly). A run or campaign
therefore stores, next to its rows, a *design record* of every closed-loop design it flew: the
fault signature table of both banks (eq. 22 and 27, with the DC, peak and unit-step gains), the
thresholds and where they came from, the observer and controller design infos, the trim point
and the modes of the linear model, the evaluation and accommodation settings and the actuator
layout (segment names, position and rate limits).

- :func:`design_record` turns a :class:`~ftfc.ftc.closed_loop.ClosedLoopDesign` and its info
  record into a JSON-ready dict; pure.
- :func:`thresholds_origin` says where a scenario's thresholds came from (the file, its
  calibration method, runs and seeds, or the values given by hand).
- :func:`write_design_record` writes one record; :func:`campaign_designs` is the campaign's
  hook: it writes ``designs/<design_id>.json`` once per design and stamps every row with its
  ``design_id``.

Angles are in rad and rates in rad/s in the record (as everywhere inside ftfc); keys carrying a
unit say it (``_rad``, ``_s``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.core.jsonio import json_ready as _ready

__all__ = [
    "DESIGN_RECORD_FORMAT",
    "DESIGNS_DIR",
    "design_id",
    "design_record",
    "thresholds_origin",
    "write_design_record",
    "read_design_record",
    "campaign_designs",
]

#: Format tag of a design record.
DESIGN_RECORD_FORMAT = "ftfc-design-record/1"
#: Folder of a campaign holding one record per design.
DESIGNS_DIR = "designs"
#: Length of a design id (hex digits of the design key, :func:`ftfc.experiment.build.design_key`).
_ID_LEN = 16


def design_id(scenario) -> str:
    """The id of a scenario's design: the first 16 hex digits of its design key.

    Runs that differ only in seed and fault share it (:func:`ftfc.experiment.build.design_key`:
    the scenario without faults and seed, plus the bytes of its thresholds file).
    """
    from ftfc.experiment.build import design_key

    return design_key(scenario)[:_ID_LEN]


def design_record(design, info: Mapping[str, Any]) -> dict:
    """Everything a report shows about a design, JSON-ready.

    Parameters
    ----------
    design : ClosedLoopDesign
        As :func:`ftfc.ftc.closed_loop.design_closed_loop` returns it.
    info : mapping
        The info record returned beside it.

    Returns
    -------
    dict
        ``format``, ``dt_s``, ``model`` (names, units, trim point, A, B, C, D, poles, lateral
        modes, provenance), ``controller`` (K, reference names, closed-loop poles, how K was
        obtained), ``signature`` (faults, residuals, sensitive, dc_gain, peak_gain, step_peak),
        ``not_isolable`` (pairs of faults no residual pattern tells apart), ``thresholds``
        (per residual, residual units), ``evaluation`` and ``accommodation`` settings,
        ``layout`` (segment names, per-segment limits [rad], lags [s], rate limits [rad/s]) and
        ``banks`` (every observer's :class:`~ftfc.fdi.uio.UIOInfo`).
    """
    m = design.model
    sig = design.signature
    ev = design.evaluation
    acc = design.accommodation
    lay = design.layout
    ctrl = design.controller
    seg_names = lay.segment_names()
    ch_of = lay.channel_of
    n = np.asarray(lay.per_channel, dtype=float)
    try:
        modes = m.lateral_modes()
    except Exception:  # noqa: BLE001 - a model without a classifiable spectrum: poles only
        modes = {}
    record = {
        "format": DESIGN_RECORD_FORMAT,
        "dt_s": float(design.dt),
        "model": {
            "name": m.name,
            "state_names": list(m.state_names), "state_units": list(m.state_units),
            "input_names": list(m.input_names), "input_units": list(m.input_units),
            "output_names": list(m.output_names), "output_units": list(m.output_units),
            "dt_s": float(m.dt),
            "trim": dict(m.trim),
            "A": m.A, "B": m.B, "C": m.C, "D": m.D,
            "poles": [[float(p.real), float(p.imag)] for p in m.poles()],
            "modes": modes,
            "info": {k: v for k, v in m.info.items() if isinstance(v, (str, int, float, bool))},
        },
        "controller": {
            "K": ctrl.K, "u0": ctrl.u0, "reference_names": list(ctrl.reference_names),
            "closed_loop_poles": [[float(p.real), float(p.imag)] for p in ctrl.closed_loop_poles],
            "info": dict(ctrl.info),
        },
        "signature": sig.as_dict(),
        "not_isolable": [list(p) for p in sig.not_isolable_pairs()],
        "thresholds": {k: float(v) for k, v in ev.thresholds.items()},
        "evaluation": {
            "persistence": int(ev.persistence), "filter_tau_s": float(ev.filter_tau_s),
            "isolation_persistence": int(ev.isolation_persistence),
            "isolation_rule": ev.isolation_rule, "isolation_window_s": float(ev.isolation_window_s),
        },
        "accommodation": {
            "enabled": bool(acc.enabled), "settle_s": float(acc.settle_s),
            "monitor_tau_s": float(acc.monitor_tau_s),
            "monitor_threshold_rad": float(acc.monitor_threshold_rad),
            "sensor_monitor_threshold": (None if acc.sensor_monitor_threshold is None else
                                         dict(zip(m.output_names, acc.sensor_monitor_threshold))),
            "sensor_pair_detection": acc.sensor_pair_detection,
            "pair_vote_s": float(acc.pair_vote_s),
            "actuator_monitor_detection": bool(acc.actuator_monitor_detection),
        },
        "layout": {
            "channels": list(lay.channels), "per_channel": list(lay.per_channel),
            "segments": list(seg_names),
            "segment_channel": [lay.channels[i] for i in ch_of],
            "segment_limit_rad": [float(v) for v in lay.segment_limits()],
            "segment_rate_limit_rad_s": [float(lay.rate_limit[i] / n[i]) for i in ch_of],
            "lag_s": [float(lay.lag_s[i]) for i in ch_of],
            "channel_limit_rad": [float(v) for v in lay.limit],
        },
        "banks": {"sensor_bank": info.get("sensor_bank"), "actuator_bank": info.get("actuator_bank")},
        "controller_closed_loop_poles": info.get("controller_closed_loop_poles"),
    }
    return _ready(record)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def thresholds_origin(scenario) -> dict:
    """Where a scenario's thresholds come from, as it is when the design is made.

    Returns
    -------
    dict
        ``thresholds_file`` (as written in the scenario, placeholders included), ``path`` (with
        the flight condition filled in), ``sha256`` of the file, and the calibration it records
        (``method``, ``parameters``, ``n_runs``, ``seeds``, ``source_scenario``, per residual
        ``calibration_peak`` [residual units]); ``given_in_scenario`` (values set by hand in
        ``[evaluation] thresholds``, which win over the file's); ``error`` when the file cannot
        be read.
    """
    from ftfc.analysis.calibration import Thresholds

    ev = scenario.section("evaluation")
    out: dict[str, Any] = {"thresholds_file": ev["thresholds_file"],
                           "given_in_scenario": ev["thresholds"] or None}
    if ev["thresholds_file"] is None:
        return _ready(out)
    try:
        path = scenario.thresholds_path()
        out["path"] = str(path)
        th = Thresholds.load(path)
        out["sha256"] = _sha256(Path(path))
    except Exception as exc:  # noqa: BLE001 - recorded: the report says the origin is unknown
        out["error"] = " ".join(str(exc).split())
        return _ready(out)
    out.update(method=th.method, parameters=dict(th.parameters), n_runs=th.n_runs,
               seeds=list(th.seeds), source_scenario=th.source_scenario,
               file_values=dict(th.values),
               calibration_peak={r: d.get("max_peak") for r, d in th.details.items()})
    return _ready(out)


def write_design_record(path: str | Path, record: Mapping[str, Any]) -> Path:
    """Write a design record as strict, indented JSON (atomically: a kill leaves none or all)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(_ready(record), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def read_design_record(path: str | Path) -> dict | None:
    """A stored design record, or None when there is none (or it cannot be read)."""
    try:
        rec = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None
    return rec if isinstance(rec, dict) and rec.get("format") == DESIGN_RECORD_FORMAT else None


def campaign_designs(folder: str | Path, scenario, rows: Sequence[dict]) -> list[dict]:
    """The campaign's hook: store the design of a task once, and stamp its rows with its id.

    Called by the campaign parent with the rows of each finished task (all runs of a task share
    one design). Writes ``folder/designs/<design_id>.json`` the first time a design is seen,
    from the parent's design cache (:func:`ftfc.experiment.build.cached_design`: the parent
    made the design already when it handed it to the workers); a design that cannot be made is
    recorded with its error. Sets ``design_id`` in every row (in place) and returns the rows.
    """
    did = design_id(scenario)
    path = Path(folder) / DESIGNS_DIR / f"{did}.json"
    if not path.exists():
        from ftfc.experiment.build import cached_design

        head = {"format": DESIGN_RECORD_FORMAT, "design_id": did,
                "flight": dict(scenario.section("flight")), "mode": scenario.mode}
        try:
            design, info = cached_design(scenario)
            rec = {**design_record(design, info), **head}
        except Exception as exc:  # noqa: BLE001 - the runs' rows carry the error too
            rec = {**head, "error": " ".join(f"{type(exc).__name__}: {exc}".split())}
        rec["thresholds_origin"] = thresholds_origin(scenario)
        write_design_record(path, rec)
    for r in rows:
        r["design_id"] = did
    return list(rows)
