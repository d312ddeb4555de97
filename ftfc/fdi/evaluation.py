"""Residual evaluation: thresholds and persistence (paper eq. 22 and 27), compiled.

A residual norm (the Euclidean norm of its observer's filtered residual vector, "the length of
its own" as the paper says, :func:`ftfc.fdi.residuals.bank_step`) *fires* when it has been at
or above its threshold for ``persistence`` consecutive samples (1 = the paper's instantaneous
test). The settings are :class:`ftfc.core.settings.EvaluationSettings`. Vectors are a flat float
array and offsets into it (see :mod:`ftfc.plant.actuators` for why).

Two options beside the paper's fixed instantaneous test, both in :func:`accumulate` (run
before :func:`evaluate` every sample):

- **adaptive thresholds**: residual i is tested against ``max(T_i, k * rms_i)``, ``rms_i`` the
  moving RMS of its norm (``ms_i += a (|r_i|^2 - ms_i)``, ``a = 1 - exp(-dt / tau)``), so the
  threshold rises with the residual floor turbulence raises and never falls below the
  calibrated ``T_i``;
- **CUSUM** (E. S. Page, "Continuous inspection schemes", Biometrika 41, 1954; M. Basseville
  and I. V. Nikiforov, *Detection of Abrupt Changes*, 1993, sec. 2.2): the one-sided cumulative
  sum of the norm in units of its threshold in use (``T_i``, or the adaptive one) above a
  reference level ``c``,
  ``g_i = max(0, g_i + dt (|r_i| / T_i - c))`` [threshold-seconds]; residual i also fires while
  ``g_i >= h_i``. A norm held at ``x T_i`` (``x > c``) from zero fires after
  ``h_i / (x - c)`` seconds (rounded up to samples): a small persistent fault the instantaneous
  test never sees (``x < 1``) is detected, a slow one (a drift) earlier than by the threshold.
"""

from __future__ import annotations

import numpy as np

from ftfc.core.jit import fma, jit, put, scratch

__all__ = ["evaluate", "accumulate"]


@jit(inline="always")
def accumulate(b, o_norms, o_threshold, o_eff, o_ms, o_g, o_gpeak, n, adaptive, a_alpha,
               a_k, cusum, c_ref, dt, restart, before_onset, L=1):
    """The adaptive thresholds and the CUSUM of one sample (see the module docstring).

    ``b[o_eff:]`` gets the thresholds :func:`evaluate` tests against (the calibrated
    ``b[o_threshold:]``, or with ``adaptive`` the larger of it and ``a_k`` times the moving RMS
    ``sqrt(b[o_ms:])``); with ``cusum`` the statistics ``b[o_g:]`` are advanced (reset to zero
    first when ``restart``) and their largest value before the fault onset kept in
    ``b[o_gpeak:]``. The CUSUM counts in units of the threshold in use (the adaptive one when
    adaptive thresholds are on). In each of ``L`` lanes (value ``i`` of lane ``l`` at
    ``(o + i) * L + l``); ``restart`` and ``before_onset``: bit ``l`` for lane ``l`` (with one
    lane, a flag).
    """
    for i in range(n):
        for l in range(L):
            x = b[(o_norms + i) * L + l]
            t = b[(o_threshold + i) * L + l]
            if adaptive:
                ms = (o_ms + i) * L + l
                b[ms] += a_alpha * (x * x - b[ms])
                e = a_k * np.sqrt(b[ms])
                t = e if e > t else t
            b[(o_eff + i) * L + l] = t
            if cusum:
                g = 0.0 if (int(restart) >> l) & 1 else b[(o_g + i) * L + l]
                g += dt * (x / t - c_ref)
                g = g if g > 0.0 else 0.0
                b[(o_g + i) * L + l] = g
                gp = (o_gpeak + i) * L + l
                if (int(before_onset) >> l) & 1 and g > b[gp]:
                    b[gp] = g


@jit(inline="always")
def evaluate(b, o_norms, o_threshold, o_count, o_fired, n, persistence, cusum=False, o_g=0,
             o_h=0, L=1, o_code=-1):
    """Threshold and persistence of one sample of ``n`` residual norms; ``b[o_fired:]`` (1.0 /
    0.0) in place, ``b[o_count:]`` counting consecutive samples at or above threshold. With
    ``cusum`` a residual also fires while its CUSUM ``b[o_g + i]`` is at or above its level
    ``b[o_h + i]`` (:func:`accumulate`).

    Returns the fired pattern as an integer code (bit i = residual i fired; 0 = none fired),
    of the last of ``L`` lanes (laid out as in :func:`accumulate`); with ``o_code >= 0`` each
    lane's code is also stored at ``b[o_code * L + l]``. The fired pattern is computed for all
    lanes at once (vector compares, each lane's code a sum of powers of two: exact below 2**53),
    not lane by lane with a branch per residual: 1.11 x on the batch of 1,000 paper runs
    (measured 2026-12-25), the same bits.
    """
    t = scratch()  # read, then write: vector instructions (see ftfc.core.jit.scratch)
    for i in range(n):
        c = (o_count + i) * L
        for l in range(L):
            t[l] = b[c + l] + 1.0 if b[(o_norms + i) * L + l] >= b[(o_threshold + i) * L + l] \
                else 0.0
        put(b, c, t, 0, L)
    for l in range(L):
        t[L + l] = 0.0  # each lane's code, as a sum of powers of two (exact below 2**53)
    for i in range(n):
        bit = float(1 << i)
        c, g, h = (o_count + i) * L, (o_g + i) * L, (o_h + i) * L
        for l in range(L):
            t[l] = 1.0 if b[c + l] >= persistence else 0.0
        if cusum:
            for l in range(L):
                t[l] = 1.0 if b[g + l] >= b[h + l] else t[l]
        for l in range(L):
            t[L + l] = fma(t[l], bit, t[L + l])
        put(b, (o_fired + i) * L, t, 0, L)
    if o_code >= 0:
        put(b, o_code * L, t, 1, L)
    return int(t[2 * L - 1])
