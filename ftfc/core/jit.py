"""The one way ftfc compiles its per-sample code: :func:`jit`, numba with an honest cache.

numba caches a compiled function on disk and re-uses it while the *file that defines it* is
unchanged; a compiled caller is not recompiled when a compiled callee in another file changes
(numba checks the caller's own file only). ftfc's per-sample step calls compiled functions of
several layers (sensors and actuators in :mod:`ftfc.plant`, evaluation and isolation in
:mod:`ftfc.fdi`, reconfiguration in :mod:`ftfc.ftc`, the step in :mod:`ftfc.loop`), so the cache
lives in a folder named after a hash of *all* those files (:data:`JIT_SOURCES`): change any of
them and every kernel is compiled afresh, once. The folder is
``$FTFC_CACHE_DIR/numba/<hash>`` (default ``~/.cache/ftfc``); ``NUMBA_CACHE_DIR``, when set,
replaces ``$FTFC_CACHE_DIR/numba``. ``NUMBA_DISABLE_JIT=1`` runs the same functions as plain
Python (slow; for coverage of the compiled code).

Import this module before defining a compiled function (every module in :data:`JIT_SOURCES`
does, through ``from ftfc.core.jit import jit``).
"""

from __future__ import annotations

import hashlib
import os
import shutil
from pathlib import Path

import numba

__all__ = ["jit", "direct", "unchecked", "unchecked_row", "tile_columns", "tile_lanes",
           "tile_common", "put", "borrowed", "lane_view", "scratch", "fma", "LANES", "SCRATCH",
           "JIT_SOURCES", "jit_fingerprint", "jit_cache_dir"]

#: The lanes of the batch driver's step: runs flown side by side in one compiled step, value
#: ``i`` of lane ``l`` of a field at ``(offset + i) * LANES + l`` (sixteen doubles: two
#: 512-bit vectors, or four of 256 bits, so each operation of the step is a few vector
#: instructions for sixteen runs). The step's cost is mostly its bookkeeping (offsets,
#: branches, small loops), shared by the lanes: alternated on 1,000 paper runs (2026-12-24),
#: eight lanes were 1.05-1.25 x faster than four and sixteen 1.05-1.4 x faster than eight
#: (the fastest batch of each of five pairs); compiled for an AVX2 machine
#: (``NUMBA_CPU_NAME=haswell``, no AVX-512) sixteen against eight 0.8-1.45 x, faster in four
#: pairs of five. A batch of fewer runs still flies one group of all lanes.
LANES = 16
#: The doubles of one :func:`scratch` (a few values of every lane).
SCRATCH = 4 * LANES

_PACKAGE = Path(__file__).resolve().parents[1]

#: Every file of the package that defines compiled functions or constants compiled into them (a
#: test keeps this list complete).
JIT_SOURCES = (
    "core/jit.py",
    "plant/actuators.py",
    "plant/sensors.py",
    "plant/linear.py",
    "fdi/evaluation.py",
    "fdi/residuals.py",
    "fdi/isolation.py",
    "ftc/accommodation.py",
    "ftc/schedule.py",
    "loop/layout.py",
    "loop/step.py",
    "loop/batch.py",
    "loop/jsbsim.py",
    "plant/jsbsim/hold.py",
)

#: How many compiled-code folders of older source versions are kept.
_KEEP = 4


def jit_fingerprint() -> str:
    """Hash of the compiled sources and the numba version (16 hex digits)."""
    h = hashlib.sha256(numba.__version__.encode())
    for rel in JIT_SOURCES:
        p = _PACKAGE / rel
        h.update(rel.encode())
        h.update(p.read_bytes() if p.exists() else b"")
    return h.hexdigest()[:16]


