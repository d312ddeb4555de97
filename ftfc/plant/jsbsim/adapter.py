"""The one place where ftfc talks to JSBSim.

Only this module imports :mod:`jsbsim`. It

* creates flight dynamics models (FDMs) quietly: ``JSBSIM_DEBUG=0`` is set before the first
  ``FGFDMExec`` exists, and JSBSim's log records go to a :class:`LogCapture` (an
  ``jsbsim.FGLogger`` subclass) instead of stdout, so they can be quoted in ftfc's errors;
* declares every JSBSim property ftfc reads or writes, once, with its unit (:class:`Prop`
  constants below and :class:`PropTemplate` for the per-segment properties of our own FCS);
* offers property-node getters and setters (``get_property_manager().get_node(name)``) for hot
  loops, and thin wrappers of run_ic, trim and ``FGLinearization`` that turn JSBSim's exceptions
  and quirks into plain return values (the callers raise ftfc's named errors).

JSBSim quirks handled here (measured on jsbsim 1.3.3, see ``JSBSIM_NOTES.md``):
``FGLinearization`` leaves the time step at 0, so :func:`fg_linearization` restores it; a failed
trim raises ``jsbsim.TrimFailureError``, which :func:`do_trim` turns into ``(False, messages)``.
"""

from __future__ import annotations

import os

os.environ.setdefault("JSBSIM_DEBUG", "0")  # must precede the first FGFDMExec (banner otherwise)
if os.environ["JSBSIM_DEBUG"] != "0":  # a user's own setting would print to stdout: override it
    os.environ["JSBSIM_DEBUG"] = "0"

import collections
import functools
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import jsbsim
import numpy as np

__all__ = [
    "Prop",
    "PropTemplate",
    "LogCapture",
    "LOG",
    "FDM",
    "JSBSIM_VERSION",
    "root_dir",
    "stock_aircraft_xml",
    "new_fdm",
    "load_stock",
    "load_composed",
    "getter",
    "setter",
    "get",
    "put",
    "has_property",
    "run_ic",
    "do_trim",
    "fg_linearization",
    "STOCK_NORM_TO_RAD",
    # property declarations
    "SIM_TIME", "SIM_DT", "RANDOM_SEED", "ATMOSPHERE_SEED",
    "IC_ALTITUDE", "IC_VC", "IC_VT", "IC_GAMMA", "IC_PSI", "IC_ALPHA", "IC_BETA", "IC_THETA",
    "IC_PHI", "IC_P", "IC_Q", "IC_R", "IC_U", "IC_V", "IC_W", "IC_TERRAIN",
    "ALTITUDE", "ALTITUDE_AGL", "VC", "VT", "MACH", "QBAR", "ALPHA", "BETA", "THETA", "PHI", "PSI",
    "P", "Q", "R", "P_AERO", "R_AERO", "U", "V", "W", "UDOT", "VDOT", "WDOT", "PDOT", "QDOT",
    "RDOT", "PHIDOT", "BETADOT", "HDOT", "N_PROP", "THRUST_YAW_MOMENT", "MEASURED_INPUTS", "cut_engine",
    "AILERON_CMD_NORM", "ROLL_TRIM_CMD_NORM", "ELEVATOR_CMD_NORM", "PITCH_TRIM_CMD_NORM",
    "RUDDER_CMD_NORM", "YAW_TRIM_CMD_NORM", "LEFT_AILERON_POS", "RIGHT_AILERON_POS",
    "RUDDER_POS", "ELEVATOR_POS", "FLAP_CMD_NORM", "FLAP_POS_DEG", "SPEEDBRAKE_CMD_NORM",
    "SPEEDBRAKE_POS_NORM", "GEAR_CMD_NORM", "GEAR_POS_NORM", "GEAR_WOW", "SET_RUNNING",
    "THROTTLE_CMD", "N_ENGINES_MAX", "THROTTLE_POS", "ENGINE_THRUST", "ENGINE_N1", "ENGINE_N2",
    "ENGINE_FUEL_FLOW", "ENGINE_RUNNING", "ACTIVE_ENGINE", "CUTOFF_CMD",
    "TURB_TYPE", "TURB_SEVERITY", "TURB_WINDSPEED_20FT", "TURB_GUST_NED",
    "FTFC_AILERON_CMD", "FTFC_RUDDER_CMD", "FTFC_ELEVATOR_CMD", "FTFC_YAW_DAMPER_ENGAGE",
    "FTFC_CHANNEL_STOCK", "FTFC_CHANNEL_CMD", "FTFC_CHANNEL_EFFECTIVE",
    "SEG_ALLOCATION", "SEG_BIAS", "SEG_EFFECTIVENESS", "SEG_COMMAND", "SEG_ACTUATOR",
    "SEG_OUTPUT", "SEG_FAIL_ZERO", "SEG_FAIL_STUCK", "SEG_FAIL_HARDOVER",
]

