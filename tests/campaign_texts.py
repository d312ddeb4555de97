"""Campaign files several tests fly: written once here."""

from __future__ import annotations

from pathlib import Path

B747 = Path(__file__).resolve().parents[1] / "scenarios" / "b747_nominal.toml"


def jsbsim_with_twins(name: str, master_seed: int = 11, duration_s: float = 2.0,
                      bias_deg: float = 2.0) -> str:
    """Two JSBSim runs of the nominal B747 with their linear twins: fault-free, and a roll-rate
    sensor bias of ``bias_deg`` from 1 s."""
    return f"""
[campaign]
name = "{name}"
base = "{B747}"
master_seed = {master_seed}
twins = true

[set]
"simulation.duration_s" = {duration_s}

[[faults]]
kind = "none"

[[faults]]
target = "sensor"
component = "p"
kind = "bias"
magnitude_deg = {bias_deg}
onset_s = 1.0
"""
