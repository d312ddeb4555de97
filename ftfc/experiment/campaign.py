"""Fault campaigns: many seeded runs of one scenario, swept and drawn, into one table.

A campaign file (TOML, ``scenarios/campaigns/*.toml``) names a base scenario and says how to vary
it: fixed overrides (``[set]``), full grids over any scenario key (``[sweep]``), the fault cases
(``[[faults]]``, one of them possibly fault-free, so false alarms are measured in the same
campaign as detections) and Monte Carlo draws (``[monte_carlo]``, stated distributions drawn per
run). One master seed gives every run its seed through :class:`numpy.random.SeedSequence`, so the
seeds are the same on every machine. See ``scenarios/campaigns/quick.toml`` for an annotated file.

Data flow, each step its own function:

1. :func:`load_campaign` reads and validates the file into a :class:`CampaignSpec`;
2. :func:`plan_campaign` expands it into a :class:`CampaignPlan`: one :class:`PlannedRun` per run
   (run id, seed, resolved overrides, validated :class:`~ftfc.experiment.scenarios.Scenario`) and the
   :class:`Task` list: linear-mode runs that differ only in seed and fault are cut into chunks of
   ``chunk_size`` in plan order and flown as one vectorised batch each; a JSBSim run is a task of
   its own (one JSBSim per process: the binding holds the GIL). The cut depends on the file only,
   never on the number of workers, so serial, local-parallel and Dask give the same table;
3. :func:`run_campaign` flies the tasks (:func:`fly_task`) in this process, in local processes or
   on a Dask cluster, appends every run's row to ``runs.jsonl`` as it comes (flush + fsync), and
   finally writes ``runs.csv`` and the aggregates of :mod:`ftfc.analysis.metrics`. ``resume=True`` reads
   the JSON lines back (a line cut by a kill is dropped) and flies only the tasks that still miss
   a run, writing only the missing rows.

:func:`calibrate` is the same machinery on N fault-free runs of one scenario: it collects the
per-residual peaks and writes the thresholds file (:mod:`ftfc.analysis.calibration`).

A run that raises or diverges is a row with status ``"error"`` or ``"diverged"`` and its reason;
the campaign goes on. Times in s, altitudes in ft, airspeeds in kt (KCAS), angles in rad unless a
key says ``_deg``.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import time
import warnings
from collections import OrderedDict
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import pandas as pd

from ftfc import __version__
from ftfc.core.errors import CampaignError, ScenarioError
from ftfc.experiment.records import campaign_designs
from ftfc.experiment.scenarios import SCHEMA, TABLE_LISTS, Scenario, read_toml, strip_absent

__all__ = [
    "CampaignSpec",
    "FaultCase",
    "Distribution",
    "PlannedRun",
    "Task",
    "CampaignPlan",
    "CampaignResult",
    "load_campaign",
    "parse_campaign",
    "plan_campaign",
    "run_campaign",
    "fly_task",
    "read_rows",
    "runs_table",
    "summary_text",
    "calibrate",
    "default_workers",
    "check_scenario_key",
    "ProgressBar",
    "RUN_COLUMNS",
    "CAMPAIGN_FORMAT",
    "DEFAULT_CHUNK_SIZE",
    "DISTRIBUTIONS",
]

#: Format tag of ``campaign.json``.
CAMPAIGN_FORMAT = "ftfc-campaign/1"

#: Linear runs per vectorised batch. Large enough that the per-step Python cost is shared by
#: many runs (a batch of 64 costs little more than one), small enough that a kill loses little
#: and that two workers get work even from a small campaign.
DEFAULT_CHUNK_SIZE = 64

#: Monte Carlo distributions: name -> (parameter names, description).
DISTRIBUTIONS = {
    "uniform": (("low", "high"), "uniform on [low, high)"),
    "loguniform": (("low", "high"), "log-uniform on [low, high), 0 < low"),
    "normal": (("mean", "std"), "normal, std >= 0"),
    "integers": (("low", "high"), "whole numbers low..high, both included"),
    "choice": (None, "one of the listed values, equally likely"),
}

# Relative cost of a run for the time-left estimate: a JSBSim step (FDM + Python loop) costs
# about 100 vectorised linear steps of one run (measured: a 64-run linear chunk of 3600 steps
# ~ 1 s, one JSBSim run of 3600 steps ~ 1.5 s). Only the progress bar uses it.
_JSBSIM_COST_PER_STEP = 1.0
_LINEAR_COST_PER_STEP = 0.01

_CAMPAIGN_KEYS = {
    "name": str, "description": str, "base": str, "master_seed": int, "runs_per_point": int,
    "chunk_size": int, "twins": bool,
}
_TOP_LEVEL = ("campaign", "set", "sweep", "faults", "monte_carlo")
_FAULT_KEYS = tuple(SCHEMA["faults"]) + ("runs",)

#: Columns of the per-run table, in order (those :mod:`ftfc.analysis.metrics` needs and more).
RUN_COLUMNS = (
    "run_id", "index", "campaign", "replicate", "scenario", "mode", "seed", "scenario_hash",
    "ftfc_version", "twin_of", "overrides",
    "altitude_ft", "kcas", "turbulence", "fault_class", "fault_kind", "fault_component",
    "fault_segment", "fault_magnitude", "onset_time_s", "dt_s", "duration_s",
    "status", "reason", "diverged",
    "first_detection_time_s", "detected", "detected_time_s", "detection_delay_s",
    "isolated_component", "isolated_time_s", "isolation_delay_s", "isolation_correct",
    "false_alarm", "false_alarm_time_s", "missed_detection", "accommodated_time_s",
    "accommodation", "tracking_window_start_s", "tracking_rms_rad", "tracking_fault_free_rms_rad",
    "tracking_ratio", "thresholds", "residual_peak_before_fault", "residual_peak_after_fault",
    "extra", "design_id",
)
_JSON_COLUMNS = ("overrides", "thresholds", "residual_peak_before_fault",
                 "residual_peak_after_fault", "extra")


# ---------------------------------------------------------------------------------------------
# types
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Distribution:
    """A Monte Carlo draw of one scenario key.

    Attributes
    ----------
    key : str
        Dotted scenario key (``"flight.kcas"``, ``"faults.0.onset_s"``); a ``faults.*`` key is
        drawn for faulty runs only.
    kind : str
        One of :data:`DISTRIBUTIONS`.
    params : tuple
        ``(low, high)``, ``(mean, std)``, or the values of ``choice``; in the key's unit.
    """

    key: str
    kind: str
    params: tuple

    def draw(self, rng: np.random.Generator) -> Any:
        """One value (a Python scalar) from ``rng``."""
        p = self.params
        if self.kind == "uniform":
            return float(rng.uniform(p[0], p[1]))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(p[0]), math.log(p[1]))))
        if self.kind == "normal":
            return float(rng.normal(p[0], p[1]))
        if self.kind == "integers":
            return int(rng.integers(p[0], p[1], endpoint=True))
        return copy.deepcopy(p[int(rng.integers(len(p)))])


@dataclass(frozen=True)
class FaultCase:
    """One entry of the fault axis: a fault table (lists expand to a grid), or fault-free.

    Attributes
    ----------
    label : str
        ``"none"`` for fault-free, else ``"<target>:<component(s)> <kind>"``.
    fault : mapping or None
        The fault table as in a scenario's ``[[faults]]`` (list values are swept); None for a
        fault-free case.
    runs : int or None
        Monte Carlo runs per grid point of this case; None means ``runs_per_point``.
    """

    label: str
    fault: Mapping[str, Any] | None
    runs: int | None = None

    def expand(self) -> list[dict[str, Any] | None]:
        """The fault tables of this case (the grid over its list values, in file order)."""
        if self.fault is None:
            return [None]
        keys = list(self.fault)
        axes = [v if isinstance(v, list) else [v] for v in self.fault.values()]
        return [dict(zip(keys, combo)) for combo in itertools.product(*axes)]


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign file.

    Attributes
    ----------
    name, description : str
    origin : str
        The campaign file (for messages).
    base : Scenario
        The base scenario, loaded from its file by absolute path (so that a relative
        ``thresholds_file`` resolves in any worker's working folder).
    master_seed : int
        Every run's seed derives from it.
    runs_per_point : int
        Monte Carlo runs per grid point and fault case (a case's ``runs`` overrides it).
    chunk_size : int
        Linear runs per vectorised batch.
    twins : bool
        Also fly the linear twin of every JSBSim run (row column ``twin_of``).
    set : mapping
        Dotted key -> value, for every run.
    sweep : tuple of (str, tuple)
        Grid axes in file order: key and its values (a value may be a mapping of sub-keys set
        together).
    faults : tuple of FaultCase
        The fault axis; empty means "the base scenario's own faults".
    monte_carlo : tuple of Distribution
    text_digest : str
        SHA-256 of the campaign and base files (first 16 hex digits).
    """

    name: str
    origin: str
    base: Scenario
    master_seed: int
    description: str = ""
    runs_per_point: int = 1
    chunk_size: int = DEFAULT_CHUNK_SIZE
    twins: bool = False
    set: Mapping[str, Any] = field(default_factory=dict)
    sweep: tuple[tuple[str, tuple], ...] = ()
    faults: tuple[FaultCase, ...] = ()
    monte_carlo: tuple[Distribution, ...] = ()
    text_digest: str = ""


