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

__all__ = ["jit", "direct", "unchecked", "unchecked_row", "JIT_SOURCES", "jit_fingerprint",
           "jit_cache_dir"]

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


if numba.config.DISABLE_JIT:
    unchecked, unchecked_row = _unchecked_python, _unchecked_row_python
else:
    from numba.core import errors, types
    from numba.core.extending import intrinsic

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
        if not (isinstance(a, types.Array) and a.ndim == 1 and a.layout == "C"):
            raise errors.TypingError(f"unchecked() needs a 1-D C-contiguous array, not {a}")
        sig = types.CPointer(a.dtype)(a)

        def codegen(context, builder, signature, args):
            return context.make_array(signature.args[0])(context, builder, args[0]).data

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

