"""Flying a campaign's tasks: in this process, in local worker processes or on a Dask cluster.

:func:`fly_task` flies one :class:`~ftfc.experiment.plan.Task` and returns one row per run
(:func:`ftfc.experiment.rows.make_row`); it never raises for a run's failure (the run becomes a
row with status ``"error"`` and its reason). :func:`task_design` is where the campaign's parent
process makes each flight condition's design, once, and hands it to the workers.
:func:`execute` flies a list of tasks and hands every task's rows to a callback as soon as they
are back; the callers are :func:`ftfc.experiment.campaign.run_campaign` (which writes them to the
row log) and :func:`ftfc.experiment.calibrate.calibrate`.
"""

from __future__ import annotations

import os
import re
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ftfc.core.blas import one_blas_thread
from ftfc.core.errors import CampaignError
from ftfc.experiment.kernels import kernels_for, prepare_kernels
from ftfc.experiment.plan import PlannedRun, Task
from ftfc.experiment.rows import make_row

__all__ = ["fly_task", "task_design", "execute", "default_workers", "check_scheduler_address",
           "OnRows", "MAX_WORKER_DEATHS", "worker_start_method",
           "worker_init", "exit_with_parent"]


# ---------------------------------------------------------------------------------------------
# flying a task (runs in the worker)
# ---------------------------------------------------------------------------------------------
def _design(run: PlannedRun) -> Any:
    """The run's closed-loop design, built once per design and process
    (:func:`ftfc.experiment.build.cached_design`)."""
    from ftfc.experiment.build import cached_design

    return cached_design(run.scenario)[0]


def _reason(exc: BaseException) -> str:
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= 500 else text[:497] + "..."


def _fly_linear(runs: Sequence[PlannedRun]) -> list[dict]:
    """Summaries of linear runs sharing a batch key: one vectorised batch, each faulty run with
    its same-seed fault-free twin (for the tracking ratio), on the process's cached design."""
    from ftfc.experiment.runner import run_linear_batch

    return run_linear_batch([r.scenario for r in runs], _design(runs[0]), twins=True)


_FAILED_DESIGNS: set[str] = set()


def task_design(task: Task) -> tuple[str, Any] | None:
    """The design ``task`` flies, made here so a worker process need not: ``(key, design)``
    of :func:`ftfc.experiment.build.cached_design` for :func:`fly_task`, or None if it cannot be made
    (the worker then tries and records the failure as the runs' rows)."""
    from ftfc.experiment.build import cached_design, design_key

    run = task.runs[0]
    from ftfc.experiment.schedule import build_schedule, schedule_axes

    if schedule_axes(run.scenario) is not None:
        # a scheduled design: its nodes are made here once (into the design cache, where the
        # worker finds them); the grid itself is built by the worker
        key = "schedule:" + design_key(run.scenario)
        if key not in _FAILED_DESIGNS:
            try:
                build_schedule(run.scenario)
            except Exception:  # noqa: BLE001 - the worker records it
                pass
            _FAILED_DESIGNS.add(key)  # made (or failed) once: not again per task
        return None
    key = design_key(run.scenario)
    if key in _FAILED_DESIGNS:  # tried once already: do not trim a bad condition per task
        return None
    try:
        return key, cached_design(run.scenario)
    except Exception:  # noqa: BLE001 - the worker records it
        _FAILED_DESIGNS.add(key)
        return None


def fly_task(task: Task, design: tuple[str, Any] | None = None) -> list[dict]:
    """Fly one task and return one row per run, in the task's order.

    ``design``: the task's design as :func:`task_design` gives it (made by the parent process),
    or None to make it here.

    Never raises for a run's failure: a run that raises is a row with status ``"error"`` and the
    exception as reason. If the design of a linear chunk fails, every run of it is such a row; if
    its simulation fails, every run is flown alone to find the culprit (still a function of the
    task only, so the table does not depend on the executor).
    """
    # Divergence is detected and recorded by the loops; numpy's overflow warnings on the way
    # there would only flood the terminal.
    if design is not None:
        from ftfc.experiment.build import remember_design

        remember_design(*design)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        if task.kind == "jsbsim":
            return [_fly_jsbsim(r, task.campaign) for r in task.runs]
        try:
            _design(task.runs[0])
        except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
            return [make_row(r, task.campaign, None, _reason(exc)) for r in task.runs]
        try:
            summaries = _fly_linear(task.runs)
            return [make_row(r, task.campaign, s) for r, s in zip(task.runs, summaries)]
        except Exception as exc:  # noqa: BLE001
            if len(task.runs) == 1:
                return [make_row(task.runs[0], task.campaign, None, _reason(exc))]
        rows = []
        for r in task.runs:
            try:
                rows.append(make_row(r, task.campaign, _fly_linear([r])[0]))
            except Exception as exc:  # noqa: BLE001
                rows.append(make_row(r, task.campaign, None, _reason(exc)))
        return rows


