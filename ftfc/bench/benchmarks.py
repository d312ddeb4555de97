"""Benchmarks (issues 6, 10 and 12): the speeds that matter, as ratios measured within one process run.

Benchmarks are not tests: nothing here asserts a time. :func:`run_benchmarks` measures, prints a
table (measured value, target, met or not) and returns it as a JSON-ready dict
(``ftfc bench -o bench.json``). The four measurements:

1. **nonlinear loop ratio** -- closed-loop JSBSim steps per second (B747, 120 Hz, LQR, both
   banks, evaluation, accommodation, sensor models, longitudinal hold:
   :func:`ftfc.loop.jsbsim.fly_jsbsim`) over bare ``fdm.run()`` steps per second of the same
   composed, trimmed aircraft at the same dt, alternated in this process (best of ``repeats``
   each, so a noisy neighbour slows both rather than one). Target >= 0.6 (issue 12); beside
   it the scheduled-design loop over the point-design loop, target >= 0.8 (issue 10).
2. **linear campaign throughput** -- runs per second of ``n_runs`` paper-model runs of
   ``n_steps`` iterations with random faults, flown as one vectorised batch
   (:func:`ftfc.loop.batch.simulate_linear`), against :func:`baseline_run`, a straightforward
   per-run, per-step loop doing the same maths, timed on a subset and scaled (alternated up to
   three times, best of each). Targets >= 10,000 runs/s (issue 12) and >= 50x the baseline,
   with the ceiling (the step's floating-point operations at the core's measured rate) beside
   it. The baseline's decisions are checked against the batch's.
3. **campaign scaling** -- wall time of a JSBSim campaign (``ftfc campaign``, in a child
   process) on 1 and on 2 workers, alternated, best of each, the design made once untimed
   (design cache); with the machine's own ceiling beside it (bare ``fdm.run()`` in one and in
   two concurrent processes). Target: the speed-up >= 0.95 of that ceiling.
4. **memory** -- peak resident memory of a child process flying a 10,000-run linear campaign
   (rows streamed to ``runs.jsonl``). Target < 1 GB.

3 and 4 fly their campaigns in child processes (:mod:`ftfc.bench.campaigns`); what every line
shares is :mod:`ftfc.bench.common`. Sizes are parameters, so the test suite runs the whole thing
on tiny ones.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ftfc.bench.campaigns import bench_memory, bench_scaling
from ftfc.bench.common import DEFAULT_SCENARIOS, BenchError, BenchLine, load_named, machine_info

__all__ = ["BenchError", "BenchLine", "run_benchmarks", "baseline_run", "random_fault_specs",
           "format_table", "machine_info", "DEFAULT_SCENARIOS"]


# ---------------------------------------------------------------------------------------------
# 1. nonlinear loop ratio
# ---------------------------------------------------------------------------------------------
def bench_nonlinear(scenarios: Path, duration_s: float, repeats: int,
                    scenario: str = "b747_aileron_stuck") -> BenchLine:
    """Closed-loop over bare JSBSim steps per second (see the module docstring)."""
    from ftfc.experiment.build import build_design, build_jsbsim_run, build_plant
    from ftfc.loop.jsbsim import fly_jsbsim

    over: dict[str, Any] = {"simulation.duration_s": float(duration_s)}
    sc = load_named(scenarios, scenario)
    if sc.faults and sc.faults[0].onset_s >= duration_s:
        over["faults.0.onset_s"] = 0.5 * duration_s
    sc = sc.with_overrides(over)
    design, _ = build_design(sc)
    fault = sc.faults[0] if sc.faults else None
    n = sc.n_steps
    div = int(sc.section("simulation")["rate_divisor"])
    loop_rates, bare_rates = [], []
    steps_flown = n
    reason = None
    # One short untimed flight first: it loads the compiled kernel (numba's on-disk cache, or
    # a compilation on the first run after an install), a once-per-process cost like imports.
    t0 = time.perf_counter()
    short = sc.with_overrides({"simulation.duration_s": 1.0, "faults": []})
    fly_jsbsim(build_jsbsim_run(short, design, None), build_plant(short, design))
    warm_up_s = time.perf_counter() - t0
    run_spec = build_jsbsim_run(sc, design, fault)
    for _ in range(max(1, repeats)):
        plant = build_plant(sc, design)
        run = plant.fdm.run
        t0 = time.perf_counter()
        for _ in range(n * div):
            run()
        bare_rates.append(n * div / (time.perf_counter() - t0))
        plant = build_plant(sc, design)
        t0 = time.perf_counter()
        _, extra, reason = fly_jsbsim(run_spec, plant)
        dt_loop = time.perf_counter() - t0
        steps_flown = int(extra["steps_flown"])
        loop_rates.append(steps_flown * div / dt_loop)
    bare, loop = max(bare_rates), max(loop_rates)
    paired = [lo / b for lo, b in zip(loop_rates, bare_rates)]
    return BenchLine(
        "nonlinear loop / bare fdm.run()", loop / bare, "ratio", 0.6, ">=",
        {"scenario": sc.name, "fault": None if fault is None else fault.name,
         "duration_s": duration_s, "jsbsim_steps": steps_flown * div,
         "closed_loop_steps_per_s": loop, "bare_steps_per_s": bare,
         "closed_loop_us_per_step": 1e6 / loop, "bare_us_per_step": 1e6 / bare,
         "repeats": repeats, "all_closed_loop_steps_per_s": loop_rates,
         "all_bare_steps_per_s": bare_rates,
         # each flight over the bare run just before it: less moved by a machine whose speed
         # drifts within the benchmark than the ratio of the two bests (the value)
         "paired_ratios": paired, "paired_ratio_median": float(np.median(paired)),
         "diverged_reason": reason,
         "warm_up_s": warm_up_s})


# ---------------------------------------------------------------------------------------------
# 2. linear throughput and the per-run baseline
# ---------------------------------------------------------------------------------------------
def bench_scheduled(scenarios: Path, duration_s: float, repeats: int,
                    scenario: str = "b747_accelerate_scheduled") -> BenchLine:
    """What scheduling costs the nonlinear loop: closed-loop JSBSim steps per second of a
    scheduled scenario over those of the same scenario with its start condition's point
    design, on the same flight (the start condition held, so that neither design's supervisor
    has more to do), alternated, best of each. Target >= 0.8 (issue 10: at most 20 % of the
    loop's speed)."""
    from ftfc.experiment.build import build_jsbsim_run, build_plant
    from ftfc.experiment.schedule import design_for
    from ftfc.loop.jsbsim import fly_jsbsim

    # The same flight for both, at the start condition (no manoeuvre): a point design away from
    # its point false-alarms, and its supervisor's work would be counted against it.
    sc = load_named(scenarios, scenario, {"simulation.duration_s": float(duration_s), "manoeuvre": []})
    point = sc.with_overrides({"schedule.altitudes_ft": None, "schedule.kcas": None})
    runs = []
    for s in (sc, point):
        design, _, sch = design_for(s)
        runs.append((s, design, build_jsbsim_run(s, design, None, (), sch)))
    for s, design, run in runs:  # untimed: load the compiled step
        fly_jsbsim(run, build_plant(s, design))
    rates: list[list[float]] = [[], []]
    for _ in range(max(1, repeats)):
        for i, (s, design, run) in enumerate(runs):
            plant = build_plant(s, design)
            t0 = time.perf_counter()
            _, extra, _ = fly_jsbsim(run, plant)
            rates[i].append(int(extra["steps_flown"]) / (time.perf_counter() - t0))
    sched, pt = max(rates[0]), max(rates[1])
    return BenchLine("scheduled loop / point-design loop (JSBSim)", sched / pt, "ratio", 0.8,
                     ">=", {"scenario": sc.name, "duration_s": duration_s, "repeats": repeats,
                            "scheduled_steps_per_s": sched, "point_steps_per_s": pt,
                            "scheduled_us_per_step": 1e6 / sched, "point_us_per_step": 1e6 / pt,
                            "grid": {"altitudes_ft": sc.raw["schedule"]["altitudes_ft"],
                                     "kcas": sc.raw["schedule"]["kcas"]},
                            "every_s": sc.raw["schedule"]["every_s"]})


def random_fault_specs(design, n_runs: int, duration_s: float, seed: int = 6,
                       fault_free_share: float = 0.2) -> list:
    """Seeded runs with random faults: every sensor and actuator kind that makes sense here.

    A hard-over needs a finite actuator stop (the paper's actuators have none), so it is drawn
    only where the layout has limits. Onsets uniform over 10-80 % of the run; biases and drifts
    0.05-0.3 (rad, rad/s), noise 0.02-0.1 rad, losses of effectiveness keep 10-90 %.
    """
    from ftfc.core.faults import FaultSpec
    from ftfc.loop.outcome import RunSpec

    rng = np.random.default_rng(seed)
    m = design.model
    s_kinds = ("bias", "drift", "stuck", "noise")
    a_kinds = ["bias", "stuck", "float", "loe"]
    if np.all(np.isfinite(design.layout.limit)):
        a_kinds.append("hardover")
    specs = []
    for _ in range(n_runs):
        run_seed = int(rng.integers(0, 2**31 - 3))
        onset = float(rng.uniform(0.1, 0.8) * duration_s)
        u = rng.random()
        if u < fault_free_share:
            specs.append(RunSpec(run_seed, None))
        elif u < 0.5 + fault_free_share / 2:
            kind = s_kinds[rng.integers(len(s_kinds))]
            mag = float(rng.uniform(0.02, 0.1) if kind == "noise" else
                        rng.choice([-1, 1]) * rng.uniform(0.05, 0.3))
            specs.append(RunSpec(run_seed, FaultSpec(
                "sensor", m.output_names[rng.integers(m.n_outputs)], kind, onset, mag)))
        else:
            kind = a_kinds[rng.integers(len(a_kinds))]
            mag = float(rng.uniform(0.1, 0.9) if kind == "loe" else rng.choice([-1, 1]) *
                        rng.uniform(0.05, 0.3))
            ch = int(rng.integers(m.n_inputs))
            seg = int(rng.integers(design.layout.per_channel[ch]))
            specs.append(RunSpec(run_seed, FaultSpec("actuator", m.input_names[ch], kind, onset,
                                                     mag, seg)))
    return specs


def baseline_run(design, spec, n_steps: int) -> int:
    """THE BASELINE: what a user would write with python-control to get one run's detection.

    The plant and every observer of both banks as python-control state-space systems
    discretised with ``control.c2d`` (zero-order hold), the paper's controller ``u = u0 - K y``,
    a sensor fault added to the measurements (bias or drift), a straightforward Python loop
    over the samples with 1-D numpy products, the residual norms against their thresholds.
    Not ftfc's code path: ideal actuators, no faults of other kinds, no isolation or
    reconfiguration, the first detection only. Returns the first detection step (-1: none).
    """
    import control as ct

    model, dt, N = design.model, design.dt, int(n_steps)
    plant = ct.c2d(ct.ss(model.A, model.B, model.C, model.D), dt, method="zoh")
    obs = []
    for o in design.sensor_bank.observers + design.actuator_bank.observers:
        sys = ct.c2d(ct.ss(o.observer.F, np.hstack([o.Gu, o.Gy]), -o.Cz,
                           np.hstack([np.zeros((o.n_residuals, model.n_inputs)), o.My])),
                     dt, method="zoh")
        obs.append((np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)))
    thr = design.evaluation.vector(design.signature.residuals)
    K, u0 = design.controller.K, np.broadcast_to(design.controller.u0, (model.n_inputs,))
    Ad, Bd, C = np.asarray(plant.A), np.asarray(plant.B), np.asarray(plant.C)
    f = spec.fault
    j = -1 if f is None else model.index("output", f.component)
    onset = N if f is None else int(round(f.onset_s / dt))
    x = np.zeros(model.n_states)
    zs = [np.zeros(a.shape[0]) for a, _, _, _ in obs]
    for k in range(N):
        y = C @ x
        if k >= onset:
            y[j] += f.magnitude * ((k - onset) * dt if f.kind == "drift" else 1.0)
        u = u0 - K @ y
        uy = np.concatenate([u, y])
        fired = False
        for i, (a, b, c, d) in enumerate(obs):
            r = c @ zs[i] + d @ uy
            fired |= np.linalg.norm(r) >= thr[i]
            zs[i] = a @ zs[i] + b @ uy
        if fired:
            return k
        x = Ad @ x + Bd @ u
    return -1


