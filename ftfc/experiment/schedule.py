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
from ftfc.loop.layout import ScheduleData, schedulable_block

__all__ = ["Schedule", "design_for", "schedule_axes", "build_schedule", "node_scenario",
           "check_interpolation", "peak_over_threshold"]


@dataclass(frozen=True)
class Schedule:
    """A built scheduled design.

    Attributes
    ----------
    altitudes_ft, kcas : tuple of float
        The grid's axes.
    designs : tuple of (ClosedLoopDesign, dict) or None
        The node designs and their infos, node ``i * len(kcas) + j`` at altitude ``i``,
        airspeed ``j``; None for a node left out (``[schedule] leave_out``: its cell's other
        nodes share its weight, :func:`ftfc.ftc.schedule.blend`).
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


def design_for(scenario: Scenario):
    """``(design, info, schedule)`` of a scenario: its point design (schedule None), or for a
    ``[schedule]`` grid the node nearest the start, its info and the built
    :class:`~ftfc.experiment.schedule.Schedule` (with the nodes' plants in linear mode)."""
    from ftfc.experiment.build import cached_design

    if schedule_axes(scenario) is None:
        design, info = cached_design(scenario)
        return design, info, None
    sch = build_schedule(scenario, with_plants=scenario.mode == "linear")
    # by identity: a design's == compares its arrays (ambiguous), and the base is one of them
    i = next(k for k, dd in enumerate(sch.designs) if dd is not None and dd[0] is sch.base)
    info = dict(sch.designs[i][1])
    info["schedule"] = {"altitudes_ft": list(sch.altitudes_ft), "kcas": list(sch.kcas),
                        "every_s": sch.data.every * scenario.dt_s,
                        "interpolated_on": "air data in use (pressure altitude, KCAS)"}
    return sch.base, info, sch


def schedule_axes(scenario: Scenario) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
    """The scenario's ``[schedule]`` grid axes, None for a point design."""
    s = scenario.raw.get("schedule") or {}
    alts, kcas = s.get("altitudes_ft"), s.get("kcas")
    if (alts is None and kcas is None) or not s.get("enabled", True):
        return None  # a point design (schedule.enabled = false: the grid kept, not flown)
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
    from ftfc.experiment.profiles import longitudinal_profile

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


def _left_out(scenario: Scenario, alts, kcas) -> set[tuple[float, float]]:
    """``[schedule] leave_out``: grid nodes the aircraft is not flown at (e.g. beyond its Mach
    limit), as ``[[altitude_ft, kcas], ...]``; each must be a node of the grid."""
    raw = scenario.raw["schedule"].get("leave_out") or []
    out = set()
    for i, node in enumerate(raw, start=1):
        try:
            h, v = (float(x) for x in node)
        except (TypeError, ValueError):
            raise ScenarioError(f"{scenario.path}: schedule.leave_out[{i}] = {node!r}: give "
                                "[altitude_ft, kcas] of a grid node") from None
        if h not in alts or v not in kcas:
            raise ScenarioError(f"{scenario.path}: schedule.leave_out[{i}] = [{h:g}, {v:g}] is not "
                                f"a node of the grid {list(alts)} ft x {list(kcas)} kt")
        out.add((h, v))
    return out


def _check_cells(scenario: Scenario, alts, kcas, designs) -> None:
    """With nodes left out, every condition of the flight must still have a node of its cell."""
    from ftfc.experiment.profiles import longitudinal_profile

    prof = longitudinal_profile(scenario)
    t = np.linspace(0.0, scenario.section("simulation")["duration_s"], 2001)
    hs, _ = prof.altitude(t)
    vs, _ = prof.airspeed(t)
    nv = len(kcas)
    for h, v in zip(hs, vs):
        i = min(max(int(np.searchsorted(alts, h, side="right")) - 1, 0), max(len(alts) - 2, 0))
        j = min(max(int(np.searchsorted(kcas, v, side="right")) - 1, 0), max(nv - 2, 0))
        cell = {(i + a) * nv + (j + c) for a in (0, 1) for c in (0, 1)
                if i + a < len(alts) and j + c < nv}
        if all(designs[n] is None for n in cell):
            raise ScenarioError(f"{scenario.path}: [schedule] the flight reaches {h:.0f} ft / "
                                f"{v:.0f} KCAS, where no node of its grid cell can be trimmed")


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
    from ftfc.core.errors import TrimError

    left_out = _left_out(scenario, alts, kcas)
    designs: list = []
    for h in alts:
        for v in kcas:
            if (h, v) in left_out:
                designs.append(None)
                continue
            node = node_scenario(scenario, h, v)
            try:
                designs.append(cached_design(node))
            except TrimError as exc:
                raise ScenarioError(
                    f"{scenario.path}: schedule node {h:.0f} ft / {v:.0f} KCAS cannot be "
                    f"trimmed ({' '.join(str(exc).split())}); drop it from the grid, or name it "
                    "in schedule.leave_out") from None
            except FtfcError as exc:
                raise ScenarioError(f"{scenario.path}: schedule node {h:.0f} ft / {v:.0f} KCAS: "
                                    f"{' '.join(str(exc).split())}") from None
    present = [d for d in designs if d is not None]
    if not present:
        raise ScenarioError(f"{scenario.path}: [schedule] no node of the grid can be trimmed")
    ref = present[0][0]
    for dd, (h, v) in zip(designs, [(h, v) for h in alts for v in kcas]):
        if dd is None:
            continue
        d = dd[0]
        same = (d.signature.residuals == ref.signature.residuals
                and d.signature.faults == ref.signature.faults
                and np.array_equal(d.signature.sensitive, ref.signature.sensitive)
                and d.layout == ref.layout and d.observers.Ad.shape == ref.observers.Ad.shape)
        if not same:
            raise ScenarioError(f"{scenario.path}: schedule node {h:.0f} ft / {v:.0f} KCAS: its "
                                "banks' structure (residuals, signature, actuators) differs "
                                "from the first node's; the grid must share one structure")
    width = schedulable_block(ref).size
    grid = np.array([schedulable_block(dd[0]) if dd is not None else np.full(width, np.nan)
                     for dd in designs])
    plant_grid = None
    if with_plants:
        n, m = ref.model.n_states, ref.model.n_inputs
        rows = []
        for dd in designs:
            if dd is None:
                rows.append(np.full(n * n + n * m, np.nan))
            else:
                a, b = zoh(dd[0].model.A, dd[0].model.B, dd[0].dt)
                rows.append(np.concatenate([a.ravel(), b.ravel()]))
        plant_grid = np.array(rows)
    if left_out:
        _check_cells(scenario, alts, kcas, designs)
    f = scenario.section("flight")
    nodes = [(h, v) for h in alts for v in kcas]
    start = min((k for k, dd in enumerate(designs) if dd is not None),
                key=lambda k: (abs(nodes[k][0] - f["altitude_ft"]) / 10000.0
                               + abs(nodes[k][1] - f["kcas"]) / 100.0))
    every = max(1, int(round(scenario.raw["schedule"]["every_s"] / scenario.dt_s)))
    data = ScheduleData(grid, np.array(alts + kcas, dtype=float), len(alts), len(kcas), every,
                        plant_grid)
    return Schedule(alts, kcas, tuple(designs), data, designs[start][0])


def blended_constants(sch: Schedule, altitude_ft: float, kcas: float) -> dict[str, np.ndarray]:
    """The schedulable constants the step uses at ``(altitude_ft, kcas)``, by field
    (:data:`ftfc.loop.layout.SCHEDULED`), from the compiled interpolation itself."""
    from ftfc.ftc.schedule import blend
    from ftfc.loop.layout import SCHEDULED, schedulable_values

    row = np.zeros(sch.data.grid.shape[1])
    blend(row, 0, row.size, sch.data.grid, sch.data.axes, sch.data.na, sch.data.nv,
          float(altitude_ft), float(kcas))
    sizes = {f: np.size(v) for f, v in schedulable_values(sch.base).items()}
    out, c = {}, 0
    for f in SCHEDULED:
        out[f] = row[c:c + sizes[f]]
        c += sizes[f]
    return out


def frozen_points(sch: Schedule, between: int = 1) -> list[tuple[float, float]]:
    """The grid's nodes and conditions between them: ``between`` points inside each interval of
    each axis, and their combinations."""
    def inner(ax):
        pts = list(ax)
        for a, b in zip(ax, ax[1:]):
            pts += [a + (b - a) * (i + 1) / (between + 1) for i in range(between)]
        return sorted(pts)

    return [(h, v) for h in inner(sch.altitudes_ft) for v in inner(sch.kcas)]


def check_interpolation(scenario: Scenario, between: int = 1, duration_s: float = 30.0) -> dict:
    """What interpolating between grid nodes can break, at frozen conditions between them.

    At every point of :func:`frozen_points` the aircraft is trimmed and linearised there, and
    with the constants the step interpolates there:

    * the interpolated observers' frozen-point spectral radius (each bank observer's discrete
      ``Ad`` block: < 1 is stable);
    * the closed loop's frozen-point spectral radius ``eig(Ad - Bd K C)`` of the aircraft there
      with the interpolated controller;
    * the fault-free residual floor: the linear aircraft of that point, noise-free, flying the
      scenario's manoeuvre (its references; ``duration_s`` of it) with the interpolated banks:
      the largest residual norm over its interpolated threshold. An exact UIO design leaves
      only the discretisation's floor; the interpolated ``T`` and ``H`` satisfy the UIO
      conditions (eq. 15-19) only approximately, which shows here.

    The nodes themselves are evaluated too (their floor is the exact design's, for
    comparison). Returns the worst case between nodes, where it is, the worst at the nodes,
    and every point's values.
    """
    from ftfc.core.atmosphere import mach_from_kcas
    from ftfc.core.errors import TrimError
    from ftfc.experiment.build import build_model, run_limits
    from ftfc.experiment.profiles import reference_profile
    from ftfc.fdi.residuals import pack_blocks, unpack_blocks
    from ftfc.loop.batch import simulate_linear
    from ftfc.loop.outcome import RunSpec

    sch = build_schedule(scenario)
    base = sch.base
    p, m = base.model.n_outputs, base.model.n_inputs
    _, blocks = pack_blocks(base.observers)
    short = scenario.with_overrides({"simulation.duration_s": float(duration_s), "faults": [],
                                     "manoeuvre": []})
    N = short.n_steps
    ref = reference_profile(short)
    rows = []
    for h, v in frozen_points(sch, between):
        c = blended_constants(sch, h, v)
        obs = unpack_blocks(c["W"], blocks, p, m)
        rho_obs = max(float(np.max(np.abs(np.linalg.eigvals(o["Ad"])))) for o in obs)
        try:
            model = build_model(node_scenario(scenario, h, v))
        except TrimError:
            continue  # a condition the aircraft cannot fly (a node left out, or beside one)
        Ad, Bd = zoh(model.A, model.B, base.dt)
        K = c["K"].reshape(m, p)
        rho_cl = float(np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K @ model.C))))
        data = ScheduleData(sch.data.grid, sch.data.axes, sch.data.na, sch.data.nv, 1)
        air = np.tile([h, v, float(mach_from_kcas(h, v))], (N, 1))
        b = simulate_linear(base, [RunSpec(0, None)], N, plant=model, reference=ref,
                            record="none", limits=run_limits(short, model), air_data=air,
                            schedule=data)
        floor = float(np.max(b.peak_before[0] / c["thr"]))
        node = h in sch.altitudes_ft and v in sch.kcas
        rows.append({"altitude_ft": h, "kcas": v, "node": node, "observer_spectral_radius": rho_obs,
                     "closed_loop_spectral_radius": rho_cl, "residual_floor_over_threshold": floor})
    keys = ("observer_spectral_radius", "closed_loop_spectral_radius",
            "residual_floor_over_threshold")
    between_rows = [r for r in rows if not r["node"]] or rows
    worst = {k: max(r[k] for r in between_rows) for k in keys}
    at = {k: next((r["altitude_ft"], r["kcas"]) for r in between_rows if r[k] == worst[k])
          for k in worst}
    at_nodes = {k: max(r[k] for r in rows if r["node"]) for k in keys}
    return {"grid": {"altitudes_ft": list(sch.altitudes_ft), "kcas": list(sch.kcas)},
            "points": rows, "worst_between_nodes": worst, "worst_at": at,
            "worst_at_nodes": at_nodes}


