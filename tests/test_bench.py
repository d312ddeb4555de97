"""Smoke tests of ftfc.bench.benchmarks and `ftfc bench` on tiny sizes.

Benchmarks are not tests (issue #6): nothing here asserts a time or whether a speed target is
met. The tests check that every benchmark runs, that the table and the JSON file say what was
measured against which target, and that the per-run baseline loop makes the same decisions as
the vectorised batch (it is only a fair baseline if it does the same maths).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ftfc.bench.benchmarks import BenchError, baseline_run, random_fault_specs, run_benchmarks
from ftfc.cli.main import main
from ftfc.experiment.build import build_design
from ftfc.experiment.scenarios import load_scenario
from ftfc.loop.batch import simulate_linear

ROOT = Path(__file__).resolve().parents[1]
SC = ROOT / "scenarios"
DECISIONS = ("first_detection_step", "isolation_step", "isolated_fault", "accommodation_step",
             "failed_segment", "n_reconfigurations", "detected_after_onset_step",
             "isolated_after_onset_step")


def _check_results(result: dict, names: set[str]) -> None:
    assert {r["name"] for r in result["results"]} == names
    for r in result["results"]:
        assert math.isfinite(r["value"]) and r["value"] > 0
        assert r["direction"] in (">=", "<") and r["target"] > 0
        met = r["value"] >= r["target"] if r["direction"] == ">=" else r["value"] < r["target"]
        assert r["met"] == met
    assert result["all_met"] == all(r["met"] for r in result["results"])
    assert {"cpu", "cores", "python", "numpy", "jsbsim"} <= set(result["machine"])


def test_in_process_benchmarks_on_tiny_sizes_write_valid_json(tmp_path):
    out = tmp_path / "bench.json"
    result = run_benchmarks(scenarios=SC, only=["nonlinear", "scheduled", "linear"],
                            jsbsim_duration_s=1.0,
                            repeats=1, linear_runs=12, linear_steps=150, baseline_runs=3,
                            output=out)
    on_disk = json.loads(out.read_text())  # strict JSON: no NaN
    assert on_disk["results"] == result["results"]
    _check_results(on_disk, {"nonlinear loop / bare fdm.run()", "linear batch throughput",
                             "linear batch / python-control per-run loop",
                             "scheduled loop / point-design loop (JSBSim)"})
    sch = next(r for r in on_disk["results"] if r["name"].startswith("scheduled loop"))
    assert sch["details"]["grid"]["kcas"] == [250.0, 300.0, 350.0]
    lin = next(r for r in on_disk["results"] if r["name"] == "linear batch throughput")
    assert lin["details"]["baseline_first_detections_agree"] == "3/3"
    assert lin["details"]["ceiling_runs_per_s"] > 0 and lin["details"]["flops_per_run_step"] > 0
    assert "target" in on_disk["table"] and "met" in on_disk["table"]


def test_campaign_benchmarks_in_child_processes(tmp_path):
    result = run_benchmarks(scenarios=SC, only=["scaling", "memory"], scaling_runs=2,
                            scaling_duration_s=0.5, scaling_repeats=1, ceiling_steps=2000,
                            memory_runs=24, memory_chunk_size=8, output=tmp_path / "b.json")
    _check_results(result, {"JSBSim campaign 2/1-worker speed-up / machine's 2-process ceiling", "peak RSS, linear campaign"})
    scal = next(r for r in result["results"] if r["name"].startswith("JSBSim campaign"))
    assert scal["details"]["bare_jsbsim_steps"] == 2000
    assert scal["details"]["bare_jsbsim_2_process_speedup"] > 0
    # three back-to-back pairs after the repeat; the ceiling is their median
    pairs = scal["details"]["bare_jsbsim_pair_speedups"]
    assert len(pairs) == 1 and len(pairs[0]) == 3
    assert scal["details"]["bare_jsbsim_2_process_speedup"] == pytest.approx(
        float(np.median(pairs[0])), rel=1e-12)
    t1, t2 = scal["details"]["bare_1_process_s"], scal["details"]["bare_2_processes_slower_s"]
    assert pairs[0] == pytest.approx([2 * a / b for a, b in zip(t1, t2)], rel=1e-12)
    # one repeat: its speed-up over the ceiling measured after it is the line itself
    assert len(scal["details"]["paired_ratios"]) == 1
    assert scal["details"]["paired_ratio_median"] == pytest.approx(scal["value"], rel=1e-12)
    mem = next(r for r in result["results"] if r["name"] == "peak RSS, linear campaign")
    assert mem["details"]["runs"] >= 24 and mem["unit"] == "MiB"
    # a smaller campaign of the same kind flew first (the caches warm for the measured one)
    assert 0 < mem["details"]["primer_runs"] < mem["details"]["runs"]
    assert mem["details"]["primer_peak_rss_mib"] > 0


def test_baseline_detects_as_the_batch():
    # The python-control loop is a fair comparison for what it computes: the first detection of
    # additive sensor faults (and of none) on the paper's model is the batch's, run by run.
    design, _ = build_design(load_scenario(SC / "paper_sensor_fault.toml").without_faults())
    specs = [s for s in random_fault_specs(design, 40, 4.0, seed=3) if s.fault is None or (
        s.fault.target == "sensor" and s.fault.kind in ("bias", "drift"))]
    assert len(specs) >= 8
    batch = simulate_linear(design, specs, 400, record="none")
    assert np.sum(batch.first_detection_step >= 0) >= 4
    for i, spec in enumerate(specs):
        assert baseline_run(design, spec, 400) == batch.first_detection_step[i], spec


def test_unknown_benchmark_and_missing_scenarios_are_errors(tmp_path):
    with pytest.raises(BenchError, match="unknown benchmark"):
        run_benchmarks(only=["warp"])
    with pytest.raises(BenchError, match="--scenarios"):
        run_benchmarks(scenarios=tmp_path, only=["linear"], linear_runs=2, linear_steps=10,
                       baseline_runs=1)


def test_cli_bench_prints_the_table(tmp_path, capsys):
    out = tmp_path / "cli.json"
    assert main(["bench", "--only", "linear", "--linear-runs", "6", "--linear-steps", "60",
                 "--baseline-runs", "2", "--quiet", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "linear batch throughput" in text and ">= 10,000 runs/s" in text and "machine:" in text
    assert json.loads(out.read_text())["results"][0]["unit"] == "runs/s"
    assert main(["bench", "--help"]) == 0
    assert "nonlinear" in capsys.readouterr().out


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs Linux /proc")
def test_a_childs_peak_memory_is_its_own_not_its_parents():
    """The memory benchmark reads a campaign child's peak as VmHWM: Linux's ``ru_maxrss``
    carries into a new process the peak of the process that started it, so a bench that had
    grown (compiling the kernels) made a small campaign look as large as itself (2026-12-22:
    1,176 MiB reported for a campaign of 615)."""
    import subprocess
    import sys

    big = np.ones(60_000_000)  # 458 MiB, every page touched
    code = ("import json, resource; from ftfc.bench.campaigns import own_peak_rss; "
            "print(json.dumps([own_peak_rss(), "
            "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024]))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    own, inherited = json.loads(out.strip().splitlines()[-1])
    assert big.sum() == big.size
    assert own < 300 * 2**20  # the child's own: python, numpy and ftfc's imports
    assert inherited > 450 * 2**20  # the pitfall the VmHWM reading avoids


def test_one_cores_flop_rate_is_read_with_one_blas_thread(monkeypatch):
    """The linear line's ceiling counts one core's rate per thread: it is measured in a child
    whose BLAS has one thread (numpy's BLAS in the bench's own process uses every core)."""
    import subprocess

    from ftfc.bench import benchmarks

    seen = []
    real_run = subprocess.run

    def spy(cmd, *args, **kwargs):
        seen.append(kwargs.get("env", {}))
        return real_run(cmd, *args, **kwargs)

    monkeypatch.setattr(benchmarks.subprocess, "run", spy)
    rate = benchmarks.one_core_flop_rate(size=64, repeats=2)
    assert math.isfinite(rate) and rate > 0
    assert len(seen) == 1 and seen[0]["OPENBLAS_NUM_THREADS"] == "1"
