"""Tests of ftfc.report.report and the `ftfc report` / `ftfc compare` commands.

The reports only read stored results, so the tests first store some: a tiny linear-mode campaign
on the paper's model (two airspeeds, fault-free runs, two sensor-bias magnitudes, a float, a
hard-over that diverges and a fault on an output the model lacks, which errors), a 3 s JSBSim
campaign with linear twins, and one 20 s JSBSim comparison. The defining property of a report
is checked first: every table of the HTML is the table of ``report.json`` cell for cell (numbers
to the 4 significant digits the HTML prints), every figure is embedded as a PNG identical to
the file beside it, and nothing is fetched from outside. Then the numbers are checked against
the stored results they come from, computed independently here.

Under pytest-xdist the tests sharing a module fixture (the tiny campaign and the paper run; the
comparison) are one ``xdist_group`` each, so each fixture is built once, by one worker.
"""

from __future__ import annotations

import base64
import json
import math
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ftfc.experiment.campaign import run_campaign
from ftfc.cli.main import main
from ftfc.core.errors import ReportError
from ftfc.report.report import (
    FIGURES_DIR,
    HTML_NAME,
    JSON_NAME,
    build_report,
    campaign_report,
    compare_report,
    compare_scenario,
    magnitude_for_display,
    read_campaign,
    residual_floor,
    signal_mismatch,
)
from ftfc.experiment.results import read_run, write_run
from ftfc.experiment.scenarios import load_scenario
from campaign_texts import jsbsim_with_twins

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper_sensor_fault.toml"
PAPER_ACT = ROOT / "scenarios" / "paper_actuator_fault.toml"
AILERON_STUCK = ROOT / "scenarios" / "b747_aileron_stuck.toml"
B747 = ROOT / "scenarios" / "b747_nominal.toml"
BETA_BIAS = ROOT / "scenarios" / "b747_beta_bias.toml"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

TINY = f"""
[campaign]
name = "tiny-report"
base = "{PAPER}"
master_seed = 5
runs_per_point = 2

[set]
"simulation.iterations" = 800

[sweep]
"flight.kcas" = [250.0, 300.0]   # the paper's model ignores it: two cells of the envelope map

[[faults]]
kind = "none"
runs = 3

[[faults]]
target = "sensor"
component = ["beta", "p"]
kind = "bias"
magnitude = [0.002, 0.05]        # [rad]: below and well above the sensor threshold
onset_s = 4.0

[[faults]]
target = "actuator"
component = "aileron"
kind = "float"
onset_s = 4.0

[[faults]]
target = "actuator"              # the paper's actuators have no stop: a hard-over diverges
component = "aileron"
kind = "hardover"
magnitude = 1.0
onset_s = 4.0
runs = 1
"""


