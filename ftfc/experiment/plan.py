"""Campaign planning: a :class:`~ftfc.experiment.campaign_file.CampaignSpec` expanded into runs
and tasks before anything flies.

:func:`plan_campaign` gives a :class:`CampaignPlan`: one :class:`PlannedRun` per run (run id,
seed, resolved overrides, validated :class:`~ftfc.experiment.scenarios.Scenario`) and the
:class:`Task` list: linear-mode runs that differ only in seed and fault are cut into chunks of
``chunk_size`` in plan order and flown as one vectorised batch each; a JSBSim run is a task of
its own (one JSBSim per process: the binding holds the GIL). The cut depends on the file only,
never on the number of workers, so serial, local-parallel and Dask give the same table. One
master seed gives every run its seed through :class:`numpy.random.SeedSequence`, so the seeds are
the same on every machine. The next step is :mod:`ftfc.experiment.execute`.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftfc import __version__
from ftfc.core.errors import ScenarioError
from ftfc.experiment.campaign_file import DESIGNS, GROUP, CampaignSpec, canonical
from ftfc.experiment.limits import (CHUNK_BYTES_PER_RUN_STEP, PLANNED_RUN_BYTES, campaign_bytes,
                                    check_fits, human_bytes, run_bytes)
from ftfc.experiment.scenarios import Scenario, check_flyable, scenario_record_width, strip_absent
from ftfc.experiment.schema import TABLE_LISTS

__all__ = ["PlannedRun", "Task", "CampaignPlan", "plan_campaign", "count_runs", "task_bytes",
           "check_plan_memory", "CAMPAIGN_FORMAT", "MAX_RUNS"]

#: Format tag of ``campaign.json`` (part of the plan digest: a new format is a new campaign).
CAMPAIGN_FORMAT = "ftfc-campaign/1"

# Relative cost of a run for the time-left estimate: a JSBSim step (FDM + Python loop) costs
# about 100 vectorised linear steps of one run (measured: a 64-run linear chunk of 3600 steps
# ~ 1 s, one JSBSim run of 3600 steps ~ 1.5 s). Only the progress bar uses it.
_JSBSIM_COST_PER_STEP = 1.0
_LINEAR_COST_PER_STEP = 0.01


#: Most runs one campaign may plan: planning costs about 0.4 ms per run (the envelope
#: campaign's 2,520 runs plan in 1.1 s), so this many take about 7 minutes before the first
#: flies; split a larger campaign.
MAX_RUNS = 1_000_000


def _fail(origin: str, where: str, what: str) -> ScenarioError:
    return ScenarioError(f"{origin}: {where}: {what}")


# ---------------------------------------------------------------------------------------------
# types
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlannedRun:
    """One run of a campaign, fully resolved before anything flies.

    Attributes
    ----------
    index : int
        Position in the plan (the order of ``runs.csv``).
    run_id : str
        ``r<index>-<8 hex of its identity>``; stable for a given file.
    seed : int
        Simulation seed, derived from the master seed.
    replicate : int
        Monte Carlo replicate at its grid point (from 0).
    overrides : mapping
        Every key the campaign set on the base scenario (dotted -> value), seed included.
    scenario : Scenario
    twin_of : str
        For a linear twin, the run id of its JSBSim run; else ``""``.
    batch_key : str
        Digest of the scenario without seed and faults: linear runs with the same key share a
        design and fly in one batch.
    """

    index: int
    run_id: str
    seed: int
    replicate: int
    overrides: Mapping[str, Any]
    scenario: Scenario
    twin_of: str = ""
    batch_key: str = ""

    @property
    def mode(self) -> str:
        """``"linear"`` or ``"jsbsim"``."""
        return self.scenario.mode


@dataclass(frozen=True)
class Task:
    """A unit of work: one linear chunk (same batch key) or one JSBSim run."""

    task_id: str
    kind: str
    runs: tuple[PlannedRun, ...]
    campaign: str = ""

    @property
    def cost(self) -> float:
        """Relative cost for the time-left estimate."""
        per = _JSBSIM_COST_PER_STEP if self.kind == "jsbsim" else _LINEAR_COST_PER_STEP
        twins = 2 if self.kind == "jsbsim" else 1
        return sum(per * twins * r.scenario.n_steps for r in self.runs)


@dataclass(frozen=True)
class CampaignPlan:
    """The expansion of a campaign: runs, tasks and the digest that guards ``--resume``."""

    spec: CampaignSpec
    runs: tuple[PlannedRun, ...]
    tasks: tuple[Task, ...]
    digest: str
    expansion: Mapping[str, Any]

    def run_ids(self) -> list[str]:
        """Run ids in plan order."""
        return [r.run_id for r in self.runs]



# ---------------------------------------------------------------------------------------------
# expansion
# ---------------------------------------------------------------------------------------------
def _sha(obj: Any) -> str:
    return hashlib.sha256(canonical(obj).encode()).hexdigest()


def _derive_seeds(master_seed: int, identity: str) -> tuple[int, np.random.Generator]:
    """The run's simulation seed and its Monte Carlo generator, from the master seed.

    The spawn key is the SHA-256 of the run's identity (its grid point, case and replicate), so a
    run keeps its seed when other runs are added to the campaign; SeedSequence is specified bit
    for bit, hence the same seeds on every machine.
    """
    h = hashlib.sha256(identity.encode()).digest()
    key = tuple(int.from_bytes(h[i:i + 4], "little") for i in range(0, 16, 4))
    sim, draws = np.random.SeedSequence(master_seed, spawn_key=key).spawn(2)
    # 31 bits: JSBSim takes the seed as a property (a double), and seed+1 must stay exact
    seed = int(sim.generate_state(1, np.uint32)[0]) >> 1
    return seed, np.random.default_rng(draws)


def _batch_key(scenario: Scenario) -> str:
    raw = json.loads(canonical(scenario.raw))
    raw["simulation"]["seed"] = 0
    raw["faults"] = []
    raw.pop("name", None)
    raw.pop("description", None)
    return _sha(raw)[:16]


def _thresholds_digest(scenario: Scenario) -> str:
    """Digest of the scenario's thresholds file contents ("" without one), for the plan digest."""
    p = scenario.thresholds_path()
    if p is None:
        return ""
    try:
        return hashlib.sha256(p.read_bytes()).hexdigest()[:16]
    except OSError:
        return "missing"


