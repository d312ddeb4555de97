"""Strict JSON for what ftfc stores: one conversion for run summaries, design records and
campaign files.

:func:`json_ready` returns a copy that ``json.dumps(..., allow_nan=False)`` accepts: mappings
with string keys, lists for tuples and arrays (shape kept), Python bool/int/float for numpy
scalars, ``None`` for NaN and infinities (JSON has neither), ``[real, imag]`` for complex
numbers (a complex array becomes nested lists of such pairs).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["json_ready"]


def json_ready(obj: Any) -> Any:
    """A copy of ``obj`` that strict JSON accepts (see the module docstring)."""
    if isinstance(obj, Mapping):
        return {str(k): json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_ready(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (complex, np.complexfloating)):
        return [json_ready(obj.real), json_ready(obj.imag)]
    return obj
