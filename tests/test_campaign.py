"""Tests of ftfc.experiment.campaign and the `ftfc campaign` / `ftfc calibrate` commands.

Tiny campaigns on the paper's linear model (a chunk of runs costs a fraction of a second) check
the defining properties of the campaign machinery: the expansion is a function of the file
(seeds from the master seed, stable run ids, fault-free runs included, draws within their
bounds); serial, local-parallel and Dask runs give byte-identical tables; a SIGKILL in the middle
followed by --resume loses no run and duplicates none; a run that raises or diverges is a row,
not the end of the campaign; bad campaign files are one-line errors naming the file and the key.
One short JSBSim campaign (2 s runs) checks that a JSBSim run is just another task and that the
linear twins are linked.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from ftfc.analysis.calibration import Thresholds
from ftfc.experiment.campaign import load_campaign, plan_campaign, read_rows, run_campaign
from ftfc.experiment.progress import ProgressBar
from ftfc.experiment.rows import RUN_COLUMNS
from ftfc.cli.main import main
from ftfc.core.errors import CampaignError, ScenarioError
from ftfc.analysis.aggregates import REQUIRED_COLUMNS
from campaign_texts import jsbsim_with_twins

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_sensor_fault.toml"
B747 = ROOT / "scenarios" / "b747_nominal.toml"

# 2 poles x (4 fault-free + (4 sensor biases + 1 actuator float) x 3 replicates) = 38 runs in
# chunks of 8: several tasks per batch key, so chunking and workers are exercised.
TINY = f"""
[campaign]
name = "tiny"
base = "{PAPER}"
master_seed = 7
runs_per_point = 3
chunk_size = 8

[set]
"simulation.iterations" = 800

[sweep]
"observers.poles" = [[-10.0, -10.0, -10.0, -10.0], [-8.0, -8.0, -8.0, -8.0]]

[[faults]]
kind = "none"
runs = 4

[[faults]]
target = "sensor"
component = ["beta", "p", "r", "phi"]
kind = "bias"
magnitude = 0.1

[[faults]]
target = "actuator"
component = "aileron"
kind = "float"

