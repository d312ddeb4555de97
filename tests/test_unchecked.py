"""The raw-pointer views the per-sample step reads its arrays through (ftfc.core.jit.unchecked,
unchecked_row): they index exactly like the array (reads and writes reach it, and the step's
records are pinned to be unchanged by them in tests/test_step.py and by the byte-identical
shipped scenarios), and anything but a C-contiguous array is refused when compiling, not read
with the wrong strides."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from ftfc.core.jit import (LANES, SCRATCH, borrowed, jit, lane_view, scratch, tile_columns,
                           tile_common, tile_lanes, unchecked, unchecked_row)

pytestmark = pytest.mark.skipif(numba.config.DISABLE_JIT, reason="the pointers are compiled "
                                "code; with the JIT off they are the arrays themselves")


@jit(cache=False)
def _through_pointers(a, m, i):
    p = unchecked(a)
    r = unchecked_row(m, i)
    s = 0.0
    for j in range(a.size):
        s += p[j] * (j + 1)
        p[j] = 2.0 * p[j]
    for j in range(m.shape[1]):
        r[j] = r[j] + 10.0 * j
    return s


def test_pointers_read_and_write_the_arrays_like_indexing():
    a = np.arange(7.0)
    m = np.arange(12.0).reshape(3, 4)
    s = _through_pointers(a, m, 1)
    assert s == float(np.sum(np.arange(7.0) * np.arange(1, 8)))  # exact: small integers
    assert np.array_equal(a, 2.0 * np.arange(7.0))
    expected = np.arange(12.0).reshape(3, 4)
    expected[1] += 10.0 * np.arange(4)
    assert np.array_equal(m, expected)  # only row 1 changed


@jit(cache=False)
def _pointer_of(a):
    return unchecked(a)[0]


@jit(cache=False)
def _row_of(m):
    return unchecked_row(m, 0)[0]


def test_a_strided_array_is_refused_at_compile_time():
    with pytest.raises(numba.core.errors.TypingError, match="C-contiguous"):
        _pointer_of(np.arange(10.0)[::2])
    with pytest.raises(numba.core.errors.TypingError, match="C-contiguous"):
        _row_of(np.zeros((4, 6))[:, :3])


@jit(cache=False)
def _tile_vector(b, out, w, y, n_y, z, n_z, u, n_u):
    return tile_columns(unchecked(b), out, w, y, n_y, z, n_z, u, n_u)


@jit(cache=False)
def _tile_scalar(b, out, w, y, n_y, z, n_z, u, n_u):
    """The tile as 8 scalar contracted sums (what bank_step computed before the intrinsic)."""
    a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = 0.0
    c = w
    for part in range(3):
        src, n = (y, n_y) if part == 0 else ((z, n_z) if part == 1 else (u, n_u))
        for j in range(n):
            v = b[src + j]
            a0 += b[c] * v
            a1 += b[c + 1] * v
            a2 += b[c + 2] * v
            a3 += b[c + 3] * v
            a4 += b[c + 4] * v
            a5 += b[c + 5] * v
            a6 += b[c + 6] * v
            a7 += b[c + 7] * v
            c += 8
    b[out], b[out + 1], b[out + 2], b[out + 3] = a0, a1, a2, a3
    b[out + 4], b[out + 5], b[out + 6], b[out + 7] = a4, a5, a6, a7
    return c


@pytest.mark.parametrize("n_y, n_z, n_u", [(4, 4, 2), (3, 7, 0), (0, 1, 5), (0, 0, 0), (9, 12, 3)])
def test_the_vector_tile_equals_the_scalar_fused_sums_bit_for_bit(n_y, n_z, n_u):
    """The observer tile in two 4-lane vectors (ftfc.fdi.residuals.bank_step) is the scalar
    contracted sum of each row, term by term in column order: the same bits, on values spread
    over many magnitudes (where an unfused product or another order would round otherwise),
    at odd offsets (unaligned vectors) and with empty parts; and a numpy product's values."""
    rng = np.random.default_rng(n_y * 100 + n_z * 10 + n_u)
    n_cols = n_y + n_z + n_u
    y, z, u, w, out = 3, 3 + n_y + 1, 3 + n_y + n_z + 5, 41, 41 + 8 * n_cols + 3
    b = rng.standard_normal(out + 11) * 10.0 ** rng.integers(-8, 8, out + 11)
    b_vec, b_sca = b.copy(), b.copy()
    c_vec = _tile_vector(b_vec, out, w, y, n_y, z, n_z, u, n_u)
    c_sca = _tile_scalar(b_sca, out, w, y, n_y, z, n_z, u, n_u)
    assert c_vec == c_sca == w + 8 * n_cols
    assert b_vec.tobytes() == b_sca.tobytes()  # the 8 outputs, and nothing else written
    x = np.concatenate([b[y:y + n_y], b[z:z + n_z], b[u:u + n_u]])
    W = b[w:w + 8 * n_cols].reshape(n_cols, 8).T
    scale = np.abs(W) @ np.abs(x) + 1e-300
    assert np.all(np.abs(b_vec[out:out + 8] - W @ x) <= 1e-13 * scale)