JSBSIM_VERSION: str = jsbsim.__version__
#: The JSBSim FDM type, for annotations elsewhere (they must not import jsbsim).
FDM = jsbsim.FGFDMExec
#: Stock B747: one unit of a normalised aileron/rudder command is this many rad of surface.
STOCK_NORM_TO_RAD = 0.35


# -- property declarations -------------------------------------------------------------------
@dataclass(frozen=True)
class Prop:
    """A JSBSim property with its unit.

    Parameters
    ----------
    name : str
        The JSBSim property path.
    unit : str
        Unit of its value (``"rad"``, ``"ft"``, ``"-"`` for dimensionless or flags).
    doc : str
        What it is, in a few words.
    """

    name: str
    unit: str
    doc: str = ""

    def __str__(self) -> str:
        return self.name


@dataclass(frozen=True)
class PropTemplate:
    """A family of properties of our FCS, e.g. one per actuator segment.

    ``format(channel="aileron", k=1)`` gives the :class:`Prop` of segment 1 of the aileron.
    """

    pattern: str
    unit: str
    doc: str = ""

    def format(self, **fields: Any) -> Prop:
        """The property for these fields (``channel``, ``k``)."""
        return Prop(self.pattern.format(**fields), self.unit, self.doc)


# simulation
SIM_TIME = Prop("simulation/sim-time-sec", "s", "simulation time")
SIM_DT = Prop("simulation/dt", "s", "integration time step")
RANDOM_SEED = Prop("simulation/randomseed", "-", "seed of turbulence (per FDM instance)")
ATMOSPHERE_SEED = Prop("atmosphere/randomseed", "-",
                       "also reseeds the turbulence when written (measured: the last write wins)")
