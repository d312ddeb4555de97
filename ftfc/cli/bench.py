"""The ``ftfc bench`` sub-command: the speed benchmarks of issue #6 (:mod:`ftfc.bench.benchmarks`).

:func:`register_bench` adds the sub-parser to the ``ftfc`` command's ``subparsers`` and sets
``func`` to :func:`bench_command` (``handler(args) -> int``). A benchmark that misses its target
is reported in the table, not as an error: the exit status is 0 unless the benchmark could not
run (then :class:`ftfc.bench.benchmarks.BenchError`, printed by ``ftfc.cli.main`` as one line, status 2).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ftfc.cli.types import positive_float, positive_int

__all__ = ["register_bench", "bench_command"]


def register_bench(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc bench``: measure the speeds that matter and compare them with their targets."""
    from ftfc.bench.benchmarks import DEFAULT_SCENARIOS

    p = subparsers.add_parser(
        "bench", help="measure loop speed, batch throughput, campaign scaling and memory",
        description="Measure, in one run of this command (speeds as ratios within the run, "
                    "since machines are noisy), and print each against its target: "
                    "(1) JSBSim closed-loop steps/s over bare fdm.run() steps/s of the same "
                    "aircraft (>= 0.6), and the scheduled-design loop over the point-design "
                    "loop (>= 0.8); (2) vectorised linear runs/s of paper-model runs with "
                    "random faults (>= 10,000) and over a python-control per-run loop "
                    "(>= 50x), with the floating-point ceiling beside it; (3) speed-up of a "
                    "JSBSim campaign on 2 workers over 1, over the machine's own 2-process "
                    "ceiling, the median of back-to-back pairs of bare runs (>= 0.95); "
                    "(4) peak resident memory of a 10,000-run linear campaign (< 1 GB). "
                    "A missed target is reported in the table (exit status 0); -o writes the "
                    "table as JSON. Takes a few minutes with the default sizes.",
        epilog="examples:\n  ftfc bench -o bench.json\n  ftfc bench --only nonlinear linear\n"
               "  ftfc bench --linear-runs 200 --memory-runs 2000   (a quicker look)",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("-o", "--output", default=None, metavar="FILE",
                   help="write the results as JSON to FILE (machine, values, targets, met)")
    p.add_argument("--only", nargs="+",
                   choices=("nonlinear", "scheduled", "linear", "scaling", "memory"),
                   default=None, metavar="NAME",
                   help="run only these: nonlinear, scheduled, linear, scaling, memory (default all)")
    p.add_argument("--scenarios", default=str(DEFAULT_SCENARIOS), metavar="DIR",
                   help="folder of the shipped scenario files (default: %(default)s)")
    g = p.add_argument_group("sizes")
    g.add_argument("--jsbsim-duration", type=positive_float, default=60.0, metavar="S",
                   help="closed-loop flight per repeat [s of flight] (default %(default)s)")
    g.add_argument("--repeats", type=positive_int, default=5, metavar="N",
                   help="alternations of closed loop and bare fdm.run(); best of each "
                        "(default %(default)s)")
    g.add_argument("--linear-runs", type=positive_int, default=1000, metavar="N",
                   help="runs of the vectorised linear batch (default %(default)s)")
    g.add_argument("--linear-steps", type=positive_int, default=1000, metavar="N",
                   help="iterations per linear run (default %(default)s, the paper's)")
    g.add_argument("--baseline-runs", type=positive_int, default=10, metavar="N",
                   help="runs flown by the per-run baseline loop, scaled (default %(default)s)")
    g.add_argument("--scaling-runs", type=positive_int, default=500, metavar="N",
                   help="JSBSim runs of the 1-vs-2-worker campaign (default %(default)s)")
    g.add_argument("--scaling-duration", type=positive_float, default=30.0, metavar="S",
                   help="length of each of those runs [s of flight] (default %(default)s)")
    g.add_argument("--scaling-repeats", type=positive_int, default=2, metavar="N",
                   help="alternations of the 1- and 2-worker campaigns; best of each "
                        "(default %(default)s)")
    g.add_argument("--ceiling-steps", type=positive_int, default=100_000, metavar="N",
                   help="bare fdm.run() steps per process of each measurement of the "
                        "machine's 1-vs-2-process ceiling, three pairs per repeat "
                        "(default %(default)s)")
    g.add_argument("--memory-runs", type=positive_int, default=10_000, metavar="N",
                   help="runs of the linear memory campaign (default %(default)s)")
    g.add_argument("--memory-chunk-size", type=positive_int, default=1000, metavar="N",
                   help="linear runs per vectorised chunk in that campaign (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.set_defaults(func=bench_command)
    return p


def bench_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc bench``; returns the exit status."""
    from ftfc.bench.benchmarks import run_benchmarks

    def say(msg: str) -> None:
        if not args.quiet:
            print(f"ftfc bench: {msg}", file=sys.stderr, flush=True)

    result = run_benchmarks(
        scenarios=args.scenarios, only=args.only, jsbsim_duration_s=args.jsbsim_duration,
        repeats=args.repeats, linear_runs=args.linear_runs, linear_steps=args.linear_steps,
        baseline_runs=args.baseline_runs, scaling_runs=args.scaling_runs,
        scaling_repeats=args.scaling_repeats, ceiling_steps=args.ceiling_steps,
        scaling_duration_s=args.scaling_duration, memory_runs=args.memory_runs,
        memory_chunk_size=args.memory_chunk_size, output=args.output, stream=sys.stdout,
        progress=say)
    m = result["machine"]
    print(f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, numpy {m['numpy']}, "
          f"jsbsim {m['jsbsim']}; {result['wall_time_s']:.0f} s")
    if args.output:
        print(f"-> {args.output}")
    return 0
