"""From a scenario to what flies: the model, the design, the limits, the plant and the run.

:func:`build_design` is the one place a scenario becomes a
:class:`~ftfc.ftc.closed_loop.ClosedLoopDesign` (for both plants), memoised by
:func:`cached_design` (in the process and, for designs on the linearised B747, on disk);
:func:`run_limits` gives both plants the same divergence rules; :func:`build_jsbsim_run` and
:func:`build_plant` turn a scenario into the JSBSim driver's inputs.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ftfc.core.actuators import SegmentLayout
from ftfc.core.errors import ScenarioError
from ftfc.core.faults import FaultSpec
from ftfc.core.models import PAPER_K_LQR, PAPER_U, LinearModel, paper_model
from ftfc.core.settings import AccommodationSettings
from ftfc.experiment.profiles import (air_data_noise, excitation_profile, longitudinal_profile,
                                      manoeuvres, noise_std, reference_profile, tracked_outputs)
from ftfc.experiment.scenarios import Scenario, design_condition, design_given
from ftfc.experiment.schema import DEG
from ftfc.ftc.closed_loop import ClosedLoopDesign, design_closed_loop
from ftfc.ftc.lqr import OutputFeedback, lqr_design, output_feedback, state_feedback
from ftfc.loop.layout import RunLimits

__all__ = ["flight_condition", "build_model", "flight_model", "build_layout", "build_controller",
           "unknown_input_matrix", "thresholds", "design_key", "cached_design",
           "remember_design", "build_design", "air_data_monitor", "air_profile",
           "run_limits", "build_jsbsim_run", "build_plant",
           "DEFAULT_LATERAL_Q", "DEFAULT_LATERAL_R", "KT_TO_FPS"]

KT_TO_FPS = 1.6878098571011957  # 1 kt in ft/s

#: Default LQR weights for a lateral model (Bryson's rule, 1 / largest acceptable value squared):
#: beta 2 deg, p 5 deg/s, r 2 deg/s, phi 3 deg (tracking error); aileron 10 deg, rudder 5 deg.
#: On the B747 at 20,000 ft / 300 KCAS a phi weight for 1 deg limit-cycles against the
#: (unmodelled) actuator lag and rate limits; 3 deg tracks a 15 deg doublet to about 2.5 deg RMS.
DEFAULT_LATERAL_Q = tuple(1.0 / (v * DEG) ** 2 for v in (2.0, 5.0, 2.0, 3.0))
DEFAULT_LATERAL_R = tuple(1.0 / (v * DEG) ** 2 for v in (10.0, 5.0))


# ---------------------------------------------------------------------------------------------
def flight_condition(scenario: Scenario):
    """The scenario's :class:`ftfc.plant.jsbsim.trim.FlightCondition`."""
    from ftfc.plant.jsbsim.trim import FlightCondition

    f = scenario.section("flight")
    return FlightCondition(f["altitude_ft"], f["kcas"], f["gamma_deg"])


@functools.lru_cache(maxsize=32)
def _jsbsim_model(altitude_ft: float, kcas: float, gamma_deg: float, yaw_damper: bool,
                  per_channel: int, thrust_moment: bool) -> LinearModel:
    from ftfc.plant.jsbsim.linearise import linearise_lateral
    from ftfc.plant.jsbsim.trim import FlightCondition

    return linearise_lateral(FlightCondition(altitude_ft, kcas, gamma_deg), yaw_damper=yaw_damper,
                             segments={"aileron": per_channel, "rudder": per_channel},
                             thrust_moment=thrust_moment)


def build_model(scenario: Scenario) -> LinearModel:
    """The design model: the paper's (eq. 30), given matrices, or the B747 linearised at the
    design condition (:func:`ftfc.experiment.scenarios.design_condition`: ``[design]`` for a
    design from elsewhere, else ``[flight]``)."""
    m = scenario.section("model")
    if m["source"] == "paper":
        return paper_model()
    if m["source"] == "matrices":
        try:
            return LinearModel(m["A"], m["B"], m["C"], None, m["state_names"], m["input_names"],
                               m["output_names"], m["state_units"], m["input_units"],
                               name=f"{scenario.name}: given matrices")
        except Exception as exc:
            raise ScenarioError(f"{scenario.path}: [model] matrices: {exc}") from None
    d = design_condition(scenario.raw)
    if not design_given(scenario.raw):
        return _jsbsim_model(d["altitude_ft"], d["kcas"], d["gamma_deg"], m["yaw_damper"],
                             scenario.section("actuators")["per_channel"], m["thrust_moment"])
    from ftfc.core.errors import LinearisationError, TrimError

    try:
        return _jsbsim_model(d["altitude_ft"], d["kcas"], d["gamma_deg"], m["yaw_damper"],
                             scenario.section("actuators")["per_channel"], m["thrust_moment"])
    except (TrimError, LinearisationError) as exc:  # the linearisation's trim failed
        raise ScenarioError(
            f"{scenario.path}: [design] {d['altitude_ft']:.0f} ft / {d['kcas']:.0f} KCAS cannot "
            f"be trimmed ({' '.join(str(exc).split())}); name a design condition the aircraft "
            "can fly") from None