# initial conditions
IC_ALTITUDE = Prop("ic/h-sl-ft", "ft", "initial altitude above sea level")
IC_VC = Prop("ic/vc-kts", "kt", "initial calibrated airspeed")
IC_VT = Prop("ic/vt-fps", "ft/s", "initial true airspeed")
IC_GAMMA = Prop("ic/gamma-rad", "rad", "initial flight-path angle")
IC_PSI = Prop("ic/psi-true-rad", "rad", "initial true heading")
IC_ALPHA = Prop("ic/alpha-rad", "rad", "initial angle of attack")
IC_BETA = Prop("ic/beta-rad", "rad", "initial sideslip")
IC_THETA = Prop("ic/theta-rad", "rad", "initial pitch attitude")
IC_PHI = Prop("ic/phi-rad", "rad", "initial bank angle")
IC_P = Prop("ic/p-rad_sec", "rad/s", "initial body roll rate")
IC_Q = Prop("ic/q-rad_sec", "rad/s", "initial body pitch rate")
IC_R = Prop("ic/r-rad_sec", "rad/s", "initial body yaw rate")
IC_U = Prop("ic/u-fps", "ft/s", "initial body x velocity")
IC_V = Prop("ic/v-fps", "ft/s", "initial body y velocity")
IC_W = Prop("ic/w-fps", "ft/s", "initial body z velocity")
IC_TERRAIN = Prop("ic/terrain-elevation-ft", "ft", "terrain elevation")
# state and its derivatives
ALTITUDE = Prop("position/h-sl-ft", "ft", "altitude above sea level")
ALTITUDE_AGL = Prop("position/h-agl-ft", "ft", "altitude above ground")
VC = Prop("velocities/vc-kts", "kt", "calibrated airspeed")
VT = Prop("velocities/vt-fps", "ft/s", "true airspeed")
MACH = Prop("velocities/mach", "-", "Mach number")
QBAR = Prop("aero/qbar-psf", "lbf/ft^2", "dynamic pressure")
ALPHA = Prop("aero/alpha-rad", "rad", "angle of attack")
BETA = Prop("aero/beta-rad", "rad", "sideslip angle")
THETA = Prop("attitude/theta-rad", "rad", "pitch attitude")
PHI = Prop("attitude/phi-rad", "rad", "bank angle")
PSI = Prop("attitude/psi-rad", "rad", "heading")
P = Prop("velocities/p-rad_sec", "rad/s", "body roll rate")
Q = Prop("velocities/q-rad_sec", "rad/s", "body pitch rate")
R = Prop("velocities/r-rad_sec", "rad/s", "body yaw rate")
P_AERO = Prop("velocities/p-aero-rad_sec", "rad/s", "roll rate relative to the air")
R_AERO = Prop("velocities/r-aero-rad_sec", "rad/s", "yaw rate relative to the air")
U = Prop("velocities/u-fps", "ft/s", "body x velocity")
V = Prop("velocities/v-fps", "ft/s", "body y velocity")
W = Prop("velocities/w-fps", "ft/s", "body z velocity")
UDOT = Prop("accelerations/udot-ft_sec2", "ft/s^2", "body x acceleration")
VDOT = Prop("accelerations/vdot-ft_sec2", "ft/s^2", "body y acceleration")
WDOT = Prop("accelerations/wdot-ft_sec2", "ft/s^2", "body z acceleration")
PDOT = Prop("accelerations/pdot-rad_sec2", "rad/s^2", "roll acceleration")
QDOT = Prop("accelerations/qdot-rad_sec2", "rad/s^2", "pitch acceleration")
RDOT = Prop("accelerations/rdot-rad_sec2", "rad/s^2", "yaw acceleration")
N_PROP = Prop("moments/n-prop-lbsft", "lbf*ft",
              "yaw moment of the engines' thrust about the CG, body axes (0 with symmetric thrust)")


def cut_engine(fdm: jsbsim.FGFDMExec, k: int) -> None:
    """Shut the fuel of engine ``k`` (from 0) off: its thrust is 0 from the next frame, no
    relight. The cutoff command acts on the active engine only; -1 afterwards is "all" again,
    which reads back as the AND over the engines (0) and writes nothing."""
    put(fdm, ACTIVE_ENGINE, k)
    put(fdm, CUTOFF_CMD, 1)
    put(fdm, ACTIVE_ENGINE, -1)


