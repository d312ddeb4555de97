"""The compiled kernels are made in child processes and the flying process loads them.

The session's kernels were compiled by ``tests/conftest.py`` through
:func:`ftfc.experiment.kernels.prepare_kernels` (children of the controlling process, into this
session's fresh cache), so these tests see the path every first campaign after an install takes.
"""

from pathlib import Path

import numba
import numpy as np
import pytest

from ftfc.experiment.kernels import KERNELS, kernels_for, kernels_ready, prepare_kernels

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(bool(numba.config.DISABLE_JIT),
                                reason="NUMBA_DISABLE_JIT=1: nothing is compiled")


def test_kernels_compiled_in_a_child_are_loaded_not_compiled_by_the_flying_process():
    from ftfc.experiment.build import build_design
    from ftfc.experiment.scenarios import load_scenario
    from ftfc.loop import batch
    from ftfc.loop.outcome import RunSpec

    assert all(kernels_ready(k) for k in KERNELS)
    assert prepare_kernels(KERNELS) == []  # ready: nothing compiled again
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").without_faults()
    design = build_design(sc)[0]
    out = batch.simulate_linear(design, [RunSpec(1, None)], 20,
                                noise_std=np.full(design.model.n_outputs, 1e-3), record="none")
    assert not out.diverged[0]
    stats = batch.run_batch.stats
    assert sum(stats.cache_hits.values()) >= 1, stats
    assert sum(stats.cache_misses.values()) == 0, stats


def test_a_jsbsim_task_needs_both_families_and_a_linear_one_only_the_batch():
    assert kernels_for(["linear"]) == ["linear"]
    assert kernels_for(["jsbsim"]) == ["linear", "jsbsim"]
    assert kernels_for([]) == []
    with pytest.raises(ValueError, match="unknown kernel family"):
        kernels_ready("gpu")
