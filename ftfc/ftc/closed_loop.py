"""Everything designed for one closed loop: controller, both banks, signature, thresholds.

:func:`design_closed_loop` is pure: from a labelled model and the options it returns the frozen
:class:`ClosedLoopDesign` (what the linear and the JSBSim simulations run) and an info record
of what every step achieved.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ftfc.core.settings import AccommodationSettings
from ftfc.core.actuators import SegmentLayout
from ftfc.core.settings import EvaluationSettings
from ftfc.core.errors import DesignError
from ftfc.core.models import LinearModel, save_arrays
from ftfc.fdi.banks import ObserverBank, StackedObservers, actuator_bank, sensor_bank, stack_observers
from ftfc.ftc.lqr import OutputFeedback
from ftfc.fdi.signature import SignatureTable, fault_signature

__all__ = ["ClosedLoopDesign", "design_closed_loop", "export_design"]


@dataclass(frozen=True)
class ClosedLoopDesign:
    """A designed closed loop.

    Attributes
    ----------
    model : LinearModel
        The model everything was designed on (deviations from its trim point).
    controller : OutputFeedback
        ``u = u0 + G r - K y`` on the used measurements.
    sensor_bank, actuator_bank : ObserverBank
    signature : SignatureTable
    observers : StackedObservers
        Both banks, sensor bank first, discretised at ``dt``.
    evaluation : EvaluationSettings
    accommodation : AccommodationSettings
    layout : SegmentLayout
    dt : float
        Sample time of controller and observers [s].
    """

    model: LinearModel
    controller: OutputFeedback
    sensor_bank: ObserverBank
    actuator_bank: ObserverBank
    signature: SignatureTable
    observers: StackedObservers
    evaluation: EvaluationSettings
    accommodation: AccommodationSettings
    layout: SegmentLayout
    dt: float


def design_closed_loop(
    model: LinearModel,
    controller: OutputFeedback,
    poles: Sequence[complex] | float,
    thresholds: Mapping[str, float] | Mapping[str, Sequence[float] | float],
    layout: SegmentLayout,
    dt: float,
    E: np.ndarray | None = None,
    evaluation: Mapping[str, Any] | None = None,
    accommodation: AccommodationSettings | None = None,
    decouple_where_possible: bool = False,
) -> tuple[ClosedLoopDesign, dict]:
    """Design both banks on ``model`` and bundle them with the controller and the settings.

    Parameters
    ----------
    model : LinearModel or control.StateSpace
        Continuous-time model; one sensor per output, one channel per input. A python-control
        system is taken with its labels (:meth:`LinearModel.from_statespace`).
    controller : OutputFeedback
        Designed on the same model (its K is inputs x outputs).
    poles : complex or sequence
        Observer poles [1/s] for every observer of both banks (eq. 32).
    thresholds : mapping
        Either per residual name (``"sensor:beta": 0.07``) or per bank (``"sensor": 0.07``,
        ``"actuator": 0.005``); per-residual values win.
    layout : SegmentLayout
        The actuators of each input channel.
    dt : float
        Sample time [s] of the controller and observers.
    E : ndarray, optional
        Unknown input distribution matrix for both banks.
    evaluation : mapping, optional
        ``persistence``, ``filter_tau_s``, ``isolation_persistence``.
    accommodation : AccommodationSettings, optional
    decouple_where_possible : bool
        Observers for which no decoupling of ``E`` exists are designed without it
        (:func:`ftfc.fdi.banks.sensor_bank`) instead of refusing the design.

    Returns
    -------
    design : ClosedLoopDesign
    info : dict
        The bank design infos, the signature table, isolability, the controller's poles.
    """
    if not isinstance(model, LinearModel):
        model = LinearModel.from_statespace(model)
    if controller.K.shape != (model.n_inputs, model.n_outputs):
        raise DesignError(f"the controller's K is {controller.K.shape}, the model has "
                          f"{model.n_inputs} inputs and {model.n_outputs} outputs; design the "
                          "controller on this model")
    sb, sinfo = sensor_bank(model, poles, E, decouple_where_possible)
    ab, ainfo = actuator_bank(model, poles, E, decouple_where_possible)
    sig = fault_signature([sb, ab])
    per_name: dict[str, float] = {}
    for name in sig.residuals:
        bank = name.split(":", 1)[0]
        if name in thresholds:
            per_name[name] = float(thresholds[name])  # type: ignore[arg-type]
        elif bank in thresholds:
            per_name[name] = float(thresholds[bank])  # type: ignore[arg-type]
    ev = EvaluationSettings(per_name, **dict(evaluation or {}))
    ev.vector(sig.residuals)  # every residual needs a threshold
    stacked = stack_observers(sb.observers + ab.observers, dt)
    design = ClosedLoopDesign(model, controller, sb, ab, sig, stacked, ev,
                              accommodation or AccommodationSettings(), layout, dt)
    info = {
        "sensor_bank": sinfo.as_dict(),
        "actuator_bank": ainfo.as_dict(),
        "signature": sig.as_dict(),
        "not_isolable": [list(p) for p in sig.not_isolable_pairs()],
        # eig(A - B K C): the loop flown on the measurements
        "controller_closed_loop_poles": [[float(p.real), float(p.imag)]
                                         for p in controller.closed_loop_poles],
        "controller": dict(controller.info),
    }
    return design, info


def export_design(design: ClosedLoopDesign, path: str | Path) -> Path:
    """Write the design to ``.mat`` (MATLAB) or ``.npz`` (numpy) for use outside ftfc.

    Matrices: ``A``, ``B``, ``C``, ``D`` of the design model, ``K_lqr``, and for every observer
    ``sensor_<j>_<M>`` and ``actuator_<i>_<M>`` for M in F, T, K, H, with j and i counted from 1
    in bank order as in the paper (sensor j excludes output j; actuator i treats input i as
    unknown). Beside them: ``dt_s`` (sample time of controller and observers [s]; the observers'
    F is continuous unless the design model is discrete, ``model_dt_s`` > 0), the model's
    ``state_names``, ``input_names``, ``output_names`` and their ``*_units``, the trim point
    (``trim_names``, ``trim_values``, names carrying units), the signature table
    (``signature``, ``signature_faults``, ``signature_residuals``) and the thresholds of the
    residuals in the signature's order (``thresholds``, ``threshold_names``; residual units).
    In ``.mat`` every list of names is a cell array of strings (``{'beta', 'p', ...}``), not a
    space-padded character matrix.
    """
    path = Path(path)
    mat = path.suffix == ".mat"
    m = design.model

    def names(values) -> np.ndarray:
        # scipy.io.savemat writes an object array as a cell array, one string per cell
        out = np.empty(len(values), dtype=object) if mat else np.array(list(values), dtype=str)
        if mat:
            out[:] = [str(v) for v in values]
        return out

    residuals = design.signature.residuals
    data: dict[str, Any] = {
        "A": m.A, "B": m.B, "C": m.C, "D": m.D,
        "K_lqr": design.controller.K,
        "dt_s": np.array(float(design.dt)),
        "model_dt_s": np.array(float(m.dt)),
        "state_names": names(m.state_names), "input_names": names(m.input_names),
        "output_names": names(m.output_names),
        "state_units": names(m.state_units), "input_units": names(m.input_units),
        "output_units": names(m.output_units),
        "trim_names": names(list(m.trim.keys())),
        "trim_values": np.array([float(v) for v in m.trim.values()], dtype=float),
        "signature": design.signature.sensitive.astype(float),
        "signature_faults": names(design.signature.faults),
        "signature_residuals": names(residuals),
        "thresholds": design.evaluation.vector(residuals),
        "threshold_names": names(residuals),
    }
    for bank in (design.sensor_bank, design.actuator_bank):
        for j, o in enumerate(bank.observers, start=1):
            for M in ("F", "T", "K", "H"):
                data[f"{bank.kind}_{j}_{M}"] = getattr(o.observer, M)
    save_arrays(path, data)
    return path