@dataclass(frozen=True)
class PlannedRun:
    """One run of a campaign, fully resolved before anything flies.

    Attributes
    ----------
    index : int
        Position in the plan (the order of ``runs.csv``).
    run_id : str
        ``r<index>-<8 hex of its identity>``; stable for a given file.
    seed : int
        Simulation seed, derived from the master seed.
    replicate : int
        Monte Carlo replicate at its grid point (from 0).
    overrides : mapping
        Every key the campaign set on the base scenario (dotted -> value), seed included.
    scenario : Scenario
    twin_of : str
        For a linear twin, the run id of its JSBSim run; else ``""``.
    batch_key : str
        Digest of the scenario without seed and faults: linear runs with the same key share a
        design and fly in one batch.
    """

    index: int
    run_id: str
    seed: int
    replicate: int
    overrides: Mapping[str, Any]
    scenario: Scenario
    twin_of: str = ""
    batch_key: str = ""

    @property
    def mode(self) -> str:
        """``"linear"`` or ``"jsbsim"``."""
        return self.scenario.mode


@dataclass(frozen=True)
class Task:
    """A unit of work: one linear chunk (same batch key) or one JSBSim run."""

    task_id: str
    kind: str
    runs: tuple[PlannedRun, ...]
    campaign: str = ""

    @property
    def cost(self) -> float:
        """Relative cost for the time-left estimate."""
        per = _JSBSIM_COST_PER_STEP if self.kind == "jsbsim" else _LINEAR_COST_PER_STEP
        twins = 2 if self.kind == "jsbsim" else 1
        return sum(per * twins * r.scenario.n_steps for r in self.runs)


