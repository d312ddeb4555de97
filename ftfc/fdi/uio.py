"""Full-order unknown input observer: the design procedure of the paper, section 2.2.1.

For ``x' = A x + B u + E d``, ``y = C x`` the observer (paper eq. 12)

    z' = F z + T B u + K y,        x_hat = z + H y

has an estimation error ``e = x - x_hat`` with ``e' = F e`` whatever the unknown input ``d`` is,
provided (eq. 15-19)

    (H C - I) E = 0,   T = I - H C,   F = A - H C A - K1 C Hurwitz,   K2 = F H,   K = K1 + K2.

The procedure (after Chen and Patton, *Robust Model-Based Fault Diagnosis for Dynamic Systems*,
Kluwer 1999, section 3.2, which the paper follows):

1. rank(C E) = rank(E), else no UIO exists;
2. H = E [(C E)^T C E]^-1 (C E)^T, T = I - H C, A1 = T A;
3. if (C, A1) is observable, place the poles of F = A1 - K1 C;
4. otherwise take the observable canonical decomposition
   ``P A1 P^-1 = [[A11, 0], [A12, A22]]``, ``C P^-1 = [C*, 0]``; refuse if A22 has an eigenvalue
   that is not stable, else place the poles of ``A11 - Kp1 C*`` and set
   ``K1 = P^-1 [Kp1; Kp2]`` (we take Kp2 = 0);
5. F = A1 - K1 C, K = K1 + F H.

The same algebra holds for a discrete-time model ``x[k+1] = A x[k] + ...`` (pass ``dt > 0``);
then "stable" means inside the unit circle and ``poles`` are z-plane poles.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ftfc.core.errors import DesignError

__all__ = ["UnknownInputObserver", "UIOInfo", "design_uio", "place_observer_gain"]

# Relative tolerance of the rank decisions: singular values below RANK_RTOL * largest count as
# zero. 1e-9 is far above round-off of the O(1)-O(10) matrices of flight dynamics (1e-15) and far
# below any physical coupling a linearisation resolves (1e-6).
RANK_RTOL = 1e-9


def _rank(M: np.ndarray) -> int:
    if M.size == 0:
        return 0
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > RANK_RTOL * max(s[0], 1.0)))


@dataclass(frozen=True)
class UnknownInputObserver:
    """The matrices of an unknown input observer, paper eq. (12) and (15)-(19).

    Attributes
    ----------
    F : ndarray (n, n)
        Observer dynamic matrix, Hurwitz (or Schur for ``dt > 0``).
    T : ndarray (n, n)
        ``I - H C``, eq. (16); the input enters as ``T B u``.
    K : ndarray (n, p)
        Output gain ``K1 + F H``, eq. (19).
    H : ndarray (n, p)
        Unknown-input decoupling gain, eq. (15).
    K1 : ndarray (n, p)
        The pole-placement part of ``K``.
    dt : float
        0 for continuous time, else the sample time [s].
    """

    F: np.ndarray
    T: np.ndarray
    K: np.ndarray
    H: np.ndarray
    K1: np.ndarray
    dt: float = 0.0

    def __post_init__(self) -> None:
        for name in ("F", "T", "K", "H", "K1"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)


@dataclass(frozen=True)
class UIOInfo:
    """What :func:`design_uio` checked and achieved.

    Attributes
    ----------
    rank_E, rank_CE : int
        The ranks compared in step 1.
    n_states, n_outputs, n_unknown_inputs : int
    observable : bool
        Whether (C, A1) is observable (step 3) or needed the decomposition (step 4).
    observability_rank : int
        Rank of the observability matrix of (C, A1), the dimension ``n1`` of the observable part.
    observability_index : int
        The smallest k with rank [C; C A1; ...; C A1^(k-1)] equal to ``observability_rank``.
    requested_poles, placed_poles : ndarray
        What was asked and the eigenvalues of F as designed (sorted by real part).
    unobservable_modes : ndarray
        Eigenvalues of A22 kept in F (empty when observable).
    decoupling_residual : float
        ``||(H C - I) E||``, zero up to round-off (eq. 15).
    condition_CE : float
        Condition number of ``(C E)^T C E`` (inf when E is empty: nothing inverted).
    notes : tuple of str
        Decisions taken on the user's behalf (poles spread, E reduced to its column space, ...).
    """

    rank_E: int
    rank_CE: int
    n_states: int
    n_outputs: int
    n_unknown_inputs: int
    observable: bool
    observability_rank: int
    observability_index: int
    requested_poles: np.ndarray
    placed_poles: np.ndarray
    unobservable_modes: np.ndarray
    decoupling_residual: float
    condition_CE: float
    notes: tuple[str, ...] = field(default_factory=tuple)

    def as_dict(self) -> dict:
        """JSON-ready view (complex poles as ``[re, im]`` pairs)."""

        def cplx(v: np.ndarray) -> list[list[float]]:
            return [[float(np.real(x)), float(np.imag(x))] for x in np.atleast_1d(v)]

        return {
            "rank_E": self.rank_E,
            "rank_CE": self.rank_CE,
            "n_states": self.n_states,
            "n_outputs": self.n_outputs,
            "n_unknown_inputs": self.n_unknown_inputs,
            "observable": self.observable,
            "observability_rank": self.observability_rank,
            "observability_index": self.observability_index,
            "requested_poles": cplx(self.requested_poles),
            "placed_poles": cplx(self.placed_poles),
            "unobservable_modes": cplx(self.unobservable_modes),
            "decoupling_residual": self.decoupling_residual,
            "condition_CE": self.condition_CE,
            "notes": list(self.notes),
        }


def _fmt(lam: complex) -> str:
    """An eigenvalue for a message: ``-0.5``, ``0``, ``-0.37+0.98j``."""
    lam = complex(lam)
    re = 0.0 if abs(lam.real) < 1e-12 else lam.real
    if abs(lam.imag) < 1e-12:
        return f"{re:.4g}"
    return f"{re:.4g}{lam.imag:+.4g}j"


def _is_stable(ev: np.ndarray, dt: float) -> np.ndarray:
    return np.abs(ev) < 1.0 if dt else np.real(ev) < 0.0


def _spread_poles(poles: np.ndarray, max_mult: int, dt: float) -> tuple[np.ndarray, list[str]]:
    """Make every pole's multiplicity at most ``max_mult`` (what place_poles can assign).

    ``scipy.signal.place_poles`` assigns a pole at most rank(C) times (it builds a diagonalisable
    F). Extra copies of a real pole ``s`` go to ``s (1 + 0.05 k)``, k = 1, 2, ... (in discrete
    time the radius is scaled the same way), i.e. 5 % faster each: close to what was asked,
    well conditioned, and said in the info notes.
    """
    notes: list[str] = []
    out: list[complex] = []
    counts = Counter(np.round(poles, 12).tolist())
    for value, mult in counts.items():
        keep = min(mult, max_mult)
        out.extend([value] * keep)
        extra = []
        for k in range(1, mult - keep + 1):
            if dt:
                extra.append(value * (1.0 - 0.05 * k))
            else:
                extra.append(value * (1.0 + 0.05 * k))
        if extra:
            shown = ", ".join(f"{np.real(e):.4g}" if np.imag(e) == 0 else f"{e:.4g}" for e in extra)
            notes.append(
                f"pole {np.real(value):.4g} asked {mult} times but rank(C) = {max_mult} allows "
                f"{max_mult}; placed {keep} there and {shown}"
            )
            out.extend(extra)
    return np.array(out), notes


def place_observer_gain(A: np.ndarray, C: np.ndarray, poles: np.ndarray, dt: float = 0.0
                        ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Gain ``L`` with eig(A - L C) at ``poles`` (by duality, scipy's ``place_poles`` on A^T, C^T).

    Returns ``(L, placed_poles, notes)``. Poles repeated more than rank(C) times are spread
    (see :func:`_spread_poles`).
    """
    n = A.shape[0]
    poles = np.asarray(poles, dtype=complex).ravel()
    if poles.size != n:
        raise DesignError(f"{poles.size} observer poles given for {n} states to place")
    r = _rank(C)
    if r == 0:
        raise DesignError("no output to place observer poles with (C is zero)")
    poles, notes = _spread_poles(poles, r, dt)
    if np.all(np.abs(poles.imag) < 1e-14):
        poles = poles.real
    import warnings

    try:
        with warnings.catch_warnings():
            # YT's "convergence not reached" only concerns the robustness optimisation; the
            # accuracy of the placed poles is checked below.
            warnings.simplefilter("ignore", UserWarning)
            import scipy.signal  # here: flying a design does not need it

            res = scipy.signal.place_poles(A.T, C.T, poles, method="YT", maxiter=100)
    except ValueError as exc:
        raise DesignError(f"pole placement failed: {exc}") from None
    L = res.gain_matrix.T
    placed = np.linalg.eigvals(A - L @ C)
    # Every requested pole must be matched by a placed one (1e-6 relative: far above round-off
    # of a well-posed placement, far below any difference a user would choose on purpose).
    got = list(placed)
    for want in poles:
        j = int(np.argmin([abs(g - want) for g in got]))
        if abs(got[j] - want) > 1e-6 * max(1.0, abs(want)):
            raise DesignError(
                "pole placement failed: asked " + ", ".join(f"{complex(p):.4g}" for p in poles)
                + ", got " + ", ".join(f"{complex(p):.4g}" for p in placed)
                + "; (C, A1) is close to unobservable, choose other poles or outputs")
        got.pop(j)
    return L, placed[np.argsort(placed.real)], notes


