"""Scenario files: declarative TOML, validated, with units at the edges.

A scenario says what to fly (the paper's model, given matrices, or the JSBSim B747 at a flight
condition), how (mode ``"linear"`` or ``"jsbsim"``, sample time, duration, seed), the design
(controller, observer poles, unknown inputs), the evaluation (thresholds, persistence, filter),
the accommodation, the sensors, the manoeuvre and the faults. Angles in files are in degrees
where a key says so (``..._deg``, ``..._deg_s``) and in rad otherwise; inside they are rad.

Every unknown key and every bad value is a :class:`ScenarioError` naming the file and the key.
See ``scenarios/*.toml`` for annotated examples and the README for the full list of keys.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FAULT_TARGETS, FaultSpec
from ftfc.core.manoeuvres import LongitudinalProfile, Manoeuvre, plan_profile

__all__ = ["Scenario", "load_scenario", "parse_scenario", "read_toml", "strip_absent", "reference_profile",
           "excitation_profile", "noise_std", "tracked_outputs", "manoeuvres",
           "longitudinal_profile", "air_data_noise", "AIR_DATA_SENSORS", "SCHEMA"]

DEG = math.pi / 180.0
#: The air-data sensors and the units of their readings and faults (``[sensors] air_data_noise``
#: keys are ``<sensor>_<unit>``).
AIR_DATA_SENSORS = {"altitude": "ft", "kcas": "kt", "mach": "-"}
AIR_DATA_NOISE_KEYS = ("altitude_ft", "kcas_kt", "mach")

# The schema: section -> key -> (type, default). A default of REQUIRED must be given; None means
# optional (absent). Types: float, int, str, bool, list (of numbers), dict, "table-list",
# "names" (a string or a list of strings).
REQUIRED = object()
SCHEMA: dict[str, dict[str, tuple[Any, Any]]] = {
    "": {
        "name": (str, REQUIRED), "description": (str, ""), "mode": (str, "linear"),
        "base": (str, None),
    },
    "model": {
        "source": (str, "paper"), "A": (list, None), "B": (list, None), "C": (list, None),
        "state_names": (list, None), "input_names": (list, None), "output_names": (list, None),
        "state_units": (list, None), "input_units": (list, None), "yaw_damper": (bool, False),
    },
    "flight": {"altitude_ft": (float, 20000.0), "kcas": (float, 300.0), "gamma_deg": (float, 0.0)},
    "simulation": {
        "dt_s": (float, None), "iterations": (int, None), "duration_s": (float, None),
        "seed": (int, 0), "rate_divisor": (int, 1),
        "max_bank_deg": (float, 75.0), "max_altitude_loss_ft": (float, 3000.0),
    },
    "controller": {
        "gain": (str, "lqr"), "K": (list, None), "Q": (list, None), "R": (list, None),
        "u0": (list, None), "track": ("names", None), "held_zero": (list, None),
        "reference_tau_s": (float, 0.0),
    },
    "observers": {"poles": (list, [-10.0]), "unknown_input": (str, "none"), "E": (list, None)},
    "evaluation": {
        "thresholds": (dict, None), "thresholds_file": (str, None), "persistence": (int, 1),
        "filter_tau_s": (float, 0.0), "isolation_persistence": (int, 1),
        "isolation_rule": (str, "bankwise"), "isolation_window_s": (float, 0.0),
    },
    "accommodation": {
        "enabled": (bool, True), "settle_s": (float, 0.5), "monitor_tau_s": (float, 0.2),
        "monitor_threshold_deg": (float, 0.2), "sensor_monitor_sigma": (float, 0.0),
        "air_data_monitor_sigma": (float, 0.0),
    },
    "actuators": {
        "per_channel": (int, 2), "lag_s": (list, None), "rate_limit_deg_s": (list, None),
        "limit_deg": (list, None),
    },
    "sensors": {"noise_std": (dict, None), "noise_std_deg": (dict, None),
                "air_data_noise": (dict, None)},
    # a scheduled design: a grid of point designs over pressure altitude x KCAS, interpolated
    # on the air data in use every `every_s` (ftfc.ftc.schedule)
    "schedule": {"altitudes_ft": (list, None), "kcas": (list, None), "every_s": (float, 0.1),
                 "leave_out": (list, None)},
    "turbulence": {"kind": (str, "none"), "severity": (int, 3), "windspeed_20ft_kt": (float, 15.0)},
    "reference": {"kind": (str, REQUIRED), "start_s": (float, 0.0), "amplitude_deg": (float, REQUIRED),
                  "width_s": (float, 5.0), "variable": (str, None)},
    "excitation": {"channel": (str, REQUIRED), "kind": (str, REQUIRED), "start_s": (float, 0.0),
                   "amplitude_deg": (float, REQUIRED), "width_s": (float, 1.0)},
    # a change of the longitudinal reference (ftfc.core.manoeuvres): kind "altitude" takes
    # target_ft and rate_ft_min, kind "airspeed" target_kcas and rate_kt_s
    "manoeuvre": {"kind": (str, REQUIRED), "start_s": (float, REQUIRED), "target_ft": (float, None),
                  "rate_ft_min": (float, None), "target_kcas": (float, None),
                  "rate_kt_s": (float, None), "transition_s": (float, 10.0)},
    "faults": {
        "target": (str, REQUIRED), "component": (str, REQUIRED), "kind": (str, REQUIRED),
        "onset_s": (float, None), "onset_step": (int, None), "magnitude": (float, 0.0),
        "magnitude_deg": (float, None), "segment": (int, 1), "note": (str, ""),
    },
}
TABLE_LISTS = ("reference", "excitation", "manoeuvre", "faults")
MODES = ("linear", "jsbsim")
SOURCES = ("paper", "matrices", "jsbsim")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario.

    ``raw`` holds every section with its defaults filled in (the form stored with results and
    hashed); the typed views below are derived from it.
    """

    path: str
    raw: Mapping[str, Any]
    faults: tuple[FaultSpec, ...] = field(default_factory=tuple)
    given: Mapping[str, Any] = field(default_factory=dict, repr=False, compare=False)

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
        """The thresholds file, relative to the scenario file, placeholders filled in.

        ``evaluation.thresholds_file`` may name the flight condition, e.g.
        ``"thresholds/b747_{altitude_ft:.0f}_{kcas:.0f}.json"``, so that one base scenario (and
        a campaign over the envelope) uses thresholds calibrated at each condition.
        """
        name = self.raw["evaluation"]["thresholds_file"]
        if name is None:
            return None
        try:
            name = name.format(**self.raw["flight"])
        except (KeyError, ValueError, IndexError) as exc:
            raise ScenarioError(f"{self.path}: evaluation.thresholds_file {name!r}: bad placeholder "
                                f"({exc}); use {{altitude_ft}}, {{kcas}} or {{gamma_deg}}") from None
        p = Path(name)
        return p if p.is_absolute() else Path(self.path).parent / p

    def digest(self) -> str:
        """SHA-256 of the canonical JSON of ``raw`` (first 16 hex digits)."""
        text = json.dumps(self.raw, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def with_overrides(self, overrides: Mapping[str, Any]) -> Scenario:
        """A new scenario with dotted keys replaced (``"flight.kcas"``, ``"faults.0.magnitude"``).

        A value of None removes the key (back to its default). The result is validated like a
        file; a bad key or value names the origin.
        """
        data = copy.deepcopy(dict(self.given) or strip_absent(self.raw))
        for dotted, value in overrides.items():
            _set_dotted(data, dotted, value, self.path)
        return parse_scenario(data, self.path)

    def with_seed(self, seed: int) -> Scenario:
        """The same scenario with another seed."""
        return self.with_overrides({"simulation.seed": int(seed)})

    def without_faults(self) -> Scenario:
        """The fault-free twin (same seed, noise, turbulence and manoeuvre)."""
        data = copy.deepcopy(dict(self.given) or strip_absent(self.raw))
        data["faults"] = []
        return parse_scenario(data, self.path)

    def in_mode(self, mode: str) -> Scenario:
        """The same scenario in another mode (the linear twin of a JSBSim run).

        The linear twin keeps the JSBSim run's sample time (rate_divisor / 120 s); a JSBSim
        version drops a linear ``dt_s`` (JSBSim's rate sets it).
        """
        if mode == "linear":
            return self.with_overrides({"mode": mode, "simulation.dt_s": self.dt_s})
        return self.with_overrides({"mode": mode, "simulation.dt_s": None})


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
    parts = dotted.split(".")
    cur: Any = data
    for i, part in enumerate(parts[:-1]):
        if isinstance(cur, list):
            try:
                cur = cur[int(part)]
            except (ValueError, IndexError):
                raise ScenarioError(f"{origin}: override {dotted!r}: no item {part}") from None
        else:
            cur = cur.setdefault(part, {} if not parts[i + 1].isdigit() else [])
    last = parts[-1]
    if value is None and isinstance(cur, dict):
        cur.pop(last, None)  # None removes an optional key (back to its default)
        return
    if isinstance(cur, list):
        try:
            cur[int(last)] = value
        except (ValueError, IndexError):
            raise ScenarioError(f"{origin}: override {dotted!r}: no item {last}") from None
    else:
        cur[last] = value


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
    data = _with_base(data, path, [path.resolve()])
    return parse_scenario(data, str(path))


def read_toml(path: Path, kind: str) -> tuple[bytes, dict[str, Any]]:
    """The bytes and the parsed contents of a TOML file; one-line :class:`ScenarioError` otherwise.

    ``kind`` names the file in the messages (``"scenario"``, ``"campaign"``).
    """
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such {kind} file") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the {kind} file ({exc.strerror})") from None
    try:
        return raw, tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: not valid TOML ({exc})") from None


