"""Campaign folders that cannot mix or lie: one writer per folder, a resume refused when what the
results depend on changed, and a worker that dies is retried a stated number of times and then
recorded as failed rows, never an endless campaign.

The worker deaths are real (SIGKILL of the worker process, in the middle of its task): the test
hands the process pool a wrapper of :func:`ftfc.experiment.execute.fly_task` that kills its own
process on one task, the way a crash inside JSBSim or the kernel's out-of-memory killer would.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ftfc.cli.main import main
from ftfc.core.errors import CampaignError
from ftfc.experiment import campaign as campaign_mod
from ftfc.experiment import execute
from ftfc.experiment.campaign import load_campaign, plan_campaign, read_rows, run_campaign
from campaign_texts import jsbsim_with_twins

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_sensor_fault.toml"

# 8 linear runs in 4 tasks of 2 (chunk_size 2): enough tasks that two workers overlap
SMALL = f"""
[campaign]
name = "small"
base = "{PAPER}"
master_seed = 11
runs_per_point = 2
chunk_size = 2

[set]
"simulation.iterations" = 300

[[faults]]
kind = "none"
runs = 4

[[faults]]
target = "sensor"
component = ["beta", "p"]
kind = "bias"
magnitude = 0.1
onset_s = 1.0
"""

VICTIM = "t00001"


def killer(task, design=None):
    """fly_task, except that the worker process kills itself on the victim task: always, or
    only the first time (then a marker file exists)."""
    if task.task_id == os.environ.get("FTFC_TEST_KILL_TASK"):
        marker = os.environ.get("FTFC_TEST_KILL_ONCE")
        if not marker or not Path(marker).exists():
            if marker:
                Path(marker).touch()
            os.kill(os.getpid(), signal.SIGKILL)
    return _FLY_TASK(task, design)


_FLY_TASK = execute.fly_task  # the real one, also in a forked worker (which inherits the patch)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    camp = d / "small.toml"
    camp.write_text(SMALL)
    serial = run_campaign(camp, d / "serial", workers=1, progress=False)
    return camp, serial


def _without(table, column="attempts"):
    return table.drop(columns=[column]).reset_index(drop=True)


def test_a_task_that_always_kills_its_worker_becomes_failed_rows(small, tmp_path, monkeypatch):
    camp, serial = small
    monkeypatch.setenv("FTFC_TEST_KILL_TASK", VICTIM)
    monkeypatch.delenv("FTFC_TEST_KILL_ONCE", raising=False)
    monkeypatch.setattr(execute, "fly_task", killer)
    res = run_campaign(camp, tmp_path / "out", workers=2, progress=False)
    plan = plan_campaign(load_campaign(camp))
    victim = {r.run_id for t in plan.tasks if t.task_id == VICTIM for r in t.runs}
    table = res.table.set_index("run_id")
    dead = table.loc[sorted(victim)]
    assert (dead["status"] == "error").all()
    assert dead["reason"].str.contains(f"died alone {execute.MAX_WORKER_DEATHS} time").all()
    # flown once with the others, then MAX_WORKER_DEATHS times alone
    assert (dead["attempts"] == 1 + execute.MAX_WORKER_DEATHS).all()
    # every other run is exactly the serial campaign's run
    others = res.table[~res.table["run_id"].isin(victim)]
    ref = serial.table[~serial.table["run_id"].isin(victim)]
    assert _without(others).equals(_without(ref))
    ids = [r["run_id"] for r in read_rows(res.folder / "runs.jsonl")]
    assert len(ids) == len(set(ids)) == len(plan.runs)
    meta = json.loads((res.folder / "campaign.json").read_text())
    deaths = meta["sessions"][-1]["worker_deaths"]
    assert [e["alone"] for e in deaths] == [False] + [True] * execute.MAX_WORKER_DEATHS
    assert deaths[-1]["outcome"] == "error rows" and deaths[-1]["in_flight"] == [VICTIM]
    assert VICTIM in deaths[0]["in_flight"]


def test_a_worker_killed_once_costs_one_more_attempt_and_nothing_else(small, tmp_path,
                                                                      monkeypatch):
    camp, serial = small
    monkeypatch.setenv("FTFC_TEST_KILL_TASK", VICTIM)
    monkeypatch.setenv("FTFC_TEST_KILL_ONCE", str(tmp_path / "killed-once"))
    monkeypatch.setattr(execute, "fly_task", killer)
    res = run_campaign(camp, tmp_path / "out", workers=2, progress=False)
    assert (res.table["status"] == "ok").all()
    assert _without(res.table).equals(_without(serial.table))
    assert (res.table["attempts"] >= 1).all() and (res.table["attempts"] == 2).any()
    assert (res.folder / "runs.csv").read_text().count("\n") == len(serial.table) + 1


# ------------------------------------------------------------------------------- one writer
# Long enough (44 runs of 60,000 iterations, one a task: seconds) that the checks below run
# while it flies, whatever the machine's speed (the kernels are compiled before it starts)
SLOW = SMALL.replace("runs_per_point = 2", "runs_per_point = 20").replace(
    '"simulation.iterations" = 300', '"simulation.iterations" = 60000').replace(
    "chunk_size = 2", "chunk_size = 1")


def _flying(tmp_path: Path, workers: int) -> tuple[Path, Path, subprocess.Popen]:
    """The SLOW campaign started by the ``ftfc`` command in a process of its own, once its
    first rows are written: (campaign file, output folder, process)."""
    camp = tmp_path / "slow.toml"
    camp.write_text(SLOW)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "ftfc.cli", "campaign", str(camp), "-o",
                             str(out), "--workers", str(workers), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not (out / "runs.jsonl").exists() or (out / "runs.jsonl").stat().st_size == 0:
        ended, late = proc.poll() is not None, time.monotonic() >= deadline
        if ended or late:
            proc.kill()
            proc.wait()
            assert not ended, "the campaign ended before the test could reach it"
            assert not late, "no rows after 60 s"
        time.sleep(0.05)
    return camp, out, proc


def test_one_writer_per_folder_and_resume_checks_the_code(tmp_path, monkeypatch, capsys):
    camp, out, proc = _flying(tmp_path, workers=1)
    try:
        # a second writer, a fresh start or a resume, is refused while the first one flies
        for resume in (False, True):
            with pytest.raises(CampaignError, match="in use by another ftfc campaign"):
                run_campaign(camp, out, workers=1, resume=resume, progress=False)
        assert main(["campaign", str(camp), "-o", str(out), "--resume", "--workers", "1"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "in use" in err[0] and f"pid {proc.pid}" in err[0]
    finally:
        proc.kill()
        proc.wait()
    before = read_rows(out / "runs.jsonl")
    # the kill released the lock; an edited aircraft file (or source, or library) refuses
    real = campaign_mod.fingerprint_parts()
    edited = dict(real, aircraft_files="0" * 24)
    monkeypatch.setattr(campaign_mod, "fingerprint_parts", lambda: edited)
    with pytest.raises(CampaignError, match="the aircraft files .* changed since the campaign started"):
        run_campaign(camp, out, workers=1, resume=True, progress=False)
    assert read_rows(out / "runs.jsonl") == before  # refused before anything was written
    monkeypatch.setattr(campaign_mod, "fingerprint_parts", lambda: real)
    res = run_campaign(camp, out, workers=1, resume=True, progress=False)
    assert len(res.table) == len(plan_campaign(load_campaign(camp)).runs)
    assert res.flown == len(res.table) - len(before)


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (Linux)."""
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat[stat.rindex(")") + 2:].split()[1]) == pid:
                out.append(int(d.name))
    return out


