"""Bad inputs, tried as a hostile user would: every one answered with one line
``ftfc: error: ...`` on stderr, exit status 2, no traceback, and nothing written, before anything
flies.

Two kinds: the named cases (each a case the hardening issue found, or its neighbour), and
inputs generated with hypothesis by mutating the keys and values of the shipped scenario and
campaign files (a value of another type, out of range, not finite, a key that does not exist, a
required key removed, a section that is not a table). A generated input that is still valid is
not a bad input and is skipped, never flown; the ones tried are counted (``COUNT``) and the last
test prints the total, the number the README states. Commands run in this process through
``ftfc.cli.main.main`` (an unexpected exception would fail the test as a traceback would); one
test runs a few through ``python -m ftfc.cli`` for the real exit status and stderr.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import io
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ftfc.cli.main import main
from ftfc.core.errors import FtfcError
from ftfc.experiment.campaign import load_campaign, plan_campaign, run_campaign
from ftfc.experiment.scenarios import load_scenario
from ftfc.experiment.schema import SCHEMA, TABLE_LISTS

ROOT = Path(__file__).resolve().parents[1]
SCEN = ROOT / "scenarios"
PAPER = SCEN / "paper_sensor_fault.toml"
PAPER_TEXT = PAPER.read_text()
B747 = SCEN / "b747_nominal.toml"
QUICK = SCEN / "campaigns" / "quick.toml"

#: Bad inputs tried, by family (printed by the last test).
COUNT: collections.Counter = collections.Counter()


# ------------------------------------------------------------------------------- helpers
def ftfc(*argv: str) -> tuple[int, str, str]:
    """Run the ftfc command in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def snapshot(*folders: Path) -> dict:
    """Every path under the folders with its size and modification time."""
    state = {}
    for folder in folders:
        if folder.exists():
            for p in [folder, *folder.rglob("*")]:
                st_ = p.lstat()
                state[str(p)] = (p.is_dir(), st_.st_size, st_.st_mtime_ns)
    return state


def refused(argv, watch: Path, *words: str, family: str) -> str:
    """Assert the promise for one bad input; returns the error line."""
    cache = Path(os.environ["FTFC_CACHE_DIR"])
    before = snapshot(watch, cache)
    code, out, err = ftfc(*argv)
    lines = err.strip().splitlines()
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and lines[0].startswith("ftfc: error: "), err
    assert "Traceback" not in err
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not re.search(r"[a-z]\[\d+\.[a-z_]", lines[0]), lines[0]  # a key as faults[1].kind, never faults[1.kind
    assert snapshot(watch, cache) == before, f"something was written for {argv}"
    COUNT[family] += 1
    return lines[0]


