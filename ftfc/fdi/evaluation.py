"""Residual evaluation: thresholds and persistence (paper eq. 22 and 27), compiled.

A residual norm (the Euclidean norm of its observer's filtered residual vector, "the length of
its own" as the paper says, :func:`ftfc.fdi.residuals.bank_step`) *fires* when it has been at
or above its threshold for ``persistence`` consecutive samples (1 = the paper's instantaneous
test). The settings are :class:`ftfc.core.settings.EvaluationSettings`. Vectors are a flat float
array and offsets into it (see :mod:`ftfc.plant.actuators` for why).
"""

from __future__ import annotations

from ftfc.core.jit import jit

__all__ = ["evaluate"]


@jit(inline="always")
def evaluate(b, o_norms, o_threshold, o_count, o_fired, n, persistence):
    """Threshold and persistence of one sample of ``n`` residual norms; ``b[o_fired:]`` (1.0 /
    0.0) in place, ``b[o_count:]`` counting consecutive samples at or above threshold.

    Returns the fired pattern as an integer code (bit i = residual i fired; 0 = none fired).
    """
    code = 0
    for i in range(n):
        if b[o_norms + i] >= b[o_threshold + i]:
            b[o_count + i] += 1.0
        else:
            b[o_count + i] = 0.0
        if b[o_count + i] >= persistence:
            b[o_fired + i] = 1.0
            code |= 1 << i
        else:
            b[o_fired + i] = 0.0
    return code