@pytest.mark.skipif(sys.platform != "linux", reason="workers are forked on Linux only")
def test_a_killed_campaign_leaves_no_lock_with_its_forked_workers(tmp_path):
    """A flock belongs to the open file, which forked workers share: the lock is free the
    moment the campaign's process dies, though its workers are still there (stopped here, so
    that they cannot exit meanwhile)."""
    import fcntl

    _, out, proc = _flying(tmp_path, workers=2)
    workers: list[int] = []
    try:
        workers = _children(proc.pid)
        assert len(workers) == 2
        for w in workers:
            os.kill(w, signal.SIGSTOP)
        proc.kill()
        proc.wait()
        assert all(Path(f"/proc/{w}").exists() for w in workers)
        with open(out / campaign_mod.LOCK_NAME, "a+") as fh:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)  # raises if still held
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
    finally:
        for w in workers:
            try:
                os.kill(w, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_scheduler_addresses_that_cannot_be_a_scheduler_are_refused_at_once(tmp_path, capsys):
    camp = tmp_path / "c.toml"
    camp.write_text(SMALL)
    for address in ("not a url", "inproc://x", "tcp://host", "tcp://host:99999"):
        t0 = time.monotonic()
        assert main(["campaign", str(camp), "-o", str(tmp_path / "o"), "--scheduler", address]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--scheduler" in err[0], err
        assert time.monotonic() - t0 < 10  # no 20 s connection timeout
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------- start method
# Each in a fresh interpreter: the test process itself runs threads (pytest-xdist's) and may
# have started numba's parallel pool, which is what the choice looks at.
START_METHOD = """
import sys, threading, numpy as np, numba
from ftfc.experiment.execute import worker_start_method
print(worker_start_method())
t = threading.Thread(target=threading.Event().wait, args=(2.0,), daemon=True)
t.start()
print(worker_start_method())
t.join()
print(worker_start_method())

@numba.njit(parallel=True)
def total(x):
    s = 0.0
    for i in numba.prange(x.size):
        s += x[i]
    return s

total(np.ones(100))
print(worker_start_method())
"""


@pytest.mark.skipif(sys.platform != "linux", reason="workers are forked on Linux only")
def test_workers_are_forked_only_where_no_thread_runs_and_numba_has_no_pool():
    out = subprocess.run([sys.executable, "-c", START_METHOD], capture_output=True, text=True,
                         check=True).stdout.split()
    # clean: fork; a thread running: spawn; the thread ended: fork; numba's pool started: spawn
    assert out == ["fork", "spawn", "fork", "spawn"]


FORK_VS_SPAWN = """
import sys
from pathlib import Path
from ftfc.experiment import execute
from ftfc.experiment.campaign import run_campaign

camp, out = Path(sys.argv[1]), Path(sys.argv[2])
for method in ("fork", "spawn"):
    execute.worker_start_method = lambda m=method: m
    res = run_campaign(camp, out / method, workers=2, progress=False)
    assert (res.table["status"] == "ok").all(), res.table["reason"].tolist()
"""



@pytest.mark.skipif(sys.platform != "linux", reason="workers are forked on Linux only")
def test_forked_and_spawned_workers_give_the_same_rows(small, tmp_path):
    """The same bytes from forked and spawned workers, for linear batches (numba's parallel
    loop in a forked worker) and JSBSim runs with their linear twins, and the same as flown in
    this process."""
    camp, serial = small
    both = tmp_path / "both.toml"
    both.write_text(jsbsim_with_twins("both", master_seed=5))
    for c, name in ((camp, "small"), (both, "both")):
        subprocess.run([sys.executable, "-c", FORK_VS_SPAWN, str(c), str(tmp_path / name)],
                       check=True, capture_output=True, text=True)
        fork = (tmp_path / name / "fork" / "runs.csv").read_bytes()
        assert fork == (tmp_path / name / "spawn" / "runs.csv").read_bytes()
    ref = serial.folder / "runs.csv"
    assert (tmp_path / "small" / "fork" / "runs.csv").read_bytes() == ref.read_bytes()
    assert b"jsbsim" in (tmp_path / "both" / "fork" / "runs.csv").read_bytes()


BLAS_THREADS = """
import json, multiprocessing, os, sys
from concurrent.futures import ProcessPoolExecutor
import numpy
from ftfc.core.blas import blas_threads
from ftfc.experiment import execute
if len(sys.argv) == 1:
    import scipy.linalg

if __name__ == "__main__" and len(sys.argv) > 1:  # the ftfc command, then scipy's library
    import numpy.linalg
    from ftfc.cli.main import main
    status = main(["run", sys.argv[1], "-o", sys.argv[1] + ".out"])  # no such file: status 2
    import scipy.linalg  # loaded after the command set the environment
    print(json.dumps([status, blas_threads()]))
elif __name__ == "__main__":
    ctx = multiprocessing.get_context(execute.worker_start_method())
    with ProcessPoolExecutor(1, mp_context=ctx, initializer=execute.worker_init,
                             initargs=(os.getpid(),)) as pool:
        print(json.dumps([ctx.get_start_method(), blas_threads(),
                          pool.submit(blas_threads).result()]))
"""


@pytest.mark.skipif(sys.platform != "linux", reason="the libraries are found in /proc")
def test_a_forked_worker_runs_one_maths_library_thread(tmp_path):
    """The parent's libraries loaded with two threads (no OPENBLAS_NUM_THREADS); the forked
    worker's are set to one by its initializer."""
    script = tmp_path / "blas.py"
    script.write_text(BLAS_THREADS)
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env["OPENBLAS_NUM_THREADS"] = "2"  # what the parent has on a 2-core machine, on any machine
    method, parent, worker = json.loads(subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, env=env,
        check=True).stdout)
    assert method == "fork"
    assert parent and set(parent.values()) == {2}
    assert worker.keys() == parent.keys() and set(worker.values()) == {1}


@pytest.mark.skipif(sys.platform != "linux", reason="the libraries are found in /proc")
def test_the_ftfc_command_runs_one_maths_library_thread(tmp_path):
    """numpy's OpenBLAS loaded with two threads is set to one by the command; scipy's, loaded
    after it, starts with one (the environment it set)."""
    script = tmp_path / "blas.py"
    script.write_text(BLAS_THREADS)
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    env["OPENBLAS_NUM_THREADS"] = "2"
    status, counts = json.loads(subprocess.run(
        [sys.executable, str(script), str(tmp_path / "missing.toml")], capture_output=True,
        text=True, env=env, check=True).stdout.strip().splitlines()[-1])
    assert status == 2
    assert len(counts) == 2 and set(counts.values()) == {1}, counts


FORKED_KILL = """
import json, sys
from pathlib import Path
sys.path.insert(0, sys.argv[3])
import test_campaign_hardening as t
from ftfc.experiment import execute
from ftfc.experiment.campaign import run_campaign

if __name__ == "__main__":  # not again in a spawned worker, which imports this file
    seen = []
    choose = execute.worker_start_method
    execute.worker_start_method = lambda: seen.append(choose()) or seen[-1]
    execute.fly_task = t.killer
    run_campaign(Path(sys.argv[1]), Path(sys.argv[2]), workers=2, progress=False)
    print(json.dumps(seen))
"""


@pytest.mark.skipif(sys.platform != "linux", reason="workers are forked on Linux only")
def test_a_forked_worker_killed_once_costs_one_more_attempt_and_nothing_else(small, tmp_path):
    """The death of a worker handled as above when the workers are forked (a fresh interpreter:
    the test process may have started numba's pool, and then spawns)."""
    camp, serial = small
    script = tmp_path / "kill.py"
    script.write_text(FORKED_KILL)
    env = dict(os.environ, FTFC_TEST_KILL_TASK=VICTIM,
               FTFC_TEST_KILL_ONCE=str(tmp_path / "killed-once"))
    out = subprocess.run([sys.executable, str(script), str(camp), str(tmp_path / "out"),
                          str(Path(__file__).parent)], capture_output=True, text=True, env=env,
                         check=True).stdout
    methods = json.loads(out.strip().splitlines()[-1])
    assert methods[0] == "fork" and len(methods) >= 2  # the first pool, then the victim alone
    assert (tmp_path / "killed-once").exists()
    import pandas as pd

    table = pd.read_csv(tmp_path / "out" / "runs.csv", keep_default_na=False)
    ref = pd.read_csv(serial.folder / "runs.csv", keep_default_na=False)
    assert (table["status"] == "ok").all() and (table["attempts"] == 2).any()
    assert _without(table).equals(_without(ref))