def flight_model(scenario: Scenario) -> LinearModel:
    """The B747 linearised at ``[flight]``, the condition flown: what a linear twin of a design
    from elsewhere flies (the design model itself otherwise)."""
    if not design_given(scenario.raw):
        return build_model(scenario)
    f, m = scenario.section("flight"), scenario.section("model")
    return _jsbsim_model(f["altitude_ft"], f["kcas"], f["gamma_deg"], m["yaw_damper"],
                         scenario.section("actuators")["per_channel"], m["thrust_moment"])


def build_layout(scenario: Scenario, model: LinearModel) -> SegmentLayout:
    """The actuators of each channel: from the aircraft manifest (B747) or the scenario."""
    a = scenario.section("actuators")
    n = a["per_channel"]
    m = model.n_inputs
    if scenario.section("model")["source"] == "jsbsim":
        from ftfc.plant.jsbsim.aircraft import manifest

        ch = manifest()["channels"]
        names = model.input_names
        lag = [1.0 / ch[c]["lag_rad_s"] for c in names]
        rate = [ch[c]["rate_limit_deg_s"] * DEG for c in names]
        limit = [ch[c]["limit_rad"] for c in names]
    else:
        lag = [0.0] * m
        rate = [math.inf] * m
        limit = [math.inf] * m
    if a["lag_s"] is not None:
        lag = a["lag_s"]
    if a["rate_limit_deg_s"] is not None:
        rate = [v * DEG for v in a["rate_limit_deg_s"]]
    if a["limit_deg"] is not None:
        limit = [v * DEG for v in a["limit_deg"]]
    return SegmentLayout.uniform(model.input_names, n, list(lag), list(rate), list(limit))


def build_controller(scenario: Scenario, model: LinearModel) -> OutputFeedback:
    """The controller ``u = u0 + G r - K y`` the scenario asks for: paper eq. (31) or LQR (state
    gains flown on the outputs), or a given output gain K (inputs x outputs). The tracked and
    held variables are outputs; tracking ``phi`` alone holds ``beta`` at zero (a coordinated
    turn) unless ``held_zero`` says otherwise."""
    c = scenario.section("controller")
    tracked = tracked_outputs(scenario)
    held = tuple(c["held_zero"]) if c["held_zero"] is not None else (
        ("beta",) if "phi" in tracked and "beta" not in tracked and "beta" in model.output_names
        else ())
    u0 = c["u0"]
    try:
        if c["gain"] == "paper":
            return state_feedback(model, PAPER_K_LQR, PAPER_U if u0 is None else u0, tracked, held,
                                  source="paper eq. (31), as printed")
        if c["gain"] == "given":
            return output_feedback(model, np.asarray(c["K"], dtype=float), u0, tracked, held)
        Q = c["Q"] if c["Q"] is not None else (DEFAULT_LATERAL_Q if model.n_states == 4 else [1.0] * model.n_states)
        R = c["R"] if c["R"] is not None else (DEFAULT_LATERAL_R if model.n_inputs == 2 else [1.0] * model.n_inputs)
        return lqr_design(model, Q, R, u0, tracked, held)
    except Exception as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"{scenario.path}: [controller] {exc}") from None


def unknown_input_matrix(scenario: Scenario, model: LinearModel) -> np.ndarray | None:
    """E of the banks: none, a side gust (``A[:, beta]``: a gust acts like side-slip), or given.

    ``gust_where_possible``: the side gust decoupled by every observer for which the UIO exists;
    on the B747 that is every observer but the sensor observer without beta (decoupling a gust
    that acts like side-slip leaves beta unobservable from p, r, phi at s = 0)."""
    o = scenario.section("observers")
    if o["unknown_input"] == "none":
        return None
    if o["unknown_input"] in ("gust", "gust_where_possible"):
        return model.A[:, [model.index("state", "beta")]]
    return np.asarray(o["E"], dtype=float)