def flops_per_run_step(design, plant_states: int) -> int:
    """Floating-point operations of one sample of one run of the batch driver: the observer
    tiles, the controller, the plant and its outputs, the replica and the evaluation (a
    multiply-add counts 2)."""
    from ftfc.fdi.residuals import pack_blocks

    W, _ = pack_blocks(design.observers)
    p, m = design.model.n_outputs, design.model.n_inputs
    n, S = plant_states, design.layout.n_segments
    no = design.observers.n_observers
    nr = design.observers.My.shape[0]
    return int(2 * W.size + 2 * m * p + 2 * p * n + 2 * n * (n + S) + 12 * S + 3 * nr + 6 * no
               + 6 * p)


def core_flop_rate(size: int = 256, repeats: int = 5) -> float:
    """The floating-point rate of a float64 matrix product of ``size`` in this process (numpy's
    BLAS, with as many threads as it has), best of ``repeats`` [flop/s]; one core's rate is
    :func:`one_core_flop_rate`."""
    a = np.random.default_rng(0).standard_normal((size, size))
    b = a.T.copy()
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        best = min(best, time.perf_counter() - t0)
    return 2.0 * size ** 3 / best


def one_core_flop_rate(size: int = 256, repeats: int = 5) -> float:
    """One core's floating-point rate: :func:`core_flop_rate` in a child process whose BLAS
    has one thread [flop/s]. (In the benchmark's own process numpy's BLAS uses every core: on
    2026-12-22 its rate came out 29.8, 36.0 and 54.3 GFLOP/s in three runs, the last above one
    core's peak here, about 48 GFLOP/s, so the ceiling was counted up to twice.)"""
    code = ("from ftfc.bench.benchmarks import core_flop_rate; "
            f"print(repr(core_flop_rate({int(size)}, {int(repeats)})))")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise BenchError(f"measuring one core's flop rate failed: {proc.stderr.strip()[-400:]}")
    return float(proc.stdout.strip().splitlines()[-1])