def _with_base(data: dict[str, Any], path: Path, chain: list[Path]) -> dict[str, Any]:
    """Merge the file named by ``base`` (relative to this file) under ``data``.

    Sections merge key by key; lists of tables (``[[faults]]``, ``[[reference]]``) given in the
    file replace the base's. The ``base`` key itself is kept for the record.
    """
    if "base" not in data:
        return data
    base_name = data["base"]
    if not isinstance(base_name, str):
        raise ScenarioError(f"{path}: base = {base_name!r} must be a file name")
    base_path = (path.parent / base_name).resolve()
    if base_path in chain:
        raise ScenarioError(f"{path}: base {base_name!r} includes itself")
    try:
        base = tomllib.loads(base_path.read_text())
    except FileNotFoundError:
        raise ScenarioError(f"{path}: base {base_name!r} does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{base_path}: not valid TOML ({exc})") from None
    base = _with_base(base, base_path, chain + [base_path])
    base.pop("base", None)
    merged = copy.deepcopy(base)
    for key, value in data.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    return merged


def _typed(origin: str, key: str, value: Any, typ: Any) -> Any:
    where = f"{origin}: {key}"
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where} = {value!r} must be a number")
        if not math.isfinite(value):
            raise ScenarioError(f"{where} = {value!r} must be finite")
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ScenarioError(f"{where} = {value!r} must be a whole number")
        return int(value)
    if typ is bool:
        if not isinstance(value, bool):
            raise ScenarioError(f"{where} = {value!r} must be true or false")
        return value
    if typ is str:
        if not isinstance(value, str):
            raise ScenarioError(f"{where} = {value!r} must be a string")
        return value
    if typ is list:
        if not isinstance(value, list):
            raise ScenarioError(f"{where} must be a list, got {value!r}")
        return value
    if typ is dict:
        if not isinstance(value, dict):
            raise ScenarioError(f"{where} must be a table, got {value!r}")
        return value
    if typ == "names":
        items = [value] if isinstance(value, str) else value
        if (not isinstance(items, list) or not items
                or not all(isinstance(v, str) and v for v in items)):
            raise ScenarioError(f"{where} = {value!r} must be a name or a list of names "
                                "(e.g. \"phi\" or [\"phi\", \"beta\"])")
        if len(set(items)) != len(items):
            raise ScenarioError(f"{where} = {value!r} names a variable twice")
        return value
    raise AssertionError(typ)


