"""The JSBSim sub-commands of ``ftfc``: ``trim`` and ``linearize``.

:func:`register_trim` and :func:`register_linearize` each add a sub-parser to the ``ftfc``
command's ``subparsers`` and set ``func`` to a handler ``handler(args) -> int`` (0 on success).
User errors are raised as :class:`ftfc.core.errors.FtfcError` subclasses; ``ftfc.cli.main`` prints
their one-line message and exits with status 2. Degrees appear only here, at the edge.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.core.errors import LinearisationError

# ftfc.plant.jsbsim (and so jsbsim) is imported in the handlers only: the ftfc command and its
# other subcommands (ftfc report) work where jsbsim cannot be imported.

__all__ = ["register_trim", "register_linearize", "trim_command", "linearize_command"]


def _condition_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--altitude-ft", type=float, required=True, metavar="H",
                   help="altitude above sea level [ft], 1000..45000")
    p.add_argument("--kcas", type=float, required=True, metavar="V",
                   help="calibrated airspeed [kt], 100..500")
    p.add_argument("--gamma-deg", type=float, default=0.0, metavar="G",
                   help="flight-path angle [deg], -10..10 (default 0, level flight)")


def register_trim(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc trim``: trim the JSBSim B747 at a flight condition and print the state."""
    p = subparsers.add_parser(
        "trim", help="trim the JSBSim B747 at a flight condition and print the trimmed state",
        description="Trim the JSBSim B747 (installed jsbsim package, composed with ftfc's flight "
                    "control system) in steady wings-level flight with the gear up, check the "
                    "trimmed state, and print it (angles in degrees).",
        epilog="example: ftfc trim --altitude-ft 20000 --kcas 300")
    _condition_arguments(p)
    p.set_defaults(func=trim_command)
    return p