def _short(overrides: Mapping[str, Any], limit: int = 160) -> str:
    text = ", ".join(f"{k}={json.dumps(v, default=str)}" for k, v in overrides.items()
                     if k != "simulation.seed")
    return text if len(text) <= limit else text[:limit - 3] + "..."


def count_runs(spec: CampaignSpec) -> int:
    """The number of runs :func:`plan_campaign` would make (twins counted as if every run were a
    JSBSim run: an upper bound), without making them."""
    points = int(np.prod([len(v) for _, v in spec.sweep])) if spec.sweep else 1
    per_point = 0 if spec.faults else spec.runs_per_point
    for case in spec.faults:
        tables = 1 if case.fault is None else int(np.prod(
            [len(v) if isinstance(v, list) else 1 for v in case.fault.values()]))
        per_point += tables * (spec.runs_per_point if case.runs is None else case.runs)
    return points * per_point * (2 if spec.twins else 1)


def task_bytes(task: Task) -> int:
    """Estimated memory of flying ``task`` in a worker [bytes] (:mod:`ftfc.experiment.limits`):
    a JSBSim run records its time series and its twin's; a linear chunk flies without a record."""
    sc = task.runs[0].scenario
    if task.kind == "jsbsim":
        return run_bytes(sc.n_steps, scenario_record_width(sc.raw), 2)
    return 2 * len(task.runs) * sc.n_steps * CHUNK_BYTES_PER_RUN_STEP


def check_plan_memory(plan: CampaignPlan, workers: int) -> None:
    """Refuse a plan whose flying could not fit in memory (the plan, and each worker with its
    largest task); one line with the estimate and the limit."""
    largest = max(task_bytes(t) for t in plan.tasks)
    check_fits(campaign_bytes(len(plan.runs), workers, largest), plan.spec.origin,
               f"flying {len(plan.runs)} runs on {workers} worker(s) (largest task "
               f"{human_bytes(largest)})", "fly fewer or shorter runs, a smaller "
               "campaign.chunk_size, or fewer --workers")


