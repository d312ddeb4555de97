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
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FAULT_TARGETS, FaultSpec
from ftfc.core.manoeuvres import Manoeuvre, plan_profile
from ftfc.core.models import LATERAL_INPUTS, LATERAL_STATE_UNITS, LATERAL_STATES
from ftfc.experiment.limits import check_fits, record_width, run_bytes

__all__ = ["Scenario", "load_scenario", "parse_scenario", "read_toml", "strip_absent",
           "parse_manoeuvres", "typed", "name_list", "AIR_DATA_SENSORS", "check_flyable", "model_names", "output_units", "magnitude_unit",
           "scenario_record_width", "SCHEMA", "design_given", "design_condition",
           "Bound", "OneOf", "NAMES", "MATRIX", "FILE_NAME", "REQUIRED"]

DEG = math.pi / 180.0
#: The air-data sensors and the units of their readings and faults (``[sensors] air_data_noise``
#: keys are ``<sensor>_<unit>``).
AIR_DATA_SENSORS = {"altitude": "ft", "kcas": "kt", "mach": "-"}
AIR_DATA_NOISE_KEYS = ("altitude_ft", "kcas_kt", "mach")
#: Largest air-data fault magnitude accepted, in the sensor's unit (ft, kt, -) or per second
#: for a drift: beyond any physical air-data error, and below it nothing overflows.
MAX_AIR_DATA_MAGNITUDE = {"altitude": 20000.0, "kcas": 300.0, "mach": 1.0}

# The schema: section -> key -> (type, default[, check]). A default of REQUIRED must be given;
# None means optional (absent). Types: float, int, str, bool, list (of numbers or names), dict,
# "names" (a string or a list of strings).
# The check (optional) is what the value must also be: a Bound for numbers (every number of a
# list or table too), OneOf for a word, NAMES for a list of distinct names, a MATRIX of finite
# numbers, or FILE_NAME. A key added here with a check is validated, and its refusals name the
# file and the key, with no other change.
REQUIRED = object()


@dataclass(frozen=True)
class Bound:
    """A range a number (or every number of a list or table) must lie in."""

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    why: str = ""

    def holds(self, v: float) -> bool:
        """Whether ``v`` lies in the range."""
        if self.lo is not None and (v <= self.lo if self.lo_open else v < self.lo):
            return False
        return not (self.hi is not None and (v >= self.hi if self.hi_open else v > self.hi))

    def text(self) -> str:
        """``"> 0 and <= 1"``."""
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.lo_open else '>='} {self.lo:g}")
        if self.hi is not None:
            parts.append(f"{'<' if self.hi_open else '<='} {self.hi:g}")
        return " and ".join(parts)


@dataclass(frozen=True)
class OneOf:
    """A word from a fixed list."""

    values: tuple[str, ...]


NAMES = "names"        # a list of distinct non-empty strings
MATRIX = "matrix"      # a list of finite numbers, or a list of equally long lists of them
FILE_NAME = "file-name"  # a plain file name: no folder, no "..", no control character

POSITIVE = Bound(0.0, lo_open=True)
NON_NEGATIVE = Bound(0.0)
#: Largest fault magnitude accepted [rad, rad/s, rad/s^2]: ten radians is far beyond any
#: physical sensor or actuator error, and below it nothing overflows.
MAX_FAULT_MAGNITUDE = 10.0
#: JSBSim seeds the plant accepts (ftfc.plant.jsbsim.plant: JSBSim maps some seeds together).
MAX_JSBSIM_SEED = 2**31 - 3