#: The measured inputs a linear model of the aircraft may have (``LinearModel.B_measured``), by
#: name, and the property the plant reads each one from.
THRUST_YAW_MOMENT = "thrust_yaw_moment"
MEASURED_INPUTS = {THRUST_YAW_MOMENT: N_PROP}
PHIDOT = Prop("velocities/phidot-rad_sec", "rad/s", "bank-angle rate")
BETADOT = Prop("aero/betadot-rad_sec", "rad/s", "sideslip rate")
HDOT = Prop("velocities/h-dot-fps", "ft/s", "climb rate")
# stock flight-control inputs (FGLinearization perturbs these) and surface positions
AILERON_CMD_NORM = Prop("fcs/aileron-cmd-norm", "-", "stock aileron command, -1..1")
ROLL_TRIM_CMD_NORM = Prop("fcs/roll-trim-cmd-norm", "-", "roll trim, -1..1")
ELEVATOR_CMD_NORM = Prop("fcs/elevator-cmd-norm", "-", "stock elevator command, -1..1")
PITCH_TRIM_CMD_NORM = Prop("fcs/pitch-trim-cmd-norm", "-", "pitch trim (trim writes it), -1..1")
RUDDER_CMD_NORM = Prop("fcs/rudder-cmd-norm", "-", "stock rudder command, -1..1")
YAW_TRIM_CMD_NORM = Prop("fcs/yaw-trim-cmd-norm", "-", "yaw trim, -1..1")
LEFT_AILERON_POS = Prop("fcs/left-aileron-pos-rad", "rad", "effective aileron; the roll table reads it")
RIGHT_AILERON_POS = Prop("fcs/right-aileron-pos-rad", "rad", "minus the effective aileron")
RUDDER_POS = Prop("fcs/rudder-pos-rad", "rad", "effective rudder; the yaw table reads it")
ELEVATOR_POS = Prop("fcs/elevator-pos-rad", "rad", "elevator; the pitch table reads it")
FLAP_CMD_NORM = Prop("fcs/flap-cmd-norm", "-", "flap command")
FLAP_POS_DEG = Prop("fcs/flap-pos-deg", "deg", "flap position; the lift/drag tables read it")
SPEEDBRAKE_CMD_NORM = Prop("fcs/speedbrake-cmd-norm", "-", "speedbrake command")
SPEEDBRAKE_POS_NORM = Prop("fcs/speedbrake-pos-norm", "-", "speedbrake position; drag reads it")
GEAR_CMD_NORM = Prop("gear/gear-cmd-norm", "-", "gear command, 0 up, 1 down (stock default 1)")
GEAR_POS_NORM = Prop("gear/gear-pos-norm", "-", "gear position, 0 up; the drag table reads it")
GEAR_WOW = PropTemplate("gear/unit[{k}]/WOW", "-", "weight on wheels of gear unit k")
SET_RUNNING = Prop("propulsion/set-running", "-", "-1 starts all engines")
THROTTLE_CMD = PropTemplate("fcs/throttle-cmd-norm[{k}]", "-", "throttle command of engine k, 0..1")
N_ENGINES_MAX = 16
# engines (measured on the B747's four GE CF6-80C2 turbines, jsbsim 1.3.3; see plant.py): the
# FCS copies each throttle command to its position every frame (no FCS component needed), the
# steady thrust is idle + (max - idle) * throttle^2 (0.6 -> 0.9 at 20,000 ft / 300 KCAS: 11,336
# -> 25,627 lbf, x 2.26), reached through a rate-limited N2 spool (90 % in 1.5 s). Engine k is
# engine_<k+1> in scenario files, numbered from the left wing tip.
THROTTLE_POS = PropTemplate("fcs/throttle-pos-norm[{k}]", "-", "throttle position engine k reads")
ENGINE_THRUST = PropTemplate("propulsion/engine[{k}]/thrust-lbs", "lbf", "thrust of engine k")
ENGINE_N1 = PropTemplate("propulsion/engine[{k}]/n1", "%", "fan speed of engine k")
ENGINE_N2 = PropTemplate("propulsion/engine[{k}]/n2", "%", "core speed of engine k")
ENGINE_FUEL_FLOW = PropTemplate("propulsion/engine[{k}]/fuel-flow-rate-pps", "lbm/s",
                                "fuel flow of engine k")
ENGINE_RUNNING = PropTemplate("propulsion/engine[{k}]/set-running", "-",
                              "reads 1 while engine k runs; writing 0 in flight only skips one "
                              "frame of thrust (it relights: qbar > 30 psf and N2 > 15 %)")
ACTIVE_ENGINE = Prop("propulsion/active_engine", "-",
                     "engine the cutoff and starter commands act on; -1 (default) all of them")
CUTOFF_CMD = Prop("propulsion/cutoff_cmd", "-",
                  "1 shuts the fuel of the active engine(s) off: thrust 0 from the next frame, "
                  "no relight; ignored before the first frame after a trim (JSBSim clears it)")
# turbulence (atmosphere/turb-type: 0 none, 1 standard, 2 Culp, 3 Milspec, 4 Tustin)
TURB_TYPE = Prop("atmosphere/turb-type", "-", "turbulence model")
TURB_SEVERITY = Prop("atmosphere/turbulence/milspec/severity", "-", "3 light, 4 moderate, 6 severe")
TURB_WINDSPEED_20FT = Prop("atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps", "ft/s",
                           "mean wind at 20 ft, scales Milspec/Tustin intensities")
TURB_GUST_NED = PropTemplate("atmosphere/total-wind-{axis}-fps", "ft/s", "total wind, NED axis")

