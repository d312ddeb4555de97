"""Command-line pieces of the reports (``ftfc report``, ``ftfc compare``): see :mod:`ftfc.report.report`.

``ftfc compare`` is the one report command that flies (a scenario and its linear twin, through
:func:`ftfc.report.compare_report.compare_scenario`); ``ftfc report`` only reads.

:func:`register_report` and :func:`register_compare` each add a sub-parser to the ``ftfc``
command's ``subparsers`` (``ftfc.cli.main.build_parser`` calls every ``register_*`` of this module)
and set ``func`` to a handler ``handler(args) -> int``. User errors are
:class:`ftfc.core.errors.FtfcError` subclasses; ``ftfc.cli.main`` prints their one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from ftfc.cli.types import positive_float, scenario_overrides
from ftfc.core.errors import ReportError, ScenarioError

__all__ = ["register_report", "register_compare", "report_command", "compare_command"]


def register_report(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc report``: the report of a stored campaign, comparison or run folder."""
    p = subparsers.add_parser(
        "report", help="write the HTML report of a campaign, comparison or run folder (never flies)",
        description="Read a stored result folder and write DIR/report/: report.html "
                    "(self-contained, figures embedded, opens offline), report.json (the tables "
                    "of the HTML, cell for cell) and figures/*.png. A campaign folder (ftfc "
                    "campaign FILE -o DIR): a summary, the confusion matrix, detection delays "
                    "per fault class and kind, false alarms per flight hour with their exact "
                    "interval, detectability per component, envelope maps per fault kind, "
                    "accommodation per component, the banks' fault signature table, the "
                    "thresholds and where they came from, the linear twins' verdicts, the failed "
                    "runs. A run folder (ftfc run SCENARIO -o DIR): states and outputs, every "
                    "actuator segment commanded against actual, the monitors, the residuals "
                    "zoomed on the decisions, the decision timeline, accommodation. A folder of "
                    "ftfc compare: that comparison's report. Reads stored results only: no "
                    "design, trim or flight (JSBSim need not be installed).",
        epilog="examples:\n  ftfc campaign scenarios/campaigns/quick.toml -o out/quick && "
               "ftfc report out/quick\n  ftfc run scenarios/b747_aileron_stuck.toml -o out/ail && "
               "ftfc report out/ail\n  ftfc report out/quick -o /tmp/quick-report --no-signature",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", metavar="DIR", help="campaign, run or ftfc compare folder")
    p.add_argument("-o", "--output", default=None, metavar="OUT",
                   help="report folder (default DIR/report)")
    p.add_argument("--no-signature", action="store_true",
                   help="leave out the fault signature table of a campaign report")
    p.set_defaults(func=report_command)
    return p


def register_compare(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc compare``: fly a JSBSim scenario and its linear twin, and compare them."""
    p = subparsers.add_parser(
        "compare", help="fly a JSBSim scenario and its linear twin and report the differences",
        description="Fly SCENARIO (JSBSim mode) and its linear twin (the B747 linearised at the "
                    "same trim point; same fault, seed, noise and manoeuvre; no turbulence), "
                    "each with its fault-free twin, store both run folders as DIR/nonlinear and "
                    "DIR/linear, then write DIR/report/ from those folders: states, outputs and "
                    "residual norms overlaid; their mismatch (RMS, peak); the fault-free "
                    "residual floor of each plant against the thresholds; detection and "
                    "isolation timelines; the linear model's modes and trim point. `ftfc report "
                    "DIR` rebuilds the report without flying.",
        epilog="example: ftfc compare scenarios/b747_beta_bias.toml -o out/compare_beta "
               "--duration 60")
    p.add_argument("scenario", help="JSBSim-mode scenario TOML file, e.g. scenarios/b747_beta_bias.toml")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="output folder (nonlinear/, linear/ and report/ are overwritten)")
    p.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="fly only S seconds (simulation.duration_s) instead of the scenario's")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, TOML value), e.g. --set flight.kcas=250")
    p.add_argument("--no-figures", action="store_true",
                   help="no per-run figures in the run folders (the report has its own)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=compare_command)
    return p


def report_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc report``."""
    from ftfc.experiment.outputs import check_folder
    from ftfc.report.report import build_report

    folder = Path(args.folder)
    is_compare = ((folder / "nonlinear" / "summary.json").exists()
                  and (folder / "linear" / "summary.json").exists())
    is_run = (folder / "summary.json").exists() and (folder / "timeseries.csv").exists()
    if (folder / "campaign.json").exists():
        _check_campaign_tables(folder)
    elif not (is_compare or is_run):
        # none of the folders a report is made of: its refusal, before anything is written
        build_report(args.folder, args.output, signature=not args.no_signature)
    check_folder(args.output if args.output is not None else folder / "report", "-o")
    t0 = time.monotonic()
    rep = build_report(args.folder, args.output, signature=not args.no_signature)
    _print(rep, time.monotonic() - t0)
    return 0


def _check_campaign_tables(folder: Path) -> None:
    """The stored tables of a campaign folder, readable and as the campaign wrote them (a
    hand-edited ``runs.csv`` is one line naming its row and column, not a traceback)."""
    import pandas as pd

    from ftfc.experiment.rowlog import read_rows
    from ftfc.experiment.rows import check_table

    for name in ("runs.csv", "twins.csv"):
        path = folder / name
        if not path.exists():
            continue
        try:
            df = pd.read_csv(path, keep_default_na=False, na_values=[""], dtype=str)
        except (OSError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
            raise ReportError(f"{path}: cannot be read as a table ({' '.join(str(exc).split())[:160]}); "
                              "was it edited by hand? Delete it to report from runs.jsonl, or fly "
                              "the campaign again") from None
        if name == "runs.csv":
            check_table(df, str(path))
    if not (folder / "runs.csv").exists():
        rows = read_rows(folder / "runs.jsonl")
        if rows:
            if not all(isinstance(r, dict) for r in rows):
                raise ReportError(f"{folder / 'runs.jsonl'}: a line is not a JSON object; fly the "
                                  "campaign again")
            check_table(pd.DataFrame(rows), str(folder / "runs.jsonl"))


def compare_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc compare``."""
    from ftfc.experiment.outputs import check_folder
    from ftfc.experiment.scenarios import check_flyable, load_scenario
    from ftfc.report.compare_report import compare_scenario

    sc = load_scenario(args.scenario)
    overrides = scenario_overrides(args.set, args.duration)
    if overrides:
        try:
            sc = sc.with_overrides(overrides)
        except ScenarioError as exc:
            raise ScenarioError(f"{exc} (from --set or --duration)") from None
    check_flyable(sc)
    if sc.mode != "jsbsim":
        raise ReportError(f"{args.scenario}: compare needs a JSBSim-mode scenario (mode = "
                          f"\"jsbsim\"), this one is {sc.mode!r}")
    out = Path(args.output)
    for sub in ("", "nonlinear", "linear", "report"):
        check_folder(out / sub if sub else out, "-o")
    t0 = time.monotonic()
    if not args.no_progress:
        print(f"ftfc compare: flying {sc.name} in JSBSim and its linear twin ({sc.n_steps * sc.dt_s:g} "
              "s of flight each, each with its fault-free twin), then the report ...",
              file=sys.stderr, flush=True)
    rep = compare_scenario(sc, args.output, figures=not args.no_figures)
    if not args.no_progress:
        print(f"ftfc compare: done in {time.monotonic() - t0:.1f} s", file=sys.stderr, flush=True)
    print(f"{sc.name}: flown in both modes -> {out / 'nonlinear'}, {out / 'linear'}")
    _print(rep, time.monotonic() - t0)
    return 0


def _print(rep, seconds: float) -> None:
    s = rep.summary
    if rep.summary.get("kind") == "run":
        print(f"  {s.get('summary_text', '')}")
    elif rep.summary.get("kind") == "campaign":
        for mode, h in (s.get("headline") or {}).items():
            frac = h.get("isolation_correct_fraction")
            pct = "-" if frac is None else f"{100 * frac:.1f} %"
            print(f"  {mode}: {h['runs']} runs ({h['ok']} ok), {h['false_alarms']} false alarms, "
                  f"{h['detected']}/{h['faulty_runs']} faults detected, {h['isolated_correctly']} "
                  f"isolated correctly ({pct})")
        tw = s.get("twins")
        if tw:
            print(f"  linear twins: verdicts agree in {tw['agree']} of {tw['pairs']} pairs")
    else:
        worst = s.get("residual_floor_worst")
        if worst:
            print(f"  fault-free residual floor (turbulence, linearisation error and actuator "
                  f"nonlinearity together): largest nonlinear peak / threshold "
                  f"{worst['nonlinear_peak_over_threshold']:.3g} ({worst['residual']})")
        from ftfc.report.tables import format_time

        for plant, v in (s.get("verdicts") or {}).items():
            print(f"  {plant}: detected at {format_time(v['detected after onset'])}, isolated "
                  f"{v['isolated']}")
    print(f"report ({len(rep.figures)} figures, {len(s.get('tables', {}))} tables, "
          f"{seconds:.1f} s): {rep.html.resolve()}")