SCHEMA: dict[str, dict[str, tuple[Any, ...]]] = {
    "": {
        "name": (str, REQUIRED, FILE_NAME), "description": (str, ""),
        "mode": (str, "linear", OneOf(("linear", "jsbsim"))), "base": (str, None),
    },
    "model": {
        "source": (str, "paper", OneOf(("paper", "matrices", "jsbsim"))),
        "A": (list, None, MATRIX), "B": (list, None, MATRIX), "C": (list, None, MATRIX),
        "state_names": (list, None, NAMES), "input_names": (list, None, NAMES),
        "output_names": (list, None, NAMES), "state_units": (list, None),
        "input_units": (list, None), "yaw_damper": (bool, False),
        # jsbsim: the observers take the engines' measured yaw moment as a known input
        "thrust_moment": (bool, True),
    },
    # the bounds of ftfc.plant.jsbsim.trim.FlightCondition (a test keeps them equal)
    "flight": {"altitude_ft": (float, 20000.0, Bound(1000.0, 45000.0)),
               "kcas": (float, 300.0, Bound(100.0, 500.0)),
               "gamma_deg": (float, 0.0, Bound(-10.0, 10.0))},
    # a point design made at another condition than the one flown (a design from elsewhere):
    # the LQR, both banks, signature and thresholds file of [design], the aircraft trimmed and
    # flown at [flight]; absent (None), the design is made at [flight]
    "design": {"altitude_ft": (float, None, Bound(1000.0, 45000.0)),
               "kcas": (float, None, Bound(100.0, 500.0)),
               "gamma_deg": (float, 0.0, Bound(-10.0, 10.0))},
    "simulation": {
        "dt_s": (float, None, Bound(0.0, 1.0, lo_open=True,
                                    why="the observers need several samples per time constant")),
        "iterations": (int, None, Bound(1.0)), "duration_s": (float, None, POSITIVE),
        "seed": (int, 0, Bound(0.0, 2.0**63 - 1)),
        "rate_divisor": (int, 1, Bound(1.0, 120.0, why="1 = 120 Hz, 120 = 1 Hz")),
        "max_bank_deg": (float, 75.0, Bound(0.0, 180.0, lo_open=True)),
        "max_altitude_loss_ft": (float, 3000.0, POSITIVE),
    },
    "controller": {
        "gain": (str, "lqr", OneOf(("paper", "lqr", "given"))), "K": (list, None, MATRIX),
        "Q": (list, None, MATRIX), "R": (list, None, MATRIX), "u0": (list, None, MATRIX),
        "track": ("names", None), "held_zero": (list, None, NAMES),
        "reference_tau_s": (float, 0.0, NON_NEGATIVE),
    },
    "observers": {"poles": (list, [-10.0], MATRIX),
                  "unknown_input": (str, "none", OneOf(("none", "gust", "gust_where_possible", "matrix"))),
                  "E": (list, None, MATRIX)},
    "evaluation": {
        "thresholds": (dict, None, POSITIVE), "thresholds_file": (str, None),
        "persistence": (int, 1, Bound(1.0)), "filter_tau_s": (float, 0.0, NON_NEGATIVE),
        "isolation_persistence": (int, 1, Bound(1.0)),
        "isolation_rule": (str, "bankwise", OneOf(("bankwise", "strict", "directional"))),
        "isolation_window_s": (float, 0.0, NON_NEGATIVE),
        # adaptive thresholds (0 = fixed, the default): max(T, factor x moving RMS of the norm)
        "adaptive_rms_factor": (float, 0.0, Bound(0.0, 100.0)),
        "adaptive_tau_s": (float, 10.0, Bound(0.0, 3600.0, lo_open=True)),
        # CUSUM beside the instantaneous test (off by default): reference level as a fraction
        # of the threshold; decision level [threshold-seconds], else the thresholds file's
        "cusum": (bool, False),
        "cusum_reference": (float, 0.5, Bound(0.0, 1.0, lo_open=True)),
        "cusum_h_s": (float, None, Bound(0.0, 3600.0, lo_open=True)),
    },
    "accommodation": {
        "enabled": (bool, True), "settle_s": (float, 0.5, NON_NEGATIVE),
        "monitor_tau_s": (float, 0.2, NON_NEGATIVE),
        "monitor_threshold_deg": (float, 0.2, POSITIVE),
        "sensor_monitor_sigma": (float, 0.0, NON_NEGATIVE),
        "air_data_monitor_sigma": (float, 0.0, NON_NEGATIVE),
    },
    "actuators": {
        "per_channel": (int, 2, Bound(1.0, 8.0)), "lag_s": (list, None, Bound(0.0, 10.0)),
        "rate_limit_deg_s": (list, None, POSITIVE),
        "limit_deg": (list, None, Bound(0.0, 180.0, lo_open=True)),
    },
    "sensors": {"noise_std": (dict, None, Bound(0.0, MAX_FAULT_MAGNITUDE)),
                "noise_std_deg": (dict, None, Bound(0.0, MAX_FAULT_MAGNITUDE / DEG)),
                "air_data_noise": (dict, None, NON_NEGATIVE)},
    # a scheduled design: a grid of point designs over pressure altitude x KCAS, interpolated
    # on the air data in use every `every_s` (ftfc.ftc.schedule; the grid itself is checked
    # there: increasing, covering the flight, every node trimmable)
    "schedule": {"enabled": (bool, True),
                 "altitudes_ft": (list, None, Bound(1000.0, 45000.0)),
                 "kcas": (list, None, Bound(100.0, 500.0)), "every_s": (float, 0.1, POSITIVE),
                 "leave_out": (list, None, MATRIX)},
    "turbulence": {"kind": (str, "none", OneOf(("none", "milspec", "tustin"))),
                   "severity": (int, 3, Bound(0.0, 7.0)),
                   "windspeed_20ft_kt": (float, 15.0, Bound(0.0, 200.0))},
    "reference": {"kind": (str, REQUIRED, OneOf(("step", "doublet", "pulse"))),
                  "start_s": (float, 0.0, NON_NEGATIVE),
                  "amplitude_deg": (float, REQUIRED, Bound(-90.0, 90.0)),
                  "width_s": (float, 5.0, POSITIVE), "variable": (str, None)},
    "excitation": {"channel": (str, REQUIRED), "kind": (str, REQUIRED, OneOf(("step", "doublet", "pulse"))),
                   "start_s": (float, 0.0, NON_NEGATIVE),
                   "amplitude_deg": (float, REQUIRED, Bound(-90.0, 90.0)),
                   "width_s": (float, 1.0, POSITIVE)},
    # a change of the longitudinal reference (ftfc.core.manoeuvres): kind "altitude" takes
    # target_ft and rate_ft_min, kind "airspeed" target_kcas and rate_kt_s (their ranges are
    # ftfc.core.manoeuvres.LIMITS, checked there)
    "manoeuvre": {"kind": (str, REQUIRED, OneOf(("altitude", "airspeed"))),
                  "start_s": (float, REQUIRED, NON_NEGATIVE), "target_ft": (float, None),
                  "rate_ft_min": (float, None), "target_kcas": (float, None),
                  "rate_kt_s": (float, None), "transition_s": (float, 10.0)},
    "faults": {
        "target": (str, REQUIRED, OneOf(tuple(FAULT_TARGETS))), "component": (str, REQUIRED),
        "kind": (str, REQUIRED), "onset_s": (float, None, NON_NEGATIVE),
        "onset_step": (int, None, NON_NEGATIVE), "magnitude": (float, 0.0),
        "magnitude_deg": (float, None), "segment": (int, 1, Bound(1.0, 8.0)), "note": (str, ""),
    },
}
TABLE_LISTS = ("reference", "excitation", "manoeuvre", "faults")
MODES = SCHEMA[""]["mode"][2].values
SOURCES = SCHEMA["model"]["source"][2].values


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
        raise ScenarioError(f"{origin}: evaluation.thresholds_file = {_short(name)}: not a file "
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
        raise ScenarioError(f"{path}: base = {_short(base_name)}: must be the name of a scenario file")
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


def _bad(origin: str, key: str, what: str, value: Any = REQUIRED) -> ScenarioError:
    """The one form of a refusal: ``"<file>: <key> = <value> <what is wrong, what to do>"``, or
    ``"<file>: <key>: <what>"`` when no single value is at fault."""
    if value is REQUIRED:
        return ScenarioError(f"{origin}: {key}: {what}")
    sep = "" if what.startswith((";", ",")) else " "
    return ScenarioError(f"{origin}: {key} = {_short(value)}{sep}{what}")


def _short(value: Any) -> str:
    if isinstance(value, float) and math.isfinite(value):
        text = f"{value:g}"
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def typed(origin: str, key: str, value: Any, typ: Any) -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise _bad(origin, key, "must be a number", value)
        if not math.isfinite(value):
            raise _bad(origin, key, "must be a finite number", value)
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise _bad(origin, key, "must be a whole number", value)
        return int(value)
    if typ is bool:
        if not isinstance(value, bool):
            raise _bad(origin, key, "must be true or false", value)
        return value
    if typ is str:
        if not isinstance(value, str):
            raise _bad(origin, key, "must be a string", value)
        return value
    if typ is list:
        if not isinstance(value, list):
            raise _bad(origin, key, "must be a list", value)
        return value
    if typ is dict:
        if not isinstance(value, dict):
            raise _bad(origin, key, "must be a table", value)
        return value
    if typ == "names":
        items = [value] if isinstance(value, str) else value
        if (not isinstance(items, list) or not items
                or not all(isinstance(v, str) and v for v in items)):
            raise _bad(origin, key, "must be a name or a list of names (e.g. \"phi\" or "
                       "[\"phi\", \"beta\"])", value)
        if len(set(items)) != len(items):
            raise _bad(origin, key, "names a variable twice", value)
        return value
    raise AssertionError(typ)


def _numbers(origin: str, key: str, value: Any, bound: Bound | None = None) -> tuple[int, ...]:
    """Check a number, a list of numbers or a list of equally long lists of numbers (finite,
    within ``bound``); returns its shape."""
    if isinstance(value, list):
        if not value:
            raise _bad(origin, key, "is an empty list", value)
        shapes = {_numbers(origin, f"{key}[{i + 1}]", v, bound) for i, v in enumerate(value)}
        if len(shapes) != 1:
            raise _bad(origin, key, "has rows of different lengths; give a rectangular matrix", value)
        shape = (len(value), *shapes.pop())
        if len(shape) > 2:
            raise _bad(origin, key, "must be a list of numbers or a matrix (a list of rows)", value)
        return shape
    v = typed(origin, key, value, float)
    if bound is not None and not bound.holds(v):
        raise _bad(origin, key, f"must be {bound.text()}" + (f" ({bound.why})" if bound.why else ""),
                   value)
    return ()


def _apply_check(origin: str, key: str, value: Any, typ: Any, check: Any) -> None:
    if check is None or value is None:
        return
    if isinstance(check, Bound):
        if typ is dict:
            for k, v in value.items():
                _numbers(origin, f"{key}.{k}", v, check)
        else:
            _numbers(origin, key, value, check)
    elif isinstance(check, OneOf):
        if value not in check.values:
            raise _bad(origin, key, f"is unknown; use one of {', '.join(repr(v) for v in check.values)}",
                       value)
    elif check == MATRIX:
        _numbers(origin, key, value)
    elif check == NAMES:
        if not all(isinstance(v, str) and v for v in value):
            raise _bad(origin, key, "must be a list of non-empty names", value)
        if len(set(value)) != len(value):
            raise _bad(origin, key, "has a name twice; names must be distinct", value)
    elif check == FILE_NAME:
        if (not value or value in (".", "..") or "/" in value or "\\" in value
                or any(ord(c) < 32 for c in value) or len(value.encode()) > 200):
            raise _bad(origin, key, "must be a plain file name (it names the run's folder): no "
                       "'/', no '..', no control characters, at most 200 bytes", value)


def _section(origin: str, name: str, given: Any, label: str | None = None) -> dict[str, Any]:
    """One section (or one table of a list of tables, ``label`` e.g. ``"faults[1]"``) checked
    against the schema, defaults filled in."""
    schema = SCHEMA[name]
    label = label or (f"[{name}]" if name else "top level")
    prefix = (label[1:-1] if label.startswith("[") else label) if name else ""
    if not isinstance(given, dict):
        raise _bad(origin, label, "must be a table")
    unknown = sorted(set(given) - set(schema))
    if unknown:
        raise _bad(origin, label, f"unknown key {unknown[0]!r}; known keys: {', '.join(sorted(schema))}")
    out: dict[str, Any] = {}
    for key, spec in schema.items():
        typ, default = spec[0], spec[1]
        dotted = f"{prefix}.{key}" if prefix else key
        if key in given:
            out[key] = typed(origin, dotted, given[key], typ)
            _apply_check(origin, dotted, out[key], typ, spec[2] if len(spec) > 2 else None)
        elif default is REQUIRED:
            raise _bad(origin, label, f"needs key {key!r}")
        else:
            out[key] = copy.deepcopy(default)
    return out


def parse_scenario(data: Mapping[str, Any], origin: str = "<scenario>",
                   thresholds_dir: str | None = None) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML); see :func:`load_scenario`.

    ``thresholds_dir``: the folder a relative ``evaluation.thresholds_file`` is read from
    (default the folder of ``origin``).
    """
    if not isinstance(data, Mapping):
        raise _bad(origin, "top level", "must be a table")
    given = copy.deepcopy(dict(data))
    data = dict(data)
    top_schema = SCHEMA[""]
    sections = [s for s in SCHEMA if s]
    unknown = sorted(set(data) - set(top_schema) - set(sections), key=str)
    if unknown:
        raise _bad(origin, "top level", f"unknown key or section {unknown[0]!r}; known: "
                   f"{', '.join(sorted(set(top_schema) | set(sections)))}")
    raw: dict[str, Any] = _section(origin, "", {k: v for k, v in data.items() if k in top_schema})
    for s in sections:
        if s in TABLE_LISTS:
            items = data.get(s, [])
            if isinstance(items, dict):
                items = [items]
            if not isinstance(items, list):
                raise _bad(origin, s, f"must be a list of tables ([[{s}]])")
            raw[s] = [_section(origin, s, it, f"{s}[{i + 1}]") for i, it in enumerate(items)]
        else:
            raw[s] = _section(origin, s, data.get(s, {}))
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
        raise _bad(origin, "mode", "needs model.source = 'jsbsim' (the design model is the B747 "
                   "linearised at the flight condition)", "jsbsim")
    if model["source"] == "matrices" and (model["A"] is None or model["B"] is None):
        raise _bad(origin, "model.source", "needs model.A and model.B", "matrices")
    sim = raw["simulation"]
    if sim["dt_s"] is None:
        sim["dt_s"] = 1.0 / 120.0 * sim["rate_divisor"] if raw["mode"] == "jsbsim" else 0.01
    if raw["mode"] == "jsbsim":
        want = sim["rate_divisor"] / 120.0
        if abs(sim["dt_s"] - want) > 1e-12:
            raise _bad(origin, "simulation.dt_s", "does not fit JSBSim's 120 Hz; leave dt_s out and set "
                       f"rate_divisor (dt_s = rate_divisor / 120 s = {want:.6g} s)", sim["dt_s"])
        if sim["seed"] > MAX_JSBSIM_SEED:
            raise _bad(origin, "simulation.seed", f"is beyond the seeds JSBSim takes (0..{MAX_JSBSIM_SEED})",
                       sim["seed"])
    if sim["iterations"] is None and sim["duration_s"] is None:
        raise _bad(origin, "[simulation]", "needs iterations or duration_s")
    if sim["iterations"] is not None and sim["duration_s"] is not None:
        if abs(sim["iterations"] * sim["dt_s"] - sim["duration_s"]) > 1e-9:
            raise _bad(origin, "simulation.iterations", "disagrees with simulation.duration_s; "
                       "give one of them", sim["iterations"])
    if sim["iterations"] is None:
        sim["iterations"] = int(round(sim["duration_s"] / sim["dt_s"]))
        if sim["iterations"] < 1:
            raise _bad(origin, "simulation.duration_s", f"is less than one sample "
                       f"({sim['dt_s']:g} s)", sim["duration_s"])
    sim["duration_s"] = sim["iterations"] * sim["dt_s"]
    ctrl = raw["controller"]
    if ctrl["gain"] == "given" and ctrl["K"] is None:
        raise _bad(origin, "controller.gain", "needs controller.K", "given")
    if ctrl["gain"] == "paper" and model["source"] != "paper":
        raise _bad(origin, "controller.gain", "(eq. 31) only fits model.source = 'paper'", "paper")
    ev = raw["evaluation"]
    if ev["thresholds"] is None and ev["thresholds_file"] is None:
        raise _bad(origin, "[evaluation]", "needs thresholds or thresholds_file")
    if ev["isolation_rule"] == "directional" and ev["isolation_window_s"] <= 0:
        raise _bad(origin, "evaluation.isolation_rule", "needs isolation_window_s > 0 (it decides "
                   "over a window)", "directional")
    obs = raw["observers"]
    if obs["unknown_input"] == "matrix" and obs["E"] is None:
        raise _bad(origin, "observers.unknown_input", "needs observers.E", "matrix")
    if raw["reference"] and ctrl["track"] is None:
        raise _bad(origin, "reference", "a [[reference]] profile needs controller.track (e.g. 'phi')")
    tracked = name_list(ctrl["track"])
    for i, ref in enumerate(raw["reference"]):
        if ref["variable"] is None:
            if len(tracked) > 1:
                raise _bad(origin, f"reference[{i + 1}].variable", "give which tracked output this "
                           f"profile commands, one of {', '.join(tracked)}")
            ref["variable"] = tracked[0]
        elif ref["variable"] not in tracked:
            raise _bad(origin, f"reference[{i + 1}].variable", "is not tracked; controller.track "
                       f"is {', '.join(tracked)}", ref["variable"])
    if raw["sensors"]["noise_std"] is not None and raw["sensors"]["noise_std_deg"] is not None:
        raise _bad(origin, "sensors.noise_std", "give noise_std (rad) or noise_std_deg, not both")
    parse_manoeuvres(raw, origin)
    _check_design(raw, origin)


def _check_design(raw: Mapping[str, Any], origin: str) -> None:
    """``[design]``: both of altitude_ft and kcas, a B747 design, and not with a schedule."""
    d = raw["design"]
    if (d["altitude_ft"] is None) != (d["kcas"] is None):
        missing = "kcas" if d["kcas"] is None else "altitude_ft"
        raise _bad(origin, "[design]", f"needs both altitude_ft and kcas (the condition the point "
                   f"design is made at); {missing} is missing")
    if d["altitude_ft"] is None:
        if d["gamma_deg"] != 0.0:
            raise _bad(origin, "design.gamma_deg", "needs design.altitude_ft and design.kcas",
                       d["gamma_deg"])
        return
    if raw["model"]["source"] != "jsbsim":
        raise _bad(origin, "[design]", "a design made at another flight condition needs "
                   "model.source = 'jsbsim' (the B747 linearised there)")
    s = raw["schedule"]
    if s["enabled"] and (s["altitudes_ft"] is not None or s["kcas"] is not None):
        raise _bad(origin, "[design]", "names a point design, [schedule] a scheduled one; remove "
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
            raise _bad(origin, f"{where}.start_s", f"is not before the end of the run "
                       f"({duration:g} s)", m["start_s"])
        if m["kind"] == "altitude" and raw["flight"]["gamma_deg"] != 0.0:
            raise _bad(origin, where, "an altitude manoeuvre starts from level trimmed flight; "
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
        raise _bad(origin, where, "give exactly one of onset_s and onset_step")
    onset = f["onset_s"] if f["onset_s"] is not None else f["onset_step"] * dt
    key = f"{where}.onset_s" if f["onset_s"] is not None else f"{where}.onset_step"
    if onset >= raw["simulation"]["duration_s"]:
        raise _bad(origin, key, f"(onset {onset:g} s) is not before the end of the run "
                   f"({raw['simulation']['duration_s']:g} s)", f["onset_s"] if f["onset_s"]
                   is not None else f["onset_step"])
    kinds = FAULT_TARGETS[f["target"]]
    if f["kind"] not in kinds:
        article = "an" if f["target"][0] in "aeiou" else "a"
        raise _bad(origin, f"{where}.kind", f"is not {article} {f['target']} fault kind; use one of "
                   f"{', '.join(kinds)}", f["kind"])
    if f["target"] == "engine":
        _check_engine_fault(raw, f, origin, where)
    kind = f["kind"]
    air = f["target"] == "sensor" and f["component"] in AIR_DATA_SENSORS
    if air and f["magnitude_deg"] is not None:
        raise _bad(origin, f"{where}.magnitude_deg", "cannot be given: an air-data sensor's "
                   f"magnitude is in its own unit ({AIR_DATA_SENSORS[f['component']]}); use "
                   "magnitude", f["magnitude_deg"])
    if f["magnitude_deg"] is not None:
        if kind in ("loe", "hardover"):
            what = "a fraction" if kind == "loe" else "a sign (-1 or +1)"
            raise _bad(origin, f"{where}.magnitude_deg", f"cannot be given: a {kind} fault's "
                       f"magnitude is {what}; use magnitude", f["magnitude_deg"])
        mag, mkey, shown = f["magnitude_deg"] * DEG, f"{where}.magnitude_deg", f["magnitude_deg"]
    else:
        mag, mkey, shown = f["magnitude"], f"{where}.magnitude", f["magnitude"]
    if kind == "loe" and not 0.0 <= mag < 1.0:
        raise _bad(origin, mkey, "is not a fraction of effectiveness left; give 0 <= magnitude "
                   "< 1 (0.5 = half)", shown)
    if kind == "hardover" and mag not in (-1.0, 0.0, 1.0):
        raise _bad(origin, mkey, "is not the direction of a hard-over's stop: give -1 or +1 "
                   "(0 = +1)", shown)
    if kind == "noise" and not mag > 0:
        raise _bad(origin, mkey, "must be > 0 (the standard deviation a noise fault adds)", shown)
    if air and kind in ("bias", "drift", "noise") and abs(mag) > MAX_AIR_DATA_MAGNITUDE[f["component"]]:
        raise _bad(origin, mkey, f"is beyond any physical air-data fault; give at most "
                   f"{MAX_AIR_DATA_MAGNITUDE[f['component']]:g} {AIR_DATA_SENSORS[f['component']]} "
                   "in size", shown)
    if not air and kind in ("bias", "drift", "noise") and abs(mag) > MAX_FAULT_MAGNITUDE:
        limit = (f"{MAX_FAULT_MAGNITUDE / DEG:.0f} deg" if f["magnitude_deg"] is not None
                 else f"{MAX_FAULT_MAGNITUDE:g} rad")
        raise _bad(origin, mkey, f"is beyond any physical {f['target']} fault; give at most "
                   f"{limit} in size", shown)
    try:
        return FaultSpec(f["target"], f["component"], kind, float(onset), float(mag),
                         f["segment"] - 1)
    except ScenarioError as exc:
        raise _bad(origin, where, str(exc)) from None


def _check_engine_fault(raw: Mapping[str, Any], f: Mapping[str, Any], origin: str,
                        where: str) -> None:
    if raw["mode"] != "jsbsim":
        raise _bad(origin, f"{where}.target", "an engine fault needs mode = 'jsbsim' (the linear "
                   "model has no engines)")
    if f["segment"] != 1 or f["magnitude"] != 0.0 or f["magnitude_deg"] is not None:
        raise _bad(origin, where, "an engine fault takes no segment or magnitude (kind 'out' "
                   "loses the thrust, 'stuck' holds the throttle at onset)")
    from ftfc.plant.jsbsim.aircraft import stock_engine_count

    n = stock_engine_count()
    c = f["component"]
    if c not in {f"engine_{k}" for k in range(1, n + 1)}:
        raise _bad(origin, f"{where}.component", f"; the B747 has engine_1 .. engine_{n} (from the "
                   "left wing tip: 1 and 4 outboard)", c)
    if f["onset_s"] is not None and f["onset_s"] <= 0 or f["onset_step"] is not None \
            and f["onset_step"] < 1:
        raise _bad(origin, where, "an engine fault needs an onset after the start (JSBSim "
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
        a = _numbers(origin, "model.A", m["A"])
        if len(a) != 2 or a[0] != a[1]:
            raise _bad(origin, "model.A", f"must be a square matrix, got shape {a}")
        n = a[0]
        b = _numbers(origin, "model.B", m["B"])
        if b[0] != n:
            raise _bad(origin, "model.B", f"needs {n} rows (one per state), has {b[0]}")
        if m["C"] is not None:
            c = _numbers(origin, "model.C", m["C"])
            if len(c) != 2 or c[1] != n:
                raise _bad(origin, "model.C", f"needs {n} columns (one per state), has shape {c}")
        states, inputs, outputs = model_names(raw)
        for key, names, want in (("state_names", m["state_names"], n),
                                 ("input_names", m["input_names"], len(inputs)),
                                 ("output_names", m["output_names"], len(outputs)),
                                 ("state_units", m["state_units"], n),
                                 ("input_units", m["input_units"], len(inputs))):
            if names is not None and len(names) != want:
                raise _bad(origin, f"model.{key}", f"has {len(names)} entries for {want}")
    states, inputs, outputs = model_names(raw)
    n, k = len(states), len(inputs)
    per = raw["actuators"]["per_channel"]
    for i, f in enumerate(raw["faults"]):
        if f["target"] == "engine":
            continue  # engine_1..engine_n, checked with the fault
        names = (outputs + tuple(AIR_DATA_SENSORS)) if f["target"] == "sensor" else inputs
        what = "sensor (output)" if f["target"] == "sensor" else "actuator channel (input)"
        if f["component"] not in names:
            raise _bad(origin, f"faults[{i + 1}].component", f"is not a {what} of the model; use "
                       f"one of {', '.join(names)}", f["component"])
        if f["target"] == "actuator" and f["segment"] > per:
            raise _bad(origin, f"faults[{i + 1}].segment", f"is beyond the {per} actuators of channel "
                       f"{f['component']} (actuators.per_channel); give 1..{per}", f["segment"])
    for i, e in enumerate(raw["excitation"]):
        if e["channel"] not in inputs:
            raise _bad(origin, f"excitation[{i + 1}].channel", "is not an input of the model; use "
                       f"one of {', '.join(inputs)}", e["channel"])
    s = raw["sensors"]
    for name in s["air_data_noise"] or {}:
        if name not in AIR_DATA_NOISE_KEYS:
            raise _bad(origin, f"sensors.air_data_noise.{name}", "is not an air-data sensor; use "
                       f"{', '.join(AIR_DATA_NOISE_KEYS)}")
    for key in ("noise_std", "noise_std_deg"):
        for name in s[key] or {}:
            if name not in outputs:
                raise _bad(origin, f"sensors.{key}.{name}", "the model has no output of that name; "
                           f"outputs are {', '.join(outputs)}")
    ctrl = raw["controller"]
    for name in name_list(ctrl["track"]):
        if name not in outputs:
            raise _bad(origin, "controller.track", f"names {name!r}, which is not an output of the "
                       f"model; use {', '.join(outputs)}", ctrl["track"])
    for name in ctrl["held_zero"] or ():
        if name not in states:
            raise _bad(origin, "controller.held_zero", f"names {name!r}, which is not a state; states are "
                       f"{', '.join(states)}", ctrl["held_zero"])
    shapes = {"K": ((k, n),), "u0": ((k,),), "Q": ((n,), (n, n)), "R": ((k,), (k, k))}
    for key, allowed in shapes.items():
        if ctrl[key] is not None:
            got = _numbers(origin, f"controller.{key}", ctrl[key])
            if got not in allowed:
                raise _bad(origin, f"controller.{key}", f"has shape {got}; the model needs "
                           f"{' or '.join(str(a) for a in allowed)} ({n} states, {k} inputs)")
    E = raw["observers"]["E"]
    if E is not None:
        got = _numbers(origin, "observers.E", E)
        if got[0] != n or len(got) != 2:
            raise _bad(origin, "observers.E", f"has shape {got}; it needs {n} rows (one per state) "
                       "and one column per unknown input")
    for key in ("lag_s", "rate_limit_deg_s", "limit_deg"):
        v = raw["actuators"][key]
        if v is not None and _numbers(origin, f"actuators.{key}", v) != (k,):
            raise _bad(origin, f"actuators.{key}", f"needs one value per channel ({', '.join(inputs)})",
                       v)
    residuals = {f"sensor:{o}" for o in outputs} | {f"actuator:{u}" for u in inputs}
    for name in raw["evaluation"]["thresholds"] or {}:
        if name not in residuals | {"sensor", "actuator"}:
            raise _bad(origin, f"evaluation.thresholds.{name}", "is neither a bank ('sensor', "
                       f"'actuator') nor a residual ({', '.join(sorted(residuals))})")


def _check_thresholds_file(raw: dict[str, Any], origin: str, folder: str | None) -> None:
    path = _thresholds_path(raw, origin, folder)
    if path is not None and path.exists() and not path.is_file():
        raise _bad(origin, "evaluation.thresholds_file", f"names {path}, which is not a file (a "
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
