"""Fault campaigns: many seeded runs of one scenario, swept and drawn, flown into one folder.

The data flow, each step its own module:

1. :mod:`ftfc.experiment.campaign_file`: :func:`load_campaign` reads and validates the file into
   a :class:`~ftfc.experiment.campaign_file.CampaignSpec`;
2. :mod:`ftfc.experiment.plan`: :func:`plan_campaign` expands it into runs (seeds from the
   master seed) and tasks (linear chunks, single JSBSim runs);
3. :mod:`ftfc.experiment.execute`: the tasks are flown in this process, in local processes or on
   a Dask cluster, each run becoming a row (:mod:`ftfc.experiment.rows`);
4. this module: :func:`run_campaign` owns the campaign folder. It appends every row to
   ``runs.jsonl`` as it comes (:mod:`ftfc.experiment.rowlog`), shows the progress
   (:mod:`ftfc.experiment.progress`), and finally writes ``runs.csv`` and the aggregates of
   :mod:`ftfc.analysis.aggregates`. ``resume=True`` reads the JSON lines back (a line cut by a
   kill is dropped) and flies only the tasks that still miss a run, writing only the missing
   rows.

:func:`ftfc.experiment.calibrate.calibrate` is the same machinery on N fault-free runs of one
scenario. A run that raises or diverges is a row with status ``"error"`` or ``"diverged"`` and its
reason; the campaign goes on.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import pandas as pd

from ftfc import __version__
from ftfc.analysis.aggregates import aggregate, write_aggregates
from ftfc.core.errors import CampaignError
from ftfc.experiment.cache import fingerprint_parts
from ftfc.experiment.campaign_file import CampaignSpec, canonical, load_campaign
from ftfc.experiment.execute import MAX_WORKER_DEATHS, check_scheduler_address, default_workers, execute
from ftfc.experiment.outputs import check_folder
from ftfc.experiment.plan import CAMPAIGN_FORMAT, CampaignPlan, Task, check_plan_memory, plan_campaign
from ftfc.experiment.progress import ProgressBar
from ftfc.experiment.records import campaign_designs
from ftfc.experiment.rowlog import RowLog, read_rows
from ftfc.experiment.rows import counts, runs_table, twin_table

__all__ = [
    "run_campaign",
    "CampaignResult",
    # the steps before, importable from here too (ftfc.report reads campaign folders with them)
    "load_campaign",
    "plan_campaign",
    "read_rows",
    "runs_table",
    "twin_table",
    "CAMPAIGN_FORMAT",
]


@dataclass(frozen=True)
class CampaignResult:
    """What :func:`run_campaign` produced.

    Attributes
    ----------
    folder : Path
    table : pandas.DataFrame
        The per-run table (also ``runs.csv``), in plan order.
    aggregates : mapping of str to DataFrame
        :func:`ftfc.analysis.aggregates.aggregate` of the table.
    wall_time_s : float
        Wall time of this invocation [s].
    flown : int
        Runs flown by this invocation (fewer than the table after a resume).
    """

    folder: Path
    table: pd.DataFrame
    aggregates: Mapping[str, pd.DataFrame]
    wall_time_s: float
    flown: int



# ---------------------------------------------------------------------------------------------
# the campaign folder
# ---------------------------------------------------------------------------------------------
def run_campaign(campaign: str | Path | CampaignSpec, output: str | Path, *,
                 workers: int | None = None, scheduler: str | None = None, resume: bool = False,
                 progress: bool = True, stream: TextIO | None = None) -> CampaignResult:
    """Fly a campaign into a folder, run by run; or finish one that was interrupted.

    Parameters
    ----------
    campaign : str, Path or CampaignSpec
        The campaign file (or a parsed one).
    output : str or Path
        The campaign folder: ``campaign.toml`` (copy), ``base_scenario.toml`` (copy),
        ``plan.csv``, ``runs.jsonl`` (rows as they come), ``runs.csv`` (the final table, plan
        order), ``aggregates/`` (CSV + ``aggregates.json``) and ``campaign.json``.
    workers : int, optional
        Local processes; default the number of cores; 1 flies in this process.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); then ``workers`` is unused.
    resume : bool
        Finish the campaign already in ``output``: fly only the runs missing from its
        ``runs.jsonl``.
    progress : bool
        Show the progress bar on ``stream`` (default stderr).

    Raises
    ------
    ScenarioError
        The campaign file is invalid.
    OutputError
        ``output`` is a file, under a file, not writable or under ``/proc``.
    CampaignError
        ``output`` already holds another campaign's results (or any results, without
        ``resume``), another campaign is flying into it (the folder lock), there is nothing to
        resume, what the results depend on changed since the campaign started (``resume``),
        the plan could not fit in memory, or the executor failed. A worker process that dies
        is not an error: see :data:`ftfc.experiment.execute.MAX_WORKER_DEATHS`.
    """
    t0 = time.monotonic()
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise CampaignError(f"--workers {workers!r}: give a whole number >= 1")
    if scheduler is not None:
        check_scheduler_address(scheduler)
    spec = campaign if isinstance(campaign, CampaignSpec) else load_campaign(campaign)
    plan = plan_campaign(spec)
    n_workers = workers or default_workers()
    check_plan_memory(plan, 1 if scheduler else n_workers)
    out = check_folder(output, "-o")
    with _FolderLock(out):
        return _run_in_folder(spec, plan, out, n_workers, scheduler, resume, progress, stream, t0)


def _run_in_folder(spec: CampaignSpec, plan: CampaignPlan, out: Path, n_workers: int,
                   scheduler: str | None, resume: bool, progress: bool, stream: TextIO | None,
                   t0: float) -> CampaignResult:
    meta_path = out / "campaign.json"
    log_path = out / "runs.jsonl"
    done: dict[str, dict] = {}
    meta: dict[str, Any]
    if resume:
        if not meta_path.exists():
            raise CampaignError(f"{out}: nothing to resume (no campaign.json); start the campaign "
                                "without --resume")
        meta = _read_meta(meta_path)
        if meta.get("digest") != plan.digest:
            raise CampaignError(
                f"{out} holds campaign {meta.get('name')!r} with digest {meta.get('digest')}, but "
                f"{spec.origin} now expands to digest {plan.digest} (the campaign, base scenario, "
                "thresholds, --set or ftfc version changed); resume with the original files and the same --set, or use a new -o folder")
        _check_fingerprint(out, meta)
        known = set(plan.run_ids())
        for row in read_rows(log_path, repair=True):
            rid = row.get("run_id") if isinstance(row, dict) else None
            if rid not in known:
                raise CampaignError(f"{log_path}: row of run {rid!r}, which is not in this "
                                    "campaign's plan; use a new -o folder")
            done.setdefault(rid, row)  # a run is never counted twice
    else:
        if log_path.exists() and log_path.stat().st_size > 0 or meta_path.exists():
            raise CampaignError(f"{out} already holds campaign results; pass --resume to finish "
                                "them, or choose another -o folder")
        _write_inputs(spec, plan, out)
        meta = {"format": CAMPAIGN_FORMAT, "name": spec.name, "description": spec.description,
                "campaign_file": str(spec.origin), "base_scenario": spec.base.path,
                "master_seed": spec.master_seed, "digest": plan.digest,
                "files_digest": spec.text_digest, "ftfc_version": __version__,
                "fingerprint": fingerprint_parts(),
                "expansion": dict(plan.expansion), "status": "running", "sessions": [],
                "wall_time_s": 0.0}
        _write_meta(meta_path, meta)

    todo = [t for t in plan.tasks if any(r.run_id not in done for r in t.runs)]
    missing = {r.run_id for t in todo for r in t.runs if r.run_id not in done}
    bar = ProgressBar(len(plan.runs), sum(t.cost for t in todo), stream, progress, len(done))
    log = RowLog(log_path)
    session = {"started": _now(), "pid": os.getpid(),
               "executor": f"dask {scheduler}" if scheduler else f"{n_workers} local process(es)",
               "resumed": resume, "runs_on_disk": len(done), "runs_flown": None,
               "wall_time_s": None, "max_worker_deaths": MAX_WORKER_DEATHS, "worker_deaths": []}
    # on disk before flying: a session that is killed stays on record (runs_flown null)
    meta["sessions"] = list(meta.get("sessions", [])) + [session]
    _write_meta(meta_path, meta)
    flown = 0

    def on_rows(task: Task, rows: list[dict]) -> None:
        nonlocal flown
        rows = campaign_designs(out, task.runs[0].scenario, rows)  # designs/<id>.json, row design_id
        new = [row for row in rows if row["run_id"] in missing and row["run_id"] not in done]
        for row in new:
            log.write(row)
            done[row["run_id"]] = row
        flown += len(new)
        bar.update(len(new), sum(1 for r in new if r["status"] != "ok"), task.cost)

    def on_event(event: dict) -> None:
        # a dead worker is on record at once, in this session
        session["worker_deaths"].append(event)
        _write_meta(meta_path, meta)

    try:
        execute(todo, on_rows, n_workers, scheduler, f"ftfc-{plan.digest[:8]}", on_event)
    finally:
        log.close()
        session["runs_flown"] = flown
        session["wall_time_s"] = round(time.monotonic() - t0, 3)
        meta["wall_time_s"] = round(sum(x["wall_time_s"] or 0.0 for x in meta["sessions"]), 3)
        _write_meta(meta_path, meta)

    table = runs_table(done[rid] for rid in plan.run_ids() if rid in done)
    if len(table) != len(plan.runs):  # defensive: every task hands back all its rows
        raise CampaignError(f"{out}: {len(plan.runs) - len(table)} runs have no row; run with --resume")
    table.to_csv(out / "runs.csv", index=False)
    aggs = aggregate(table, not_swept=[d.key for d in spec.monte_carlo])
    write_aggregates(aggs, out / "aggregates")
    if spec.twins:
        twin_table(table).to_csv(out / "twins.csv", index=False)
    wall = time.monotonic() - t0
    meta.update(status="complete", finished=_now(), counts=counts(table))
    session["wall_time_s"] = round(wall, 3)
    meta["wall_time_s"] = round(sum(x["wall_time_s"] or 0.0 for x in meta["sessions"]), 3)
    _write_meta(meta_path, meta)
    return CampaignResult(out, table, aggs, wall, flown)


class _FolderLock:
    """One writer per campaign folder: an exclusive ``flock`` on ``<folder>/campaign.lock``,
    held while the campaign flies. The kernel drops it when the process ends, however it ends,
    so a killed campaign leaves no stale lock and ``--resume`` can take it.

    A ``flock`` belongs to the open file, which a forked worker shares
    (:func:`ftfc.experiment.execute.worker_start_method`): the lock would outlive a killed
    campaign for as long as a worker of it lived (up to half a second, or for ever if the
    worker hung). So a forked child points its copy of the descriptor at ``/dev/null`` as it
    starts (:func:`_release_in_child`), and only the campaign's own process holds the lock."""

    #: descriptors of the locks this process holds
    held: set[int] = set()

    def __init__(self, folder: Path) -> None:
        self.path = folder / LOCK_NAME
        self.fh: Any = None

    def __enter__(self) -> _FolderLock:
        import fcntl

        self.fh = open(self.path, "a+", encoding="utf-8")
        try:
            fcntl.flock(self.fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.fh.seek(0)
            holder = " ".join(self.fh.read().split()) or "another process"
            self.fh.close()
            raise CampaignError(f"{self.path.parent} is in use by another ftfc campaign ({holder}); "
                                "wait for it to end (or stop it), then --resume; or use another "
                                "-o folder") from None
        self.fh.seek(0)
        self.fh.truncate()
        self.fh.write(f"pid {os.getpid()} since {_now()}\n")
        self.fh.flush()
        _FolderLock.held.add(self.fh.fileno())
        return self

    def __exit__(self, *exc: Any) -> None:
        import fcntl

        _FolderLock.held.discard(self.fh.fileno())
        fcntl.flock(self.fh.fileno(), fcntl.LOCK_UN)
        self.fh.close()


def _release_in_child() -> None:
    """In a forked child: let go of the parent's folder locks (see :class:`_FolderLock`)."""
    if not _FolderLock.held:
        return
    null = os.open(os.devnull, os.O_RDWR)
    for fd in _FolderLock.held:
        os.dup2(null, fd)
    os.close(null)
    _FolderLock.held.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_release_in_child)


