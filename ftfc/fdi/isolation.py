"""Isolation: which fault a fired pattern or a residual direction names (compiled).

Two families of rule, both against the signature table of the banks
(:class:`ftfc.fdi.signature.SignatureTable`):

* **pattern** (:func:`match_pattern`): the fired residuals equal a fault's row. ``strict``: the
  whole row; ``bankwise``: the fault's own bank must equal its row (eq. 22 for a sensor fault,
  eq. 27 for an actuator fault) and the other bank's residuals insensitive to it must be
  quiet. A pattern consistent with two faults isolates neither; a quiet pattern isolates
  nothing.
* **directional** (:func:`decide_direction`): over a decision window, the largest residual
  norms relative to their thresholds point in some direction; the fault whose expected
  response (its unit-step residual peaks, ``step_peak``) points the same way is isolated,
  vetted by the hardware monitors (an actuator channel is a candidate only while its position
  monitor flags it; with the sensor-pair comparison on, a sensor only while its primary and
  redundant readings disagree).

Faults already handled (isolated and accommodated) are never candidates again.
"""

from __future__ import annotations

import numpy as np

from ftfc.core.jit import jit

__all__ = ["RULE_CODES", "match_pattern", "direction_cosines", "decide_direction",
           "MIN_COSINE", "MARGIN", "SINGLE_CANDIDATE_MIN_COSINE"]

#: Isolation rules as compiled codes.
RULE_CODES = {"bankwise": 0, "strict": 1, "directional": 2}
#: Directional rule: the cosine a winner needs, and its lead over the next.
MIN_COSINE = 0.9
MARGIN = 0.02
#: Directional rule with both monitors on: the cosine that suffices for the only candidate the
#: monitors leave (against :data:`MIN_COSINE` for a winner among several).
SINGLE_CANDIDATE_MIN_COSINE = 0.5


@jit
def match_pattern(pattern, sensitive, own, strict, handled):
    """Index of the one unhandled fault consistent with ``pattern`` (n_res,), -1 if none or
    several are, or if nothing fired. ``sensitive`` and ``own`` (n_f x n_res, flat row-major):
    the signature table and whether a residual belongs to the fault's own bank."""
    n_r = pattern.size
    n_f = sensitive.size // n_r
    quiet = True
    for r in range(n_r):
        if pattern[r] != 0.0:
            quiet = False
    if quiet:
        return -1
    found, n_found = -1, 0
    for f in range(n_f):
        if handled[f] != 0.0:
            continue
        ok = True
        for r in range(n_r):
            fr = pattern[r] != 0.0
            s = sensitive[f * n_r + r] != 0.0
            if strict or own[f * n_r + r] != 0.0:
                if fr != s:
                    ok = False
                    break
            elif fr and not s:
                ok = False
                break
        if ok:
            found = f
            n_found += 1
    return found if n_found == 1 else -1


@jit
def direction_cosines(ratio, step_peak, threshold, sensitive, cos):
    """Cosine between the observed direction ``ratio`` (norms / thresholds, n_res) and each
    fault's expected one ``step_peak[f] / threshold``, into ``cos`` (n_f,); ``-inf`` where a
    residual structurally insensitive to the fault fired (ratio >= 1), against eq. (22)/(27).
    ``step_peak`` and ``sensitive``: n_f x n_res, flat row-major."""
    n_r = ratio.size
    n_f = sensitive.size // n_r
    nr2 = 0.0
    for r in range(n_r):
        nr2 += ratio[r] * ratio[r]
    norm_r = np.sqrt(nr2)
    if norm_r == 0.0:
        norm_r = 1.0
    for f in range(n_f):
        dot, ne2 = 0.0, 0.0
        allowed = True
        for r in range(n_r):
            e = step_peak[f * n_r + r] / threshold[r]
            dot += ratio[r] * e
            ne2 += e * e
            if ratio[r] >= 1.0 and sensitive[f * n_r + r] == 0.0:
                allowed = False
        norm_e = np.sqrt(ne2)
        if norm_e == 0.0:
            norm_e = 1.0
        cos[f] = dot / norm_r / norm_e if allowed else -np.inf


@jit
def decide_direction(wmax, step_peak, threshold, sensitive, n_sensors, ch_of, mismatch,
                     monitor_threshold, sensor_mismatch, sensor_threshold, use_sensor_monitor,
                     handled, cos):
    """The directional decision at the end of a window; the fault index or -1.

    ``wmax``: the largest norm / threshold of each residual over the window. A clear winner
    (cosine >= :data:`MIN_COSINE`, ahead of the next by :data:`MARGIN`) is isolated. With the
    sensor comparison on, a candidate left alone by both monitors is isolated from a cosine of
    :data:`SINGLE_CANDIDATE_MIN_COSINE` on. When a flagged actuator channel and a sensor are
    within the margin of each other, the flagged channel is taken (a sensor fault leaves the
    actuators healthy); any other tie isolates nothing. ``cos`` (n_f,) is work space.
    """
    n_f = cos.size
    direction_cosines(wmax, step_peak, threshold, sensitive, cos)
    for f in range(n_f):
        if handled[f] != 0.0:
            cos[f] = -np.inf
        elif f >= n_sensors:  # an actuator channel only while its monitor flags one of its actuators
            flagged = False
            for s in range(ch_of.size):
                if ch_of[s] == f - n_sensors and mismatch[s] > monitor_threshold:
                    flagged = True
            if not flagged:
                cos[f] = -np.inf
        elif use_sensor_monitor and sensor_mismatch[f] <= sensor_threshold[f]:
            cos[f] = -np.inf  # a sensor only while its pair disagrees
    best, second, i_best, n_left, i_left = -np.inf, -np.inf, -1, 0, -1
    for f in range(n_f):
        c = cos[f]
        if np.isfinite(c):
            n_left += 1
            i_left = f
        if c > best:
            second = best
            best, i_best = c, f
        elif c > second:
            second = c
    if best >= MIN_COSINE and best - second >= MARGIN:
        return i_best
    if use_sensor_monitor and n_left == 1 and best >= SINGLE_CANDIDATE_MIN_COSINE:
        return i_left  # both monitors vetted every hypothesis and left one
    if not best >= MIN_COSINE:
        return -1
    act, n_act = -1, 0
    for f in range(n_sensors, n_f):
        if cos[f] >= best - MARGIN:
            act = f
            n_act += 1
    return act if n_act == 1 else -1