def thresholds(scenario: Scenario) -> dict[str, float]:
    """The thresholds: given in the scenario, or read from its thresholds file."""
    ev = scenario.section("evaluation")
    out: dict[str, float] = {}
    if ev["thresholds_file"] is not None:
        from ftfc.analysis.calibration import Thresholds

        path = scenario.thresholds_path()
        if not path.exists():
            raise ScenarioError(
                f"{scenario.path}: thresholds file {path} does not exist; make it with "
                f"`ftfc calibrate {scenario.path} --runs N` (at this flight condition)")
        out.update(Thresholds.load(path).values)
    out.update(ev["thresholds"] or {})
    return out


def cusum_levels(scenario: Scenario, model: LinearModel) -> dict[str, float]:
    """The CUSUM decision levels [threshold-seconds] per residual: ``evaluation.cusum_h_s`` for
    all, else the thresholds file's (``ftfc calibrate --cusum``), calibrated for the scenario's
    ``cusum_reference``."""
    ev = scenario.section("evaluation")
    names = [f"sensor:{o}" for o in model.output_names] + [f"actuator:{u}" for u in model.input_names]
    if ev["cusum_h_s"] is not None:
        return {n: float(ev["cusum_h_s"]) for n in names}
    path = scenario.thresholds_path() if ev["thresholds_file"] is not None else None
    if path is None or not path.exists():
        raise ScenarioError(f"{scenario.path}: evaluation.cusum is on without evaluation.cusum_h_s "
                            "and without a thresholds file; give cusum_h_s or calibrate "
                            f"(`ftfc calibrate {scenario.path} --runs N --cusum`)")
    from ftfc.analysis.calibration import Thresholds

    th = Thresholds.load(path)
    if not th.cusum_levels:
        raise ScenarioError(f"{scenario.path}: evaluation.cusum is on but thresholds file {path} "
                            "has no CUSUM levels; calibrate them (`ftfc calibrate "
                            f"{scenario.path} --runs N --cusum`) or give evaluation.cusum_h_s")
    ref = th.cusum_reference
    if abs(ref - ev["cusum_reference"]) > 1e-12:
        raise ScenarioError(f"{scenario.path}: evaluation.cusum_reference is "
                            f"{ev['cusum_reference']:g} but the CUSUM levels of {path} are "
                            f"calibrated for {ref:g}; set cusum_reference = {ref:g} or recalibrate")
    return dict(th.cusum_levels)


_DESIGN_CACHE: dict[str, tuple[ClosedLoopDesign, dict]] = {}


def design_key(scenario: Scenario) -> str:
    """What a scenario's design depends on, as a hash: the scenario without its faults and seed
    plus the bytes of its thresholds file (runs that differ only in fault and seed share it).

    The flight condition in the key is the *design* condition
    (:func:`~ftfc.experiment.scenarios.design_condition`): a design from elsewhere
    (``[design]``) keys as the point design made there, whatever condition it flies, so two
    designs made at different conditions can never share an entry, and one design flown over
    many conditions is made once.
    """
    import hashlib
    import json

    raw = {k: v for k, v in scenario.raw.items() if k not in ("faults", "design")}
    raw["simulation"] = {k: v for k, v in raw["simulation"].items() if k != "seed"}
    raw["flight"] = design_condition(scenario.raw)
    h = hashlib.sha256(json.dumps(raw, sort_keys=True, default=str).encode())
    path = scenario.thresholds_path()
    if path is not None and path.exists():
        h.update(path.read_bytes())
    return h.hexdigest()


def cached_design(scenario: Scenario) -> tuple[ClosedLoopDesign, dict]:
    """:func:`build_design`, memoised on :func:`design_key`: per process, and for a design on
    the linearised B747 on disk as well (:mod:`ftfc.experiment.cache`: such a design costs a trim,
    a linearisation, two bank designs and the import of the design tools)."""
    from ftfc.experiment import cache

    key = design_key(scenario)
    if key not in _DESIGN_CACHE:
        on_disk = scenario.section("model")["source"] == "jsbsim"  # a JSBSim design
        made = cache.load(key) if on_disk else None
        if made is None:
            made = build_design(scenario)
            if on_disk:
                cache.store(key, made)
        remember_design(key, made)
    return _DESIGN_CACHE[key]