# ------------------------------------------------------------------------------- helpers
class _Html(HTMLParser):
    """Tables (by id: header cells, body rows), images, figure ids and outside references."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, dict] = {}
        self.images: list[dict] = []
        self.figure_ids: list[str] = []
        self.outside: list[str] = []
        self._table = None
        self._row = None
        self._cell = None
        self._in_head = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        for key in ("src", "href"):
            v = a.get(key) or ""
            if v.startswith(("http:", "https:", "//")) or (key == "src" and v and not v.startswith("data:")):
                self.outside.append(v)
        if tag in ("script", "link", "iframe"):
            self.outside.append(tag)
        if tag == "table":
            self._table = {"header": [], "rows": []}
            self.tables[a["id"]] = self._table
        elif tag == "thead":
            self._in_head = True
        elif tag == "tbody":
            self._in_head = False
        elif tag == "tr" and self._table is not None:
            self._row = []
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []
        elif tag == "img":
            self.images.append(a)
        elif tag == "figure":
            self.figure_ids.append(a.get("id", ""))

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            (self._table["header"] if self._in_head else self._table["rows"]).append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def parse(path: Path) -> _Html:
    p = _Html()
    p.feed(path.read_text(encoding="utf-8"))
    return p


def shown_equals(cell: str, value) -> bool:
    """A cell shows a JSON value: numbers to the 4 significant digits printed."""
    if value is None:
        return cell == "-"
    if isinstance(value, bool):
        return cell == ("yes" if value else "no")
    if isinstance(value, (int, float)):
        if math.isinf(value):
            return cell == ("inf" if value > 0 else "-inf")
        # numbers for people: no exponent between 1e-4 and 1e7, thousands separated
        if 1e-4 <= abs(value) < 1e7 and "e" in cell:
            return False
        # 4 significant digits: the printed number is within half a unit of the 4th digit
        return math.isclose(float(cell.replace(",", "")), value, rel_tol=5e-4, abs_tol=1e-300)
    return cell == str(value)


def check_report(folder: Path) -> tuple[dict, _Html]:
    """The defining properties of a report folder; returns its JSON and parsed HTML."""
    summary = json.loads((folder / JSON_NAME).read_text())
    page = parse(folder / HTML_NAME)
    assert not page.outside, f"the report refers to outside resources: {page.outside}"
    assert set(page.tables) == set(summary["tables"])
    for tid, t in summary["tables"].items():
        h = page.tables[tid]
        want = [f"{c} [{u}]" if u else c for c, u in zip(t["columns"], t["units"])]
        assert h["header"] == [want], tid
        if not t["rows"]:
            assert h["rows"] == [["(none)"]], tid
            continue
        assert len(h["rows"]) == len(t["rows"]), tid
        for row_html, row_json in zip(h["rows"], t["rows"]):
            assert len(row_html) == len(row_json), tid
            for cell, value in zip(row_html, row_json):
                assert shown_equals(cell, value), (tid, cell, value)
    # every figure embedded, identical to its PNG file, and named in the JSON
    assert [f"fig-{f['name']}" for f in summary["figures"]] == page.figure_ids
    assert len(page.images) == len(summary["figures"])
    for img, f in zip(page.images, summary["figures"]):
        assert img["src"].startswith("data:image/png;base64,")
        data = base64.b64decode(img["src"].split(",", 1)[1])
        assert data[:8] == PNG_MAGIC
        assert (folder / f["file"]).read_bytes() == data
        assert f["file"].startswith(FIGURES_DIR + "/")
    return summary, page


def table(summary: dict, tid: str) -> pd.DataFrame:
    t = summary["tables"][tid]
    return pd.DataFrame(t["rows"], columns=t["columns"])


# ------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("tiny")
    camp = d / "tiny.toml"
    camp.write_text(TINY)
    run_campaign(camp, d / "out", workers=1, progress=False)
    return d / "out"


@pytest.fixture(scope="module")
def tiny_report(tiny):
    return campaign_report(tiny)


# ------------------------------------------------------------------------------- campaign report
@pytest.mark.xdist_group("report_tiny")
def test_campaign_report_html_is_the_json(tiny_report):
    assert tiny_report.html == tiny_report.folder / HTML_NAME
    summary, page = check_report(tiny_report.folder)
    for tid in ("overview", "confusion_linear", "isolation_accuracy", "detection_delay_percentiles",
                "false_alarm_rate", "detectability", "by_flight_condition", "signature",
                "signature_conditions", "thresholds", "failed_runs", "wrong_verdicts"):
        assert tid in page.tables, tid
    names = {f["name"] for f in summary["figures"]}
    assert {"confusion_matrix", "detection_delays", "false_alarm_rate", "detectability",
            "envelope_maps", "signature"} <= names
    assert all(p.exists() and p.suffix == ".png" for p in tiny_report.figures)
    assert summary["format"] == "ftfc-report/1" and summary["kind"] == "campaign"


@pytest.mark.xdist_group("report_tiny")
def test_campaign_report_numbers_are_the_stored_ones(tiny, tiny_report):
    s = tiny_report.summary
    runs = pd.read_csv(tiny / "runs.csv", keep_default_na=False, na_values=[""])
    ok = runs[runs["status"] == "ok"]
    # the false-alarm rate and its interval are the stored aggregate's
    fa = pd.read_csv(tiny / "aggregates" / "false_alarm_rate.csv")
    shown = table(s, "false_alarm_rate")
    for col, agg in (("rate", "false_alarm_rate_per_h"), ("upper", "false_alarm_rate_upper_per_h"),
                     ("fault-free time at risk", "exposure_h")):
        assert shown[col].iloc[0] == pytest.approx(fa[agg].iloc[0], rel=1e-12)
    # the confusion matrix counts every ok run once
    cm = table(s, "confusion_linear")
    assert cm.drop(columns="true \\ isolated").to_numpy().sum() == len(ok)
    # detectability: counted here from the rows, per magnitude
    det = table(s, "detectability")
    mcol = "fault_magnitude_si" if "fault_magnitude_si" in ok else "fault_magnitude"
    for mag_rad in (0.002, 0.05):
        for comp in ("beta", "p"):  # per component, never pooled
            rows = ok[(ok["fault_class"] == "sensor") & (ok["fault_kind"] == "bias")
                      & (ok["fault_component"] == comp) & np.isclose(ok[mcol], mag_rad)]
            missed = int(rows["missed_detection"].astype(bool).sum())
            r = det[(det["class"] == "sensor") & (det["kind"] == "bias") & (det["component"] == comp)
                    & np.isclose(det["magnitude"], math.degrees(mag_rad))]
            assert len(r) == 1 and int(r["runs"].iloc[0]) == len(rows) == 4
            assert int(r["missed"].iloc[0]) == missed
    # a bias of 0.05 rad is never missed; the detectability curve falls with magnitude
    big = det[np.isclose(det["magnitude"], math.degrees(0.05))]
    small = det[np.isclose(det["magnitude"], math.degrees(0.002))]
    assert big["rate"].iloc[0] == 0.0 and small["rate"].iloc[0] >= big["rate"].iloc[0]
    # two flight conditions on the envelope map
    env = table(s, "by_flight_condition")
    assert sorted(env["airspeed (KCAS)"]) == [250.0, 300.0]
    assert s["headline"]["linear"]["runs"] == len(runs)


@pytest.mark.xdist_group("report_tiny")
def test_campaign_report_lists_failed_runs_with_reasons(tiny, tiny_report):
    failed = table(tiny_report.summary, "failed_runs")
    runs = pd.read_csv(tiny / "runs.csv", keep_default_na=False, na_values=[""])
    bad = runs[runs["status"] != "ok"]
    assert sorted(failed["run"]) == sorted(bad["run_id"])
    # (a fault on a component the model lacks, which made "error" rows here, is now refused
    # when the campaign is planned; the failed-run table lists every status that is not ok)
    assert set(failed["status"]) == {"diverged"}
    assert failed["reason"].str.len().min() > 0


@pytest.mark.xdist_group("report_tiny")
def test_signature_and_thresholds_sections(tiny_report):
    s = tiny_report.summary
    sig = table(s, "signature").set_index("fault \\ residual")
    # each residual of a bank is insensitive to its own fault (the defining zero of a UIO bank)
    for fault in sig.index:
        assert sig.loc[fault, fault] == 0.0
    assert (sig.to_numpy() >= 0).all()
    th = table(s, "thresholds")
    # the paper scenario gives its thresholds in the file: sensor 0.07, actuator 0.005
    used = dict(zip(th["residual"], th["threshold used"]))
    assert used["sensor:beta"] == pytest.approx(0.07) and used["actuator:aileron"] == pytest.approx(0.005)
    # where they came from: the design records stored with the campaign
    assert s["thresholds_origin"] and all(o["given_in_scenario"] == {"sensor": 0.07, "actuator": 0.005}
                                          for o in s["thresholds_origin"])
    assert (th["largest fault-free peak here"] < th["threshold used"]).all()


@pytest.mark.xdist_group("report_tiny")
def test_report_without_signature_and_to_another_folder(tiny, tmp_path):
    rep = campaign_report(tiny, tmp_path / "elsewhere", signature=False)
    assert rep.folder == tmp_path / "elsewhere" and rep.html.exists()
    assert "signature" not in rep.summary["tables"]
    check_report(rep.folder)


@pytest.mark.xdist_group("report_tiny")
def test_cli_report_prints_the_path(tiny, tmp_path, capsys):
    out = tmp_path / "cli"
    assert main(["report", str(tiny), "-o", str(out), "--no-signature"]) == 0
    text = capsys.readouterr().out
    assert str((out / HTML_NAME).resolve()) in text.splitlines()[-1]


def test_not_a_campaign_folder_is_a_one_line_error(tmp_path, capsys):
    with pytest.raises(ReportError, match="not a campaign folder"):
        read_campaign(tmp_path)
    assert main(["report", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ftfc: error:") and err.count("\n") == 1 and "no such folder" in err
    assert main(["report", str(tmp_path)]) == 2
    assert "neither a campaign folder" in capsys.readouterr().err


def test_numbers_are_formatted_for_people():
    from ftfc.report.tables import format_cell, format_time

    assert format_cell(30.066666666666666) == "30.07"
    assert format_cell(20000.0) == "20,000" and format_cell(1260) == "1,260"
    assert format_cell(0.0026) == "0.0026" and format_cell(0.005) == "0.005"
    assert format_cell(1.5e-7) == "1.5e-07" and format_cell(-0.0) == "0"
    assert format_cell(0.7833333333333333) == "0.7833" and format_cell(1234.5678) == "1,235"
    assert format_cell(float("nan")) == "-" and format_cell(None) == "-" and format_cell(True) == "yes"
    assert format_time(4.7, 0.01, by_step=True) == "4.7 s (step 470)"


@pytest.mark.xdist_group("report_tiny")
def test_campaign_report_new_sections(tiny, tiny_report):
    s = tiny_report.summary
    runs = pd.read_csv(tiny / "runs.csv", keep_default_na=False, na_values=[""])
    ok = runs[(runs["status"] == "ok") & (runs["fault_kind"] != "none")]
    # the delay table keeps the fault class: counted here per class and kind
    pct = table(s, "detection_delay_percentiles")
    for (c, k), g in ok.groupby(["fault_class", "fault_kind"]):
        r = pct[(pct["class"] == c) & (pct["kind"] == k)]
        assert len(r) == 1 and int(r["runs"].iloc[0]) == len(g)
        assert int(r["detected"].iloc[0]) == int(g["detected"].astype(bool).sum())
    # envelope rates per fault class and kind, accommodation per component, missed faults
    assert {"by_flight_condition_and_kind", "accommodation_by_component", "not_accommodated"} <= set(s["tables"])
    acc = table(s, "accommodation_by_component")
    assert set(zip(acc["class"], acc["component"])) == set(zip(ok["fault_class"], ok["fault_component"]))
    assert "accommodation" in {f["name"] for f in s["figures"]}
    # the summary paragraph says what was flown, the false alarms, the isolations and misses
    text = s["summary_text"]
    assert text.startswith(f"{len(runs)} runs") and "false alarm" in text and "missed" in text


def test_magnitudes_are_shown_in_degrees():
    assert magnitude_for_display("sensor", "bias", "beta", math.radians(5.0)) == \
        pytest.approx((5.0, "deg"))
    assert magnitude_for_display("sensor", "drift", "p", math.radians(2.0))[1] == "deg/s2"
    assert magnitude_for_display("actuator", "loe", "aileron", 0.5) == (0.5, "effectiveness left [-]")
    assert magnitude_for_display("actuator", "stuck", "rudder", 0.0) == (None, "")


# ------------------------------------------------------------------------------- JSBSim
def test_jsbsim_campaign_with_twins(tmp_path):
    pytest.importorskip("jsbsim")
    camp = tmp_path / "jsb.toml"
    camp.write_text(jsbsim_with_twins("jsb-twins", duration_s=3.0, bias_deg=3.0))
    run_campaign(camp, tmp_path / "out", workers=2, progress=False)
    rep = build_report(tmp_path / "out", signature=False)
    s, page = check_report(rep.folder)
    assert s["twins"]["pairs"] == 2
    agree = table(s, "twin_agreement")
    assert agree["pairs"].sum() == 2 and (agree["agree"] + agree["disagree"] == agree["pairs"]).all()
    assert len(table(s, "twin_disagreements")) == s["twins"]["disagree"]
    modes = table(s, "envelope_modes")
    assert modes["Mach"].iloc[0] == pytest.approx(0.651, abs=0.01)  # 300 KCAS at 20,000 ft
    assert "twin_verdicts" in {f["name"] for f in s["figures"]}
    # accommodation per component: the JSBSim runs recorded bank angle and surfaces, the
    # campaign's linear chunks bank angle and side-slip (kept per sample) and the tracking
    acc = table(s, "accommodation_by_component").set_index("mode")
    assert acc.loc["jsbsim", "worst bank"] > 0 and acc.loc["linear", "worst bank"] > 0
    assert pd.notna(acc.loc["linear", "median tracking excess / amplitude"])
    # the whole report again where jsbsim cannot be imported: the signature from the records
    s2 = _report_without_jsbsim(tmp_path / "out", tmp_path / "nojsb")
    assert "signature" in s2["tables"] and "envelope_modes" in s2["tables"]
    sig = table(s2, "signature").set_index("fault \\ residual")
    assert all(sig.loc[f, f] == 0.0 for f in sig.index)  # each residual blind to its own fault


@pytest.fixture(scope="module")
def compared(tmp_path_factory):
    pytest.importorskip("jsbsim")
    out = tmp_path_factory.mktemp("compare")
    sc = load_scenario(BETA_BIAS).with_overrides(
        {"simulation.duration_s": 20.0, "simulation.iterations": None, "faults.0.onset_s": 10.0})
    return out, compare_scenario(sc, out, figures=False)


@pytest.mark.xdist_group("report_compare")
def test_compare_writes_both_runs_and_the_report(compared):
    out, rep = compared
    assert rep.folder == out / "report"
    s, page = check_report(rep.folder)
    assert {"verdicts", "trim", "modes", "linear_model", "state_mismatch", "residual_mismatch",
            "residual_floor"} <= set(page.tables)
    assert {"states", "outputs", "residuals", "state_mismatch", "residual_floor", "timeline"} == \
        {f["name"] for f in s["figures"]}
    s_nl, ts_nl, tw_nl = read_run(out / "nonlinear")
    s_li, ts_li, tw_li = read_run(out / "linear")
    assert (s_nl["mode"], s_li["mode"]) == ("jsbsim", "linear")
    # twins: same sample time, length, seed and fault
    assert s_li["dt_s"] == pytest.approx(s_nl["dt_s"], rel=1e-12) and len(ts_li) == len(ts_nl)
    assert s_li["seed"] == s_nl["seed"] and s_li["fault"] == s_nl["fault"]
    # a 2 deg beta bias is found by both plants
    v = table(s, "verdicts").set_index("plant")
    assert (v["isolated"] == "beta").all()
    modes = set(table(s, "modes")["mode"])
    assert modes == {"dutch_roll", "roll", "spiral"}


@pytest.mark.xdist_group("report_compare")
def test_compare_numbers_recomputed_from_the_stored_series(compared):
    out, rep = compared
    s = rep.summary
    _, ts_nl, tw_nl = read_run(out / "nonlinear")
    _, ts_li, tw_li = read_run(out / "linear")
    thr = json.loads((out / "nonlinear" / "summary.json").read_text())["thresholds"]
    floor = table(s, "residual_floor").set_index("residual")
    for name, t in thr.items():
        col = f"res_{name}"
        assert floor.loc[name, "threshold"] == t
        assert floor.loc[name, "nonlinear peak"] == pytest.approx(tw_nl[col].max(), rel=1e-12)
        assert floor.loc[name, "linear RMS"] == pytest.approx(
            float(np.sqrt(np.mean(tw_li[col].to_numpy() ** 2))), rel=1e-12)
        # the design holds on the aircraft here: no fault-free residual reaches its threshold
        assert floor.loc[name, "nonlinear peak / threshold"] < 1.0
    mm = table(s, "state_mismatch").set_index("state")
    d = np.degrees(ts_nl["phi_rad"].to_numpy() - ts_li["phi_rad"].to_numpy())
    assert mm.loc["phi", "peak, with fault"] == pytest.approx(np.abs(d).max(), rel=1e-12)
    # the linear twin flies the same manoeuvre: the bank angles agree to well under a degree
    # (measured 0.24 deg peak over 40 s; turbulence and nonlinearity make the difference)
    assert mm.loc["phi", "peak, with fault"] < 1.0


@pytest.mark.xdist_group("report_compare")
def test_compare_report_rebuilds_from_the_folders(compared, tmp_path):
    out, rep = compared
    again = build_report(out, tmp_path / "again")
    assert again.summary["tables"] == rep.summary["tables"]


@pytest.mark.xdist_group("report_compare")
def test_compare_refuses_what_is_not_a_twin_pair(compared, tmp_path):
    out, _ = compared
    with pytest.raises(ReportError, match="second folder must hold the linear twin"):
        compare_report(out / "nonlinear", out / "nonlinear", tmp_path / "r")
    with pytest.raises(ReportError, match="not a run folder"):
        compare_report(tmp_path, out / "linear", tmp_path / "r")
    with pytest.raises(ReportError, match="JSBSim-mode scenario"):
        compare_scenario(load_scenario(PAPER), tmp_path / "c")  # refused before flying


def test_mismatch_and_floor_helpers_on_exact_series():
    t = np.arange(4) * 0.1
    a = pd.DataFrame({"time_s": t, "x_rad": [0.0, 1.0, -1.0, 0.0], "res_s:a": [0.0, 2.0, 0.0, 0.0]})
    b = pd.DataFrame({"time_s": t, "x_rad": [0.0, 0.0, 0.0, 0.0], "res_s:a": [0.0, 1.0, 0.0, 0.0]})
    m = signal_mismatch(a, b, ["x_rad"])["x_rad"]
    assert m["peak"] == 1.0 and m["rms"] == pytest.approx(math.sqrt(0.5))  # (1 + 1) / 4
    f = residual_floor(a, b, {"s:a": 4.0})["s:a"]
    assert (f["nonlinear_peak"], f["linear_peak"], f["peak_ratio"]) == (2.0, 1.0, 2.0)
    assert f["nonlinear_peak_over_threshold"] == 0.5 and f["linear_rms"] == 0.5
    with pytest.raises(ReportError, match="not in both"):
        signal_mismatch(a, b.drop(columns="x_rad"), ["x_rad"])


# ------------------------------------------------------------------------------- stored designs
@pytest.mark.xdist_group("report_tiny")
def test_campaign_stores_a_design_record_per_design(tiny):
    runs = pd.read_csv(tiny / "runs.csv", keep_default_na=False, na_values=[""])
    ids = set(runs["design_id"])
    assert "" not in ids and len(ids) == 2  # two airspeeds: two designs (same model, other raw)
    for did in ids:
        rec = json.loads((tiny / "designs" / f"{did}.json").read_text())
        assert rec["format"] == "ftfc-design-record/1" and rec["design_id"] == did
        sig = np.array(rec["signature"]["sensitive"])
        assert sig.shape == (6, 6) and not np.diag(sig).any()  # blind to its own fault
        assert rec["thresholds"]["sensor:beta"] == pytest.approx(0.07)
        assert rec["thresholds_origin"]["given_in_scenario"] == {"sensor": 0.07, "actuator": 0.005}
        assert rec["layout"]["segments"] == ["aileron_1", "aileron_2", "rudder_1", "rudder_2"]


def _report_without_jsbsim(folder: Path, out: Path, cli: bool = False) -> dict:
    """A report built in a process where ``import jsbsim`` fails: reports only read.

    ``cli``: through ``ftfc report`` (the command line) rather than ``build_report``.
    """
    import subprocess
    import sys

    call = ("from ftfc.cli.main import main\nrc = main(['report', sys.argv[1], '-o', sys.argv[2]])\n"
            if cli else "from ftfc.report.report import build_report\n"
            "build_report(sys.argv[1], sys.argv[2])\nrc = 0\n")
    code = ("import sys\nsys.modules['jsbsim'] = None  # import jsbsim raises ImportError\n"
            + call +
            "assert not any(m.startswith('ftfc.plant') or m.startswith('ftfc.loop') for m in sys.modules), "
            "sorted(m for m in sys.modules if m.startswith('ftfc.'))\nsys.exit(rc)\n")
    p = subprocess.run([sys.executable, "-c", code, str(folder), str(out)], capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out / JSON_NAME).read_text())


@pytest.mark.xdist_group("report_tiny")
def test_cli_report_where_jsbsim_cannot_be_imported(tiny, tmp_path):
    """``ftfc report`` of a campaign (through the command line, so the library path
    ``build_report`` is covered too) in a process where ``import jsbsim`` fails."""
    s = _report_without_jsbsim(tiny, tmp_path / "nojsb_cli", cli=True)
    assert "signature" in s["tables"] and s["kind"] == "campaign"


# ------------------------------------------------------------------------------- run report
@pytest.fixture(scope="module")
def paper_run(tmp_path_factory) -> Path:
    from ftfc.experiment.runner import run_scenario

    out = tmp_path_factory.mktemp("paper_run") / "act"
    write_run(run_scenario(load_scenario(PAPER_ACT)), out)
    return out


@pytest.fixture(scope="module")
def paper_report(paper_run):
    return build_report(paper_run)


@pytest.mark.xdist_group("report_tiny")
def test_run_report_of_a_linear_run(paper_run, paper_report):
    rep = paper_report
    assert rep.folder == paper_run / "report"
    s, page = check_report(rep.folder)
    assert s["kind"] == "run"
    assert {"events", "surface_usage", "residual_peaks", "accommodation_quality", "settings",
            "signature", "modes"} <= set(page.tables)
    assert {"timeline", "states", "surfaces", "monitors", "residuals", "counterfactual",
            "signature"} <= {f["name"] for f in s["figures"]}
    summary = json.loads((paper_run / "summary.json").read_text())
    ev = table(s, "events").set_index("event")
    assert ev.loc["fault onset", "time"] == pytest.approx(summary["fault_onset_time_s"])
    assert ev.loc["detected", "time"] == pytest.approx(summary["detected_time_s"])
    assert ev.loc["accommodated", "step"] == summary["accommodated_step"]
    use = table(s, "surface_usage").set_index("segment")
    assert use.loc["aileron_1", "faulty"] and not use.loc["aileron_2", "faulty"]
    # the counterfactual stored with a linear run: without accommodation phi drifts far from the
    # fault-free run (README: 0.8 rad), with it it stays close (measured 0.0113 rad over the window
    # from the onset, which includes the 0.06 s before the accommodation; bound 0.012 rad)
    q = table(s, "accommodation_quality").set_index("measure")
    dev = q.loc["largest bank difference from fault-free"]
    assert dev["not accommodated"] > 10 * dev["accommodated"]
    assert dev["accommodated"] < math.degrees(0.012) < math.degrees(0.8) < dev["not accommodated"]
    text = s["summary_text"]
    assert "aileron" in text and "Detected" in text and "30.066666" not in text


@pytest.mark.xdist_group("report_tiny")
def test_run_report_where_jsbsim_cannot_be_imported(paper_run, tmp_path):
    s = _report_without_jsbsim(paper_run, tmp_path / "nojsb")
    assert s["kind"] == "run" and "counterfactual" in {f["name"] for f in s["figures"]}


def test_jsbsim_run_report_shows_saturation_and_says_what_is_not_stored(tmp_path):
    pytest.importorskip("jsbsim")
    from ftfc.experiment.runner import run_scenario

    sc = load_scenario(AILERON_STUCK).with_overrides({"simulation.duration_s": 34.0,
                                                       "simulation.iterations": None})
    write_run(run_scenario(sc), tmp_path / "ail")
    rep = build_report(tmp_path / "ail")
    s, page = check_report(rep.folder)
    use = table(s, "surface_usage").set_index("segment")
    assert use.loc["aileron_1", "faulty"]
    # the healthy segment takes the whole channel after the redistribution and meets its stop
    assert use.loc["aileron_2", "time at its limit"] > 0.0
    html_text = (rep.folder / HTML_NAME).read_text()
    assert "not-accommodated counterfactual" in html_text and "JSBSim runs do not store it" in html_text
    assert "counterfactual" not in {f["name"] for f in s["figures"]}


# ------------------------------------------------------------------------------- in a browser
def _chromium() -> str | None:
    import shutil

    return shutil.which("chromium") or shutil.which("chromium-browser")


_CHECK = """<script>window.addEventListener("load", function () {
var imgs = document.images, bad = 0;
for (var i = 0; i < imgs.length; i++) { if (!imgs[i].complete || imgs[i].naturalWidth === 0) bad++; }
document.body.setAttribute("data-figures", imgs.length + " " + bad);
});</script>"""


def _browse(url: str, tmp: Path, *extra: str) -> tuple[str, list[dict]]:
    """Load ``url`` in headless chromium with networking blocked; the DOM after load and the
    requests the page itself started (from chromium's net log: initiator other than the
    browser's own background requests, which are 'not an origin')."""
    import shutil
    import subprocess

    ud = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    netlog = ud.with_suffix(".netlog.json")
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={ud}", f"--log-net-log={netlog}",
           # no route out even if a request slipped past: a dead proxy, no name resolution
           "--proxy-server=127.0.0.1:9", "--host-resolver-rules=MAP * ~NOTFOUND",
           "--virtual-time-budget=10000", *extra, url]
    if shutil.which("unshare") and subprocess.run(["unshare", "-n", "true"], capture_output=True).returncode == 0:
        cmd = ["unshare", "-n", *cmd]  # a network namespace with no interface at all
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    log = json.loads(netlog.read_text())
    names = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    page = [e["params"] for e in log["events"] if names.get(e["type"]) == "URL_REQUEST_START_JOB"
            and "url" in e.get("params", {}) and e["params"].get("initiator") != "not an origin"]
    return p.stdout, page