[monte_carlo]
"faults.0.onset_s" = {{ uniform = [4.0, 6.0] }}
"""


def write(tmp_path: Path, text: str, name: str = "c.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return write(tmp_path_factory.mktemp("tiny"), TINY)


@pytest.fixture(scope="module")
def serial(tiny, tmp_path_factory):
    out = tmp_path_factory.mktemp("serial") / "out"
    return run_campaign(tiny, out, workers=1, progress=False)


# ------------------------------------------------------------------------------- expansion
def test_expansion_counts_seeds_and_draws(tiny):
    plan = plan_campaign(load_campaign(tiny))
    runs = plan.runs
    assert len(runs) == 2 * (4 + (4 + 1) * 3)
    assert plan.expansion["fault_free_runs"] == 8
    # seeds: distinct, 31-bit, and the same on a second expansion (SeedSequence is specified
    # bit for bit, so also on another machine)
    seeds = [r.seed for r in runs]
    assert len(set(seeds)) == len(seeds) and all(0 <= s < 2**31 for s in seeds)
    again = plan_campaign(load_campaign(tiny))
    assert [r.seed for r in again.runs] == seeds and again.run_ids() == plan.run_ids()
    assert again.digest == plan.digest
    # every run's scenario carries its seed, and the overrides stored with it reproduce it
    for r in runs:
        assert r.scenario.seed == r.seed == r.overrides["simulation.seed"]
    # draws: faulty runs only, within the stated bounds, different per run
    onsets = [r.overrides["faults.0.onset_s"] for r in runs if r.scenario.faults]
    assert all(4.0 <= v < 6.0 for v in onsets) and len(set(onsets)) == len(onsets)
    assert all("faults.0.onset_s" not in r.overrides for r in runs if not r.scenario.faults)
    assert all(r.scenario.faults[0].onset_s == r.overrides["faults.0.onset_s"]
               for r in runs if r.scenario.faults)


def test_seed_of_a_run_does_not_depend_on_the_other_runs(tmp_path, tiny):
    # A run's seed derives from its own identity: adding a sweep value leaves the seeds of the
    # runs that were already there unchanged.
    more = write(tmp_path, TINY.replace("[-8.0, -8.0, -8.0, -8.0]]",
                                        "[-8.0, -8.0, -8.0, -8.0], [-6.0, -6.0, -6.0, -6.0]]"))
    a = plan_campaign(load_campaign(tiny))
    b = plan_campaign(load_campaign(more))
    key = lambda r: json.dumps({k: v for k, v in r.overrides.items()  # noqa: E731
                                if k not in ("simulation.seed", "faults.0.onset_s")},
                               sort_keys=True) + str(r.replicate)
    seeds_b = {key(r): r.seed for r in b.runs}
    assert all(seeds_b[key(r)] == r.seed for r in a.runs)
    assert len(b.runs) == len(a.runs) * 3 // 2


def test_set_overrides_fly_the_same_runs_on_the_same_seeds(tiny, serial, capsys):
    # ftfc campaign --set: a paired comparison, every run on its seed and draws with one key
    # changed; part of the digest (a resume without it is refused); swept keys refused.
    from ftfc.experiment.campaign_file import with_overrides

    a = plan_campaign(load_campaign(tiny))
    spec = load_campaign(tiny, overrides={"evaluation.filter_tau_s": 0.05})
    b = plan_campaign(spec)
    assert [r.seed for r in b.runs] == [r.seed for r in a.runs]
    assert [r.overrides.get("faults.0.onset_s") for r in b.runs] == \
        [r.overrides.get("faults.0.onset_s") for r in a.runs]
    assert all(r.scenario.section("evaluation")["filter_tau_s"] == 0.05 for r in b.runs)
    assert {r.scenario.section("evaluation")["filter_tau_s"] for r in a.runs} == {0.0}
    assert b.digest != a.digest and b.expansion["overrides"] == {"evaluation.filter_tau_s": 0.05}
    with pytest.raises(CampaignError, match="digest"):
        run_campaign(spec, serial.folder, workers=1, resume=True, progress=False)
    with pytest.raises(ScenarioError, match="swept or drawn"):
        with_overrides(load_campaign(tiny), {"observers.poles": [-9.0] * 4})
    with pytest.raises(ScenarioError, match="no key 'filter_taux'"):
        load_campaign(tiny, overrides={"evaluation.filter_taux": 0.1})
    assert main(["campaign", str(tiny), "-o", "unused", "--plan",
                 "--set", "evaluation.filter_tau_s=0.05"]) == 0
    assert "38 runs" in capsys.readouterr().out
    assert main(["campaign", str(tiny), "-o", "unused", "--plan",
                 "--set", "faults.0.onset_s=3.0"]) == 2
    err = capsys.readouterr().err
    assert "faults" in err and "Traceback" not in err


def test_tasks_are_fixed_chunks_of_one_batch_key(tiny):
    plan = plan_campaign(load_campaign(tiny))
    assert [x.run_id for t in plan.tasks for x in t.runs] != []
    for t in plan.tasks:
        assert t.kind == "linear" and 1 <= len(t.runs) <= 8
        assert len({r.batch_key for r in t.runs}) == 1
    assert sorted(x.index for t in plan.tasks for x in t.runs) == list(range(len(plan.runs)))
    assert len({r.batch_key for r in plan.runs}) == 2  # one per pole set


# ------------------------------------------------------------------------------- the table
def test_campaign_folder_and_table(serial):
    out = serial.folder
    for name in ("campaign.toml", "base_scenario.json", "plan.csv", "runs.jsonl", "runs.csv",
                 "campaign.json", "aggregates/aggregates.json", "aggregates/confusion_matrix.csv",
                 "aggregates/false_alarm_rate.csv"):
        assert (out / name).exists(), name
    df = pd.read_csv(out / "runs.csv", keep_default_na=False, na_values=[""])
    assert list(df.columns) == list(RUN_COLUMNS)
    assert set(REQUIRED_COLUMNS) <= set(df.columns)
    assert df["run_id"].is_unique and list(df["index"]) == list(range(len(df)))
    assert (df["ftfc_version"] != "").all() and df["scenario_hash"].str.len().eq(16).all()
    for o, s in zip(df["overrides"], df["seed"]):
        assert json.loads(o)["simulation.seed"] == s
    assert (df["status"] == "ok").all()
    # the paper's design on noise-free runs: no false alarm, every bias and float isolated
    assert not df["false_alarm"].any()
    faulty = df[df["fault_kind"] != "none"]
    assert faulty["isolation_correct"].all() and (faulty["detection_delay_s"] >= 0).all()
    # accommodation outcome against the same seed's fault-free run
    assert faulty["tracking_ratio"].notna().all()
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["status"] == "complete" and meta["master_seed"] == 7
    assert meta["counts"]["runs"] == len(df) and meta["expansion"]["runs"] == len(df)
    agg = json.loads((out / "aggregates" / "aggregates.json").read_text())
    assert agg["format"] == "ftfc-aggregates/1"
    # units travel with the magnitudes; no column without its unit (fault_magnitude renamed)
    assert "fault_magnitude" not in df.columns
    units = dict(zip(faulty["fault_component"], faulty["fault_magnitude_unit"]))
    assert units == {"beta": "rad", "p": "rad/s", "r": "rad/s", "phi": "rad", "aileron": "unused"}
    assert (df.loc[df["fault_kind"] == "none", "fault_magnitude_unit"].fillna("") == "").all()
    assert (df["attempts"] == 1).all() and meta["fingerprint"]["libraries"]["numpy"]


def test_magnitude_units_of_every_kind():
    from ftfc.core.faults import FaultSpec
    from ftfc.experiment.scenarios import load_scenario, magnitude_unit

    raw = load_scenario(B747).raw
    cases = {("sensor", "p", "drift"): "rad/s^2", ("sensor", "phi", "drift"): "rad/s",
             ("sensor", "r", "noise"): "rad/s", ("sensor", "beta", "stuck"): "unused",
             ("actuator", "rudder", "bias"): "rad", ("actuator", "rudder", "loe"): "fraction",
             ("actuator", "aileron", "hardover"): "sign", ("actuator", "aileron", "float"): "unused"}
    for (target, comp, kind), unit in cases.items():
        mag = 0.5 if kind == "loe" else (1.0 if kind == "hardover" else 0.01)
        assert magnitude_unit(raw, FaultSpec(target, comp, kind, 1.0, mag)) == unit


def test_serial_parallel_and_dask_give_identical_tables(tiny, serial, tmp_path):
    distributed = pytest.importorskip("distributed")
    par = run_campaign(tiny, tmp_path / "par", workers=2, progress=False)
    # a local Dask cluster of two worker processes, one thread each
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dsk = run_campaign(tiny, tmp_path / "dask", scheduler=cluster.scheduler_address,
                           progress=False)
    ref = (serial.folder / "runs.csv").read_bytes()
    assert (par.folder / "runs.csv").read_bytes() == ref
    assert (dsk.folder / "runs.csv").read_bytes() == ref
    ref_agg = (serial.folder / "aggregates" / "aggregates.json").read_bytes()
    assert (dsk.folder / "aggregates" / "aggregates.json").read_bytes() == ref_agg


# ------------------------------------------------------------------------------- resume
SLOW = TINY.replace("runs_per_point = 3", "runs_per_point = 8").replace(
    "chunk_size = 8", "chunk_size = 2").replace('"simulation.iterations" = 800',
                                                '"simulation.iterations" = 1000')


def _kill_after_rows(camp: Path, out: Path, workers: int, rows: int, timeout_s: float,
                     watch=None):
    """Start ``ftfc campaign`` in a process, SIGKILL it once ``rows`` rows are on disk; returns
    what ``watch(pid)`` (called just before the kill) returned."""
    proc = subprocess.Popen([sys.executable, "-m", "ftfc.cli", "campaign", str(camp), "-o",
                             str(out), "--workers", str(workers), "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=camp.parent)
    log = out / "runs.jsonl"
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            if log.exists() and log.read_bytes().count(b"\n") >= rows:
                break
            if proc.poll() is not None:
                pytest.fail("the campaign finished before it could be killed; make it longer")
            time.sleep(0.02)
        else:
            pytest.fail(f"no rows on disk after {timeout_s:g} s")
        return watch(proc.pid) if watch else None
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()


def test_resume_after_sigkill_loses_and_duplicates_nothing(tmp_path):
    camp = write(tmp_path, SLOW)
    plan = plan_campaign(load_campaign(camp))
    out = tmp_path / "killed"
    _kill_after_rows(camp, out, 1, 20, 60)
    log = out / "runs.jsonl"
    # a kill can cut the line being written: simulate the worst case on top of the real kill
    with open(log, "ab") as fh:
        fh.write(b'{"run_id": "r0001')
    on_disk = read_rows(log)
    assert 20 <= len(on_disk) < len(plan.runs)
    with pytest.raises(CampaignError, match="already holds campaign results"):
        run_campaign(camp, out, workers=1, progress=False)
    res = run_campaign(camp, out, workers=2, resume=True, progress=False)
    assert res.flown == len(plan.runs) - len(on_disk)
    ids = [r["run_id"] for r in read_rows(log)]
    assert len(ids) == len(set(ids)) == len(plan.runs)  # none lost, none twice
    ref = run_campaign(camp, tmp_path / "uninterrupted", workers=1, progress=False)
    assert (out / "runs.csv").read_bytes() == (ref.folder / "runs.csv").read_bytes()
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["status"] == "complete" and len(meta["sessions"]) == 2
    assert meta["sessions"][0]["runs_flown"] is None  # the killed session is on record
    assert meta["sessions"][1]["runs_on_disk"] == len(on_disk)


def _children(pid: int) -> set[int]:
    """The live child processes of ``pid`` (Linux /proc)."""
    out: set[int] = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        out |= {int(c) for c in (task / "children").read_text().split()}
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")  # a zombie has ended; whoever adopted it reaps it


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc (Linux)")
def test_workers_of_a_killed_campaign_end_with_it(tmp_path):
    # SIGKILL of the campaign process leaves no worker behind: before the fix its two workers
    # stayed alive, idle, for as long as anyone looked (30 min measured on a JSBSim campaign).
    camp = write(tmp_path, SLOW)
    children = _kill_after_rows(camp, tmp_path / "killed", 2, 4, 90, watch=_children)
    assert len(children) >= 2  # the two workers (and the resource tracker)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and any(_alive(c) for c in children):
        time.sleep(0.1)
    left = [c for c in children if _alive(c)]
    for c in left:  # do not leave them to the next test either
        os.kill(c, signal.SIGKILL)
    assert not left, f"processes {left} outlived the killed campaign"


def test_resume_refuses_a_changed_campaign(tmp_path, serial):
    changed = write(tmp_path, TINY.replace("master_seed = 7", "master_seed = 8"))
    with pytest.raises(CampaignError, match="digest"):
        run_campaign(changed, serial.folder, workers=1, resume=True, progress=False)
    with pytest.raises(CampaignError, match="nothing to resume"):
        run_campaign(changed, tmp_path / "empty", workers=1, resume=True, progress=False)


def test_resume_of_a_finished_campaign_flies_nothing(tiny, serial):
    before = (serial.folder / "runs.csv").read_bytes()
    res = run_campaign(tiny, serial.folder, workers=1, resume=True, progress=False)
    assert res.flown == 0 and (serial.folder / "runs.csv").read_bytes() == before


def test_read_rows_drops_only_a_cut_last_line(tmp_path):
    p = tmp_path / "runs.jsonl"
    p.write_bytes(b'{"run_id": "a"}\n{"run_id": "b"}\n{"run_id": "c"')
    assert [r["run_id"] for r in read_rows(p, repair=True)] == ["a", "b"]
    assert p.read_bytes() == b'{"run_id": "a"}\n{"run_id": "b"}\n'  # cut away for appending
    p.write_bytes(b'{"run_id": "a"}\n{"run_id": \n{"run_id": "c"}\n')
    with pytest.raises(CampaignError, match="line 2"):
        read_rows(p)


# ------------------------------------------------------------------------------- failures
FAILING = f"""
[campaign]
name = "failing"
base = "{PAPER}"
master_seed = 3
chunk_size = 16

