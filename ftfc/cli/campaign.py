"""The campaign sub-commands of ``ftfc``: ``campaign`` and ``calibrate``.

:func:`register_campaign` and :func:`register_calibrate` each add a sub-parser to the ``ftfc``
command's ``subparsers`` (``ftfc.cli.main.build_parser`` calls every ``register_*`` of this module)
and set ``func`` to a handler ``handler(args) -> int``. User errors are
:class:`ftfc.core.errors.FtfcError` subclasses; ``ftfc.cli.main`` prints their one line and exits 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ftfc.cli.types import finite_float, parse_sets, positive_int
from ftfc.core.errors import CampaignError

__all__ = ["register_campaign", "register_calibrate", "campaign_command", "calibrate_command"]


def _executor_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="local worker processes (default: the number of cores; 1 = in this "
                        "process). Each process flies one task at a time: a chunk of linear runs "
                        "or one JSBSim run")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="fly on an existing Dask cluster instead (e.g. tcp://host:8786; needs "
                        "dask.distributed here and ftfc on the workers, files at the same paths; "
                        "start workers with --nthreads 1, JSBSim holds the GIL)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def register_campaign(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc campaign``: fly a campaign file into a results folder."""
    p = subparsers.add_parser(
        "campaign", help="fly a fault campaign (sweeps, fault cases, Monte Carlo) into a table",
        description="Expand a campaign file (base scenario, [sweep] grids, [[faults]] cases "
                    "including fault-free ones, [monte_carlo] draws, one master seed) and fly "
                    "every run: linear runs vectorised in fixed chunks, JSBSim runs one per "
                    "process. Rows are appended to OUT/runs.jsonl run by run; at the end "
                    "OUT/runs.csv, OUT/aggregates/*.csv and aggregates.json (confusion matrix, "
                    "delays, false alarms per flight hour, missed detections, isolation, per "
                    "flight condition) and OUT/campaign.json are written and a summary printed. "
                    "Serial, local-parallel and Dask give the same tables.",
        epilog="examples:\n  ftfc campaign scenarios/campaigns/quick.toml -o out/quick\n"
               "  ftfc campaign scenarios/campaigns/envelope.toml -o out/env --resume   "
               "(after a kill)\n  ftfc campaign scenarios/campaigns/envelope.toml -o out/env_cusum "
               "--set evaluation.cusum=true\n  ftfc campaign envelope.toml -o out/env --scheduler "
               "tcp://10.0.0.5:8786",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("campaign", help="campaign TOML file, e.g. scenarios/campaigns/quick.toml")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="results folder")
    p.add_argument("--resume", action="store_true",
                   help="finish the campaign already in DIR (after a crash or kill): fly only "
                        "the runs missing from DIR/runs.jsonl; refused if the campaign changed")
    p.add_argument("--plan", action="store_true",
                   help="only expand the campaign and print its size (runs per mode, tasks); "
                        "fly nothing")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a fixed override for every run, as a line of the file's [set] (TOML "
                        "value; it wins over the file's), e.g. --set evaluation.cusum=true: the "
                        "same runs and seeds with one key changed, for a paired comparison. Part "
                        "of the campaign: --resume needs the same --set")
    _executor_arguments(p)
    p.set_defaults(func=campaign_command)
    return p