def _section(origin: str, name: str, given: Any) -> dict[str, Any]:
    schema = SCHEMA[name]
    label = f"[{name}]" if name else "top level"
    if not isinstance(given, dict):
        raise ScenarioError(f"{origin}: {label} must be a table")
    unknown = sorted(set(given) - set(schema))
    if unknown:
        raise ScenarioError(
            f"{origin}: {label} has unknown key {unknown[0]!r}; known keys: {', '.join(sorted(schema))}")
    out: dict[str, Any] = {}
    for key, (typ, default) in schema.items():
        dotted = f"{name}.{key}" if name else key
        if key in given:
            out[key] = _typed(origin, dotted, given[key], typ)
        elif default is REQUIRED:
            raise ScenarioError(f"{origin}: {label} needs key {key!r}")
        else:
            out[key] = copy.deepcopy(default)
    return out


def parse_scenario(data: Mapping[str, Any], origin: str = "<scenario>") -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML); see :func:`load_scenario`."""
    given = copy.deepcopy(dict(data))
    data = dict(data)
    top_schema = SCHEMA[""]
    sections = [s for s in SCHEMA if s]
    unknown = sorted(set(data) - set(top_schema) - set(sections))
    if unknown:
        raise ScenarioError(
            f"{origin}: unknown key or section {unknown[0]!r}; known: "
            f"{', '.join(sorted(set(top_schema) | set(sections)))}")
    raw: dict[str, Any] = _section(origin, "", {k: v for k, v in data.items() if k in top_schema})
    for s in sections:
        if s in TABLE_LISTS:
            items = data.get(s, [])
            if isinstance(items, dict):
                items = [items]
            if not isinstance(items, list):
                raise ScenarioError(f"{origin}: {s} must be a list of tables ([[{s}]])")
            raw[s] = [_section(f"{origin}: {s}[{i + 1}]", s, it) for i, it in enumerate(items)]
        else:
            raw[s] = _section(origin, s, data.get(s, {}))
    _check(raw, origin)
    faults = tuple(_fault(raw, f, f"{origin}: faults[{i + 1}]") for i, f in enumerate(raw["faults"]))
    return Scenario(origin, raw, faults, given)


def _check(raw: dict[str, Any], origin: str) -> None:
    if raw["mode"] not in MODES:
        raise ScenarioError(f"{origin}: mode = {raw['mode']!r}; use one of {MODES}")
    model = raw["model"]
    if model["source"] not in SOURCES:
        raise ScenarioError(f"{origin}: model.source = {model['source']!r}; use one of {SOURCES}")
    if raw["mode"] == "jsbsim" and model["source"] != "jsbsim":
        raise ScenarioError(f"{origin}: mode = 'jsbsim' needs model.source = 'jsbsim' (the design "
                            "model is the B747 linearised at the flight condition)")
    if model["source"] == "matrices" and (model["A"] is None or model["B"] is None):
        raise ScenarioError(f"{origin}: model.source = 'matrices' needs model.A and model.B")
    sim = raw["simulation"]
    if sim["dt_s"] is None:
        sim["dt_s"] = 1.0 / 120.0 * sim["rate_divisor"] if raw["mode"] == "jsbsim" else 0.01
    if not sim["dt_s"] > 0:
        raise ScenarioError(f"{origin}: simulation.dt_s = {sim['dt_s']} must be positive")
    if sim["rate_divisor"] < 1:
        raise ScenarioError(f"{origin}: simulation.rate_divisor must be a whole number >= 1")
    if raw["mode"] == "jsbsim":
        want = sim["rate_divisor"] / 120.0
        if abs(sim["dt_s"] - want) > 1e-12:
            raise ScenarioError(
                f"{origin}: simulation.dt_s = {sim['dt_s']} but JSBSim runs at 120 Hz; leave dt_s "
                f"out and set rate_divisor (dt_s = rate_divisor / 120 s = {want:.6g} s)")
    if sim["iterations"] is None and sim["duration_s"] is None:
        raise ScenarioError(f"{origin}: [simulation] needs iterations or duration_s")
    if sim["iterations"] is not None and sim["duration_s"] is not None:
        if abs(sim["iterations"] * sim["dt_s"] - sim["duration_s"]) > 1e-9:
            raise ScenarioError(f"{origin}: simulation.iterations and duration_s disagree; give one")
    if sim["iterations"] is None:
        sim["iterations"] = int(round(sim["duration_s"] / sim["dt_s"]))
    sim["duration_s"] = sim["iterations"] * sim["dt_s"]
    if sim["iterations"] < 1:
        raise ScenarioError(f"{origin}: simulation.iterations must be >= 1")
    if sim["seed"] < 0:
        raise ScenarioError(f"{origin}: simulation.seed must be >= 0")
    ctrl = raw["controller"]
    if ctrl["gain"] not in ("paper", "lqr", "given"):
        raise ScenarioError(f"{origin}: controller.gain = {ctrl['gain']!r}; use 'paper', 'lqr' or 'given'")
    if ctrl["gain"] == "given" and ctrl["K"] is None:
        raise ScenarioError(f"{origin}: controller.gain = 'given' needs controller.K")
    if ctrl["gain"] == "paper" and model["source"] != "paper":
        raise ScenarioError(f"{origin}: controller.gain = 'paper' (eq. 31) only fits model.source = 'paper'")
    ev = raw["evaluation"]
    if ev["thresholds"] is None and ev["thresholds_file"] is None:
        raise ScenarioError(f"{origin}: [evaluation] needs thresholds or thresholds_file")
    if ev["thresholds"] is not None:
        for k, v in ev["thresholds"].items():
            _typed(origin, f"evaluation.thresholds.{k}", v, float)
            if v <= 0:
                raise ScenarioError(f"{origin}: evaluation.thresholds.{k} = {v} must be positive")
    if ev["isolation_rule"] not in ("bankwise", "strict", "directional"):
        raise ScenarioError(f"{origin}: evaluation.isolation_rule must be 'bankwise', 'strict' "
                            "or 'directional'")
    if ev["isolation_rule"] == "directional" and ev["isolation_window_s"] <= 0:
        raise ScenarioError(f"{origin}: evaluation.isolation_rule = 'directional' needs "
                            "isolation_window_s > 0 (it decides over a window)")
    for key in ("persistence", "isolation_persistence"):
        if ev[key] < 1:
            raise ScenarioError(f"{origin}: evaluation.{key} = {ev[key]} must be >= 1")
    if ev["filter_tau_s"] < 0:
        raise ScenarioError(f"{origin}: evaluation.filter_tau_s must be >= 0 (0 = off)")
    obs = raw["observers"]
    if obs["unknown_input"] not in ("none", "gust", "matrix"):
        raise ScenarioError(f"{origin}: observers.unknown_input must be 'none', 'gust' or 'matrix'")
    if obs["unknown_input"] == "matrix" and obs["E"] is None:
        raise ScenarioError(f"{origin}: observers.unknown_input = 'matrix' needs observers.E")
    for p in obs["poles"]:
        _typed(origin, "observers.poles[]", p, float)
    if raw["actuators"]["per_channel"] < 1:
        raise ScenarioError(f"{origin}: actuators.per_channel must be >= 1")
    turb = raw["turbulence"]
    if turb["kind"] not in ("none", "milspec", "tustin"):
        raise ScenarioError(f"{origin}: turbulence.kind must be 'none', 'milspec' or 'tustin'")
    for i, ref in enumerate(raw["reference"]):
        if ref["kind"] not in ("step", "doublet", "pulse"):
            raise ScenarioError(f"{origin}: reference[{i + 1}].kind must be 'step', 'doublet' or 'pulse'")
        if ref["width_s"] <= 0:
            raise ScenarioError(f"{origin}: reference[{i + 1}].width_s must be positive")
    if ev["isolation_window_s"] < 0:
        raise ScenarioError(f"{origin}: evaluation.isolation_window_s must be >= 0 (0 = the paper's)")
    for i, ex in enumerate(raw["excitation"]):
        if ex["kind"] not in ("step", "doublet", "pulse"):
            raise ScenarioError(f"{origin}: excitation[{i + 1}].kind must be 'step', 'doublet' or 'pulse'")
        if ex["width_s"] <= 0:
            raise ScenarioError(f"{origin}: excitation[{i + 1}].width_s must be positive")
    if ctrl["reference_tau_s"] < 0:
        raise ScenarioError(f"{origin}: controller.reference_tau_s must be >= 0 (0 = no filter)")
    if raw["reference"] and ctrl["track"] is None:
        raise ScenarioError(f"{origin}: a [[reference]] profile needs controller.track (e.g. 'phi')")
    tracked = _names(ctrl["track"])
    for i, ref in enumerate(raw["reference"]):
        if ref["variable"] is None:
            if len(tracked) > 1:
                raise ScenarioError(f"{origin}: reference[{i + 1}].variable: give which tracked "
                                    f"output this profile commands, one of {tracked}")
            ref["variable"] = tracked[0]
        elif ref["variable"] not in tracked:
            raise ScenarioError(f"{origin}: reference[{i + 1}].variable = {ref['variable']!r} is "
                                f"not tracked; controller.track is {tracked}")
    if raw["sensors"]["noise_std"] is not None and raw["sensors"]["noise_std_deg"] is not None:
        raise ScenarioError(f"{origin}: give sensors.noise_std (rad) or noise_std_deg, not both")
    _manoeuvres(raw, origin)


#: Keys of each manoeuvre kind: (target, rate, factor from the file's rate unit to per second).
_MANOEUVRE_KEYS = {"altitude": ("target_ft", "rate_ft_min", 1.0 / 60.0),
                   "airspeed": ("target_kcas", "rate_kt_s", 1.0)}


def _manoeuvres(raw: Mapping[str, Any], origin: str) -> tuple[Manoeuvre, ...]:
    """The ``[[manoeuvre]]`` tables as :class:`Manoeuvre`, planned from the trim (which checks
    their order); a one-line :class:`ScenarioError` naming the table and the key otherwise."""
    out = []
    duration = raw["simulation"]["duration_s"]
    for i, m in enumerate(raw["manoeuvre"], start=1):
        where = f"{origin}: manoeuvre[{i}]"
        keys = _MANOEUVRE_KEYS.get(m["kind"])
        if keys is None:
            raise ScenarioError(f"{where}.kind = {m['kind']!r}; use one of {sorted(_MANOEUVRE_KEYS)}")
        target, rate, per_s = keys
        for other, (t2, r2, _) in _MANOEUVRE_KEYS.items():
            if other != m["kind"]:
                for key in (t2, r2):
                    if m[key] is not None:
                        raise ScenarioError(f"{where}.{key} belongs to kind = {other!r}; a "
                                            f"{m['kind']} manoeuvre takes {target} and {rate}")
        for key in (target, rate):
            if m[key] is None:
                raise ScenarioError(f"{where} (kind = {m['kind']!r}) needs {key}")
        if m["start_s"] >= duration:
            raise ScenarioError(f"{where}.start_s = {m['start_s']:g} is not before the end of the "
                                f"run ({duration:g} s)")
        if m["kind"] == "altitude" and raw["flight"]["gamma_deg"] != 0.0:
            raise ScenarioError(f"{where}: an altitude manoeuvre starts from level trimmed flight; "
                                "set flight.gamma_deg = 0 (the manoeuvre gives the climb or descent)")
        try:
            out.append(Manoeuvre(m["kind"], m["start_s"], m[target], m[rate] * per_s,
                                 m["transition_s"]))
        except ScenarioError as exc:
            raise ScenarioError(f"{where}.{exc}") from None
    try:
        plan_profile(out, raw["flight"]["altitude_ft"], raw["flight"]["kcas"])
    except ScenarioError as exc:
        raise ScenarioError(f"{origin}: {exc}") from None
    return tuple(out)


def manoeuvres(scenario: Scenario) -> tuple[Manoeuvre, ...]:
    """The scenario's ``[[manoeuvre]]`` tables as :class:`ftfc.core.manoeuvres.Manoeuvre`, in
    file order (rates per second: ft/s, kt/s)."""
    return _manoeuvres(scenario.raw, scenario.path)


def longitudinal_profile(scenario: Scenario) -> LongitudinalProfile:
    """The altitude and airspeed references the JSBSim plant's hold follows, from the trim at
    ``[flight]`` through the manoeuvres (without any, the trim point held)."""
    f = scenario.raw["flight"]
    return plan_profile(manoeuvres(scenario), f["altitude_ft"], f["kcas"])


def _fault(raw: dict[str, Any], f: dict[str, Any], where: str) -> FaultSpec:
    dt = raw["simulation"]["dt_s"]
    if (f["onset_s"] is None) == (f["onset_step"] is None):
        raise ScenarioError(f"{where}: give exactly one of onset_s and onset_step")
    onset = f["onset_s"] if f["onset_s"] is not None else f["onset_step"] * dt
    if onset >= raw["simulation"]["duration_s"]:
        raise ScenarioError(f"{where}: onset {onset} s is not before the end of the run "
                            f"({raw['simulation']['duration_s']} s)")
    if f["target"] not in FAULT_TARGETS:
        raise ScenarioError(f"{where}: target = {f['target']!r}; use one of {list(FAULT_TARGETS)}")
    kinds = FAULT_TARGETS[f["target"]]
    if f["kind"] not in kinds:
        raise ScenarioError(f"{where}: {f['target']} fault kind {f['kind']!r}; use one of {kinds}")
    if f["target"] == "engine":
        _check_engine_fault(raw, f, where)
    mag = f["magnitude"]
    if f["magnitude_deg"] is not None:
        if f["target"] == "sensor" and f["component"] in AIR_DATA_SENSORS:
            raise ScenarioError(f"{where}: an air-data sensor's magnitude is in its own unit "
                                f"({AIR_DATA_SENSORS[f['component']]}); use magnitude")
        if f["kind"] == "loe":
            raise ScenarioError(f"{where}: a loss of effectiveness is a fraction; use magnitude")
        mag = f["magnitude_deg"] * DEG
    if f["segment"] < 1:
        raise ScenarioError(f"{where}: segment is counted from 1")
    try:
        return FaultSpec(f["target"], f["component"], f["kind"], float(onset), float(mag),
                         f["segment"] - 1)
    except ScenarioError as exc:
        raise ScenarioError(f"{where}: {exc}") from None


def _check_engine_fault(raw: Mapping[str, Any], f: Mapping[str, Any], where: str) -> None:
    if raw["mode"] != "jsbsim":
        raise ScenarioError(f"{where}: an engine fault needs mode = 'jsbsim' (the linear model has "
                            "no engines)")
    if f["segment"] != 1 or f["magnitude"] != 0.0 or f["magnitude_deg"] is not None:
        raise ScenarioError(f"{where}: an engine fault takes no segment or magnitude (kind 'out' "
                            "loses the thrust, 'stuck' holds the throttle at onset)")
    from ftfc.plant.jsbsim.aircraft import stock_engine_count

    n = stock_engine_count()
    c = f["component"]
    if c not in {f"engine_{k}" for k in range(1, n + 1)}:
        raise ScenarioError(f"{where}: component = {c!r}; the B747 has engine_1 .. engine_{n} "
                            "(from the left wing tip: 1 and 4 outboard)")
    if f["onset_s"] is not None and f["onset_s"] <= 0 or f["onset_step"] is not None \
            and f["onset_step"] < 1:
        raise ScenarioError(f"{where}: an engine fault needs an onset after the start (JSBSim "
                            "undoes a cut-off made before the first step after the trim)")


def _shape(t: np.ndarray, kind: str, t0: float, w: float, a: float) -> np.ndarray:
    if kind == "step":
        return np.where(t >= t0, a, 0.0)
    if kind == "pulse":
        return np.where((t >= t0) & (t < t0 + w), a, 0.0)
    return (np.where((t >= t0) & (t < t0 + w), a, 0.0)
            - np.where((t >= t0 + w) & (t < t0 + 2 * w), a, 0.0))


def excitation_profile(scenario: Scenario, input_names: Sequence[str]) -> np.ndarray | None:
    """Open-loop test inputs added to the channel commands (n_steps, m) [rad], or None.

    A ``[[excitation]]`` is a pilot's (or a flight-test engineer's) input on one channel on top
    of the controller's command, e.g. a rudder doublet: it is part of the known command, so the
    observers see it as they see the controller's.
    """
    exc = scenario.raw["excitation"]
    if not exc:
        return None
    t = np.arange(scenario.n_steps) * scenario.dt_s
    out = np.zeros((t.size, len(input_names)))
    for i, e in enumerate(exc):
        if e["channel"] not in input_names:
            raise ScenarioError(f"{scenario.path}: excitation[{i + 1}].channel {e['channel']!r} is "
                                f"not an input; inputs are {list(input_names)}")
        out[:, list(input_names).index(e["channel"])] += _shape(
            t, e["kind"], e["start_s"], e["width_s"], e["amplitude_deg"] * DEG)
    return out


def _names(value: str | list[str] | None) -> list[str]:
    return [] if value is None else [value] if isinstance(value, str) else list(value)


def tracked_outputs(scenario: Scenario) -> tuple[str, ...]:
    """The outputs the controller tracks (``controller.track``), in the order of the reference
    columns of :func:`reference_profile`; empty when nothing is tracked."""
    return tuple(_names(scenario.raw["controller"]["track"]))


def reference_profile(scenario: Scenario) -> np.ndarray | None:
    """The references at every iteration (n_steps, q) [rad], one column per tracked output
    (:func:`tracked_outputs`), or None without a ``[[reference]]``.

    ``step``: amplitude from ``start_s`` on; ``pulse``: amplitude for ``width_s``; ``doublet``:
    +amplitude for ``width_s`` then -amplitude for ``width_s``. Segments of one ``variable``
    add up (a tracked output without any is held at 0). With ``controller.reference_tau_s > 0``
    each column passes a first-order command filter (exact for the held samples), as a pilot or
    an autopilot would shape a bank command.
    """
    refs = scenario.raw["reference"]
    if not refs:
        return None
    tracked = tracked_outputs(scenario)
    t = np.arange(scenario.n_steps) * scenario.dt_s
    out = np.zeros((t.size, len(tracked)))
    for r in refs:
        out[:, tracked.index(r["variable"])] += _shape(t, r["kind"], r["start_s"], r["width_s"],
                                                       r["amplitude_deg"] * DEG)
    tau = scenario.raw["controller"]["reference_tau_s"]
    if tau > 0:
        alpha = 1.0 - math.exp(-scenario.dt_s / tau)
        for j in range(out.shape[1]):
            vals = out[:, j].tolist()  # Python floats: a plain loop over them is quick enough
            acc = 0.0
            for i, v in enumerate(vals):
                acc += alpha * (v - acc)
                vals[i] = acc
            out[:, j] = vals
    return out


def noise_std(scenario: Scenario, output_names: Sequence[str]) -> np.ndarray | None:
    """Sensor noise standard deviation per output [rad or rad/s], None when noise-free."""
    s = scenario.raw["sensors"]
    table, scale = (s["noise_std"], 1.0) if s["noise_std"] is not None else (s["noise_std_deg"], DEG)
    if table is None:
        return None
    unknown = set(table) - set(output_names)
    if unknown:
        raise ScenarioError(f"{scenario.path}: sensors noise for unknown output(s) {sorted(unknown)}; "
                            f"outputs are {list(output_names)}")
    out = np.zeros(len(output_names))
    for i, n in enumerate(output_names):
        v = _typed(scenario.path, f"sensors.noise_std.{n}", table.get(n, 0.0), float)
        if v < 0:
            raise ScenarioError(f"{scenario.path}: sensors.noise_std.{n} must be >= 0")
        out[i] = v * scale
    return out


def air_data_noise(scenario: Scenario) -> np.ndarray | None:
    """``[sensors] air_data_noise``: the air-data sensors' noise standard deviations
    [ft, kt, -] (altitude, KCAS, Mach), None when noise-free."""
    table = scenario.raw["sensors"]["air_data_noise"]
    if table is None:
        return None
    unknown = set(table) - set(AIR_DATA_NOISE_KEYS)
    if unknown:
        raise ScenarioError(f"{scenario.path}: sensors.air_data_noise: unknown key(s) "
                            f"{sorted(unknown)}; use {list(AIR_DATA_NOISE_KEYS)}")
    out = np.zeros(3)
    for i, k in enumerate(AIR_DATA_NOISE_KEYS):
        v = _typed(scenario.path, f"sensors.air_data_noise.{k}", table.get(k, 0.0), float)
        if not (math.isfinite(v) and v >= 0):
            raise ScenarioError(f"{scenario.path}: sensors.air_data_noise.{k} = {v} must be >= 0")
        out[i] = v
    return out