#: The lock file of a campaign folder (see :class:`_FolderLock`).
LOCK_NAME = "campaign.lock"


def _check_fingerprint(out: Path, meta: Mapping[str, Any]) -> None:
    """Refuse to resume when anything a run's result depends on besides the campaign's files
    changed since the campaign started: the ftfc package source, the aircraft files, the
    libraries (the design cache's fingerprint, :func:`ftfc.experiment.cache.fingerprint_parts`)."""
    then = meta.get("fingerprint")
    if not isinstance(then, dict):
        raise CampaignError(f"{out}/campaign.json records no fingerprint of the code, aircraft "
                            "files and libraries (written by an older ftfc), so a resume could mix "
                            "results of different code; start again in a new -o folder")
    now = fingerprint_parts()
    changed = [k for k in ("package_source", "aircraft_files", "libraries") if then.get(k) != now[k]]
    if changed:
        what = {"package_source": "the ftfc source", "aircraft_files": "the aircraft files "
                "(aircraft/*.toml)", "libraries": "the library versions"}
        detail = ""
        if "libraries" in changed:
            diff = [f"{k} {then['libraries'].get(k)} -> {v}" for k, v in now["libraries"].items()
                    if isinstance(then.get("libraries"), dict) and then["libraries"].get(k) != v]
            detail = f" ({', '.join(diff)})" if diff else ""
        raise CampaignError(f"{out}: {' and '.join(what[k] for k in changed)}{detail} changed since "
                            "the campaign started; its rows so far would mix with rows of the "
                            "changed setup: restore it to resume, or start again in a new -o folder")


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def _read_meta(path: Path) -> dict:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise CampaignError(f"{path}: cannot be read ({exc}); the folder is not a campaign's") from None
    if not isinstance(meta, dict) or meta.get("format") != CAMPAIGN_FORMAT:
        raise CampaignError(f"{path}: format is not {CAMPAIGN_FORMAT!r}; the folder is not a campaign's")
    return meta


