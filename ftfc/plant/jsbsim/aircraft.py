"""The JSBSim aircraft ftfc flies: the installed B747 with our own flight control system.

Nothing of the stock model is vendored. :func:`compose_aircraft` reads the installed
``aircraft/B747/B747.xml`` of the jsbsim package, replaces its ``<flight_control>`` element with
an FCS generated here from the manifest ``aircraft/b747_ftfc.toml``, writes the result into a
cache folder keyed by a hash of the settings and returns a :class:`ComposedAircraft` that names
every property of the new FCS. Repeated calls reuse the cached file only after checking it: the
composition is made again in memory (a few ms), and a cached file whose bytes do not hash to it,
or whose record (``composition.json``, beside it) does not name that hash, is written again, with
one line on stderr when it was damaged or edited.

Our FCS, per lateral channel (aileron, rudder)::

    channel_cmd [rad] = 0.35 * clip(stock normalised command + trim [+ yaw damper], -1, 1)
                        + Python-side command (fcs/ftfc/<channel>-cmd-rad)
    segment k:  cmd_k = a_k * channel_cmd + bias_k          (a_k allocation, default 1/n)
                act_k = actuator(cmd_k)                     (lag, rate limit, clip +/-limit/n,
                                                             JSBSim malfunction flags)
                out_k = e_k * act_k                          (e_k effectiveness, 1 = healthy)
    effective deflection = sum_k out_k  ->  fcs/left-aileron-pos-rad (right = minus it)
                                            or fcs/rudder-pos-rad (what the aero tables read)

The stock normalised commands stay in the loop so that ``FGLinearization`` (which perturbs them)
still works on the composed model; with n = 1, the yaw damper on and no actuator dynamics the
composed model is the stock one. The elevator is one actuator on the stock command and pitch trim
(stock scaling -0.35..+0.175 rad) plus a Python-side command. Gear, flaps and speedbrake keep the
stock kinematics; throttles and steering are handled by JSBSim itself, not the FCS.

Actuator values (``aircraft/b747_ftfc.toml``) are representative of large-transport hydraulic
surface actuators, not manufacturer data: lag bandwidth 15 rad/s (time constant 0.067 s), rate
limits 45 deg/s (aileron), 40 deg/s (rudder), 37 deg/s (elevator).

The yaw damper, when on, is the stock law: 2.0 x ``velocities/r-aero-rad_sec`` (gain scheduled
to 0 below 3 psf of dynamic pressure), clipped to +/-0.2, added to the normalised rudder command.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import re
import sys
import tempfile
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.core.errors import AircraftError

__all__ = [
    "CHANNELS",
    "SegmentProperties",
    "ChannelProperties",
    "ComposedAircraft",
    "compose_aircraft",
    "manifest",
    "manifest_path",
    "load_stock",
    "stock_engine_count",
]

#: Lateral channels realised by redundant segments.
CHANNELS = ("aileron", "rudder")
#: Bump when the generated FCS changes, so cached compositions are rebuilt.
_GENERATOR_VERSION = "1"
#: The record beside each cached composition: its settings and the SHA-256 of the XML file.
RECORD_NAME = "composition.json"
RECORD_FORMAT = "ftfc-aircraft-composition/1"
_MAX_SEGMENTS = 8
_DEG = 3.141592653589793 / 180.0


def manifest_path() -> Path:
    """The manifest ``aircraft/b747_ftfc.toml`` of this checkout."""
    return Path(__file__).resolve().parents[3] / "aircraft" / "b747_ftfc.toml"


def manifest() -> dict[str, Any]:
    """The parsed manifest (model names, default settings, actuator values)."""
    path = manifest_path()
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise AircraftError(
            f"aircraft manifest {path} not found; run ftfc from its source checkout "
            "(the aircraft/ folder is not installed with the package)") from None
    except tomllib.TOMLDecodeError as exc:
        raise AircraftError(f"aircraft manifest {path} is not valid TOML: {exc}") from None


# -- types -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class SegmentProperties:
    """JSBSim properties of one actuator segment (index from 0)."""

    channel: str
    index: int
    allocation: jsb.Prop
    bias: jsb.Prop
    effectiveness: jsb.Prop
    command: jsb.Prop
    actuator: jsb.Prop
    output: jsb.Prop
    fail_zero: jsb.Prop
    fail_stuck: jsb.Prop
    fail_hardover: jsb.Prop

    @classmethod
    def of(cls, channel: str, index: int) -> SegmentProperties:
        """The properties of segment ``index`` of ``channel``."""
        f = {"channel": channel, "k": index}
        return cls(channel, index, jsb.SEG_ALLOCATION.format(**f), jsb.SEG_BIAS.format(**f),
                   jsb.SEG_EFFECTIVENESS.format(**f), jsb.SEG_COMMAND.format(**f),
                   jsb.SEG_ACTUATOR.format(**f), jsb.SEG_OUTPUT.format(**f),
                   jsb.SEG_FAIL_ZERO.format(**f), jsb.SEG_FAIL_STUCK.format(**f),
                   jsb.SEG_FAIL_HARDOVER.format(**f))


@dataclass(frozen=True)
class ChannelProperties:
    """One lateral channel: its commands, segments and effective deflection.

    Attributes
    ----------
    name : str
        ``"aileron"`` or ``"rudder"``.
    n_segments : int
        Number of actuator segments.
    limit_rad : float
        Channel limit of the effective deflection [rad]; each segment clips at limit/n.
    lag_rad_s : float
        Actuator lag bandwidth, JSBSim ``<lag>`` (transfer function lag/(s+lag)) [rad/s];
        0 when the composition has no actuator dynamics.
    rate_limit_rad_s : float
        Channel rate limit [rad/s]; each segment gets rate/n. 0 when no dynamics.
    command, stock, channel_command, effective : Prop
        Python-side command, stock part (0.35 x clipped normalised command), their sum, and the
        effective deflection (what the aero reads) [rad].
    segments : tuple of SegmentProperties
    """

    name: str
    n_segments: int
    limit_rad: float
    lag_rad_s: float
    rate_limit_rad_s: float
    command: jsb.Prop
    stock: jsb.Prop
    channel_command: jsb.Prop
    effective: jsb.Prop
    segments: tuple[SegmentProperties, ...]


@dataclass(frozen=True)
class ComposedAircraft:
    """A composed JSBSim aircraft on disk and the names of its FCS properties.

    Attributes
    ----------
    folder : Path
        Aircraft folder to give ``set_aircraft_path`` (holds ``<model>/<model>.xml``).
    model : str
        Model name for ``load_model``.
    xml_path : Path
        The composed aircraft file.
    key : str
        Hash of the settings, the stock file and the generator (names the cache folder).
    segments : tuple of (str, int)
        Segments per lateral channel.
    yaw_damper : bool
        Whether the stock yaw damper law is engaged by default.
    actuator_dynamics : bool
        Whether the actuators have lag and rate limits (False: instantaneous, for linearising).
    channels : tuple of ChannelProperties
        Aileron and rudder channels.
    elevator_command, yaw_damper_engage : Prop
        Python-side elevator command [rad]; run-time yaw damper switch (1 on, 0 off).
    settings : dict
        The full settings hashed into ``key`` (actuator values included).
    """

    folder: Path
    model: str
    xml_path: Path
    key: str
    segments: tuple[tuple[str, int], ...]
    yaw_damper: bool
    actuator_dynamics: bool
    channels: tuple[ChannelProperties, ...]
    elevator_command: jsb.Prop = jsb.FTFC_ELEVATOR_CMD
    yaw_damper_engage: jsb.Prop = jsb.FTFC_YAW_DAMPER_ENGAGE
    settings: Mapping[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def channel(self, name: str) -> ChannelProperties:
        """The channel called ``name``; :class:`AircraftError` if there is none."""
        for ch in self.channels:
            if ch.name == name:
                return ch
        raise AircraftError(f"no channel {name!r}; the composed aircraft has {list(CHANNELS)}")

    def n_segments(self, channel: str) -> int:
        """Number of segments of ``channel``."""
        return self.channel(channel).n_segments

    def variant(self, **changes: Any) -> ComposedAircraft:
        """The same composition with some settings changed (e.g. ``actuator_dynamics=False``)."""
        kw: dict[str, Any] = {
            "segments_per_channel": dict(self.segments), "yaw_damper": self.yaw_damper,
            "actuator_dynamics": self.actuator_dynamics, "cache_dir": self.folder.parent,
        }
        kw.update(changes)
        return compose_aircraft(**kw)

    def load(self) -> Any:
        """A fresh JSBSim FDM of this aircraft (not yet initialised); :class:`AircraftError` on failure."""
        fdm, msgs = jsb.load_composed(self.folder, self.model)
        if fdm is None:
            raise AircraftError(
                f"JSBSim could not load the composed aircraft {self.xml_path}: "
                f"{' | '.join(msgs[-3:]) or 'no message'}; the file matches its recorded hash, so "
                "this is not a damaged cache: check the jsbsim installation")
        return fdm


def load_stock(model: str = "B747") -> Any:
    """A fresh FDM of the installed stock aircraft (for comparisons); :class:`AircraftError` on failure."""
    fdm, msgs = jsb.load_stock(model)
    if fdm is None:
        raise AircraftError(f"JSBSim could not load the stock aircraft {model!r}: "
                            f"{' | '.join(msgs[-3:]) or 'no message'}; check the jsbsim installation")
    return fdm


@functools.lru_cache(maxsize=4)
def stock_engine_count(model: str = "B747") -> int:
    """Number of engines of the installed stock aircraft (its ``<propulsion>``), 4 for the
    B747; our FCS leaves the engines alone (JSBSim copies each ``fcs/throttle-cmd-norm[k]`` to
    the engine's throttle position by itself), so the composed aircraft has the same."""
    path = jsb.stock_aircraft_xml(model)
    try:
        text = path.read_text()
    except OSError as exc:
        raise AircraftError(f"cannot read the installed stock aircraft {path}: {exc}; "
                            "check the jsbsim installation") from None
    prop = re.search(r"<propulsion\b.*?</propulsion>", text, re.S)
    return len(re.findall(r"<engine\b", prop.group(0))) if prop else 0


# -- composition -----------------------------------------------------------------------------
def _default_cache_dir() -> Path:
    env = os.environ.get("FTFC_CACHE_DIR")
    if env:
        return Path(env) / "aircraft"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ftfc" / "aircraft"


def compose_aircraft(
    segments_per_channel: Mapping[str, int] | None = None,
    yaw_damper: bool | None = None,
    actuator_dynamics: bool | None = None,
    cache_dir: str | Path | None = None,
) -> ComposedAircraft:
    """Compose the installed B747 with our FCS and write it into a cache folder.

    Parameters
    ----------
    segments_per_channel : mapping of str to int, optional
        Number of actuator segments of ``"aileron"`` and ``"rudder"`` (1 to 8); missing
        channels take the manifest default (2 each).
    yaw_damper : bool, optional
        Engage the stock yaw damper law by default (manifest default: off; our LQR replaces
        it). It can also be switched at run time through ``yaw_damper_engage``.
    actuator_dynamics : bool, optional
        Lag and rate limits on every actuator (manifest default: on). Off makes the actuators
        instantaneous (clip and malfunction flags stay), which is what linearisation needs.
    cache_dir : path, optional
        Where compositions are kept; default ``$FTFC_CACHE_DIR/aircraft`` or
        ``~/.cache/ftfc/aircraft``.

    Returns
    -------
    ComposedAircraft

    Raises
    ------
    AircraftError
        Unknown channel, bad segment count, missing stock model, or unwritable cache.
    """
    man = manifest()
    defaults = man.get("defaults", {})
    segs = {ch: int(defaults.get("segments", {}).get(ch, 2)) for ch in CHANNELS}
    for ch, n in dict(segments_per_channel or {}).items():
        if ch not in CHANNELS:
            raise AircraftError(f"segments asked for channel {ch!r}; the lateral channels are "
                                f"{list(CHANNELS)}")
        if isinstance(n, bool) or int(n) != n or not 1 <= int(n) <= _MAX_SEGMENTS:
            raise AircraftError(f"{ch} asked for {n!r} segments; give an integer from 1 to "
                                f"{_MAX_SEGMENTS}")
        segs[ch] = int(n)
    yd = bool(defaults.get("yaw_damper", False) if yaw_damper is None else yaw_damper)
    dyn = bool(defaults.get("actuator_dynamics", True) if actuator_dynamics is None
               else actuator_dynamics)
    chan_cfg = man.get("channels", {})
    base = man.get("model", {}).get("base", "B747")
    name = man.get("model", {}).get("name", "B747-ftfc")

    stock_path = jsb.stock_aircraft_xml(base)
    try:
        stock_text = stock_path.read_text()
    except OSError as exc:
        raise AircraftError(f"cannot read the installed stock aircraft {stock_path}: {exc}; "
                            "check the jsbsim installation") from None

    settings = {
        "generator": _GENERATOR_VERSION, "base": base, "segments": segs, "yaw_damper": yd,
        "actuator_dynamics": dyn, "channels": chan_cfg,
        "stock_sha256": hashlib.sha256(stock_text.encode()).hexdigest(),
        "jsbsim": jsb.JSBSIM_VERSION,
    }
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    folder = Path(cache_dir).expanduser() if cache_dir is not None else _default_cache_dir()
    folder = folder.resolve() / key
    xml_path = folder / name / f"{name}.xml"

    channels = tuple(_channel_properties(ch, segs[ch], chan_cfg.get(ch, {}), dyn) for ch in CHANNELS)
    # The composition is a pure function of the settings, so it is made every time (a few ms of
    # string work) and the cached file is checked against it: a damaged or edited file (another
    # actuator lag, say) is never flown, it is composed again and that is said on stderr.
    fcs = _fcs_xml(channels, chan_cfg.get("elevator", {}), yd, dyn, key)
    data = _splice(stock_text, fcs, stock_path).encode()
    digest = hashlib.sha256(data).hexdigest()
    record_path = folder / RECORD_NAME
    _verified_write(xml_path, data, digest, record_path,
                    {"format": RECORD_FORMAT, "key": key, "file": f"{name}/{name}.xml",
                     "sha256": digest, "settings": settings})
    return ComposedAircraft(folder, name, xml_path, key, tuple(segs.items()), yd, dyn, channels,
                            settings=settings)


def _verified_write(xml_path: Path, data: bytes, digest: str, record_path: Path,
                    record: Mapping[str, Any]) -> None:
    """Make ``xml_path`` hold ``data`` (SHA-256 ``digest``) and its record say so.

    A file already there is used only if its bytes hash to ``digest`` and its record names
    that hash; otherwise it is written again (atomically: parallel workers composing the same
    key never see a half-written file) and, if it was there but different, one line on stderr
    says so.
    """
    try:
        current = hashlib.sha256(xml_path.read_bytes()).hexdigest()
    except FileNotFoundError:
        current = None
    except OSError as exc:
        raise AircraftError(f"cannot read the cached aircraft {xml_path}: {exc.strerror}; give "
                            "a readable cache_dir (FTFC_CACHE_DIR)") from None
    try:
        recorded = json.loads(record_path.read_text(encoding="utf-8")).get("sha256")
    except (OSError, ValueError, AttributeError):
        recorded = None
    if current == digest and recorded == digest:
        return
    if current is not None and current != digest:
        print(f"ftfc: aircraft cache: {xml_path} does not match its recorded SHA-256 (damaged or "
              "edited); composing it again", file=sys.stderr, flush=True)
    try:
        xml_path.parent.mkdir(parents=True, exist_ok=True)
        for path, payload in ((xml_path, data),
                              (record_path, (json.dumps(record, indent=1, sort_keys=True) + "\n").encode())):
            fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(payload)
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
    except OSError as exc:
        raise AircraftError(f"cannot write the composed aircraft to {xml_path}: {exc}; "
                            "give a writable cache_dir (FTFC_CACHE_DIR)") from None


def _channel_properties(ch: str, n: int, cfg: Mapping[str, Any], dyn: bool) -> ChannelProperties:
    limit = float(cfg.get("limit_rad", 0.35))
    lag = float(cfg.get("lag_rad_s", 15.0)) if dyn else 0.0
    rate = float(cfg.get("rate_limit_deg_s", 40.0)) * _DEG if dyn else 0.0
    cmd = jsb.FTFC_AILERON_CMD if ch == "aileron" else jsb.FTFC_RUDDER_CMD
    return ChannelProperties(
        ch, n, limit, lag, rate, cmd, jsb.FTFC_CHANNEL_STOCK.format(channel=ch),
        jsb.FTFC_CHANNEL_CMD.format(channel=ch), jsb.FTFC_CHANNEL_EFFECTIVE.format(channel=ch),
        tuple(SegmentProperties.of(ch, k) for k in range(n)))


def _splice(stock: str, fcs: str, path: Path) -> str:
    pattern = re.compile(r"<flight_control\b.*?</flight_control>", re.S)
    found = pattern.findall(stock)
    if len(found) != 1:
        raise AircraftError(f"{path} has {len(found)} <flight_control> elements, expected 1; "
                            "this jsbsim version's B747 is not supported")
    return pattern.sub(lambda _m: fcs, stock, count=1)


def _num(x: float) -> str:
    return repr(float(x))


def _actuator(name: str, inp: str, lo: float, hi: float, lag: float, rate: float,
              output: str | None = None) -> str:
    dyn = ""
    if lag > 0:
        dyn += f"\n        <lag>{_num(lag)}</lag>"
    if rate > 0:
        dyn += f"\n        <rate_limit>{_num(rate)}</rate_limit>"
    out = f"\n        <output>{output}</output>" if output else ""
    return f"""
      <actuator name="{name}">
        <input>{inp}</input>{dyn}
        <clipto> <min>{_num(lo)}</min> <max>{_num(hi)}</max> </clipto>{out}
      </actuator>"""


def _channel_xml(ch: ChannelProperties, stock_norm: str) -> str:
    """Segments, effective sum and outputs of one lateral channel; ``stock_norm`` is the
    clipped normalised stock command property."""
    n = ch.n_segments
    parts = [f"""
      <pure_gain name="{ch.stock}">
        <input>{stock_norm}</input>
        <gain>{_num(jsb.STOCK_NORM_TO_RAD)}</gain>
      </pure_gain>
      <summer name="{ch.channel_command}">
        <input>{ch.stock}</input>
        <input>{ch.command}</input>
      </summer>"""]
    for s in ch.segments:
        alloc_cmd = f"{s.command.name[:-len('cmd-rad')]}alloc-cmd-rad"
        parts.append(f"""
      <pure_gain name="{alloc_cmd}">
        <input>{ch.channel_command}</input>
        <gain>{s.allocation}</gain>
      </pure_gain>
      <summer name="{s.command}">
        <input>{alloc_cmd}</input>
        <input>{s.bias}</input>
      </summer>""")
        parts.append(_actuator(str(s.actuator), str(s.command), -ch.limit_rad / n,
                               ch.limit_rad / n, ch.lag_rad_s, ch.rate_limit_rad_s / n))
        parts.append(f"""
      <pure_gain name="{s.output}">
        <input>{s.actuator}</input>
        <gain>{s.effectiveness}</gain>
      </pure_gain>""")
    inputs = "".join(f"\n        <input>{s.output}</input>" for s in ch.segments)
    if ch.name == "aileron":
        outs = f"\n        <output>{jsb.LEFT_AILERON_POS}</output>"
        extra = f"""
      <pure_gain name="fcs/ftfc/right-aileron-rad">
        <input>{ch.effective}</input>
        <gain>-1.0</gain>
        <output>{jsb.RIGHT_AILERON_POS}</output>
      </pure_gain>"""
    else:
        outs = f"\n        <output>{jsb.RUDDER_POS}</output>"
        extra = ""
    parts.append(f"""
      <summer name="{ch.effective}">{inputs}{outs}
      </summer>{extra}""")
    return "".join(parts)


def _fcs_xml(channels: tuple[ChannelProperties, ...], elev: Mapping[str, Any], yaw_damper: bool,
             dyn: bool, key: str) -> str:
    ail, rud = channels
    props = [(jsb.FTFC_AILERON_CMD, 0.0), (jsb.FTFC_RUDDER_CMD, 0.0), (jsb.FTFC_ELEVATOR_CMD, 0.0),
             (jsb.FTFC_YAW_DAMPER_ENGAGE, 1.0 if yaw_damper else 0.0)]
    for ch in channels:
        for s in ch.segments:
            props += [(s.allocation, 1.0 / ch.n_segments), (s.bias, 0.0), (s.effectiveness, 1.0)]
    decl = "".join(f'\n    <property value="{_num(v)}">{p}</property>' for p, v in props)
    e_lo, e_hi = float(elev.get("min_rad", -0.35)), float(elev.get("max_rad", 0.175))
    e_lag = float(elev.get("lag_rad_s", 15.0)) if dyn else 0.0
    e_rate = float(elev.get("rate_limit_deg_s", 37.0)) * _DEG if dyn else 0.0
    return f"""<flight_control name="FCS: ftfc B747 (composition {key})">
    <!-- Generated by ftfc.plant.jsbsim.aircraft from aircraft/b747_ftfc.toml; replaces the stock FCS.
         aileron segments {ail.n_segments}, rudder segments {rud.n_segments},
         yaw damper {'on' if yaw_damper else 'off'} by default, actuator dynamics {'on' if dyn else 'off'}. -->{decl}

    <channel name="Pitch">
      <summer name="Pitch Trim Sum">
        <input>{jsb.ELEVATOR_CMD_NORM}</input>
        <input>{jsb.PITCH_TRIM_CMD_NORM}</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>
      <aerosurface_scale name="fcs/ftfc/elevator-stock-rad">
        <input>fcs/pitch-trim-sum</input>
        <range> <min>{_num(e_lo)}</min> <max>{_num(e_hi)}</max> </range>
      </aerosurface_scale>
      <summer name="fcs/ftfc/elevator-channel-cmd-rad">
        <input>fcs/ftfc/elevator-stock-rad</input>
        <input>{jsb.FTFC_ELEVATOR_CMD}</input>
      </summer>{_actuator("fcs/ftfc/elevator/actuator", "fcs/ftfc/elevator-channel-cmd-rad",
                          e_lo, e_hi, e_lag, e_rate, str(jsb.ELEVATOR_POS))}
    </channel>

    <channel name="Roll">
      <summer name="Roll Trim Sum">
        <input>{jsb.AILERON_CMD_NORM}</input>
        <input>{jsb.ROLL_TRIM_CMD_NORM}</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>{_channel_xml(ail, "fcs/roll-trim-sum")}
    </channel>

    <channel name="Yaw">
      <summer name="Rudder Command Sum">
        <input>{jsb.RUDDER_CMD_NORM}</input>
        <input>{jsb.YAW_TRIM_CMD_NORM}</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>
      <!-- the stock B747 yaw damper law, switched by {jsb.FTFC_YAW_DAMPER_ENGAGE} -->
      <scheduled_gain name="Yaw Damper Rate">
        <input>{jsb.R_AERO}</input>
        <table>
          <independentVar>{jsb.QBAR}</independentVar>
          <tableData>
             3.00 0.00
            11.00 2.00
          </tableData>
        </table>
      </scheduled_gain>
      <scheduled_gain name="Yaw Damper Beta">
        <input>{jsb.BETA}</input>
        <table>
          <independentVar>velocities/ve-kts</independentVar>
          <tableData>
            30 0.00
            60 0.00
          </tableData>
        </table>
      </scheduled_gain>
      <summer name="Yaw Damper Sum">
        <input>fcs/yaw-damper-beta</input>
        <input>fcs/yaw-damper-rate</input>
        <clipto> <min>-0.2</min> <max>0.2</max> </clipto>
      </summer>
      <scheduled_gain name="Yaw Damper Final">
        <input>fcs/yaw-damper-sum</input>
        <table>
          <independentVar lookup="row">{jsb.QBAR}</independentVar>
          <tableData>
            2.99 0.0
            3.00 1.0
          </tableData>
        </table>
      </scheduled_gain>
      <pure_gain name="fcs/ftfc/yaw-damper-norm">
        <input>fcs/yaw-damper-final</input>
        <gain>{jsb.FTFC_YAW_DAMPER_ENGAGE}</gain>
      </pure_gain>
      <summer name="Rudder Sum">
        <input>fcs/rudder-command-sum</input>
        <input>fcs/ftfc/yaw-damper-norm</input>
        <clipto> <min>-1</min> <max>1</max> </clipto>
      </summer>{_channel_xml(rud, "fcs/rudder-sum")}
    </channel>

    <channel name="Configuration">
      <!-- stock kinematics: the aero tables read flap, gear and speedbrake positions -->
      <kinematic name="Flaps Control">
        <input>{jsb.FLAP_CMD_NORM}</input>
        <traverse>
          <setting> <position>0</position> <time>0</time> </setting>
          <setting> <position>15</position> <time>4</time> </setting>
          <setting> <position>30</position> <time>3</time> </setting>
        </traverse>
        <output>{jsb.FLAP_POS_DEG}</output>
      </kinematic>
      <aerosurface_scale name="Flap Position Normalizer">
        <input>{jsb.FLAP_POS_DEG}</input>
        <domain> <min>0</min> <max>30</max> </domain>
        <range> <min>0</min> <max>1</max> </range>
        <output>fcs/flap-pos-norm</output>
      </aerosurface_scale>
      <kinematic name="Gear Control">
        <input>{jsb.GEAR_CMD_NORM}</input>
        <traverse>
          <setting> <position>0</position> <time>0</time> </setting>
          <setting> <position>1</position> <time>5</time> </setting>
        </traverse>
        <output>{jsb.GEAR_POS_NORM}</output>
      </kinematic>
      <kinematic name="Speedbrake Control">
        <input>{jsb.SPEEDBRAKE_CMD_NORM}</input>
        <traverse>
          <setting> <position>0</position> <time>0</time> </setting>
          <setting> <position>1</position> <time>1</time> </setting>
        </traverse>
        <output>{jsb.SPEEDBRAKE_POS_NORM}</output>
      </kinematic>
    </channel>
  </flight_control>"""