def jit_cache_dir() -> Path:
    """The folder of this source version's compiled code."""
    root = os.environ.get("NUMBA_CACHE_DIR_FTFC_BASE") or os.environ.get("NUMBA_CACHE_DIR")
    if root:
        base = Path(root)
    else:
        base = Path(os.environ.get("FTFC_CACHE_DIR") or Path.home() / ".cache" / "ftfc") / "numba"
    return base / jit_fingerprint()


def _configure() -> None:
    # LLVM's straight-line vectoriser on (numba leaves it off): it turns each lane loop of the
    # batch step (LANES runs side by side) into vector instructions; it packs the same
    # operations the scalar code does, so a result is the same to the bit with it or without
    # (no reassociation: fastmath allows contraction only, see jit). For every function this
    # process compiles, ours being the ones it compiles. Through the environment: numba
    # re-reads its whole configuration from the environment before each compilation once the
    # environment changed (below, NUMBA_CACHE_DIR), so a value set only in numba.config is
    # lost by then (until 2026-12-24 it was, and the step compiled without the vectoriser).
    # A value the user set is kept, read as numba reads it (anything but an integer: numba
    # warns and takes its default, off).
    os.environ.setdefault("NUMBA_SLP_VECTORIZE", "1")
    try:
        numba.config.SLP_VECTORIZE = int(os.environ["NUMBA_SLP_VECTORIZE"])
    except ValueError:
        numba.config.SLP_VECTORIZE = 0
    if numba.config.DISABLE_JIT:
        return
    folder = jit_cache_dir()
    # remember the base the first time (numba's own variable is replaced by the versioned folder)
    os.environ.setdefault("NUMBA_CACHE_DIR_FTFC_BASE", str(folder.parent))
    try:
        folder.mkdir(parents=True, exist_ok=True)
        old = sorted((d for d in folder.parent.iterdir() if d.is_dir() and d != folder),
                     key=lambda d: d.stat().st_mtime, reverse=True)
        for d in old[_KEEP - 1:]:
            shutil.rmtree(d, ignore_errors=True)
    except OSError:
        return  # an unwritable cache folder: numba then compiles in memory each process
    numba.config.CACHE_DIR = str(folder)
    os.environ["NUMBA_CACHE_DIR"] = str(folder)  # worker processes inherit the same folder


_configure()


def jit(*args, **kwargs):
    """``numba.njit`` with the on-disk cache, no GIL, and contraction of multiply-adds.

    ``fastmath`` allows FMA contraction only (no reassociation): sums run in index order, so a
    result does not depend on the vector width of the machine it was compiled for.
    """
    opts = dict(cache=True, nogil=True, fastmath={"contract"}, error_model="numpy")
    opts.update(kwargs)
    if args and callable(args[0]):
        return numba.njit(**opts)(args[0])
    return numba.njit(*args, **opts)


def direct(f, signature):
    """The compiled ``f`` for ``signature`` (a tuple of numba types) as a plain callable:
    numba's entry point, which skips the dispatcher's resolution of the argument types at every
    call (measured 190 against 340 ns a call of three arguments). Nothing checks the arguments
    then: the caller passes exactly those types. With the JIT off (``NUMBA_DISABLE_JIT=1``)
    ``f`` itself."""
    compile_ = getattr(f, "compile", None)
    return f if compile_ is None else compile_(signature)


def _unchecked_python(a):
    """With the JIT off: the array itself (the same indexing, checked by numpy)."""
    return a


def _unchecked_row_python(a, i):
    """With the JIT off: row ``i`` of the array (a view: writes reach the array)."""
    return a[i]


def _tile_columns_python(b, out, w, y, n_y, z, n_z, u, n_u):
    """With the JIT off: the same sums, element by element (one rounding for the product and
    one for the sum, where the compiled version fuses them: the JIT-off run is its own
    reference)."""
    acc = [0.0] * 8
    for src, n in ((y, n_y), (z, n_z), (u, n_u)):
        for j in range(n):
            v = b[src + j]
            for r in range(8):
                acc[r] += b[w + r] * v
            w += 8
    for r in range(8):
        b[out + r] = acc[r]
    return w


