"""The raw-pointer views the per-sample step reads its arrays through (ftfc.core.jit.unchecked,
unchecked_row): they index exactly like the array (reads and writes reach it, and the step's
records are pinned to be unchanged by them in tests/test_step.py and by the byte-identical
shipped scenarios), and anything but a C-contiguous array is refused when compiling, not read
with the wrong strides."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from ftfc.core.jit import jit, unchecked, unchecked_row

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
