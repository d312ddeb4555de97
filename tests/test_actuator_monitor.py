"""The actuator position monitor as a detector (``[accommodation] actuator_monitor_detection``).

Fly-by-wire actuator monitors compare each surface's measured position with what a healthy
actuator would do with the same command; here that comparison (the smoothed mismatch the
monitor keeps anyway to name the failed actuator of an isolated channel) detects by itself.
Defining properties: the flag goes to the first actuator in use, of a channel not yet handled,
above the threshold, outside a settling time; the isolation redistributes the channel (1/n to
1/(n-1), section 3.1) only with accommodation on and another actuator left. On the real JSBSim
B747 a floating rudder segment, which no residual sees (README, shipped scenarios), is
detected, isolated and switched off within 1 s, and the fault-free run raises nothing.
"""

from pathlib import Path

import numpy as np

from ftfc.experiment.build import build_design
from ftfc.experiment.runner import run_scenario
from ftfc.experiment.scenarios import load_scenario
from ftfc.ftc.accommodation import (SV_ACCOMMODATION_STEP, SV_BLANK_UNTIL, SV_FAILED_SEGMENT,
                                    SV_FIRST_DETECTION, SV_ISOLATED_FAULT, SV_PENDING,
                                    initial_state, monitor_isolate)

SC = Path(__file__).resolve().parents[1] / "scenarios"
CH_OF = np.array([0, 0, 1, 1], dtype=np.int64)  # two channels of two actuators
N_SENS = 4


def test_the_monitor_isolates_the_channel_and_redistributes_only_when_it_can():
    sv, handled, gains, count = initial_state(), np.zeros(6), np.full(4, 0.5), np.ones(6)
    assert monitor_isolate(50, 3, CH_OF, N_SENS, 60, True, sv, handled, gains, count) == 5
    assert sv[SV_FIRST_DETECTION] == 50 and sv[SV_ISOLATED_FAULT] == 5
    assert handled.tolist() == [0, 0, 0, 0, 0, 1]
    assert gains.tolist() == [0.5, 0.5, 1.0, 0.0] and sv[SV_FAILED_SEGMENT] == 3
    assert sv[SV_ACCOMMODATION_STEP] == 51 and sv[SV_PENDING] == 1.0 and not count.any()
    # accommodation off: isolated, nothing switched off
    sv, handled, gains = initial_state(), np.zeros(6), np.full(4, 0.5)
    monitor_isolate(50, 0, CH_OF, N_SENS, 60, False, sv, handled, gains, np.zeros(6))
    assert handled[4] == 1.0 and gains.tolist() == [0.5] * 4 and sv[SV_PENDING] == 0.0
    # the last healthy actuator of a channel stays on
    sv, gains = initial_state(), np.array([0.0, 1.0, 0.5, 0.5])
    monitor_isolate(50, 1, CH_OF, N_SENS, 60, True, sv, np.zeros(6), gains, np.zeros(6))
    assert gains.tolist() == [0.0, 1.0, 0.5, 0.5] and sv[SV_ACCOMMODATION_STEP] == -1.0


def test_the_flag_goes_to_the_first_actuator_in_use_of_a_channel_not_handled_above_threshold():
    from ftfc.loop import layout, step

    sc = load_scenario(SC / "b747_nominal.toml").without_faults().with_overrides(
        {"accommodation.actuator_monitor_detection": True})
    design, _ = build_design(sc)
    spec = layout.StepSpec(100, np.zeros(design.model.n_outputs),
                         np.zeros(design.model.n_inputs), layout.RunLimits())
    b, ip = layout.pack(design, spec)
    f = lambda name: layout.field(b, ip, name)  # noqa: E731
    S = design.layout.n_segments
    thr = design.accommodation.monitor_threshold_rad
    n_sens = int(ip[layout.I_NSENS])
    ch_of = design.layout.channel_of

    def flag(k):
        step.monitor_flag(k, b, ip, S)
        return int(f("misc")[layout.M_ACT_FLAG])

    f("mism")[:] = 0.5 * thr
    assert flag(10) == -1
    f("mism")[[1, 3]] = 2.0 * thr
    assert flag(10) == 1
    f("gains")[1] = 0.0  # switched off already
    assert flag(10) == 3
    f("handled")[n_sens + ch_of[3]] = 1.0  # its channel handled
    assert flag(10) == -1
    f("handled")[:] = 0.0
    f("sv")[SV_BLANK_UNTIL] = 20  # a settling time
    assert flag(10) == -1 and flag(20) == 3


def test_a_floating_rudder_segment_no_residual_sees_is_caught_by_its_monitor_in_jsbsim():
    # b747_rudder_float: 20,000 ft / 300 KCAS, light turbulence, rudder segment 1 floating at
    # 30 s during the pilot's rudder doublet; the residuals do not detect it in 120 s (README)
    sc = load_scenario(SC / "b747_rudder_float.toml").with_overrides(
        {"simulation.duration_s": 40.0, "accommodation.actuator_monitor_detection": True})
    s = run_scenario(sc, twin=False).summary
    assert not s["diverged"] and not s["false_alarm"]
    assert s["isolated_fault"] == "actuator:rudder" and s["isolation_correct"]
    assert 0.0 <= s["detected_time_s"] - 30.0 <= s["isolated_time_s"] - 30.0 < 1.0
    assert s["accommodation"]["failed_actuator"] == "rudder_1"
    free = run_scenario(sc.without_faults(), twin=False).summary
    assert free["first_detection_step"] is None and not free["false_alarm"]