def toml_dumps(doc: dict) -> str:
    """A TOML document of plain values, tables and arrays of tables (keys always quoted)."""

    def key(k) -> str:
        return json.dumps(str(k))

    def val(v) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            if math.isnan(v):
                return "nan"
            if math.isinf(v):
                return "inf" if v > 0 else "-inf"
            return repr(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{key(k)} = {val(x)}" for k, x in v.items()) + "}"
        raise TypeError(type(v))

    def is_tables(v) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    lines = [f"{key(k)} = {val(v)}" for k, v in doc.items()
             if not isinstance(v, dict) and not is_tables(v)]
    for k, v in doc.items():
        if isinstance(v, dict):
            lines.append(f"[{key(k)}]")
            lines += [f"{key(kk)} = {val(vv)}" for kk, vv in v.items()]
    for k, v in doc.items():
        if is_tables(v):
            for item in v:
                lines.append(f"[[{key(k)}]]")
                lines += [f"{key(kk)} = {val(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def paper(tmp: Path, *changes: tuple[str, str], name: str = "bad.toml") -> Path:
    """The paper's sensor case with text replacements."""
    text = PAPER_TEXT
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    p = tmp / name
    p.write_text(text)
    return p


def b747(tmp: Path, extra: str, name: str = "bad.toml") -> Path:
    p = tmp / name
    p.write_text(f'base = "{B747}"\nname = "b"\n{extra}\n')
    return p


# ------------------------------------------------------------------------------- named scenario cases
SCENARIO_CASES = {
    # the cases
    "base is a binary file": (lambda t: _base(t, bytes(range(256)) * 4), ["base", "not a text file"]),
    "base is not UTF-8": (lambda t: _base(t, b'name = "\xff\xfe"\n'), ["base", "not a text file"]),
    "base is a folder": (lambda t: _base(t, None), ["base", "is a folder"]),
    "thresholds_file is a folder": (
        lambda t: paper(t, ("thresholds = { sensor = 0.07, actuator = 0.005 }",
                            f'thresholds_file = "{t}"')), ["evaluation.thresholds_file", "not a file"]),
    "iterations 1e12": (lambda t: paper(t, ("iterations = 1000", "iterations = 1e12")),
                        ["simulation.iterations", "of memory", "this machine allows"]),
    "iterations 2^63-1": (lambda t: paper(t, ("iterations = 1000", "iterations = 9223372036854775807")),
                          ["simulation.iterations", "of memory"]),
    "JSBSim duration 1e300": (lambda t: b747(t, "[simulation]\nduration_s = 1e300"),
                              ["simulation.iterations", "of memory"]),
    "max_bank_deg -1": (lambda t: b747(t, "[simulation]\nmax_bank_deg = -1"),
                        ["simulation.max_bank_deg = -1", "> 0"]),
    "dt_s 1e300": (lambda t: paper(t, ("dt_s = 0.01", "dt_s = 1e300")), ["simulation.dt_s", "<= 1"]),
    "magnitude 1e308": (lambda t: paper(t, ("magnitude = 0.1 ", "magnitude = 1e308 ")),
                        ["faults[1].magnitude", "at most 10 rad"]),
    "name ../../x": (lambda t: paper(t, ('name = "paper_sensor_fault"', 'name = "../../x"')),
                     ["name = '../../x'", "plain file name"]),
    "name absolute": (lambda t: paper(t, ('name = "paper_sensor_fault"', f'name = "{t}/abs"')),
                      ["name", "plain file name"]),
    "fault on gamma": (lambda t: paper(t, ('component = "beta"', 'component = "gamma"')),
                       ["faults[1].component = 'gamma'", "beta, p, r, phi"]),
    "segment 3 of 2": (lambda t: b747(t, '[[faults]]\ntarget = "actuator"\ncomponent = "aileron"\n'
                                         'kind = "stuck"\nsegment = 3\nonset_s = 30.0'),
                       ["faults[1].segment = 3", "2 actuators"]),
    "altitude out of range": (lambda t: b747(t, "[flight]\naltitude_ft = 60000"),
                              ["flight.altitude_ft = 60000", "<= 45000"]),
    "airspeed out of range": (lambda t: b747(t, "[flight]\nkcas = 50"), ["flight.kcas = 50", ">= 100"]),
    "rate_divisor 0": (lambda t: b747(t, "[simulation]\nrate_divisor = 0"),
                       ["simulation.rate_divisor = 0", ">= 1"]),
    # neighbours
    "JSBSim seed too big": (lambda t: b747(t, "[simulation]\nseed = 2147483647"),
                            ["simulation.seed = 2147483647", "seeds JSBSim takes"]),
    "negative seed": (lambda t: paper(t, ("seed = 1", "seed = -1")), ["simulation.seed = -1"]),
    "hard-over of 0.5": (lambda t: b747(t, '[[faults]]\ntarget = "actuator"\ncomponent = "rudder"\n'
                                           'kind = "hardover"\nmagnitude = 0.5\nonset_s = 30.0'),
                         ["faults[1].magnitude = 0.5", "-1 or +1"]),
    "hard-over in degrees": (lambda t: b747(t, '[[faults]]\ntarget = "actuator"\ncomponent = "rudder"\n'
                                               'kind = "hardover"\nmagnitude_deg = 5.0\nonset_s = 30.0'),
                             ["faults[1].magnitude_deg", "sign"]),
    "loe of 1.5": (lambda t: b747(t, '[[faults]]\ntarget = "actuator"\ncomponent = "rudder"\n'
                                     'kind = "loe"\nmagnitude = 1.5\nonset_s = 30.0'),
                   ["faults[1].magnitude = 1.5", "0 <= magnitude < 1"]),
    "noise on an unknown sensor": (lambda t: b747(t, "[sensors]\nnoise_std_deg = { theta = 0.1 }"),
                                   ["sensors.noise_std_deg.theta"]),
    "excitation on the elevator": (lambda t: b747(t, '[[excitation]]\nchannel = "elevator"\n'
                                                     'kind = "step"\namplitude_deg = 1.0'),
                                   ["excitation[1].channel = 'elevator'", "aileron, rudder"]),
    "tracking theta": (lambda t: b747(t, '[controller]\ntrack = "theta"'),
                       ["controller.track = 'theta'"]),
    "K of the wrong shape": (lambda t: paper(t, ('gain = "paper"', 'gain = "given"\nK = [[1.0, 2.0]]')),
                             ["controller.K", "shape"]),
    "threshold of no residual": (lambda t: paper(t, ("{ sensor = 0.07, actuator = 0.005 }",
                                                     "{ sensr = 0.07, actuator = 0.005 }")),
                                 ["evaluation.thresholds.sensr"]),
    "no poles": (lambda t: paper(t, ("poles = [-10.0, -10.0, -10.0, -10.0]", "poles = []")),
                 ["observers.poles", "empty"]),
    "a pole that is a word": (lambda t: paper(t, ("poles = [-10.0, -10.0, -10.0, -10.0]",
                                                  'poles = ["fast"]')), ["observers.poles[1]"]),
    "ragged matrix": (lambda t: paper(t, ('source = "paper"', 'source = "matrices"\nA = [[1.0, 2.0], [3.0]]\n'
                                                             'B = [[1.0], [1.0]]')),
                      ["model.A", "rectangular"]),
    "A not square": (lambda t: paper(t, ('source = "paper"', 'source = "matrices"\nA = [[1.0, 2.0]]\n'
                                                            'B = [[1.0]]'), ('gain = "paper"', 'gain = "lqr"')),
                     ["model.A", "square"]),
    "onset after the end": (lambda t: paper(t, ("onset_step = 600", "onset_step = 6000")),
                            ["faults[1].onset_step = 6000", "not before the end"]),
    "drift of 20 rad/s": (lambda t: paper(t, ('kind = "bias"', 'kind = "drift"'),
                                             ("magnitude = 0.1 ", "magnitude = -20.0 ")),
                              ["faults[1].magnitude = -20 "]),
    "empty file": (lambda t: _write(t, b""), ["needs key 'name'"]),
    "not TOML": (lambda t: _write(t, b"name = \n"), ["not valid TOML"]),
    "a folder as the scenario": (lambda t: t, ["is a folder"]),
    "no such file": (lambda t: t / "missing.toml", ["no such scenario file"]),
    "base includes itself": (lambda t: _write(t, b'base = "bad.toml"\nname = "x"\n'), ["includes itself"]),
    "section not a table": (lambda t: paper(t, ("[accommodation]\n", "accommodation = 3\n[x]\n")),
                            ["accommodation"]),
}


def _write(tmp: Path, data: bytes) -> Path:
    p = tmp / "bad.toml"
    p.write_bytes(data)
    return p


def _base(tmp: Path, data: bytes | None) -> Path:
    if data is None:
        base = tmp / "folder"
        base.mkdir()
    else:
        base = tmp / "base.bin"
        base.write_bytes(data)
    p = tmp / "bad.toml"
    p.write_text(f'base = "{base}"\nname = "x"\n')
    return p


@pytest.mark.parametrize("case", list(SCENARIO_CASES))
def test_named_bad_scenarios(tmp_path, case):
    make, words = SCENARIO_CASES[case]
    path = make(tmp_path)
    out = tmp_path / "out"
    line = refused(["run", path, "-o", out], tmp_path, *words, family="named")
    if path.is_file():  # the refusal names the file (or the base file that holds the key)
        assert str(path) in line or "base" in line


SET_CASES = {
    "--set out of range": (["--set", "flight.kcas=9999"], ["flight.kcas = 9999", "from --set"]),
    "--set into a value": (["--set", "flight.kcas.x=1"], ["flight.kcas", "must be a number"]),
    "--set below a value": (["--set", "simulation.seed.x.y=1"], ["simulation.seed is a value"]),
    "--set unknown section": (["--set", "nosuch.key=1"], ["nosuch"]),
    "--set without =": (["--set", "novalue"], ["KEY=VALUE"]),
    "--set a fault that is not there": (["--set", "faults.3.kind=bias"], ["no item 3"]),
    "--duration 0": (["--duration", "0"], ["--duration"]),
    "--duration nan": (["--duration", "nan"], ["--duration"]),
    "--duration after the fault": (["--duration", "2"], ["not before the end"]),
}


@pytest.mark.parametrize("case", list(SET_CASES))
def test_named_bad_overrides(tmp_path, case):
    extra, words = SET_CASES[case]
    refused(["run", PAPER, "-o", tmp_path / "out", *extra], tmp_path, *words, family="named")


# ------------------------------------------------------------------------------- outputs
def _file(tmp: Path) -> Path:
    p = tmp / "a_file"
    p.write_text("x\n")
    return p


OUTPUT_CASES = {
    "run into a file": (lambda t: ["run", PAPER, "-o", _file(t)], ["is a file"]),
    "run under a file": (lambda t: ["run", PAPER, "-o", _file(t) / "sub"], ["which is a file"]),
    "run under /proc": (lambda t: ["run", PAPER, "-o", "/proc/ftfc-out"], ["/proc", "kernel"]),
    "run under /sys": (lambda t: ["run", PAPER, "-o", "/sys/ftfc-out"], ["/sys", "kernel"]),
    "run into a used folder": (lambda t: ["run", PAPER, "-o", _used(t)], ["earlier run", "--force"]),
    "run --force into a foreign folder": (lambda t: ["run", PAPER, "-o", _foreign(t), "--force"],
                                          ["did not write"]),
    "run two scenarios of one name": (lambda t: ["run", PAPER, PAPER, "-o", t / "o"], ["two scenarios"]),
    "design into /nonexistent": (lambda t: ["design", PAPER, "-o", "/nonexistent/d.mat"],
                                 ["/nonexistent", "does not exist"]),
    "design to .txt": (lambda t: ["design", PAPER, "-o", t / "d.txt"], [".txt", ".mat or .npz"]),
    "design under /proc": (lambda t: ["design", PAPER, "-o", "/proc/d.npz"], ["/proc"]),
    "design into a folder": (lambda t: ["design", PAPER, "-o", _dir(t, "d.npz")], ["is a folder"]),
    "design under a file": (lambda t: ["design", PAPER, "-o", _file(t) / "d.npz"], ["a_file"]),
    "campaign into a file": (lambda t: ["campaign", _campaign(t), "-o", _file(t)], ["is a file"]),
    "campaign under a file": (lambda t: ["campaign", _campaign(t), "-o", _file(t) / "c"], ["which is a file"]),
    "campaign under /proc": (lambda t: ["campaign", _campaign(t), "-o", "/proc/c"], ["/proc"]),
    "report of no folder": (lambda t: ["report", t / "none"], ["no such folder"]),
    "report of a file": (lambda t: ["report", _file(t)], ["no such folder"]),
    "report of a plain folder": (lambda t: ["report", _dir(t, "plain")], ["neither a campaign"]),
    "compare into a file": (lambda t: ["compare", SCEN / "b747_beta_bias.toml", "-o", _file(t)],
                            ["is a file"]),
    "compare under /proc": (lambda t: ["compare", SCEN / "b747_beta_bias.toml", "-o", "/proc/x"], ["/proc"]),
    "compare a linear scenario": (lambda t: ["compare", PAPER, "-o", t / "c"], ["JSBSim-mode"]),
    "schedule under /proc": (lambda t: ["schedule", SCEN / "b747_accelerate_scheduled.toml", "-o",
                                        "/proc/s.json"], ["/proc"]),
    "schedule into a folder": (lambda t: ["schedule", SCEN / "b747_accelerate_scheduled.toml", "-o",
                                          _dir(t, "s.json")], ["is a folder"]),
    "calibrate into /nonexistent": (lambda t: ["calibrate", PAPER, "--runs", "2", "-o",
                                               "/nonexistent/t.json"], ["does not exist"]),
    "calibrate over a foreign file": (lambda t: ["calibrate", PAPER, "--runs", "2", "-o", _file(t)],
                                      ["not a thresholds file written by ftfc"]),
    "calibrate without -o and file": (lambda t: ["calibrate", PAPER, "--runs", "2"],
                                      ["thresholds_file", "-o FILE"]),
    "calibrate outside the scenario": (lambda t: ["calibrate", _away(t), "--runs", "2"], ["outside"]),
    "calibrate margin -1": (lambda t: ["calibrate", PAPER, "--runs", "2", "--margin", "-1", "-o", t / "t.json"],
                            ["--margin -1.0", "> 1"]),
    "calibrate margin nan": (lambda t: ["calibrate", PAPER, "--runs", "2", "--margin", "nan", "-o", t / "t.json"],
                             ["--margin"]),
    "calibrate margin 1": (lambda t: ["calibrate", PAPER, "--runs", "2", "--margin", "1", "-o", t / "t.json"],
                           ["--margin 1.0"]),
    "calibrate rate 0": (lambda t: ["calibrate", PAPER, "--runs", "40", "--false-alarm-per-hour", "0",
                                    "-o", t / "t.json"], ["--false-alarm-per-hour 0.0", "> 0"]),
    "calibrate rate with 5 runs": (lambda t: ["calibrate", PAPER, "--runs", "5", "--false-alarm-per-hour",
                                              "0.01", "-o", t / "t.json"], ["--runs", "at least 30"]),
    "calibrate both rules": (lambda t: ["calibrate", PAPER, "--runs", "40", "--margin", "2",
                                        "--false-alarm-per-hour", "0.01"], ["not allowed with"]),
}


def _used(tmp: Path) -> Path:
    d = tmp / "used"
    d.mkdir()
    (d / "summary.json").write_text("{}\n")
    (d / "scenario.json").write_text('{"path": "x", "hash": "0", "scenario": {}}\n')
    return d


def _foreign(tmp: Path) -> Path:
    d = _used(tmp)
    (d / "notes.txt").write_text("mine\n")
    return d


def _dir(tmp: Path, name: str) -> Path:
    d = tmp / name
    d.mkdir()
    return d


def _campaign(tmp: Path) -> Path:
    p = tmp / "c.toml"
    p.write_text(f'[campaign]\nname = "c"\nbase = "{PAPER}"\nmaster_seed = 1\n')
    return p


def _away(tmp: Path) -> Path:
    return paper(tmp, ("thresholds = { sensor = 0.07, actuator = 0.005 }",
                       'thresholds_file = "../../t.json"'), name="away.toml")


@pytest.mark.parametrize("case", list(OUTPUT_CASES))
def test_named_bad_outputs(tmp_path, case):
    make, words = OUTPUT_CASES[case]
    argv = make(tmp_path)
    refused(argv, tmp_path, *words, family="named")


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only folder anyway")
def test_a_folder_that_is_not_writable(tmp_path):
    ro = _dir(tmp_path, "ro")
    ro.chmod(0o500)
    try:
        refused(["run", PAPER, "-o", ro / "out"], tmp_path, "cannot", family="named")
    finally:
        ro.chmod(0o700)


ARGUMENT_CASES = {
    "no command": ([], ["required"]),
    "unknown command": (["fly"], ["invalid choice"]),
    "run without -o": (["run", "x.toml"], ["run:", "-o/--output"]),
    "-o without a value": (["run", "x.toml", "-o"], ["expected one argument"]),
    "unknown option": (["run", "x.toml", "-o", "o", "--workers", "2"], ["unrecognized"]),
    "runs not a number": (["calibrate", "x.toml", "--runs", "many"], ["--runs", "not a whole number"]),
    "workers 0": (["campaign", "c.toml", "-o", "o", "--workers", "0"], ["--workers", ">= 1"]),
    "altitude not a number": (["trim", "--altitude-ft", "high", "--kcas", "300"], ["--altitude-ft"]),
    "trim out of range": (["trim", "--altitude-ft", "60000", "--kcas", "300"], ["altitude_ft"]),
    "bench repeats 0": (["bench", "--repeats", "0"], ["--repeats"]),
}


@pytest.mark.parametrize("case", list(ARGUMENT_CASES))
def test_named_bad_arguments(tmp_path, case):
    argv, words = ARGUMENT_CASES[case]
    refused(argv, tmp_path, *words, family="named")


# ------------------------------------------------------------------------------- campaigns
CAMPAIGN_BASE = f'[campaign]\nname = "c"\nbase = "{PAPER}"\nmaster_seed = 1\n'

CAMPAIGN_CASES = {
    "runs_per_point 1e8": (CAMPAIGN_BASE + "runs_per_point = 100000000\n", ["runs", "more than"]),
    "a fault on gamma": (CAMPAIGN_BASE + '[[faults]]\ntarget = "sensor"\ncomponent = "gamma"\n'
                         'kind = "bias"\nonset_s = 1.0\n', ["faults[1].component = 'gamma'"]),
    "segment 3": (CAMPAIGN_BASE + '[[faults]]\ntarget = "actuator"\ncomponent = "aileron"\n'
                  'kind = "float"\nsegment = [1, 3]\nonset_s = 1.0\n', ["faults[1].segment = 3"]),
    "base is binary": (None, ["campaign.base", "not a text file"]),
    "chunk_size 0": (CAMPAIGN_BASE + "chunk_size = 0\n", ["campaign.chunk_size"]),
    "iterations 1e12 for every run": (CAMPAIGN_BASE + '[set]\n"simulation.iterations" = 1000000000000\n',
                                      ["simulation.iterations", "of memory"]),
    "a sweep of nothing": (CAMPAIGN_BASE + '[sweep]\n"flight.kcas" = []\n', ["sweep.flight.kcas"]),
    "master seed a word": (CAMPAIGN_BASE.replace("master_seed = 1", 'master_seed = "one"'),
                           ["campaign.master_seed"]),
}


@pytest.mark.parametrize("case", list(CAMPAIGN_CASES))
def test_named_bad_campaigns(tmp_path, case):
    text, words = CAMPAIGN_CASES[case]
    if text is None:
        (tmp_path / "base.bin").write_bytes(bytes(range(256)))
        text = CAMPAIGN_BASE.replace(str(PAPER), str(tmp_path / "base.bin"))
    camp = tmp_path / "c.toml"
    camp.write_text(text)
    refused(["campaign", camp, "-o", tmp_path / "out"], tmp_path, *words, family="named")


@pytest.fixture(scope="module")
def stored_campaign(tmp_path_factory):
    """A small finished linear campaign folder, to be edited by hand."""
    d = tmp_path_factory.mktemp("stored")
    camp = d / "c.toml"
    camp.write_text(CAMPAIGN_BASE + '[set]\n"simulation.iterations" = 300\n'
                    '[[faults]]\nkind = "none"\nruns = 2\n'
                    '[[faults]]\ntarget = "sensor"\ncomponent = "beta"\nkind = "bias"\n'
                    'magnitude = 0.1\nonset_s = 1.0\n')
    run_campaign(camp, d / "out", workers=1, progress=False)
    return d / "out"


def _cell(column: str, value: str):
    def edit(path: Path) -> None:
        import pandas as pd

        df = pd.read_csv(path, keep_default_na=False, dtype=str)
        df.loc[0, column] = value
        df.to_csv(path, index=False)
    return edit


REPORT_CASES = {
    "a status word": (_cell("status", "maybe"), ["row 1", "'status'"]),
    "an airspeed word": (_cell("kcas", "fast"), ["'kcas'", "finite"]),
    "an index word": (_cell("index", "x"), ["'index'"]),
    "a boolean word": (_cell("detected", "perhaps"), ["'detected'"]),
    "broken JSON": (_cell("thresholds", "{not json"), ["'thresholds'", "JSON object"]),
    "a twin of nothing": (_cell("twin_of", "r99999"), ["'twin_of'"]),
    "a column removed": (lambda p: p.write_text(p.read_text().replace("status,", "state,", 1)),
                         ["'status' is missing"]),
    "binary": (lambda p: p.write_bytes(b"\x00\xff" * 64), ["runs.csv", "cannot be read"]),
    "empty": (lambda p: p.write_bytes(b""), ["runs.csv", "cannot be read"]),
}


@pytest.mark.parametrize("case", list(REPORT_CASES))
def test_named_hand_edited_runs_csv(stored_campaign, tmp_path, case):
    edit, words = REPORT_CASES[case]
    folder = tmp_path / "edited"
    shutil.copytree(stored_campaign, folder)
    shutil.rmtree(folder / "aggregates")
    edit(folder / "runs.csv")
    refused(["report", folder, "--no-signature"], tmp_path, "runs.csv", *words, family="named")


@pytest.mark.parametrize("where", ["a file", "under /proc"])
def test_named_bad_report_outputs(stored_campaign, tmp_path, where):
    target = _file(tmp_path) if where == "a file" else Path("/proc/ftfc-report")
    refused(["report", stored_campaign, "-o", target, "--no-signature"], tmp_path,
            str(target), family="named")
    assert not (stored_campaign / "report").exists()


def test_the_real_entry_point(tmp_path):
    """Through ``python -m ftfc.cli``: status 2 and one stderr line, no traceback."""
    for argv in (["run", str(tmp_path / "missing.toml"), "-o", str(tmp_path / "o")],
                 ["run", str(PAPER), "-o", "/proc/x"], ["calibrate", str(PAPER), "--runs", "x"],
                 ["campaign", str(QUICK), "-o", str(tmp_path / "o"), "--scheduler", "inproc://x"]):
        proc = subprocess.run([sys.executable, "-m", "ftfc.cli", *argv], capture_output=True,
                              text=True, timeout=120)
        assert proc.returncode == 2 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("ftfc: error: ")
        COUNT["named"] += 1
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------- generated
INT64 = 2**63 - 1
bad_values = st.one_of(
    st.text(max_size=12),
    st.booleans(),
    st.integers(-INT64, INT64),
    st.sampled_from([0, -1, 1, 2**31, 2**53 + 1, INT64, -INT64]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, 1e-300, 1e300, -1e300, 1e308, math.inf, -math.inf, math.nan]),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(-1e3, 1e3), st.text(max_size=3)), max_size=4),
    st.dictionaries(st.text(max_size=5), st.integers(-3, 3), max_size=3),
    st.sampled_from(["", ".", "..", "../x", "/tmp", "a/b", "\x00", "{mach}", "nan"]),
)