def plan_campaign(spec: CampaignSpec) -> CampaignPlan:
    """Expand a campaign into its runs and tasks.

    Order: grid points (the ``[sweep]`` axes in file order, last axis fastest), then fault cases
    (each case's own grid), then Monte Carlo replicates; linear twins of JSBSim runs last.

    Raises
    ------
    ScenarioError
        A run's scenario is invalid (e.g. a swept value out of range); the message names the
        campaign file, the run and its overrides, and the scenario's own message names the key.
    """
    origin = spec.origin
    n = count_runs(spec)
    if n > MAX_RUNS:
        raise _fail(origin, "expansion", f"{n} runs (counting linear twins) are more than the "
                    f"{MAX_RUNS} one campaign may plan; reduce runs_per_point, a case's runs or "
                    "the sweep, or split the campaign")
    check_fits(n * PLANNED_RUN_BYTES, origin, f"the plan of {n} runs",
               "reduce runs_per_point, a case's runs or the sweep")
    axes = [vals for _, vals in spec.sweep]
    keys = [k for k, _ in spec.sweep]
    cases = spec.faults or (None,)
    base_faults = copy.deepcopy(_strip(spec.base.raw)["faults"])
    # identity (unique per run), replicate, overrides, seed identity (without the design axis:
    # the same runs flown with each design share seeds and draws)
    entries: list[tuple[str, int, dict[str, Any], str, bool]] = []
    for point in itertools.product(*axes):
        fixed: dict[str, Any] = dict(spec.set)
        design_keys: set[str] = set()
        for key, value in zip(keys, point):
            if key in (GROUP, DESIGNS):
                fixed.update(copy.deepcopy(value))
                if key == DESIGNS:
                    design_keys |= set(value)
            elif isinstance(value, dict) and key not in TABLE_LISTS:
                fixed.update({f"{key}.{sub}": v for sub, v in value.items()})
            else:
                fixed[key] = value
        engines = fixed.pop("faults", [])  # a group's engine failures, beside each case
        for case in cases:
            fault_tables = [base_faults] if case is None else \
                [[] if f is None else [f] for f in case.expand()]
            n_runs = spec.runs_per_point if case is None or case.runs is None else case.runs
            for faults in fault_tables:
                for rep in range(n_runs):
                    ov = dict(fixed)
                    # the case's fault first: faults.0 is the banks' fault [monte_carlo] draws
                    ov["faults"] = copy.deepcopy(faults) + copy.deepcopy(engines)
                    same = {k: v for k, v in ov.items() if k not in design_keys}
                    seed_identity = canonical([same, rep]) if design_keys else canonical([ov, rep])
                    ov.update(copy.deepcopy(dict(spec.overrides)))  # not in the seeds
                    entries.append((canonical([ov, rep]), rep, ov, seed_identity, bool(faults)))

    runs: list[PlannedRun] = []
    seen: dict[str, int] = {}
    for identity, rep, ov, seed_identity, faulty in entries:
        if identity in seen:
            raise _fail(origin, "expansion", f"two runs have the same configuration ({_short(ov)}, "
                        f"replicate {rep}); remove the repeated sweep value or fault case")
        seen[identity] = len(runs)
        seed, rng = _derive_seeds(spec.master_seed, seed_identity)
        for d in spec.monte_carlo:
            value = d.draw(rng)  # drawn for every run, so each run's stream is used the same way
            if faulty or not d.key.startswith("faults."):
                ov[d.key] = value
        ov["simulation.seed"] = seed
        index = len(runs)
        run_id = f"r{index:05d}-{hashlib.sha256(identity.encode()).hexdigest()[:8]}"
        runs.append(_planned(spec, index, run_id, seed, rep, ov, ""))
    if spec.twins:
        for r in list(runs):
            if r.mode != "jsbsim" or any(f.target == "engine" for f in r.scenario.faults):
                continue  # (the linear model has no engines: an engine-out run has no twin)
            ov = dict(r.overrides)
            # Scenario.in_mode("linear"): the B747 linearised at the same trim (model.source
            # stays "jsbsim"), same sample time, seed and fault
            ov["mode"] = "linear"
            ov["simulation.dt_s"] = r.scenario.dt_s  # the twin keeps the JSBSim sample time
            index = len(runs)
            run_id = f"r{index:05d}-{hashlib.sha256((r.run_id + ':twin').encode()).hexdigest()[:8]}"
            runs.append(_planned(spec, index, run_id, r.seed, r.replicate, ov, r.run_id))
    if not runs:
        raise _fail(origin, "expansion", "the campaign has no runs")

    checked: set[str] = set()
    for r in runs:  # every thresholds file there before anything flies (once per design)
        if r.batch_key not in checked:
            check_flyable(r.scenario, f"{origin}: run {r.run_id}")
            checked.add(r.batch_key)
    tasks = _cut_tasks(spec, runs)
    thr = sorted({_thresholds_digest(r.scenario) for r in runs})
    digest = _sha({"format": CAMPAIGN_FORMAT, "version": __version__, "chunk": spec.chunk_size,
                   "runs": [(r.run_id, r.seed, r.scenario.digest(), r.twin_of) for r in runs],
                   "tasks": [[x.run_id for x in t.runs] for t in tasks], "thresholds": thr})[:16]
    modes: dict[str, int] = {}
    for r in runs:
        modes[r.mode] = modes.get(r.mode, 0) + 1
    expansion = {
        "sweep": {k: list(v) for k, v in spec.sweep},
        "set": dict(spec.set),
        "overrides": dict(spec.overrides),
        "fault_cases": [c.label for c in spec.faults] or ["(base scenario's faults)"],
        "monte_carlo": {d.key: {d.kind: list(d.params)} for d in spec.monte_carlo},
        "runs_per_point": spec.runs_per_point,
        "grid_points": int(np.prod([len(a) for a in axes])) if axes else 1,
        "runs": len(runs),
        "runs_by_mode": modes,
        "fault_free_runs": sum(1 for r in runs if not r.scenario.faults),
        "twins": sum(1 for r in runs if r.twin_of),
        "tasks": len(tasks),
        "chunk_size": spec.chunk_size,
    }
    return CampaignPlan(spec, tuple(runs), tuple(tasks), digest, expansion)


