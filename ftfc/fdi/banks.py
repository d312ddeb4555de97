"""Banks of unknown input observers: the generalized observer scheme of the paper.

* Sensor bank, eq. (20)-(22): observer j is driven by all inputs and every output but output j,
  so its residual ``r^j = (I - C^j H^j) y^j - C^j z^j`` (eq. 21b) is blind to a fault of sensor j
  and sensitive to faults of all the others.
* Actuator bank, eq. (23)-(27): observer i treats input i as an unknown input, ``E^i = [E b_i]``
  (eq. 25), and is driven by all other inputs and all outputs, so its residual
  ``r^i = (I - C H^i) y - C z^i`` (eq. 26b) is blind to a fault of actuator channel i.

Both banks are stored with run-time matrices that take the *full* input and output vectors
(unused columns zero), so any set of observers stacks into one linear system
(:func:`stack_observers`) that a simulation advances with one matrix product per step.
"""

from __future__ import annotations

import dataclasses

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from ftfc.core.errors import DesignError
from ftfc.core.models import LinearModel, zoh
from ftfc.fdi.uio import UIOInfo, UnknownInputObserver, design_uio

__all__ = [
    "BankObserver",
    "ObserverBank",
    "BankInfo",
    "sensor_bank",
    "actuator_bank",
    "StackedObservers",
    "stack_observers",
]


@dataclass(frozen=True)
class BankObserver:
    """One residual generator of a bank, with its run-time matrices in full-vector form.

    Continuous time: ``z' = F z + Gu u + Gy y``, ``r = My y - Cz z`` with ``u`` and ``y`` the
    full input and output vectors of the model; ``u`` is the commanded inputs followed by the
    measured ones (``model.B_measured``, known to every observer: ``Gu = [T B S_u' S_u, T
    B_measured]``, eq. 12 with the measured inputs as known inputs).

    Attributes
    ----------
    name : str
        ``"sensor:<output name>"`` or ``"actuator:<input name>"``: the bank and the component the
        residual is *insensitive* to.
    bank : str
        ``"sensor"`` or ``"actuator"``.
    component : str
        The output (sensor bank) or input (actuator bank) this observer excludes.
    outputs, known_inputs : tuple of int
        Indices of the outputs that drive it and of the inputs it treats as known.
    observer : UnknownInputObserver
    info : UIOInfo
    """

    name: str
    bank: str
    component: str
    outputs: tuple[int, ...]
    known_inputs: tuple[int, ...]
    observer: UnknownInputObserver
    info: UIOInfo
    Gu: np.ndarray = field(repr=False)
    Gy: np.ndarray = field(repr=False)
    My: np.ndarray = field(repr=False)
    Cz: np.ndarray = field(repr=False)

    @property
    def n_residuals(self) -> int:
        """Length of the residual vector (number of outputs that drive the observer)."""
        return len(self.outputs)

    def to_statespace(self, input_names: Sequence[str] | None = None,
                      output_names: Sequence[str] | None = None) -> Any:
        """The residual generator as a ``control.StateSpace``: inputs ``[u; y]``, outputs ``r``.

        ``z' = F z + Gu u + Gy y``, ``r = My y - Cz z`` (eq. 12 and 21b / 26b) with ``u`` and ``y``
        the plant's whole input and output vectors, so it connects to the plant as it is
        (``control.interconnect``, or ``control.series`` after an ``[u; y]`` output map).
        Discrete with the design's sample time when the design is discrete, else continuous.

        Parameters
        ----------
        input_names, output_names : sequence of str, optional
            The plant's input and output names (:meth:`ObserverBank.to_statespace` passes them);
            default ``u1..``, ``y1..``.
        """
        import control  # lazily: campaign workers never need it

        m, p = self.Gu.shape[1], self.Gy.shape[1]
        u = list(input_names) if input_names is not None else [f"u{i + 1}" for i in range(m)]
        y = list(output_names) if output_names is not None else [f"y{i + 1}" for i in range(p)]
        nz, nr = self.observer.F.shape[0], self.n_residuals
        B = np.hstack([self.Gu, self.Gy])
        D = np.hstack([np.zeros((nr, m)), self.My])
        tag = self.name.replace(":", "_")  # python-control reads '.' and '[..]' in labels
        return control.ss(self.observer.F, B, -self.Cz, D, self.observer.dt,
                          inputs=u + y, outputs=[f"r_{tag}_{k + 1}" for k in range(nr)],
                          states=[f"z_{tag}_{k + 1}" for k in range(nz)], name=tag)


