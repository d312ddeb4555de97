"""Test-session settings: the on-disk caches (aircraft compositions, ftfc.experiment.cache) go to
a temporary folder of this session, not the user's ~/.cache, so the suite neither reads designs
made by other code nor leaves files behind (``FTFC_TEST_CACHE_DIR`` names a folder to use and keep
instead, for repeated local runs). Set here, at import, so campaign worker processes
inherit it.
"""

import os
import tempfile

if os.environ.get("FTFC_TEST_CACHE_DIR"):  # a developer's own folder, kept between sessions
    os.environ["FTFC_CACHE_DIR"] = os.environ["FTFC_TEST_CACHE_DIR"]
else:
    _CACHE = tempfile.TemporaryDirectory(prefix="ftfc-test-cache-")
    os.environ["FTFC_CACHE_DIR"] = _CACHE.name


def pytest_configure(config):
    """Compile the two drivers' kernels once, before any test, into this session's cache, each
    in a child process at once (:func:`ftfc.experiment.kernels.prepare_kernels`, what a campaign
    does). Run in the controlling process only (under pytest-xdist, before its workers start), so
    no two processes compile the same kernel at once; every test process then loads them from
    the cache."""
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has compiled
        return
    from ftfc.experiment.kernels import KERNELS, kernels_ready, prepare_kernels

    prepare_kernels(KERNELS, concurrent=True)
    missing = [k for k in KERNELS if not kernels_ready(k)]
    if missing:
        raise RuntimeError(f"compiling the kernels {missing} failed (see above)")
