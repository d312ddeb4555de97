"""The observer banks at run time: residuals, observer update, residual filter, norms (compiled).

Every observer ``o`` of both banks is one block of the stacked discrete system
(:class:`ftfc.fdi.banks.StackedObservers`), stored as one row-major matrix

    W_o = [[My_o, -Cz_o,  0  ],      r_o   = My_o y - Cz_o z_o            (eq. 21b, 26b)
           [By_o,  Ad_o, Bu_o]]      z_o'  = Ad_o z_o + Bu_o u + By_o y   (eq. 12)

over ``[y, z_o, u]`` (the full output and input vectors). Only the blocks are multiplied (the
stacked Ad is block diagonal), in index order, so a sum is the same as the dense product's.
Each residual vector is low-pass filtered before its Euclidean norm: zero-mean noise averages
out there, whereas a norm would rectify it first.
"""

from __future__ import annotations

import numpy as np

from ftfc.core.jit import fma, jit, put, scratch, tile_columns, tile_common, tile_lanes
from ftfc.fdi.banks import StackedObservers

__all__ = ["BLOCK_COLUMNS", "TILE", "pack_blocks", "unpack_blocks", "work_size", "restart_matrix",
           "output_inverse", "output_estimates", "bank_step"]


#: Columns of the block table: state offset, states, residual offset, residuals, W offset.
BLOCK_COLUMNS = ("z_offset", "n_states", "r_offset", "n_residuals", "w_offset")
#: Rows of one tile of W: the residual and state rows of a block are computed 8 at a time in
#: registers (two 4-lane vectors, :func:`ftfc.core.jit.tile_columns`), column by column; a
#: block's rows are padded with zeros to a multiple of 8.
TILE = 8