@dataclass(frozen=True)
class BankInfo:
    """What a bank design achieved: the per-observer infos, by residual name."""

    kind: str
    observers: dict[str, UIOInfo]

    def as_dict(self) -> dict:
        """JSON-ready view."""
        return {"kind": self.kind, "observers": {k: v.as_dict() for k, v in self.observers.items()}}


@dataclass(frozen=True)
class ObserverBank:
    """A designed bank: the model it was designed on, its unknown input matrix and observers."""

    kind: str
    model: LinearModel
    E: np.ndarray
    observers: tuple[BankObserver, ...]

    @property
    def residual_names(self) -> tuple[str, ...]:
        """Names of the residuals, in bank order (``r1, r2, ...`` of the paper)."""
        return tuple(o.name for o in self.observers)

    @property
    def components(self) -> tuple[str, ...]:
        """The excluded component of each observer, in bank order."""
        return tuple(o.component for o in self.observers)

    def to_statespace(self, which: int | str | None = None) -> Any:
        """Residual generators as ``control.StateSpace`` systems, inputs ``[u; y]``.

        Parameters
        ----------
        which : int or str, optional
            One observer: its position in the bank (0-based) or its name
            (``"sensor:beta"``). Default: the whole bank as one system whose outputs are all
            the residual vectors, in bank order.
        """
        names = (tuple(self.model.input_names) + tuple(self.model.measured_names),
                 self.model.output_names)
        if which is not None:
            if isinstance(which, str):
                try:
                    which = self.residual_names.index(which)
                except ValueError:
                    raise DesignError(f"no observer {which!r} in the {self.kind} bank; it has "
                                      f"{list(self.residual_names)}") from None
            return self.observers[which].to_statespace(*names)
        import control  # lazily

        systems = [o.to_statespace(*names) for o in self.observers]
        inputs = list(names[0]) + list(names[1])
        return control.interconnect(systems, inputs=inputs,
                                    outputs=[o for s_ in systems for o in s_.output_labels],
                                    name=f"{self.kind}_bank")


def _make(model: LinearModel, bank: str, component: str, outputs: Sequence[int],
          known: Sequence[int], E: np.ndarray, poles: np.ndarray,
          fallback: np.ndarray | None = None) -> BankObserver:
    C_sel = model.C[list(outputs), :]
    if model.D.any():
        raise DesignError("the banks need D = 0 (no feedthrough); the model has a non-zero D")
    try:
        obs, info = design_uio(model.A, C_sel, E, poles, dt=model.dt, state_names=model.state_names)
    except DesignError as exc:
        if fallback is None:
            raise DesignError(f"{bank} bank, observer for {component!r}: {exc}") from None
        # decouple where possible: this observer without the extra unknown inputs
        obs, info = design_uio(model.A, C_sel, fallback, poles, dt=model.dt,
                               state_names=model.state_names)
        info = dataclasses.replace(info, notes=info.notes + (
            f"the unknown inputs given to the bank are not decoupled here: {exc}",))
    m, p = model.n_inputs, model.n_outputs
    S_y = np.eye(p)[list(outputs), :]
    S_u = np.eye(m)[list(known), :]
    # the known inputs: the commanded channels it is driven by, then every measured input
    Gu = np.hstack([obs.T @ model.B @ S_u.T @ S_u, obs.T @ model.B_measured])
    Gy = obs.K @ S_y
    My = (np.eye(len(outputs)) - C_sel @ obs.H) @ S_y
    for arr in (Gu, Gy, My, C_sel):
        arr.setflags(write=False)
    return BankObserver(f"{bank}:{component}", bank, component, tuple(outputs), tuple(known),
                        obs, info, Gu, Gy, My, C_sel.copy())


