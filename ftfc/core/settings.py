"""Settings of the run-time evaluation and accommodation: plain frozen data.

They live apart from the algorithms (:mod:`ftfc.fdi.evaluation`, :mod:`ftfc.ftc.accommodation`)
so that a design (:class:`ftfc.ftc.closed_loop.ClosedLoopDesign`) can carry them without
importing any run-time code.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ftfc.core.errors import ScenarioError

__all__ = ["EvaluationSettings", "AccommodationSettings"]


@dataclass(frozen=True)
class EvaluationSettings:
    """Thresholds and evaluation options.

    Parameters
    ----------
    thresholds : mapping of residual name to float
        Threshold of each residual norm [residual unit].
    persistence : int
        Consecutive samples at or above threshold before a residual fires (default 1, as the
        paper).
    filter_tau_s : float
        Time constant of the first-order low-pass filter on the residual vectors [s]; 0 = off.
    isolation_persistence : int
        Consecutive samples the same signature must match before the fault counts as isolated.
    isolation_rule : {"bankwise", "strict", "directional"}
        How a pattern is matched against the signature table (:func:`ftfc.fdi.isolation.match_pattern`),
        or, ``"directional"``, the residual direction over the decision window against each
        fault's expected one (:func:`ftfc.fdi.isolation.decide_direction`).
    isolation_window_s : float
        0 (default, the paper): isolate on the pattern of one sample (held for
        ``isolation_persistence`` samples). > 0: the first detection opens a decision window of
        this length; the pattern isolated against is every residual that fired at some sample
        in the window. Residuals of one fault respond at different speeds (a bias jumps in one
        and creeps up in another), so the union over a window shows the whole signature where a
        single sample may show only part of it.
    adaptive_k : float
        0 (default): fixed thresholds. > 0: adaptive thresholds, residual i is tested against
        ``max(T_i, adaptive_k * rms_i)`` with ``rms_i`` the moving RMS of its norm (exponential
        mean of the squared norm over ``adaptive_tau_s``): the threshold follows the residual
        floor that turbulence raises, never below the calibrated one.
    adaptive_tau_s : float
        Time constant of that moving mean square [s] (> 0).
    cusum : bool
        Also run a one-sided CUSUM on every residual norm (Page 1954) beside the instantaneous
        test: ``g_i = max(0, g_i + dt (|r_i| / T_i - cusum_reference))`` (``T_i`` the threshold
        in use: the adaptive one when adaptive thresholds are on), fired while
        ``g_i >= cusum_h[i]`` (threshold-seconds), reset at the start and after a
        reconfiguration (:func:`ftfc.fdi.evaluation.accumulate`).
    cusum_reference : float
        The CUSUM's reference (drift) level as a fraction of the threshold, in (0, 1]: a norm
        held above it accumulates; fault-free norms below it do not.
    cusum_h : mapping of residual name to float, optional
        The CUSUM decision level per residual [threshold-seconds] (from ``ftfc calibrate
        --cusum``, or one value for all given in the scenario).
    """

    thresholds: Mapping[str, float]
    persistence: int = 1
    filter_tau_s: float = 0.0
    isolation_persistence: int = 1
    isolation_rule: str = "bankwise"
    isolation_window_s: float = 0.0
    adaptive_k: float = 0.0
    adaptive_tau_s: float = 10.0
    cusum: bool = False
    cusum_reference: float = 0.5
    cusum_h: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.adaptive_k) and self.adaptive_k >= 0):
            raise ScenarioError(f"adaptive_k {self.adaptive_k} must be >= 0 (0 = fixed thresholds)")
        if not (np.isfinite(self.adaptive_tau_s) and self.adaptive_tau_s > 0):
            raise ScenarioError(f"adaptive_tau_s {self.adaptive_tau_s} must be > 0")
        if not (np.isfinite(self.cusum_reference) and 0 < self.cusum_reference <= 1):
            raise ScenarioError(f"cusum_reference {self.cusum_reference} must be in (0, 1] "
                                "(a fraction of the threshold)")
        if self.cusum_h is not None:
            for name, v in self.cusum_h.items():
                if not (v > 0):
                    raise ScenarioError(f"CUSUM level of {name} is {v}; give a positive number")
            object.__setattr__(self, "cusum_h", dict(self.cusum_h))
        for name, v in self.thresholds.items():
            if not (np.isfinite(v) and v > 0):
                raise ScenarioError(f"threshold of {name} is {v}; give a positive number")
        if int(self.persistence) != self.persistence or self.persistence < 1:
            raise ScenarioError(f"persistence {self.persistence} must be a whole number >= 1")
        if int(self.isolation_persistence) != self.isolation_persistence or self.isolation_persistence < 1:
            raise ScenarioError(
                f"isolation_persistence {self.isolation_persistence} must be a whole number >= 1")
        if not (np.isfinite(self.isolation_window_s) and self.isolation_window_s >= 0):
            raise ScenarioError(f"isolation_window_s {self.isolation_window_s} must be >= 0")
        if self.isolation_rule not in ("bankwise", "strict", "directional"):
            raise ScenarioError(f"isolation_rule {self.isolation_rule!r}: use 'bankwise', "
                                "'strict' or 'directional'")
        if self.isolation_rule == "directional" and self.isolation_window_s <= 0:
            raise ScenarioError("isolation_rule 'directional' decides over a window: give "
                                "isolation_window_s > 0")
        if not (np.isfinite(self.filter_tau_s) and self.filter_tau_s >= 0):
            raise ScenarioError(f"filter_tau_s {self.filter_tau_s} must be >= 0 (0 = no filter)")
        object.__setattr__(self, "thresholds", dict(self.thresholds))

    def vector(self, names: Sequence[str]) -> np.ndarray:
        """Thresholds in the order of ``names``; a missing one is a :class:`ScenarioError`."""
        missing = [n for n in names if n not in self.thresholds]
        if missing:
            raise ScenarioError(f"no threshold for residual(s) {missing}; give one per residual")
        return np.array([self.thresholds[n] for n in names], dtype=float)

    def cusum_vector(self, names: Sequence[str]) -> np.ndarray:
        """The CUSUM decision levels in the order of ``names`` [threshold-seconds]; infinite
        (never fires) when the CUSUM is off; a missing one is a :class:`ScenarioError`."""
        if not self.cusum:
            return np.full(len(names), np.inf)
        h = self.cusum_h or {}
        missing = [n for n in names if n not in h]
        if missing:
            raise ScenarioError(f"evaluation.cusum is on but there is no CUSUM level for "
                                f"residual(s) {missing}; calibrate it (`ftfc calibrate SCENARIO "
                                "--runs N --cusum`) or give evaluation.cusum_h_s")
        return np.array([h[n] for n in names], dtype=float)


@dataclass(frozen=True)
class AccommodationSettings:
    """Options of the reconfiguration.

    Parameters
    ----------
    enabled : bool
        False: detect and isolate, but never reconfigure (to see the unaccommodated fault).
    settle_s : float
        Residuals are ignored for this long after a reconfiguration [s]: about five time
        constants of the slowest observer pole lets the observers forget the faulty signal.
    monitor_tau_s : float
        Time constant of the smoothed actuator position mismatch [s].
    monitor_threshold_rad : float
        Smoothed mismatch above which an actuator counts as misbehaving [rad of its
        contribution to the effective deflection]. Used to name the failed actuator of an
        isolated channel and, with the ``"directional"`` rule, to decide between a sensor and
        an actuator fault whose residual directions the banks cannot tell apart.
    sensor_monitor_threshold : tuple of float, optional
        Per sensor, the smoothed ``|primary - redundant|`` above which the pair disagrees
        [output units] (same time constant as the actuator monitor). With the
        ``"directional"`` rule a sensor is then a candidate only while its pair disagrees, as
        an actuator channel is only while its position monitor flags it: the hardware
        redundancy the paper assumes for switching, used as evidence for isolation. None (the
        default): the comparison is not used.
    sensor_pair_detection : bool
        With ``sensor_monitor_threshold``: a pair that disagrees is itself a detection and
        isolates its sensor, without waiting for the residuals (a duplex comparison monitor;
        turbulence moves both sensors of a pair alike, so it does not raise the comparison's
        floor). Which of the two failed is voted by analytical redundancy: the estimate of that
        output by the sensor bank's observer that does not use it, whichever reading lies
        closer over the disagreement is kept (:func:`ftfc.fdi.isolation.pair_vote`). False (the
        default): the residuals alone detect.
    actuator_monitor_detection : bool
        The actuator position monitor as a detector: an actuator whose smoothed mismatch
        exceeds ``monitor_threshold_rad`` detects, isolates its channel and is switched off at
        once (its channel's others take over), as fly-by-wire actuator monitors do, without
        waiting for the residuals. The measured surface positions are exact in this testbed, so
        the threshold covers only the healthy actuator model's mismatch; a real one must also
        cover the position sensors' errors. False (the default): the monitor only names the
        failed actuator of a channel the residuals isolated.
    pair_vote_s : float
        The shortest vote [s]: the pair's sensor is isolated no earlier than this after the
        disagreement began (and not before the disagreement is plainly larger than the
        estimate's own error).
    """

    enabled: bool = True
    settle_s: float = 0.5
    monitor_tau_s: float = 0.2
    monitor_threshold_rad: float = 0.0035
    sensor_monitor_threshold: tuple[float, ...] | None = None
    sensor_pair_detection: bool = False
    pair_vote_s: float = 0.2
    actuator_monitor_detection: bool = False
