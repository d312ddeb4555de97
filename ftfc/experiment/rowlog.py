"""The row log of a campaign folder: ``runs.jsonl``, one JSON line per run, appended as runs come.

:class:`RowLog` appends each row in one ``write`` and flushes and fsyncs it before the next, so a
kill leaves at most the last line cut; :func:`read_rows` reads the rows back for ``--resume``
(dropping, and with ``repair`` cutting away, a torn last line).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ftfc.core.errors import CampaignError

__all__ = ["RowLog", "read_rows"]


class RowLog:
    """Appends rows to a JSON-lines file, each flushed and fsync'ed before the next."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = open(path, "ab")

    def write(self, row: Mapping[str, Any]) -> None:
        # one write() per line: a kill leaves at most the last line cut, never two interleaved
        self._fh.write((json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n").encode())
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def close(self) -> None:
        self._fh.close()


def read_rows(path: str | Path, *, repair: bool = False) -> list[dict]:
    """The rows of a JSON-lines file written by a campaign.

    A last line without its newline (the process was killed while writing it) or that is not
    valid JSON is dropped; with ``repair`` it is also cut from the file, so appending continues
    on a clean line.

    Raises
    ------
    CampaignError
        A line other than the last is not valid JSON (the file was edited or is not a campaign's).
    """
    p = Path(path)
    if not p.exists():
        return []
    data = p.read_bytes()
    lines = data.split(b"\n")
    tail = lines.pop()  # b"" when the file ends with a newline
    good_end = len(data) - len(tail)
    rows = []
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i == len(lines) - 1 and not tail:
                good_end -= len(line) + 1
                break
            raise CampaignError(f"{p}: line {i + 1} is not valid JSON; the file was changed by "
                                "hand or belongs to no campaign; start again with a new -o folder") from None
    if repair and good_end != len(data):
        with open(p, "r+b") as fh:
            fh.truncate(good_end)
            fh.flush()
            os.fsync(fh.fileno())
    return rows
