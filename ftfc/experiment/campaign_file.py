"""Campaign files: read and validate a campaign TOML into a :class:`CampaignSpec`.

A campaign file (``scenarios/campaigns/*.toml``) names a base scenario and says how to vary it:
fixed overrides (``[set]``), full grids over any scenario key (``[sweep]``), the fault cases
(``[[faults]]``, one of them possibly fault-free, so false alarms are measured in the same
campaign as detections) and Monte Carlo draws (``[monte_carlo]``, stated distributions drawn per
run). Every unknown key and bad value is a :class:`~ftfc.core.errors.ScenarioError` naming the
file and the key; nothing here flies or writes. The next step of the data flow is
:func:`ftfc.experiment.plan.plan_campaign`.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.core.errors import ScenarioError
from ftfc.experiment.scenarios import Scenario, load_scenario, read_toml
from ftfc.experiment.schema import SCHEMA, TABLE_LISTS

__all__ = [
    "CampaignSpec",
    "FaultCase",
    "Distribution",
    "load_campaign",
    "parse_campaign",
    "with_overrides",
    "check_scenario_key",
    "canonical",
    "DEFAULT_CHUNK_SIZE",
    "DISTRIBUTIONS",
    "GROUP",
    "DESIGNS",
]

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

_CAMPAIGN_KEYS = {
    "name": str, "description": str, "base": str, "master_seed": int, "runs_per_point": int,
    "chunk_size": int, "twins": bool,
}
_TOP_LEVEL = ("campaign", "set", "sweep", "faults", "monte_carlo")
#: The sweep axis whose values are tables of any dotted scenario keys set together.
GROUP = "group"
#: The design axis: tables of design keys (``schedule.*``, ``design.*``); every run of the
#: campaign is flown with each of them on the same seed and Monte Carlo draws (the axis is left
#: out of a run's seed identity), so designs are compared on the same runs.
DESIGNS = "designs"
#: The keys a :data:`DESIGNS` entry may set: the sections that choose the design.
DESIGN_SECTIONS = ("schedule", "design")
_FAULT_KEYS = tuple(SCHEMA["faults"]) + ("runs",)


def canonical(obj: Any) -> str:
    """Canonical JSON of ``obj`` (sorted keys, no spaces): what the digests and ids hash."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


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
        SHA-256 of the campaign and base files (first 16 hex digits), and of the overrides.
    overrides : mapping
        Dotted key -> value applied to every run after ``set`` and kept out of the seeds
        (:func:`with_overrides`, ``ftfc campaign --set``).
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
    overrides: Mapping[str, Any] = field(default_factory=dict)



# ---------------------------------------------------------------------------------------------
# reading and validating a campaign file
# ---------------------------------------------------------------------------------------------
def load_campaign(path: str | Path, overrides: Mapping[str, Any] | None = None) -> CampaignSpec:
    """Read and validate a campaign file.

    Parameters
    ----------
    path : str or Path
    overrides : mapping, optional
        Dotted key -> value added to the file's ``[set]`` (winning over its values; ``ftfc
        campaign --set``): validated like the file's own lines, and part of the digest, so a
        campaign resumed without them is a changed campaign.

    Raises
    ------
    ScenarioError
        The file is missing or not TOML, a key is unknown or has a bad value, or the base
        scenario is invalid; the message names the file and the key.
    """
    path = Path(path)
    text, data = read_toml(path, "campaign")
    spec = parse_campaign(data, str(path), base_dir=path.parent, text=text)
    return with_overrides(spec, overrides) if overrides else spec


def with_overrides(spec: CampaignSpec, overrides: Mapping[str, Any]) -> CampaignSpec:
    """``spec`` with fixed overrides for every run (``ftfc campaign --set``).

    They are applied after ``[set]`` (winning over its values) and are not part of the runs'
    seeds, so the campaign flies the same runs on the same seeds and draws with the keys
    changed: a paired comparison (``--set evaluation.cusum=true``). A key must be a scenario
    key, not a fault key, and neither swept nor drawn (those vary per run). They enter the
    digest: a campaign resumed without them is a changed campaign.
    """
    origin = spec.origin
    varied = ({k for k, _ in spec.sweep} | _grouped_keys(spec.sweep)
              | {d.key for d in spec.monte_carlo})
    for key in overrides:
        _no_fault_key(key, origin, "--set")
        check_scenario_key(key, origin, "--set")
        if key in varied:
            raise _fail(origin, f"--set {key}", "is swept or drawn by the campaign, so it varies "
                        "per run; edit the campaign file's [sweep] or [monte_carlo] instead")
    merged = {**dict(spec.overrides), **dict(overrides)}
    digest = hashlib.sha256(f"{spec.text_digest} --set {canonical(merged)}".encode())
    return dataclasses.replace(spec, overrides=merged, text_digest=digest.hexdigest()[:16])


