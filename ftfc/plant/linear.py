"""The linear plant of the batch driver, compiled: ``x[k+1] = Ad x[k] + Bd u_eff[k]``, ``y = C x``.

``Ad, Bd`` are the zero-order-hold discretisation of the continuous model
(:func:`ftfc.core.models.zoh`); the channel input ``u_eff`` is the sum of the channel's
actuator outputs (the paper's Figure 3). State vectors live in a flat float array at offsets,
as in :mod:`ftfc.plant.actuators`.
"""

from __future__ import annotations

from ftfc.core.jit import jit

__all__ = ["plant_outputs", "plant_update"]


@jit(inline="always")
def plant_outputs(C, s, o_x, b, o_y):
    """``b[o_y:] = C s[o_x:]`` (the true outputs, deviations from trim)."""
    p, n = C.shape
    for i in range(p):
        acc = 0.0
        for j in range(n):
            acc += C[i, j] * s[o_x + j]
        b[o_y + i] = acc


@jit(inline="always")
def plant_update(Ad, Bd, s, o_x, o_xn, seg, o_seg, ch_of, o_ch, S):
    """One sample: ``x = Ad x + Bd u_eff`` with ``u_eff[c]`` the sum of the segment outputs
    ``seg[o_seg:]`` of channel ``c`` (``ch_of[o_ch + i]``: the channel of segment i); ``s[o_xn:]``
    is scratch of the state's size."""
    n = Ad.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Ad[i, j] * s[o_x + j]
        for k in range(S):
            acc += Bd[i, ch_of[o_ch + k]] * seg[o_seg + k]
        s[o_xn + i] = acc
    for i in range(n):
        s[o_x + i] = s[o_xn + i]
