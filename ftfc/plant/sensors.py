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

from ftfc.core.jit import jit

__all__ = ["measure", "SENSOR_FAULT_CODES"]

#: Sensor fault kinds as compiled codes (0 = none).
SENSOR_FAULT_CODES = {"none": 0, "bias": 1, "drift": 2, "stuck": 3, "noise": 4}


@jit(inline="always")
def measure(k, b, o_true, o_primary, o_redundant, o_held, p, noise, c_noise, noisy, code, j,
            onset, magnitude, fault_noise, dt, redundant=False):
    """Readings of sample ``k``: ``b[o_primary:]`` and ``b[o_redundant:]`` (p each) from the
    true values ``b[o_true:]``.

    ``noise[c_noise:]`` (2p, in this sample's row) holds the scaled noise of the primary then
    the redundant sensors (read only when ``noisy``); the fault (``code``, output ``j``,
    ``onset`` sample, ``magnitude``, ``fault_noise`` the standard-normal draw of this sample
    for a noise fault) acts on primary ``j`` (on the redundant sensor ``j`` when
    ``redundant``; ``code`` 0: no fault here); ``b[o_held]`` keeps a stuck reading.
    """
    for i in range(p):
        y = b[o_true + i]
        if noisy:
            b[o_primary + i] = noise[c_noise + i] + y
            b[o_redundant + i] = noise[c_noise + p + i] + y
        else:
            b[o_primary + i] = y
            b[o_redundant + i] = y
    if code != 0 and k >= onset:
        o = o_redundant if redundant else o_primary
        v = b[o + j]
        if code == 1:  # bias
            b[o + j] = v + magnitude
        elif code == 2:  # drift
            b[o + j] = v + magnitude * ((k - onset) * dt)
        elif code == 3:  # stuck at the reading of the onset sample
            if k == onset:
                b[o_held] = v
            b[o + j] = b[o_held]
        else:  # noise
            b[o + j] = v + magnitude * fault_noise