def _scenario_doc(path: Path) -> dict:
    doc = tomllib.loads(path.read_text())
    if "base" in doc:
        doc["base"] = str((path.parent / doc["base"]).resolve())
    ev = doc.get("evaluation", {})
    if "thresholds_file" in ev:  # absolute, so the mutated copy elsewhere finds it
        ev["thresholds_file"] = str(path.parent / ev["thresholds_file"])
    return doc


SCENARIO_DOCS = {p.name: _scenario_doc(p) for p in
                 (PAPER, SCEN / "paper_actuator_fault.toml", B747, SCEN / "b747_beta_bias.toml",
                  SCEN / "b747_rudder_float.toml")}


@st.composite
def mutated_scenarios(draw) -> dict:
    doc = copy.deepcopy(SCENARIO_DOCS[draw(st.sampled_from(sorted(SCENARIO_DOCS)))])
    how = draw(st.sampled_from(["value", "value", "value", "unknown key", "remove", "not a table"]))
    section = draw(st.sampled_from(sorted(SCHEMA)))
    keys = sorted(SCHEMA[section])
    if section in TABLE_LISTS:
        items = doc.setdefault(section, [])
        if not items or draw(st.booleans()):
            items.append({"target": "sensor", "component": "beta", "kind": "bias", "onset_s": 1.0,
                          "amplitude_deg": 1.0, "channel": "rudder"}
                         if section == "faults" else {"kind": "step", "amplitude_deg": 1.0,
                                                      "channel": "rudder"})
            items[-1] = {k: v for k, v in items[-1].items() if k in SCHEMA[section]}
        table = items[draw(st.integers(0, len(items) - 1))]
    elif section == "":
        table = doc
        keys = [k for k in keys if k != "base"]
    else:
        table = doc.setdefault(section, {})
        if not isinstance(table, dict):
            table = doc[section] = {}
    if how == "value":
        table[draw(st.sampled_from(keys))] = draw(bad_values)
    elif how == "unknown key":
        table[draw(st.text(min_size=1, max_size=8))] = draw(bad_values)
    elif how == "remove":
        for key in ("name", "kind", "target", "component", "thresholds", "thresholds_file"):
            table.pop(key, None)
    else:
        doc[section or "simulation"] = draw(st.one_of(st.integers(), st.text(max_size=4)))
    return doc


