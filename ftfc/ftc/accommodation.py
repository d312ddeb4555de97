"""Accommodation: detection, isolation decisions, sensor switching and actuator gain
redistribution (paper section 3.1), compiled for one run.

:func:`supervise` turns each sample's fired-residual pattern into decisions: the first
detection, the isolation (a pattern rule of :mod:`ftfc.fdi.isolation` held for
``isolation_persistence`` samples, or a directional decision at the end of a window opened by
the first detection), and the reconfiguration, which takes effect at the next sample:

* **sensor j isolated**: the controller and both banks switch from the primary to the redundant
  sensor of that variable (the paper assumes every sensor has a redundant twin);
* **actuator channel i isolated**: the observer bank names the *channel* (the n actuators of a
  channel share one column of B, so no residual can tell them apart). The faulty actuator within
  the channel is identified by actuator position monitoring, as fly-by-wire actuator monitors do:
  every actuator's measured position is compared with what a healthy actuator would do with the
  same command; the actuator with the largest smoothed mismatch *above the monitor threshold*
  is declared failed (none above it: the channel is isolated but no healthy actuator is
  switched off). Its gain goes to 0 and the others of the channel to ``1/(n-1)``
  (:func:`redistribute`, ``1/(number left)`` in general).

After a reconfiguration the residuals are ignored for a settling time (the observers'
transient after the switch) and monitoring goes on against the reconfigured system. A fault is
handled at most once: it is never a candidate again, so the configuration cannot chatter and a
second fault can still be isolated. By option a sensor pair that disagrees detects by itself
and, once its analytical vote is decided (:func:`ftfc.fdi.isolation.pair_vote`), isolates its
sensor (:func:`pair_detected`, :func:`pair_isolate`); and an actuator its position monitor
flags can be switched off at once (:func:`monitor_isolate`). The settings are
:class:`ftfc.core.settings.AccommodationSettings`.
"""

from __future__ import annotations

import numpy as np

from ftfc.core.jit import jit
from ftfc.fdi.isolation import decide_direction, match_pattern

__all__ = ["redistribute", "supervise", "supervisor_rest", "pair_detected", "pair_isolate",
           "reconfigured", "monitor_flagged", "monitor_isolate", "SV_FIELDS", "N_SV",
           "SV_DETECTED", "SV_LABEL", "SV_CANDIDATE", "SV_CAND_COUNT", "SV_BLANK_UNTIL",
           "SV_WINDOW_END", "SV_FIRST_DETECTION", "SV_ISOLATION_STEP", "SV_ISOLATED_FAULT",
           "SV_ACCOMMODATION_STEP", "SV_FAILED_SEGMENT", "SV_N_RECONF", "SV_PENDING",
           "SV_IDLE", "SV_QUIET_UNTIL", "SV_UNACCOMMODATED"]

#: The supervisor's scalar state of one run (a float array ``sv``), in this order.
SV_FIELDS = ("detected", "label", "candidate", "cand_count", "blank_until", "window_end",
             "first_detection_step", "isolation_step", "isolated_fault", "accommodation_step",
             "failed_segment", "n_reconfigurations", "pending_restart", "idle", "quiet_until",
             "unaccommodated_fault")
(SV_DETECTED, SV_LABEL, SV_CANDIDATE, SV_CAND_COUNT, SV_BLANK_UNTIL, SV_WINDOW_END,
 SV_FIRST_DETECTION, SV_ISOLATION_STEP, SV_ISOLATED_FAULT, SV_ACCOMMODATION_STEP,
 SV_FAILED_SEGMENT, SV_N_RECONF, SV_PENDING, SV_IDLE, SV_QUIET_UNTIL,
 SV_UNACCOMMODATED) = range(len(SV_FIELDS))
N_SV = len(SV_FIELDS)


def initial_state() -> np.ndarray:
    """The supervisor's scalar state before the first sample."""
    sv = np.zeros(N_SV)
    for i in (SV_LABEL, SV_CANDIDATE, SV_WINDOW_END, SV_FIRST_DETECTION, SV_ISOLATION_STEP,
              SV_ISOLATED_FAULT, SV_ACCOMMODATION_STEP, SV_FAILED_SEGMENT, SV_UNACCOMMODATED):
        sv[i] = -1.0
    sv[SV_IDLE] = 1.0
    return sv


@jit(inline="always")
def redistribute(gains, ch_of, segment):
    """Set a failed actuator's gain to 0 and share its channel among the others, in place.

    With n actuators and one failed the others get ``1/(n-1)`` (section 3.1); a channel with
    no healthy actuator left keeps all gains at 0.
    """
    ch = ch_of[segment]
    gains[segment] = 0.0
    n_left = 0
    for s in range(gains.size):
        if ch_of[s] == ch and gains[s] > 0.0:
            n_left += 1
    for s in range(gains.size):
        if ch_of[s] == ch:
            gains[s] = 1.0 / n_left if gains[s] > 0.0 else 0.0


