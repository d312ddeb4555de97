"""Sensors: a primary and a redundant sensor of every measured variable, compiled.

Both sensors of a variable read the true output plus their own white noise (pre-drawn,
seeded, already scaled by the noise standard deviation); a sensor fault acts on the *primary*
(the redundant sensor stays healthy: the paper's redundancy assumption), or, given so, on the
redundant sensor (the primary stays healthy: what a sensor-pair vote must tell apart).

=========  =====================================  ============
kind       effect after onset                     magnitude
=========  =====================================  ============
``bias``   ``y + b``                              b [unit]
``drift``  ``y + c (t - t0)``                     c [unit/s]
``stuck``  ``y(t0)`` held                         unused
``noise``  ``y + s n`` (n seeded standard normal) s [unit]
=========  =====================================  ============

Vectors are a flat float array and offsets into it, as in :mod:`ftfc.plant.actuators`.
"""

from __future__ import annotations

from ftfc.core.jit import jit, put, scratch

__all__ = ["measure", "SENSOR_FAULT_CODES"]

#: Sensor fault kinds as compiled codes (0 = none).
SENSOR_FAULT_CODES = {"none": 0, "bias": 1, "drift": 2, "stuck": 3, "noise": 4}


@jit(inline="always")
def measure(k, b, o_true, o_primary, o_redundant, o_held, p, noise, c_noise, noisy, o_code, o_j,
            o_onset, o_mag, o_red, j0, fault_noise, c_fault, dt, L=1):
    """Readings of sample ``k``: ``b[o_primary:]`` and ``b[o_redundant:]`` (p each) from the
    true values ``b[o_true:]``, for each of ``L`` lanes (runs side by side: value ``i`` of lane
    ``l`` of the vector at offset ``o`` is ``b[(o + i) * L + l]``; ``L = 1``: one run).

    ``noise[c_noise:]`` (2p per lane, in this sample's row, laid out like ``b``) holds the
    scaled noise of the primary then the redundant sensors (read only when ``noisy``). Each
    lane's fault is in its own slots of ``b``: ``o_code`` (0: none), ``o_j`` (the sensor; this
    call's sensors are ``j0 .. j0 + p - 1``), ``o_onset`` (sample), ``o_mag`` (magnitude),
    ``o_red`` (1.0: on the redundant sensor, else on the primary; -1: always the primary),
    and ``fault_noise[c_fault + l]`` the standard-normal draw of this sample for a noise fault;
    ``b[o_held]`` keeps a stuck reading.
    """
    t = scratch()  # read, then write: vector instructions (see ftfc.core.jit.scratch)
    for i in range(p):
        for l in range(L):
            y = b[(o_true + i) * L + l]
            if noisy:
                t[l] = noise[(c_noise + i) * L + l] + y
                t[L + l] = noise[(c_noise + p + i) * L + l] + y
            else:
                t[l] = y
                t[L + l] = y
        put(b, (o_primary + i) * L, t, 0, L)
        put(b, (o_redundant + i) * L, t, 1, L)
    for l in range(L):
        code = int(b[o_code * L + l])
        j = int(b[o_j * L + l]) - j0
        onset = int(b[o_onset * L + l])
        if code == 0 or j < 0 or j >= p or k < onset:
            continue
        redundant = o_red >= 0 and b[o_red * L + l] != 0.0
        at = ((o_redundant if redundant else o_primary) + j) * L + l
        v = b[at]
        magnitude = b[o_mag * L + l]
        if code == 1:  # bias
            b[at] = v + magnitude
        elif code == 2:  # drift
            b[at] = v + magnitude * ((k - onset) * dt)
        elif code == 3:  # stuck at the reading of the onset sample
            if k == onset:
                b[o_held * L + l] = v
            b[at] = b[o_held * L + l]
        else:  # noise
            b[at] = v + magnitude * fault_noise[c_fault + l]