def _poles(model: LinearModel, poles: Sequence[complex] | float) -> np.ndarray:
    poles = np.atleast_1d(np.asarray(poles, dtype=complex))
    if poles.size == 1:
        poles = np.repeat(poles, model.n_states)
    if poles.size != model.n_states:
        raise DesignError(f"{poles.size} observer poles for a model of {model.n_states} states")
    return poles


def _as_model(model: Any) -> LinearModel:
    """A :class:`LinearModel`, or a ``control.StateSpace`` made into one (labels kept)."""
    if isinstance(model, LinearModel):
        return model
    if type(model).__module__.split(".")[0] == "control" and hasattr(model, "A"):
        return LinearModel.from_statespace(model)
    raise DesignError(f"the bank needs a LinearModel or a control.StateSpace, got "
                      f"{type(model).__name__}")


def _unknown_inputs(model: LinearModel, E: np.ndarray | None) -> np.ndarray:
    if E is None:
        return np.zeros((model.n_states, 0))
    E = np.asarray(E, dtype=float)
    if E.size == 0:
        return np.zeros((model.n_states, 0))
    if E.ndim == 1:
        E = E.reshape(-1, 1)
    if E.shape[0] != model.n_states:
        raise DesignError(f"E has {E.shape[0]} rows for a model of {model.n_states} states")
    return E


def sensor_bank(model: LinearModel, poles: Sequence[complex] | float,
                E: np.ndarray | None = None,
                where_possible: bool = False) -> tuple[ObserverBank, BankInfo]:
    """Design the sensor-fault bank of the generalized observer scheme, paper eq. (20)-(22).

    Parameters
    ----------
    model : LinearModel or control.StateSpace
        The plant (continuous, or discrete with ``dt > 0``); one sensor per output. A
        python-control system is taken with its labels (:meth:`LinearModel.from_statespace`).
    poles : complex or sequence of complex
        Observer poles [1/s], one per state or a single value repeated (eq. 32 asks -10).
    E : ndarray (n, q), optional
        Unknown input distribution matrix decoupled by every observer.
    where_possible : bool
        An observer for which no UIO decoupling E exists is designed without it (its info's
        notes say why) instead of failing the bank.

    Returns
    -------
    bank : ObserverBank
        Observer j is driven by all inputs and all outputs but output j.
    info : BankInfo

    Raises
    ------
    DesignError
        If an observer does not exist; the message names the observer and the failed condition.
    """
    model = _as_model(model)
    if model.n_outputs < 2:
        raise DesignError("a sensor bank needs at least two outputs (each observer drops one)")
    E = _unknown_inputs(model, E)
    poles = _poles(model, poles)
    p, m = model.n_outputs, model.n_inputs
    obs = tuple(
        _make(model, "sensor", model.output_names[j], [k for k in range(p) if k != j],
              range(m), E, poles, np.zeros((model.n_states, 0)) if where_possible else None)
        for j in range(p)
    )
    bank = ObserverBank("sensor", model, E, obs)
    return bank, BankInfo("sensor", {o.name: o.info for o in obs})


def actuator_bank(model: LinearModel, poles: Sequence[complex] | float,
                  E: np.ndarray | None = None,
                  where_possible: bool = False) -> tuple[ObserverBank, BankInfo]:
    """Design the actuator-fault bank, paper eq. (23)-(27).

    Observer i treats input channel i as unknown, ``E^i = [E b_i]`` (eq. 25), is driven by the
    other inputs and all outputs, and its residual is eq. (26b).

    Parameters
    ----------
    model : LinearModel or control.StateSpace
    poles : complex or sequence of complex
        Observer poles [1/s], one per state or one value repeated.
    E : ndarray (n, q), optional
        Unknown input distribution matrix (besides the channel itself).

    Returns
    -------
    bank : ObserverBank
    info : BankInfo

    Raises
    ------
    DesignError
        If an observer does not exist, e.g. rank(C [E b_i]) < rank([E b_i]).
    """
    model = _as_model(model)
    if model.n_inputs < 2:
        raise DesignError("an actuator bank needs at least two input channels")
    E = _unknown_inputs(model, E)
    poles = _poles(model, poles)
    m, p = model.n_inputs, model.n_outputs
    obs = tuple(
        _make(model, "actuator", model.input_names[i], range(p),
              [k for k in range(m) if k != i], np.hstack([E, model.B[:, [i]]]), poles,
              model.B[:, [i]] if where_possible else None)
        for i in range(m)
    )
    bank = ObserverBank("actuator", model, E, obs)
    return bank, BankInfo("actuator", {o.name: o.info for o in obs})


