"""Scheduled designs: a grid of point designs over pressure altitude x KCAS, for the step.

``[schedule] altitudes_ft = [...], kcas = [...]`` makes a scenario fly a scheduled design:
every grid node is trimmed, linearised and designed like a point design (LQR, both banks,
signature table, the thresholds file of that node), each node cached like a point design
(:func:`ftfc.experiment.build.cached_design`), and at run time the step interpolates the
nodes' constants on the air data its sensors measure (:mod:`ftfc.ftc.schedule`). Why altitude
and KCAS: see :mod:`ftfc.ftc.schedule`.

:func:`build_schedule` refuses, each in one line naming the file and the key: a grid that is
not increasing, a node that cannot be trimmed, a node without its thresholds file, nodes whose
banks do not share one structure, and a flight (the start and the manoeuvres' references)
that leaves the grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ftfc.core.errors import FtfcError, ScenarioError
from ftfc.core.models import zoh
from ftfc.experiment.scenarios import Scenario
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.loop.step import ScheduleData, schedulable_block

__all__ = ["Schedule", "schedule_axes", "build_schedule", "node_scenario"]


@dataclass(frozen=True)
class Schedule:
    """A built scheduled design.

    Attributes
    ----------
    altitudes_ft, kcas : tuple of float
        The grid's axes.
    designs : tuple of (ClosedLoopDesign, dict)
        The node designs and their infos, node ``i * len(kcas) + j`` at altitude ``i``,
        airspeed ``j``.
    data : ScheduleData
        What the step takes (grid constants, axes, interpolation period, the plants' grid).
    base : ClosedLoopDesign
        The node nearest the start: the layout, signature structure and settings of the run
        (its constants are overwritten by the interpolation from the first sample on).
    """

    altitudes_ft: tuple[float, ...]
    kcas: tuple[float, ...]
    designs: tuple[tuple[ClosedLoopDesign, dict], ...]
    data: ScheduleData
    base: ClosedLoopDesign


def schedule_axes(scenario: Scenario) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """The scenario's ``[schedule]`` grid axes, None for a point design."""
    s = scenario.raw.get("schedule") or {}
    alts, kcas = s.get("altitudes_ft"), s.get("kcas")
    if alts is None and kcas is None:
        return None
    where = f"{scenario.path}: [schedule]"
    if alts is None or kcas is None:
        raise ScenarioError(f"{where} needs both altitudes_ft and kcas (one value each for a "
                            "one-dimensional grid)")
    out = []
    for key, vals in (("altitudes_ft", alts), ("kcas", kcas)):
        try:
            v = [float(x) for x in vals]
        except (TypeError, ValueError):
            raise ScenarioError(f"{where} {key} must be a list of numbers") from None
        if not v or not all(np.isfinite(v)) or any(b <= a for a, b in zip(v, v[1:])):
            raise ScenarioError(f"{where} {key} = {vals} must be a non-empty, strictly "
                                "increasing list of numbers")
        out.append(tuple(v))
    if scenario.section("model")["source"] != "jsbsim":
        raise ScenarioError(f"{where} schedules designs of the linearised B747: it needs "
                            "model.source = 'jsbsim'")
    every = s.get("every_s", 0.1)
    if not (np.isfinite(every) and every > 0):
        raise ScenarioError(f"{where} every_s = {every} must be a positive time [s]")
    return out[0], out[1]


def node_scenario(scenario: Scenario, altitude_ft: float, kcas: float) -> Scenario:
    """The point-design scenario of one grid node (the flight condition set to the node, no
    schedule, no manoeuvres: what is trimmed, linearised and designed there)."""
    return scenario.with_overrides({"flight.altitude_ft": float(altitude_ft),
                                    "flight.kcas": float(kcas), "manoeuvre": [],
                                    "schedule.altitudes_ft": None, "schedule.kcas": None})


def _check_within(scenario: Scenario, alts, kcas) -> None:
    from ftfc.experiment.scenarios import longitudinal_profile

    prof = longitudinal_profile(scenario)
    t = np.linspace(0.0, scenario.section("simulation")["duration_s"], 2001)
    h, _ = prof.altitude(t)
    v, _ = prof.airspeed(t)
    for name, x, ax, unit in (("altitude", h, alts, "ft"), ("airspeed", v, kcas, "kt")):
        lo, hi = float(np.min(x)), float(np.max(x))
        if lo < ax[0] - 1e-6 or hi > ax[-1] + 1e-6:
            key = "altitudes_ft" if name == "altitude" else "kcas"
            raise ScenarioError(
                f"{scenario.path}: schedule.{key}: the flight's {name} reaches {lo:.0f}-{hi:.0f} "
                f"{unit}, outside the grid {ax[0]:.0f}-{ax[-1]:.0f} {unit}; widen the grid")


def build_schedule(scenario: Scenario, *, with_plants: bool = False) -> Schedule:
    """Design every node of the scenario's grid and pack them for the step.

    ``with_plants``: also the nodes' discretised plants, for a linear run that flies the
    scheduled models.
    """
    from ftfc.experiment.build import cached_design

    axes = schedule_axes(scenario)
    if axes is None:
        raise ScenarioError(f"{scenario.path}: no [schedule] grid")
    alts, kcas = axes
    _check_within(scenario, alts, kcas)
    designs = []
    for h in alts:
        for v in kcas:
            node = node_scenario(scenario, h, v)
            try:
                designs.append(cached_design(node))
            except FtfcError as exc:
                raise ScenarioError(f"{scenario.path}: schedule node {h:.0f} ft / {v:.0f} KCAS: "
                                    f"{' '.join(str(exc).split())}") from None
    ref = designs[0][0]
    for (d, _), (h, v) in zip(designs, [(h, v) for h in alts for v in kcas]):
        same = (d.signature.residuals == ref.signature.residuals
                and d.signature.faults == ref.signature.faults
                and np.array_equal(d.signature.sensitive, ref.signature.sensitive)
                and d.layout == ref.layout and d.observers.Ad.shape == ref.observers.Ad.shape)
        if not same:
            raise ScenarioError(f"{scenario.path}: schedule node {h:.0f} ft / {v:.0f} KCAS: its "
                                "banks' structure (residuals, signature, actuators) differs "
                                "from the first node's; the grid must share one structure")
    grid = np.array([schedulable_block(d) for d, _ in designs])
    plant_grid = None
    if with_plants:
        plant_grid = np.array([np.concatenate([a.ravel(), b.ravel()]) for a, b in
                               (zoh(d.model.A, d.model.B, d.dt) for d, _ in designs)])
    f = scenario.section("flight")
    i = int(np.argmin(np.abs(np.asarray(alts) - f["altitude_ft"])))
    j = int(np.argmin(np.abs(np.asarray(kcas) - f["kcas"])))
    every = max(1, int(round(scenario.raw["schedule"]["every_s"] / scenario.dt_s)))
    data = ScheduleData(grid, np.array(alts + kcas, dtype=float), len(alts), len(kcas), every,
                        plant_grid)
    return Schedule(alts, kcas, tuple(designs), data, designs[i * len(kcas) + j][0])