def _write_meta(path: Path, meta: Mapping[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(meta, indent=1, default=str) + "\n", encoding="utf-8")
    os.replace(tmp, path)  # atomic: a kill leaves the old or the new file, never half of one


def _write_inputs(spec: CampaignSpec, plan: CampaignPlan, out: Path) -> None:
    origin = Path(spec.origin)
    if origin.is_file():
        shutil.copyfile(origin, out / "campaign.toml")
    # the base as flown (its own base chain merged, defaults filled in)
    (out / "base_scenario.json").write_text(json.dumps(spec.base.raw, indent=1, default=str) + "\n",
                                            encoding="utf-8")
    pd.DataFrame({
        "run_id": [r.run_id for r in plan.runs], "index": [r.index for r in plan.runs],
        "seed": [r.seed for r in plan.runs], "mode": [r.mode for r in plan.runs],
        "twin_of": [r.twin_of for r in plan.runs],
        "task": [_task_of(plan)[r.run_id] for r in plan.runs],
        "scenario_hash": [r.scenario.digest() for r in plan.runs],
        "overrides": [canonical(r.overrides) for r in plan.runs],
    }).to_csv(out / "plan.csv", index=False)


def _task_of(plan: CampaignPlan) -> dict[str, str]:
    return {r.run_id: t.task_id for t in plan.tasks for r in t.runs}
