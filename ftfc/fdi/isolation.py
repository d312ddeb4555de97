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

Beside them, by option, the sensor pairs themselves (:func:`pair_vote`): a pair that disagrees
is a detection, and which of its two sensors failed is voted by in-line tests of each reading
against its own past (a freeze; a step off its trend, which is the sensor's, not the
aircraft's), else by analytical redundancy.

Faults already handled (isolated and accommodated) are never candidates again.
"""

from __future__ import annotations

import numpy as np

from ftfc.core.jit import jit

__all__ = ["RULE_CODES", "match_pattern", "direction_cosines", "decide_direction",
           "MIN_COSINE", "MARGIN", "SINGLE_CANDIDATE_MIN_COSINE", "pair_vote", "PAIR_MARGIN",
           "STEP_LEVEL_GAIN", "STEP_TREND_GAIN", "STEP_MARGIN", "STEP_LEARN",
           "step_innovation", "STEP_SLOTS", "PAIR_STEP_WIDTH", "PAIR_STEP_RECORD",
           "pair_step_state"]

#: Isolation rules as compiled codes.
RULE_CODES = {"bankwise": 0, "strict": 1, "directional": 2}
#: Directional rule: the cosine a winner needs, and its lead over the next.
MIN_COSINE = 0.9
MARGIN = 0.02
#: Directional rule with both monitors on: the cosine that suffices for the only candidate the
#: monitors leave (against :data:`MIN_COSINE` for a winner among several).
SINGLE_CANDIDATE_MIN_COSINE = 0.5


@jit(inline="always")  # into the supervisor, see ftfc.ftc.accommodation.supervise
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


#: The estimate's error band: this many times the RMS of its own fault-free error. A reading
#: inside it agrees with the estimate, one outside does not.
PAIR_MARGIN = 3.0
#: The step test's predictor of each reading (Holt's linear trend, per sample): level and
#: trend gains. A reading that steps leaves its own prediction by the step; a healthy one
#: keeps to its trend (an aircraft's rates and angles cannot step within one sample).
STEP_LEVEL_GAIN = 0.3
STEP_TREND_GAIN = 0.1
#: The step test's margin: the difference of the two readings' smoothed squared innovations,
#: each in units of its own fault-free innovation variance, over the smaller of the two (at
#: least 1), that names the reading that stepped: twice the smoothed log-likelihood ratio of
#: the two hypotheses per sample, in units of the innovations' present variance, so that a
#: motion of the aircraft that both readings see (a manoeuvre's onset) does not count.
STEP_MARGIN = 1.5
#: The step test starts after this many of its smoothing time constants (``pair_vote_s``):
#: before, its readings' innovation variance is a mean of too few samples.
STEP_LEARN = 10.0
#: The in-line tests' state of one reading (:func:`step_innovation`), each slot a block of
#: ``n`` (all the readings, the primaries first): level, trend, innovation mean square,
#: smoothed normalised square, last reading, samples unchanged.
STEP_SLOTS = ("level", "trend", "ms", "q", "last", "same")
_LEVEL, _TREND, _MS, _Q, _LAST, _SAME = range(len(STEP_SLOTS))
#: The in-line tests' state, per pair (:func:`step_innovation`, :func:`pair_vote`): the slots
#: of its two readings, then the record from :data:`PAIR_STEP_RECORD` (largest statistic before
#: the onset, at the first disagreement, where it last parted).
PAIR_STEP_RECORD = 2 * len(STEP_SLOTS)
PAIR_STEP_WIDTH = PAIR_STEP_RECORD + 3


def pair_step_state(p: int) -> np.ndarray:
    """The in-line tests' initial state for ``p`` pairs (no first disagreement yet: -1)."""
    st = np.zeros(PAIR_STEP_WIDTH * p)
    st[(PAIR_STEP_RECORD + 1) * p:(PAIR_STEP_RECORD + 2) * p] = -1.0
    return st


@jit(inline="always")
def step_innovation(k, b, y, o_st, r, n, a_ms, a_q, agree, L=1, l=0):
    """One sample of the in-line tests for reading ``r`` of ``n`` (value ``y``). The step
    test: its innovation against its linear-trend prediction (:data:`STEP_LEVEL_GAIN`,
    :data:`STEP_TREND_GAIN`), whose mean square is tracked while its pair agrees (``agree``;
    ``a_ms``, the plain mean over the first samples) and whose square is smoothed in units of
    it (``a_q``; about 1 in fault-free flight, above 1 where the reading leaves its own trend;
    held at 1 over the first :data:`STEP_LEARN` time constants, while the variance is learnt).
    The freeze test: the number of samples the reading has not changed at all. The state
    ``b[o_st:]`` holds, n each: levels, trends, mean squares, smoothed squares, the last
    readings and their unchanged counts (:data:`STEP_SLOTS`). Of lane ``l`` of ``L`` (value
    ``i`` of the vector at ``o`` is ``b[(o + i) * L + l]``; ``L = 1``: one run)."""
    lvl, trend, o_ms = o_st + _LEVEL * n + r, o_st + _TREND * n + r, o_st + _MS * n + r
    o_q, last, same = o_st + _Q * n + r, o_st + _LAST * n + r, o_st + _SAME * n + r
    if k == 0:
        b[lvl * L + l], b[trend * L + l], b[o_ms * L + l] = y, 0.0, 0.0
        b[o_q * L + l], b[last * L + l], b[same * L + l] = 1.0, y, 0.0
        return
    pred = b[lvl * L + l] + b[trend * L + l]
    e = y - pred
    ms = b[o_ms * L + l]
    if k * a_q > STEP_LEARN and ms > 0.0:  # the innovations' variance learnt: a statistic
        b[o_q * L + l] += a_q * (e * e / ms - b[o_q * L + l])
    if agree:
        a = a_ms if a_ms > 1.0 / k else 1.0 / k
        b[o_ms * L + l] += a * (e * e - ms)
    b[lvl * L + l] = pred + STEP_LEVEL_GAIN * e
    b[trend * L + l] += STEP_LEVEL_GAIN * STEP_TREND_GAIN * e
    b[same * L + l] = b[same * L + l] + 1.0 if y == b[last * L + l] else 0.0
    b[last * L + l] = y


@jit(inline="always")
def pair_vote(k, b, o_yp, o_yr, o_yu, o_z, o_smism, o_sthr, o_vote_p, o_vote_r, o_vote_n,
              o_est_ms, o_est, o_has, o_handled, o_st, p, nz, n_min, a_ms, a_v, active, fresh,
              before, L=1, l=0):
    """The sensor pairs as a detector, voted by a step test and by analytical redundancy;
    returns ``(pair, primary, new)``: the pair whose vote is decided this sample (-1: none)
    and whether it blames the primary (1.0) or the redundant sensor (0.0), and the pair whose
    disagreement began this sample (-1: none), a detection.

    Readings ``b[o_yp:]``, ``b[o_yr:]`` (primary, redundant) and those in use ``b[o_yu:]``
    (p each), the observers' state ``b[o_z:]`` (nz, before this sample's update). A pair not
    yet handled (``b[o_handled:]``, the signature's sensor faults first) whose smoothed
    disagreement ``b[o_smism:]`` exceeds its threshold ``b[o_sthr:]`` while ``active``
    (outside a settling time), or of which one reading is frozen (unchanged over ``n_min``
    samples, see below) while the other is not, disagrees.

    Which of the two failed, first by the in-line tests of each reading against its own past:
    its innovation against its own linear-trend prediction, squared and smoothed (``a_v``)
    in units of its fault-free variance, and the samples it has not changed at all
    (:func:`step_innovation`, state ``b[o_st:]``, 15p: the primaries' readings first). A
    reading unchanged over the last ``n_min`` samples while the other's is not has frozen (no
    motion, no noise: a stuck sensor, stale data) and is blamed at once; else, neither
    frozen, once the disagreement has lasted ``n_min`` samples (a freeze before it is then
    seen), a difference of the two smoothed squared innovations, over the smaller (at least
    1), of at least :data:`STEP_MARGIN` where the pair parted names the one that stepped (a
    fault that began as a step, a bias or a jump, leaves its reading's prediction while the
    healthy reading keeps to its trend; a motion of the aircraft moves both alike; a frozen
    reading beside a moving one also parts them so, and the freeze is seen first). For the
    record (the margin's measure), ``b[o_st + 12p:]`` holds each pair's largest absolute
    difference while it agrees outside a settling time ``before`` the fault's onset (a
    flag), ``b[o_st + 13p:]`` the absolute difference at the first sample of its first
    disagreement (-1: none yet) and ``b[o_st + 14p:]`` the signed one where it last parted.

    Otherwise (a drift: no step, no freeze) by analytical redundancy: ``y_hat``,
    the output's estimate without its own sensor (row i of ``b[o_est:]``, (p, p + nz) over
    ``[y; z]``, :func:`ftfc.fdi.residuals.output_estimates`; where ``b[o_has + i]`` is 0
    there is none, and not on a sample where the observers restart, ``fresh``). Over the
    disagreement the distances ``|y_p - y_hat|`` and ``|y_r - y_hat|`` are smoothed
    (``a_v``, from their first values, ``b[o_vote_p:]`` and ``b[o_vote_r:]``, -1 before: an
    estimate that was off a while ago does not weigh on the vote now), the samples counted in
    ``b[o_vote_n:]``.
    While the pair agrees, the estimate's error against the reading in use is tracked as a
    moving mean square ``b[o_est_ms:]`` (``a_ms``; the plain mean over the first samples).
    The vote is decided once it has lasted ``n_min`` samples and one reading's smoothed
    distance lies inside the estimate's error band (:data:`PAIR_MARGIN` times its RMS error)
    and the other's outside: that one failed. Otherwise (both inside: a fault smaller than the
    estimate's error; both outside: the estimate is off, e.g. in a manoeuvre) the pair has
    detected but not isolated, and waits. Without an estimate: at once, against the primary
    (the one in use, as the air-data monitor). A pair that agrees again starts afresh. Of
    lane ``l`` of ``L``, laid out as in :func:`step_innovation`."""
    n = 2 * p  # the readings: the primaries, then the redundant ones
    o_q, o_same, o_peak = o_st + _Q * n, o_st + _SAME * n, o_st + PAIR_STEP_RECORD * p
    for i in range(p):
        agree = (b[(o_smism + i) * L + l] <= b[(o_sthr + i) * L + l]
                 and (b[(o_same + i) * L + l] >= n_min) == (b[(o_same + p + i) * L + l] >= n_min))
        step_innovation(k, b, b[(o_yp + i) * L + l], o_st, i, n, a_ms, a_v, agree, L, l)
        step_innovation(k, b, b[(o_yr + i) * L + l], o_st, p + i, n, a_ms, a_v, agree, L, l)
    if a_ms < 1.0 / (k + 1.0):
        a_ms = 1.0 / (k + 1.0)
    w = p + nz
    pair, primary, new = -1, 1.0, -1
    for i in range(p):
        yh = 0.0
        valid = b[(o_has + i) * L + l] != 0.0 and not fresh
        if valid:
            row = o_est + i * w
            for j in range(p):
                yh += b[(row + j) * L + l] * b[(o_yu + j) * L + l]
            for j in range(nz):
                yh += b[(row + p + j) * L + l] * b[(o_z + j) * L + l]
        qp, qr = b[(o_q + i) * L + l], b[(o_q + p + i) * L + l]
        q_common = qr if qr < qp else qp
        step = (qp - qr) / (q_common if q_common > 1.0 else 1.0)
        p_frozen, r_frozen = b[(o_same + i) * L + l] >= n_min, b[(o_same + p + i) * L + l] >= n_min
        parts = b[(o_smism + i) * L + l] > b[(o_sthr + i) * L + l] or p_frozen != r_frozen
        if b[(o_handled + i) * L + l] != 0.0 or not parts or not active:
            b[(o_vote_p + i) * L + l] = -1.0  # no smoothed distance yet
            b[(o_vote_r + i) * L + l] = -1.0
            b[(o_vote_n + i) * L + l] = 0.0
            if valid:
                e = yh - b[(o_yu + i) * L + l]
                b[(o_est_ms + i) * L + l] += a_ms * (e * e - b[(o_est_ms + i) * L + l])
            if (active and before and b[(o_handled + i) * L + l] == 0.0
                    and abs(step) > b[(o_peak + i) * L + l]):
                b[(o_peak + i) * L + l] = abs(step)
            continue
        if b[(o_vote_n + i) * L + l] == 0.0:
            if new < 0:
                new = i
            if b[(o_peak + p + i) * L + l] < 0.0:
                b[(o_peak + p + i) * L + l] = abs(step)
            # the step test's statistic where the pair parted
            b[(o_peak + 2 * p + i) * L + l] = step
        b[(o_vote_n + i) * L + l] += 1.0
        if valid:
            dp, dr = abs(b[(o_yp + i) * L + l] - yh), abs(b[(o_yr + i) * L + l] - yh)
            if b[(o_vote_p + i) * L + l] < 0.0:
                b[(o_vote_p + i) * L + l], b[(o_vote_r + i) * L + l] = dp, dr
            else:
                b[(o_vote_p + i) * L + l] += a_v * (dp - b[(o_vote_p + i) * L + l])
                b[(o_vote_r + i) * L + l] += a_v * (dr - b[(o_vote_r + i) * L + l])
        if pair >= 0:
            continue
        parted = b[(o_peak + 2 * p + i) * L + l]
        if p_frozen != r_frozen:
            pair, primary = i, 1.0 if p_frozen else 0.0  # the frozen reading
        elif (b[(o_vote_n + i) * L + l] == n_min and not p_frozen and not r_frozen
              and abs(parted) >= STEP_MARGIN):
            pair, primary = i, 1.0 if parted > 0.0 else 0.0  # the reading that stepped
        elif b[(o_has + i) * L + l] == 0.0:
            pair, primary = i, 1.0
        elif b[(o_vote_n + i) * L + l] >= n_min and b[(o_vote_p + i) * L + l] >= 0.0:
            band = PAIR_MARGIN * np.sqrt(b[(o_est_ms + i) * L + l])
            p_in, r_in = b[(o_vote_p + i) * L + l] <= band, b[(o_vote_r + i) * L + l] <= band
            if p_in != r_in:
                pair = i
                primary = 0.0 if p_in else 1.0
    return pair, primary, new
