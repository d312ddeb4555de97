"""Scenario files: declarative TOML, validated, with units at the edges.

A scenario says what to fly (the paper's model, given matrices, or the JSBSim B747 at a flight
condition), how (mode ``"linear"`` or ``"jsbsim"``, sample time, duration, seed), the design
(controller, observer poles, unknown inputs), the evaluation (thresholds, persistence, filter),
the accommodation, the sensors, the manoeuvre and the faults. Angles in files are in degrees
where a key says so (``..._deg``, ``..._deg_s``) and in rad otherwise; inside they are rad.

Every unknown key and every bad value is a :class:`ScenarioError` naming the file and the key:
each section's keys, types, defaults and single-value checks are the schema of
:mod:`ftfc.experiment.schema`; here are the file reading (``base`` chains, overrides) and the
checks across keys (names against the model, faults, manoeuvres, design conditions, sizes).
See ``scenarios/*.toml`` for annotated examples and the README for the full list of keys.
"""

from __future__ import annotations

import copy
import hashlib
import json
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FAULT_TARGETS, FaultSpec
from ftfc.core.manoeuvres import Manoeuvre, plan_profile
from ftfc.core.models import LATERAL_INPUTS, LATERAL_STATE_UNITS, LATERAL_STATES
from ftfc.experiment.limits import check_fits, record_width, run_bytes
from ftfc.experiment.schema import (AIR_DATA_NOISE_KEYS, AIR_DATA_SENSORS, DEG,
                                    MAX_AIR_DATA_MAGNITUDE, MAX_FAULT_MAGNITUDE, MAX_JSBSIM_SEED,
                                    SCHEMA, TABLE_LISTS,
                                    bad_value, check_numbers, check_section, short)

__all__ = ["Scenario", "load_scenario", "parse_scenario", "read_toml", "strip_absent",
           "parse_manoeuvres", "name_list", "check_flyable", "model_names", "output_units",
           "magnitude_unit", "scenario_record_width", "design_given", "design_condition"]

