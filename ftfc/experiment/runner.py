"""From a scenario to a result: fly it (with its fault-free twin) and summarise it.

:func:`run_scenario` flies a scenario with its fault-free twin (same seed, noise, turbulence
and manoeuvre) in either plant and returns a :class:`RunResult` holding the time series and
the summary; :func:`run_linear_batch` flies many linear-mode scenarios that share a design as
one batch, for campaigns. Building (model, design, limits, plant) is :mod:`ftfc.experiment.build`;
the outcome summary is :mod:`ftfc.loop.summary`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from ftfc import __version__
from ftfc.core.errors import ScenarioError
from ftfc.experiment.build import (air_data_monitor, air_profile, build_jsbsim_run, build_plant,
                                   flight_model, run_limits)
from ftfc.experiment.schedule import design_for, peak_over_threshold, schedule_axes
from ftfc.experiment.profiles import air_data_noise, excitation_profile, noise_std, reference_profile
from ftfc.experiment.scenarios import Scenario, design_condition, design_given, magnitude_unit
from ftfc.experiment.schema import DEG
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.loop.batch import simulate_linear
from ftfc.loop.outcome import BatchResult, RunSpec, concat
from ftfc.loop.summary import column_unit, outcome_summary, timeseries_frame

__all__ = ["RunResult", "run_scenario", "run_linear_batch", "summarise_batch_run",
           "fdi_fault", "engine_faults"]


@dataclass
class RunResult:
    """A flown scenario: its summary and time series (and those of its twins).

    Attributes
    ----------
    scenario : Scenario
    summary : dict
        JSON-ready; see the README for every key.
    timeseries : pandas.DataFrame or None
        One row per iteration (None when flown with ``frames=False``).
    twin : pandas.DataFrame or None
        The fault-free twin's time series (None for a fault-free scenario).
    unaccommodated : pandas.DataFrame or None
        The same fault with accommodation off, for the reconfiguration figure.
    design_info : dict
        The design's info records (banks, signature, controller).
    """

    scenario: Scenario
    summary: dict
    timeseries: pd.DataFrame | None
    twin: pd.DataFrame | None = None
    unaccommodated: pd.DataFrame | None = None
    design_info: dict = field(default_factory=dict)


def fdi_fault(scenario: Scenario):
    """The scenario's sensor or actuator fault (the banks' business), None if it has none."""
    for f in scenario.faults:
        if f.target != "engine":
            return f
    return None


def engine_faults(scenario: Scenario) -> tuple:
    """The scenario's engine failures (conditions the loop flies through, not faults the banks
    isolate)."""
    return tuple(f for f in scenario.faults if f.target == "engine")


def summarise_batch_run(scenario: Scenario, design: ClosedLoopDesign, batch: BatchResult, r: int,
                        twin_r: int | None = None) -> dict:
    """The summary of run ``r`` of a batch (``twin_r``: its fault-free twin in the same batch):
    the scenario's identity and seed, then :func:`ftfc.loop.summary.outcome_summary`."""
    fault = fdi_fault(scenario) or (scenario.faults[0] if scenario.faults else None)
    summary: dict[str, Any] = {
        "scenario": scenario.name,
        "scenario_path": scenario.path,
        "scenario_hash": scenario.digest(),
        "ftfc_version": __version__,
        "mode": scenario.mode,
        "seed": scenario.seed,
    }
    amplitude = max((abs(x["amplitude_deg"]) for x in scenario.raw["reference"] or []),
                    default=0.0) * DEG
    summary.update(outcome_summary(design, batch, r, fault, twin_r, amplitude,
                                   "" if fault is None else magnitude_unit(scenario.raw, fault)))
    if scenario.faults and len(scenario.faults) > 1:
        summary["faults"] = [dict(f.__dict__) for f in scenario.faults]
    return summary


def _design_notes(info: dict) -> dict:
    return {"not_isolable": info["not_isolable"],
            "observer_notes": {k: v["notes"] for bank in ("sensor_bank", "actuator_bank")
                               for k, v in info[bank]["observers"].items()}}


def _add_deviation(summary: dict, design: ClosedLoopDesign, x: np.ndarray,
                   x_twin: np.ndarray) -> None:
    """Largest state deviation from the fault-free twin over the last 20 % of the run (``x``,
    ``x_twin``: (N, n) the two runs' recorded states)."""
    m = design.model
    n = x.shape[0]
    tail = slice(int(0.8 * n), n)
    dev = {}
    for i, (name, unit) in enumerate(zip(m.state_names, m.state_units)):
        dev[f"{name}_{column_unit(unit)}"] = float(np.max(np.abs(x[tail, i] - x_twin[tail, i])))
    summary["deviation_from_fault_free_last_20pct"] = dev


