"""Test-session settings: the on-disk caches (aircraft compositions, ftfc.experiment.cache) go to
a temporary folder of this session, not the user's ~/.cache, so the suite neither reads designs
made by other code nor leaves files behind. Set here, at import, so campaign worker processes
inherit it.
"""

import os
import tempfile

_CACHE = tempfile.TemporaryDirectory(prefix="ftfc-test-cache-")
os.environ["FTFC_CACHE_DIR"] = _CACHE.name