def register_calibrate(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc calibrate``: thresholds from N seeded fault-free runs of a scenario."""
    p = subparsers.add_parser(
        "calibrate", help="per-residual thresholds from N seeded fault-free runs of a scenario",
        description="Fly N fault-free runs of SCENARIO (its faults dropped, nothing firing; seeds "
                    "derived from the scenario's seed), take each residual's peak over each run "
                    "and write the thresholds file (format ftfc-thresholds/1): by default MARGIN "
                    "x the largest peak, or with --false-alarm-per-hour the Gumbel quantile "
                    "that meets that false-alarm rate for the whole bank.",
        epilog="example: ftfc calibrate scenarios/b747_nominal.toml --runs 40 "
               "--false-alarm-per-hour 0.01")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--runs", type=positive_int, required=True, metavar="N",
                   help="number of fault-free runs (>= 30 for --false-alarm-per-hour)")
    p.add_argument("-o", "--output", default=None, metavar="FILE",
                   help="thresholds JSON file: a new file, or one written by ftfc (replaced). "
                        "Without -o: the scenario's evaluation.thresholds_file, and only if it "
                        "lies in the folder of the scenario file that names it (or below) and "
                        "is new or written by ftfc; anything else is refused")
    rule = p.add_mutually_exclusive_group()
    rule.add_argument("--margin", type=finite_float, default=None, metavar="M",
                      help="threshold = M x largest fault-free peak, M > 1 (default 1.5)")
    rule.add_argument("--false-alarm-per-hour", type=finite_float, default=None, metavar="R",
                      help="target false-alarm rate of the whole bank [1/h] > 0 (Gumbel fit; "
                           "needs --runs >= 30)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scenario key (dotted, TOML value), e.g. --set "
                        "flight.altitude_ft=5000 --set flight.kcas=200: calibrate at another "
                        "condition (into its own file when thresholds_file names the condition)")
    p.add_argument("--cusum", action="store_true",
                   help="calibrate the CUSUM decision levels (evaluation.cusum) into the existing "
                        "thresholds file instead: flies with its thresholds, accommodation off; "
                        "level = MARGIN x the largest fault-free CUSUM statistic")
    _executor_arguments(p)
    p.set_defaults(func=calibrate_command)
    return p


def campaign_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc campaign``."""
    from ftfc.experiment.campaign import load_campaign, plan_campaign, run_campaign
    from ftfc.experiment.execute import default_workers
    from ftfc.experiment.rows import summary_text

    from ftfc.experiment.execute import check_scheduler_address
    from ftfc.experiment.plan import MAX_RUNS, count_runs

    if args.scheduler and args.workers:
        raise CampaignError("give --workers (local processes) or --scheduler (Dask), not both")
    if args.scheduler:
        check_scheduler_address(args.scheduler)
    spec = load_campaign(args.campaign, overrides=parse_sets(args.set))
    n = count_runs(spec)
    if 20_000 < n <= MAX_RUNS:  # planning takes about 0.4 ms per run: say so before a long silence
        print(f"ftfc campaign: planning up to {n} runs ...", file=sys.stderr, flush=True)
    plan = plan_campaign(spec)
    e = plan.expansion
    modes = ", ".join(f"{n} {m}" for m, n in sorted(e["runs_by_mode"].items()))
    print(f"{spec.name}: {e['runs']} runs ({modes}; {e['fault_free_runs']} fault-free, "
          f"{e['twins']} linear twins) in {e['tasks']} tasks, master seed {spec.master_seed}")
    if args.plan:
        return 0
    if args.scheduler:
        _need_distributed()
    result = run_campaign(spec, args.output, workers=args.workers, scheduler=args.scheduler,
                          resume=args.resume, progress=not args.no_progress)
    executor = (f"Dask {args.scheduler}" if args.scheduler else
                f"{args.workers or default_workers()} local process(es)")
    print(summary_text(result.table, spec.name, result.wall_time_s, executor))
    if args.resume:
        print(f"  resumed: {result.flown} runs flown now, {len(result.table) - result.flown} were on disk")
    out = Path(args.output)
    print(f"-> {out / 'runs.csv'}, {out / 'aggregates'}/ (CSV, aggregates.json), "
          f"{out / 'campaign.json'}")
    return 0


def calibrate_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc calibrate``."""
    from ftfc.experiment.calibrate import calibrate

    from ftfc.experiment.execute import check_scheduler_address

    if args.scheduler and args.workers:
        raise CampaignError("give --workers (local processes) or --scheduler (Dask), not both")
    if args.scheduler:
        check_scheduler_address(args.scheduler)
        _need_distributed()
    th, path, table = calibrate(args.scenario, args.runs, margin=args.margin,
                                false_alarm_per_hour=args.false_alarm_per_hour,
                                output=args.output, workers=args.workers,
                                scheduler=args.scheduler, progress=not args.no_progress,
                                overrides=parse_sets(args.set), cusum=args.cusum)
    failed = int((table["status"] != "ok").sum())
    print(f"{args.scenario}: {th.n_runs} fault-free runs used ({failed} failed and left out), "
          f"method {th.method} {dict(th.parameters)}")
    width = max(len(n) for n in th.values)
    for name, value in th.values.items():
        peak = th.details.get(name, {}).get("max_peak", float("nan"))
        line = f"  {name:<{width}}  threshold {value:.6g}  (largest peak {peak:.6g})"
        if args.cusum:
            line += (f"  CUSUM level {th.cusum_levels[name]:.4g} s (largest "
                     f"{th.details[name]['cusum_max_peak_s']:.4g} s)")
        print(line)
    if th.conditions:
        print("  calibrated in " + ", ".join(f"{k} = {v}" for k, v in th.conditions.items()
                                             if not k.startswith("cusum_")))
    print(f"-> {path}")
    return 0


def _need_distributed() -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise CampaignError(
            "--scheduler needs dask.distributed, which is not installed; `pip install "
            "'dask[distributed]'` (or the ftfc extra 'cluster'), or run without --scheduler") from None