def remember_design(key: str, design: tuple[ClosedLoopDesign, dict]) -> None:
    """Put a design made elsewhere (e.g. by a campaign's parent process) in this process's
    cache (at most 16 kept, oldest out first)."""
    if key not in _DESIGN_CACHE and len(_DESIGN_CACHE) >= 16:
        _DESIGN_CACHE.pop(next(iter(_DESIGN_CACHE)))
    _DESIGN_CACHE[key] = design


def _sensor_monitor_threshold(scenario: Scenario, model: LinearModel) -> tuple[float, ...] | None:
    """``[accommodation] sensor_monitor_sigma`` x each sensor's noise standard deviation [output
    units], or None when the comparison is off (sigma 0)."""
    sigma = scenario.section("accommodation")["sensor_monitor_sigma"]
    if sigma < 0:
        raise ScenarioError(f"{scenario.path}: accommodation.sensor_monitor_sigma must be >= 0")
    if sigma == 0:
        return None
    std = noise_std(scenario, model.output_names)
    std = np.zeros(model.n_outputs) if std is None else std
    return tuple(float(sigma * v) for v in std)


def _pair_detection(scenario: Scenario) -> bool:
    """``[accommodation] sensor_pair_detection``, which needs the comparison's threshold."""
    acc = scenario.section("accommodation")
    if acc["sensor_pair_detection"] and not acc["sensor_monitor_sigma"] > 0:
        raise ScenarioError(f"{scenario.path}: accommodation.sensor_pair_detection needs the "
                            "sensor-pair comparison: set accommodation.sensor_monitor_sigma > 0 "
                            "(e.g. 4, times each sensor's noise)")
    return bool(acc["sensor_pair_detection"])


def build_design(scenario: Scenario, model: LinearModel | None = None,
                 threshold_values: dict[str, float] | None = None) -> tuple[ClosedLoopDesign, dict]:
    """Design the scenario's closed loop (controller, both banks, signature, settings)."""
    model = model or build_model(scenario)
    ctrl = build_controller(scenario, model)
    ev = scenario.section("evaluation")
    acc = scenario.section("accommodation")
    poles = scenario.section("observers")["poles"]
    try:
        return design_closed_loop(
            model, ctrl, poles, threshold_values if threshold_values is not None else thresholds(scenario),
            build_layout(scenario, model), scenario.dt_s, unknown_input_matrix(scenario, model),
            {"persistence": ev["persistence"], "filter_tau_s": ev["filter_tau_s"],
             "isolation_persistence": ev["isolation_persistence"],
             "isolation_rule": ev["isolation_rule"],
             "isolation_window_s": ev["isolation_window_s"],
             "adaptive_k": ev["adaptive_rms_factor"], "adaptive_tau_s": ev["adaptive_tau_s"],
             "cusum": ev["cusum"], "cusum_reference": ev["cusum_reference"],
             "cusum_h": cusum_levels(scenario, model) if ev["cusum"] else None},
            AccommodationSettings(acc["enabled"], acc["settle_s"], acc["monitor_tau_s"],
                                  acc["monitor_threshold_deg"] * DEG,
                                  _sensor_monitor_threshold(scenario, model),
                                  _pair_detection(scenario), acc["pair_vote_s"],
                                  acc["actuator_monitor_detection"]),
            scenario.section("observers")["unknown_input"] == "gust_where_possible",
        )
    except ScenarioError as exc:
        msg = str(exc)
        raise ScenarioError(msg if msg.startswith(str(scenario.path)) else
                            f"{scenario.path}: {msg}") from None




# ---------------------------------------------------------------------------------------------
# what flies
# ---------------------------------------------------------------------------------------------
def run_limits(scenario: Scenario, model: LinearModel) -> RunLimits:
    """When a run of this scenario stops as diverged, the same for both plants.

    The bank-angle limit ``[simulation] max_bank_deg`` applies to a model of the aircraft (the
    linearised B747, and so its linear twin too); the paper's model and given matrices are
    abstract deviation models (the paper's own case banks to 88 deg at u = 1 rad), so they
    stop only beyond 1e3 of an output's unit. The altitude-loss limit needs air data (the
    JSBSim plant).
    """
    sim = scenario.section("simulation")
    aircraft = scenario.section("model")["source"] == "jsbsim" and "phi" in model.output_names
    return RunLimits(bank_output=model.index("output", "phi") if aircraft else -1,
                     max_bank_rad=sim["max_bank_deg"] * DEG if aircraft else math.inf,
                     max_altitude_loss_ft=sim["max_altitude_loss_ft"], state_limit=1e3)