def run_scenario(scenario: Scenario, *, twin: bool = True,
                 counterfactual: bool | None = None, frames: bool = True) -> RunResult:
    """Fly a scenario (with its fault-free twin) and summarise it.

    ``frames``: also make the time series tables (False for a campaign, which keeps the
    summary only: the tables then are None; measured 2026-12-22, up to 3 ms of a 40 s JSBSim
    run with its twin, 170-176 ms, within the machine's noise).

    ``counterfactual``: also fly the same fault with accommodation off (the reconfiguration
    figure and the run report show what accommodation saved); default: in linear mode, where it
    is cheap, and not in JSBSim mode (``ftfc run`` asks for it in both).

    Linear mode flies the design model (the paper's, the given matrices, or the B747 linearised
    at the flight condition, :mod:`ftfc.loop.batch`); JSBSim mode flies the nonlinear B747
    (:mod:`ftfc.loop.jsbsim`). Both plants stop a run at the same divergence limits
    (:func:`ftfc.experiment.build.run_limits`).
    """
    if scenario.mode == "jsbsim":
        return _run_jsbsim(scenario, twin=twin, counterfactual=bool(counterfactual), frames=frames)
    design, info, sch = design_for(scenario)
    fault = fdi_fault(scenario)
    if engine_faults(scenario):
        raise ScenarioError(f"{scenario.path}: an engine fault needs mode = 'jsbsim' (the linear "
                            "model has no engines)")
    specs = [RunSpec(scenario.seed, fault)]
    if fault is not None and twin:
        specs.append(RunSpec(scenario.seed, None))
    kw = _linear_inputs(scenario, design, sch)
    batch = simulate_linear(design, specs, scenario.n_steps, **kw)
    summary = summarise_batch_run(scenario, design, batch, 0, 1 if len(specs) > 1 else None)
    has_twin = len(specs) > 1
    ts = timeseries_frame(design, batch.series, 0) if frames else None
    twin_ts = timeseries_frame(design, batch.series, 1) if frames and has_twin else None
    unacc = None
    if fault is not None and design.accommodation.enabled and counterfactual is not False:
        off = dataclasses.replace(design, accommodation=dataclasses.replace(design.accommodation, enabled=False))
        b2 = simulate_linear(off, specs[:1], scenario.n_steps, **kw)
        unacc = timeseries_frame(off, b2.series, 0) if frames else None
    if has_twin:
        _add_deviation(summary, design, batch.series["x"][:, 0], batch.series["x"][:, 1])
    summary["design"] = _design_notes(info)
    return RunResult(scenario, summary, ts, twin_ts, unacc, info)


def _linear_inputs(scenario: Scenario, design: ClosedLoopDesign, sch) -> dict:
    """The keyword inputs of :func:`ftfc.loop.batch.simulate_linear` for a linear scenario."""
    model = design.model
    # a design from elsewhere: the twin flies the aircraft linearised where it is flown
    plant = flight_model(scenario) if sch is None and design_given(scenario.raw) else None
    return dict(plant=plant, reference=reference_profile(scenario),
                noise_std=noise_std(scenario, model.output_names),
                excitation=excitation_profile(scenario, model.input_names),
                limits=run_limits(scenario, model), air_data=air_profile(scenario),
                air_noise_std=air_data_noise(scenario),
                air_monitor_threshold=air_data_monitor(scenario),
                schedule=None if sch is None else sch.data)