def peak_over_threshold(design: ClosedLoopDesign, sch: Schedule | None, series: dict,
                        fault, dt: float) -> dict[str, float]:
    """Each residual's largest norm over its threshold *at that sample*, before the banks'
    fault (the whole run when fault-free): the robustness measure, < 1 when nothing fired.

    For a point design the thresholds are constant; for a scheduled one they are those the step
    interpolated (:func:`blended_constants` on the recorded air data in use, at the samples
    where the step re-interpolates, ``k % every == 0``, held in between), so the ratio is the
    step's own comparison replayed from the record. ``series``: a one-run recorded series
    (``norms``, ``air_used``).
    """
    names = design.signature.residuals
    norms = np.asarray(series["norms"])[:, 0, :]
    n = norms.shape[0]
    end = n if fault is None else min(n, max(0, int(round(fault.onset_s / dt))))
    if end == 0:
        return {nm: float("nan") for nm in names}
    if sch is None:
        thr = np.asarray(design.evaluation.vector(names), dtype=float)
        worst = np.max(norms[:end] / thr, axis=0)
    else:
        air = np.asarray(series["air_used"])[:, 0, :]
        every = int(sch.data.every)
        worst = np.zeros(len(names))
        for k0 in range(0, end, every):
            thr = blended_constants(sch, float(air[k0, 0]), float(air[k0, 1]))["thr"]
            worst = np.maximum(worst, np.max(norms[k0:min(k0 + every, end)] / thr, axis=0))
    return {nm: float(v) for nm, v in zip(names, worst)}