def _tile_lanes_python(b, out, w, y, n_y, z, n_z, u, n_u):
    """With the JIT off: :func:`_tile_columns_python` for each of the :data:`LANES` lanes."""
    return _lanes_tile_python(b, lambda c, lane: b[c * LANES + lane], out, w, y, n_y, z, n_z, u,
                              n_u)


def _tile_common_python(b, wp, out, w, y, n_y, z, n_z, u, n_u):
    """With the JIT off: :func:`_tile_lanes_python` with the matrix ``wp`` (one lane) in every
    lane."""
    return _lanes_tile_python(b, lambda c, lane: wp[c], out, w, y, n_y, z, n_z, u, n_u)


def _lanes_tile_python(b, matrix, out, w, y, n_y, z, n_z, u, n_u):
    """The lanes' tile with the JIT off, matrix value ``c`` of lane ``lane`` from
    ``matrix(c, lane)``."""
    L = LANES
    acc = [[0.0] * L for _ in range(8)]
    for src, n in ((y, n_y), (z, n_z), (u, n_u)):
        for j in range(n):
            for r in range(8):
                for lane in range(L):
                    acc[r][lane] += matrix(w + r, lane) * b[(src + j) * L + lane]
            w += 8
    for r in range(8):
        for lane in range(L):
            b[(out + r) * L + lane] = acc[r][lane]
    return w


def _scratch_python():
    """With the JIT off: a small array of its own."""
    import numpy as np

    return np.zeros(SCRATCH)


def _fma_python(a, x, c):
    """With the JIT off: ``a * x + c`` (two roundings: the JIT-off run is its own reference)."""
    return a * x + c


def _lane_view_python(a, lo, n, stride):
    """With the JIT off: the strided slice itself (a view)."""
    return a[lo:lo + (n - 1) * stride + 1:stride] if n > 0 else a[lo:lo]


def _borrowed_python(a, lo, hi):
    """With the JIT off: the slice itself (a view)."""
    return a[lo:hi]


if numba.config.DISABLE_JIT:
    unchecked, unchecked_row = _unchecked_python, _unchecked_row_python
    tile_columns = _tile_columns_python
    tile_lanes = _tile_lanes_python
    tile_common = _tile_common_python
    borrowed = _borrowed_python
    lane_view = _lane_view_python
    scratch = _scratch_python
    fma = _fma_python
