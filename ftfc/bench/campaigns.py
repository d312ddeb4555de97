"""Benchmarks 3 and 4 (see :mod:`ftfc.bench.benchmarks`), each campaign in a child process of
its own: the JSBSim campaign's 2-worker speed-up over the machine's own 2-process ceiling, and
the peak resident memory of a large linear campaign."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.bench.common import BenchError, BenchLine, machine_info

__all__ = ["bench_scaling", "bench_memory", "own_peak_rss"]


def _toml_str(p: Path) -> str:
    return json.dumps(str(p))  # a JSON string is a valid TOML basic string


def _write_jsbsim_campaign(folder: Path, scenarios: Path, runs: int, duration_s: float,
                           name: str = "scaling") -> Path:
    base = Path(scenarios) / "b747_nominal.toml"
    if not base.exists():
        raise BenchError(f"{base} not found; give the scenarios folder with --scenarios")
    path = folder / f"{name}.toml"
    path.write_text(f"""[campaign]
name = "bench_scaling"
description = "ftfc bench: {runs} short JSBSim runs for the 1-vs-2-worker scaling"
base = {_toml_str(base)}
master_seed = 6

[set]
"simulation.duration_s" = {float(duration_s)}
mode = "jsbsim"

[[faults]]
kind = "none"
runs = {int(runs)}
""")
    return path


def _write_memory_campaign(folder: Path, scenarios: Path, runs: int, chunk_size: int,
                           name: str = "memory") -> Path:
    base = Path(scenarios) / "paper_sensor_fault.toml"
    if not base.exists():
        raise BenchError(f"{base} not found; give the scenarios folder with --scenarios")
    cases = [("sensor", c, k) for c in ("beta", "p", "r", "phi") for k in ("bias", "drift")] + [
        ("actuator", c, k) for c in ("aileron", "rudder") for k in ("bias", "float")]
    per_case = max(1, int(math.ceil(runs / (len(cases) + 1))))
    text = f"""[campaign]
name = "bench_memory"
description = "ftfc bench: a large linear paper-model campaign, peak memory"
base = {_toml_str(base)}
master_seed = 7
runs_per_point = 1
chunk_size = {int(chunk_size)}

[monte_carlo]
"faults.0.onset_s" = {{ uniform = [1.0, 8.0] }}

[[faults]]
kind = "none"
runs = {per_case}
"""
    for target, comp, kind in cases:
        text += f"""
[[faults]]
target = "{target}"
component = "{comp}"
kind = "{kind}"
magnitude = 0.1
runs = {per_case}
"""
    path = folder / f"{name}.toml"
    path.write_text(text)
    return path


def own_peak_rss() -> int:
    """This process's peak resident memory [bytes]: ``VmHWM`` from ``/proc/self/status``
    (Linux), else ``getrusage``'s ``ru_maxrss`` (which on Linux also holds the peak of the
    process that started this one; see :func:`_campaign_child`)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _campaign_child(campaign: Path, out: Path, workers: int, cwd: Path,
                    env_extra: dict[str, str] | None = None) -> dict[str, Any]:
    """Fly a campaign in a child process; wall time and the child's peak RSS.

    The child's own peak is its memory image's high-water mark (``VmHWM`` of Linux's
    ``/proc/self/status``), not ``getrusage``'s ``ru_maxrss``: Linux carries into a new
    process the high-water mark of the process that started it (measured: a child that used
    11 MiB reported the 1,170 MiB of its parent), so the bench's own memory, large after it
    compiled the kernels, was read as the campaign's. Where ``/proc`` is not there,
    ``ru_maxrss`` stands in. The peak of the processes the campaign started is
    ``RUSAGE_CHILDREN``'s (each at least what it shared with the campaign when it started)."""
    code = ("import json, resource, sys, time; from ftfc.experiment.campaign import run_campaign; "
            "from ftfc.bench.campaigns import own_peak_rss; "
            "t = time.perf_counter(); "
            f"r = run_campaign({str(campaign)!r}, {str(out)!r}, workers={int(workers)}, "
            "progress=False); "
            "print(json.dumps({'wall': time.perf_counter() - t, 'runs': len(r.table), "
            "'rss': own_peak_rss(), "
            "'rss_children': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024}))")
    import resource

    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    # One BLAS thread per process: an idle OpenBLAS pool spins, and two workers with a pool
    # each oversubscribe two cores (measured: 5 of 17.6 CPU-s of a serial JSBSim campaign).
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               **(env_extra or {}))
    proc = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True,
                          env=env)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise BenchError(f"campaign {campaign.name} on {workers} worker(s) failed: "
                         f"{proc.stderr.strip()[-800:]}")
    info = json.loads(proc.stdout.strip().splitlines()[-1])
    info["wall_process"] = wall
    # CPU time of the child and its workers, and the load of the machine when it started: on a
    # shared machine two workers get two cores only if nobody else is computing.
    info["cpu_s"] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
    info["load_average_1min_at_start"] = load
    return info


