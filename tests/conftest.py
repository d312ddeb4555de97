"""Test-session settings: the on-disk caches (aircraft compositions, ftfc.experiment.cache) go to
a temporary folder of this session, not the user's ~/.cache, so the suite neither reads designs
made by other code nor leaves files behind. Set here, at import, so campaign worker processes
inherit it.
"""

import os
import tempfile

_CACHE = tempfile.TemporaryDirectory(prefix="ftfc-test-cache-")
os.environ["FTFC_CACHE_DIR"] = _CACHE.name


def pytest_sessionstart(session):
    """Compile the two drivers' kernels once, before any test, into this session's cache: the
    batch driver's in a child process while this one compiles the JSBSim driver's (two cores,
    about 2.5 minutes on a fresh cache). Without it, tests that start worker processes compile
    the same kernels in every worker at once."""
    import subprocess
    import sys

    child = subprocess.Popen([sys.executable, "-c",
                              "from ftfc.loop import batch; batch.warm_up()"])
    from ftfc.loop import step

    step.warm_up()
    if child.wait() != 0:
        raise RuntimeError("compiling the batch driver failed (see above)")
