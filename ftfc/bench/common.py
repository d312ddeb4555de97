"""What every benchmark shares: a line of the table, its error, the machine it ran on, and the
shipped scenarios it flies."""

from __future__ import annotations

import math
import os
import platform
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.core.errors import FtfcError

__all__ = ["BenchError", "BenchLine", "machine_info", "load_named", "DEFAULT_SCENARIOS"]

#: The shipped scenarios folder (next to the package in a source checkout).
DEFAULT_SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"


class BenchError(FtfcError):
    """A benchmark cannot run as asked (missing scenario, failing child process, ...)."""


@dataclass
class BenchLine:
    """One line of the table: what was measured, against which target."""

    name: str
    value: float
    unit: str
    target: float
    direction: str  # ">=" or "<"
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def met(self) -> bool:
        """Whether the measured value reaches the target."""
        if not math.isfinite(self.value):
            return False
        return self.value >= self.target if self.direction == ">=" else self.value < self.target

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready view (``met`` included)."""
        return {"name": self.name, "value": self.value, "unit": self.unit, "target": self.target,
                "direction": self.direction, "met": self.met, "details": self.details}


def machine_info() -> dict[str, Any]:
    """Where the figures come from: CPU model, cores, Python, numpy, jsbsim versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import jsbsim

        jv = jsbsim.__version__
    except Exception:  # noqa: BLE001 - informational only
        jv = None
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count()
    return {"cpu": cpu, "cores": cores, "python": platform.python_version(),
            "numpy": np.__version__, "jsbsim": jv, "platform": platform.platform()}


def load_named(scenarios: Path, name: str, overrides: dict[str, Any] | None = None):
    """The shipped scenario ``name`` of the folder ``scenarios``, with ``overrides``."""
    from ftfc.experiment.scenarios import load_scenario

    path = Path(scenarios) / f"{name}.toml"
    if not path.exists():
        raise BenchError(f"scenario {path} not found; give the scenarios folder with --scenarios")
    sc = load_scenario(path)
    return sc.with_overrides(overrides) if overrides else sc