def bench_linear(scenarios: Path, n_runs: int, n_steps: int, baseline_runs: int,
                 scenario: str = "paper_sensor_fault", repeats: int = 3
                 ) -> tuple[BenchLine, BenchLine]:
    """Runs per second of the batch driver, against the physical ceiling and against a
    python-control per-run loop (:func:`baseline_run`)."""
    from ftfc.experiment.build import build_design
    from ftfc.experiment.profiles import excitation_profile, noise_std, reference_profile
    from ftfc.loop.batch import simulate_linear

    sc = load_named(scenarios, scenario).without_faults()
    design, _ = build_design(sc)
    m = design.model
    duration = n_steps * design.dt
    specs = random_fault_specs(design, n_runs, duration)
    kw = {"noise_std": noise_std(sc, m.output_names)}
    if reference_profile(sc) is not None or excitation_profile(sc, m.input_names) is not None:
        raise BenchError(f"{sc.path}: the linear benchmark flies a scenario without reference or "
                         "excitation profile (the paper's)")
    if kw["noise_std"] is not None:
        raise BenchError(f"{sc.path}: the linear benchmark flies a noise-free scenario")
    # the baseline flies additive sensor faults only (and fault-free runs): an evenly spread
    # subset of such runs, its rate scaled; batch and baseline alternated, best of each
    simple = [i for i, s in enumerate(specs) if s.fault is None or (
        s.fault.target == "sensor" and s.fault.kind in ("bias", "drift"))]
    sub = [simple[i] for i in sorted(set(np.linspace(0, len(simple) - 1, max(1, min(
        baseline_runs, len(simple)))).astype(int)))]
    simulate_linear(design, specs[:2], n_steps, record="none", **kw)  # load the compiled driver
    t_batch = c_batch = t_base = math.inf
    with np.errstate(all="ignore"):
        for _ in range(max(1, repeats)):
            t0, c0 = time.perf_counter(), time.process_time()
            batch = simulate_linear(design, specs, n_steps, record="none", **kw)
            t, c = time.perf_counter() - t0, time.process_time() - c0
            if t < t_batch:
                t_batch, c_batch = t, c
            t0 = time.perf_counter()
            base = [baseline_run(design, specs[i], n_steps) for i in sub]
            t_base = min(t_base, time.perf_counter() - t0)
    agree = sum(int(batch.first_detection_step[i]) == b for i, b in zip(sub, base))
    rate = n_runs / t_batch
    base_rate = len(sub) / t_base
    flops = flops_per_run_step(design, m.n_states)
    core = one_core_flop_rate()
    import numba

    threads = numba.get_num_threads()
    ceiling = threads * core / (flops * n_steps)
    n_faulty = sum(s.fault is not None for s in specs)
    common = {"scenario": sc.name, "runs": n_runs, "iterations": n_steps,
              "faulty_runs": n_faulty, "batch_time_s": t_batch, "batch_cpu_s": c_batch,
              "runs_per_cpu_s": n_runs / c_batch if c_batch > 0 else None,
              "ns_per_run_step": t_batch / (n_runs * n_steps) * 1e9,
              "threads": threads, "flops_per_run_step": flops,
              "core_flop_rate_gflop_s": core / 1e9,
              "ceiling_runs_per_s": ceiling, "fraction_of_ceiling": rate / ceiling,
              "detected_runs": int(np.sum(batch.first_detection_step >= 0)),
              "accommodated_runs": int(np.sum(batch.accommodation_step >= 0)),
              "diverged_runs": int(np.sum(batch.diverged)),
              "baseline": "python-control per-run loop (c2d, 1-D numpy products), first "
                          "detection of additive sensor faults",
              "baseline_runs": len(sub), "baseline_time_s": t_base,
              "baseline_runs_per_s": base_rate,
              "baseline_first_detections_agree": f"{agree}/{len(sub)}", "repeats": repeats}
    return (BenchLine("linear batch throughput", rate, "runs/s", 10000.0, ">=", common),
            BenchLine("linear batch / python-control per-run loop", rate / base_rate, "x", 50.0,
                      ">=", common))