@jit(inline="always")
def supervisor_rest(k, sv):
    """After :func:`supervise` at sample ``k``: may later samples skip it?

    Sets ``sv[SV_IDLE]`` (a sample on which nothing fires leaves every state as it is) and
    ``sv[SV_QUIET_UNTIL]`` (inside a settling time with a clean state, the samples before it
    change nothing whatever fires; 0 if not).
    """
    clean = (sv[SV_WINDOW_END] < 0.0 and sv[SV_CAND_COUNT] == 0.0 and sv[SV_LABEL] == -1.0
             and sv[SV_DETECTED] == 0.0)
    blanked = sv[SV_BLANK_UNTIL] > k + 1
    sv[SV_IDLE] = 1.0 if clean and not blanked else 0.0
    sv[SV_QUIET_UNTIL] = sv[SV_BLANK_UNTIL] if clean and blanked else 0.0


# inlined into its caller (ftfc.loop.step.decide), as are the other supervisor functions here:
# called, it took 27 array views, each passed as seven words and reference-counted on entry and
# exit (the batch 1.09 x faster inlined, 1,000 paper runs, measured 2026-12-25; the rest 1.03 x)
@jit(inline="always")
def supervise(k, fired, fired_code, norms, threshold, sensitive, own, step_peak, n_sensors,
              ch_of, rule, window_steps, iso_persistence, settle_steps, enabled,
              monitor_threshold, use_sensor_monitor, sensor_threshold, sv, union, wmax,
              handled, gains, switched, mismatch, sensor_mismatch, count, cos):
    """Decide at sample ``k`` from the fired pattern (n_res,); the newly isolated fault or -1.

    ``rule``: :data:`ftfc.fdi.isolation.RULE_CODES`. ``window_steps`` > 0: the first detection
    opens a window of that many samples; the rule decides at its end on the union of what fired
    (pattern rules) or on the largest norm / threshold of each residual (directional).
    ``sensitive``, ``own``, ``step_peak``: the signature table's arrays (n_f x n_res, flat
    row-major). State:
    ``sv`` (:data:`SV_FIELDS`), ``union`` and ``wmax`` (n_res), ``handled`` (n_f), the
    configuration ``gains`` (S) and ``switched`` (p, 1.0 = redundant sensor in use), the
    persistence ``count`` (reset at a reconfiguration). A reconfiguration sets
    ``sv[SV_PENDING]``: the caller restarts the observers at the next sample.
    """
    n_r = norms.size
    active = k >= sv[SV_BLANK_UNTIL]
    detected = fired_code != 0 and active
    sv[SV_DETECTED] = 1.0 if detected else 0.0
    if detected and sv[SV_FIRST_DETECTION] < 0.0:
        sv[SV_FIRST_DETECTION] = k
    idx = -1
    if window_steps > 0:
        if detected and sv[SV_WINDOW_END] < 0.0:  # open a window
            sv[SV_WINDOW_END] = k + window_steps
            for r in range(n_r):
                union[r] = 0.0
                wmax[r] = 0.0
        is_open = sv[SV_WINDOW_END] >= 0.0 and active
        if is_open:
            for r in range(n_r):
                if fired[r] != 0.0:
                    union[r] = 1.0
                q = norms[r] / threshold[r]
                if q > wmax[r]:
                    wmax[r] = q
        if not active:
            for r in range(n_r):
                union[r] = 0.0
            sv[SV_WINDOW_END] = -1.0
        deciding = sv[SV_WINDOW_END] >= 0.0 and k >= sv[SV_WINDOW_END]
        if rule == 2:
            if deciding:
                idx = decide_direction(wmax, step_peak, threshold, sensitive, n_sensors, ch_of,
                                       mismatch, monitor_threshold, sensor_mismatch,
                                       sensor_threshold, use_sensor_monitor, handled, cos)
            sv[SV_LABEL] = idx
        else:
            m = match_pattern(union, sensitive, own, rule == 1, handled)
            sv[SV_LABEL] = m if is_open else -1
            if deciding:
                idx = m
        if deciding:
            sv[SV_WINDOW_END] = -1.0
        isolate = idx >= 0
    else:
        if active:
            idx = match_pattern(fired, sensitive, own, rule == 1, handled)
        sv[SV_LABEL] = idx
        if idx >= 0 and idx == sv[SV_CANDIDATE]:
            sv[SV_CAND_COUNT] += 1.0
        else:
            sv[SV_CAND_COUNT] = 1.0 if idx >= 0 else 0.0
        sv[SV_CANDIDATE] = idx
        isolate = sv[SV_CAND_COUNT] >= iso_persistence
    if not isolate or idx < 0 or handled[idx] != 0.0:
        return -1
    if sv[SV_ISOLATED_FAULT] < 0.0:
        sv[SV_ISOLATED_FAULT] = idx
        sv[SV_ISOLATION_STEP] = k
    handled[idx] = 1.0
    if not enabled:
        return idx
    if idx < n_sensors:
        if switched[idx] != 0.0:
            return idx  # no redundant sensor left for this variable
        switched[idx] = 1.0
    else:
        ch = idx - n_sensors
        n_healthy, seg, worst = 0, -1, monitor_threshold
        for s in range(gains.size):
            if ch_of[s] == ch and gains[s] > 0.0:
                n_healthy += 1
                if mismatch[s] > worst:
                    seg, worst = s, mismatch[s]
        if n_healthy <= 1:
            return idx  # no healthy actuator left to take over
        if seg < 0:
            sv[SV_UNACCOMMODATED] = idx  # no actuator flagged by its position monitor
            return idx
        switch_off(k, seg, ch_of, settle_steps, sv, gains, count)
        return idx
    reconfigured(k, sv, settle_steps, count)
    return idx