def _is_valid(load, path: Path) -> bool:
    try:
        load(path)
    except FtfcError:
        return False
    return True


@settings(max_examples=200, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(doc=mutated_scenarios())
def test_generated_bad_scenarios(doc):
    with tempfile.TemporaryDirectory(prefix="ftfc-bad-") as tmp:
        tmp = Path(tmp)
        path = tmp / "s.toml"
        try:
            path.write_text(toml_dumps(doc))
        except UnicodeEncodeError:  # a lone surrogate from st.text(): not a file anyone writes
            assume(False)
        assume(not _is_valid(load_scenario, path))  # still valid: not a bad input, never flown
        line = refused(["run", path, "-o", tmp / "out"], tmp, family="generated scenario")
        assert str(path) in line  # the file is named


def _campaign_doc() -> dict:
    doc = tomllib.loads(QUICK.read_text())
    doc["campaign"]["base"] = str((QUICK.parent / doc["campaign"]["base"]).resolve())
    return doc


CAMPAIGN_DOC = _campaign_doc()
SCENARIO_KEYS = sorted(f"{s}.{k}" for s in SCHEMA if s and s not in TABLE_LISTS for k in SCHEMA[s])
CAMPAIGN_KEYS = ("name", "description", "base", "master_seed", "runs_per_point", "chunk_size", "twins")


@st.composite
def mutated_campaigns(draw) -> dict:
    doc = copy.deepcopy(CAMPAIGN_DOC)
    where = draw(st.sampled_from(["campaign", "set", "sweep", "faults", "monte_carlo", "top"]))
    value = draw(bad_values)
    if where == "campaign":
        doc["campaign"][draw(st.sampled_from(CAMPAIGN_KEYS + ("unknown",)))] = value
    elif where == "set":
        doc.setdefault("set", {})[draw(st.sampled_from(SCENARIO_KEYS))] = value
    elif where == "sweep":
        doc["sweep"] = {draw(st.sampled_from(SCENARIO_KEYS)): draw(st.one_of(
            st.lists(bad_values, max_size=3), bad_values))}
    elif where == "faults":
        case = doc["faults"][draw(st.integers(0, len(doc["faults"]) - 1))]
        case[draw(st.sampled_from(sorted(SCHEMA["faults"]) + ["runs", "size"]))] = value
    elif where == "monte_carlo":
        doc["monte_carlo"] = {draw(st.sampled_from(SCENARIO_KEYS + ["faults.0.onset_s"])): draw(
            st.one_of(bad_values, st.fixed_dictionaries(
                {draw(st.sampled_from(["uniform", "normal", "integers", "choice", "gauss"])):
                 st.lists(bad_values, max_size=3)})))}
    else:
        doc[draw(st.text(min_size=1, max_size=6))] = value
    return doc


def _plan(path: Path):
    return plan_campaign(load_campaign(path))


@settings(max_examples=150, derandomize=True, deadline=None,
          suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(doc=mutated_campaigns())
def test_generated_bad_campaigns(doc):
    with tempfile.TemporaryDirectory(prefix="ftfc-bad-") as tmp:
        tmp = Path(tmp)
        path = tmp / "c.toml"
        try:
            path.write_text(toml_dumps(doc))
        except UnicodeEncodeError:
            assume(False)
        assume(not _is_valid(_plan, path))  # still valid: not a bad input, never flown
        line = refused(["campaign", path, "-o", tmp / "out"], tmp, family="generated campaign")
        assert str(path) in line


def test_zz_count(capsys):
    """The number of bad inputs tried (the README states it); run last in this module."""
    total = sum(COUNT.values())
    with capsys.disabled():
        print(f"\nbad inputs tried: {total} ({dict(COUNT)})")
    assert total >= 300 or len(COUNT) < 3  # only when the whole module ran
