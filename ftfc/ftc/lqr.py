"""State feedback: LQR through python-control, and reference feedforward.

The control law is ``u = u0 + Nu r - K (x - Nx r)`` with ``r`` the tracked reference (e.g. a
bank-angle command) and ``(Nx, Nu)`` the steady state that holds ``r`` (the classical
feedforward, Franklin, Powell and Emami-Naeini, *Feedback Control of Dynamic Systems*, section
7.9). The paper's gain (eq. 31) is not ``lqr(A, B, I, I)`` and no diagonal weighting we tried
reproduces it, so paper mode uses K as printed (:data:`ftfc.core.models.PAPER_K_LQR`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ftfc.core.errors import DesignError
from ftfc.core.models import LinearModel

__all__ = ["StateFeedback", "lqr_design", "state_feedback", "tracking_feedforward"]


@dataclass(frozen=True)
class StateFeedback:
    """``u = u0 + Nu r - K (x - Nx r)``.

    Attributes
    ----------
    K : ndarray (m, n)
    u0 : ndarray (m,)
        Constant input (eq. 32's ``u = [1, 1]`` in paper mode) [input units].
    Nx : ndarray (n, q), Nu : ndarray (m, q)
        Feedforward for the q tracked references (q = 0: none).
    reference_names : tuple of str
        The states the references command.
    closed_loop_poles : ndarray
        Eigenvalues of A - B K [1/s].
    info : dict
        How K was obtained (``"paper eq. (31)"``, or the LQR weights).
    """

    K: np.ndarray
    u0: np.ndarray
    Nx: np.ndarray
    Nu: np.ndarray
    reference_names: tuple[str, ...]
    closed_loop_poles: np.ndarray
    info: Mapping = field(default_factory=dict)

    @property
    def reference_gain(self) -> np.ndarray:
        """``Nu + K Nx`` (m, q): what multiplies the reference in ``u = u0 + G r - K x``."""
        return self.Nu + self.K @ self.Nx


def tracking_feedforward(model: LinearModel, tracked: Sequence[str],
                         held_zero: Sequence[str] = ()) -> tuple[np.ndarray, np.ndarray]:
    """Steady state ``(Nx, Nu)`` with ``A Nx + B Nu = 0``, tracked states = r, others held at 0.

    For a lateral model tracking ``phi`` with ``beta`` held at zero (a coordinated steady turn)
    the equations are square. An underdetermined set takes the least-squares (minimum-norm)
    solution; an inconsistent one is a :class:`DesignError`.
    """
    n, m = model.n_states, model.n_inputs
    rows, rhs = [np.hstack([model.A, model.B])], [np.zeros((n, len(tracked)))]
    for j, name in enumerate(tracked):
        e = np.zeros((1, n + m))
        e[0, model.index("state", name)] = 1.0
        rows.append(e)
        t = np.zeros((1, len(tracked)))
        t[0, j] = 1.0
        rhs.append(t)
    for name in held_zero:
        e = np.zeros((1, n + m))
        e[0, model.index("state", name)] = 1.0
        rows.append(e)
        rhs.append(np.zeros((1, len(tracked))))
    M, R = np.vstack(rows), np.vstack(rhs)
    sol, *_ = np.linalg.lstsq(M, R, rcond=None)
    if np.linalg.norm(M @ sol - R) > 1e-8 * max(1.0, np.linalg.norm(R)):
        raise DesignError(f"no steady state holds {list(tracked)} with {list(held_zero)} at zero")
    return sol[:n], sol[n:]


def _result(model, K, u0, tracked, held_zero, info) -> StateFeedback:
    K = np.asarray(K, dtype=float)
    if K.shape != (model.n_inputs, model.n_states):
        raise DesignError(f"gain K has shape {K.shape}, expected {(model.n_inputs, model.n_states)}")
    if tracked:
        Nx, Nu = tracking_feedforward(model, tracked, held_zero)
    else:
        Nx, Nu = np.zeros((model.n_states, 0)), np.zeros((model.n_inputs, 0))
    u0 = np.zeros(model.n_inputs) if u0 is None else np.asarray(u0, dtype=float).ravel()
    if u0.shape != (model.n_inputs,):
        raise DesignError(f"u0 needs {model.n_inputs} entries, got {u0.size}")
    cl = np.linalg.eigvals(model.A - model.B @ K)
    return StateFeedback(K, u0, Nx, Nu, tuple(tracked), cl[np.argsort(cl.real)], dict(info))


def state_feedback(model: LinearModel, K: np.ndarray, u0: Sequence[float] | None = None,
                   tracked: Sequence[str] = (), held_zero: Sequence[str] = (),
                   source: str = "given") -> StateFeedback:
    """Wrap a given gain (e.g. the paper's eq. 31) as a :class:`StateFeedback`."""
    return _result(model, K, u0, tracked, held_zero, {"source": source})


def lqr_design(model: LinearModel, Q: np.ndarray | Sequence[float], R: np.ndarray | Sequence[float],
               u0: Sequence[float] | None = None, tracked: Sequence[str] = (),
               held_zero: Sequence[str] = ()) -> StateFeedback:
    """LQR gain minimising ``integral(x^T Q x + u^T R u)`` by :func:`control.lqr`.

    Parameters
    ----------
    model : LinearModel
    Q, R : ndarray or sequence
        Weights; a 1-D sequence is the diagonal. Units: 1/(state unit)^2, 1/(input unit)^2.
    u0, tracked, held_zero
        As :class:`StateFeedback` and :func:`tracking_feedforward`.
    """
    Q = np.diag(Q) if np.ndim(Q) == 1 else np.asarray(Q, dtype=float)
    R = np.diag(R) if np.ndim(R) == 1 else np.asarray(R, dtype=float)
    try:
        import control  # imported here: a run that only flies a design never needs it

        K, _, _ = control.lqr(model.A, model.B, Q, R)
    except Exception as exc:  # python-control raises several types for unsolvable Riccati eqs
        raise DesignError(f"LQR design failed ({exc}); check that (A, B) is stabilisable and "
                          "Q >= 0, R > 0") from None
    return _result(model, np.asarray(K), u0, tracked, held_zero,
                   {"source": "lqr", "Q": np.asarray(Q).tolist(), "R": np.asarray(R).tolist()})