def _observability(A: np.ndarray, C: np.ndarray) -> tuple[int, int, np.ndarray]:
    """Rank, index and matrix of the observability matrix [C; C A; ...; C A^(n-1)]."""
    n = A.shape[0]
    blocks = [C]
    rank_prev, index = _rank(C), 1
    for k in range(1, n):
        blocks.append(blocks[-1] @ A)
        r = _rank(np.vstack(blocks))
        if r > rank_prev:
            rank_prev, index = r, k + 1
    return rank_prev, index, np.vstack(blocks)


def design_uio(
    A: np.ndarray,
    C: np.ndarray,
    E: np.ndarray | None,
    poles: np.ndarray,
    *,
    dt: float = 0.0,
    state_names: tuple[str, ...] | None = None,
) -> tuple[UnknownInputObserver, UIOInfo]:
    """Design a full-order unknown input observer by the paper's procedure 2.2.1.

    Parameters
    ----------
    A : ndarray (n, n)
        State matrix of the model the observer runs on.
    C : ndarray (p, n)
        Output matrix of the outputs the observer is driven by.
    E : ndarray (n, q) or None
        Unknown input distribution matrix, eq. (11); ``None`` or an empty array gives an ordinary
        (Luenberger) observer, ``H = 0``, ``T = I``.
    poles : array_like (n,)
        Wanted eigenvalues of F [1/s] (z-plane values when ``dt > 0``). With the decomposition of
        step 4 only the first ``n1`` (the observable dimension) are used; the unobservable modes
        stay as they are.
    dt : float
        0 for continuous time; the sample time [s] of a discrete model.
    state_names : tuple of str, optional
        Used to name the state a refused mode lives in.

    Returns
    -------
    observer : UnknownInputObserver
    info : UIOInfo

    Raises
    ------
    DesignError
        rank(C E) != rank(E) (no UIO decouples E from these outputs), or an unobservable mode of
        (C, A1) is not stable (eq. step 4), or the poles cannot be placed.
    """
    A = np.asarray(A, dtype=float)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    n = A.shape[0]
    if A.shape != (n, n) or C.shape[1] != n:
        raise DesignError(f"shapes do not agree: A {A.shape}, C {C.shape}")
    p = C.shape[0]
    E = np.zeros((n, 0)) if E is None else np.asarray(E, dtype=float).reshape(n, -1)
    notes: list[str] = []
    poles = np.asarray(poles, dtype=complex).ravel()
    if poles.size != n:
        raise DesignError(f"{poles.size} observer poles given for {n} states; give one per state")

    # Step 1: existence of the decoupling H.
    rank_E, rank_CE = _rank(E), _rank(C @ E)
    if rank_E != rank_CE:
        raise DesignError(
            f"no unknown input observer exists: rank(CE) = {rank_CE} < rank(E) = {rank_E}, so "
            "these outputs cannot separate the unknown inputs; measure more outputs or decouple "
            "fewer inputs"
        )
    if rank_E < E.shape[1]:
        # Dependent columns of E make (CE)^T CE singular; the decoupling condition (15) depends
        # only on the column space of E, so use an orthonormal basis of it.
        E = scipy.linalg.orth(E, rcond=RANK_RTOL) if rank_E else np.zeros((n, 0))
        notes.append(f"E has dependent columns; used an orthonormal basis of rank {rank_E}")

    # Step 2: H, T, A1.
    if E.shape[1]:
        CE = C @ E
        G = CE.T @ CE
        cond = float(np.linalg.cond(G))
        H = E @ np.linalg.solve(G, CE.T)
    else:
        cond = float("inf")
        H = np.zeros((n, p))
    T = np.eye(n) - H @ C
    A1 = T @ A

    # Steps 3 and 4.
    n1, index, O = _observability(A1, C)
    unobservable = np.zeros(0, dtype=complex)
    if n1 == n:
        K1, placed, pnotes = place_observer_gain(A1, C, poles, dt)
        notes += pnotes
    else:
        # Orthonormal observable canonical decomposition: the unobservable subspace null(O) is
        # A1-invariant, so with Q = [Qo, Qu], P = Q^T: P A1 P^-1 = [[A11, 0], [A12, A22]].
        _, _, Vt = np.linalg.svd(O)
        Q = Vt.T
        Qo, Qu = Q[:, :n1], Q[:, n1:]
        A11 = Qo.T @ A1 @ Qo
        A22 = Qu.T @ A1 @ Qu
        Cstar = C @ Qo
        unobservable = np.linalg.eigvals(A22)
        bad = unobservable[~_is_stable(unobservable, dt)]
        if bad.size:
            names = state_names or tuple(f"x{i + 1}" for i in range(n))
            parts = []
            for lam in bad:
                w, v = np.linalg.eig(A22)
                vec = Qu @ v[:, int(np.argmin(np.abs(w - lam)))]
                major = names[int(np.argmax(np.abs(vec)))]
                parts.append(f"{_fmt(lam)} (mostly {major})")
            where = "outside the unit circle" if dt else "with non-negative real part"
            raise DesignError(
                "no unknown input observer exists: (C, A1) has unobservable mode(s) "
                f"{', '.join(parts)} {where}, which no gain can move; measure an output that sees "
                "this mode or decouple fewer unknown inputs"
            )
        if n1:
            Kp1, placed_obs, pnotes = place_observer_gain(A11, Cstar, poles[:n1], dt)
            notes += pnotes
        else:
            Kp1 = np.zeros((0, p))
        notes.append(
            f"(C, A1) not observable: placed {n1} poles, kept unobservable mode(s) "
            + ", ".join(_fmt(x) for x in unobservable)
        )
        K1 = Qo @ Kp1  # Kp2 = 0
        placed = np.linalg.eigvals(A1 - K1 @ C)
        placed = placed[np.argsort(placed.real)]

    # Step 5.
    F = A1 - K1 @ C
    K = K1 + F @ H
    eig_F = np.linalg.eigvals(F)
    if not np.all(_is_stable(eig_F, dt)):
        raise DesignError(f"designed F is not stable (eigenvalues {eig_F}); choose stable poles")
    info = UIOInfo(
        rank_E=rank_E,
        rank_CE=rank_CE,
        n_states=n,
        n_outputs=p,
        n_unknown_inputs=E.shape[1],
        observable=n1 == n,
        observability_rank=n1,
        observability_index=index,
        requested_poles=poles,
        placed_poles=eig_F[np.argsort(eig_F.real)],
        unobservable_modes=unobservable,
        decoupling_residual=float(np.linalg.norm((H @ C - np.eye(n)) @ E)) if E.size else 0.0,
        condition_CE=cond,
        notes=tuple(notes),
    )
    return UnknownInputObserver(F=F, T=T, K=K, H=H, K1=K1, dt=dt), info