@dataclass(frozen=True)
class StackedObservers:
    """Several observers as one discrete-time system, advanced together.

    ``z[k+1] = Ad z[k] + Bu u[k] + By y[k]``, ``r[k] = My y[k] - Cz z[k]`` with the observers'
    states and residuals concatenated; the residual norm of observer i is
    ``sqrt((r**2) @ groups)[i]`` (Euclidean, as the paper). ``z`` and ``r`` may carry a leading
    batch axis (many runs at once). The continuous observers are discretised exactly for inputs
    held over the sample (zero-order hold, :func:`ftfc.core.models.zoh`); for a discrete-time design
    (``dt`` of the model > 0) the matrices are used as they are.
    """

    names: tuple[str, ...]
    dt: float
    Ad: np.ndarray
    Bu: np.ndarray
    By: np.ndarray
    My: np.ndarray
    Cz: np.ndarray
    groups: np.ndarray
    state_slices: tuple[slice, ...]
    residual_slices: tuple[slice, ...]

    @property
    def n_states(self) -> int:
        """Total observer state dimension."""
        return self.Ad.shape[0]

    @property
    def n_observers(self) -> int:
        """Number of residual generators."""
        return len(self.names)


def stack_observers(observers: Sequence[BankObserver], dt: float) -> StackedObservers:
    """Stack observers (from one or several banks) into one ZOH-discretised system.

    Parameters
    ----------
    observers : sequence of BankObserver
    dt : float
        Sample time [s]. Must equal the design's ``dt`` for a discrete-time design.
    """
    if not observers:
        raise DesignError("no observers to stack")
    design_dt = observers[0].observer.dt
    F = scipy.linalg.block_diag(*[o.observer.F for o in observers])
    Gu = np.vstack([o.Gu for o in observers])
    Gy = np.vstack([o.Gy for o in observers])
    m = Gu.shape[1]
    if design_dt:
        if abs(design_dt - dt) > 1e-12:
            raise DesignError(f"observers designed for dt = {design_dt} s used at dt = {dt} s")
        Ad, Bd = F, np.hstack([Gu, Gy])
    else:
        # each observer on its own: the stacked Ad is then exactly block diagonal (the
        # exponential of the whole block-diagonal F leaves round-off between the blocks)
        parts = [zoh(o.observer.F, np.hstack([o.Gu, o.Gy]), dt) for o in observers]
        Ad = scipy.linalg.block_diag(*[a for a, _ in parts])
        Bd = np.vstack([b for _, b in parts])
    My = np.vstack([o.My for o in observers])
    Cz = scipy.linalg.block_diag(*[o.Cz for o in observers])
    sizes_z = [o.observer.F.shape[0] for o in observers]
    sizes_r = [o.n_residuals for o in observers]
    zs = np.cumsum([0] + sizes_z)
    rs = np.cumsum([0] + sizes_r)
    groups = np.zeros((rs[-1], len(observers)))
    for i in range(len(observers)):
        groups[rs[i]:rs[i + 1], i] = 1.0
    return StackedObservers(
        names=tuple(o.name for o in observers), dt=dt, Ad=Ad, Bu=Bd[:, :m].copy(),
        By=Bd[:, m:].copy(), My=My, Cz=Cz, groups=groups,
        state_slices=tuple(slice(zs[i], zs[i + 1]) for i in range(len(observers))),
        residual_slices=tuple(slice(rs[i], rs[i + 1]) for i in range(len(observers))),
    )
