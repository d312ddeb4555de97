"""What a scenario flies, sample by sample: its references, test inputs, noise and manoeuvres.

A :class:`ftfc.experiment.scenarios.Scenario` is the validated file; the functions here turn it
into the signals a run takes: the references of the tracked outputs and the open-loop
excitations at every sample [rad], the sensors' and air-data sensors' noise standard
deviations, and the altitude and airspeed profile the JSBSim plant's longitudinal hold
follows. Angles in files are in degrees where a key says so; what these return is in rad.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ftfc.core.errors import ScenarioError
from ftfc.core.manoeuvres import LongitudinalProfile, Manoeuvre, plan_profile
from ftfc.experiment.scenarios import Scenario, name_list, parse_manoeuvres
from ftfc.experiment.schema import AIR_DATA_NOISE_KEYS, DEG, typed

__all__ = ["reference_profile", "excitation_profile", "tracked_outputs", "noise_std",
           "air_data_noise", "manoeuvres", "longitudinal_profile"]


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


def tracked_outputs(scenario: Scenario) -> tuple[str, ...]:
    """The outputs the controller tracks (``controller.track``), in the order of the reference
    columns of :func:`reference_profile`; empty when nothing is tracked."""
    return tuple(name_list(scenario.raw["controller"]["track"]))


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
        v = typed(scenario.path, f"sensors.noise_std.{n}", table.get(n, 0.0), float)
        if v < 0:
            raise ScenarioError(f"{scenario.path}: sensors.noise_std.{n} must be >= 0")
        out[i] = v * scale
    return out


def air_data_noise(scenario: Scenario) -> np.ndarray | None:
    """``[sensors] air_data_noise``: the air-data sensors' noise standard deviations
    [ft, kt, -] (altitude, KCAS, Mach), None when noise-free (keys and values are checked when
    the scenario is read)."""
    table = scenario.raw["sensors"]["air_data_noise"]
    if table is None:
        return None
    return np.array([float(table.get(k, 0.0)) for k in AIR_DATA_NOISE_KEYS])


def manoeuvres(scenario: Scenario) -> tuple[Manoeuvre, ...]:
    """The scenario's ``[[manoeuvre]]`` tables as :class:`ftfc.core.manoeuvres.Manoeuvre`, in
    file order (rates per second: ft/s, kt/s)."""
    return parse_manoeuvres(scenario.raw, scenario.path)


def longitudinal_profile(scenario: Scenario) -> LongitudinalProfile:
    """The altitude and airspeed references the JSBSim plant's hold follows, from the trim at
    ``[flight]`` through the manoeuvres (without any, the trim point held)."""
    f = scenario.raw["flight"]
    return plan_profile(manoeuvres(scenario), f["altitude_ft"], f["kcas"])
