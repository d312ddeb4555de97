"""On-disk cache of closed-loop designs, so a JSBSim design is made once, not once per process.

A JSBSim design costs a trim, a linearisation, two bank designs and the import of the design
tools (scipy.signal, python-control): about 2 s, paid again by every ``ftfc run``, every
campaign and every ``--resume``. :func:`load` and :func:`store` keep designs under
:func:`cache_dir`, keyed by what the design depends on (:func:`ftfc.experiment.build.design_key`:
the scenario without its faults and seed, and the thresholds file's bytes) and by
:func:`fingerprint`: the source of the whole ``ftfc`` package, the ``aircraft/`` files and the
versions of Python, numpy, scipy, control and jsbsim. Any change to the code or the libraries
therefore misses the cache, and a stale design cannot be flown.

Format: no pickle, nothing in an entry can execute. An entry is two files, ``<name>.json`` (the
structure: every field of every frozen dataclass of the design, numbers and strings as JSON) and
``<name>.npz`` (the arrays, read with ``allow_pickle=False``). The (de)serialiser walks dataclass
fields generically, so a field added to :class:`~ftfc.fdi.uio.UIOInfo`,
:class:`~ftfc.fdi.signature.SignatureTable` or any other class of a design needs no change here;
only the classes named in :data:`ALLOWED_CLASSES` are ever rebuilt (a new dataclass *type* in a
design must be added there, and :func:`store` says so). The JSON records the SHA-256 of the
whole content (structure and array bytes), checked on every load: a damaged or edited entry
is made again, and one line on stderr says so. The hash guards against damage and edits, not
against someone who can write the cache folder and recompute it; the allowlist is what keeps
such a person from running code.

``FTFC_CACHE_DIR`` chooses the folder, as for the aircraft compositions (designs go to its
``designs/``; default ``~/.cache/ftfc/designs``); ``FTFC_DESIGN_CACHE=off`` turns it off. Writes
are atomic (temporary files renamed), so concurrent workers are safe.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import io
import json
import math
import os
import platform
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["cache_dir", "fingerprint", "fingerprint_parts", "load", "store", "encode", "decode",
           "ALLOWED_CLASSES", "CACHE_FORMAT", "CacheFormatError"]

_PACKAGE = Path(__file__).resolve().parents[1]  # the ftfc package folder

#: Format tag of an entry's JSON document.
CACHE_FORMAT = "ftfc-design-cache/1"

#: The only classes an entry may rebuild ("module.QualName"). A design made of another
#: dataclass is not stored (one line on stderr names the class to add here).
ALLOWED_CLASSES = (
    "ftfc.ftc.closed_loop.ClosedLoopDesign",
    "ftfc.ftc.lqr.OutputFeedback",
    "ftfc.core.models.LinearModel",
    "ftfc.core.settings.EvaluationSettings",
    "ftfc.core.settings.AccommodationSettings",
    "ftfc.core.actuators.SegmentLayout",
    "ftfc.fdi.banks.ObserverBank",
    "ftfc.fdi.banks.BankObserver",
    "ftfc.fdi.banks.BankInfo",
    "ftfc.fdi.banks.StackedObservers",
    "ftfc.fdi.uio.UnknownInputObserver",
    "ftfc.fdi.uio.UIOInfo",
    "ftfc.fdi.signature.SignatureTable",
)

#: designs kept at most (oldest first out; each about 40 kB): every code change makes new ones
MAX_FILES = 256


class CacheFormatError(TypeError):
    """A value cannot be stored, or an entry cannot be rebuilt, in the cache format."""


# ---------------------------------------------------------------------------------------------
# where, and for which code
# ---------------------------------------------------------------------------------------------
def cache_dir() -> Path | None:
    """The designs folder (next to the aircraft compositions of :mod:`ftfc.plant.jsbsim.aircraft`),
    or None when the design cache is off (``FTFC_DESIGN_CACHE=off``)."""
    if os.environ.get("FTFC_DESIGN_CACHE", "").strip().lower() in ("off", "0", "no", "false"):
        return None
    env = os.environ.get("FTFC_CACHE_DIR")
    if env:
        return Path(env).expanduser() / "designs"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ftfc" / "designs"


def _tree_hash(root: Path, suffixes: tuple[str, ...]) -> str:
    h = hashlib.sha256()
    if root.is_dir():
        for path in sorted(p for p in root.rglob("*") if p.is_file() and p.suffix in suffixes
                           and "__pycache__" not in p.parts):
            h.update(str(path.relative_to(root.parent)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()[:24]


@functools.lru_cache(maxsize=1)
def fingerprint_parts() -> dict[str, Any]:
    """What every result depends on besides its inputs, in three parts: ``package_source``
    (hash of the ftfc package's files), ``aircraft_files`` (hash of ``aircraft/``) and
    ``libraries`` (Python, numpy, scipy, control and jsbsim versions)."""
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for dist in ("numpy", "scipy", "control", "jsbsim"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            versions[dist] = "?"
    return {
        "package_source": _tree_hash(_PACKAGE, (".py", ".toml", ".xml", ".json")),
        "aircraft_files": _tree_hash(_PACKAGE.parent / "aircraft", (".py", ".toml", ".xml", ".json")),
        "libraries": versions,
    }


def fingerprint() -> str:
    """Hash of :func:`fingerprint_parts`: the package source, the aircraft files and the
    numerical libraries' versions."""
    text = json.dumps(fingerprint_parts(), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:24]



# ---------------------------------------------------------------------------------------------
# the format: a JSON tree and named arrays
# ---------------------------------------------------------------------------------------------
def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _float(v: float) -> Any:
    return v if math.isfinite(v) else {"__float__": repr(v)}


def encode(value: Any) -> tuple[Any, dict[str, np.ndarray]]:
    """``value`` as a JSON-ready tree and the arrays it refers to by name.

    Dataclass instances (of :data:`ALLOWED_CLASSES`) become ``{"__dataclass__": name, "fields":
    {...}}`` with every field; arrays and numpy scalars go to the arrays; tuples, slices,
    complex and non-finite numbers are tagged so that :func:`decode` gives them back as they
    were; an object met twice (a model shared by both banks) is stored once and shared again.

    Raises
    ------
    CacheFormatError
        A value of a type the format does not hold (a class outside the allowlist, an object
        array, a mapping that is not a dict, ...), naming it and where it was found.
    """
    arrays: dict[str, np.ndarray] = {}
    memo: dict[int, dict[str, Any]] = {}  # id -> the node that refers to it again
    keep: list[Any] = []  # memoised objects stay alive, so their ids are not reused

    def enc(v: Any, where: str) -> Any:
        if v is None or isinstance(v, (bool, str)):
            return v
        if isinstance(v, int) and not isinstance(v, np.integer):
            return v
        if isinstance(v, float) and not isinstance(v, np.floating):
            return _float(v)
        if isinstance(v, complex) and not isinstance(v, np.complexfloating):
            return {"__complex__": [_float(v.real), _float(v.imag)]}
        if id(v) in memo:
            return dict(memo[id(v)])
        if isinstance(v, (np.ndarray, np.generic)):
            arr = np.asarray(v)
            if arr.dtype.hasobject:
                raise CacheFormatError(f"{where}: an object array cannot be stored")
            name = f"a{len(arrays)}"
            arrays[name] = arr if arr.flags.c_contiguous else arr.copy(order="C")
            node: dict[str, Any] = {"__array__" if isinstance(v, np.ndarray) else "__scalar__": name}
            if isinstance(v, np.ndarray) and not v.flags.writeable:
                node["readonly"] = True  # frozen in depth, as the design made it
            memo[id(v)] = node
            keep.append(v)
            return dict(node)
        if isinstance(v, tuple):
            return {"__tuple__": [enc(x, f"{where}[{i}]") for i, x in enumerate(v)]}
        if isinstance(v, list):
            return [enc(x, f"{where}[{i}]") for i, x in enumerate(v)]
        if type(v) is dict:
            return {"__dict__": [[enc(k, f"{where} key"), enc(x, f"{where}[{k!r}]")]
                                 for k, x in v.items()]}
        if isinstance(v, slice):
            return {"__slice__": [enc(v.start, where), enc(v.stop, where), enc(v.step, where)]}
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            name = _qualname(type(v))
            if name not in ALLOWED_CLASSES:
                raise CacheFormatError(f"{where}: class {name} is not in "
                                       "ftfc.experiment.cache.ALLOWED_CLASSES; add it there")
            ref = len(keep)
            memo[id(v)] = {"__ref__": ref}
            keep.append(v)
            fields = {f.name: enc(getattr(v, f.name), f"{where}.{f.name}")
                      for f in dataclasses.fields(v)}
            return {"__dataclass__": name, "id": ref, "fields": fields}
        raise CacheFormatError(f"{where}: a {type(v).__module__}.{type(v).__qualname__} cannot "
                               "be stored")

    return enc(value, "value"), arrays


def _allowed(name: str) -> type:
    if name not in ALLOWED_CLASSES:
        raise CacheFormatError(f"class {name!r} is not allowed")
    module, _, qual = name.rpartition(".")
    cls = getattr(importlib.import_module(module), qual, None)
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise CacheFormatError(f"{name} is not a dataclass")
    return cls


def decode(tree: Any, arrays: Any) -> Any:
    """The value :func:`encode` was given, rebuilt from its tree and arrays.

    Dataclasses are rebuilt through their constructor (their own checks run again) with every
    field the class has now; a stored field set that differs from the class's is an error.

    Raises
    ------
    CacheFormatError
        Anything the format does not allow (an unknown tag, a class outside the allowlist,
        a missing array, fields that do not match the class).
    """
    built: dict[Any, Any] = {}  # object id or array name -> the object rebuilt

    def dec(v: Any) -> Any:
        if v is None or isinstance(v, (bool, str, int, float)):
            return v
        if isinstance(v, list):
            return [dec(x) for x in v]
        if not isinstance(v, dict) or not v:
            raise CacheFormatError(f"unexpected node {str(v)[:80]!r}")
        if "__dataclass__" in v:
            cls = _allowed(v["__dataclass__"])
            stored = v.get("fields")
            fields = dataclasses.fields(cls)
            if not isinstance(stored, dict) or set(stored) != {f.name for f in fields}:
                raise CacheFormatError(f"{v['__dataclass__']}: stored fields do not match the class")
            values = {f.name: dec(stored[f.name]) for f in fields}
            obj = cls(**{f.name: values[f.name] for f in fields if f.init})
            for f in fields:
                if not f.init:
                    object.__setattr__(obj, f.name, values[f.name])
            built[v.get("id")] = obj
            return obj
        readonly = v.get("readonly") is True and "__array__" in v
        if len(v) != 1 + readonly:
            raise CacheFormatError(f"unexpected node {str(v)[:80]!r}")
        tag = next((k for k in v if k.startswith("__")), "")
        x = v.get(tag)
        if tag == "__ref__":
            if x not in built:
                raise CacheFormatError(f"reference to object {x!r} before it was stored")
            return built[x]
        if tag in ("__array__", "__scalar__"):
            if not isinstance(x, str) or x not in arrays:
                raise CacheFormatError(f"array {x!r} is missing")
            if (tag, x) not in built:
                arr = np.asarray(arrays[x])
                if readonly:
                    arr.setflags(write=False)
                built[(tag, x)] = arr if tag == "__array__" else arr[()]
            return built[(tag, x)]
        if tag == "__float__":
            if x not in ("nan", "inf", "-inf"):
                raise CacheFormatError(f"bad float {x!r}")
            return float(x)
        if tag == "__complex__":
            re, im = (dec(p) for p in x)
            return complex(re, im)
        if tag == "__tuple__":
            return tuple(dec(i) for i in x)
        if tag == "__dict__":
            return {_hashable(dec(k)): dec(i) for k, i in x}
        if tag == "__slice__":
            return slice(*(dec(p) for p in x))
        raise CacheFormatError(f"unknown tag {tag!r}")

    return dec(tree)


def _hashable(k: Any) -> Any:
    if isinstance(k, list):
        raise CacheFormatError("a list cannot be a dict key")
    return k


def _content_hash(tree_text: str, arrays: Any) -> str:
    h = hashlib.sha256(tree_text.encode())
    for name in sorted(arrays):
        arr = np.asarray(arrays[name])
        arr = arr if arr.flags.c_contiguous else arr.copy(order="C")
        h.update(f"\n{name} {arr.dtype.str} {arr.shape}\n".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# entries on disk
# ---------------------------------------------------------------------------------------------
def _paths(key: str) -> tuple[Path, Path] | None:
    folder = cache_dir()
    if folder is None:
        return None
    stem = folder / f"{key[:32]}-{fingerprint()}"
    return stem.with_suffix(".json"), stem.with_suffix(".npz")


def _say(msg: str) -> None:
    print(f"ftfc: design cache: {msg}", file=sys.stderr, flush=True)


def load(key: str) -> Any | None:
    """The design stored under ``key`` for this code, or None (absent, off, or not valid: a
    damaged, edited or foreign entry is reported on stderr in one line and made again)."""
    paths = _paths(key)
    if paths is None or not paths[0].is_file():
        return None
    meta_path, npz_path = paths
    try:
        doc = json.loads(meta_path.read_text(encoding="utf-8"))
        if not isinstance(doc, dict) or doc.get("format") != CACHE_FORMAT:
            raise CacheFormatError(f"format is not {CACHE_FORMAT!r}")
        with np.load(npz_path, allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
        tree_text = json.dumps(doc.get("tree"), sort_keys=True, separators=(",", ":"))
        if _content_hash(tree_text, arrays) != doc.get("sha256"):
            raise CacheFormatError("its content does not match its recorded SHA-256 (damaged or "
                                   "edited)")
        if doc.get("key") != key:
            raise CacheFormatError("it was stored under another key")
        return decode(doc["tree"], arrays)
    except Exception as exc:  # noqa: BLE001 - any damage: make the design again
        why = " ".join(str(exc).split())[:200] or type(exc).__name__
        _say(f"entry {meta_path.name} is not valid ({why}); making the design again")
        return None


def store(key: str, value: Any) -> None:
    """Keep ``value`` under ``key`` (atomically; silently skipped if the folder is not
    writable: the cache only saves time; a value the format cannot hold is reported on stderr
    and not stored)."""
    paths = _paths(key)
    if paths is None:
        return
    meta_path, npz_path = paths
    try:
        tree, arrays = encode(value)
    except CacheFormatError as exc:
        _say(f"not stored ({exc})")
        return
    tree_text = json.dumps(tree, sort_keys=True, separators=(",", ":"), allow_nan=False)
    doc = {"format": CACHE_FORMAT, "key": key, "fingerprint": fingerprint(),
           "sha256": _content_hash(tree_text, arrays), "tree": tree}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    try:
        meta_path.parent.mkdir(parents=True, exist_ok=True)
        # arrays first, structure last: the JSON names the content, so a reader that finds
        # the JSON finds its arrays (or, after a race, a mismatch that it rebuilds)
        _atomic_write(npz_path, buf.getvalue())
        _atomic_write(meta_path, (json.dumps(doc, sort_keys=True, separators=(",", ":"),
                                             allow_nan=False) + "\n").encode())
        _prune(meta_path.parent)
    except OSError:
        pass


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=path.suffix)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _prune(folder: Path) -> None:
    entries = sorted(folder.glob("*.json"), key=lambda p: p.stat().st_mtime)
    for old in entries[:max(0, len(entries) - MAX_FILES)]:
        old.unlink(missing_ok=True)
        old.with_suffix(".npz").unlink(missing_ok=True)
