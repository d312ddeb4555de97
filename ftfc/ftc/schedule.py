"""Gain scheduling at run time: the design's constants interpolated on measured air data.

A scheduled design is a grid of point designs over pressure altitude x calibrated airspeed
(each trimmed, linearised and designed: LQR, both banks, signature, thresholds). Why these two:
they are what the air-data sensors measure, the grid of trim points is rectangular in them, and
together they fix the flight condition: KCAS sets the impact pressure, so the dynamic pressure
the B747's lateral forces and moments scale with (exactly at low Mach, within compressibility
above), and altitude with KCAS sets the Mach number its aileron effectiveness is scheduled on
and the true airspeed of the b/2V terms. The designs measured on JSBSim vary mostly with KCAS
(a design 50 KCAS away false-alarms, one 5,000-15,000 ft away at the same KCAS does not), which
a rectangular grid in KCAS resolves directly.

:func:`blend` interpolates every schedulable constant of the step (observer blocks, controller,
restart matrix, trim command, thresholds, expected fault directions) bilinearly between the four
grid nodes around the measured condition, clamped at the grid's edges; the observers' states
are carried over unchanged, so nothing jumps when their matrices change.
"""

from __future__ import annotations

import numpy as np

from ftfc.core.jit import jit

__all__ = ["weights", "blend"]


@jit(inline="always")
def _bracket(axis, o, n, x):
    """Index i and fraction t with x between axis[o + i] and axis[o + i + 1] (clamped)."""
    if n == 1:
        return 0, 0.0
    i = 0
    while i < n - 2 and x > axis[o + i + 1]:
        i += 1
    lo, hi = axis[o + i], axis[o + i + 1]
    t = (x - lo) / (hi - lo)
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    return i, t


@jit(inline="always")
def weights(axes, na, nv, altitude_ft, kcas):
    """The four nodes around ``(altitude_ft, kcas)`` and their bilinear weights.

    ``axes``: the altitudes [ft] then the airspeeds [kt] of the grid (``na`` and ``nv`` of
    them, increasing); node ``i * nv + j`` is altitude ``i``, airspeed ``j``. Returns
    ``(n00, n01, n10, n11, w00, w01, w10, w11)``.
    """
    i, th = _bracket(axes, 0, na, altitude_ft)
    j, tv = _bracket(axes, na, nv, kcas)
    i1 = i + 1 if na > 1 else i
    j1 = j + 1 if nv > 1 else j
    return (i * nv + j, i * nv + j1, i1 * nv + j, i1 * nv + j1,
            (1.0 - th) * (1.0 - tv), (1.0 - th) * tv, th * (1.0 - tv), th * tv)


@jit(inline="always")
def blend(b, o, n, grid, axes, na, nv, altitude_ft, kcas, L=1, l=0):
    """``b[o:o + n]`` = the grid's schedulable constants (rows of ``grid``) interpolated at
    ``(altitude_ft, kcas)``.

    A node the aircraft cannot fly (a row of NaN: untrimmable, e.g. beyond its Mach limit)
    takes no weight: the others of its cell share it in proportion to theirs. A cell with no
    node at all leaves the constants as they are. Into lane ``l`` of ``L`` (value ``i`` at
    ``b[(o + i) * L + l]``; ``L = 1``: one run).
    """
    n00, n01, n10, n11, w00, w01, w10, w11 = weights(axes, na, nv, altitude_ft, kcas)
    if np.isnan(grid[n00, 0]):
        w00 = 0.0
    if np.isnan(grid[n01, 0]):
        w01 = 0.0
    if np.isnan(grid[n10, 0]):
        w10 = 0.0
    if np.isnan(grid[n11, 0]):
        w11 = 0.0
    total = (w00 + w01) + (w10 + w11)
    if total <= 0.0:
        return
    if total != 1.0:
        w00, w01, w10, w11 = w00 / total, w01 / total, w10 / total, w11 / total
    for i in range(n):
        x = 0.0
        if w00 != 0.0:
            x += w00 * grid[n00, i]
        if w01 != 0.0:
            x += w01 * grid[n01, i]
        if w10 != 0.0:
            x += w10 * grid[n10, i]
        if w11 != 0.0:
            x += w11 * grid[n11, i]
        b[(o + i) * L + l] = x