[set]
"simulation.iterations" = 800

[sweep]
# an unstable observer pole: the design fails for every run of that batch
"observers.poles" = [[-10.0, -10.0, -10.0, -10.0], [1.0, 1.0, 1.0, 1.0]]

[[faults]]
kind = "none"

[[faults]]
target = "sensor"
component = "beta"
kind = "bias"
magnitude = 0.1
onset_s = 6.0

[[faults]]
target = "actuator"             # the paper's actuators have no stop: a hard-over diverges
component = "aileron"
kind = "hardover"
magnitude = 1.0
onset_s = 6.0
"""


def test_failing_and_diverging_runs_are_rows_not_the_end(tmp_path):
    res = run_campaign(write(tmp_path, FAILING), tmp_path / "out", workers=1, progress=False)
    df = res.table.set_index(res.table["fault_component"] + "/" +
                             res.table["overrides"].str.contains("1.0,1.0").map({True: "bad", False: "ok"}))
    assert len(df) == 6
    good = df.loc[["none/ok", "beta/ok"]]
    assert (good["status"] == "ok").all() and good["isolation_correct"].all()
    assert df.loc["aileron/ok", "status"] == "diverged"
    assert "linear range" in df.loc["aileron/ok", "reason"]
    bad = df[df.index.str.endswith("/bad")]
    assert (bad["status"] == "error").all() and bad["reason"].str.contains("DesignError").all()
    failed = pd.read_csv(res.folder / "aggregates" / "failed_runs.csv")
    assert len(failed) == 4  # 3 of the unstable design, the hard-over
    # the rates count only the ok runs
    fa = res.aggregates["false_alarm_rate"]
    assert int(fa["runs"].sum()) == 2


# ------------------------------------------------------------------------------- bad files
BASE_OK = f'[campaign]\nname = "x"\nbase = "{PAPER}"\nmaster_seed = 1\n'


@pytest.mark.parametrize("text, words", [
    ('[campaign]\nname = "x"\nmaster_seed = 1\n', ["[campaign]", "base"]),
    (BASE_OK.replace("master_seed = 1", "master_seed = -1"), ["campaign.master_seed"]),
    (BASE_OK.replace("master_seed = 1\n", ""), ["master_seed"]),
    (BASE_OK + "chunk = 3\n", ["[campaign]", "'chunk'"]),
    (BASE_OK.replace(str(PAPER), "nowhere.toml"), ["campaign.base", "nowhere.toml"]),
    (BASE_OK + "[sweeps]\n", ["'sweeps'"]),
    (BASE_OK + '[sweep]\n"flight.kcas" = 250\n', ["sweep.flight.kcas", "list"]),
    (BASE_OK + '[sweep]\n"flight.speed" = [250]\n', ["flight.speed", "kcas"]),
    (BASE_OK + '[sweep]\n"wing.span" = [1]\n', ["wing.span", "section"]),
    (BASE_OK + '[set]\n"faults.0.kind" = "bias"\n', ["[set]", "faults.0.kind"]),
    (BASE_OK + '[[faults]]\ntarget = "sensor"\ncomponent = "p"\nkind = "bias"\nsize = 1\n',
     ["faults[1]", "'size'"]),
    (BASE_OK + '[[faults]]\ntarget = "sensor"\nkind = "bias"\n', ["faults[1]", "component"]),
    (BASE_OK + '[[faults]]\nkind = "none"\nonset_s = 1.0\n', ["faults[1].onset_s"]),
    (BASE_OK + '[monte_carlo]\n"flight.kcas" = { gauss = [1, 2] }\n',
     ["monte_carlo.flight.kcas", "gauss"]),
    (BASE_OK + '[monte_carlo]\n"flight.kcas" = { uniform = [300, 200] }\n',
     ["monte_carlo.flight.kcas", "low < high"]),
    (BASE_OK + '[sweep]\n"flight.kcas" = [250]\n[monte_carlo]\n"flight.kcas" = { normal = [1, 2] }\n',
     ["monte_carlo.flight.kcas", "one place"]),
    (BASE_OK + '[monte_carlo]\n"simulation.seed" = { integers = [1, 9] }\n',
     ["simulation.seed", "master_seed"]),
    (BASE_OK + "[sweep]\nmode = [\"linear\", \"linear\"]\n", ["expansion", "same configuration"]),
    # a value the scenario rejects: found when the run is expanded, before anything flies
    (BASE_OK + '[sweep]\n"flight.kcas" = [250, "fast"]\n', ["run r00001", "flight.kcas", "number"]),
    (BASE_OK + '[[faults]]\ntarget = "sensor"\ncomponent = "p"\nkind = "wobble"\nonset_s = 1.0\n',
     ["run r00000", "wobble"]),
    # a component the model does not have: refused at planning, as an unknown kind is
    (BASE_OK + '[[faults]]\ntarget = "sensor"\ncomponent = "gamma"\nkind = "bias"\nonset_s = 1.0\n',
     ["run r00000", "faults[1].component = 'gamma'", "beta, p, r, phi"]),
    ("[campaign\n", ["not valid TOML"]),
])
def test_bad_campaign_files_name_the_file_and_the_key(tmp_path, text, words):
    p = write(tmp_path, text, "bad.toml")
    with pytest.raises(ScenarioError) as err:
        plan_campaign(load_campaign(p))
    msg = str(err.value)
    assert msg.startswith(str(p)), msg
    for w in words:
        assert w in msg, (w, msg)


def test_cli_bad_file_is_one_line_and_exit_2(tmp_path, capsys):
    p = write(tmp_path, BASE_OK + "chunk = 3\n", "bad.toml")
    assert main(["campaign", str(p), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("ftfc: error:") and "'chunk'" in err
    assert main(["campaign", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "o")]) == 2
    assert "no such campaign file" in capsys.readouterr().err


def test_cli_without_dask_is_a_clear_error(tiny, tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    assert main(["campaign", str(tiny), "-o", str(tmp_path / "o"),
                 "--scheduler", "tcp://127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert "dask.distributed" in err and "pip install" in err


def test_cli_campaign_prints_a_summary(tiny, tmp_path, capsys):
    assert main(["campaign", str(tiny), "-o", str(tmp_path / "o"), "--workers", "1"]) == 0
    out, err = capsys.readouterr()
    assert "38 runs (38 ok, 0 diverged, 0 error)" in out
    assert "linear: 8 fault-free runs, 0 with a false alarm" in out
    assert "30 isolated correctly (100.0 %)" in out
    assert "38/38 runs, 0 failed, done in" in err  # the progress bar (not a terminal: lines)


def test_progress_bar_counts_and_time_left():
    import io

    s = io.StringIO()
    bar = ProgressBar(10, 10.0, s)
    bar.update(5, 1, 5.0)
    assert "5/10 runs, 1 failed," in s.getvalue() and "left" in s.getvalue()
    bar.update(5, 0, 5.0)
    assert s.getvalue().rstrip().endswith(tuple("0123456789")) and "10/10 runs, 1 failed, done in" in s.getvalue()


# ------------------------------------------------------------------------------- calibrate
def test_calibrate_writes_thresholds_above_every_peak(tmp_path, capsys):
    # the B747 linearised, in linear mode with its sensor noise: peaks differ from seed to seed
    sc = write(tmp_path, f'base = "{B747}"\nname = "cal"\nmode = "linear"\n'
                         '[simulation]\nduration_s = 5.0\n'
                         '[evaluation]\nthresholds_file = "th.json"\n', "cal.toml")
    assert main(["calibrate", str(sc), "--runs", "30", "--workers", "1", "--no-progress"]) == 0
    th = Thresholds.load(tmp_path / "th.json")  # the scenario's own thresholds_file
    assert th.method == "max-peak-margin" and th.n_runs == 30 and len(set(th.seeds)) == 30
    for name, d in th.details.items():
        assert th.values[name] == pytest.approx(1.5 * d["max_peak"], rel=1e-15)
    assert "-> " in capsys.readouterr().out
    from ftfc.experiment.calibrate import calibrate

    th2, path, table = calibrate(sc, 30, false_alarm_per_hour=0.01, output=tmp_path / "g.json",
                                 workers=1, progress=False)
    assert th2.method == "gumbel-false-alarm-rate" and path.exists()
    assert all(th2.values[n] > th2.details[n]["max_peak"] for n in th2.values)
    assert (table["fault_kind"] == "none").all() and th2.seeds == th.seeds  # same derived seeds
    # the calibrated file makes the scenario flyable; its fault-free runs then have no alarm
    camp = write(tmp_path, f'[campaign]\nname = "after"\nbase = "{sc}"\nmaster_seed = 5\n'
                           'runs_per_point = 10\n[[faults]]\nkind = "none"\n', "after.toml")
    res = run_campaign(camp, tmp_path / "after", workers=1, progress=False)
    assert (res.table["status"] == "ok").all()


def test_calibrate_errors(tmp_path):
    from ftfc.experiment.calibrate import calibrate

    with pytest.raises(ScenarioError, match="thresholds_file"):
        calibrate(PAPER, 3, workers=1, progress=False)  # no file named, no -o
    with pytest.raises(ScenarioError, match="two rules"):
        calibrate(PAPER, 3, margin=2.0, false_alarm_per_hour=1.0, output=tmp_path / "t.json")
    for kw, words in (({"margin": -1.0}, "--margin -1.0"), ({"margin": float("nan")}, "--margin nan"),
                      ({"false_alarm_per_hour": 0.0}, "--false-alarm-per-hour 0.0"),
                      ({"false_alarm_per_hour": 0.01}, "--runs 3 runs are too few")):
        with pytest.raises(ScenarioError, match=words):  # before anything flies
            calibrate(PAPER, 3, output=tmp_path / "t.json", **kw)


def test_calibrate_never_overwrites_what_ftfc_did_not_write(tmp_path):
    from ftfc.core.errors import OutputError
    from ftfc.experiment.calibrate import calibrate

    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": 1}\n')
    with pytest.raises(OutputError, match="not a thresholds file written by ftfc"):
        calibrate(PAPER, 2, output=notes, workers=1, progress=False)
    assert notes.read_text() == '{"mine": 1}\n'
    # without -o: the scenario's thresholds_file, only inside the scenario's own folder
    away = write(tmp_path, PAPER.read_text().replace(
        "thresholds = { sensor = 0.07, actuator = 0.005 }", 'thresholds_file = "../elsewhere.json"'),
        "away.toml")
    with pytest.raises(OutputError, match="outside"):
        calibrate(away, 2, workers=1, progress=False)
    assert not (tmp_path.parent / "elsewhere.json").exists()


# ------------------------------------------------------------------------------- JSBSim
def test_jsbsim_runs_are_tasks_and_twins_are_linked(tmp_path):
    pytest.importorskip("jsbsim")
    camp = write(tmp_path, jsbsim_with_twins("jsb"))
    plan = plan_campaign(load_campaign(camp))
    assert [t.kind for t in plan.tasks].count("jsbsim") == 2
    res = run_campaign(camp, tmp_path / "out", workers=2, progress=False)
    df = res.table
    assert list(df["mode"]) == ["jsbsim", "jsbsim", "linear", "linear"]
    assert (df["status"] == "ok").all(), df["reason"].tolist()
    twins = df[df["twin_of"] != ""]
    assert list(twins["twin_of"]) == list(df["run_id"][:2])
    assert list(twins["seed"]) == list(df["seed"][:2])
    # a twin is the same scenario in linear mode (model.source stays "jsbsim": same trim)
    for _, t in twins.iterrows():
        assert json.loads(t["overrides"])["mode"] == "linear"
    tw = pd.read_csv(res.folder / "twins.csv")
    assert len(tw) == 2 and "verdicts_agree" in tw.columns
    assert json.loads(df.loc[0, "extra"])["trim"]["kcas_kt"] == pytest.approx(300.0)