# our own FCS (aircraft/ and ftfc.plant.jsbsim.aircraft write it); channel is "aileron" or "rudder"
FTFC_AILERON_CMD = Prop("fcs/ftfc/aileron-cmd-rad", "rad", "Python-side aileron channel command")
FTFC_RUDDER_CMD = Prop("fcs/ftfc/rudder-cmd-rad", "rad", "Python-side rudder channel command")
FTFC_ELEVATOR_CMD = Prop("fcs/ftfc/elevator-cmd-rad", "rad", "Python-side elevator command")
FTFC_YAW_DAMPER_ENGAGE = Prop("fcs/ftfc/yaw-damper-engage", "-", "1 engages the stock yaw damper law")
FTFC_CHANNEL_STOCK = PropTemplate("fcs/ftfc/{channel}-stock-rad", "rad",
                                  "0.35 x the clipped stock normalised command incl. trim")
FTFC_CHANNEL_CMD = PropTemplate("fcs/ftfc/{channel}-channel-cmd-rad", "rad",
                                "channel command: stock part + Python-side command")
FTFC_CHANNEL_EFFECTIVE = PropTemplate("fcs/ftfc/{channel}-effective-rad", "rad",
                                      "sum of the segment outputs (what the aero reads)")
SEG_ALLOCATION = PropTemplate("fcs/ftfc/{channel}-{k}/allocation", "-",
                              "allocation gain a_k of segment k (default 1/n)")
SEG_BIAS = PropTemplate("fcs/ftfc/{channel}-{k}/bias-rad", "rad", "bias fault at the segment command")
SEG_EFFECTIVENESS = PropTemplate("fcs/ftfc/{channel}-{k}/effectiveness", "-",
                                 "loss-of-effectiveness gain on the segment output (1 healthy)")
SEG_COMMAND = PropTemplate("fcs/ftfc/{channel}-{k}/cmd-rad", "rad", "a_k x channel command + bias")
SEG_ACTUATOR = PropTemplate("fcs/ftfc/{channel}-{k}/actuator", "rad", "actuator output")
SEG_OUTPUT = PropTemplate("fcs/ftfc/{channel}-{k}/pos-rad", "rad",
                          "segment contribution to the effective deflection")
SEG_FAIL_ZERO = PropTemplate("fcs/ftfc/{channel}-{k}/actuator/malfunction/fail_zero", "-",
                             "JSBSim malfunction: output 0 (a floating surface)")
SEG_FAIL_STUCK = PropTemplate("fcs/ftfc/{channel}-{k}/actuator/malfunction/fail_stuck", "-",
                              "JSBSim malfunction: hold the last output")
SEG_FAIL_HARDOVER = PropTemplate("fcs/ftfc/{channel}-{k}/actuator/malfunction/fail_hardover", "-",
                                 "JSBSim malfunction: clip limit with the sign of the input")


# -- logging ---------------------------------------------------------------------------------
class LogCapture(jsbsim.FGLogger):
    """Collects JSBSim's log records (instead of printing them) for ftfc's error messages.

    Records are kept in a bounded buffer as ``(level_name, text)``; :meth:`since` and
    :meth:`capture` give the ones logged during an operation.
    """

    def __init__(self, maxlen: int = 200) -> None:
        super().__init__()
        self.records: collections.deque[tuple[str, str]] = collections.deque(maxlen=maxlen)
        self.count = 0
        self._level = "INFO"
        self._parts: list[str] = []

    # FGLogger interface (called by JSBSim)
    def set_level(self, level: Any) -> None:  # noqa: D102
        self._level = getattr(level, "name", str(level))
        self._parts = []

    def file_location(self, filename: str, line: int) -> None:  # noqa: D102
        self._parts.append(f"{filename}:{line}: ")

    def message(self, message: str) -> None:  # noqa: D102
        self._parts.append(message)

    def format(self, format: Any) -> None:  # noqa: D102, A002
        pass

    def flush(self) -> None:  # noqa: D102
        text = " ".join("".join(self._parts).split())
        self._parts = []
        if text:
            self.records.append((self._level, text))
            self.count += 1

    # ftfc side
    def since(self, mark: int) -> list[str]:
        """Texts logged after ``mark`` (a value of :attr:`count`), oldest first."""
        n = min(self.count - mark, len(self.records))
        return [f"{lvl}: {txt}" for lvl, txt in list(self.records)[len(self.records) - n:]] if n > 0 else []

    @contextmanager
    def capture(self) -> Iterator[list[str]]:
        """Context manager yielding a list that holds the records logged inside the block."""
        mark = self.count
        out: list[str] = []
        try:
            yield out
        finally:
            out.extend(self.since(mark))


