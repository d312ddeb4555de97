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
import time
from pathlib import Path
from typing import Any

from ftfc.cli.types import positive_float

from ftfc.core.errors import ReportError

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
    p.add_argument("--no-figures", action="store_true",
                   help="no per-run figures in the run folders (the report has its own)")
    p.set_defaults(func=compare_command)
    return p


def report_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc report``."""
    from ftfc.report.report import build_report

    t0 = time.monotonic()
    rep = build_report(args.folder, args.output, signature=not args.no_signature)
    _print(rep, time.monotonic() - t0)
    return 0


def compare_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc compare``."""
    from ftfc.report.compare_report import compare_scenario
    from ftfc.experiment.scenarios import load_scenario

    sc = load_scenario(args.scenario)
    if args.duration is not None:
        sc = sc.with_overrides({"simulation.duration_s": args.duration,
                                "simulation.iterations": None})
    if sc.mode != "jsbsim":
        raise ReportError(f"{args.scenario}: compare needs a JSBSim-mode scenario (mode = "
                          f"\"jsbsim\"), this one is {sc.mode!r}")
    t0 = time.monotonic()
    rep = compare_scenario(sc, args.output, figures=not args.no_figures)
    out = Path(args.output)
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