else:
    from llvmlite import ir
    from numba.core import cgutils, errors, types
    from numba.core.extending import intrinsic

    def _vector_1d(a) -> bool:
        """Whether numba type ``a`` is a 1-D C-contiguous array."""
        return isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"

    def _tile_signature(name, arrays, *ints):
        """The signature of a tile intrinsic (:func:`tile_columns`, :func:`tile_lanes`,
        :func:`tile_common`): the offset after the tile from ``arrays`` (``b``, the matrix's
        pointer) and integer offsets, which are checked."""
        if not all(isinstance(t, types.Integer) for t in ints):
            raise errors.TypingError(f"{name}() needs integer offsets, not {ints}")
        return types.intp(*arrays, *ints)

    def _data(context, builder, ty, value):
        """The data pointer of array ``value`` of numba type ``ty``."""
        return context.make_array(ty)(context, builder, value).data

    @intrinsic
    def unchecked(typingctx, a):
        """A raw pointer to the data of the C-contiguous array ``a``, indexed like it
        (``p[i]``, ``p[i] = x``) without numba's wrap-around of negative indices and without
        reference counting; valid while ``a`` lives.

        numba turns every signed index into ``i if i >= 0 else i + size``, a select that
        blocks vector loads and costs three instructions at each access; it offers no switch
        to turn that off (numba issues 1533, 3205; unsigned indices skip it). The per-sample
        step indexes its run's arrays only at offsets it computed itself, never negative, so
        it reads them through this pointer (measured 2026-12-22, 1,000 paper runs x 1,000
        iterations on two threads: 0.25 s through pointers, 0.44 s through the arrays). Like
        numba's own indexing (``boundscheck`` off) nothing checks bounds. With the JIT off,
        ``a`` itself.
        """
        if not _vector_1d(a):
            raise errors.TypingError(f"unchecked() needs a 1-D C-contiguous array, not {a}")
        sig = types.CPointer(a.dtype)(a)

        def codegen(context, builder, signature, args):
            return _data(context, builder, signature.args[0], args[0])

        return sig, codegen

    @intrinsic
    def unchecked_row(typingctx, a, i):
        """:func:`unchecked` for row ``i`` of the 2-D C-contiguous array ``a``: a raw pointer
        to ``a[i, 0]``, indexed like the row (the step's record row and its rows of inputs).
        With the JIT off, ``a[i]``."""
        if not (isinstance(a, types.Array) and a.ndim == 2 and a.layout == "C"
                and isinstance(i, types.Integer)):
            raise errors.TypingError(f"unchecked_row() needs a 2-D C-contiguous array and an "
                                     f"integer, not {a}, {i}")
        sig = types.CPointer(a.dtype)(a, i)

        def codegen(context, builder, signature, args):
            ary = context.make_array(signature.args[0])(context, builder, args[0])
            row = context.cast(builder, args[1], signature.args[1], types.intp)
            n_cols = builder.extract_value(ary.shape, 1)
            return builder.gep(ary.data, [builder.mul(row, n_cols)])

        return sig, codegen

    @intrinsic
    def tile_columns(typingctx, b, out, w, y, n_y, z, n_z, u, n_u):
        """One tile of 8 rows of the observers' packed matrices times ``[y; z; u]``:
        ``b[out + r] = sum_j b[w + 8 j + r] * x_j`` for the 8 rows ``r``, ``x`` the ``n_y``
        values at ``b[y:]``, then ``n_z`` at ``b[z:]``, then ``n_u`` at ``b[u:]``, the columns
        in that order, each term a fused multiply-add onto the sum so far (from 0.0); returns
        the offset after the tile's last column. ``b``: a raw pointer (:func:`unchecked`) or a
        1-D C-contiguous float64 array.

        For :func:`ftfc.fdi.residuals.bank_step`: the 8 rows are two 4-lane vectors, loaded,
        multiplied by the broadcast column value and added in one vector instruction each, the
        sums kept in registers until the one store of the tile. Written as 8 scalar sums, LLVM
        kept them scalar (8 scalar fused multiply-adds a column: its vectorisers do not pack
        sums carried through a loop, and numba gives no vector type). Each lane does what the
        scalar contracted sum did, ``fma(w, x, acc)`` in column order, so the results are the
        same to the bit. With the JIT off, plain Python sums.
        """
        if isinstance(b, types.Array):
            if not (_vector_1d(b) and b.dtype == types.float64):
                raise errors.TypingError(f"tile_columns() needs a 1-D C-contiguous float64 "
                                         f"array or pointer, not {b}")
        elif not (isinstance(b, types.CPointer) and b.dtype == types.float64):
            raise errors.TypingError(f"tile_columns() needs a float64 array or pointer, not {b}")
        sig = _tile_signature("tile_columns", (b,), out, w, y, n_y, z, n_z, u, n_u)

        def codegen(context, builder, signature, args):
            if isinstance(signature.args[0], types.Array):
                ptr = _data(context, builder, signature.args[0], args[0])
            else:
                ptr = args[0]
            out_i, w_i, *parts = (context.cast(builder, a, t, types.intp)
                                  for a, t in zip(args[1:], signature.args[1:]))
            intp = context.get_value_type(types.intp)
            v4 = ir.VectorType(ir.DoubleType(), 4)
            v4p = v4.as_pointer()
            fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(v4, [v4] * 3),
                                                 "llvm.fma.v4f64")
            four, eight = ir.Constant(intp, 4), ir.Constant(intp, 8)
            splat = ir.Constant(ir.VectorType(ir.IntType(32), 4), [0, 0, 0, 0])

            def vec(i):
                return builder.bitcast(builder.gep(ptr, [i]), v4p)

            zero = ir.Constant(v4, [0.0] * 4)
            lo = cgutils.alloca_once_value(builder, zero)
            hi = cgutils.alloca_once_value(builder, zero)
            col = cgutils.alloca_once_value(builder, w_i)
            for src, n in zip(parts[0::2], parts[1::2]):
                with cgutils.for_range(builder, n) as loop:
                    c = builder.load(col)
                    v = builder.load(builder.gep(ptr, [builder.add(src, loop.index)]))
                    vv = builder.insert_element(ir.Constant(v4, ir.Undefined), v,
                                                ir.Constant(ir.IntType(32), 0))
                    vv = builder.shuffle_vector(vv, ir.Constant(v4, ir.Undefined), splat)
                    w_lo = builder.load(vec(c), align=8)
                    w_hi = builder.load(vec(builder.add(c, four)), align=8)
                    builder.store(builder.call(fma, [w_lo, vv, builder.load(lo)]), lo)
                    builder.store(builder.call(fma, [w_hi, vv, builder.load(hi)]), hi)
                    builder.store(builder.add(c, eight), col)
            builder.store(builder.load(lo), vec(out_i), align=8)
            builder.store(builder.load(hi), vec(builder.add(out_i, four)), align=8)
            return builder.load(col)

        return sig, codegen

    @intrinsic
    def borrowed(typingctx, a, lo, hi):
        """``a[lo:hi]`` of a 1-D C-contiguous array as a view that holds no reference to
        ``a``'s memory: numba counts every view it makes on its parent's allocation with an
        atomic increment and decrement (about 20 cycles each here), and the supervisor
        (:func:`ftfc.loop.step.decide`) takes some 25 views of its run's arrays at each sample
        it runs. Valid while ``a`` lives: use it only for views that do not outlive the call
        that makes them. ``0 <= lo <= hi <= a.size`` is the caller's to keep (nothing checks
        it, as for numba's own slices with ``boundscheck`` off). With the JIT off, the slice."""
        if not (_vector_1d(a) and isinstance(lo, types.Integer)
                and isinstance(hi, types.Integer)):
            raise errors.TypingError(f"borrowed() needs a 1-D C-contiguous array and two "
                                     f"integers, not {a}, {lo}, {hi}")
        sig = a(a, lo, hi)

        def codegen(context, builder, signature, args):
            aryty = signature.args[0]
            out = context.make_array(aryty)(context, builder)
            lo_i = context.cast(builder, args[1], signature.args[1], types.intp)
            hi_i = context.cast(builder, args[2], signature.args[2], types.intp)
            itemsize = context.get_constant(
                types.intp, context.get_abi_sizeof(context.get_data_type(aryty.dtype)))
            context.populate_array(out, data=builder.gep(_data(context, builder, aryty, args[0]),
                                                         [lo_i]),
                                   shape=[builder.sub(hi_i, lo_i)], strides=[itemsize],
                                   itemsize=itemsize, meminfo=None)
            return out._getvalue()

        return sig, codegen

    def _tile_lanes_codegen(common):
        """The code of :func:`tile_lanes` (``common`` False: each lane's matrix in its lane of
        ``b``) or :func:`tile_common` (True: one matrix for every lane, from its own pointer,
        each value broadcast to the lanes)."""

        def codegen(context, builder, signature, args):
            ptr = args[0]
            wp = args[1] if common else None
            first = 2 if common else 1
            out_i, w_i, *parts = (context.cast(builder, a, t, types.intp)
                                  for a, t in zip(args[first:], signature.args[first:]))
            intp = context.get_value_type(types.intp)
            v4 = ir.VectorType(ir.DoubleType(), LANES)
            v4p = v4.as_pointer()
            fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(v4, [v4] * 3),
                                                 f"llvm.fma.v{LANES}f64")
            lanes, eight = ir.Constant(intp, LANES), ir.Constant(intp, 8)
            splat = ir.Constant(ir.VectorType(ir.IntType(32), LANES), [0] * LANES)
            i0 = ir.Constant(ir.IntType(32), 0)

            def vec(i):  # the lanes of value i
                return builder.bitcast(builder.gep(ptr, [builder.mul(i, lanes)]), v4p)

            def matrix(i):  # value i of the matrix, for every lane
                if not common:
                    return builder.load(vec(i), align=8)
                x = builder.insert_element(ir.Constant(v4, ir.Undefined),
                                           builder.load(builder.gep(wp, [i])), i0)
                return builder.shuffle_vector(x, ir.Constant(v4, ir.Undefined), splat)

            zero = ir.Constant(v4, [0.0] * LANES)
            acc = [cgutils.alloca_once_value(builder, zero) for _ in range(8)]
            col = cgutils.alloca_once_value(builder, w_i)
            for src, n in zip(parts[0::2], parts[1::2]):
                with cgutils.for_range(builder, n) as loop:
                    c = builder.load(col)
                    x = builder.load(vec(builder.add(src, loop.index)), align=8)
                    for r in range(8):
                        wr = matrix(builder.add(c, ir.Constant(intp, r)))
                        builder.store(builder.call(fma, [wr, x, builder.load(acc[r])]), acc[r])
                    builder.store(builder.add(c, eight), col)
            for r in range(8):
                builder.store(builder.load(acc[r]), vec(builder.add(out_i, ir.Constant(intp, r))),
                              align=8)
            return builder.load(col)

        return codegen

    def _f64_pointer(name, *ptrs):
        """Refuse anything but float64 pointers (:func:`unchecked`)."""
        if not all(isinstance(b, types.CPointer) and b.dtype == types.float64 for b in ptrs):
            raise errors.TypingError(f"{name}() needs float64 pointers, not {ptrs}")

    @intrinsic
    def tile_lanes(typingctx, b, out, w, y, n_y, z, n_z, u, n_u):
        """:func:`tile_columns` for :data:`LANES` runs side by side: ``b`` a raw pointer
        (:func:`unchecked`) to a lanes array (value ``i`` of lane ``l`` at ``i * LANES + l``;
        the offsets in values), each lane's own matrix in its own lane. The 8 rows of a lane
        are 8 vector sums of the lanes, one fused multiply-add each per column, in column
        order from 0.0: each lane does what :func:`tile_columns` does for one run, to the bit.
        Returns the offset after the tile's last column."""
        _f64_pointer("tile_lanes", b)
        sig = _tile_signature("tile_lanes", (b,), out, w, y, n_y, z, n_z, u, n_u)
        return sig, _tile_lanes_codegen(False)

    @intrinsic
    def tile_common(typingctx, b, wp, out, w, y, n_y, z, n_z, u, n_u):
        """:func:`tile_lanes` with one matrix for every lane: its value ``i`` at ``wp[i]`` (a
        raw pointer to a one-lane array, the offsets those of ``b``'s values), each broadcast
        to the lanes. The same operations in the same order as :func:`tile_lanes` with that
        matrix in every lane, so the same bits; the matrix read is a sixteenth of the
        memory (the batch's runs share their design: its observers' matrices, 480 values
        a lane for the paper's, otherwise stream through the cache at every sample)."""
        _f64_pointer("tile_common", b, wp)
        sig = _tile_signature("tile_common", (b, wp), out, w, y, n_y, z, n_z, u, n_u)
        return sig, _tile_lanes_codegen(True)

    @intrinsic
    def lane_view(typingctx, a, lo, n, stride):
        """``n`` values of the 1-D C-contiguous array ``a`` from ``lo``, every ``stride``-th (one
        lane of a field of a lanes array: ``lo = offset * LANES + lane``, ``stride = LANES``), as
        a strided view that holds no reference to ``a``'s memory (see :func:`borrowed`, for
        the same reason: the supervisor's views). Valid while ``a`` lives; the bounds are the
        caller's to keep. With the JIT off, the strided slice."""
        if not (_vector_1d(a) and all(isinstance(t, types.Integer) for t in (lo, n, stride))):
            raise errors.TypingError(f"lane_view() needs a 1-D C-contiguous array and three "
                                     f"integers, not {a}, {lo}, {n}, {stride}")
        view = types.Array(a.dtype, 1, "A")
        sig = view(a, lo, n, stride)

        def codegen(context, builder, signature, args):
            aryty = signature.args[0]
            out = context.make_array(view)(context, builder)
            lo_i, n_i, st_i = (context.cast(builder, x, t, types.intp)
                               for x, t in zip(args[1:], signature.args[1:]))
            itemsize = context.get_constant(
                types.intp, context.get_abi_sizeof(context.get_data_type(aryty.dtype)))
            context.populate_array(out, data=builder.gep(_data(context, builder, aryty, args[0]),
                                                         [lo_i]),
                                   shape=[n_i], strides=[builder.mul(st_i, itemsize)],
                                   itemsize=itemsize, meminfo=None)
            return out._getvalue()

        return sig, codegen

    @intrinsic
    def scratch(typingctx):
        """A raw pointer to :data:`SCRATCH` doubles on the stack of the compiled function
        (one per place it is called from, made once at its entry): temporaries of the lanes
        that the compiler knows no other pointer reaches. A lane loop that reads the run's
        array and writes it back cannot be turned into vector instructions (a write to lane 0
        might change what lane 1 reads next); one that reads into a scratch and a second that
        writes the scratch back (:func:`put`, a row at a time) can, and the scratch lives in
        registers. With the JIT off, a small array."""
        sig = types.CPointer(types.float64)()

        def codegen(context, builder, signature, args):
            arr = cgutils.alloca_once(builder, ir.ArrayType(ir.DoubleType(), SCRATCH))
            return builder.bitcast(arr, ir.DoubleType().as_pointer())

        return sig, codegen

    @intrinsic
    def fma(typingctx, a, x, c):
        """``a * x + c`` with one rounding (``llvm.fma``), whatever the compiler does around
        it. Where the step's lane loops sum products, the lanes' sums become vector
        instructions, and the compiler then fused some of them where the one-lane code was fused
        and some not (a norm one rounding apart in the batch against the JSBSim driver); an
        explicit fused multiply-add is the same operation in either. With the JIT off,
        ``a * x + c``."""
        if not all(isinstance(t, types.Float) for t in (a, x, c)):
            raise errors.TypingError(f"fma() needs three floats, not {a}, {x}, {c}")
        sig = types.float64(types.float64, types.float64, types.float64)

        def codegen(context, builder, signature, args):
            f = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.DoubleType(), [ir.DoubleType()] * 3),
                "llvm.fma.f64")
            vals = [context.cast(builder, v, t, types.float64)
                    for v, t in zip(args, signature.args)]
            return builder.call(f, vals)

        return sig, codegen


@jit
def put(dst, base, t, k, L):
    """Row ``k`` of a :func:`scratch` (its ``L`` lanes, ``t[k L + l]``) written to
    ``dst[base + l]``, lane by lane: the write half of a lane loop that read into the scratch
    first (see :func:`scratch`). ``base``: the first lane's index (``offset * L`` of a lanes
    field). ``L`` is a constant of the caller (a literal), so the copy unrolls."""
    numba.literally(L)
    for l in range(L):
        dst[base + l] = t[k * L + l]