def _run_jsbsim(scenario: Scenario, *, twin: bool = True, counterfactual: bool = False,
                frames: bool = True) -> RunResult:
    """Fly a JSBSim-mode scenario (and its fault-free twin, which keeps any engine failure: the
    twin differs from the run by the banks' fault only)."""
    from ftfc.loop.jsbsim import fly_jsbsim

    design, info, sch = design_for(scenario)
    fault = fdi_fault(scenario)
    engines = engine_faults(scenario)
    run = build_jsbsim_run(scenario, design, fault, engines, sch)
    batch, extra, reason = fly_jsbsim(run, build_plant(scenario, design))
    twin_batch = twin_extra = None
    twin_reason = None
    if fault is not None and twin:
        twin_run = build_jsbsim_run(scenario, design, None, engines, sch)
        twin_batch, twin_extra, twin_reason = fly_jsbsim(twin_run, build_plant(scenario, design))
        summary = summarise_batch_run(scenario, design, concat(batch, twin_batch), 0, 1)
    else:
        summary = summarise_batch_run(scenario, design, batch, 0, None)
    summary["diverged_reason"] = reason
    if twin_reason:
        summary["twin_diverged_reason"] = twin_reason

    def frame(b: BatchResult, ex: dict) -> pd.DataFrame:
        ts = timeseries_frame(design, b.series, 0)
        ts["altitude_ft"] = ex["altitude_ft"]
        ts["kcas_kt"] = ex["kcas"]
        ts["mach"] = ex["mach"]
        ts["phi_abs_rad"] = ex["phi_abs_rad"]
        return ts

    ts = frame(batch, extra) if frames else None
    twin_ts = frame(twin_batch, twin_extra) if frames and twin_batch is not None else None
    if twin_batch is not None:
        _add_deviation(summary, design, batch.series["x"][:, 0], twin_batch.series["x"][:, 0])
    model = design.model
    summary["flight"] = dict(scenario.section("flight"))
    summary["trim"] = dict(model.trim)
    # Trim offsets: the design model's lateral trim is symmetric flight (beta, p, r, phi and the
    # effective deflections all 0, whatever its condition); the loop subtracts the *flown*
    # trim, the lateral state and deflections of the aircraft trimmed at [flight] at the start.
    summary["design_condition"] = (design_condition(scenario.raw) if sch is None else
                                   {"scheduled": info.get("schedule")})
    summary["flown_lateral_trim"] = dict(zip(
        [f"{n}_{column_unit(u)}" for n, u in zip(model.output_names, model.state_units)]
        + [f"{n}_rad" for n in model.input_names],
        [float(v) for v in np.concatenate([extra["trim"], extra["ueff_trim"]])]))
    summary["residual_peak_over_threshold_before_fault"] = peak_over_threshold(
        design, sch, batch.series, fdi_fault(scenario), scenario.dt_s)
    summary["linear_model"] = {
        "A": model.A.tolist(), "B": model.B.tolist(),
        "modes": model.lateral_modes(),
        "fglinearization_max_abs_dev_A": model.info.get("fglinearization_max_abs_dev_A"),
        "fglinearization_max_abs_dev_B": model.info.get("fglinearization_max_abs_dev_B"),
    }
    alt = extra["altitude_ft"][np.isfinite(extra["altitude_ft"])]
    spd = extra["kcas"][np.isfinite(extra["kcas"])]
    summary["flight_envelope_seen"] = {
        "altitude_min_ft": float(alt.min()) if alt.size else None,
        "altitude_max_ft": float(alt.max()) if alt.size else None,
        "kcas_min_kt": float(spd.min()) if spd.size else None,
        "kcas_max_kt": float(spd.max()) if spd.size else None,
        "bank_max_deg": float(np.nanmax(np.abs(extra["phi_abs_rad"])) / DEG),
    }
    summary["design"] = _design_notes(info)
    unacc = None
    if counterfactual and fault is not None and design.accommodation.enabled:
        off = dataclasses.replace(design, accommodation=dataclasses.replace(
            design.accommodation, enabled=False))
        off_run = dataclasses.replace(run, design=off)
        off_batch, off_extra, _ = fly_jsbsim(off_run, build_plant(scenario, off))
        unacc = frame(off_batch, off_extra) if frames else None
    return RunResult(scenario, summary, ts, twin_ts, unacc, info)


def run_linear_batch(scenarios: Sequence[Scenario], design: ClosedLoopDesign | None = None,
                     twins: bool = False) -> list[dict]:
    """Fly linear-mode scenarios that differ only in seed and fault, as one batch.

    Returns one summary per scenario (no time series). With ``twins`` every faulty run also
    flies its fault-free twin in the batch, for the tracking ratio.
    """
    if not scenarios:
        return []
    base = scenarios[0]
    if any(s.mode != "linear" for s in scenarios):
        raise ScenarioError("run_linear_batch flies linear-mode scenarios only")
    sch = None
    if design is None or schedule_axes(base) is not None:  # a scheduled design: its grid
        design, _, sch = design_for(base)
    ref = base.without_faults().with_seed(0).digest()
    for s in scenarios[1:]:
        if s.without_faults().with_seed(0).digest() != ref:
            raise ScenarioError(f"{s.path}: a batch shares everything but seed and fault")
    for s in scenarios:
        if engine_faults(s):
            raise ScenarioError(f"{s.path}: an engine fault needs mode = 'jsbsim' (the linear "
                                "model has no engines)")
    specs = [RunSpec(s.seed, fdi_fault(s)) for s in scenarios]
    twin_of: list[int | None] = [None] * len(scenarios)
    if twins:
        for i, s in enumerate(scenarios):
            if fdi_fault(s) is not None:
                twin_of[i] = len(specs)
                specs.append(RunSpec(s.seed, None))
    batch = simulate_linear(design, specs, base.n_steps, record=False,
                            **_linear_inputs(base, design, sch))
    return [summarise_batch_run(s, design, batch, i, twin_of[i]) for i, s in enumerate(scenarios)]
