"""Actuator dynamics and actuator faults of every segment, compiled.

The discrete form is JSBSim's ``<actuator>`` (FGActuator): a Tustin lag
``y[k] = ca (c[k] + c[k-1]) + cb y[k-1]`` with ``ca = dt w / (2 + dt w)``,
``cb = (2 - dt w) / (2 + dt w)``, ``w = 1 / lag``, then a rate limit on the lag output, then the
clip of the *output only*: the internal states are not clipped, so a saturated actuator winds up
and comes off its stop late, as JSBSim's does. :func:`actuator_step` is the linear plant's
actuators and, in both plants, the healthy replica the observers and the position monitor
compare against (:mod:`ftfc.loop.step`).

The compiled functions take their vectors as a flat float array and integer offsets into it
(``a[o + i]``): numba reference-counts every array view it passes, which in a per-sample step
would cost more than the arithmetic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftfc.core.actuators import SegmentLayout
from ftfc.core.jit import jit, put, scratch

__all__ = ["ActuatorModel", "actuator_step", "actuator_fault", "ACTUATOR_FAULT_CODES"]

#: Actuator fault kinds as compiled codes (0 = none); see :mod:`ftfc.core.faults`.
ACTUATOR_FAULT_CODES = {"none": 0, "bias": 1, "stuck": 3, "float": 5, "loe": 6, "hardover": 7}


@dataclass(frozen=True)
class ActuatorModel:
    """The per-segment coefficients of :func:`actuator_step` for a layout and sample time.

    Attributes (arrays over the S segments)
    ----------------------------------------
    ca, cb : Tustin lag coefficients (0 where there is no lag) [-]
    has_lag : 1.0 where the segment has a lag
    max_step : largest change of the output in one sample [rad] (inf = no rate limit)
    limit : position limit of the segment's contribution [rad] (channel limit / n)
    ideal : bool, no lag, no rate limit, no position limit anywhere (output = command)
    rate_limited : bool, some segment has a finite rate limit
    """

    ca: np.ndarray
    cb: np.ndarray
    has_lag: np.ndarray
    max_step: np.ndarray
    limit: np.ndarray
    ideal: bool
    rate_limited: bool

    @classmethod
    def from_layout(cls, layout: SegmentLayout, dt: float) -> "ActuatorModel":
        """Coefficients of ``layout``'s actuators at sample time ``dt`` [s]."""
        ch = layout.channel_of
        n = np.asarray(layout.per_channel, dtype=float)[ch]
        lag = np.asarray(layout.lag_s, dtype=float)[ch]
        has_lag = lag > 0
        w = np.where(has_lag, 1.0 / np.where(has_lag, lag, 1.0), 0.0)
        ca = np.where(has_lag, dt * w / (2.0 + dt * w), 0.0)
        cb = np.where(has_lag, (2.0 - dt * w) / (2.0 + dt * w), 0.0)
        max_step = np.asarray(layout.rate_limit, dtype=float)[ch] / n * dt
        ideal = bool(np.all(lag == 0) and np.all(np.isinf(layout.rate_limit))
                     and np.all(np.isinf(layout.limit)))
        return cls(ca, cb, has_lag.astype(float), max_step, layout.segment_limits(), ideal,
                   bool(np.any(np.isfinite(max_step))))


@jit(inline="always")
def actuator_step(c, o_cmd, s, o_state, co, o_coef, n, ideal, rate_limited, L=1):
    """Advance ``n`` segments one sample with commands ``c[o_cmd:]``, in each of ``L`` lanes
    (value ``i`` of lane ``l`` of the vector at ``o`` is ``c[(o + i) * L + l]``, likewise in
    ``s`` and ``co``; ``L = 1``: one run).

    ``s[o_state:]`` holds four vectors of n: the lag input, the lag output, the rate-limited
    output (the states, updated in place) and the clipped output (written). ``co[o_coef:]``
    holds five vectors of n: ``ca``, ``cb``, ``has_lag``, ``max_step``, ``limit``
    (:class:`ActuatorModel`).
    """
    lag_in, lag_out, rate_out, out = o_state, o_state + n, o_state + 2 * n, o_state + 3 * n
    ca, cb, has_lag, max_step, limit = (o_coef, o_coef + n, o_coef + 2 * n, o_coef + 3 * n,
                                        o_coef + 4 * n)
    t = scratch()  # read, then write: vector instructions (see ftfc.core.jit.scratch)
    for i in range(n):
        if ideal:
            for l in range(L):
                t[l] = c[(o_cmd + i) * L + l]
            put(s, (out + i) * L, t, 0, L)
            continue
        for l in range(L):
            x = c[(o_cmd + i) * L + l]
            lo = co[(ca + i) * L + l] * (x + s[(lag_in + i) * L + l]) \
                + co[(cb + i) * L + l] * s[(lag_out + i) * L + l] \
                if co[(has_lag + i) * L + l] != 0.0 else x
            d = lo - s[(rate_out + i) * L + l]
            if rate_limited:
                ms = co[(max_step + i) * L + l]
                d = -ms if d < -ms else (ms if d > ms else d)
            ro = s[(rate_out + i) * L + l] + d
            li = co[(limit + i) * L + l]
            t[l] = x
            t[L + l] = lo
            t[2 * L + l] = ro
            t[3 * L + l] = -li if ro < -li else (li if ro > li else ro)
        put(s, (lag_in + i) * L, t, 0, L)
        put(s, (lag_out + i) * L, t, 1, L)
        put(s, (rate_out + i) * L, t, 2, L)
        put(s, (out + i) * L, t, 3, L)


@jit(inline="always")
def actuator_fault(k, onset, code, seg, magnitude, hard_stop, s, o_out, o_held, L=1, lane=0):
    """Turn the healthy output ``s[o_out + seg]`` of sample ``k`` into the faulty one (of lane
    ``lane`` of ``L``, laid out as in :func:`actuator_step`).

    ``code``: :data:`ACTUATOR_FAULT_CODES`; ``s[o_held]`` keeps a stuck segment's output;
    ``hard_stop``: the hard-over position (the segment's stop on the side of the magnitude's
    sign) [rad]. Nothing happens before ``onset``.
    """
    if code == 0 or k < onset:
        return
    i = (o_out + seg) * L + lane
    h = o_held * L + lane
    if code == 3:  # stuck: the output at the onset, held
        if k == onset:
            s[h] = s[i]
        s[i] = s[h]
    elif code == 1:  # bias
        s[i] = s[i] + magnitude
    elif code == 5:  # float: no output
        s[i] = 0.0
    elif code == 6:  # loss of effectiveness: the fraction `magnitude` is left
        s[i] = magnitude * s[i]
    elif code == 7:  # hard-over
        s[i] = hard_stop