def _bare_jsbsim_scaling(scenarios: Path, folder: Path, env_extra: dict[str, str],
                         steps: int = 100_000, pairs: int = 3) -> list[tuple[float, float]]:
    """What the machine itself gives, as ``pairs`` measurements taken back to back: the wall
    time [s] of ``steps`` bare ``fdm.run()`` of the composed B747 in one process, and that of
    the slower of two processes at once; ``2 * one / two`` is the ceiling of any 2-worker JSBSim
    speed-up here (shared caches, clock and memory).

    Every process flies once, from its trim (a flight continued from another measurement's end
    would be another flight): all ``3 * pairs`` are started, loaded and trimmed first, untimed,
    then released one or two at a time, each pair's two measurements within about two seconds
    of each other (one before two, then two before one, alternately). Before, one pair followed
    each repeat of the campaigns and the ceiling was the best one-process time over the best
    two-process time: 2.36 on 2026-12-22 (one process 3.43 and 3.64 s, two 3.95 and 2.90 s, a
    minute apart: the machine had sped up in between), which no two processes can reach."""
    base = Path(scenarios) / "b747_nominal.toml"
    code = ("import sys, time; from ftfc.experiment.scenarios import load_scenario; "
            "from ftfc.experiment.build import cached_design, build_plant; "
            f"sc = load_scenario({str(base)!r}); d, _ = cached_design(sc); "
            "run = build_plant(sc, d).fdm.run; "
            "print('ready', flush=True); sys.stdin.readline(); t = time.perf_counter(); "
            f"[run() for _ in range({int(steps)})]; print(time.perf_counter() - t)")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", **env_extra)
    procs = [subprocess.Popen([sys.executable, "-c", code], cwd=folder, env=env,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(3 * pairs)]

    def fail(pr: subprocess.Popen) -> BenchError:
        pr.kill()
        return BenchError(f"bare JSBSim child failed: {pr.communicate()[1].strip()[-400:]}")

    def release(group: list[subprocess.Popen]) -> float:
        """Release ``group`` at once; the slowest one's time [s]."""
        for pr in group:
            pr.stdin.write("go\n")
            pr.stdin.flush()
        out = []
        for pr in group:
            o, _ = pr.communicate()
            if pr.returncode != 0:
                raise fail(pr)
            out.append(float(o.strip().splitlines()[-1]))
        return max(out)

    try:
        for pr in procs:  # wait until every child is ready
            if pr.stdout.readline().strip() != "ready":
                raise fail(pr)
        result = []
        for i in range(pairs):
            alone, both = procs[3 * i], procs[3 * i + 1:3 * i + 3]
            if i % 2 == 0:
                t1 = release([alone])
                t2 = release(both)
            else:
                t2 = release(both)
                t1 = release([alone])
            result.append((t1, t2))
        return result
    finally:
        for pr in procs:
            if pr.poll() is None:
                pr.kill()
                pr.communicate()


def bench_scaling(scenarios: Path, runs: int, duration_s: float, folder: Path,
                  repeats: int = 2, ceiling_steps: int = 100_000,
                  ceiling_pairs: int = 3) -> BenchLine:
    """Wall time of a JSBSim campaign on 1 and 2 workers (child processes, from start to end),
    alternated ``repeats`` times, each pair of campaigns followed by ``ceiling_pairs``
    back-to-back measurements of the machine's ceiling (:func:`_bare_jsbsim_scaling`).

    The line is the best speed-up (best 1-worker time over best 2-worker time: a noisy
    neighbour slows a campaign, never speeds it up) over the median of the ceiling's pairs
    (each pair's two times taken within seconds of each other, so the machine's drift between
    minutes does not enter its ratio). The details keep each repeat's speed-up over the median
    of the pairs measured just after it (``paired_ratios``, their median), every pair, and the
    best-of-each ceiling (best one-process time over best two-process time)."""
    camp = _write_jsbsim_campaign(folder, scenarios, runs, duration_s)
    # The design (trim, linearisation, banks: about 2 s with the imports of the design tools)
    # is serial in both cases; it is made once, untimed, by a one-run campaign into a cache
    # folder of this benchmark, and every timed campaign loads it from there
    # (ftfc.experiment.cache), as a user's second campaign at a flight condition does.
    # Only the design is made afresh: the compiled kernels come from this installation's own
    # cache (a fresh FTFC_CACHE_DIR alone also moved them, and the primer compiled them for
    # 100-120 s in every run of this benchmark).
    from ftfc.core.jit import jit_cache_dir

    cache = {"FTFC_CACHE_DIR": str(folder / "design_cache"),
             "NUMBA_CACHE_DIR_FTFC_BASE": str(jit_cache_dir().parent)}
    primer = _write_jsbsim_campaign(folder, scenarios, 1, duration_s, name="scaling_primer")
    prime = _campaign_child(primer, folder / "scaling_primer", 1, folder, cache)
    ones, twos, measured = [], [], []
    for i in range(max(1, repeats)):  # each repeat's ceiling measured right after its campaigns
        ones.append(_campaign_child(camp, folder / f"scaling_w1_{i}", 1, folder, cache))
        twos.append(_campaign_child(camp, folder / f"scaling_w2_{i}", 2, folder, cache))
        measured.append(_bare_jsbsim_scaling(scenarios, folder, cache, ceiling_steps,
                                             max(1, ceiling_pairs)))
    one = min(ones, key=lambda d: d["wall_process"])
    two = min(twos, key=lambda d: d["wall_process"])
    pair_ratios = [[2.0 * t1 / t2 for t1, t2 in rep] for rep in measured]
    every = [t for rep in measured for t in rep]
    ceiling_value = float(np.median([r for rep in pair_ratios for r in rep]))
    ceiling = {"bare_jsbsim_steps": ceiling_steps, "ceiling_pairs": max(1, ceiling_pairs),
               "bare_1_process_s": [t1 for t1, _ in every],
               "bare_2_processes_slower_s": [t2 for _, t2 in every],
               "bare_jsbsim_pair_speedups": pair_ratios,
               "bare_jsbsim_2_process_speedup": ceiling_value,
               "bare_jsbsim_best_of_each_speedup":
                   2.0 * min(t1 for t1, _ in every) / min(t2 for _, t2 in every)}
    speedup = one["wall_process"] / two["wall_process"]
    # the machine's speed drifts between minutes: each repeat's speed-up over the ceiling
    # measured just after it, beside the best-of ratio of the headline
    paired = [(o["wall_process"] / t["wall_process"]) / float(np.median(r))
              for o, t, r in zip(ones, twos, pair_ratios)]
    return BenchLine(
        "JSBSim campaign 2/1-worker speed-up / machine's 2-process ceiling",
        speedup / ceiling_value, "ratio", 0.95, ">=",
        {"speedup_2_vs_1": speedup, "runs": runs, "duration_s": duration_s, "repeats": repeats,
         "design_cache": "warm (made by an untimed one-run campaign first)",
         "primer_wall_s": prime["wall_process"],
         "wall_1_worker_s": one["wall_process"], "wall_2_workers_s": two["wall_process"],
         "all_wall_1_worker_s": [d["wall_process"] for d in ones],
         "all_wall_2_workers_s": [d["wall_process"] for d in twos],
         "campaign_wall_1_worker_s": one["wall"], "campaign_wall_2_workers_s": two["wall"],
         "cpu_1_worker_s": one["cpu_s"], "cpu_2_workers_s": two["cpu_s"],
         "cores_used_2_workers": two["cpu_s"] / two["wall_process"], "blas_threads": 1,
         "load_average_at_start": [one["load_average_1min_at_start"],
                                   two["load_average_1min_at_start"]],
         "cores": machine_info()["cores"], "paired_ratios": paired,
         "paired_ratio_median": float(np.median(paired)), **ceiling})


def bench_memory(scenarios: Path, runs: int, chunk_size: int, folder: Path) -> BenchLine:
    """Peak resident memory of a child process flying a large linear campaign on one worker
    (the larger of its own peak and that of any process it started).

    A small campaign of the same kind flies first in a child of its own, so that the measured
    one loads the design from its cache, as every campaign after the first does. A campaign
    whose kernels are not compiled yet compiles them in a short-lived child process first
    (:mod:`ftfc.experiment.kernels`): the primer's peak and its compile child's are reported
    beside (measured 2026-12-22 with a fresh cache: the campaign process 610 MiB, its compile
    child 662 MiB; compiled in the campaign process itself, as before, 1,088 MiB)."""
    primer = _write_memory_campaign(folder, scenarios, 1, min(chunk_size, 8),
                                    name="memory_primer")
    prime = _campaign_child(primer, folder / "memory_primer_out", 1, folder)
    camp = _write_memory_campaign(folder, scenarios, runs, chunk_size)
    info = _campaign_child(camp, folder / "memory_out", 1, folder)
    peak = max(info["rss"], info["rss_children"])
    return BenchLine(
        "peak RSS, linear campaign", peak / 2**20, "MiB", 1024.0, "<",
        {"runs": info["runs"], "chunk_size": chunk_size, "wall_s": info["wall"],
         "campaign_runs_per_s": info["runs"] / info["wall"] if info["wall"] > 0 else None,
         "caches": "warm (compiled kernels and design loaded; a small campaign flew first)",
         "primer_runs": prime["runs"], "primer_wall_s": prime["wall"],
         "primer_peak_rss_mib": prime["rss"] / 2**20,
         "primer_children_peak_rss_mib": prime["rss_children"] / 2**20})