#: The process-wide capture; installed at import so that nothing JSBSim logs reaches stdout.
LOG = LogCapture()
jsbsim.set_logger(LOG)


# -- FDM creation ----------------------------------------------------------------------------
def root_dir() -> Path:
    """The installed JSBSim package's data folder (aircraft/, engine/, systems/)."""
    return Path(jsbsim.get_default_root_dir())


def stock_aircraft_xml(model: str = "B747") -> Path:
    """Path of the installed stock aircraft definition, e.g. ``.../aircraft/B747/B747.xml``."""
    return root_dir() / "aircraft" / model / f"{model}.xml"


def new_fdm() -> jsbsim.FGFDMExec:
    """A quiet FGFDMExec on the installed package's data (dt = 1/120 s)."""
    fdm = jsbsim.FGFDMExec(str(root_dir()))
    fdm.set_debug_level(0)
    return fdm


def load_stock(model: str = "B747") -> tuple[jsbsim.FGFDMExec | None, list[str]]:
    """Load the installed stock aircraft; ``(fdm or None, JSBSim's messages)``."""
    fdm = new_fdm()
    with LOG.capture() as msgs:
        try:
            ok = fdm.load_model(model)
        except Exception as exc:  # JSBSim raises BaseError subclasses or RuntimeError
            msgs.append(f"{type(exc).__name__}: {exc}")
            ok = False
    return (fdm if ok else None), msgs


def load_composed(folder: str | Path, model: str) -> tuple[jsbsim.FGFDMExec | None, list[str]]:
    """Load ``folder/model/model.xml`` with engines and systems from the installed package.

    Returns ``(fdm or None, JSBSim's messages)``.
    """
    fdm = new_fdm()
    root = root_dir()
    with LOG.capture() as msgs:
        try:
            fdm.set_aircraft_path(str(Path(folder).resolve()))
            fdm.set_engine_path(str(root / "engine"))
            fdm.set_systems_path(str(root / "systems"))
            ok = fdm.load_model(model)
        except Exception as exc:
            msgs.append(f"{type(exc).__name__}: {exc}")
            ok = False
    return (fdm if ok else None), msgs


# -- property access -------------------------------------------------------------------------
def _node(fdm: jsbsim.FGFDMExec, prop: Prop | str) -> Any:
    name = str(prop)
    node = fdm.get_property_manager().get_node(name)
    if node is None:
        raise KeyError(f"JSBSim property {name!r} does not exist in model {fdm.get_model_name()!r}")
    return node


def getter(fdm: jsbsim.FGFDMExec, prop: Prop | str) -> Callable[[], float]:
    """A bound, allocation-free reader of one property (for hot loops); KeyError if absent."""
    return _node(fdm, prop).get_double_value


def setter(fdm: jsbsim.FGFDMExec, prop: Prop | str) -> Callable[[float], None]:
    """A bound writer of one property (for hot loops); KeyError if absent."""
    return _node(fdm, prop).set_double_value


def input_reader(getters, out: np.ndarray, start: int, flag_at: int = -1):
    """One function reading every getter into ``out[start:]``: the bound reads as the
    arguments of one ``struct.pack_into`` (measured for the 13 reads of the B747 loop: the
    assignment of a tuple to a numpy slice costs 0.42 us, the packing 0.20 us). With
    ``flag_at >= 0`` the function takes one float argument, packed at that position among the
    reads (the closed loop's step-ok flag, between the hold's reads and its own)."""
    import struct

    names = [f"g{i}" for i in range(len(getters))]
    scope: dict[str, Any] = dict(zip(names, getters))
    scope.update(pack=struct.Struct(f"{len(getters) + (flag_at >= 0)}d").pack_into,
                 mv=memoryview(out).cast("B"), off=start * out.itemsize)
    exec(_reader_code(len(getters), flag_at), scope)  # noqa: S102 - built from our own names only
    return scope["reads"]


