"""The linear plant of the batch driver, compiled: ``x[k+1] = Ad x[k] + Bd u_eff[k]``, ``y = C x``.

``Ad, Bd`` are the zero-order-hold discretisation of the continuous model
(:func:`ftfc.core.models.zoh`); the channel input ``u_eff`` is the sum of the channel's
actuator outputs (the paper's Figure 3). State vectors live in a flat float array at offsets,
as in :mod:`ftfc.plant.actuators`.
"""

from __future__ import annotations

from ftfc.core.jit import fma, jit, scratch

__all__ = ["plant_outputs", "plant_update"]


@jit(inline="always")
def plant_outputs(C, s, o_x, b, o_y, L=1):
    """``b[o_y:] = C s[o_x:]`` (the true outputs, deviations from trim), in each of ``L``
    lanes (value ``i`` of lane ``l`` at ``(o + i) * L + l``; ``L = 1``: one run). The lanes'
    sums are kept in a :func:`ftfc.core.jit.scratch` (registers), so the compiler can make
    one vector of them."""
    p, n = C.shape
    acc = scratch()
    for i in range(p):
        for l in range(L):
            acc[l] = 0.0
        for j in range(n):
            c = C[i, j]
            for l in range(L):
                acc[l] = fma(c, s[(o_x + j) * L + l], acc[l])
        y = (o_y + i) * L
        for l in range(L):
            b[y + l] = acc[l]


@jit(inline="always")
def plant_update(Ad, Bd, s, o_x, o_xn, seg, o_seg, ch_of, o_ch, S, L=1):
    """One sample: ``x = Ad x + Bd u_eff`` with ``u_eff[c]`` the sum of the segment outputs
    ``seg[o_seg:]`` of channel ``c`` (``ch_of[o_ch + i]``: the channel of segment i); ``s[o_xn:]``
    is scratch of the state's size. In each of ``L`` lanes, laid out as in
    :func:`plant_outputs`; each lane's sums run in the same order as one run's."""
    n = Ad.shape[0]
    acc = scratch()
    for i in range(n):
        for l in range(L):
            acc[l] = 0.0
        for j in range(n):
            a = Ad[i, j]
            for l in range(L):
                acc[l] = fma(a, s[(o_x + j) * L + l], acc[l])
        for k in range(S):
            bk = Bd[i, ch_of[o_ch + k]]
            for l in range(L):
                acc[l] = fma(bk, seg[(o_seg + k) * L + l], acc[l])
        xn = (o_xn + i) * L
        for l in range(L):
            s[xn + l] = acc[l]
    for i in range(n):
        for l in range(L):
            acc[l] = s[(o_xn + i) * L + l]
        for l in range(L):
            s[(o_x + i) * L + l] = acc[l]
