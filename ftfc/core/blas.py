"""One maths-library thread for a process of ftfc's.

Every matrix ftfc multiplies or factorises is small (a dozen rows at most), too small for
OpenBLAS to share it between threads, yet OpenBLAS's threads wake for some of those calls and
then spin, waiting for more work, for about 0.1 s of a core each time: one
``scipy.linalg.expm`` or ``scipy.linalg.solve`` of a 6 x 6 matrix cost the other threads
0.11 CPU-s in the second after it (measured 2026-12-22, scipy 1.17.1's OpenBLAS on 2 cores).
A linear batch discretises its plant with ``expm`` at its start: a batch of 1,000 paper runs on
one compiled thread, 0.38-0.40 s, used 0.49 CPU-s, and 0.40 with one OpenBLAS thread (on two
compiled threads the difference in wall time was within the machine's noise). A campaign
worker is one core's worth of work, and an idle pool in it spun 5 of 17.6 CPU-s of a JSBSim
campaign. The ``ftfc`` command and every campaign worker therefore run OpenBLAS with one
thread (:func:`one_blas_thread`); a program that calls ftfc as a library can do the same, or
set ``OPENBLAS_NUM_THREADS=1`` before importing numpy.
"""

from __future__ import annotations

import os
from typing import Any

__all__ = ["one_blas_thread", "blas_threads"]


#: OpenBLAS's own names of its thread-count functions (``set``/``get``), by build: plain,
#: scipy's wheels' prefix, the 64-bit-integer builds' suffix (numpy's)
_BLAS_NAMES = ("openblas_{}_num_threads", "scipy_openblas_{}_num_threads",
               "openblas_{}_num_threads64_", "scipy_openblas_{}_num_threads64_")


def _loaded_openblas(verb: str) -> dict[str, Any]:
    """Each OpenBLAS library loaded in this process (its file name) and its ``verb``
    (``"set"`` or ``"get"``) thread-count function; empty where ``/proc/self/maps`` cannot be
    read (not Linux)."""
    import ctypes

    try:
        with open("/proc/self/maps") as f:
            paths = sorted({ln.split()[-1] for ln in f if "openblas" in ln.rsplit("/", 1)[-1]})
    except OSError:
        return {}
    found = {}
    for path in paths:
        try:
            lib = ctypes.CDLL(path)  # loaded already: the same library, not a second copy
        except OSError:
            continue
        for name in _BLAS_NAMES:
            fn = getattr(lib, name.format(verb), None)
            if fn is not None:
                found[os.path.basename(path)] = fn
                break
    return found


def one_blas_thread() -> list[str]:
    """Run OpenBLAS with one thread in this process: every OpenBLAS library loaded already
    (numpy's and scipy's each bring their own) is set to one thread, and
    ``OPENBLAS_NUM_THREADS=1`` goes into the environment for those loaded later (scipy's loads
    with ``scipy.linalg``) and for child processes. Returns the file names of the libraries it
    set.

    The environment alone is not enough: OpenBLAS reads it when it loads, which in the ``ftfc``
    command happens at the first numpy import and in a forked campaign worker in its parent.
    The loaded libraries are found in ``/proc/self/maps`` (Linux); elsewhere, or for another
    BLAS, only the environment is set."""
    import ctypes

    os.environ["OPENBLAS_NUM_THREADS"] = "1"
    done = []
    for name, setter in _loaded_openblas("set").items():
        setter.argtypes = [ctypes.c_int]
        setter(1)
        done.append(name)
    return done


def blas_threads() -> dict[str, int]:
    """The thread count of each OpenBLAS library loaded in this process, by file name."""
    return {name: int(get()) for name, get in _loaded_openblas("get").items()}