@functools.lru_cache(maxsize=None)
def _reader_code(n: int, flag_at: int):
    """The compiled source of :func:`input_reader`'s function for ``n`` getters (compiling it
    was 0.5 ms of every run's set-up; the same few shapes recur run after run)."""
    names = [f"g{i}" for i in range(n)]
    values = [nm + "()" for nm in names]
    if flag_at >= 0:
        values.insert(flag_at, "flag")
    src = (f"def reads({'flag, ' if flag_at >= 0 else ''}pack=pack, mv=mv, off=off, "
           f"{', '.join(nm + '=' + nm for nm in names)}):\n"
           f"    pack(mv, off, {', '.join(values)})\n")
    return compile(src, "<ftfc input_reader>", "exec")


def has_property(fdm: jsbsim.FGFDMExec, prop: Prop | str) -> bool:
    """Whether the property exists."""
    return fdm.get_property_manager().get_node(str(prop)) is not None


def get(fdm: jsbsim.FGFDMExec, prop: Prop | str) -> float:
    """Read one property (not for hot loops)."""
    return float(fdm[str(prop)])


def put(fdm: jsbsim.FGFDMExec, prop: Prop | str, value: float) -> None:
    """Write one property (creating it if needed; not for hot loops)."""
    fdm[str(prop)] = float(value)


# -- operations ------------------------------------------------------------------------------
def run_ic(fdm: jsbsim.FGFDMExec) -> tuple[bool, list[str]]:
    """``fdm.run_ic()``; ``(ok, JSBSim's messages)``."""
    with LOG.capture() as msgs:
        try:
            ok = bool(fdm.run_ic())
        except Exception as exc:
            msgs.append(f"{type(exc).__name__}: {exc}")
            ok = False
    return ok, msgs


def do_trim(fdm: jsbsim.FGFDMExec, mode: int = 1) -> tuple[bool, list[str]]:
    """Run JSBSim's trim (mode 0 longitudinal, 1 full, ...); ``(ok, JSBSim's messages)``.

    ``jsbsim.TrimFailureError`` is caught and reported as ``ok = False``. A success still has to
    be checked by the caller (modes 4 and 6 "succeed" without trimming).
    """
    err = ""
    with LOG.capture() as msgs:
        try:
            fdm.do_trim(int(mode))
        except Exception as exc:  # jsbsim.TrimFailureError, or a BaseError on a bad mode
            err = f"{type(exc).__name__}: {exc}"
    if err:
        msgs.append(err)  # after JSBSim's own words, which say why
    return not err, msgs


def fg_linearization(fdm: jsbsim.FGFDMExec) -> dict[str, Any]:
    """JSBSim's own linearisation (``jsbsim.FGLinearization``) about the current trimmed state.

    Returns a dict with ``A``, ``B``, ``C``, ``D`` (float arrays), ``x_names``, ``x_units``,
    ``u_names``, ``u_units``, ``y_names`` and ``messages``. The time step, which
    FGLinearization leaves at 0 (JSBSim issue 989), is restored before returning. Note that it
    also overwrites the FDM's initial conditions with the trimmed state.
    """
    dt = fdm.get_delta_t()
    with LOG.capture() as msgs:
        try:
            lin = jsbsim.FGLinearization(fdm)
            out: dict[str, Any] = {
                "A": np.array(lin.system_matrix, dtype=float),
                "B": np.array(lin.input_matrix, dtype=float),
                "C": np.array(lin.output_matrix, dtype=float),
                "D": np.array(lin.feedforward_matrix, dtype=float),
                "x_names": list(lin.x_names), "x_units": list(lin.x_units),
                "u_names": list(lin.u_names), "u_units": list(lin.u_units),
                "y_names": list(lin.y_names),
            }
        finally:
            fdm.set_dt(dt)
    out["messages"] = msgs
    if not (fdm.get_delta_t() == dt and math.isfinite(dt) and dt > 0):  # pragma: no cover
        raise RuntimeError(f"could not restore dt={dt} after FGLinearization")
    return out