@jit(inline="always")
def reconfigured(k, sv, settle_steps, count):
    """A reconfiguration decided at sample ``k`` acts from the next: the accommodation step
    (the first), the count, the settling time, the observers' restart, no window open, the
    persistence counts reset."""
    if sv[SV_ACCOMMODATION_STEP] < 0.0:
        sv[SV_ACCOMMODATION_STEP] = k + 1
    sv[SV_N_RECONF] += 1.0
    sv[SV_BLANK_UNTIL] = k + 1 + settle_steps
    sv[SV_PENDING] = 1.0
    sv[SV_WINDOW_END] = -1.0
    for r in range(count.size):
        count[r] = 0.0


@jit(inline="always")
def monitor_flagged(b, o_gains, o_handled_ch, o_mism, ip, o_ch, S, threshold, L=1, l=0):
    """The first actuator still in use (``b[o_gains:]``), of a channel not yet handled
    (``b[o_handled_ch + channel]``), whose smoothed position mismatch ``b[o_mism:]`` exceeds
    ``threshold``: its index, or -1 (``ip[o_ch + s]``: the channel of actuator ``s``). Of lane
    ``l`` of ``L`` (value ``i`` of the vector at ``o`` is ``b[(o + i) * L + l]``)."""
    for s in range(S):
        if (b[(o_gains + s) * L + l] > 0.0 and b[(o_handled_ch + ip[o_ch + s]) * L + l] == 0.0
                and b[(o_mism + s) * L + l] > threshold):
            return s
    return -1


@jit(inline="always")
def switch_off(k, seg, ch_of, settle_steps, sv, gains, count):
    """Actuator ``seg`` failed: its gain to 0 and its channel's others' to ``1/(n-1)``
    (:func:`redistribute`), the first failed segment on record, the reconfiguration from the
    next sample (:func:`reconfigured`)."""
    redistribute(gains, ch_of, seg)
    if sv[SV_FAILED_SEGMENT] < 0.0:
        sv[SV_FAILED_SEGMENT] = seg
    reconfigured(k, sv, settle_steps, count)


@jit(inline="always")
def monitor_isolate(k, seg, ch_of, n_sensors, settle_steps, enabled, sv, handled, gains, count):
    """Actuator ``seg``'s position monitor flags it at sample ``k`` (``[accommodation]
    actuator_monitor_detection``): a detection, the isolation of its channel's fault and, with
    accommodation on and another actuator of the channel healthy, its gain to 0 and the
    others' to ``1/(n-1)`` (:func:`redistribute`). Returns the channel's fault index."""
    idx = n_sensors + ch_of[seg]
    isolated_by_monitor(k, idx, sv, handled)
    if not enabled:
        return idx
    n_healthy = 0
    for s in range(gains.size):
        if ch_of[s] == ch_of[seg] and gains[s] > 0.0:
            n_healthy += 1
    if n_healthy <= 1:
        return idx  # no healthy actuator left to take over
    switch_off(k, seg, ch_of, settle_steps, sv, gains, count)
    return idx


@jit(inline="always")
def pair_detected(k, sv):
    """A sensor pair disagrees at sample ``k``: a detection (its vote may still be open)."""
    sv[SV_DETECTED] = 1.0
    if sv[SV_FIRST_DETECTION] < 0.0:
        sv[SV_FIRST_DETECTION] = k


@jit(inline="always")
def isolated_by_monitor(k, idx, sv, handled):
    """A hardware monitor (a sensor pair, an actuator's position monitor) detects and isolates
    fault ``idx`` at sample ``k``: the first detection and isolation, if first, and the fault
    handled (never a candidate again)."""
    pair_detected(k, sv)
    sv[SV_LABEL] = idx
    if sv[SV_ISOLATED_FAULT] < 0.0:
        sv[SV_ISOLATED_FAULT] = idx
        sv[SV_ISOLATION_STEP] = k
    handled[idx] = 1.0


@jit(inline="always")
def pair_isolate(k, j, primary_failed, settle_steps, enabled, sv, handled, switched, count):
    """Sensor ``j``'s pair disagrees at sample ``k`` (``[accommodation]
    sensor_pair_detection``) and its vote is decided: the isolation of sensor fault ``j``.
    ``primary_failed`` (the analytical vote): switch to the redundant sensor; else the redundant
    one failed and the primary stays in use (nothing to reconfigure). Either way the pair is
    handled: it is never compared again. Returns ``j``."""
    isolated_by_monitor(k, j, sv, handled)
    if enabled and primary_failed and switched[j] == 0.0:
        switched[j] = 1.0
        reconfigured(k, sv, settle_steps, count)
    return j
