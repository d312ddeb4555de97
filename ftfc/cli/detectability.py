"""``ftfc detectability DIR``: predicted against measured minimum detectable magnitudes.

Reads a finished campaign folder (a magnitude sweep such as
``scenarios/campaigns/detectability.toml``), predicts every fault of its plan from the design
(:mod:`ftfc.experiment.detectability`: the cached design and one noise-free linear flight of
the manoeuvre) and compares with the measured minimum of its rows; writes
``DIR/detectability/`` (which ``ftfc report DIR`` then shows) and prints the table.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

__all__ = ["register_detectability", "detectability_command", "format_comparison"]


def register_detectability(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc detectability``."""
    p = subparsers.add_parser(
        "detectability", help="predicted against measured minimum detectable fault magnitudes "
                              "of a campaign folder",
        description="Predict the minimum detectable magnitude of every fault of a campaign from "
                    "its design (fault-to-residual gains through the residual filter and "
                    "persistence, against the thresholds; a fault acting on a surface's motion "
                    "uses one noise-free linear flight of the manoeuvre) and compare it with the "
                    "measured one: the smallest swept magnitude from which every larger one is "
                    "detected in at least 95 %% of its runs. Writes DIR/detectability/ "
                    "(predicted.csv, comparison.csv, detectability.json), shown by ftfc report "
                    "DIR, and prints the table per plant and component.",
        epilog="example:\n  ftfc campaign scenarios/campaigns/detectability.toml -o "
               "out/detectability && ftfc detectability out/detectability",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("folder", metavar="DIR", help="finished campaign folder")
    p.set_defaults(func=detectability_command)
    return p


def _display(kind: str, component: str, size: float) -> tuple[str, str]:
    """A size for people: degrees (deg/s) for angles and rates, the loss for loe."""
    if size is None or (isinstance(size, float) and math.isnan(size)):
        return "n/a", ""
    if kind == "loe":
        return f"{size:.3g}", "loss 1-k"
    unit = "deg/s" if component in ("p", "r") else "deg"
    return f"{math.degrees(size):.3g}", unit


def format_comparison(comparison) -> list[str]:
    """The comparison as aligned text lines (one per plant and fault)."""
    head = (f"{'plant':7} {'fault':18} {'kind':5} {'unit':9} {'predicted':>9} {'measured':>17} "
            f"{'pred/meas':>9} {'within 1.5':>10}  residual")
    lines = [head]
    for _, r in comparison.iterrows():
        pv, unit = _display(r["fault_kind"], r["fault_component"], r.get("min_size"))
        mv, _ = _display(r["fault_kind"], r["fault_component"], r["measured_min_size"])
        lo, _ = _display(r["fault_kind"], r["fault_component"], r["largest_missed_size"])
        meas = {"bracketed": f"({lo}, {mv}]", "at or below sweep": f"<= {mv}",
                "above sweep": f"> {lo}"}[r["status"]]
        ratio = r.get("ratio_best_in_bracket")
        rs = "n/a" if ratio is None or not math.isfinite(float(ratio)) else f"{float(ratio):.2f}"
        lines.append(f"{r['mode']:7} {r['fault_class'] + ':' + r['fault_component']:18} "
                     f"{r['fault_kind']:5} {unit:9} {pv:>9} {meas:>17} {rs:>9} "
                     f"{_verdict(r):>10}  {r.get('residual', '')}")
    return lines


def _verdict(r) -> str:
    if bool(r.get("within_1_5")):
        return "yes"
    return "both none" if bool(r.get("agrees")) else "no"


def detectability_command(args: argparse.Namespace) -> int:
    from ftfc.experiment.detectability import campaign_detectability

    res = campaign_detectability(args.folder)
    for line in format_comparison(res["comparison"]):
        print(line)
    unsized = res["predicted"]
    if len(unsized) and "margin" in unsized:
        for _, r in unsized[unsized["margin"].notna()].iterrows():
            print(f"predicted {r['fault']} {r['kind']}: largest residual / threshold "
                  f"{r['margin']:.3g} ({'detected' if r['margin'] > 1 else 'not detected'})")
    print(f"  -> {res['folder']}")
    return 0