def _fly_jsbsim(run: PlannedRun, campaign: str) -> dict:
    from ftfc.experiment.runner import run_scenario

    try:
        return make_row(run, campaign, run_scenario(run.scenario, twin=True, frames=False).summary)
    except Exception as exc:  # noqa: BLE001 - recorded, the campaign goes on
        return make_row(run, campaign, None, _reason(exc))


# ---------------------------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------------------------
#: ``on_rows(task, rows)``: called in the parent with a task's rows as soon as they are back;
#: every row carries ``attempts``, the times its task was flown (1 unless a worker died).
OnRows = Callable[[Task, list[dict]], None]
#: ``on_event(event)``: called in the parent when a worker process dies (a dict saying when,
#: which tasks were in flight, and what became of them), for the campaign's record.
OnEvent = Callable[[dict], None]

#: A task whose worker process dies is flown again on its own (one worker, nothing else in
#: flight, so the culprit is known); if its worker dies this many times flying it alone, its
#: runs become rows with status "error" and the campaign goes on. (A worker can die of the
#: task, e.g. a crash inside JSBSim or memory, or of something else, e.g. a kill from outside:
#: the second kind flies fine on the next try.)
MAX_WORKER_DEATHS = 3


def _stamped(rows: list[dict], attempts: int) -> list[dict]:
    for row in rows:
        row["attempts"] = attempts
    return rows


def _died_rows(task: Task, deaths: int, attempts: int, how: str) -> list[dict]:
    reason = (f"the worker process died {how} {deaths} time(s) flying this task (a crash inside "
              "JSBSim, out of memory, or killed); not flown again")
    return _stamped([make_row(r, task.campaign, None, reason) for r in task.runs], attempts)


def execute(tasks: Sequence[Task], on_rows: OnRows, workers: int, scheduler: str | None,
            key_prefix: str = "ftfc", on_event: OnEvent | None = None) -> None:
    """Fly ``tasks`` and hand every task's rows to ``on_rows`` as soon as they are back.

    In this process (``workers`` 1), in local processes (``workers`` > 1; a dead worker is
    handled as :data:`MAX_WORKER_DEATHS` says) or on the Dask scheduler at ``scheduler``.
    """
    # longest first: a JSBSim run started last would leave the other workers idle at the end
    order = sorted(tasks, key=lambda t: (t.kind != "jsbsim", t.task_id))
    event = on_event or (lambda e: None)
    if not scheduler:  # compiled in a child whose memory is returned (ftfc.experiment.kernels)
        prepare_kernels(kernels_for(t.kind for t in order), concurrent=workers > 1)
    if scheduler:
        _execute_dask(order, on_rows, scheduler, key_prefix, event)
    elif workers <= 1 or len(order) <= 1:
        for t in order:
            on_rows(t, _stamped(fly_task(t, task_design(t)), 1))
    else:
        _execute_processes(order, on_rows, workers, event)


def worker_start_method() -> str:
    """How :func:`execute` starts its local workers: ``"fork"`` where that is safe, else
    ``"spawn"``.

    A spawned worker starts a new interpreter and imports what flying needs (numpy, numba,
    JSBSim, ftfc: about 0.85 s, and 0.2 s to load the compiled step); with two workers on two
    cores, that second of start-up is serial time the one-worker campaign (flown in this
    process, which has imported it all already) does not pay. A forked worker inherits the
    imports: two workers ready in 0.30 s against 1.24-1.45 s spawned (measured 2026-12-22).

    Fork is used only on Linux, and only when this process runs no other Python thread (a
    thread holding a lock at the fork would leave that lock held in the child forever: a Dask
    client, or the manager thread of a pool not yet shut down, mean spawn) and has not started
    numba's parallel thread pool (GNU OpenMP's pool does not survive a fork: a forked linear
    worker would hang in its first parallel batch). OpenBLAS's own threads stop before a fork
    and restart in the child (its ``pthread_atfork`` handlers). The rows do not depend on how
    the workers were started (a run is a function of its task; tested).
    """
    import threading

    if sys.platform != "linux" or threading.active_count() > 1:
        return "spawn"
    parallel = sys.modules.get("numba.np.ufunc.parallel")
    if parallel is not None and getattr(parallel, "_is_initialized", True):
        return "spawn"
    return "fork"


