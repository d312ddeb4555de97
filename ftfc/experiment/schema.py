"""The scenario schema: every section's keys, their types, defaults and checks, and the one
form of a refusal.

:data:`SCHEMA` maps section -> key -> ``(type, default[, check])``; :func:`check_section` checks
one section (or one table of a list of tables) against it and fills in the defaults;
:func:`typed` and :func:`apply_check` check one value; :func:`bad_value` is the one form of
every refusal (``"<file>: <key> = <value> <what is wrong, what to do>"``). The cross-checks that
need more than one key (names against the model, faults, manoeuvres, sizes) live in
:mod:`ftfc.experiment.scenarios`, which reads files with this schema.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any

from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FAULT_TARGETS

__all__ = ["SCHEMA", "TABLE_LISTS", "MODES", "SOURCES", "DEG", "AIR_DATA_SENSORS",
           "AIR_DATA_NOISE_KEYS", "MAX_AIR_DATA_MAGNITUDE", "MAX_FAULT_MAGNITUDE",
           "MAX_JSBSIM_SEED", "REQUIRED", "Bound", "OneOf", "NAMES", "MATRIX", "FILE_NAME",
           "POSITIVE", "NON_NEGATIVE", "typed", "apply_check", "check_numbers", "check_section",
           "bad_value", "short"]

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
        # the pair comparison detects and isolates by itself (needs sensor_monitor_sigma > 0)
        "sensor_pair_detection": (bool, False),
        "pair_vote_s": (float, 0.2, Bound(0.0, 60.0, lo_open=True)),
        # the actuator position monitor detects and isolates by itself
        "actuator_monitor_detection": (bool, False),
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


def bad_value(origin: str, key: str, what: str, value: Any = REQUIRED) -> ScenarioError:
    """The one form of a refusal: ``"<file>: <key> = <value> <what is wrong, what to do>"``, or
    ``"<file>: <key>: <what>"`` when no single value is at fault."""
    if value is REQUIRED:
        return ScenarioError(f"{origin}: {key}: {what}")
    sep = "" if what.startswith((";", ",")) else " "
    return ScenarioError(f"{origin}: {key} = {short(value)}{sep}{what}")


def short(value: Any) -> str:
    if isinstance(value, float) and math.isfinite(value):
        text = f"{value:g}"
    else:
        text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


#: Types a value must simply be an instance of, and the refusal's words.
_PLAIN_TYPES = {bool: "must be true or false", str: "must be a string", list: "must be a list",
                dict: "must be a table"}


def typed(origin: str, key: str, value: Any, typ: Any) -> Any:
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad_value(origin, key, "must be a number", value)
        if not math.isfinite(value):
            raise bad_value(origin, key, "must be a finite number", value)
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise bad_value(origin, key, "must be a whole number", value)
        return int(value)
    if typ in _PLAIN_TYPES:
        if not isinstance(value, typ):
            raise bad_value(origin, key, _PLAIN_TYPES[typ], value)
        return value
    if typ == "names":
        items = [value] if isinstance(value, str) else value
        if (not isinstance(items, list) or not items
                or not all(isinstance(v, str) and v for v in items)):
            raise bad_value(origin, key, "must be a name or a list of names (e.g. \"phi\" or "
                       "[\"phi\", \"beta\"])", value)
        if len(set(items)) != len(items):
            raise bad_value(origin, key, "names a variable twice", value)
        return value
    raise AssertionError(typ)


def check_numbers(origin: str, key: str, value: Any, bound: Bound | None = None) -> tuple[int, ...]:
    """Check a number, a list of numbers or a list of equally long lists of numbers (finite,
    within ``bound``); returns its shape."""
    if isinstance(value, list):
        if not value:
            raise bad_value(origin, key, "is an empty list", value)
        shapes = {check_numbers(origin, f"{key}[{i + 1}]", v, bound) for i, v in enumerate(value)}
        if len(shapes) != 1:
            raise bad_value(origin, key, "has rows of different lengths; give a rectangular matrix", value)
        shape = (len(value), *shapes.pop())
        if len(shape) > 2:
            raise bad_value(origin, key, "must be a list of numbers or a matrix (a list of rows)", value)
        return shape
    v = typed(origin, key, value, float)
    if bound is not None and not bound.holds(v):
        raise bad_value(origin, key, f"must be {bound.text()}" + (f" ({bound.why})" if bound.why else ""),
                   value)
    return ()


def apply_check(origin: str, key: str, value: Any, typ: Any, check: Any) -> None:
    if check is None or value is None:
        return
    if isinstance(check, Bound):
        if typ is dict:
            for k, v in value.items():
                check_numbers(origin, f"{key}.{k}", v, check)
        else:
            check_numbers(origin, key, value, check)
    elif isinstance(check, OneOf):
        if value not in check.values:
            raise bad_value(origin, key, f"is unknown; use one of {', '.join(repr(v) for v in check.values)}",
                       value)
    elif check == MATRIX:
        check_numbers(origin, key, value)
    elif check == NAMES:
        if not all(isinstance(v, str) and v for v in value):
            raise bad_value(origin, key, "must be a list of non-empty names", value)
        if len(set(value)) != len(value):
            raise bad_value(origin, key, "has a name twice; names must be distinct", value)
    elif check == FILE_NAME:
        if (not value or value in (".", "..") or "/" in value or "\\" in value
                or any(ord(c) < 32 for c in value) or len(value.encode()) > 200):
            raise bad_value(origin, key, "must be a plain file name (it names the run's folder): no "
                       "'/', no '..', no control characters, at most 200 bytes", value)


def check_section(origin: str, name: str, given: Any, label: str | None = None) -> dict[str, Any]:
    """One section (or one table of a list of tables, ``label`` e.g. ``"faults[1]"``) checked
    against the schema, defaults filled in."""
    schema = SCHEMA[name]
    label = label or (f"[{name}]" if name else "top level")
    prefix = (label[1:-1] if label.startswith("[") else label) if name else ""
    if not isinstance(given, dict):
        raise bad_value(origin, label, "must be a table")
    unknown = sorted(set(given) - set(schema))
    if unknown:
        raise bad_value(origin, label, f"unknown key {unknown[0]!r}; known keys: {', '.join(sorted(schema))}")
    out: dict[str, Any] = {}
    for key, spec in schema.items():
        typ, default = spec[0], spec[1]
        dotted = f"{prefix}.{key}" if prefix else key
        if key in given:
            out[key] = typed(origin, dotted, given[key], typ)
            apply_check(origin, dotted, out[key], typ, spec[2] if len(spec) > 2 else None)
        elif default is REQUIRED:
            raise bad_value(origin, label, f"needs key {key!r}")
        else:
            out[key] = copy.deepcopy(default)
    return out
