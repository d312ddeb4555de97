"""Linear models of the JSBSim aircraft about a trimmed flight condition.

:func:`linearise_lateral` gives the lateral model ``x = [beta, p, r, phi]`` (rad, rad/s),
``u = [aileron, rudder]`` in rad of EFFECTIVE surface deflection (the sum of the segment outputs,
what the aero tables read), ``y = x``, by our own central differences: the trimmed state is
written into JSBSim's initial conditions (Euler angles, body velocities, body rates), one state
or input is perturbed by +/-h, ``run_ic()`` evaluates the model once without integrating, and
the state derivatives are read. The inputs perturbed are our Python-side channel commands
(``fcs/ftfc/<channel>-cmd-rad``), so B is per rad of deflection directly.

The result is cross-checked against JSBSim's own ``FGLinearization`` on the same composed model
(states (4, 6, 8, 5), inputs (1, 3), B divided by 0.35 rad per unit normalised command); the
FGLinearization matrices and the largest absolute deviations are in ``model.info``.

Linearisation uses the composition without actuator dynamics (instantaneous actuators): JSBSim's
linearisation has no actuator states, and the lateral model of the paper has none either.

Derivatives are computed from the current body velocities, accelerations, attitude and rates
with the kinematic formulas below, so that every state uses one definition; at 20,000 ft /
300 KCAS they agree with JSBSim's ``aero/betadot-rad_sec`` and ``velocities/phidot-rad_sec`` to
1e-14::

    beta_dot = (v_dot V - v V_dot) / (V sqrt(u^2 + w^2)),   V_dot = (u u_dot + v v_dot + w w_dot) / V
    phi_dot  = p + tan(theta) (q sin(phi) + r cos(phi))
    alpha_dot = (u w_dot - w u_dot) / (u^2 + w^2),          theta_dot = q cos(phi) - r sin(phi)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from ftfc.plant.jsbsim import adapter as jsb
from ftfc.plant.jsbsim.aircraft import ComposedAircraft, compose_aircraft
from ftfc.core.errors import LinearisationError, TrimError
from ftfc.core.models import LATERAL_INPUT_UNITS, LATERAL_INPUTS, LATERAL_STATE_UNITS, LATERAL_STATES, LinearModel
from ftfc.plant.jsbsim.trim import FlightCondition, TrimPoint, trim

__all__ = [
    "linearise_lateral",
    "linearise_longitudinal",
    "LONGITUDINAL_STATES",
    "LONGITUDINAL_STATE_UNITS",
    "LONGITUDINAL_INPUTS",
    "LONGITUDINAL_INPUT_UNITS",
    "FGL_LATERAL_STATES",
    "FGL_LATERAL_INPUTS",
    "THRUST_YAW_MOMENT",
    "THRUST_YAW_MOMENT_UNIT",
]

#: FGLinearization indices of [beta, p, r, phi] among its 12 states and of [aileron, rudder]
#: among its inputs [ThtlCmd, DaCmd, DeCmd, DrCmd].
FGL_LATERAL_STATES = (4, 6, 8, 5)
FGL_LATERAL_INPUTS = (1, 3)
FGL_LONGITUDINAL_STATES = (0, 1, 3, 2)
FGL_LONGITUDINAL_INPUTS = (2, 0)
LONGITUDINAL_STATES = ("vt", "alpha", "q", "theta")
LONGITUDINAL_STATE_UNITS = ("ft/s", "rad", "rad/s", "rad")
LONGITUDINAL_INPUTS = ("elevator", "throttle")
LONGITUDINAL_INPUT_UNITS = ("rad", "-")
#: The measured input of the lateral model: the yaw moment of the engines' thrust about the CG
#: (JSBSim ``moments/n-prop-lbsft``), 0 with symmetric thrust, large with an engine out.
THRUST_YAW_MOMENT = jsb.THRUST_YAW_MOMENT
THRUST_YAW_MOMENT_UNIT = jsb.N_PROP.unit


def _thrust_yaw_column(fdm: Any, ev: _Evaluator, states: Sequence[str]) -> tuple[np.ndarray, float]:
    """The state derivatives per unit yaw moment of the engines' thrust [per lbf ft].

    Measured on the trimmed model: one JSBSim step from the trim point, then the fuel of engine 1
    cut and one more step; the change of the state derivatives over the change of
    ``moments/n-prop-lbsft`` between the two steps. The engine's thrust is gone from the frame
    after the cut while the aircraft has moved by one step of a trimmed flight, so the change is
    the thrust's alone (the aerodynamic moments change by about 1e-11 of it). Engine thrust acts
    along the body x axis: no side force or rolling moment, so it is the yaw column of the
    inverse inertia tensor, with the cross product of inertia I_xz giving the roll entry.
    Returns the column and the yaw moment of the cut [lbf ft]. The FDM is left flying with an
    engine out: call last.
    """
    n_prop = jsb.getter(fdm, jsb.N_PROP)
    ev.set_state(ev.x0)
    if not fdm.run():
        raise LinearisationError("JSBSim failed to step from the trim point")
    d0, n0 = ev.derivatives(), n_prop()
    jsb.cut_engine(fdm, 0)
    if not fdm.run():
        raise LinearisationError("JSBSim failed to step with engine 1 cut")
    d1, n1 = ev.derivatives(), n_prop()
    dn = n1 - n0
    if not abs(dn) > 1.0:
        raise LinearisationError(f"cutting engine 1 changed the thrust yaw moment by {dn:.3g} "
                                 "lbf ft only; no engine thrust at this condition?")
    return np.array([(d1[k] - d0[k]) / dn for k in states]), dn


class _Evaluator:
    """Sets a full rigid-body state through the initial conditions and reads derivatives."""

    def __init__(self, fdm: Any) -> None:
        self.fdm = fdm
        g = lambda p: jsb.getter(fdm, p)  # noqa: E731
        self.read = {k: g(p) for k, p in (
            ("u", jsb.U), ("v", jsb.V), ("w", jsb.W), ("ud", jsb.UDOT), ("vd", jsb.VDOT),
            ("wd", jsb.WDOT), ("pd", jsb.PDOT), ("qd", jsb.QDOT), ("rd", jsb.RDOT),
            ("phi", jsb.PHI), ("theta", jsb.THETA), ("p", jsb.P), ("q", jsb.Q), ("r", jsb.R))}
        # the trimmed state, as independent coordinates
        self.x0 = {
            "vt": jsb.get(fdm, jsb.VT), "alpha": jsb.get(fdm, jsb.ALPHA),
            "beta": jsb.get(fdm, jsb.BETA), "phi": jsb.get(fdm, jsb.PHI),
            "theta": jsb.get(fdm, jsb.THETA), "psi": jsb.get(fdm, jsb.PSI),
            "p": jsb.get(fdm, jsb.P), "q": jsb.get(fdm, jsb.Q), "r": jsb.get(fdm, jsb.R),
            "h": jsb.get(fdm, jsb.ALTITUDE),
        }

    def set_state(self, x: Mapping[str, float]) -> None:
        f, put = self.fdm, jsb.put
        put(f, jsb.IC_ALTITUDE, x["h"])
        # Euler angles first, then body velocities: the IC keeps body velocities when the
        # attitude is set, so beta is perturbed alone (attitude and alpha unchanged)
        put(f, jsb.IC_PHI, x["phi"])
        put(f, jsb.IC_THETA, x["theta"])
        put(f, jsb.IC_PSI, x["psi"])
        V, a, b = x["vt"], x["alpha"], x["beta"]
        put(f, jsb.IC_U, V * math.cos(a) * math.cos(b))
        put(f, jsb.IC_V, V * math.sin(b))
        put(f, jsb.IC_W, V * math.sin(a) * math.cos(b))
        put(f, jsb.IC_P, x["p"])
        put(f, jsb.IC_Q, x["q"])
        put(f, jsb.IC_R, x["r"])
        ok, msgs = jsb.run_ic(f)
        if not ok:
            raise LinearisationError(f"JSBSim could not evaluate a perturbed state: "
                                     f"{' | '.join(msgs[-2:]) or 'no message'}; "
                                     "try smaller step sizes")

    def derivatives(self) -> dict[str, float]:
        r = {k: fn() for k, fn in self.read.items()}
        u, v, w = r["u"], r["v"], r["w"]
        V = math.sqrt(u * u + v * v + w * w)
        Vd = (u * r["ud"] + v * r["vd"] + w * r["wd"]) / V
        uw2 = u * u + w * w
        ph, th = r["phi"], r["theta"]
        return {
            "vt": Vd,
            "alpha": (u * r["wd"] - w * r["ud"]) / uw2,
            "beta": (r["vd"] * V - v * Vd) / (V * math.sqrt(uw2)),
            "p": r["pd"], "q": r["qd"], "r": r["rd"],
            "phi": r["p"] + math.tan(th) * (r["q"] * math.sin(ph) + r["r"] * math.cos(ph)),
            "theta": r["q"] * math.cos(ph) - r["r"] * math.sin(ph),
        }

    def jacobian(self, states: Sequence[str], inputs: Sequence[tuple[Callable[[float], None], float]],
                 state_step: float, input_step: float) -> tuple[np.ndarray, np.ndarray]:
        """Central differences; ``inputs`` are (setter, trim value) pairs."""
        n, m = len(states), len(inputs)
        A, B = np.zeros((n, n)), np.zeros((n, m))
        for j, name in enumerate(states):
            col = []
            for s in (1.0, -1.0):
                x = dict(self.x0)
                x[name] += s * state_step
                self.set_state(x)
                d = self.derivatives()
                col.append([d[k] for k in states])
            A[:, j] = (np.array(col[0]) - np.array(col[1])) / (2 * state_step)
        for j, (put, u0) in enumerate(inputs):
            col = []
            for s in (1.0, -1.0):
                put(u0 + s * input_step)
                self.set_state(self.x0)
                d = self.derivatives()
                col.append([d[k] for k in states])
            put(u0)
            B[:, j] = (np.array(col[0]) - np.array(col[1])) / (2 * input_step)
        self.set_state(self.x0)
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B))):
            raise LinearisationError("the central differences gave non-finite derivatives; "
                                     "try smaller step sizes or another flight condition")
        return A, B


def _prepare(condition: FlightCondition, aircraft: ComposedAircraft | None,
             yaw_damper: bool | None, segments: Mapping[str, int] | None,
             cache_dir: Any) -> tuple[ComposedAircraft, Any, TrimPoint]:
    if not isinstance(condition, FlightCondition):
        raise LinearisationError(f"linearisation needs a FlightCondition, got {type(condition).__name__}")
    changes: dict[str, Any] = {"actuator_dynamics": False}
    if yaw_damper is not None:
        changes["yaw_damper"] = bool(yaw_damper)
    if segments is not None:
        changes["segments_per_channel"] = dict(segments)
    if aircraft is None:
        ac = compose_aircraft(cache_dir=cache_dir, **changes)
    else:
        ac = aircraft.variant(**changes)
    fdm = ac.load()
    try:
        tp = trim(fdm, condition)
    except TrimError as exc:
        raise LinearisationError(f"cannot linearise: {exc}") from None
    return ac, fdm, tp


def _deviation_info(prefix: str, ours: tuple[np.ndarray, np.ndarray], fgl: dict[str, Any],
                    sx: Sequence[int], su: Sequence[int], scale_u: Sequence[float],
                    tolerance: float | None, what: str) -> dict[str, Any]:
    Af = fgl["A"][np.ix_(sx, sx)]
    Bf = fgl["B"][np.ix_(sx, su)] / np.asarray(scale_u)
    dA, dB = np.abs(ours[0] - Af), np.abs(ours[1] - Bf)
    info = {
        f"{prefix}A": Af, f"{prefix}B": Bf,
        f"{prefix}max_abs_dev_A": float(dA.max()), f"{prefix}max_abs_dev_B": float(dB.max()),
        f"{prefix}full_A": fgl["A"], f"{prefix}full_B": fgl["B"],
        f"{prefix}x_names": list(fgl["x_names"]), f"{prefix}u_names": list(fgl["u_names"]),
    }
    if tolerance is not None and max(dA.max(), dB.max()) > tolerance:
        M, d = ("A", dA) if dA.max() >= dB.max() else ("B", dB)
        i, j = np.unravel_index(np.argmax(d), d.shape)
        raise LinearisationError(
            f"{what}: our central differences and FGLinearization differ by {d[i, j]:.3g} in "
            f"{M}[{i},{j}] (tolerance {tolerance:g}); try other step sizes or cross_check_tol=None")
    return info


def linearise_lateral(
    condition: FlightCondition,
    aircraft: ComposedAircraft | None = None,
    *,
    yaw_damper: bool | None = None,
    segments: Mapping[str, int] | None = None,
    state_step: float = 1e-4,
    input_step: float = 1e-4,
    cross_check: bool = True,
    cross_check_tol: float | None = 1e-3,
    cache_dir: Any = None,
    thrust_moment: bool = True,
) -> LinearModel:
    """Lateral linear model ``[beta, p, r, phi]`` about a trimmed flight condition.

    Parameters
    ----------
    condition : FlightCondition
        Where to trim and linearise.
    aircraft : ComposedAircraft, optional
        The composition to linearise (its variant without actuator dynamics is used); default a
        composition from the manifest defaults (yaw damper OFF, the design default).
    yaw_damper : bool, optional
        Override the composition's yaw damper setting.
    segments : mapping, optional
        Override the segments per channel (the model is the same with faults clear).
    state_step : float
        Central-difference step of the states [rad, rad/s].
    input_step : float
        Central-difference step of the inputs [rad].
    cross_check : bool
        Also run ``FGLinearization`` and record the deviations in ``info``.
    cross_check_tol : float or None
        Raise :class:`LinearisationError` when an entry of A or B deviates from FGLinearization
        by more than this; None records without raising.
    cache_dir : path, optional
        Cache folder for a composition made here.
    thrust_moment : bool
        Give the model the measured input ``thrust_yaw_moment`` [lbf ft] (``B_measured``, see
        :func:`_thrust_yaw_column`), so the observers can take an engine failure's yaw moment
        as known.

    Returns
    -------
    LinearModel
        States ``beta [rad], p [rad/s], r [rad/s], phi [rad]``; inputs ``aileron [rad], rudder
        [rad]`` of effective deflection; with ``thrust_moment`` the measured input
        ``thrust_yaw_moment [lbf*ft]``; C = I; ``trim`` is :meth:`TrimPoint.as_dict`; ``info``
        holds the method, steps, composition and the FGLinearization cross-check
        (``fglinearization_A``, ``fglinearization_B``, ``fglinearization_max_abs_dev_A``,
        ``fglinearization_max_abs_dev_B``, ...).

    Raises
    ------
    LinearisationError
        The condition does not trim, the derivatives are not finite, or the cross-check fails.
    """
    for name, h in (("state_step", state_step), ("input_step", input_step)):
        if not (isinstance(h, (int, float)) and 0 < h <= 1e-2):
            raise LinearisationError(f"{name}={h!r} is not a step size in (0, 0.01]; use about 1e-4")
    ac, fdm, tp = _prepare(condition, aircraft, yaw_damper, segments, cache_dir)
    ev = _Evaluator(fdm)
    inputs = []
    for ch in ac.channels:
        inputs.append((jsb.setter(fdm, ch.command), jsb.get(fdm, ch.command)))
    A, B = ev.jacobian(LATERAL_STATES, inputs, state_step, input_step)
    info: dict[str, Any] = {
        "method": "central differences of the JSBSim state derivatives about the trim point",
        "state_step": state_step, "input_step": input_step,
        "aircraft_key": ac.key, "segments": dict(ac.segments), "yaw_damper": ac.yaw_damper,
        "actuator_dynamics": False, "jsbsim_version": jsb.JSBSIM_VERSION,
    }
    if cross_check:
        fgl = jsb.fg_linearization(fdm)
        info.update(_deviation_info(
            "fglinearization_", (A, B), fgl, FGL_LATERAL_STATES, FGL_LATERAL_INPUTS,
            (jsb.STOCK_NORM_TO_RAD, jsb.STOCK_NORM_TO_RAD), cross_check_tol,
            f"lateral model at {condition}"))
    damper = "on" if ac.yaw_damper else "off"
    measured: dict[str, Any] = {}
    if thrust_moment:
        col, dn = _thrust_yaw_column(fdm, ev, LATERAL_STATES)
        info["thrust_yaw_moment_of_engine_1_cut_lbf_ft"] = dn
        measured = {"B_measured": col.reshape(-1, 1), "measured_names": (THRUST_YAW_MOMENT,),
                    "measured_units": (THRUST_YAW_MOMENT_UNIT,)}
    return LinearModel(
        A, B, np.eye(4), None, LATERAL_STATES, LATERAL_INPUTS, LATERAL_STATES,
        LATERAL_STATE_UNITS, LATERAL_INPUT_UNITS, LATERAL_STATE_UNITS,
        trim=tp.as_dict(), name=f"JSBSim B747 lateral, {condition}, yaw damper {damper}",
        info=info, **measured,
    )


def linearise_longitudinal(
    condition: FlightCondition,
    aircraft: ComposedAircraft | None = None,
    *,
    state_step: float = 1e-4,
    input_step: float = 1e-4,
    cross_check: bool = True,
    cross_check_tol: float | None = None,
    cache_dir: Any = None,
) -> LinearModel:
    """Longitudinal linear model ``[vt, alpha, q, theta]`` about a trimmed flight condition.

    Inputs are the elevator [rad] (our Python-side elevator command) and the throttle of all
    engines together [-]. The throttle column is the instantaneous effect only (engine spool
    dynamics are not states here), as in FGLinearization. Parameters, returns and errors as
    :func:`linearise_lateral`; the cross-check compares with FGLinearization states
    (0, 1, 3, 2) and inputs (DeCmd / 0.35, ThtlCmd) and by default only records the deviation.
    """
    ac, fdm, tp = _prepare(condition, aircraft, None, None, cache_dir)
    ev = _Evaluator(fdm)
    thr = [jsb.THROTTLE_CMD.format(k=k) for k in range(jsb.N_ENGINES_MAX)]
    thr_set = [jsb.setter(fdm, p) for p in thr if jsb.has_property(fdm, p)]
    t0 = tp.throttle

    def put_throttle(x: float) -> None:
        for s in thr_set:
            s(x)

    inputs = [(jsb.setter(fdm, ac.elevator_command), jsb.get(fdm, ac.elevator_command)),
              (put_throttle, t0)]
    A, B = ev.jacobian(LONGITUDINAL_STATES, inputs, state_step, input_step)
    info: dict[str, Any] = {
        "method": "central differences of the JSBSim state derivatives about the trim point",
        "state_step": state_step, "input_step": input_step, "aircraft_key": ac.key,
        "jsbsim_version": jsb.JSBSIM_VERSION,
    }
    if cross_check:
        fgl = jsb.fg_linearization(fdm)
        # a negative pitch-trim sum is scaled by 0.35 rad, a positive one by 0.175 rad
        de_scale = 0.35 if tp.pitch_trim_cmd_norm + tp.elevator_cmd_norm < 0 else 0.175
        info.update(_deviation_info(
            "fglinearization_", (A, B), fgl, FGL_LONGITUDINAL_STATES, FGL_LONGITUDINAL_INPUTS,
            (de_scale, 1.0), cross_check_tol, f"longitudinal model at {condition}"))
    return LinearModel(
        A, B, np.eye(4), None, LONGITUDINAL_STATES, LONGITUDINAL_INPUTS, LONGITUDINAL_STATES,
        LONGITUDINAL_STATE_UNITS, LONGITUDINAL_INPUT_UNITS, LONGITUDINAL_STATE_UNITS,
        trim=tp.as_dict(), name=f"JSBSim B747 longitudinal, {condition}", info=info,
    )
