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

__all__ = ["jit", "direct", "JIT_SOURCES", "jit_fingerprint", "jit_cache_dir"]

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
