"""The controller the run-time loop flies: ``u = u0 + G r - K y`` on the measured outputs.

The loop closes on the used measurements ``y = C x`` (switched to the redundant sensor after a
sensor fault), never on the states, so the controller carries the gain ``K`` (m x p) that
multiplies ``y`` and reports the closed loop that is flown, ``eig(A - B K C)``.

*From a state gain.* LQR (:func:`control.lqr`) and the paper's eq. (31) give a state gain
``K_x`` (m x n). When C has full column rank (every state recoverable from y: C = I in the
paper's model and for the B747) the output gain ``K = K_x C^+`` (``C^+ = (C^T C)^-1 C^T``, the
inverse for a square C) gives ``K C = K_x``: the flown loop is the designed one. When it has not,
a state gain cannot be flown as it is; :func:`state_feedback` and :func:`lqr_design` refuse with
a :class:`DesignError` that says what to change (measure every state, or give the output gain
itself, :func:`output_feedback`; a static output-feedback LQR, Levine and Athans 1970, is not
implemented).

*Tracking.* The references ``r`` (q of them) command OUTPUTS, by name. The steady state
``(x_s, u_s) = (Nx r, Nu r)`` solves ``A Nx + B Nu = 0`` with the tracked outputs
``C_t Nx = I`` and the held outputs ``C_h Nx = 0`` (e.g. bank angle tracked, side-slip held at 0:
a coordinated turn; or both tracked: a steady side-slip), the classical feedforward of Franklin,
Powell and Emami-Naeini, *Feedback Control of Dynamic Systems*, section 7.9. Written on the
outputs, ``u = u0 + Nu r - K (y - C Nx r) = u0 + G r - K y`` with ``G = Nu + K C Nx`` (m x q).

The paper's gain (eq. 31) is not ``lqr(A, B, I, I)`` and no diagonal weighting we tried
reproduces it, so paper mode uses K as printed (:data:`ftfc.core.models.PAPER_K_LQR`).

Every function taking a model also takes a python-control ``StateSpace`` (its labels become the
names; see :meth:`ftfc.core.models.LinearModel.from_statespace`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ftfc.core.errors import DesignError, ModelError
from ftfc.core.models import LinearModel

__all__ = ["OutputFeedback", "lqr_design", "output_feedback", "output_gain", "state_feedback",
           "tracking_feedforward"]

# Relative tolerance of the full-column-rank test of C (singular values below it times the
# largest count as zero), as the rank decisions of the observer design (ftfc.fdi.uio).
RANK_RTOL = 1e-9


@dataclass(frozen=True)
class OutputFeedback:
    """``u = u0 + G r - K y``: what the run-time loop flies on the used measurements y.

    Attributes
    ----------
    K : ndarray (m, p)
        Output gain [input unit per output unit].
    u0 : ndarray (m,)
        Constant input (eq. 32's ``u = [1, 1]`` in paper mode) [input units].
    reference_gain : ndarray (m, q)
        ``G = Nu + K C Nx``: what multiplies the references.
    reference_names : tuple of str
        The OUTPUTS the q references command (model output names), in the order of r.
    held_zero : tuple of str
        Outputs held at zero in the tracking steady state.
    Nx : ndarray (n, q), Nu : ndarray (m, q)
        The steady state that holds ``r`` (q = 0: no tracking).
    closed_loop_poles : ndarray
        Eigenvalues of ``A - B K C``, the flown closed loop [1/s] (z-plane for a discrete
        model), sorted by real part.
    K_state : ndarray (m, n) or None
        The state gain the output gain was made from (``K C = K_state``), None for a given output
        gain.
    info : dict
        How K was obtained (``"paper eq. (31)"``, the LQR weights, ``"given"``).
    """

    K: np.ndarray
    u0: np.ndarray
    reference_gain: np.ndarray
    reference_names: tuple[str, ...]
    held_zero: tuple[str, ...]
    Nx: np.ndarray
    Nu: np.ndarray
    closed_loop_poles: np.ndarray
    K_state: np.ndarray | None = None
    info: Mapping = field(default_factory=dict)


def _model(model) -> LinearModel:
    return model if isinstance(model, LinearModel) else LinearModel.from_statespace(model)


def _output_index(model: LinearModel, name: str, role: str) -> int:
    try:
        return model.index("output", name)
    except ModelError:
        raise DesignError(f"{role} {name!r} is not an output of the model; outputs are "
                          f"{list(model.output_names)}") from None


def tracking_feedforward(model: LinearModel, tracked: Sequence[str],
                         held_zero: Sequence[str] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Steady state ``(Nx, Nu)``: ``A Nx + B Nu = 0``, tracked OUTPUTS = r, held outputs = 0.

    Parameters
    ----------
    model : LinearModel or control.StateSpace
    tracked : sequence of str
        Output names, one per reference, in the order of r.
    held_zero : sequence of str
        Output names held at zero.

    Returns
    -------
    Nx : ndarray (n, q), Nu : ndarray (m, q)

    For a lateral model tracking ``phi`` with ``beta`` held at zero (a coordinated steady turn),
    or tracking both, the equations are square. An underdetermined set takes the least-squares
    (minimum-norm) solution; an inconsistent one is a :class:`DesignError`. In discrete time
    (``dt > 0``) the steady state is ``x = A x + B u``.
    """
    model = _model(model)
    n, m, q = model.n_states, model.n_inputs, len(tracked)
    both = set(tracked) & set(held_zero)
    if both:
        raise DesignError(f"output(s) {sorted(both)} both tracked and held at zero; choose one")
    A = model.A - np.eye(n) if model.dt else model.A
    rows, rhs = [np.hstack([A, model.B])], [np.zeros((n, q))]
    for j, name in enumerate(tracked):
        rows.append(np.hstack([model.C[[_output_index(model, name, "tracked output")]],
                               np.zeros((1, m))]))
        t = np.zeros((1, q))
        t[0, j] = 1.0
        rhs.append(t)
    for name in held_zero:
        rows.append(np.hstack([model.C[[_output_index(model, name, "held output")]],
                               np.zeros((1, m))]))
        rhs.append(np.zeros((1, q)))
    M, R = np.vstack(rows), np.vstack(rhs)
    sol, *_ = np.linalg.lstsq(M, R, rcond=None)
    if np.linalg.norm(M @ sol - R) > 1e-8 * max(1.0, np.linalg.norm(R)):
        raise DesignError(f"no steady state holds the outputs {list(tracked)} at their references "
                          f"with {list(held_zero)} at zero; track or hold fewer outputs")
    return sol[:n], sol[n:]


def output_gain(model: LinearModel, K_state: np.ndarray) -> np.ndarray:
    """The output gain ``K = K_state C^+`` that flies a state gain on ``y = C x`` exactly.

    Raises
    ------
    DesignError
        C has not full column rank (some state combination is not measured), so no output gain
        reproduces ``K_state``.
    """
    model = _model(model)
    n, p = model.n_states, model.n_outputs
    K_state = np.asarray(K_state, dtype=float)
    if K_state.shape != (model.n_inputs, n):
        raise DesignError(f"state gain has shape {K_state.shape}, expected {(model.n_inputs, n)} "
                          "(inputs x states)")
    _require_every_state(model)
    C = model.C
    if p == n and np.array_equal(C, np.eye(n)):
        return K_state.copy()  # y = x (the paper, the B747): the state gain itself, bit for bit
    if p == n:
        return np.linalg.solve(C.T, K_state.T).T  # K = K_state C^-1
    return np.linalg.lstsq(C.T, K_state.T, rcond=None)[0].T  # K = K_state C^+, K C = K_state


def _require_every_state(model: LinearModel) -> None:
    """DesignError unless C has full column rank (a state gain can then be flown on y)."""
    n, p = model.n_states, model.n_outputs
    s = np.linalg.svd(model.C, compute_uv=False)
    rank = int(np.sum(s > RANK_RTOL * s[0])) if s.size and s[0] > 0 else 0
    if rank < n:
        raise DesignError(
            f"a state-feedback gain (LQR or eq. 31) needs every state from the outputs, but the "
            f"model's C ({p} x {n}, outputs {list(model.output_names)}, states "
            f"{list(model.state_names)}) has rank {rank} < {n}: measure every state (C of full "
            f"column rank), or give the output gain itself (controller.gain = 'given' with K of "
            f"shape {model.n_inputs} x {p}, inputs x outputs)")


def _result(model: LinearModel, K: np.ndarray, u0, tracked, held_zero, info,
            K_state: np.ndarray | None) -> OutputFeedback:
    K = np.asarray(K, dtype=float)
    if K.shape != (model.n_inputs, model.n_outputs):
        raise DesignError(
            f"gain K has shape {K.shape}, expected {(model.n_inputs, model.n_outputs)} (inputs x "
            f"outputs {list(model.output_names)}: the loop flies u = u0 + G r - K y)")
    tracked, held_zero = tuple(tracked), tuple(held_zero)
    if tracked:
        Nx, Nu = tracking_feedforward(model, tracked, held_zero)
    else:
        Nx, Nu = np.zeros((model.n_states, 0)), np.zeros((model.n_inputs, 0))
    u0 = np.zeros(model.n_inputs) if u0 is None else np.asarray(u0, dtype=float).ravel()
    if u0.shape != (model.n_inputs,):
        raise DesignError(f"u0 needs {model.n_inputs} entries, got {u0.size}")
    G = Nu + K @ model.C @ Nx  # C = I: K @ I is K exactly, the numbers of the state form
    cl = np.linalg.eigvals(model.A - model.B @ K @ model.C)
    return OutputFeedback(K=K, u0=u0, reference_gain=G, reference_names=tracked,
                          held_zero=held_zero, Nx=Nx, Nu=Nu,
                          closed_loop_poles=cl[np.argsort(cl.real)],
                          K_state=None if K_state is None else np.asarray(K_state, dtype=float),
                          info=dict(info))


def output_feedback(model: LinearModel, K: np.ndarray, u0: Sequence[float] | None = None,
                    tracked: Sequence[str] = (), held_zero: Sequence[str] = (),
                    source: str = "given") -> OutputFeedback:
    """Wrap a given output gain ``K`` (m x p, inputs x outputs) as an :class:`OutputFeedback`.

    Parameters
    ----------
    model : LinearModel or control.StateSpace
    K : ndarray (m, p)
    u0, tracked, held_zero
        As :class:`OutputFeedback` and :func:`tracking_feedforward` (output names).
    source : str
        Stored in ``info``.
    """
    return _result(_model(model), K, u0, tracked, held_zero, {"source": source}, None)


def state_feedback(model: LinearModel, K: np.ndarray, u0: Sequence[float] | None = None,
                   tracked: Sequence[str] = (), held_zero: Sequence[str] = (),
                   source: str = "given state gain") -> OutputFeedback:
    """Fly a given STATE gain (m x n, e.g. the paper's eq. 31) on the outputs: ``K_y = K C^+``.

    Raises :class:`DesignError` when C has not full column rank (see :func:`output_gain`).
    """
    model = _model(model)
    K = np.asarray(K, dtype=float)
    return _result(model, output_gain(model, K), u0, tracked, held_zero, {"source": source}, K)


def lqr_design(model: LinearModel, Q: np.ndarray | Sequence[float], R: np.ndarray | Sequence[float],
               u0: Sequence[float] | None = None, tracked: Sequence[str] = (),
               held_zero: Sequence[str] = ()) -> OutputFeedback:
    """LQR state gain minimising ``integral(x^T Q x + u^T R u)`` by :func:`control.lqr`, flown
    on the outputs (``K_y = K_x C^+``, see :func:`output_gain`).

    Parameters
    ----------
    model : LinearModel or control.StateSpace
        Continuous time (:func:`control.lqr`), or discrete (``dt > 0``: :func:`control.dlqr`,
        the sum of ``x^T Q x + u^T R u`` over samples).
    Q, R : ndarray or sequence
        Weights on the states and inputs; a 1-D sequence is the diagonal. Units: 1/(state
        unit)^2, 1/(input unit)^2.
    u0, tracked, held_zero
        As :class:`OutputFeedback` and :func:`tracking_feedforward` (output names).

    Raises
    ------
    DesignError
        The Riccati equation has no stabilising solution, or C has not full column rank.
    """
    model = _model(model)
    Q = np.diag(Q) if np.ndim(Q) == 1 else np.asarray(Q, dtype=float)
    R = np.diag(R) if np.ndim(R) == 1 else np.asarray(R, dtype=float)
    _require_every_state(model)  # before the Riccati equation: say what to change first
    try:
        import control  # imported here: a run that only flies a design never needs it

        solve = control.dlqr if model.dt else control.lqr
        K, _, _ = solve(model.A, model.B, Q, R)
    except Exception as exc:  # python-control raises several types for unsolvable Riccati eqs
        raise DesignError(f"LQR design failed ({exc}); check that (A, B) is stabilisable and "
                          "Q >= 0, R > 0") from None
    K = np.asarray(K, dtype=float)
    return _result(model, output_gain(model, K), u0, tracked, held_zero,
                   {"source": "lqr", "Q": np.asarray(Q).tolist(), "R": np.asarray(R).tolist()}, K)