def _grouped_keys(sweep) -> set[str]:
    """The dotted keys a sweep sets through tables: a group's or a design's own keys, and
    ``axis.sub`` for a swept table of sub-keys."""
    return {(sub if k in (GROUP, DESIGNS) else f"{k}.{sub}") for k, vals in sweep for v in vals
            if isinstance(v, dict) for sub in v}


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
    if not camp["base"].strip() or "\x00" in camp["base"]:
        raise _fail(origin, "campaign.base", f"{camp['base']!r} is not a file name")
    base_path = (Path(base_dir) / camp["base"]).resolve()
    if base_path.is_dir():
        raise _fail(origin, "campaign.base", f"{camp['base']!r} is a folder; name the base "
                    "scenario file (relative to the campaign file)")
    if not base_path.is_file():
        raise _fail(origin, "campaign.base", f"{camp['base']!r}: no such scenario file (looked "
                    f"for {base_path}; the path is relative to the campaign file)")
    try:
        base = load_scenario(base_path)
    except ScenarioError as exc:
        raise _fail(origin, "campaign.base", str(exc)) from None
    digest = hashlib.sha256(text if text is not None else canonical(data).encode())
    digest.update(canonical(base.raw).encode())

    set_ = _table(data, "set", origin)
    for key in set_:
        _no_fault_key(key, origin, "[set]")
        check_scenario_key(key, origin, "[set]")

    sweep = []
    for key, values in _table(data, "sweep", origin).items():
        _no_fault_key(key, origin, "[sweep]")
        if not isinstance(values, list) or not values:
            raise _fail(origin, f"sweep.{key}", "must be a non-empty list of values")
        if key in (GROUP, DESIGNS):
            _check_group(values, origin, key)
        elif all(isinstance(v, dict) for v in values) and key not in TABLE_LISTS:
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
    grouped = _grouped_keys(sweep)
    both = sorted(grouped & set(set_))
    if both:
        raise _fail(origin, "[sweep]", f"{both[0]!r} is swept and also in [set]; give it in one "
                    "place")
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


def _check_group(values: list, origin: str, axis: str = GROUP) -> None:
    """``[sweep] group = [{...}, ...]``: each entry a table of dotted scenario keys set together
    (any keys, whole ``manoeuvre`` or ``reference`` lists included), e.g. one transition: its
    start condition, its manoeuvres and its bank doublets; ``faults`` there may only list
    engine failures (``target = "engine"``), flown beside each fault case. ``[sweep] designs``
    entries set design keys only (``schedule.*``, ``design.*``). Entries must be distinct."""
    seen = set()
    for i, v in enumerate(values, start=1):
        where = f"sweep.{axis}[{i}]"
        if not isinstance(v, dict) or not v:
            raise _fail(origin, where, "must be a non-empty table of dotted scenario keys, e.g. "
                        + ("{ \"schedule.enabled\" = false }" if axis == DESIGNS else
                           "{ \"flight.kcas\" = 250.0, manoeuvre = [ ... ] }"))
        for sub in v:
            if axis == DESIGNS and sub.split(".")[0] not in DESIGN_SECTIONS:
                raise _fail(origin, f"{where}.{sub}", "the design axis sets design keys only "
                            "(schedule.*, design.*); put other keys in [sweep] or [set]")
            if axis == GROUP and sub == "faults":
                tables = v[sub]
                if not isinstance(tables, list) or not all(
                        isinstance(t, dict) and t.get("target") == "engine" for t in tables):
                    raise _fail(origin, f"{where}.faults", "may list engine failures only "
                                "(target = \"engine\"), flown beside each fault case; give "
                                "the banks' faults as [[faults]] cases")
                continue
            _no_fault_key(sub, origin, where)
            check_scenario_key(sub, origin, where)
        c = canonical(v)
        if c in seen:
            raise _fail(origin, where, "repeats an earlier entry")
        seen.add(c)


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

