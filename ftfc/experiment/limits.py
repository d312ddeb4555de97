"""Size limits: what a run or a campaign would hold in memory, estimated before anything flies.

A run records its time series (states, the three sensor readings, commands, actuator positions
and gains, residual norms and flags, decisions) at every iteration, for itself and its twins, and
then copies them into tables and figures; a campaign holds its plan (one validated scenario per
run) and, in each worker, one task. :func:`run_bytes` and :func:`campaign_bytes` estimate that
from the iterations and the record width; :func:`check_fits` refuses an estimate above
:func:`memory_limit_bytes` (the machine's memory, or a lower container or process limit) with
one line that says the estimate and the limit. The estimates are upper-side: their constants
were measured (see each) and rounded up, so what is refused could not fit, and what is accepted
may still be slow, but it does not end in a memory error after minutes of flying.
"""

from __future__ import annotations

import os
import resource
from pathlib import Path

from ftfc.core.errors import ScenarioError

__all__ = ["memory_limit_bytes", "record_width", "run_bytes", "campaign_bytes", "check_fits",
           "human_bytes", "PLANNED_RUN_BYTES"]

#: Bytes per recorded value and iteration of a flight, all copies included: the loop's float64
#: record, the time-series table made from it, the figure lines and the CSV writer's buffers.
#: Measured with tracemalloc over run_scenario + write_run (figures on): the paper's sensor case
#: at 100,000 iterations, 3 flights of 55 values, peaked at 12.6 bytes per value; b747_beta_bias
#: (2 flights) grew by 13.8 bytes per value and added iteration between 40 s and 120 s of
#: flight. 32 is that with a factor of about 2 for what those cases lack.
BYTES_PER_VALUE = 32

#: Bytes per linear run-step of a campaign chunk (flown without a record: the tracking error,
#: the noise draws and the per-step work arrays). Measured with tracemalloc: 64-run chunks of the
#: paper model with their twins at 1,000 and 10,000 iterations, 11.5 and 8.3 bytes per run-step.
CHUNK_BYTES_PER_RUN_STEP = 32

#: Bytes of one planned run (its validated scenario and overrides): the envelope campaign's plan
#: (2,520 runs) peaked at 8.9 kB per run (tracemalloc); about twice that.
PLANNED_RUN_BYTES = 16_000

#: Fixed cost of a process that flies (Python, numpy, JSBSim, numba, the design) [bytes]; a
#: process that had flown one 35 s JSBSim run peaked at 283 MiB resident.
PROCESS_BYTES = 400 * 2**20


def memory_limit_bytes() -> int:
    """The memory this process may use [bytes]: the machine's physical memory, or less where a
    container (cgroup) or a process limit (``ulimit -v``) says so."""
    limits = []
    try:
        limits.append(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        pass
    for path in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(path).read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            limits.append(int(text))
    for res in (resource.RLIMIT_AS, resource.RLIMIT_DATA):
        soft, _ = resource.getrlimit(res)
        if soft not in (resource.RLIM_INFINITY, -1) and soft > 0:
            limits.append(soft)
    return min(limits) if limits else 2**63


def record_width(n_states: int, n_outputs: int, n_inputs: int, n_segments: int,
                 n_references: int = 1) -> int:
    """Values recorded per iteration of one flight: states, the sensors in use, primary and
    redundant readings, three command vectors, segment positions and gains, references, the
    norm and flag of every residual (one per output and per input), decisions and the JSBSim
    extras (altitude, airspeed, Mach, bank)."""
    n_res = n_outputs + n_inputs
    return (n_states + 3 * n_outputs + 3 * n_inputs + 2 * n_segments + n_references
            + 2 * n_res + n_outputs + 8)


def run_bytes(iterations: int, width: int, flights: int) -> int:
    """Estimated peak memory of one ``ftfc run`` [bytes]: iterations x width x flights (the run,
    its fault-free twin, the unaccommodated copy) x :data:`BYTES_PER_VALUE`."""
    return int(iterations) * int(width) * int(flights) * BYTES_PER_VALUE


def campaign_bytes(n_runs: int, workers: int, task_bytes: int) -> int:
    """Estimated peak memory of a campaign [bytes]: the plan in the parent, and in each worker
    process its fixed cost and its largest task."""
    return int(n_runs) * PLANNED_RUN_BYTES + int(workers) * (PROCESS_BYTES + int(task_bytes))


def human_bytes(n: float) -> str:
    """``"3.2 GiB"``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} EiB"  # pragma: no cover


def check_fits(estimate: float, where: str, how: str, change: str) -> None:
    """Refuse ``estimate`` bytes above :func:`memory_limit_bytes`.

    Raises
    ------
    ScenarioError
        ``"<where>: <how> needs about <estimate>, more than the <limit> this machine allows;
        <change>"``.
    """
    limit = memory_limit_bytes()
    if estimate > limit:
        est = human_bytes(estimate) if estimate < 2**80 else f"{estimate:.2e} bytes"
        raise ScenarioError(f"{where}: {how} needs about {est} of memory, more than the "
                            f"{human_bytes(limit)} this machine allows; {change}")
