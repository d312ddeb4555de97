"""On-disk cache of closed-loop designs, so a JSBSim design is made once, not once per process.

A JSBSim design costs a trim, a linearisation, two bank designs and the import of the design
tools (scipy.signal, python-control): about 2 s, paid again by every ``ftfc run``, every
campaign and every ``--resume``. :func:`load` and :func:`store` keep designs as pickles under
:func:`cache_dir`, keyed by what the design depends on (:func:`ftfc.experiment.build.design_key`: the
scenario without its faults and seed, and the thresholds file's bytes) and by
:func:`fingerprint`: the source of the whole ``ftfc`` package, the ``aircraft/`` files and the
versions of Python, numpy, scipy, control and jsbsim. Any change to the code or the
libraries therefore misses the cache, and a stale design cannot be flown.

``FTFC_CACHE_DIR`` chooses the folder, as for the aircraft compositions (designs go to its
``designs/``; default ``~/.cache/ftfc/designs``); ``FTFC_DESIGN_CACHE=off`` turns it off. A
file that cannot be read is ignored and made again; writes are atomic (a temporary file
renamed), so concurrent workers are safe.
"""

from __future__ import annotations

import functools
import hashlib
import os
import pickle
import platform
import tempfile
from pathlib import Path
from typing import Any

__all__ = ["cache_dir", "fingerprint", "load", "store"]

_PACKAGE = Path(__file__).resolve().parents[1]  # the ftfc package folder


def cache_dir() -> Path | None:
    """The designs folder (next to the aircraft compositions of :mod:`ftfc.plant.jsbsim.aircraft`), or None
    when the design cache is off (``FTFC_DESIGN_CACHE=off``)."""
    if os.environ.get("FTFC_DESIGN_CACHE", "").strip().lower() in ("off", "0", "no", "false"):
        return None
    env = os.environ.get("FTFC_CACHE_DIR")
    if env:
        return Path(env).expanduser() / "designs"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ftfc" / "designs"


@functools.lru_cache(maxsize=1)
def fingerprint() -> str:
    """Hash of the package source, the aircraft files and the numerical libraries' versions."""
    from importlib import metadata

    h = hashlib.sha256()
    roots = [_PACKAGE, _PACKAGE.parent / "aircraft"]
    for root in roots:
        if not root.is_dir():
            continue
        for path in sorted(p for p in root.rglob("*") if p.is_file()
                           and p.suffix in (".py", ".toml", ".xml", ".json")
                           and "__pycache__" not in p.parts):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(path.read_bytes())
    versions = [platform.python_version()]
    for dist in ("numpy", "scipy", "control", "jsbsim"):
        try:
            versions.append(f"{dist}={metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{dist}=?")
    h.update(";".join(versions).encode())
    return h.hexdigest()[:24]


def _path(key: str) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f"{key[:32]}-{fingerprint()}.pkl"


def load(key: str) -> Any | None:
    """The design stored under ``key`` for this code, or None (absent, off, unreadable)."""
    path = _path(key)
    if path is None or not path.is_file():
        return None
    try:
        with path.open("rb") as fh:
            stored_key, value = pickle.load(fh)
    except Exception:  # noqa: BLE001 - a damaged or foreign file: make the design again
        return None
    return value if stored_key == key else None


def store(key: str, value: Any) -> None:
    """Keep ``value`` under ``key`` (atomically; silently skipped if the folder is not
    writable: the cache only saves time)."""
    path = _path(key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".pkl")
        try:
            with os.fdopen(fd, "wb") as fh:
                pickle.dump((key, value), fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        _prune(path.parent)
    except OSError:
        pass


#: designs kept at most (oldest first out; each about 35 kB): every code change makes new ones
MAX_FILES = 256


def _prune(folder: Path) -> None:
    files = sorted(folder.glob("*.pkl"), key=lambda p: p.stat().st_mtime)
    for old in files[:max(0, len(files) - MAX_FILES)]:
        old.unlink(missing_ok=True)
