"""The compiled single-run kernel (ftfc.loop.kernel, used by the JSBSim loop) against the batch
runtime (FdiRuntime and Sensors, used by linear mode): same inputs, the same numbers to rounding
and the same decisions.

The kernel repeats the per-sample maths as compiled loops for speed; this test is what keeps
the two from drifting apart.
"""

from pathlib import Path

import numpy as np
import pytest

from ftfc.experiment.runner import build_design
from ftfc.experiment.scenarios import load_scenario
from ftfc.loop.kernel import CODE_DECIDE, CODE_OK, IO_BETA, IO_SEG, KernelRun
from ftfc.loop.runtime import FdiRuntime

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("overrides", [
    {},  # the paper's settings: no filter, persistence 1, bankwise rule
    {"evaluation.filter_tau_s": 0.05, "evaluation.persistence": 3,
     "evaluation.isolation_window_s": 0.2, "evaluation.isolation_rule": "directional",
     "accommodation.sensor_monitor_sigma": 4.0},
])
def test_kernel_equals_batch_path(overrides):
    sc = load_scenario(ROOT / "scenarios/paper_sensor_fault.toml").with_overrides(overrides)
    design, _ = build_design(sc)
    n, onset, bias = 600, 300, 0.1
    batch = FdiRuntime(design, 1)
    run = KernelRun(design, n, (0.0, 0.0, 0.0, 0.0), sensor_fault=(0, "bias", bias, None),
                    onset=onset)
    S = design.layout.n_segments
    rng = np.random.default_rng(3)
    y = np.zeros(4)
    decided = 0
    peak = np.zeros(6)
    for k in range(n):
        # a smooth trajectory with noise, and a 0.1 rad bias on the primary beta sensor from 300
        y = 0.98 * y + 0.02 * np.array([0.1, -0.05, 0.02, 0.3]) + 0.002 * rng.standard_normal(4)
        meas = y + (np.array([bias, 0, 0, 0]) if k >= onset else 0.0)
        used = np.where(batch.supervisor.sensor_switched[0], y, meas)
        batch.supervisor.monitor_sensors(meas[None, :], y[None, :])  # (the kernel always does)
        u_b = batch.control(used[None, :], None)
        n_b = batch.monitor(k, used[None, :], u_b)
        # the kernel reads the true state and makes the same readings itself; healthy
        # actuators are where the replica expects them
        run.io[IO_BETA:IO_BETA + 4] = y
        run.io[IO_SEG:IO_SEG + S] = run.state("expected")
        code = run.advance()
        assert code in (CODE_OK, CODE_DECIDE)
        row = run.rec[k]
        np.testing.assert_allclose(row[4:8], used, rtol=0, atol=1e-15)  # y_used
        np.testing.assert_allclose(run.commands, u_b[0], rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(row[16 + 4:16 + 4 + 6], n_b[0], rtol=1e-10, atol=1e-14)
        if k >= onset:
            peak = np.maximum(peak, n_b[0])
        if code == CODE_DECIDE:
            decided += 1
            run.decide(k)
        else:  # nothing fires and nothing is under way: the batch supervisor saw nothing either
            assert not batch.supervisor.detected[0], k
        assert bool(batch.supervisor.detected[0]) == (run.detected and code == CODE_DECIDE), k
    sb, ss = batch.supervisor, run.supervisor
    assert decided > 0
    # (the trajectory is not the model's, so the banks may fire before the fault as well)
    assert sb.isolation_step[0] == ss.isolation_step[0] >= 0  # a decision was exercised
    assert sb.isolated_fault[0] == ss.isolated_fault[0]
    assert sb.accommodation_step[0] == ss.accommodation_step[0]
    assert sb.sensor_switched[0].tolist() == ss.sensor_switched[0].tolist()
    assert sb.first_detection_step[0] == ss.first_detection_step[0]
    np.testing.assert_allclose(ss.sensor_mismatch, sb.sensor_mismatch, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(run.state("peak_after"), peak, rtol=1e-10, atol=1e-14)


def test_kernel_replica_equals_actuator_dynamics():
    """The kernel's healthy replica is ActuatorDynamics (lag, rate limit, clip) sample by sample."""
    from ftfc.core.actuators import ActuatorDynamics

    sc = load_scenario(ROOT / "scenarios/b747_nominal.toml")
    design, _ = build_design(sc)
    n = 400
    run = KernelRun(design, n, (0.0, 0.0, 0.0, 0.0))
    dyn = ActuatorDynamics(design.layout, design.dt, 1)
    assert not dyn.ideal and dyn.rate_limited
    gains = np.asarray(run.gains)
    t = np.arange(n) * design.dt
    # fast, large state swings drive the commands into rate limit and clip
    states = np.stack([0.3 * np.sin(7 * t), 2.0 * np.sign(np.sin(3 * t)), 0.5 * np.cos(5 * t),
                       1.5 * np.sin(2 * t)], axis=1)
    limited = 0
    for k in range(n):
        run.io[IO_BETA:IO_BETA + 4] = states[k]
        run.advance()
        u = np.asarray(run.commands)
        seg = u[design.layout.channel_of] * gains
        out = dyn.step(seg[None, :])[0]
        np.testing.assert_allclose(run.state("expected"), out, rtol=1e-12, atol=1e-15)
        limited += int(np.any(np.abs(out) >= design.layout.segment_limits() - 1e-12))
    assert limited > 0  # the clip was exercised
