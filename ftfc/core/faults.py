"""Fault specifications and their run-time effect, on many runs at once.

Sensor faults act on the *primary* sensor of one measured variable (the redundant sensor stays
healthy, which is the paper's redundancy assumption); actuator faults act on one actuator
(segment) of one input channel. Every fault has an onset time and a magnitude in the unit of
what it hits (rad, rad/s; a drift in unit/s; a loss of effectiveness as the fraction of
effectiveness left).

=========  ====================================================  ==========================
kind       effect after onset                                    magnitude
=========  ====================================================  ==========================
sensor
``bias``     ``y + b``                                           b [unit]
``drift``    ``y + c (t - t0)``                                  c [unit/s]
``stuck``    ``y(t0)`` held                                      unused
``noise``    ``y + N(0, s^2)`` (seeded)                          s [unit]
actuator
``bias``     ``v + b``                                           b [rad]
``stuck``    ``v(t0)`` held                                      unused
``float``    ``0`` (no output; a floating or disengaged segment) unused
``loe``      ``k v``                                             k, effectiveness left [-]
``hardover`` runs to its stop and stays: ``+-limit``             sign (-1 or +1; 0 = +1)
engine
``out``      thrust lost (fuel cut off, no relight)              unused
``stuck``    throttle ignored, held where it was at onset        unused
=========  ====================================================  ==========================

Engine faults (target ``"engine"``, component ``"engine_1"`` .. ``"engine_<n>"``, numbered from
the left wing tip) act on the nonlinear plant only: the autothrottle drives the remaining
engines, the asymmetric thrust makes the rudder work. They are not rows of the signature table
(the banks watch sensors and control surfaces; a failed engine is, for them, an unknown yaw
moment), and the vectorised classes below carry none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftfc.core.errors import ScenarioError

__all__ = [
    "FaultSpec",
    "SENSOR_KINDS",
    "ACTUATOR_KINDS",
    "ENGINE_KINDS",
    "FAULT_TARGETS",
    "SensorFaults",
    "ActuatorFaults",
    "KIND_CODES",
]

SENSOR_KINDS = ("bias", "drift", "stuck", "noise")
ACTUATOR_KINDS = ("bias", "stuck", "float", "loe", "hardover")
ENGINE_KINDS = ("out", "stuck")
#: Fault targets and the kinds each takes.
FAULT_TARGETS = {"sensor": SENSOR_KINDS, "actuator": ACTUATOR_KINDS, "engine": ENGINE_KINDS}
#: Integer codes of the kinds in the vectorised run-time arrays (0 = no fault).
KIND_CODES = {"none": 0, "bias": 1, "drift": 2, "stuck": 3, "noise": 4, "float": 5, "loe": 6,
              "hardover": 7}


@dataclass(frozen=True)
class FaultSpec:
    """One fault.

    Parameters
    ----------
    target : {"sensor", "actuator", "engine"}
    component : str
        The measured variable (``"beta"``), the input channel (``"aileron"``) or the engine
        (``"engine_1"``, counted from 1).
    kind : str
        One of :data:`SENSOR_KINDS`, :data:`ACTUATOR_KINDS` or :data:`ENGINE_KINDS`.
    onset_s : float
        Onset time [s] from the start of the run.
    magnitude : float
        See the module table; in rad, rad/s, unit/s or a fraction.
    segment : int
        Actuator faults: which actuator of the channel, counted from 0 (files count from 1).
        Sensor faults: which sensor of the pair, 0 the primary (the default), 1 the redundant
        one (files: 1 and 2).
    """

    target: str
    component: str
    kind: str
    onset_s: float
    magnitude: float = 0.0
    segment: int = 0

    def __post_init__(self) -> None:
        if self.target not in FAULT_TARGETS:
            raise ScenarioError(f"fault target {self.target!r} is unknown; use one of "
                                f"{list(FAULT_TARGETS)}")
        kinds = FAULT_TARGETS[self.target]
        if self.target == "engine":
            c = self.component
            num = c[len("engine_"):] if isinstance(c, str) and c.startswith("engine_") else ""
            if not (num.isdigit() and int(num) >= 1 and num == str(int(num))):
                raise ScenarioError(f"engine fault component {c!r} must be 'engine_1', "
                                    "'engine_2', ... (counted from the left wing tip)")
        if self.kind not in kinds:
            raise ScenarioError(f"{self.target} fault kind {self.kind!r} unknown; use one of {kinds}")
        if not np.isfinite(self.onset_s) or self.onset_s < 0:
            raise ScenarioError(f"fault onset {self.onset_s} s must be a time >= 0")
        if not np.isfinite(self.magnitude):
            raise ScenarioError(f"fault magnitude {self.magnitude} is not a number")
        if self.kind == "loe" and not 0.0 <= self.magnitude < 1.0:
            raise ScenarioError(
                f"loss of effectiveness keeps the fraction {self.magnitude} of the actuator; "
                "give 0 <= magnitude < 1 (0.5 = half)")
        if self.kind == "noise" and self.magnitude <= 0:
            raise ScenarioError("a noise fault needs a positive standard deviation as magnitude")
        if self.segment < 0:
            raise ScenarioError(f"actuator segment {self.segment + 1} must be counted from 1")
        if self.target == "sensor" and self.segment > 1:
            raise ScenarioError(f"sensor fault segment {self.segment + 1}: a sensor fault's "
                                "segment is which sensor of the pair, 1 (the primary) or 2 (the "
                                "redundant one)")

    @property
    def engine_index(self) -> int:
        """Engine faults: the engine, counted from 0 (``engine_1`` is 0)."""
        if self.target != "engine":
            raise ScenarioError(f"{self.name} is not an engine fault")
        return int(self.component[len("engine_"):]) - 1

    @property
    def redundant(self) -> bool:
        """A fault of the redundant sensor of a pair (not the primary, which is in use)."""
        return self.target == "sensor" and self.segment == 1

    @property
    def name(self) -> str:
        """``"sensor:beta"`` or ``"actuator:aileron"``: the signature-table row it should match."""
        return f"{self.target}:{self.component}"


class _OnsetGroups:
    """Faulty rows grouped by kind code, each group sorted by onset (precomputed once).

    The faults active at step k of a group are then a prefix of it (``searchsorted``), and each
    kind's effect is applied to its own rows: no mask over all rows, no chain of ``np.where``
    over every kind. The effect of a fault on a row is elementwise, so the order in which rows
    are visited does not change any number.
    """

    def __init__(self, rows: np.ndarray, kind: np.ndarray, onset: np.ndarray) -> None:
        self.groups = []
        for code in np.unique(kind[rows]):
            r = rows[kind[rows] == code]
            r = r[np.argsort(onset[r], kind="stable")]
            self.groups.append((int(code), r, onset[r]))
        self.first = int(onset[rows].min()) if rows.size else None

    def active(self, k: int):
        """``(code, rows)`` of every group with at least one fault active at step ``k``."""
        for code, r, on in self.groups:
            n = int(np.searchsorted(on, k, side="right"))
            if n:
                yield code, r[:n], on[:n]


class SensorFaults:
    """Vectorised sensor faults of a batch of runs (at most one fault per run).

    Parameters
    ----------
    n_runs, n_sensors : int
    index : ndarray of int (n_runs,)
        Faulty sensor per run, -1 for none.
    kind : ndarray of int (n_runs,)
        :data:`KIND_CODES` value per run.
    onset_step : ndarray of int (n_runs,)
    magnitude : ndarray (n_runs,)
    dt : float
        Sample time [s].
    noise : ndarray (n_steps, n_runs) or None
        Standard-normal draws for ``noise`` faults (seeded by the caller).
    """

    def __init__(self, index, kind, onset_step, magnitude, dt: float, noise=None) -> None:
        self.index = np.asarray(index, dtype=int)
        self.kind = np.asarray(kind, dtype=int)
        self.onset = np.asarray(onset_step, dtype=int)
        self.mag = np.asarray(magnitude, dtype=float)
        self.dt = dt
        self.noise = noise
        self.rows = np.nonzero(self.index >= 0)[0]
        self.held = np.zeros(len(self.index))
        self._groups = _OnsetGroups(self.rows, self.kind, self.onset)

    def apply(self, k: int, y: np.ndarray) -> None:
        """Add the faults active at step ``k`` to the primary readings ``y`` (n_runs, p) in place."""
        first = self._groups.first
        if first is None or k < first:
            return
        for code, on, onset in self._groups.active(k):
            j = self.index[on]
            val = y[on, j]
            if code == 3:  # stuck: the reading at the onset, held
                start = onset == k
                if start.any():
                    self.held[on[start]] = val[start]
                y[on, j] = self.held[on]
            elif code == 1:  # bias
                y[on, j] = val + self.mag[on]
            elif code == 2:  # drift
                y[on, j] = val + self.mag[on] * ((k - onset) * self.dt)
            elif code == 4 and self.noise is not None:  # noise
                y[on, j] = val + self.mag[on] * self.noise[k, on]


class ActuatorFaults:
    """Vectorised actuator-segment faults of a batch of runs (at most one per run).

    ``segment`` is the flat index of the faulty segment in the batch's segment layout (-1 none).
    """

    def __init__(self, segment, kind, onset_step, magnitude, limit) -> None:
        self.seg = np.asarray(segment, dtype=int)
        self.kind = np.asarray(kind, dtype=int)
        self.onset = np.asarray(onset_step, dtype=int)
        self.mag = np.asarray(magnitude, dtype=float)
        self.limit = np.asarray(limit, dtype=float)  # per flat segment [rad]
        self.rows = np.nonzero(self.seg >= 0)[0]
        self.held = np.zeros(len(self.seg))
        # hard-over stop of each row, on the side of the magnitude's sign
        self.hard = np.zeros(len(self.seg))
        r = self.rows
        self.hard[r] = np.where(self.mag[r] < 0, -1.0, 1.0) * self.limit[self.seg[r]]
        self._groups = _OnsetGroups(self.rows, self.kind, self.onset)

    def apply(self, k: int, command: np.ndarray, output: np.ndarray) -> None:
        """Turn healthy segment outputs into faulty ones in place.

        ``command`` (n_runs, S) is the segment command; ``output`` the healthy output, changed in
        place. A hard-over goes to the segment's stop on the side of the magnitude's sign.
        """
        first = self._groups.first
        if first is None or k < first:
            return
        for code, on, onset in self._groups.active(k):
            s = self.seg[on]
            if code == 3:  # stuck: the output at the onset, held
                start = onset == k
                if start.any():
                    self.held[on[start]] = output[on[start], s[start]]
                output[on, s] = self.held[on]
            elif code == 1:  # bias
                output[on, s] = output[on, s] + self.mag[on]
            elif code == 5:  # float
                output[on, s] = 0.0
            elif code == 6:  # loss of effectiveness
                output[on, s] = self.mag[on] * output[on, s]
            elif code == 7:  # hard-over
                output[on, s] = self.hard[on]