def pack_blocks(obs: StackedObservers) -> tuple[np.ndarray, np.ndarray]:
    """The observers' blocks ``W_o`` packed flat as tiles of :data:`TILE` rows (each tile
    column-major, rows zero padded), and the block table (n_obs, 5) of ints
    (:data:`BLOCK_COLUMNS`)."""
    p, m = obs.My.shape[1], obs.Bu.shape[1]
    parts, table, w_off = [], [], 0
    for zs, rs in zip(obs.state_slices, obs.residual_slices):
        n_o, nr_o = zs.stop - zs.start, rs.stop - rs.start
        if np.any(obs.Cz[rs, :zs.start]) or np.any(obs.Cz[rs, zs.stop:]) or np.any(
                obs.Ad[zs, :zs.start]) or np.any(obs.Ad[zs, zs.stop:]):
            raise ValueError("stacked observers are not block diagonal")
        n_rows = nr_o + n_o
        W = np.zeros((-(-n_rows // TILE) * TILE, p + n_o + m))
        W[:nr_o, :p] = obs.My[rs]
        W[:nr_o, p:p + n_o] = -obs.Cz[rs, zs]
        W[nr_o:n_rows, :p] = obs.By[zs]
        W[nr_o:n_rows, p:p + n_o] = obs.Ad[zs, zs]
        W[nr_o:n_rows, p + n_o:] = obs.Bu[zs]
        for r0 in range(0, W.shape[0], TILE):
            parts.append(W[r0:r0 + TILE].ravel(order="F"))
        table.append((zs.start, n_o, rs.start, nr_o, w_off))
        w_off += W.size
    return np.concatenate(parts), np.array(table, dtype=np.int64)


def work_size(blocks: np.ndarray) -> int:
    """Scratch a :func:`bank_step` needs: the largest block's rows, padded to tiles."""
    return int(max(-(-(b[1] + b[3]) // TILE) * TILE for b in blocks))


def output_inverse(C: np.ndarray) -> np.ndarray | None:
    """``C^+`` (n x p), the state that matches the outputs (``x = C^+ y``), or None when C has
    not full column rank (no such state)."""
    C = np.asarray(C, dtype=float)
    if np.linalg.matrix_rank(C) < C.shape[1]:
        return None
    return np.linalg.pinv(C)


def restart_matrix(C: np.ndarray, observers) -> np.ndarray | None:
    """``R0`` (nz, p) with ``z = R0 y`` the observers' state that matches the measurements.

    With C of full column rank the state is ``x_hat = pinv(C) y`` and each observer's
    ``z = x_hat - H S y`` (eq. 12, ``x_hat = z + H y``); used to restart the observers after a
    reconfiguration and at the first sample. None when C has not full column rank (the
    observers then restart from their own state).
    """
    Cp = output_inverse(C)
    if Cp is None:
        return None
    eye = np.eye(C.shape[0])
    return np.vstack([Cp - o.observer.H @ eye[list(o.outputs), :] for o in observers])


def output_estimates(C: np.ndarray, observers, output_names) -> tuple[np.ndarray, np.ndarray]:
    """Each output estimated without its own sensor, for the sensor-pair vote: ``E`` (p, p + nz)
    with ``y_hat = E [y; z]``, and ``has`` (p,) 1.0 where an estimate exists.

    Row j is the sensor bank's observer that excludes output j (``"sensor:<name>"``, driven by
    the other outputs ``S``): ``y_hat_j = c_j x_hat = c_j (z + H S y)`` (eq. 12), so column j of
    the ``y`` part is zero and a fault of sensor j does not reach the estimate. ``observers`` in
    the stacked order of ``z``. Without such an
    observer the row is zero and ``has`` 0.
    """
    C = np.asarray(C, dtype=float)
    p = C.shape[0]
    starts = np.cumsum([0] + [o.observer.F.shape[0] for o in observers])
    E, has = np.zeros((p, p + int(starts[-1]))), np.zeros(p)
    for i, o in enumerate(observers):
        if o.bank != "sensor" or o.component not in output_names:
            continue
        j = list(output_names).index(o.component)
        E[j, list(o.outputs)] = C[j] @ o.observer.H
        E[j, p + starts[i]:p + starts[i + 1]] = C[j]
        has[j] = 1.0
    return E, has


@jit(inline="always")
def bank_step(b, o_y, o_u, o_z, o_w, o_r0, o_fz, o_work, o_norms, blocks, o_blocks, n_obs, p,
              m, restart, restart_filter, filtered, alpha, o_cp, from_trim, L, common, uniform):
    """One sample of every observer: residual norms into ``b[o_norms:]``, then the update.

    Vectors are a flat float array ``b`` and offsets (see :mod:`ftfc.plant.actuators`): the
    used outputs ``y`` (p), the known inputs ``u`` (m), the stacked state ``z``, the blocks
    ``W`` as tiles and their table ``blocks[o_blocks:]`` (:func:`pack_blocks`, 5 ints an
    observer), ``R0`` (nz x p, row-major), the filter state ``fz``, a scratch ``work``
    (:func:`work_size`). ``restart``: set every observer's state first, to ``R0 y`` (after a
    reconfiguration: the state that matches the measurements now in use, ``x_hat = C^+ y``), or
    with ``from_trim`` to ``(R0 - C^+) y = -H S y``, ``C^+`` (n x p, row-major) at ``o_cp``:
    ``x_hat = 0``, the trim (at the first sample: a run starts trimmed, so the estimate starts
    at the truth, not at the first sample's sensor noise). ``filtered``: low-pass the residual
    vectors with ``alpha = 1 - exp(-dt/tau)``, restarted at the residual when
    ``restart_filter``. In each of ``L`` lanes (1, one run, or :data:`ftfc.core.jit.LANES`
    runs side by side: value ``i`` of lane ``l`` at ``(o + i) * L + l``, each run with its own
    matrices); ``restart`` and ``restart_filter``: bit ``l`` for lane ``l`` (one lane: a flag).

    Each tile of 8 rows is :func:`ftfc.core.jit.tile_columns` (one lane: two 4-lane vectors of
    sums in registers, one fused multiply-add each per column of ``[y, z_o, u]``) or
    :func:`ftfc.core.jit.tile_lanes` (:data:`ftfc.core.jit.LANES` lanes: 8 vectors of the
    runs' sums), every
    output summing its terms in index order (no reassociation), so a row's result is the same
    bits as a scalar contracted sum, in either. Written as 8 scalar sums the compiler kept
    them scalar, and read through numba's array indexing it also put a wrap-around select
    before each load; the per-sample step passes ``b`` and ``blocks`` as raw pointers
    (:func:`ftfc.core.jit.unchecked`). Measured 2026-12-22 on the paper's six observers: the
    tiles in the step 261 ns with array indexing, 131 ns without the select; one bank call in
    a compiled loop 122 ns as scalar sums through pointers, 86 ns as vectors (a fault-free
    batch run-step on one thread 342 -> 320 ns).
    """
    for o in range(n_obs):
        t = o_blocks + 5 * o
        z0, n_o, r0, nr_o, w0 = blocks[t], blocks[t + 1], blocks[t + 2], blocks[t + 3], blocks[t + 4]
        z = o_z + z0
        if restart:
            for l in range(L):
                if not (int(restart) >> l) & 1:
                    continue
                for i in range(n_o):
                    acc = 0.0
                    for j in range(p):
                        acc += b[(o_r0 + (z0 + i) * p + j) * L + l] * b[(o_y + j) * L + l]
                    if from_trim:
                        for j in range(p):
                            acc -= b[(o_cp + i * p + j) * L + l] * b[(o_y + j) * L + l]
                    b[(z + i) * L + l] = acc
        n_rows = nr_o + n_o
        c = o_w + w0
        for row in range(0, n_rows, TILE):  # the columns of y, then z_o, then u
            if L == 1:
                c = tile_columns(b, o_work + row, c, o_y, p, z, n_o, o_u, m)
            elif uniform:
                c = tile_common(b, common, o_work + row, c, o_y, p, z, n_o, o_u, m)
            else:
                c = tile_lanes(b, o_work + row, c, o_y, p, z, n_o, o_u, m)
        t = scratch()  # the lanes' sums of squares, then the states (see scratch)
        for l in range(L):
            t[l] = 0.0
        for i in range(nr_o):
            for l in range(L):
                r = b[(o_work + i) * L + l]
                if filtered:
                    f = (o_fz + r0 + i) * L + l
                    if not (int(restart_filter) >> l) & 1:
                        r = fma(alpha, r - b[f], b[f])
                    t[L + l] = r
                t[l] = fma(r, r, t[l])
            if filtered:
                put(b, (o_fz + r0 + i) * L, t, 1, L)
        for l in range(L):
            t[l] = np.sqrt(t[l])
        put(b, (o_norms + o) * L, t, 0, L)
        for i in range(n_o):
            for l in range(L):
                t[l] = b[(o_work + nr_o + i) * L + l]
            put(b, (z + i) * L, t, 0, L)


def unpack_blocks(W: np.ndarray, blocks: np.ndarray, p: int, m: int) -> list[dict[str, np.ndarray]]:
    """The observers' matrices from packed tiles (the inverse of :func:`pack_blocks`): per
    observer ``My``, ``Cz`` (its own states), ``By``, ``Ad``, ``Bu``."""
    out = []
    for z0, n_o, r0, nr_o, w0 in np.asarray(blocks).reshape(-1, 5):
        n_rows, nc = nr_o + n_o, p + n_o + m
        rows = -(-n_rows // TILE) * TILE
        full = np.zeros((rows, nc))
        for t in range(rows // TILE):
            tile = W[w0 + t * TILE * nc:w0 + (t + 1) * TILE * nc].reshape(nc, TILE).T
            full[t * TILE:(t + 1) * TILE] = tile
        full = full[:n_rows]
        out.append({"My": full[:nr_o, :p], "Cz": -full[:nr_o, p:p + n_o],
                    "By": full[nr_o:, :p], "Ad": full[nr_o:, p:p + n_o],
                    "Bu": full[nr_o:, p + n_o:]})
    return out