@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    ``raw`` holds every section with its defaults filled in (the form stored with results and
    hashed); the typed views below are derived from it. ``thresholds_dir`` is the folder a
    relative ``evaluation.thresholds_file`` is read from: that of the file that declares it
    (a base file's, when it comes from the base), by default the scenario file's.
    """

    path: str
    raw: Mapping[str, Any]
    faults: tuple[FaultSpec, ...] = field(default_factory=tuple)
    given: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)
    thresholds_dir: str | None = field(default=None, repr=False, compare=False)

    @property
    def name(self) -> str:
        """Scenario name."""
        return self.raw["name"]

    @property
    def mode(self) -> str:
        """``"linear"`` or ``"jsbsim"``."""
        return self.raw["mode"]

    def section(self, name: str) -> dict[str, Any]:
        """A section with defaults filled in."""
        return self.raw[name]

    @property
    def dt_s(self) -> float:
        """Controller and observer sample time [s]."""
        return float(self.raw["simulation"]["dt_s"])

    @property
    def n_steps(self) -> int:
        """Number of iterations."""
        return int(self.raw["simulation"]["iterations"])

    @property
    def seed(self) -> int:
        """Run seed (sensor noise; turbulence in JSBSim)."""
        return int(self.raw["simulation"]["seed"])

    def thresholds_path(self) -> Path | None:
        """The thresholds file, placeholders filled in, relative to :attr:`thresholds_dir`.

        ``evaluation.thresholds_file`` may name the flight condition, e.g.
        ``"thresholds/b747_{altitude_ft:.0f}_{kcas:.0f}.json"``, so that one base scenario (and
        a campaign over the envelope) uses thresholds calibrated at each condition.
        """
        return _thresholds_path(self.raw, self.path, self.thresholds_dir)

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of ``raw`` (first 16 hex digits)."""
        text = json.dumps(self.raw, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A new scenario with dotted keys replaced (``"flight.kcas"``, ``"faults.0.magnitude"``).

        A value of None removes the key (back to its default). The result is validated like a
        file; a bad key or value names the origin. A ``thresholds_file`` set here is relative
        to the scenario file.
        """
        data = copy.deepcopy(dict(self.given) or strip_absent(self.raw))
        for dotted, value in overrides.items():
            _set_dotted(data, dotted, value, self.path)
        moved = any(k == "evaluation" or k.startswith("evaluation.thresholds_file")
                    for k in overrides)
        return parse_scenario(data, self.path, None if moved else self.thresholds_dir)

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed."""
        return self.with_overrides({"simulation.seed": int(seed)})

    def without_faults(self) -> Scenario:
        """The fault-free twin (same seed, noise, turbulence and manoeuvre)."""
        data = copy.deepcopy(dict(self.given) or strip_absent(self.raw))
        data["faults"] = []
        return parse_scenario(data, self.path, self.thresholds_dir)

    def in_mode(self, mode: str) -> Scenario:
        """The same scenario in another mode (the linear twin of a JSBSim run).

        The linear twin keeps the JSBSim run's sample time (rate_divisor / 120 s); a JSBSim
        version drops a linear ``dt_s`` (JSBSim's rate sets it).
        """
        if mode == "linear":
            return self.with_overrides({"mode": mode, "simulation.dt_s": self.dt_s})
        return self.with_overrides({"mode": mode, "simulation.dt_s": None})


def _thresholds_path(raw: Mapping[str, Any], origin: str, folder: str | None) -> Path | None:
    name = raw["evaluation"]["thresholds_file"]
    if name is None:
        return None
    try:
        name = name.format(**design_condition(raw),
                           turbulence_severity=(raw.get("turbulence") or {}).get("severity", 0))
    except (KeyError, ValueError, IndexError, AttributeError, TypeError) as exc:
        raise ScenarioError(f"{origin}: evaluation.thresholds_file = {name!r}: bad placeholder "
                            f"({exc}); use {{altitude_ft}}, {{kcas}}, {{gamma_deg}} or "
                            "{turbulence_severity}") from None
    if "\x00" in name:
        raise ScenarioError(f"{origin}: evaluation.thresholds_file = {short(name)}: not a file "
                            "name (it holds a NUL byte)")
    p = Path(name)
    return p if p.is_absolute() else Path(folder if folder is not None else Path(origin).parent) / p


def design_given(raw: Mapping[str, Any]) -> bool:
    """Whether the scenario flies a point design made elsewhere (``[design]`` names a
    condition)."""
    d = raw.get("design") or {}
    return d.get("altitude_ft") is not None or d.get("kcas") is not None


def design_condition(raw: Mapping[str, Any]) -> dict[str, float]:
    """The condition the point design is made at: ``[design]`` when it names one (a design
    from elsewhere), else ``[flight]``; keys ``altitude_ft``, ``kcas``, ``gamma_deg``. Its
    thresholds file is that condition's (the placeholders of ``thresholds_file``)."""
    src = raw["design"] if design_given(raw) else raw["flight"]
    return {k: src[k] for k in ("altitude_ft", "kcas", "gamma_deg")}


def strip_absent(raw: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of a scenario's ``raw`` without the absent (None) optional keys, as a file
    would give it: ready for :func:`parse_scenario` again (stored results keep ``raw``)."""

    def strip(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if x is not None}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v

    return strip(json.loads(json.dumps(raw, default=str)))


def _set_dotted(data: dict, dotted: str, value: Any, origin: str) -> None:
    parts = dotted.split(".") if isinstance(dotted, str) else [""]
    if not all(parts):
        raise ScenarioError(f"{origin}: override {dotted!r}: not a dotted scenario key (e.g. "
                            "'flight.kcas')")
    cur: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(cur, list):
            try:
                cur = cur[int(part)]
            except (ValueError, IndexError):
                raise ScenarioError(f"{origin}: override {dotted!r}: no item {part}") from None
        elif isinstance(cur, dict):
            cur = cur.setdefault(part, {} if not parts[i + 1].isdigit() else [])
        else:
            raise ScenarioError(f"{origin}: override {dotted!r}: {'.'.join(parts[:i])} is a "
                                "value, not a table")
    last = parts[-1]
    if value is None and isinstance(cur, dict):
        cur.pop(last, None)  # None removes an optional key (back to its default)
        return
    if isinstance(cur, list):
        try:
            cur[int(last)] = value
        except (ValueError, IndexError):
            raise ScenarioError(f"{origin}: override {dotted!r}: no item {last}") from None
    elif isinstance(cur, dict):
        cur[last] = value
    else:
        raise ScenarioError(f"{origin}: override {dotted!r}: {'.'.join(parts[:-1])} is a value, "
                            "not a table")


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file.

    Raises
    ------
    ScenarioError
        The file is missing, is not TOML, or has an unknown key or a bad value; the message names
        the file and the key.
    """
    path = Path(path)
    _, data = read_toml(path, "scenario")
    data, thresholds_dir = _with_base(data, path, [path.resolve()])
    return parse_scenario(data, str(path), str(thresholds_dir))


def read_toml(path: Path, kind: str) -> tuple[bytes, dict[str, Any]]:
    """The bytes and the parsed contents of a TOML file; one-line :class:`ScenarioError` otherwise.

    ``kind`` names the file in the messages (``"scenario"``, ``"campaign"``).
    """
    if "\x00" in str(path):
        raise ScenarioError(f"{str(path)!r}: not a file name (it holds a NUL byte)")
    if path.is_dir():
        raise ScenarioError(f"{path}: is a folder, not a {kind} file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {kind} file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the {kind} file ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a text file (byte {exc.start} is not UTF-8); a {kind} "
                            "file is TOML") from None
    try:
        return raw, tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None


def _with_base(data: dict[str, Any], path: Path, chain: list[Path]) -> tuple[dict[str, Any], Path]:
    """Merge the file named by ``base`` (relative to this file) under ``data``.

    Sections merge key by key; lists of tables (``[[faults]]``, ``[[reference]]``) given in the
    file replace the base's. The ``base`` key itself is kept for the record. Also returns the
    folder that a relative ``evaluation.thresholds_file`` is read from: the folder of the file of
    the chain that declares it.
    """
    own = isinstance(data.get("evaluation"), dict) and "thresholds_file" in data["evaluation"]
    if "base" not in data:
        return data, path.parent
    base_name = data["base"]
    if not isinstance(base_name, str) or not base_name.strip() or "\x00" in base_name:
        raise ScenarioError(f"{path}: base = {short(base_name)}: must be the name of a scenario file")
    base_path = (path.parent / base_name).resolve()
    if base_path in chain:
        raise ScenarioError(f"{path}: base = {base_name!r}: includes itself")
    try:
        _, base = read_toml(base_path, "scenario")
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: base = {base_name!r}: {exc}") from None
    base, base_dir = _with_base(base, base_path, chain + [base_path])
    base.pop("base", None)
    merged = copy.deepcopy(base)
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged, (path.parent if own else base_dir)


def parse_scenario(data: Mapping[str, Any], origin: str = "<scenario>",
                   thresholds_dir: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML); see :func:`load_scenario`.

    ``thresholds_dir``: the folder a relative ``evaluation.thresholds_file`` is read from
    (default the folder of ``origin``).
    """
    if not isinstance(data, Mapping):
        raise bad_value(origin, "top level", "must be a table")
    given = copy.deepcopy(dict(data))
    data = dict(data)
    top_schema = SCHEMA[""]
    sections = [s for s in SCHEMA if s]
    unknown = sorted(set(data) - set(top_schema) - set(sections), key=str)
    if unknown:
        raise bad_value(origin, "top level", f"unknown key or section {unknown[0]!r}; known: "
                   f"{', '.join(sorted(set(top_schema) | set(sections)))}")
    raw: dict[str, Any] = check_section(origin, "", {k: v for k, v in data.items() if k in top_schema})
    for s in sections:
        if s in TABLE_LISTS:
            items = data.get(s, [])
            if isinstance(items, dict):
                items = [items]
            if not isinstance(items, list):
                raise bad_value(origin, s, f"must be a list of tables ([[{s}]])")
            raw[s] = [check_section(origin, s, it, f"{s}[{i + 1}]") for i, it in enumerate(items)]
        else:
            raw[s] = check_section(origin, s, data.get(s, {}))
    _check(raw, origin)
    faults = tuple(_fault(raw, f, origin, i) for i, f in enumerate(raw["faults"]))
    _check_names(raw, origin)
    _check_thresholds_file(raw, origin, thresholds_dir)
    _check_size(raw, origin)
    return Scenario(origin, raw, faults, given, thresholds_dir)


def _check(raw: dict[str, Any], origin: str) -> None:
    """What one key alone cannot say: keys that depend on each other."""
    model = raw["model"]
    if raw["mode"] == "jsbsim" and model["source"] != "jsbsim":
        raise bad_value(origin, "mode", "needs model.source = 'jsbsim' (the design model is the B747 "
                   "linearised at the flight condition)", "jsbsim")
    if model["source"] == "matrices" and (model["A"] is None or model["B"] is None):
        raise bad_value(origin, "model.source", "needs model.A and model.B", "matrices")
    sim = raw["simulation"]
    if sim["dt_s"] is None:
        sim["dt_s"] = 1.0 / 120.0 * sim["rate_divisor"] if raw["mode"] == "jsbsim" else 0.01
    if raw["mode"] == "jsbsim":
        want = sim["rate_divisor"] / 120.0
        if abs(sim["dt_s"] - want) > 1e-12:
            raise bad_value(origin, "simulation.dt_s", "does not fit JSBSim's 120 Hz; leave dt_s out and set "
                       f"rate_divisor (dt_s = rate_divisor / 120 s = {want:.6g} s)", sim["dt_s"])
        if sim["seed"] > MAX_JSBSIM_SEED:
            raise bad_value(origin, "simulation.seed", f"is beyond the seeds JSBSim takes (0..{MAX_JSBSIM_SEED})",
                       sim["seed"])
    if sim["iterations"] is None and sim["duration_s"] is None:
        raise bad_value(origin, "[simulation]", "needs iterations or duration_s")
    if sim["iterations"] is not None and sim["duration_s"] is not None:
        if abs(sim["iterations"] * sim["dt_s"] - sim["duration_s"]) > 1e-9:
            raise bad_value(origin, "simulation.iterations", "disagrees with simulation.duration_s; "
                       "give one of them", sim["iterations"])
    if sim["iterations"] is None:
        sim["iterations"] = int(round(sim["duration_s"] / sim["dt_s"]))
        if sim["iterations"] < 1:
            raise bad_value(origin, "simulation.duration_s", f"is less than one sample "
                       f"({sim['dt_s']:g} s)", sim["duration_s"])
    sim["duration_s"] = sim["iterations"] * sim["dt_s"]
    ctrl = raw["controller"]
    if ctrl["gain"] == "given" and ctrl["K"] is None:
        raise bad_value(origin, "controller.gain", "needs controller.K", "given")
    if ctrl["gain"] == "paper" and model["source"] != "paper":
        raise bad_value(origin, "controller.gain", "(eq. 31) only fits model.source = 'paper'", "paper")
    ev = raw["evaluation"]
    if ev["thresholds"] is None and ev["thresholds_file"] is None:
        raise bad_value(origin, "[evaluation]", "needs thresholds or thresholds_file")
    if ev["isolation_rule"] == "directional" and ev["isolation_window_s"] <= 0:
        raise bad_value(origin, "evaluation.isolation_rule", "needs isolation_window_s > 0 (it decides "
                   "over a window)", "directional")
    obs = raw["observers"]
    if obs["unknown_input"] == "matrix" and obs["E"] is None:
        raise bad_value(origin, "observers.unknown_input", "needs observers.E", "matrix")
    if raw["reference"] and ctrl["track"] is None:
        raise bad_value(origin, "reference", "a [[reference]] profile needs controller.track (e.g. 'phi')")
    tracked = name_list(ctrl["track"])
    for i, ref in enumerate(raw["reference"]):
        if ref["variable"] is None:
            if len(tracked) > 1:
                raise bad_value(origin, f"reference[{i + 1}].variable", "give which tracked output this "
                           f"profile commands, one of {', '.join(tracked)}")
            ref["variable"] = tracked[0]
        elif ref["variable"] not in tracked:
            raise bad_value(origin, f"reference[{i + 1}].variable", "is not tracked; controller.track "
                       f"is {', '.join(tracked)}", ref["variable"])
    if raw["sensors"]["noise_std"] is not None and raw["sensors"]["noise_std_deg"] is not None:
        raise bad_value(origin, "sensors.noise_std", "give noise_std (rad) or noise_std_deg, not both")
    parse_manoeuvres(raw, origin)
    _check_design(raw, origin)


def _check_design(raw: Mapping[str, Any], origin: str) -> None:
    """``[design]``: both of altitude_ft and kcas, a B747 design, and not with a schedule."""
    d = raw["design"]
    if (d["altitude_ft"] is None) != (d["kcas"] is None):
        missing = "kcas" if d["kcas"] is None else "altitude_ft"
        raise bad_value(origin, "[design]", f"needs both altitude_ft and kcas (the condition the point "
                   f"design is made at); {missing} is missing")
    if d["altitude_ft"] is None:
        if d["gamma_deg"] != 0.0:
            raise bad_value(origin, "design.gamma_deg", "needs design.altitude_ft and design.kcas",
                       d["gamma_deg"])
        return
    if raw["model"]["source"] != "jsbsim":
        raise bad_value(origin, "[design]", "a design made at another flight condition needs "
                   "model.source = 'jsbsim' (the B747 linearised there)")
    s = raw["schedule"]
    if s["enabled"] and (s["altitudes_ft"] is not None or s["kcas"] is not None):
        raise bad_value(origin, "[design]", "names a point design, [schedule] a scheduled one; remove "
                   "one (or set schedule.enabled = false to fly the point design)")


#: Keys of each manoeuvre kind: (target, rate, factor from the file's rate unit to per second).
_MANOEUVRE_KEYS = {"altitude": ("target_ft", "rate_ft_min", 1.0 / 60.0),
                   "airspeed": ("target_kcas", "rate_kt_s", 1.0)}


def parse_manoeuvres(raw: Mapping[str, Any], origin: str) -> tuple[Manoeuvre, ...]:
    """The ``[[manoeuvre]]`` tables as :class:`Manoeuvre`, planned from the trim (which checks
    their order); a one-line :class:`ScenarioError` naming the table and the key otherwise."""
    out = []
    duration = raw["simulation"]["duration_s"]
    for i, m in enumerate(raw["manoeuvre"], start=1):
        where = f"manoeuvre[{i}]"
        target, rate, per_s = _MANOEUVRE_KEYS[m["kind"]]
        for other, (t2, r2, _) in _MANOEUVRE_KEYS.items():
            if other != m["kind"]:
                for key in (t2, r2):
                    if m[key] is not None:
                        raise ScenarioError(f"{origin}: {where}.{key} belongs to kind = {other!r}; "
                                            f"a {m['kind']} manoeuvre takes {target} and {rate}")
        for key in (target, rate):
            if m[key] is None:
                raise ScenarioError(f"{origin}: {where} (kind = {m['kind']!r}) needs {key}")
        if m["start_s"] >= duration:
            raise bad_value(origin, f"{where}.start_s", f"is not before the end of the run "
                       f"({duration:g} s)", m["start_s"])
        if m["kind"] == "altitude" and raw["flight"]["gamma_deg"] != 0.0:
            raise bad_value(origin, where, "an altitude manoeuvre starts from level trimmed flight; "
                       "set flight.gamma_deg = 0 (the manoeuvre gives the climb or descent)")
        try:
            out.append(Manoeuvre(m["kind"], m["start_s"], m[target], m[rate] * per_s,
                                 m["transition_s"]))
        except ScenarioError as exc:
            raise ScenarioError(f"{origin}: {where}.{exc}") from None
    try:
        plan_profile(out, raw["flight"]["altitude_ft"], raw["flight"]["kcas"])
    except ScenarioError as exc:
        raise ScenarioError(f"{origin}: {exc}") from None
    return tuple(out)


def _fault(raw: dict[str, Any], f: dict[str, Any], origin: str, i: int) -> FaultSpec:
    where = f"faults[{i + 1}]"
    dt = raw["simulation"]["dt_s"]
    if (f["onset_s"] is None) == (f["onset_step"] is None):
        raise bad_value(origin, where, "give exactly one of onset_s and onset_step")
    onset = f["onset_s"] if f["onset_s"] is not None else f["onset_step"] * dt
    key = f"{where}.onset_s" if f["onset_s"] is not None else f"{where}.onset_step"
    if onset >= raw["simulation"]["duration_s"]:
        raise bad_value(origin, key, f"(onset {onset:g} s) is not before the end of the run "
                   f"({raw['simulation']['duration_s']:g} s)", f["onset_s"] if f["onset_s"]
                   is not None else f["onset_step"])
    kinds = FAULT_TARGETS[f["target"]]
    if f["kind"] not in kinds:
        article = "an" if f["target"][0] in "aeiou" else "a"
        raise bad_value(origin, f"{where}.kind", f"is not {article} {f['target']} fault kind; use one of "
                   f"{', '.join(kinds)}", f["kind"])
    if f["target"] == "engine":
        _check_engine_fault(raw, f, origin, where)
    kind = f["kind"]
    air = f["target"] == "sensor" and f["component"] in AIR_DATA_SENSORS
    if air and f["segment"] == 2:
        raise bad_value(origin, f"{where}.segment", "cannot be 2 for an air-data sensor: a fault of "
                   "the redundant air-data sensor is not modelled (its pair monitor switches to the "
                   "redundant one); give 1 (the primary)", f["segment"])
    if air and f["magnitude_deg"] is not None:
        raise bad_value(origin, f"{where}.magnitude_deg", "cannot be given: an air-data sensor's "
                   f"magnitude is in its own unit ({AIR_DATA_SENSORS[f['component']]}); use "
                   "magnitude", f["magnitude_deg"])
    if f["magnitude_deg"] is not None:
        if kind in ("loe", "hardover"):
            what = "a fraction" if kind == "loe" else "a sign (-1 or +1)"
            raise bad_value(origin, f"{where}.magnitude_deg", f"cannot be given: a {kind} fault's "
                       f"magnitude is {what}; use magnitude", f["magnitude_deg"])
        mag, mkey, shown = f["magnitude_deg"] * DEG, f"{where}.magnitude_deg", f["magnitude_deg"]
    else:
        mag, mkey, shown = f["magnitude"], f"{where}.magnitude", f["magnitude"]
    if kind == "loe" and not 0.0 <= mag < 1.0:
        raise bad_value(origin, mkey, "is not a fraction of effectiveness left; give 0 <= magnitude "
                   "< 1 (0.5 = half)", shown)
    if kind == "hardover" and mag not in (-1.0, 0.0, 1.0):
        raise bad_value(origin, mkey, "is not the direction of a hard-over's stop: give -1 or +1 "
                   "(0 = +1)", shown)
    if kind == "noise" and not mag > 0:
        raise bad_value(origin, mkey, "must be > 0 (the standard deviation a noise fault adds)", shown)
    if air and kind in ("bias", "drift", "noise") and abs(mag) > MAX_AIR_DATA_MAGNITUDE[f["component"]]:
        raise bad_value(origin, mkey, f"is beyond any physical air-data fault; give at most "
                   f"{MAX_AIR_DATA_MAGNITUDE[f['component']]:g} {AIR_DATA_SENSORS[f['component']]} "
                   "in size", shown)
    if not air and kind in ("bias", "drift", "noise") and abs(mag) > MAX_FAULT_MAGNITUDE:
        limit = (f"{MAX_FAULT_MAGNITUDE / DEG:.0f} deg" if f["magnitude_deg"] is not None
                 else f"{MAX_FAULT_MAGNITUDE:g} rad")
        raise bad_value(origin, mkey, f"is beyond any physical {f['target']} fault; give at most "
                   f"{limit} in size", shown)
    try:
        return FaultSpec(f["target"], f["component"], kind, float(onset), float(mag),
                         f["segment"] - 1)
    except ScenarioError as exc:
        raise bad_value(origin, where, str(exc)) from None


def _check_engine_fault(raw: Mapping[str, Any], f: Mapping[str, Any], origin: str,
                        where: str) -> None:
    if raw["mode"] != "jsbsim":
        raise bad_value(origin, f"{where}.target", "an engine fault needs mode = 'jsbsim' (the linear "
                   "model has no engines)")
    if f["segment"] != 1 or f["magnitude"] != 0.0 or f["magnitude_deg"] is not None:
        raise bad_value(origin, where, "an engine fault takes no segment or magnitude (kind 'out' "
                   "loses the thrust, 'stuck' holds the throttle at onset)")
    from ftfc.plant.jsbsim.aircraft import stock_engine_count

    n = stock_engine_count()
    c = f["component"]
    if c not in {f"engine_{k}" for k in range(1, n + 1)}:
        raise bad_value(origin, f"{where}.component", f"; the B747 has engine_1 .. engine_{n} (from the "
                   "left wing tip: 1 and 4 outboard)", c)
    if f["onset_s"] is not None and f["onset_s"] <= 0 or f["onset_step"] is not None \
            and f["onset_step"] < 1:
        raise bad_value(origin, where, "an engine fault needs an onset after the start (JSBSim "
                   "undoes a cut-off made before the first step after the trim)")


def model_names(raw: Mapping[str, Any]) -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    """The design model's (state, input, output) names as a scenario defines them, without
    building the model: the lateral B747 and paper models' (beta, p, r, phi; aileron, rudder),
    or those of given matrices (their ``*_names``, else ``x1..``, ``u1..``, ``y1..``)."""
    m = raw["model"]
    if m["source"] != "matrices":
        return LATERAL_STATES, LATERAL_INPUTS, LATERAL_STATES
    n = len(m["A"])
    k = len(m["B"][0]) if isinstance(m["B"][0], list) else 1
    p = len(m["C"]) if m["C"] is not None else n
    states = tuple(m["state_names"] or (f"x{i + 1}" for i in range(n)))
    inputs = tuple(m["input_names"] or (f"u{i + 1}" for i in range(k)))
    outputs = tuple(m["output_names"] or (states if m["C"] is None else
                                          tuple(f"y{i + 1}" for i in range(p))))
    return states, inputs, outputs


def output_units(raw: Mapping[str, Any]) -> tuple[str, ...]:
    """The unit of each output of the design model (``"-"`` where given matrices say none)."""
    m = raw["model"]
    if m["source"] != "matrices":
        return LATERAL_STATE_UNITS
    _, _, outputs = model_names(raw)
    if m["C"] is None and m["state_units"] is not None:
        return tuple(m["state_units"])
    return ("-",) * len(outputs)


def magnitude_unit(raw: Mapping[str, Any], fault: FaultSpec) -> str:
    """The unit of a fault's magnitude inside ftfc (SI): the sensor's unit for a bias or noise,
    that unit per second for a drift (deg/s^2 in a file's ``magnitude_deg`` of a p or r drift
    is rad/s^2 here), rad for an actuator bias, ``"fraction"`` (loss of effectiveness),
    ``"sign"`` (hard-over), ``"unused"`` (stuck, float)."""
    if fault.kind in ("stuck", "float") or fault.target == "engine":
        return "unused"
    if fault.target == "actuator":
        return {"bias": "rad", "loe": "fraction", "hardover": "sign"}[fault.kind]
    _, _, outputs = model_names(raw)
    if fault.component in AIR_DATA_SENSORS:
        unit = AIR_DATA_SENSORS[fault.component]
    else:
        unit = output_units(raw)[outputs.index(fault.component)]
    if fault.kind != "drift":
        return unit
    if unit == "-":
        return "1/s"
    return f"{unit}^2" if unit.endswith("/s") else f"{unit}/s"


def _check_names(raw: dict[str, Any], origin: str) -> None:
    """Every name a scenario uses (fault components, sensors, channels, tracked states, shapes
    of the given matrices) exists in the design model."""
    m = raw["model"]
    if m["source"] == "matrices":
        a = check_numbers(origin, "model.A", m["A"])
        if len(a) != 2 or a[0] != a[1]:
            raise bad_value(origin, "model.A", f"must be a square matrix, got shape {a}")
        n = a[0]
        b = check_numbers(origin, "model.B", m["B"])
        if b[0] != n:
            raise bad_value(origin, "model.B", f"needs {n} rows (one per state), has {b[0]}")
        if m["C"] is not None:
            c = check_numbers(origin, "model.C", m["C"])
            if len(c) != 2 or c[1] != n:
                raise bad_value(origin, "model.C", f"needs {n} columns (one per state), has shape {c}")
        states, inputs, outputs = model_names(raw)
        for key, names, want in (("state_names", m["state_names"], n),
                                 ("input_names", m["input_names"], len(inputs)),
                                 ("output_names", m["output_names"], len(outputs)),
                                 ("state_units", m["state_units"], n),
                                 ("input_units", m["input_units"], len(inputs))):
            if names is not None and len(names) != want:
                raise bad_value(origin, f"model.{key}", f"has {len(names)} entries for {want}")
    states, inputs, outputs = model_names(raw)
    n, k = len(states), len(inputs)
    per = raw["actuators"]["per_channel"]
    for i, f in enumerate(raw["faults"]):
        if f["target"] == "engine":
            continue  # engine_1..engine_n, checked with the fault
        names = (outputs + tuple(AIR_DATA_SENSORS)) if f["target"] == "sensor" else inputs
        what = "sensor (output)" if f["target"] == "sensor" else "actuator channel (input)"
        if f["component"] not in names:
            raise bad_value(origin, f"faults[{i + 1}].component", f"is not a {what} of the model; use "
                       f"one of {', '.join(names)}", f["component"])
        if f["target"] == "actuator" and f["segment"] > per:
            raise bad_value(origin, f"faults[{i + 1}].segment", f"is beyond the {per} actuators of channel "
                       f"{f['component']} (actuators.per_channel); give 1..{per}", f["segment"])
    for i, e in enumerate(raw["excitation"]):
        if e["channel"] not in inputs:
            raise bad_value(origin, f"excitation[{i + 1}].channel", "is not an input of the model; use "
                       f"one of {', '.join(inputs)}", e["channel"])
    s = raw["sensors"]
    for name in s["air_data_noise"] or {}:
        if name not in AIR_DATA_NOISE_KEYS:
            raise bad_value(origin, f"sensors.air_data_noise.{name}", "is not an air-data sensor; use "
                       f"{', '.join(AIR_DATA_NOISE_KEYS)}")
    for key in ("noise_std", "noise_std_deg"):
        for name in s[key] or {}:
            if name not in outputs:
                raise bad_value(origin, f"sensors.{key}.{name}", "the model has no output of that name; "
                           f"outputs are {', '.join(outputs)}")
    ctrl = raw["controller"]
    for name in name_list(ctrl["track"]):
        if name not in outputs:
            raise bad_value(origin, "controller.track", f"names {name!r}, which is not an output of the "
                       f"model; use {', '.join(outputs)}", ctrl["track"])
    for name in ctrl["held_zero"] or ():
        if name not in states:
            raise bad_value(origin, "controller.held_zero", f"names {name!r}, which is not a state; states are "
                       f"{', '.join(states)}", ctrl["held_zero"])
    shapes = {"K": ((k, n),), "u0": ((k,),), "Q": ((n,), (n, n)), "R": ((k,), (k, k))}
    for key, allowed in shapes.items():
        if ctrl[key] is not None:
            got = check_numbers(origin, f"controller.{key}", ctrl[key])
            if got not in allowed:
                raise bad_value(origin, f"controller.{key}", f"has shape {got}; the model needs "
                           f"{' or '.join(str(a) for a in allowed)} ({n} states, {k} inputs)")
    E = raw["observers"]["E"]
    if E is not None:
        got = check_numbers(origin, "observers.E", E)
        if got[0] != n or len(got) != 2:
            raise bad_value(origin, "observers.E", f"has shape {got}; it needs {n} rows (one per state) "
                       "and one column per unknown input")
    for key in ("lag_s", "rate_limit_deg_s", "limit_deg"):
        v = raw["actuators"][key]
        if v is not None and check_numbers(origin, f"actuators.{key}", v) != (k,):
            raise bad_value(origin, f"actuators.{key}", f"needs one value per channel ({', '.join(inputs)})",
                       v)
    residuals = {f"sensor:{o}" for o in outputs} | {f"actuator:{u}" for u in inputs}
    for name in raw["evaluation"]["thresholds"] or {}:
        if name not in residuals | {"sensor", "actuator"}:
            raise bad_value(origin, f"evaluation.thresholds.{name}", "is neither a bank ('sensor', "
                       f"'actuator') nor a residual ({', '.join(sorted(residuals))})")


def _check_thresholds_file(raw: dict[str, Any], origin: str, folder: str | None) -> None:
    path = _thresholds_path(raw, origin, folder)
    if path is not None and path.exists() and not path.is_file():
        raise bad_value(origin, "evaluation.thresholds_file", f"names {path}, which is not a file (a "
                   "folder?); name a thresholds JSON file", raw["evaluation"]["thresholds_file"])


def check_flyable(scenario: Scenario, where: str | None = None) -> None:
    """What a valid scenario still needs from outside to be designed and flown: its
    thresholds file must exist (``ftfc calibrate`` makes it). Checked before anything is
    designed or flown; a scenario that only describes (``ftfc calibrate`` itself) skips it.

    Raises
    ------
    ScenarioError
        Naming the file, the key and the command that makes the file.
    """
    sch = scenario.raw["schedule"]
    if sch["enabled"] and sch["altitudes_ft"] is not None and sch["kcas"] is not None:
        # a scheduled design: every node's thresholds file (not the flight condition's)
        left = {tuple(float(x) for x in n) for n in (sch["leave_out"] or [])}
        for h in sch["altitudes_ft"]:
            for v in sch["kcas"]:
                if (float(h), float(v)) in left:
                    continue
                raw = dict(scenario.raw, flight=dict(scenario.raw["flight"], altitude_ft=h, kcas=v))
                node = _thresholds_path(raw, scenario.path, scenario.thresholds_dir)
                if node is not None and not node.is_file():
                    at = "" if not where else f"{where}: "
                    raise ScenarioError(
                        f"{at}{scenario.path}: evaluation.thresholds_file: {node} (schedule node "
                        f"{h:.0f} ft / {v:.0f} KCAS) does not exist; make it with `ftfc calibrate "
                        f"{scenario.path} --runs N --set flight.altitude_ft={h:g} --set "
                        f"flight.kcas={v:g}`, or name the node in schedule.leave_out")
        return
    path = scenario.thresholds_path()
    if path is not None and not path.is_file():
        at = "" if not where else f"{where}: "
        if design_given(scenario.raw):
            d = design_condition(scenario.raw)
            raise ScenarioError(f"{at}{scenario.path}: evaluation.thresholds_file: {path} (of the "
                                f"design condition, {d['altitude_ft']:.0f} ft / {d['kcas']:.0f} "
                                "KCAS) does not exist; calibrate there, on a scenario without "
                                "[design]: `ftfc calibrate SCENARIO --runs N --set "
                                f"flight.altitude_ft={d['altitude_ft']:g} --set "
                                f"flight.kcas={d['kcas']:g}`")
        raise ScenarioError(f"{at}{scenario.path}: evaluation.thresholds_file: {path} does not "
                            f"exist; make it with `ftfc calibrate {scenario.path} --runs N` (at "
                            "this flight condition: add --set flight.altitude_ft=H --set "
                            "flight.kcas=V)")


def scenario_record_width(raw: Mapping[str, Any]) -> int:
    """Values a run of this scenario records per iteration (:func:`ftfc.experiment.limits.record_width`)."""
    states, inputs, outputs = model_names(raw)
    return record_width(len(states), len(outputs), len(inputs),
                        len(inputs) * raw["actuators"]["per_channel"],
                        max(1, len(name_list(raw["controller"]["track"]))))


def _check_size(raw: dict[str, Any], origin: str) -> None:
    """Refuse a run whose record could not fit in memory (``ftfc.experiment.limits``)."""
    width = scenario_record_width(raw)
    faulty = bool(raw["faults"])
    # the run, its fault-free twin and (ftfc run, both modes) the same fault not accommodated
    flights = 1 + faulty + (faulty and raw["accommodation"]["enabled"])
    sim = raw["simulation"]
    check_fits(run_bytes(sim["iterations"], width, flights), origin,
               f"simulation.iterations = {sim['iterations']} ({sim['duration_s']:.4g} s): a run "
               f"records {width} values per iteration for {flights} flight(s) and",
               "fly fewer iterations (a shorter simulation.duration_s)")


def name_list(value: str | list[str] | None) -> list[str]:
    """A name or a list of names (a ``track`` key) as a list."""
    return [] if value is None else [value] if isinstance(value, str) else list(value)