def _strip(raw: Mapping[str, Any]) -> dict[str, Any]:
    """A scenario's ``raw`` without absent (None) optional keys, as a file would give it."""
    return strip_absent(json.loads(canonical(raw)))


def _planned(spec: CampaignSpec, index: int, run_id: str, seed: int, rep: int,
             ov: dict[str, Any], twin_of: str) -> PlannedRun:
    changes = dict(ov)
    # ``raw`` holds both iterations and duration_s: a run that sets one drops the other (None
    # removes a key), so they cannot disagree
    for key, other in (("simulation.duration_s", "simulation.iterations"),
                       ("simulation.iterations", "simulation.duration_s")):
        if key in changes and other not in changes:
            changes[other] = None
    try:
        sc = spec.base.with_overrides(changes)
    except ScenarioError as exc:
        raise _fail(spec.origin, f"run {run_id} ({_short(ov)})", str(exc)) from None
    return PlannedRun(index, run_id, seed, rep, ov, sc, twin_of, _batch_key(sc))


def _cut_tasks(spec: CampaignSpec, runs: Sequence[PlannedRun]) -> list[Task]:
    """JSBSim runs one per task; linear runs grouped by batch key (in order of first appearance)
    and cut into chunks of ``chunk_size``: a function of the plan only."""
    tasks: list[Task] = []
    groups: OrderedDict[str, list[PlannedRun]] = OrderedDict()
    for r in runs:
        if r.mode == "jsbsim":
            tasks.append(Task(f"t{len(tasks):05d}", "jsbsim", (r,), spec.name))
        else:
            groups.setdefault(r.batch_key, []).append(r)
    for members in groups.values():
        for i in range(0, len(members), spec.chunk_size):
            tasks.append(Task(f"t{len(tasks):05d}", "linear",
                              tuple(members[i:i + spec.chunk_size]), spec.name))
    return tasks

