"""Argument types and helpers shared by the ``ftfc`` subcommands."""

from __future__ import annotations

import argparse
import math
import tomllib
from collections.abc import Sequence
from typing import Any

from ftfc.core.errors import ScenarioError

__all__ = ["positive_int", "positive_float", "finite_float", "parse_sets", "scenario_overrides"]


def positive_int(text: str) -> int:
    """A whole number >= 1, or an argparse error saying what was wrong."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} must be >= 1")
    return v


def positive_float(text: str) -> float:
    """A finite number > 0, or an argparse error saying what was wrong."""
    v = finite_float(text)
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{v:g} must be > 0")
    return v


def finite_float(text: str) -> float:
    """A finite number, or an argparse error saying what was wrong."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return v


def parse_sets(items: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs of ``--set`` with TOML values (a bare word is a string)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"--set {item!r}: write KEY=VALUE, e.g. flight.kcas=250")
        try:
            out[key.strip()] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key.strip()] = text
    return out


def scenario_overrides(sets: Sequence[str], duration: float | None) -> dict[str, Any]:
    """The scenario overrides of ``--set KEY=VALUE`` and ``--duration S``."""
    out = parse_sets(sets)
    if duration is not None:
        out["simulation.duration_s"] = duration
        out["simulation.iterations"] = None  # the duration decides the iterations
    return out