@dataclass(frozen=True)
class CampaignPlan:
    """The expansion of a campaign: runs, tasks and the digest that guards ``--resume``."""

    spec: CampaignSpec
    runs: tuple[PlannedRun, ...]
    tasks: tuple[Task, ...]
    digest: str
    expansion: Mapping[str, Any]

    def run_ids(self) -> list[str]:
        """Run ids in plan order."""
        return [r.run_id for r in self.runs]


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` produced.

    Attributes
    ----------
    folder : Path
    table : pandas.DataFrame
        The per-run table (also ``runs.csv``), in plan order.
    aggregates : mapping of str to DataFrame
        :func:`ftfc.analysis.metrics.aggregate` of the table.
    wall_time_s : float
        Wall time of this invocation [s].
    flown : int
        Runs flown by this invocation (fewer than the table after a resume).
    """

    folder: Path
    table: pd.DataFrame
    aggregates: Mapping[str, pd.DataFrame]
    wall_time_s: float
    flown: int


# ---------------------------------------------------------------------------------------------
# reading and validating a campaign file
# ---------------------------------------------------------------------------------------------
def load_campaign(path: str | Path) -> CampaignSpec:
    """Read and validate a campaign file.

    Raises
    ------
    ScenarioError
        The file is missing or not TOML, a key is unknown or has a bad value, or the base
        scenario is invalid; the message names the file and the key.
    """
    path = Path(path)
    text, data = read_toml(path, "campaign")
    return parse_campaign(data, str(path), base_dir=path.parent, text=text)


def _fail(origin: str, where: str, what: str) -> ScenarioError:
    return ScenarioError(f"{origin}: {where}: {what}")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_scenario_key(key: str, origin: str, where: str) -> None:
    """Check that a dotted key names a scenario key (``"flight.kcas"``, ``"faults.0.kind"``).

    Raises
    ------
    ScenarioError
        Naming the file, the table and the key, with the known keys.
    """
    if not isinstance(key, str) or not key:
        raise _fail(origin, where, f"key {key!r} is not a dotted scenario key")
    parts = key.split(".")
    head = parts[0]
    if len(parts) == 1:
        if head in SCHEMA[""]:
            return
        if head in TABLE_LISTS and head != "faults":
            return  # a whole manoeuvre or excitation (a list of tables)
        raise _fail(origin, where, f"key {key!r} is not a scenario key; use a dotted key like "
                    f"'flight.kcas' (top-level keys: {', '.join(SCHEMA[''])})")
    if head not in SCHEMA or head == "":
        known = ", ".join(s for s in SCHEMA if s)
        raise _fail(origin, where, f"key {key!r}: no scenario section {head!r}; sections: {known}")
    schema = SCHEMA[head]
    rest = parts[1:]
    if head in TABLE_LISTS:
        if not rest[0].isdigit() or len(rest) != 2:
            raise _fail(origin, where, f"key {key!r}: items of [[{head}]] are addressed as "
                        f"'{head}.<index from 0>.<key>', e.g. '{head}.0.{next(iter(schema))}'")
        rest = rest[1:]
    name = rest[0]
    if name not in schema:
        raise _fail(origin, where, f"key {key!r}: [{head}] has no key {name!r}; known keys: "
                    f"{', '.join(schema)}")
    if len(rest) > 1 and schema[name][0] is not dict:
        raise _fail(origin, where, f"key {key!r}: {head}.{name} is not a table")
    if len(rest) > 2:
        raise _fail(origin, where, f"key {key!r} is nested too deeply")


def _table(data: Mapping[str, Any], name: str, origin: str) -> dict[str, Any]:
    value = data.get(name, {})
    if not isinstance(value, dict):
        raise _fail(origin, f"[{name}]", "must be a table")
    return value


def parse_campaign(data: Mapping[str, Any], origin: str = "<campaign>",
                   base_dir: str | Path = ".", text: bytes | None = None) -> CampaignSpec:
    """Validate a campaign given as a dict (the parsed TOML); see :func:`load_campaign`.

    Parameters
    ----------
    data : mapping
        The parsed campaign file.
    origin : str
        Name used in messages (the file).
    base_dir : str or Path
        Folder that ``campaign.base`` is relative to (the campaign file's folder).
    text : bytes, optional
        The file's bytes, for the digest; by default the canonical JSON of ``data``.
    """
    unknown = sorted(set(data) - set(_TOP_LEVEL))
    if unknown:
        raise _fail(origin, "top level", f"unknown table or key {unknown[0]!r}; known: "
                    f"{', '.join(_TOP_LEVEL)}")
    camp = _table(data, "campaign", origin)
    bad = sorted(set(camp) - set(_CAMPAIGN_KEYS))
    if bad:
        raise _fail(origin, "[campaign]", f"unknown key {bad[0]!r}; known keys: "
                    f"{', '.join(_CAMPAIGN_KEYS)}")
    for key, typ in _CAMPAIGN_KEYS.items():
        if key in camp:
            v = camp[key]
            ok = _is_int(v) if typ is int else isinstance(v, typ)
            if not ok:
                raise _fail(origin, f"campaign.{key}", f"{v!r} must be a {typ.__name__}")
    for key in ("name", "master_seed"):
        if key not in camp:
            raise _fail(origin, "[campaign]", f"needs key {key!r}")
    if camp["master_seed"] < 0:
        raise _fail(origin, "campaign.master_seed", "must be a whole number >= 0")
    for key in ("runs_per_point", "chunk_size"):
        if key in camp and camp[key] < 1:
            raise _fail(origin, f"campaign.{key}", f"{camp[key]} must be >= 1")

    # the base scenario: a file relative to the campaign file (its own ``base`` chain included)
    if "base" not in camp:
        raise _fail(origin, "[campaign]", "needs key 'base', the base scenario file relative to "
                    "the campaign file (e.g. base = \"../b747_nominal.toml\")")
    from ftfc.experiment.scenarios import load_scenario

    base_path = (Path(base_dir) / camp["base"]).resolve()
    if not base_path.is_file():
        raise _fail(origin, "campaign.base", f"{camp['base']!r}: no such scenario file (looked "
                    f"for {base_path}; the path is relative to the campaign file)")
    try:
        base = load_scenario(base_path)
    except ScenarioError as exc:
        raise _fail(origin, "campaign.base", str(exc)) from None
    digest = hashlib.sha256(text if text is not None else _canonical(data).encode())
    digest.update(_canonical(base.raw).encode())

    set_ = _table(data, "set", origin)
    for key in set_:
        _no_fault_key(key, origin, "[set]")
        check_scenario_key(key, origin, "[set]")

    sweep = []
    for key, values in _table(data, "sweep", origin).items():
        _no_fault_key(key, origin, "[sweep]")
        if not isinstance(values, list) or not values:
            raise _fail(origin, f"sweep.{key}", "must be a non-empty list of values")
        if all(isinstance(v, dict) for v in values) and key not in TABLE_LISTS:
            for i, v in enumerate(values):
                if not v:
                    raise _fail(origin, f"sweep.{key}[{i + 1}]", "is an empty table")
                for sub in v:
                    check_scenario_key(f"{key}.{sub}", origin, f"sweep.{key}[{i + 1}]")
        else:
            check_scenario_key(key, origin, "[sweep]")
        if key in set_:
            raise _fail(origin, f"sweep.{key}", "is also in [set]; give it in one place")
        sweep.append((key, tuple(values)))
    swept = {k for k, _ in sweep} | set(set_)
    grouped = {f"{k}.{sub}" for k, vals in sweep for v in vals if isinstance(v, dict) for sub in v}
    swept |= grouped

    cases = _fault_cases(data.get("faults"), origin)

    draws = []
    for key, spec in _table(data, "monte_carlo", origin).items():
        where = f"monte_carlo.{key}"
        check_scenario_key(key, origin, "[monte_carlo]")
        if key in swept:
            raise _fail(origin, where, "is also set or swept; give it in one place")
        if key == "simulation.seed":
            raise _fail(origin, where, "seeds are derived from campaign.master_seed; do not draw them")
        draws.append(_distribution(key, spec, origin, where))
    drawn_fault_keys = {d.key.split(".")[2] for d in draws if d.key.startswith("faults.")}
    for i, case in enumerate(cases):
        both = sorted(drawn_fault_keys & set(case.fault or {}))
        if both:
            raise _fail(origin, f"faults[{i + 1}].{both[0]}",
                        f"is also drawn in [monte_carlo] (faults.0.{both[0]}); give it in one place")
    if any(d.key.startswith("faults.") and not d.key.startswith("faults.0.") for d in draws):
        raise _fail(origin, "[monte_carlo]", "a campaign run carries one fault; draw its keys as "
                    "'faults.0.<key>'")

    return CampaignSpec(
        name=camp["name"], origin=origin, base=base,
        master_seed=int(camp["master_seed"]), description=camp.get("description", ""),
        runs_per_point=camp.get("runs_per_point", 1),
        chunk_size=camp.get("chunk_size", DEFAULT_CHUNK_SIZE), twins=camp.get("twins", False),
        set=dict(set_), sweep=tuple(sweep), faults=tuple(cases), monte_carlo=tuple(draws),
        text_digest=digest.hexdigest()[:16],
    )


def _no_fault_key(key: str, origin: str, where: str) -> None:
    if key == "faults" or key.startswith("faults."):
        raise _fail(origin, where, f"key {key!r}: give faults as [[faults]] cases (a list value "
                    "there sweeps that key); [monte_carlo] may draw 'faults.0.<key>'")


def _fault_cases(items: Any, origin: str) -> list[FaultCase]:
    if items is None:
        return []
    if isinstance(items, dict):
        items = [items]
    if not isinstance(items, list) or not items or not all(isinstance(i, dict) for i in items):
        raise _fail(origin, "faults", "must be a list of tables ([[faults]])")
    cases = []
    for i, item in enumerate(items):
        where = f"faults[{i + 1}]"
        unknown = sorted(set(item) - set(_FAULT_KEYS))
        if unknown:
            raise _fail(origin, where, f"unknown key {unknown[0]!r}; known keys: "
                        f"{', '.join(_FAULT_KEYS)}")
        runs = item.get("runs")
        if runs is not None and (not _is_int(runs) or runs < 1):
            raise _fail(origin, f"{where}.runs", f"{runs!r} must be a whole number >= 1")
        fault = {k: v for k, v in item.items() if k != "runs"}
        if fault.get("kind") == "none":
            if set(fault) - {"kind"}:
                extra = sorted(set(fault) - {"kind"})[0]
                raise _fail(origin, f"{where}.{extra}", "a fault-free case (kind = \"none\") "
                            "takes no other key than runs")
            cases.append(FaultCase("none", None, runs))
            continue
        for key in ("target", "component", "kind"):
            if key not in fault:
                raise _fail(origin, where, f"needs key {key!r} (or kind = \"none\" for fault-free runs)")
        for key, v in fault.items():
            if isinstance(v, list) and not v:
                raise _fail(origin, f"{where}.{key}", "is an empty list")
            if isinstance(v, dict):
                raise _fail(origin, f"{where}.{key}", "must be a value or a list of values")
        label_comp = fault["component"] if not isinstance(fault["component"], list) else \
            "|".join(map(str, fault["component"]))
        label_kind = fault["kind"] if not isinstance(fault["kind"], list) else \
            "|".join(map(str, fault["kind"]))
        label_tgt = fault["target"] if not isinstance(fault["target"], list) else \
            "|".join(map(str, fault["target"]))
        cases.append(FaultCase(f"{label_tgt}:{label_comp} {label_kind}", fault, runs))
    return cases


def _distribution(key: str, spec: Any, origin: str, where: str) -> Distribution:
    if not isinstance(spec, dict) or len(spec) != 1:
        raise _fail(origin, where, "must be one distribution, e.g. { uniform = [4.0, 8.0] }; "
                    f"known: {', '.join(DISTRIBUTIONS)}")
    kind, params = next(iter(spec.items()))
    if kind not in DISTRIBUTIONS:
        raise _fail(origin, where, f"unknown distribution {kind!r}; known: {', '.join(DISTRIBUTIONS)}")
    names, _ = DISTRIBUTIONS[kind]
    if not isinstance(params, list) or not params:
        raise _fail(origin, where, f"{kind} takes a list of parameters")
    if names is not None:
        if len(params) != len(names) or not all(_is_number(p) for p in params):
            raise _fail(origin, where, f"{kind} takes [{', '.join(names)}] as finite numbers, "
                        f"got {params!r}")
        a, b = params
        if kind in ("uniform", "loguniform") and not a < b:
            raise _fail(origin, where, f"{kind} needs low < high, got {params!r}")
        if kind == "loguniform" and a <= 0:
            raise _fail(origin, where, f"loguniform needs low > 0, got {params!r}")
        if kind == "normal" and b < 0:
            raise _fail(origin, where, f"normal needs std >= 0, got {params!r}")
        if kind == "integers" and not (_is_int(a) and _is_int(b) and a <= b):
            raise _fail(origin, where, f"integers needs whole numbers low <= high, got {params!r}")
    return Distribution(key, kind, tuple(params))


# ---------------------------------------------------------------------------------------------
# expansion
# ---------------------------------------------------------------------------------------------
def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def _sha(obj: Any) -> str:
    return hashlib.sha256(_canonical(obj).encode()).hexdigest()


def _derive_seeds(master_seed: int, identity: str) -> tuple[int, np.random.Generator]:
    """The run's simulation seed and its Monte Carlo generator, from the master seed.

    The spawn key is the SHA-256 of the run's identity (its grid point, case and replicate), so a
    run keeps its seed when other runs are added to the campaign; SeedSequence is specified bit
    for bit, hence the same seeds on every machine.
    """
    h = hashlib.sha256(identity.encode()).digest()
    key = tuple(int.from_bytes(h[i:i + 4], "little") for i in range(0, 16, 4))
    sim, draws = np.random.SeedSequence(master_seed, spawn_key=key).spawn(2)
    # 31 bits: JSBSim takes the seed as a property (a double), and seed+1 must stay exact
    seed = int(sim.generate_state(1, np.uint32)[0]) >> 1
    return seed, np.random.default_rng(draws)


def _batch_key(scenario: Scenario) -> str:
    raw = json.loads(_canonical(scenario.raw))
    raw["simulation"]["seed"] = 0
    raw["faults"] = []
    raw.pop("name", None)
    raw.pop("description", None)
    return _sha(raw)[:16]


def _thresholds_digest(scenario: Scenario) -> str:
    """Digest of the scenario's thresholds file contents ("" without one), for the plan digest."""
    p = scenario.thresholds_path()
    if p is None:
        return ""
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()[:16]
    except OSError:
        return "missing"


def _short(overrides: Mapping[str, Any], limit: int = 160) -> str:
    text = ", ".join(f"{k}={json.dumps(v, default=str)}" for k, v in overrides.items()
                     if k != "simulation.seed")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def plan_campaign(spec: CampaignSpec) -> CampaignPlan:
    """Expand a campaign into its runs and tasks.

    Order: grid points (the ``[sweep]`` axes in file order, last axis fastest), then fault cases
    (each case's own grid), then Monte Carlo replicates; linear twins of JSBSim runs last.

    Raises
    ------
    ScenarioError
        A run's scenario is invalid (e.g. a swept value out of range); the message names the
        campaign file, the run and its overrides, and the scenario's own message names the key.
    """
    origin = spec.origin
    axes = [vals for _, vals in spec.sweep]
    keys = [k for k, _ in spec.sweep]
    cases = spec.faults or (None,)
    base_faults = copy.deepcopy(_strip(spec.base.raw)["faults"])
    entries: list[tuple[str, int, dict[str, Any]]] = []  # identity, replicate, overrides
    for point in itertools.product(*axes):
        fixed: dict[str, Any] = dict(spec.set)
        for key, value in zip(keys, point):
            if isinstance(value, dict) and key not in TABLE_LISTS:
                fixed.update({f"{key}.{sub}": v for sub, v in value.items()})
            else:
                fixed[key] = value
        for case in cases:
            fault_tables = [base_faults] if case is None else \
                [[] if f is None else [f] for f in case.expand()]
            n_runs = spec.runs_per_point if case is None or case.runs is None else case.runs
            for faults in fault_tables:
                for rep in range(n_runs):
                    ov = dict(fixed)
                    ov["faults"] = copy.deepcopy(faults)
                    entries.append((_canonical([ov, rep]), rep, ov))

    runs: list[PlannedRun] = []
    seen: dict[str, int] = {}
    for identity, rep, ov in entries:
        if identity in seen:
            raise _fail(origin, "expansion", f"two runs have the same configuration ({_short(ov)}, "
                        f"replicate {rep}); remove the repeated sweep value or fault case")
        seen[identity] = len(runs)
        seed, rng = _derive_seeds(spec.master_seed, identity)
        faulty = bool(ov["faults"])
        for d in spec.monte_carlo:
            value = d.draw(rng)  # drawn for every run, so each run's stream is used the same way
            if faulty or not d.key.startswith("faults."):
                ov[d.key] = value
        ov["simulation.seed"] = seed
        index = len(runs)
        run_id = f"r{index:05d}-{hashlib.sha256(identity.encode()).hexdigest()[:8]}"
        runs.append(_planned(spec, index, run_id, seed, rep, ov, ""))
    if spec.twins:
        for r in list(runs):
            if r.mode != "jsbsim":
                continue
            ov = dict(r.overrides)
            # Scenario.in_mode("linear"): the B747 linearised at the same trim (model.source
            # stays "jsbsim"), same sample time, seed and fault
            ov["mode"] = "linear"
            ov["simulation.dt_s"] = r.scenario.dt_s  # the twin keeps the JSBSim sample time
            index = len(runs)
            run_id = f"r{index:05d}-{hashlib.sha256((r.run_id + ':twin').encode()).hexdigest()[:8]}"
            runs.append(_planned(spec, index, run_id, r.seed, r.replicate, ov, r.run_id))
    if not runs:
        raise _fail(origin, "expansion", "the campaign has no runs")

    tasks = _cut_tasks(spec, runs)
    thr = sorted({_thresholds_digest(r.scenario) for r in runs})
    digest = _sha({"format": CAMPAIGN_FORMAT, "version": __version__, "chunk": spec.chunk_size,
                   "runs": [(r.run_id, r.seed, r.scenario.digest(), r.twin_of) for r in runs],
                   "tasks": [[x.run_id for x in t.runs] for t in tasks], "thresholds": thr})[:16]
    modes: dict[str, int] = {}
    for r in runs:
        modes[r.mode] = modes.get(r.mode, 0) + 1
    expansion = {
        "sweep": {k: list(v) for k, v in spec.sweep},
        "set": dict(spec.set),
        "fault_cases": [c.label for c in spec.faults] or ["(base scenario's faults)"],
        "monte_carlo": {d.key: {d.kind: list(d.params)} for d in spec.monte_carlo},
        "runs_per_point": spec.runs_per_point,
        "grid_points": int(np.prod([len(a) for a in axes])) if axes else 1,
        "runs": len(runs),
        "runs_by_mode": modes,
        "fault_free_runs": sum(1 for r in runs if not r.scenario.faults),
        "twins": sum(1 for r in runs if r.twin_of),
        "tasks": len(tasks),
        "chunk_size": spec.chunk_size,
    }
    return CampaignPlan(spec, tuple(runs), tuple(tasks), digest, expansion)


def _strip(raw: Mapping[str, Any]) -> dict[str, Any]:
    """A scenario's ``raw`` without absent (None) optional keys, as a file would give it."""
    return strip_absent(json.loads(_canonical(raw)))


def _planned(spec: CampaignSpec, index: int, run_id: str, seed: int, rep: int,
             ov: dict[str, Any], twin_of: str) -> PlannedRun:
    changes = dict(ov)
    # ``raw`` holds both iterations and duration_s: a run that sets one drops the other (None
    # removes a key), so they cannot disagree
    for key, other in (("simulation.duration_s", "simulation.iterations"),
                       ("simulation.iterations", "simulation.duration_s")):
        if key in changes and other not in changes:
            changes[other] = None
    try:
        sc = spec.base.with_overrides(changes)
    except ScenarioError as exc:
        raise _fail(spec.origin, f"run {run_id} ({_short(ov)})", str(exc)) from None
    return PlannedRun(index, run_id, seed, rep, ov, sc, twin_of, _batch_key(sc))


def _cut_tasks(spec: CampaignSpec, runs: Sequence[PlannedRun]) -> list[Task]:
    """JSBSim runs one per task; linear runs grouped by batch key (in order of first appearance)
    and cut into chunks of ``chunk_size``: a function of the plan only."""
    tasks: list[Task] = []
    groups: OrderedDict[str, list[PlannedRun]] = OrderedDict()
    for r in runs:
        if r.mode == "jsbsim":
            tasks.append(Task(f"t{len(tasks):05d}", "jsbsim", (r,), spec.name))
        else:
            groups.setdefault(r.batch_key, []).append(r)
    for members in groups.values():
        for i in range(0, len(members), spec.chunk_size):
            tasks.append(Task(f"t{len(tasks):05d}", "linear",
                              tuple(members[i:i + spec.chunk_size]), spec.name))
    return tasks


# ---------------------------------------------------------------------------------------------
# flying a task (runs in the worker)
# ---------------------------------------------------------------------------------------------
def _design(run: PlannedRun) -> Any:
    """The run's closed-loop design, built once per design and process
    (:func:`ftfc.experiment.build.cached_design`)."""
    from ftfc.experiment.build import cached_design

    return cached_design(run.scenario)[0]


def _reason(exc: BaseException) -> str:
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= 500 else text[:497] + "..."


def _fly_linear(runs: Sequence[PlannedRun]) -> list[dict]:
    """Summaries of linear runs sharing a batch key: one vectorised batch, each faulty run with
    its same-seed fault-free twin (for the tracking ratio), on the process's cached design."""
    from ftfc.experiment.runner import run_linear_batch

    return run_linear_batch([r.scenario for r in runs], _design(runs[0]), twins=True)


_FAILED_DESIGNS: set[str] = set()


def task_design(task: Task) -> tuple[str, Any] | None:
    """The design ``task`` flies, made here so a worker process need not: ``(key, design)``
    of :func:`ftfc.experiment.build.cached_design` for :func:`fly_task`, or None if it cannot be made
    (the worker then tries and records the failure as the runs' rows)."""
    from ftfc.experiment.build import cached_design, design_key

    run = task.runs[0]
    key = design_key(run.scenario)
    if key in _FAILED_DESIGNS:  # tried once already: do not trim a bad condition per task
        return None
    try:
        return key, cached_design(run.scenario)
    except Exception:  # noqa: BLE001 - the worker records it
        _FAILED_DESIGNS.add(key)
        return None


def fly_task(task: Task, design: tuple[str, Any] | None = None) -> list[dict]:
    """Fly one task and return one row per run, in the task's order.

    ``design``: the task's design as :func:`task_design` gives it (made by the parent process),
    or None to make it here.

    Never raises for a run's failure: a run that raises is a row with status ``"error"`` and the
    exception as reason. If the design of a linear chunk fails, every run of it is such a row; if
    its simulation fails, every run is flown alone to find the culprit (still a function of the
    task only, so the table does not depend on the executor).
    """
    # Divergence is detected and recorded by the loops; numpy's overflow warnings on the way
    # there would only flood the terminal.
    if design is not None:
        from ftfc.experiment.build import remember_design

        remember_design(*design)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        if task.kind == "jsbsim":
            return [_fly_jsbsim(r, task.campaign) for r in task.runs]
        try:
            _design(task.runs[0])
        except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
            return [_row(r, task.campaign, None, _reason(exc)) for r in task.runs]
        try:
            summaries = _fly_linear(task.runs)
            return [_row(r, task.campaign, s) for r, s in zip(task.runs, summaries)]
        except Exception as exc:  # noqa: BLE001
            if len(task.runs) == 1:
                return [_row(task.runs[0], task.campaign, None, _reason(exc))]
        rows = []
        for r in task.runs:
            try:
                rows.append(_row(r, task.campaign, _fly_linear([r])[0]))
            except Exception as exc:  # noqa: BLE001
                rows.append(_row(r, task.campaign, None, _reason(exc)))
        return rows


def _fly_jsbsim(run: PlannedRun, campaign: str) -> dict:
    from ftfc.experiment.runner import run_scenario

    try:
        return _row(run, campaign, run_scenario(run.scenario, twin=True).summary)
    except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
        return _row(run, campaign, None, _reason(exc))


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


def _row(run: PlannedRun, campaign: str, summary: dict | None, error: str | None = None) -> dict:
    """The run's row of the per-run table (JSON-ready; NaN for absent numbers)."""
    sc = run.scenario
    f = sc.faults[0] if sc.faults else None
    flight = sc.section("flight")
    row: dict[str, Any] = {
        "run_id": run.run_id, "index": run.index, "campaign": campaign,
        "replicate": run.replicate, "scenario": sc.name, "mode": sc.mode, "seed": run.seed,
        "scenario_hash": sc.digest(), "ftfc_version": __version__, "twin_of": run.twin_of,
        "overrides": _canonical(run.overrides),
        "altitude_ft": float(flight["altitude_ft"]), "kcas": float(flight["kcas"]),
        "turbulence": sc.section("turbulence")["kind"],
        "fault_class": f.target if f else "none", "fault_kind": f.kind if f else "none",
        "fault_component": f.component if f else "none",
        "fault_segment": f.segment + 1 if f else 0,
        "fault_magnitude": float(f.magnitude) if f else math.nan,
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
        thresholds=_canonical(summary.get("thresholds") or {}),
        residual_peak_before_fault=_canonical(summary.get("residual_peak_before_fault") or {}),
        residual_peak_after_fault=_canonical(summary.get("residual_peak_after_fault") or {}),
        extra=_canonical(_jsonable(extra)),
    )
    row["isolated_component"] = row["isolated_component"] or ""
    return _finite(row)


def _jsonable(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=str, allow_nan=True).replace("NaN", "null")
                      .replace("-Infinity", "null").replace("Infinity", "null"))


def _finite(row: dict) -> dict:
    """Non-finite floats as None: the JSON lines are strict JSON (None reads back as NaN)."""
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in row.items()}


# ---------------------------------------------------------------------------------------------
# the row log (JSON lines, appended run by run)
# ---------------------------------------------------------------------------------------------
class _RowLog:
    """Appends rows to a JSON-lines file, each flushed and fsync'ed before the next."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = open(path, "ab")

    def write(self, row: Mapping[str, Any]) -> None:
        # one write() per line: a kill leaves at most the last line cut, never two interleaved
        self._fh.write((json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n").encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def read_rows(path: str | Path, *, repair: bool = False) -> list[dict]:
    """The rows of a JSON-lines file written by a campaign.

    A last line without its newline (the process was killed while writing it) or that is not
    valid JSON is dropped; with ``repair`` it is also cut from the file, so appending continues
    on a clean line.

    Raises
    ------
    CampaignError
        A line other than the last is not valid JSON (the file was edited or is not a campaign's).
    """
    p = Path(path)
    if not p.exists():
        return []
    data = p.read_bytes()
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    good_end = len(data) - len(tail)
    rows = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1 and not tail:
                good_end -= len(line) + 1
                break
            raise CampaignError(f"{p}: line {i + 1} is not valid JSON; the file was changed by "
                                "hand or belongs to no campaign; start again with a new -o folder") from None
    if repair and good_end != len(data):
        with open(p, "r+b") as fh:
            fh.truncate(good_end)
            fh.flush()
            os.fsync(fh.fileno())
    return rows


def runs_table(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The per-run table from rows, in plan order (``index``), columns :data:`RUN_COLUMNS`."""
    df = pd.DataFrame(list(rows))
    for c in RUN_COLUMNS:
        if c not in df.columns:
            df[c] = None
    df = df[list(RUN_COLUMNS)]
    if len(df):
        df = df.sort_values("index", kind="stable").reset_index(drop=True)
    for c in df.columns:
        if c.endswith("_s") or c in ("fault_magnitude", "tracking_rms_rad", "tracking_ratio",
                                     "tracking_fault_free_rms_rad", "altitude_ft", "kcas"):
            df[c] = pd.to_numeric(df[c], errors="coerce").astype(float)
    for c in ("reason", "twin_of", "isolated_component", "accommodation"):
        df[c] = df[c].astype(object).where(df[c].notna(), "").astype(str)
    return df


# ---------------------------------------------------------------------------------------------
# progress
# ---------------------------------------------------------------------------------------------
class ProgressBar:
    """Runs done, failures and time left, on one line of a terminal (or a line every 10 %).

    The time left extrapolates the elapsed time by the cost still to do (JSBSim runs weigh more
    than linear ones, see :class:`Task`).
    """

    def __init__(self, total_runs: int, total_cost: float, stream: TextIO | None = None,
                 enabled: bool = True, done_runs: int = 0) -> None:
        self.total = total_runs
        self.total_cost = max(total_cost, 1e-12)
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = time.monotonic()
        self.done = done_runs
        self.first = done_runs
        self.failed = 0
        self.cost = 0.0
        self._last_decile = -1
        self._last_draw = 0.0

    def update(self, runs: int, failed: int, cost: float) -> None:
        """Count ``runs`` more done, ``failed`` of them not ok, ``cost`` of work."""
        self.done += runs
        self.failed += failed
        self.cost += cost
        if not self.enabled:
            return
        now = time.monotonic()
        frac = self.done / self.total if self.total else 1.0
        if self.tty:
            if now - self._last_draw < 0.1 and self.done < self.total:
                return
            self._last_draw = now
            width = 28
            fill = int(round(width * frac))
            self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {self.line()}\x1b[K")
            if self.done >= self.total:
                self.stream.write("\n")
        else:
            decile = int(frac * 10)
            if decile == self._last_decile and self.done < self.total:
                return
            self._last_decile = decile
            self.stream.write(self.line() + "\n")
        self.stream.flush()

    def line(self) -> str:
        """``"123/456 runs, 2 failed, 0:42 left"``."""
        elapsed = time.monotonic() - self.start
        if self.done >= self.total:
            left = "done in " + _clock(elapsed)
        elif self.cost > 0:
            left = _clock(elapsed * (self.total_cost - self.cost) / self.cost) + " left"
        else:
            left = "time left unknown"
        return f"{self.done}/{self.total} runs, {self.failed} failed, {left}"


def _clock(seconds: float) -> str:
    s = int(round(max(seconds, 0.0)))
    h, rem = divmod(s, 3600)
    m, s = divmod(rem, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


# ---------------------------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------------------------
OnRows = Callable[[Task, list[dict]], None]


def _execute(tasks: Sequence[Task], on_rows: OnRows, workers: int, scheduler: str | None,
             key_prefix: str = "ftfc") -> None:
    """Fly ``tasks`` and hand every task's rows to ``on_rows`` as soon as they are back."""
    # longest first: a JSBSim run started last would leave the other workers idle at the end
    order = sorted(tasks, key=lambda t: (t.kind != "jsbsim", t.task_id))
    if scheduler:
        _execute_dask(order, on_rows, scheduler, key_prefix)
    elif workers <= 1 or len(order) <= 1:
        for t in order:
            on_rows(t, fly_task(t))
    else:
        _execute_processes(order, on_rows, workers)


def _execute_processes(tasks: Sequence[Task], on_rows: OnRows, workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    import os

    # spawn, not fork: a forked child would inherit the parent's threads and any JSBSim state
    ctx = multiprocessing.get_context("spawn")
    # One maths-library thread per worker: each worker is one core's worth of work, and idle
    # OpenBLAS pools spin (measured by the benchmark: 5 of 17.6 CPU-s of a JSBSim campaign).
    # The children inherit the environment at spawn; a value the user set is kept.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    pending = list(tasks)
    restarts = 0
    while pending:
        n_workers = min(workers, len(pending))
        pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx)
        # Start the workers first (they import while this process designs), then hand each
        # task its design, made once here per design (memoised) rather than once per worker.
        warm = [pool.submit(_warm_up) for _ in range(n_workers)]
        futures = {pool.submit(fly_task, t, task_design(t)): t for t in pending}
        try:
            wait(warm)
            broken = False
            not_done = set(futures)
            while not_done:
                done, not_done = wait(not_done, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    on_rows(futures[fut], rows)
                    pending.remove(futures[fut])
            if broken:
                restarts += 1
                if restarts > 2:
                    raise CampaignError(
                        f"a worker process died {restarts} times (e.g. a crash inside JSBSim); "
                        f"{len(pending)} tasks are not flown; run with --resume (or --workers 1 "
                        "to see the crash)")
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _warm_up() -> None:
    """A new worker's first job, while the parent makes the designs: import what flying needs
    and load the compiled per-sample step."""
    from ftfc.experiment.runner import run_scenario  # noqa: F401
    from ftfc.loop import jsbsim as jsbsim_loop  # noqa: F401
    from ftfc.loop import step

    step.warm_up()


def _execute_dask(tasks: Sequence[Task], on_rows: OnRows, address: str, key_prefix: str) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise CampaignError(
            "--scheduler needs dask.distributed, which is not installed; install it with "
            "`pip install 'dask[distributed]'` or run without --scheduler (local processes)") from None
    try:
        client = Client(address, timeout="20s", set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise CampaignError(f"cannot connect to the Dask scheduler at {address!r} ({exc}); check "
                            "the address (e.g. tcp://host:8786) and that the scheduler runs") from None
    try:
        keys = [f"{key_prefix}-{t.task_id}" for t in tasks]
        futures = client.map(fly_task, list(tasks), key=keys, pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        with client.as_current():  # as_completed looks up the current client
            for fut in as_completed(futures):
                try:
                    rows = fut.result()
                except Exception as exc:  # noqa: BLE001 - e.g. ftfc missing on a worker
                    raise CampaignError(
                        f"a Dask worker failed task {by_key[fut.key].task_id} ({_reason(exc)}); "
                        "the workers need ftfc installed, the same version as here, and the "
                        "scenario files at the same paths; fix that and run with --resume") from None
                on_rows(by_key[fut.key], rows)
    finally:
        client.close()


def default_workers() -> int:
    """The number of cores this process may use (the default of ``--workers``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


# ---------------------------------------------------------------------------------------------
# the campaign folder
# ---------------------------------------------------------------------------------------------
def run_campaign(campaign: str | Path | CampaignSpec, output: str | Path, *,
                 workers: int | None = None, scheduler: str | None = None, resume: bool = False,
                 progress: bool = True, stream: TextIO | None = None) -> CampaignResult:
    """Fly a campaign into a folder, run by run; or finish one that was interrupted.

    Parameters
    ----------
    campaign : str, Path or CampaignSpec
        The campaign file (or a parsed one).
    output : str or Path
        The campaign folder: ``campaign.toml`` (copy), ``base_scenario.toml`` (copy),
        ``plan.csv``, ``runs.jsonl`` (rows as they come), ``runs.csv`` (the final table, plan
        order), ``aggregates/`` (CSV + ``aggregates.json``) and ``campaign.json``.
    workers : int, optional
        Local processes; default the number of cores; 1 flies in this process.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); then ``workers`` is unused.
    resume : bool
        Finish the campaign already in ``output``: fly only the runs missing from its
        ``runs.jsonl``.
    progress : bool
        Show the progress bar on ``stream`` (default stderr).

    Raises
    ------
    ScenarioError
        The campaign file is invalid.
    CampaignError
        ``output`` already holds another campaign's results (or any results, without
        ``resume``), there is nothing to resume, or the executor failed.
    """
    t0 = time.monotonic()
    spec = campaign if isinstance(campaign, CampaignSpec) else load_campaign(campaign)
    plan = plan_campaign(spec)
    out = Path(output)
    meta_path = out / "campaign.json"
    log_path = out / "runs.jsonl"
    if workers is not None and workers < 1:
        raise CampaignError(f"--workers {workers}: give at least 1")
    n_workers = workers or default_workers()

    done: dict[str, dict] = {}
    meta: dict[str, Any]
    if resume:
        if not meta_path.exists():
            raise CampaignError(f"{out}: nothing to resume (no campaign.json); start the campaign "
                                "without --resume")
        meta = _read_meta(meta_path)
        if meta.get("digest") != plan.digest:
            raise CampaignError(
                f"{out} holds campaign {meta.get('name')!r} with digest {meta.get('digest')}, but "
                f"{spec.origin} now expands to digest {plan.digest} (the campaign, base scenario, "
                "thresholds or ftfc version changed); resume with the original files or use a new -o folder")
        known = set(plan.run_ids())
        for row in read_rows(log_path, repair=True):
            rid = row.get("run_id")
            if rid not in known:
                raise CampaignError(f"{log_path}: row of run {rid!r}, which is not in this "
                                    "campaign's plan; use a new -o folder")
            done.setdefault(rid, row)  # a run is never counted twice
    else:
        if log_path.exists() and log_path.stat().st_size > 0 or meta_path.exists():
            raise CampaignError(f"{out} already holds campaign results; pass --resume to finish "
                                "them, or choose another -o folder")
        out.mkdir(parents=True, exist_ok=True)
        _write_inputs(spec, plan, out)
        meta = {"format": CAMPAIGN_FORMAT, "name": spec.name, "description": spec.description,
                "campaign_file": str(spec.origin), "base_scenario": spec.base.path,
                "master_seed": spec.master_seed, "digest": plan.digest,
                "files_digest": spec.text_digest, "ftfc_version": __version__,
                "expansion": dict(plan.expansion), "status": "running", "sessions": [],
                "wall_time_s": 0.0}
        _write_meta(meta_path, meta)

    todo = [t for t in plan.tasks if any(r.run_id not in done for r in t.runs)]
    missing = {r.run_id for t in todo for r in t.runs if r.run_id not in done}
    bar = ProgressBar(len(plan.runs), sum(t.cost for t in todo), stream, progress, len(done))
    log = _RowLog(log_path)
    session = {"started": _now(), "executor": f"dask {scheduler}" if scheduler else
               f"{n_workers} local process(es)", "resumed": resume, "runs_on_disk": len(done),
               "runs_flown": None, "wall_time_s": None}
    # on disk before flying: a session that is killed stays on record (runs_flown null)
    meta["sessions"] = list(meta.get("sessions", [])) + [session]
    _write_meta(meta_path, meta)
    flown = 0

    def on_rows(task: Task, rows: list[dict]) -> None:
        nonlocal flown
        rows = campaign_designs(out, task.runs[0].scenario, rows)  # designs/<id>.json, row design_id
        new = [row for row in rows if row["run_id"] in missing and row["run_id"] not in done]
        for row in new:
            log.write(row)
            done[row["run_id"]] = row
        flown += len(new)
        bar.update(len(new), sum(1 for r in new if r["status"] != "ok"), task.cost)

    try:
        _execute(todo, on_rows, n_workers, scheduler, f"ftfc-{plan.digest[:8]}")
    finally:
        log.close()
        session["runs_flown"] = flown
        session["wall_time_s"] = round(time.monotonic() - t0, 3)
        meta["wall_time_s"] = round(sum(x["wall_time_s"] or 0.0 for x in meta["sessions"]), 3)
        _write_meta(meta_path, meta)

    table = runs_table(done[rid] for rid in plan.run_ids() if rid in done)
    if len(table) != len(plan.runs):  # defensive: every task hands back all its rows
        raise CampaignError(f"{out}: {len(plan.runs) - len(table)} runs have no row; run with --resume")
    table.to_csv(out / "runs.csv", index=False)
    from ftfc.analysis.metrics import aggregate, write_aggregates

    aggs = aggregate(table)
    write_aggregates(aggs, out / "aggregates")
    if spec.twins:
        twin_table(table).to_csv(out / "twins.csv", index=False)
    wall = time.monotonic() - t0
    meta.update(status="complete", finished=_now(), counts=_counts(table))
    session["wall_time_s"] = round(wall, 3)
    meta["wall_time_s"] = round(sum(x["wall_time_s"] or 0.0 for x in meta["sessions"]), 3)
    _write_meta(meta_path, meta)
    return CampaignResult(out, table, aggs, wall, flown)


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _read_meta(path: Path) -> dict:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CampaignError(f"{path}: cannot be read ({exc}); the folder is not a campaign's") from None
    if not isinstance(meta, dict) or meta.get("format") != CAMPAIGN_FORMAT:
        raise CampaignError(f"{path}: format is not {CAMPAIGN_FORMAT!r}; the folder is not a campaign's")
    return meta


def _write_meta(path: Path, meta: Mapping[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(meta, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)  # atomic: a kill leaves the old or the new file, never half of one


def _write_inputs(spec: CampaignSpec, plan: CampaignPlan, out: Path) -> None:
    origin = Path(spec.origin)
    if origin.is_file():
        shutil.copyfile(origin, out / "campaign.toml")
    # the base as flown (its own base chain merged, defaults filled in)
    (out / "base_scenario.json").write_text(json.dumps(spec.base.raw, indent=1, default=str) + "\n",
                                            encoding="utf-8")
    pd.DataFrame({
        "run_id": [r.run_id for r in plan.runs], "index": [r.index for r in plan.runs],
        "seed": [r.seed for r in plan.runs], "mode": [r.mode for r in plan.runs],
        "twin_of": [r.twin_of for r in plan.runs],
        "task": [_task_of(plan)[r.run_id] for r in plan.runs],
        "scenario_hash": [r.scenario.digest() for r in plan.runs],
        "overrides": [_canonical(r.overrides) for r in plan.runs],
    }).to_csv(out / "plan.csv", index=False)


def _task_of(plan: CampaignPlan) -> dict[str, str]:
    return {r.run_id: t.task_id for t in plan.tasks for r in t.runs}


def _counts(df: pd.DataFrame) -> dict[str, Any]:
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
    c = _counts(table)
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
# threshold calibration at campaign scale
# ---------------------------------------------------------------------------------------------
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

    _execute(plan.tasks, on_rows, workers or default_workers(), scheduler,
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