@pytest.fixture(scope="module")
def browser_reports(tiny_report, paper_report):
    if _chromium() is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium; .ci/run "
                    "installs it): the browser test needs a real headless browser")
    return [tiny_report, paper_report]


@pytest.mark.xdist_group("report_tiny")
def test_reports_refer_to_nothing_outside(browser_reports):
    import re

    for rep in browser_reports:
        text = rep.html.read_text(encoding="utf-8")
        assert not re.search(r"https?://|ftp://", text), rep.html
        assert not re.search(r"""(?:src|href)\s*=\s*["'](?!data:|#)""", text), rep.html
        assert not re.search(r"url\(|@import|<script|<link|<iframe", text), rep.html


@pytest.mark.xdist_group("report_tiny")
def test_reports_load_offline_in_chromium_and_every_figure_renders(browser_reports, tmp_path):
    # the detection works: a page with an outside image and style sheet shows both requests
    control_page = tmp_path / "control.html"
    control_page.write_text('<html><body><img src="http://example.invalid/x.png">'
                            '<link rel="stylesheet" href="https://example.invalid/a.css"></body></html>')
    _, requests = _browse(control_page.as_uri(), tmp_path, "--dump-dom")
    assert {r["url"] for r in requests} == {"http://example.invalid/x.png", "https://example.invalid/a.css"}
    for rep in browser_reports:
        # a copy with a checking script (the report itself has none): every image decoded
        probe = rep.folder / "probe.html"
        probe.write_text(rep.html.read_text(encoding="utf-8").replace("</body>", _CHECK + "</body>"),
                         encoding="utf-8")
        dom, requests = _browse(probe.as_uri(), tmp_path, "--dump-dom")
        assert requests == [], requests
        n = len(rep.summary["figures"])
        assert f'data-figures="{n} 0"' in dom, (rep.html, n)
        probe.unlink()


@pytest.mark.xdist_group("report_tiny")
def test_report_screenshot_is_not_blank(browser_reports, tmp_path):
    from matplotlib.image import imread

    for i, rep in enumerate(browser_reports):
        shot = tmp_path / f"shot{i}.png"
        _, requests = _browse(rep.html.as_uri(), tmp_path, f"--screenshot={shot}",
                              "--window-size=1280,2400", "--hide-scrollbars")
        assert requests == []
        img = imread(shot)[..., :3]
        assert img.shape[0] >= 2000 and img.shape[1] >= 1200
        # text, tables and figures: many pixels far from the white background, and variance
        dark = (img.mean(axis=2) < 0.8).mean()
        assert dark > 0.01 and img.std() > 0.05, (rep.html, dark, img.std())


@pytest.mark.xdist_group("report_tiny")
def test_a_folder_of_run_folders_is_a_one_line_error_naming_one(paper_run, capsys):
    assert main(["report", str(paper_run.parent)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ftfc: error:") and err.count("\n") == 1
    assert f"ftfc report {paper_run}" in err