def _execute_processes(tasks: Sequence[Task], on_rows: OnRows, workers: int,
                       on_event: OnEvent) -> None:
    """Local worker processes, started as :func:`worker_start_method` says for each pool."""
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # One maths-library thread per worker: each worker is one core's worth of work, and idle
    # OpenBLAS pools spin (measured by the benchmark: 5 of 17.6 CPU-s of a JSBSim campaign).
    # Every worker's initializer sets its OpenBLAS libraries to one thread (worker_init: a
    # forked worker's were loaded in this process); a spawned one also inherits these
    # variables for the other libraries (a value the user set is kept).
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    pending = list(tasks)  # in submission order
    suspects: list[Task] = []  # in flight when a worker died: flown again alone
    attempts = {t.task_id: 0 for t in tasks}
    deaths = {t.task_id: 0 for t in tasks}
    while pending or suspects:
        # chosen for each pool: the manager thread of one just shut down may still run
        ctx = multiprocessing.get_context(worker_start_method())
        if suspects:
            _fly_alone(suspects, on_rows, on_event, ctx, attempts, deaths)
            continue
        n_workers = min(workers, len(pending))
        pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                                   initializer=worker_init, initargs=(os.getpid(),))
        # Start the workers first (they load the compiled step, and when spawned import what
        # flying needs, while this process designs), then hand each task its design, made
        # once here per design (memoised) rather than once per worker.
        futures = {}
        broken = False
        try:
            try:
                warm = [pool.submit(_warm_up) for _ in range(n_workers)]
                for t in pending:
                    futures[pool.submit(fly_task, t, task_design(t))] = t
                    attempts[t.task_id] += 1
            except BrokenProcessPool:  # a worker died while the tasks were handed out
                broken, warm = True, []
            wait(warm)
            not_done = set(futures)
            while not_done:
                done, not_done = wait(not_done, return_when=FIRST_COMPLETED)
                for fut in done:
                    try:
                        rows = fut.result()
                    except BrokenProcessPool:
                        broken = True
                        continue
                    t = futures[fut]
                    on_rows(t, _stamped(rows, attempts[t.task_id]))
                    pending.remove(t)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)
        if broken:
            # The executor starts tasks in submission order, so the tasks that were running
            # are among the first n_workers not done; the others had not started.
            suspects, pending = pending[:n_workers], pending[n_workers:]
            on_event({"time": _now(), "workers": n_workers, "alone": False,
                      "in_flight": [t.task_id for t in suspects],
                      "outcome": "flown again alone"})


def _fly_alone(suspects: list[Task], on_rows: OnRows, on_event: OnEvent, ctx: Any,
               attempts: dict[str, int], deaths: dict[str, int]) -> None:
    """Fly the first suspect on a worker of its own; a death there is the task's."""
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    t = suspects[0]
    pool = ProcessPoolExecutor(max_workers=1, mp_context=ctx, initializer=worker_init,
                               initargs=(os.getpid(),))
    attempts[t.task_id] += 1
    try:
        rows = pool.submit(fly_task, t, task_design(t)).result()
    except BrokenProcessPool:
        pool.shutdown(wait=False, cancel_futures=True)
        deaths[t.task_id] += 1
        final = deaths[t.task_id] >= MAX_WORKER_DEATHS
        on_event({"time": _now(), "workers": 1, "alone": True, "in_flight": [t.task_id],
                  "deaths_alone": deaths[t.task_id],
                  "outcome": "error rows" if final else "flown again alone"})
        if final:
            suspects.pop(0)
            on_rows(t, _died_rows(t, deaths[t.task_id], attempts[t.task_id], "alone"))
        return
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)
    suspects.pop(0)
    on_rows(t, _stamped(rows, attempts[t.task_id]))


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


def exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """End this worker when the process that started it is gone (part of :func:`worker_init`).

    A campaign killed outright (SIGKILL, out of memory) cannot shut its pool down, and its
    workers, blocked on the task queue that their siblings also hold open, never see the end
    of it: they lingered as orphans, 300 MB each, until killed by hand (measured: two workers of
    a killed ``ftfc campaign`` still alive 30 minutes later). A daemon thread checks every
    ``poll_s`` whether the worker has been re-parented and then exits at once (the rows of a
    run in flight would have nowhere to go: ``--resume`` flies it again).
    """
    import threading

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(3)

    threading.Thread(target=watch, name="ftfc-exit-with-parent", daemon=True).start()


def worker_init(parent_pid: int) -> None:
    """Every local worker's initializer: :func:`exit_with_parent`, and one maths-library thread
    (:func:`one_blas_thread`; a spawned worker has it from its environment already, a forked
    one inherits the parent's libraries as they were set up)."""
    exit_with_parent(parent_pid)
    one_blas_thread()


def _warm_up() -> None:
    """A new worker's first job, while the parent makes the designs: import what flying needs
    and load the compiled per-sample step."""
    from ftfc.experiment.runner import run_scenario  # noqa: F401
    from ftfc.loop import jsbsim as jsbsim_loop

    jsbsim_loop.warm_up()


def _execute_dask(tasks: Sequence[Task], on_rows: OnRows, address: str, key_prefix: str,
                  on_event: OnEvent) -> None:
    check_scheduler_address(address)
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise CampaignError(
            "--scheduler needs dask.distributed, which is not installed; install it with "
            "`pip install 'dask[distributed]'` or run without --scheduler (local processes)") from None
    try:
        client = Client(address, timeout="20s", set_as_default=False)
    except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError, ... all mean this
        raise CampaignError(f"cannot connect to the Dask scheduler at {address!r} ({_reason(exc)}); "
                            "check the address (e.g. tcp://host:8786) and that the scheduler "
                            "runs") from None
    try:
        import dask

        allowed = int(dask.config.get("distributed.scheduler.allowed-failures", 3))
        keys = [f"{key_prefix}-{t.task_id}" for t in tasks]
        futures = client.map(fly_task, list(tasks), key=keys, pure=False)
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        with client.as_current():  # as_completed looks up the current client
            for fut in as_completed(futures):
                t = by_key[fut.key]
                try:
                    rows = _stamped(fut.result(), 1)
                except Exception as exc:  # noqa: BLE001 - e.g. ftfc missing on a worker
                    if type(exc).__name__ == "KilledWorker":
                        # the scheduler retried it on other workers; each of them died
                        on_event({"time": _now(), "dask": True, "in_flight": [t.task_id],
                                  "deaths": allowed + 1, "outcome": "error rows"})
                        on_rows(t, _died_rows(t, allowed + 1, allowed + 1, "on Dask"))
                        continue
                    raise CampaignError(
                        f"a Dask worker failed task {t.task_id} ({_reason(exc)}); "
                        "the workers need ftfc installed, the same version as here, and the "
                        "scenario files at the same paths; fix that and run with --resume") from None
                on_rows(t, rows)
    finally:
        client.close()


_ADDRESS = re.compile(r"^(?:(?:tcp|tls|ws|wss|ucx)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):\d{1,5}$")


def check_scheduler_address(address: str) -> None:
    """Refuse a Dask scheduler address that cannot name a running scheduler, before anything
    connects: ``[tcp|tls|ws|wss|ucx://]host:port``. (``inproc://`` names a scheduler inside
    this process, which a campaign never has: connecting to one waits for its timeout.)

    Raises
    ------
    CampaignError
    """
    if not isinstance(address, str) or not _ADDRESS.match(address.strip()):
        raise CampaignError(f"--scheduler {address!r}: not the address of a Dask scheduler; give "
                            "host:port or tcp://host:port (e.g. tcp://10.0.0.5:8786)")
    port = int(address.rsplit(":", 1)[1])
    if not 0 < port < 65536:
        raise CampaignError(f"--scheduler {address!r}: port {port} is not 1..65535")


def default_workers() -> int:
    """The number of cores this process may use (the default of ``--workers``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)

