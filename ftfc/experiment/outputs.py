"""Output paths, checked before anything flies.

Every command that writes (``run``, ``campaign``, ``design``, ``report``, ``compare``,
``calibrate``) checks its output first, so that a bad ``-o`` costs nothing: :func:`check_folder`
for an output folder (writable, created if missing), :func:`check_file` for an output file (its
folder must exist and be writable). Writability is asked of the kernel (``access(2)``, which also
answers for read-only file systems), so a refused path is left exactly as it was. Both refuse
kernel file systems (``/proc``, ``/sys``: writing there changes the running system, not a
file). :func:`run_folder_state` tells an empty folder from an earlier ``ftfc run`` folder and from
a folder holding other files, for ``ftfc run --force``.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

from ftfc.core.errors import OutputError

__all__ = ["check_folder", "check_file", "run_folder_state", "replace_run_folder", "RUN_FILES"]

#: Files an ``ftfc run`` folder holds besides its figures (``*.png``).
RUN_FILES = ("timeseries.csv", "twin_timeseries.csv", "unaccommodated_timeseries.csv",
             "summary.json", "design.json", "scenario.json",
             "design_record.json")  # ftfc.experiment.results.RUN_RECORD_NAME
#: The report ``ftfc report RUN_DIR`` writes into a run folder (``report/report.json`` in it).
REPORT_DIR = "report"

_KERNEL_FS = (Path("/proc"), Path("/sys"))


def _fail(path: Path, option: str, what: str) -> OutputError:
    return OutputError(f"{option} {path}: {what}")


def _resolved(path: Path, option: str) -> Path:
    if "\x00" in str(path):
        raise _fail(path, option, "is not a path (it holds a NUL byte)")
    try:
        full = path.expanduser().resolve()
    except (OSError, RuntimeError, ValueError) as exc:
        raise _fail(path, option, f"cannot be resolved ({exc})") from None
    for fs in _KERNEL_FS:
        if full == fs or fs in full.parents:
            raise _fail(path, option, f"is under {fs}, a kernel file system, not a place for "
                        "results; give a folder of your own")
    return full


def _nearest_existing(full: Path) -> Path:
    cur = full
    while not cur.exists() and cur != cur.parent:
        cur = cur.parent
    return cur


def _writable(folder: Path, path: Path, option: str) -> None:
    if not os.access(folder, os.W_OK | os.X_OK):
        raise _fail(path, option, f"cannot write in {folder} (no permission or a read-only file "
                    "system); give a writable folder")


def check_folder(path: str | Path, option: str = "-o", *, create: bool = True) -> Path:
    """The output folder ``path``, checked (and created, with ``create``) before anything flies.

    Raises
    ------
    OutputError
        ``path`` is a file, lies under a file, is under ``/proc`` or ``/sys``, or cannot be
        created or written; one line naming the option and the path.
    """
    path = Path(path)
    full = _resolved(path, option)
    if full.exists() and not full.is_dir():
        raise _fail(path, option, "is a file, not a folder; give a folder (it is created if "
                    "missing)")
    above = _nearest_existing(full)
    if not above.is_dir():
        raise _fail(path, option, f"lies under {above}, which is a file, not a folder")
    _writable(above, path, option)
    if create:
        try:
            full.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise _fail(path, option, f"cannot be created ({exc.strerror}); give a writable "
                        "folder") from None
    return path


def check_file(path: str | Path, option: str = "-o", suffixes: tuple[str, ...] = ()) -> Path:
    """The output file ``path``, checked before anything is computed: the suffix (if
    ``suffixes``), its folder exists and is writable, the path is not a folder.

    Raises
    ------
    OutputError
        One line naming the option and the path.
    """
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise _fail(path, option, f"has suffix {path.suffix!r}; use {' or '.join(suffixes)}")
    full = _resolved(path, option)
    if full.is_dir():
        raise _fail(path, option, "is a folder; give a file name")
    parent = full.parent
    if not parent.exists():
        above = _nearest_existing(parent)
        if not above.is_dir():
            raise _fail(path, option, f"lies under {above}, which is a file, not a folder")
        raise _fail(path, option, f"folder {parent} does not exist; create it first")
    if not parent.is_dir():
        raise _fail(path, option, f"lies under {parent}, which is a file, not a folder")
    if full.exists() and not os.access(full, os.W_OK):
        raise _fail(path, option, "exists and cannot be written")
    _writable(parent, path, option)
    return path


def _is_run_folder(folder: Path) -> bool:
    try:
        doc = json.loads((folder / "scenario.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return (isinstance(doc, dict) and {"path", "hash", "scenario"} <= set(doc)
            and (folder / "summary.json").is_file())


def _run_entries_only(folder: Path) -> bool:
    """Every entry is a file of a run folder (RUN_FILES, figures), or a run folder itself."""
    for entry in folder.iterdir():
        if entry.is_dir() and entry.name == REPORT_DIR and (entry / "report.json").is_file():
            continue  # the run's own report (ftfc report RUN_DIR)
        if entry.is_dir():
            if not (_is_run_folder(entry) and _run_entries_only(entry)):
                return False
        elif not (entry.name in RUN_FILES or entry.suffix == ".png"):
            return False
    return True


def run_folder_state(folder: str | Path) -> str:
    """``"empty"`` (missing or empty), ``"run"`` (written by ``ftfc run``: one run folder, or
    one run folder per scenario, and nothing else) or ``"other"``."""
    folder = Path(folder)
    if not folder.exists() or not any(folder.iterdir()):
        return "empty"
    single = _is_run_folder(folder)
    if _run_entries_only(folder) and (single or all(_is_run_folder(e) for e in folder.iterdir())):
        return "run"
    return "other"


def replace_run_folder(folder: str | Path) -> None:
    """Empty a folder that :func:`run_folder_state` calls ``"run"`` (``ftfc run --force``)."""
    folder = Path(folder)
    if run_folder_state(folder) == "other":  # checked again: never empty a foreign folder
        raise OutputError(f"-o {folder}: holds files ftfc run did not write; not replaced")
    for entry in folder.iterdir():
        if entry.is_dir():
            shutil.rmtree(entry)
        else:
            entry.unlink()