@jit(cache=False)
def _tile_of(a):
    return tile_columns(a, 0, 0, 0, 1, 0, 0, 0, 0)


def test_the_tile_refuses_a_strided_or_integer_array():
    with pytest.raises(numba.core.errors.TypingError, match="C-contiguous float64"):
        _tile_of(np.zeros(40)[::2])
    with pytest.raises(numba.core.errors.TypingError, match="C-contiguous float64"):
        _tile_of(np.zeros(40, dtype=np.int64))


@jit(cache=False)
def _sum_and_negate(v):
    """The sum of a view's values and its length, each value negated in place."""
    s = 0.0
    for j in range(v.size):
        s += v[j]
        v[j] = -v[j]
    return s, v.size


@jit(cache=False)
def _through_borrowed(a, lo, hi):
    return _sum_and_negate(borrowed(a, lo, hi))


def test_a_borrowed_view_reads_and_writes_its_slice_only():
    """The supervisor's views (ftfc.loop.step.fv) count no reference on the run's arrays:
    they read and write exactly the slice, and have its length."""
    a = np.arange(10.0)
    s, n = _through_borrowed(a, 3, 7)
    assert (s, n) == (3.0 + 4.0 + 5.0 + 6.0, 4)
    expected = np.arange(10.0)
    expected[3:7] *= -1.0
    assert np.array_equal(a, expected)
    assert _through_borrowed(np.arange(4.0), 2, 2) == (0.0, 0)  # an empty view


@jit(cache=False)
def _borrow_of(a):
    return borrowed(a, 0, 2)[0]


def test_a_borrowed_view_of_a_strided_array_is_refused():
    with pytest.raises(numba.core.errors.TypingError, match="C-contiguous"):
        _borrow_of(np.arange(10.0)[::2])


@jit(cache=False)
def _tile_lanes(b, out, w, y, n_y, z, n_z, u, n_u):
    return tile_lanes(unchecked(b), out, w, y, n_y, z, n_z, u, n_u)


def _lanes_tile_case(seed, n_y, n_z, n_u):
    """A tile's case for the lanes: its generator, columns, offsets ``(y, z, u, w, out)`` (odd,
    so vectors are unaligned), array size and every lane's run (LANES, size), values spread
    over many magnitudes."""
    rng = np.random.default_rng(seed + n_y * 100 + n_z * 10 + n_u)
    n_cols = n_y + n_z + n_u
    offsets = 3, 3 + n_y + 1, 3 + n_y + n_z + 5, 41, 41 + 8 * n_cols + 3
    size = offsets[-1] + 11
    runs = rng.standard_normal((LANES, size)) * 10.0 ** rng.integers(-8, 8, (LANES, size))
    return rng, n_cols, offsets, size, runs


@pytest.mark.parametrize("n_y, n_z, n_u", [(4, 4, 2), (3, 7, 0), (0, 1, 5), (0, 0, 0), (9, 12, 3)])
def test_the_lanes_tile_is_the_one_run_tile_of_each_lane_bit_for_bit(n_y, n_z, n_u):
    """The batch driver's tile (LANES runs side by side, each with its own matrix: value i of
    lane l at i * LANES + l) gives each lane exactly what the one-run tile gives that lane's
    run alone: the same bits, every lane's values and matrix different, and nothing else
    written."""
    rng, n_cols, (y, z, u, w, out), size, runs = _lanes_tile_case(7, n_y, n_z, n_u)
    lanes = np.ascontiguousarray(runs.T).ravel()  # value i of run l at i * LANES + l
    alone = runs.copy()
    for lane in range(LANES):
        assert _tile_vector(alone[lane], out, w, y, n_y, z, n_z, u, n_u) == w + 8 * n_cols
    assert _tile_lanes(lanes, out, w, y, n_y, z, n_z, u, n_u) == w + 8 * n_cols
    assert lanes.reshape(size, LANES).T.tobytes() == alone.tobytes()


@jit(cache=False)
def _tile_common(b, one, out, w, y, n_y, z, n_z, u, n_u):
    return tile_common(unchecked(b), unchecked(one), out, w, y, n_y, z, n_z, u, n_u)