# ---------------------------------------------------------------------------------------------
# the table
# ---------------------------------------------------------------------------------------------
def format_table(lines: Sequence[BenchLine]) -> str:
    """The printed table: measurement, value, target, met."""
    rows = [("measurement", "value", "target", "met")]
    for ln in lines:
        v = f"{ln.value:,.3f}" if abs(ln.value) < 100 else f"{ln.value:,.0f}"
        t = f"{ln.direction} {ln.target:,.0f}" if ln.target >= 100 else f"{ln.direction} {ln.target:g}"
        rows.append((ln.name, f"{v} {ln.unit}", f"{t} {ln.unit}", "yes" if ln.met else "NO"))
    w = [max(len(r[i]) for r in rows) for i in range(4)]
    out = []
    for j, r in enumerate(rows):
        out.append("  ".join(c.ljust(w[i]) if i in (0, 3) else c.rjust(w[i])
                             for i, c in enumerate(r)).rstrip())
        if j == 0:
            out.append("  ".join("-" * x for x in w))
    return "\n".join(out)


def run_benchmarks(*, scenarios: str | Path = DEFAULT_SCENARIOS, only: Sequence[str] | None = None,
                   jsbsim_duration_s: float = 60.0, repeats: int = 5,
                   linear_runs: int = 1000, linear_steps: int = 1000, baseline_runs: int = 10,
                   scaling_runs: int = 500, scaling_duration_s: float = 30.0,
                   scaling_repeats: int = 2, ceiling_steps: int = 100_000,
                   memory_runs: int = 10_000, memory_chunk_size: int = 1000,
                   output: str | Path | None = None, stream: TextIO | None = None,
                   progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the benchmarks, print the table to ``stream`` and write it as JSON to ``output``.

    Parameters
    ----------
    scenarios : path
        Folder of the shipped scenario files.
    only : sequence of {"nonlinear", "scheduled", "linear", "scaling", "memory"}, optional
        Which benchmarks (default all).
    jsbsim_duration_s, repeats
        Length of the closed-loop flight [s] and how often loop and bare FDM are alternated.
    linear_runs, linear_steps, baseline_runs
        Size of the vectorised batch and of the baseline's subset.
    scaling_runs, scaling_duration_s, scaling_repeats
        JSBSim campaign of the scaling benchmark (each run flies its fault-free twin too when it
        has a fault; these are fault-free).
    ceiling_steps
        Bare ``fdm.run()`` steps per process of each of the machine's own 1-vs-2-process
        measurements (three pairs after each repeat of the campaigns).
    memory_runs, memory_chunk_size
        Linear campaign of the memory benchmark.
    output : path, optional
        JSON file to write.

    Returns
    -------
    dict
        ``{"machine": ..., "results": [...], "all_met": bool}``.
    """
    kinds = ("nonlinear", "scheduled", "linear", "scaling", "memory")
    only = tuple(only) if only else kinds
    bad = [k for k in only if k not in kinds]
    if bad:
        raise BenchError(f"unknown benchmark(s) {bad}; choose from {list(kinds)}")
    scenarios = Path(scenarios)
    say = progress or (lambda msg: None)
    lines: list[BenchLine] = []
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="ftfc-bench-") as tmp:
        folder = Path(tmp)
        if "nonlinear" in only:
            say(f"nonlinear loop: {jsbsim_duration_s:g} s of JSBSim flight x {repeats}, "
                "alternated with bare fdm.run()")
            lines.append(bench_nonlinear(scenarios, jsbsim_duration_s, repeats))
        if "scheduled" in only:
            say(f"scheduled loop: {jsbsim_duration_s:g} s of JSBSim flight x {repeats}, "
                "alternated with the point design")
            lines.append(bench_scheduled(scenarios, jsbsim_duration_s, repeats))
        if "linear" in only:
            say(f"linear batch: {linear_runs} runs x {linear_steps} iterations, baseline on "
                f"{baseline_runs} runs")
            lines.extend(bench_linear(scenarios, linear_runs, linear_steps, baseline_runs,
                                      repeats=min(repeats, 3)))
        if "scaling" in only:
            say(f"campaign scaling: {scaling_runs} JSBSim runs of {scaling_duration_s:g} s on 1 "
                f"and 2 workers, x {scaling_repeats}")
            lines.append(bench_scaling(scenarios, scaling_runs, scaling_duration_s, folder,
                                       scaling_repeats, ceiling_steps))
        if "memory" in only:
            say(f"memory: linear campaign of {memory_runs} runs in a child process")
            lines.append(bench_memory(scenarios, memory_runs, memory_chunk_size, folder))
    result = {"format": "ftfc-bench/1", "machine": machine_info(),
              "wall_time_s": time.perf_counter() - t0,
              "results": [ln.as_dict() for ln in lines],
              "all_met": all(ln.met for ln in lines)}
    text = format_table(lines)
    if stream is not None:
        print(text, file=stream)
    result["table"] = text
    if output is not None:
        out = Path(output)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(result, indent=2, allow_nan=False, default=_jsonable) + "\n")
    return result


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")