def register_linearize(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``ftfc linearize``: lateral linear model about a trim point, written to a file."""
    p = subparsers.add_parser(
        "linearize", help="lateral linear model [beta, p, r, phi] of the JSBSim B747, to .mat/.npz",
        description="Trim the JSBSim B747 and linearise its lateral dynamics by central "
                    "differences: states beta [rad], p [rad/s], r [rad/s], phi [rad]; inputs "
                    "aileron and rudder [rad of effective deflection]; C = I. The model is "
                    "cross-checked against JSBSim's FGLinearization; the largest deviation is "
                    "printed and stored with the model.",
        epilog="example: ftfc linearize --altitude-ft 20000 --kcas 300 --yaw-damper off -o lat.mat")
    _condition_arguments(p)
    p.add_argument("--yaw-damper", choices=("on", "off"), default="off",
                   help="stock yaw damper engaged (default off: the design model)")
    p.add_argument("--segments", type=int, default=None, metavar="N",
                   help="actuator segments per lateral channel (default: the manifest's, 2); "
                        "the healthy model does not depend on it")
    p.add_argument("-o", "--output", required=True, metavar="FILE",
                   help="output file, .mat (MATLAB) or .npz (NumPy)")
    p.set_defaults(func=linearize_command)
    return p


def _clean(x: float, digits: int) -> float:
    """``x`` with values below the printed precision shown as 0 (no "-0.0000")."""
    return 0.0 if abs(x) < 0.5 * 10.0**-digits else x


def _condition(args: argparse.Namespace):
    from ftfc.plant.jsbsim.trim import FlightCondition

    return FlightCondition(args.altitude_ft, args.kcas, getattr(args, "gamma_deg", 0.0))


def trim_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc trim``."""
    from ftfc.plant.jsbsim.aircraft import compose_aircraft
    from ftfc.plant.jsbsim.trim import trim

    cond = _condition(args)
    fdm = compose_aircraft().load()
    tp = trim(fdm, cond)
    def d(x: float) -> float:
        return _clean(math.degrees(x), 4)

    rows = [
        ("altitude", f"{cond.altitude_ft:.0f}", "ft"),
        ("calibrated airspeed", f"{cond.kcas:.1f}", "kt"),
        ("flight-path angle", f"{cond.gamma_deg:.2f}", "deg"),
        ("Mach", f"{tp.mach:.4f}", "-"),
        ("true airspeed", f"{tp.vt_fps:.2f}", "ft/s"),
        ("dynamic pressure", f"{tp.qbar_psf:.2f}", "lbf/ft^2"),
        ("angle of attack", f"{d(tp.alpha_rad):.4f}", "deg"),
        ("pitch attitude", f"{d(tp.theta_rad):.4f}", "deg"),
        ("sideslip", f"{d(tp.beta_rad):.4f}", "deg"),
        ("bank", f"{d(tp.phi_rad):.4f}", "deg"),
        ("throttle (each engine)", f"{tp.throttle:.4f}", "0..1"),
        ("pitch trim command", f"{tp.pitch_trim_cmd_norm:.4f}", "-1..1"),
        ("elevator", f"{d(tp.elevator_rad):.4f}", "deg"),
        ("aileron (effective)", f"{d(tp.aileron_rad):.4f}", "deg"),
        ("rudder (effective)", f"{d(tp.rudder_rad):.4f}", "deg"),
        ("largest residual acceleration", f"{tp.residual_accel_ft_s2:.2e}", "ft/s^2"),
        ("largest residual angular acceleration", f"{tp.residual_angular_accel_rad_s2:.2e}",
         "rad/s^2"),
    ]
    print(f"trimmed JSBSim B747 at {cond}, gear up")
    w = max(len(r[0]) for r in rows)
    for name, value, unit in rows:
        print(f"  {name:<{w}}  {value:>12}  [{unit}]")
    return 0


def _matrix(name: str, M: np.ndarray, rows: tuple[str, ...], cols: tuple[str, ...]) -> str:
    head = f"  {name:<6}" + "".join(f"{c:>11}" for c in cols)
    lines = [head] + [f"  {r:<6}" + "".join(f"{_clean(v, 5):11.5f}" for v in M[i]) for i, r in enumerate(rows)]
    return "\n".join(lines)


def linearize_command(args: argparse.Namespace) -> int:
    """Handler of ``ftfc linearize``."""
    from ftfc.plant.jsbsim.linearise import linearise_lateral

    out = Path(args.output)
    if out.suffix not in (".mat", ".npz"):
        raise LinearisationError(f"output file {out} has suffix {out.suffix!r}; use .mat or .npz")
    if not out.parent.exists():
        raise LinearisationError(f"output folder {out.parent} does not exist; create it first")
    segs = None
    if args.segments is not None:
        segs = {"aileron": args.segments, "rudder": args.segments}
    cond = _condition(args)
    m = linearise_lateral(cond, yaw_damper=args.yaw_damper == "on", segments=segs)
    info = m.info
    extra = {
        "fglinearization_A": info["fglinearization_A"],
        "fglinearization_B": info["fglinearization_B"],
        "fglinearization_max_abs_dev_A": np.array(info["fglinearization_max_abs_dev_A"]),
        "fglinearization_max_abs_dev_B": np.array(info["fglinearization_max_abs_dev_B"]),
        "yaw_damper": np.array(1.0 if info["yaw_damper"] else 0.0),
        "jsbsim_version": np.array(info["jsbsim_version"]),
        "aircraft_key": np.array(info["aircraft_key"]),
    }
    m.save(out, extra=extra)
    units_x = tuple(f"{n}[{u}]" for n, u in zip(m.state_names, m.state_units))
    units_u = tuple(f"{n}[{u}]" for n, u in zip(m.input_names, m.input_units))
    print(m.name)
    print("  x' = A x + B u, y = x;  x =", ", ".join(units_x), "; u =", ", ".join(units_u))
    print(_matrix("A", m.A, m.state_names, m.state_names))
    print(_matrix("B", m.B, m.state_names, m.input_names))
    for mode, v in m.lateral_modes().items():
        im = f" +/- {v['imag_rad_s']:.4f}j" if v["imag_rad_s"] else ""
        print(f"  {mode:<10} {v['real_1_s']:+.4f}{im} [1/s]")
    print(f"  FGLinearization cross-check: max |dA| = {info['fglinearization_max_abs_dev_A']:.2e}, "
          f"max |dB| = {info['fglinearization_max_abs_dev_B']:.2e}")
    print(f"wrote {out}")
    return 0