@pytest.mark.parametrize("n_y, n_z, n_u", [(4, 4, 2), (3, 7, 0), (0, 1, 5), (0, 0, 0), (9, 12, 3)])
def test_the_common_matrix_tile_is_the_lanes_tile_with_that_matrix_in_every_lane(n_y, n_z, n_u):
    """The batch's tile of a design every lane shares (the matrix read once, from a one-lane
    array, broadcast to the lanes) gives every lane the bits the lanes tile gives it with the
    same matrix copied into each lane, each lane's vectors different; it reads the matrix from
    the one-lane array only (the lanes' own copy holds other values here), writes only the
    tile's rows, and leaves the one-lane array as it was."""
    rng, n_cols, (y, z, u, w, out), size, runs = _lanes_tile_case(17, n_y, n_z, n_u)
    one = rng.standard_normal(size) * 10.0 ** rng.integers(-8, 8, size)
    runs[:, w:w + 8 * n_cols] = one[w:w + 8 * n_cols]  # the matrix, the same in every lane
    lanes = np.ascontiguousarray(runs.T).ravel()
    common = lanes.copy()
    mat = slice(w * LANES, (w + 8 * n_cols) * LANES)  # the lanes' own matrix: other values,
    common[mat] = rng.standard_normal(common[mat].size)  # which the common tile must not read
    own = common[mat].copy()
    one_before = one.copy()
    assert _tile_lanes(lanes, out, w, y, n_y, z, n_z, u, n_u) == w + 8 * n_cols
    assert _tile_common(common, one, out, w, y, n_y, z, n_z, u, n_u) == w + 8 * n_cols
    lanes[mat] = own
    assert common.tobytes() == lanes.tobytes()
    assert one.tobytes() == one_before.tobytes()
    if n_cols:  # the rows were written (not left as they were)
        assert not np.array_equal(common.reshape(size, LANES)[out:out + 8], runs.T[out:out + 8])


def test_the_common_tile_refuses_an_array_for_its_matrix():
    """Both its arrays are raw pointers (ftfc.core.jit.unchecked); an array is refused when
    compiling, not read as a pointer."""

    @jit(cache=False)
    def wrong(b, one):
        return tile_common(unchecked(b), one, 0, 0, 0, 1, 0, 0, 0, 0)

    with pytest.raises(numba.core.errors.TypingError, match="float64 pointers"):
        wrong(np.zeros(8 * LANES), np.zeros(8))


@jit(cache=False)
def _through_lane_view(a, lo, n, stride):
    return _sum_and_negate(lane_view(a, lo, n, stride))


def test_a_lane_view_reads_and_writes_its_lane_only():
    """The supervisor's views of one lane (ftfc.loop.step.fv): every stride-th value from lo,
    read and written, no other."""
    a = np.arange(5.0 * LANES)
    s, n = _through_lane_view(a, 1 * LANES + 2, 3, LANES)
    picked = [1 * LANES + 2 + j * LANES for j in range(3)]
    assert (s, n) == (float(sum(picked)), 3)
    expected = np.arange(5.0 * LANES)
    expected[picked] *= -1.0
    assert np.array_equal(a, expected)
    assert _through_lane_view(np.arange(4.0), 2, 0, LANES) == (0.0, 0)  # an empty view


@jit(cache=False)
def _lane_view_of(a):
    return lane_view(a, 0, 2, 2)[0]


def test_a_lane_view_of_a_strided_array_is_refused():
    with pytest.raises(numba.core.errors.TypingError, match="C-contiguous"):
        _lane_view_of(np.arange(10.0)[::2])


@jit(cache=False)
def _two_scratches(a):
    s, t = scratch(), scratch()
    for j in range(SCRATCH):
        s[j] = a[j]
        t[j] = -a[j]
    total = 0.0
    for j in range(SCRATCH):
        total += s[j] * t[j]
    return total


def test_each_scratch_is_its_own_memory():
    """Two scratches of one function do not share memory (each call site its own)."""
    a = np.arange(1.0, SCRATCH + 1.0)
    assert _two_scratches(a) == -float(np.sum(a * a))


def test_the_vectoriser_is_on_for_a_compilation_after_the_environment_changed():
    """numba re-reads its whole configuration from the environment before a compilation once
    the environment changed since it last read it; ftfc.core.jit turns LLVM's straight-line
    vectoriser on (which the lanes of the batch step rely on to become vector instructions)
    through the environment, so a compilation after any change of the environment still has
    it. Until 2026-12-24 it was set in numba.config only, and lost at the first such reading
    (ftfc.core.jit itself changes NUMBA_CACHE_DIR)."""
    import os
    import subprocess
    import sys

    probe = ("import os, numba\n"
             "import ftfc.core.jit\n"
             "os.environ['FTFC_TEST_PROBE'] = '1'  # any change of the environment\n"
             "numba.njit(lambda x: x + 1)(1)  # a compilation: numba re-reads its settings\n"
             "print(numba.config.SLP_VECTORIZE)\n")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_SLP_VECTORIZE"}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    assert out[-1] == "1"
    # a value the user set is kept, and one numba cannot read is read as numba reads it (off),
    # not a failure to import
    for value, expected in (("0", "0"), ("not a number", "0")):
        out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                             env={**env, "NUMBA_SLP_VECTORIZE": value}, check=True).stdout.split()
        assert out[-1] == expected, value