def air_data_monitor(scenario: Scenario) -> np.ndarray | None:
    """``[accommodation] air_data_monitor_sigma`` x each air-data sensor's noise [ft, kt, -]:
    the pair disagreement that switches one to its redundant twin; None when off (sigma 0)."""

    sigma = scenario.section("accommodation")["air_data_monitor_sigma"]
    if not (np.isfinite(sigma) and sigma >= 0):
        raise ScenarioError(f"{scenario.path}: accommodation.air_data_monitor_sigma must be >= 0")
    if sigma == 0:
        return None
    std = air_data_noise(scenario)
    if std is None or not np.all(std > 0):
        raise ScenarioError(f"{scenario.path}: accommodation.air_data_monitor_sigma needs every "
                            "air-data sensor's noise: give sensors.air_data_noise altitude_ft, "
                            "kcas_kt and mach")
    return sigma * std


def air_profile(scenario: Scenario) -> np.ndarray:
    """(n_steps, 3): the flight condition a linear run flies through (altitude [ft], KCAS [kt],
    Mach), the references of the scenario's longitudinal profile at each sample."""
    from ftfc.core.atmosphere import mach_from_kcas

    t = np.arange(scenario.n_steps) * scenario.dt_s
    if scenario.section("model")["source"] != "jsbsim":
        return np.zeros((scenario.n_steps, 3))
    prof = longitudinal_profile(scenario)
    h, _ = prof.altitude(t)
    v, _ = prof.airspeed(t)
    return np.column_stack([h, v, mach_from_kcas(h, v)])


def build_jsbsim_run(scenario: Scenario, design: ClosedLoopDesign, fault: FaultSpec | None,
                     engine_faults: tuple[FaultSpec, ...] = (), schedule=None):
    """The JSBSim driver's :class:`~ftfc.loop.jsbsim.JsbsimRun` of a scenario, with ``fault``
    (the banks' sensor or actuator fault, or None) and the engine failures it flies through."""
    from ftfc.loop.jsbsim import JsbsimRun

    sim = scenario.section("simulation")
    model = design.model
    limits = run_limits(scenario, model)
    profile = longitudinal_profile(scenario)
    lowest = getattr(profile, "lowest_altitude_ft", math.inf) if profile is not None else math.inf
    return JsbsimRun(design=design, n_steps=scenario.n_steps, seed=scenario.seed, fault=fault,
                     engine_faults=tuple(engine_faults), noise_std=noise_std(scenario, model.output_names),
                     reference=reference_profile(scenario),
                     excitation=excitation_profile(scenario, model.input_names),
                     rate_divisor=int(sim["rate_divisor"]), max_bank_rad=limits.max_bank_rad,
                     max_altitude_loss_ft=limits.max_altitude_loss_ft,
                     lowest_commanded_altitude_ft=lowest, air_noise_std=air_data_noise(scenario),
                     air_monitor_threshold=air_data_monitor(scenario),
                     schedule=None if schedule is None else schedule.data)


def build_plant(scenario: Scenario, design: ClosedLoopDesign):
    """A fresh, trimmed :class:`~ftfc.plant.jsbsim.plant.JsbsimPlant` of the scenario: the
    composed B747 with the design's actuators, seeded turbulence and the manoeuvres."""
    from ftfc.plant.jsbsim.aircraft import compose_aircraft
    from ftfc.plant.jsbsim.plant import JsbsimPlant, Turbulence

    n = design.layout.per_channel
    aircraft = compose_aircraft(
        segments_per_channel=dict(zip(design.layout.channels, n)),
        yaw_damper=scenario.section("model")["yaw_damper"], actuator_dynamics=True)
    t = scenario.section("turbulence")
    turb = Turbulence(t["kind"], t["severity"], t["windspeed_20ft_kt"] * KT_TO_FPS)
    return JsbsimPlant(aircraft, flight_condition(scenario), dt_s=1.0 / 120.0, seed=scenario.seed,
                       turbulence=turb, manoeuvres=manoeuvres(scenario))
