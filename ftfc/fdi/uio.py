"""Full-order unknown input observer: the design procedure of the paper, section 2.2.1.

For ``x' = A x + B u + E d``, ``y = C x`` the observer (paper eq. 12)

    z' = F z + T B u + K y,        x_hat = z + H y

has an estimation error ``e = x - x_hat`` with ``e' = F e`` whatever the unknown input ``d`` is,
provided (eq. 15-19)

    (H C - I) E = 0,   T = I - H C,   F = A - H C A - K1 C Hurwitz,   K2 = F H,   K = K1 + K2.

The procedure (after Chen and Patton, *Robust Model-Based Fault Diagnosis for Dynamic Systems*,
Kluwer 1999, section 3.2, which the paper follows):

1. rank(C E) = rank(E), else no UIO exists;
2. H = E [(C E)^T C E]^-1 (C E)^T, T = I - H C, A1 = T A (eq. 15-16; computed as
   ``H = E (C E)^+`` from the singular value decomposition of ``C E``, the same matrix in exact
   arithmetic without squaring the condition number of ``C E``, see :func:`decoupling_gain`);
3. if (C, A1) is observable, place the poles of F = A1 - K1 C;
4. otherwise take the observable canonical decomposition
   ``P A1 P^-1 = [[A11, 0], [A12, A22]]``, ``C P^-1 = [C*, 0]``; refuse if A22 has an eigenvalue
   that is not stable, else place the poles of ``A11 - Kp1 C*`` and set
   ``K1 = P^-1 [Kp1; Kp2]`` (we take Kp2 = 0);
5. F = A1 - K1 C, K = K1 + F H.

The same algebra holds for a discrete-time model ``x[k+1] = A x[k] + ...`` (pass ``dt > 0``);
then "stable" means inside the unit circle and ``poles`` are z-plane poles.

Dependent rows of C (a variable measured twice) carry no more information than an independent
set of them, but ``scipy.signal.place_poles`` refuses them: the design runs on an orthonormal
basis ``C_c = W C`` of the row space of C and the gains are mapped back (``H = H_c W``,
``K = K_c W``), so the observer still takes the whole output vector.

:func:`design_uio` also takes a python-control ``StateSpace`` in place of A (A, C and the
sample time are read from it; python-control is not imported by this module).
"""

from __future__ import annotations

import sys
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ftfc.core.errors import DesignError

__all__ = ["UnknownInputObserver", "UIOInfo", "decoupling_gain", "design_uio", "place_observer_gain"]

# Relative tolerance of the rank decisions: singular values below RANK_RTOL * scale count as
# zero, the scale being the matrix's largest singular value (or, for a product such as C E, the
# product of its factors' norms: a C E that is round-off next to ||C|| ||E|| has rank 0). Purely
# relative, so units do not decide a rank (an E given in small units is not "zero"). 1e-9 is far
# above round-off (1e-16 relative) and far below any coupling a linearisation resolves (1e-6).
RANK_RTOL = 1e-9


def _svals(M: np.ndarray) -> np.ndarray:
    return np.linalg.svd(M, compute_uv=False) if M.size else np.zeros(0)


def _rank(M: np.ndarray, scale: float | None = None) -> int:
    """Numerical rank: singular values above ``RANK_RTOL * scale`` (default: the largest)."""
    s = _svals(M)
    if s.size == 0 or s[0] == 0.0:
        return 0
    return int(np.sum(s > RANK_RTOL * (s[0] if scale is None else scale)))


def decoupling_gain(C: np.ndarray, E: np.ndarray) -> tuple[np.ndarray, float]:
    """The decoupling gain ``H = E (C E)^+`` of eq. (15) and the condition number of ``C E``.

    With rank(C E) = rank(E) (step 1) this is the paper's and Chen and Patton's
    ``H = E [(C E)^T C E]^-1 (C E)^T`` (eq. 15 solved for the minimum-norm H), computed from
    the singular value decomposition of ``C E`` instead of the normal equations: those square
    the condition number, and an unknown input that the outputs see weakly (cond(C E) ~ 1e8)
    would leave ``(H C - I) E`` at O(0.1) instead of O(eps cond(C E)).

    Parameters
    ----------
    C : ndarray (p, n)
    E : ndarray (n, q)

    Returns
    -------
    H : ndarray (n, p)
    condition_CE : float
        ``s_max / s_min`` of the retained singular values of ``C E`` (inf when E is empty).
    """
    n, p = E.shape[0], C.shape[0]
    CE = C @ E
    if E.shape[1] == 0:
        return np.zeros((n, p)), float("inf")
    U, s, Vt = np.linalg.svd(CE, full_matrices=False)
    r = _rank(CE, np.linalg.norm(C, 2) * np.linalg.norm(E, 2))
    if r == 0:
        return np.zeros((n, p)), float("inf")
    # E V S^-1 U^T, multiplied in this order: E V first keeps H C E = E to round-off (measured
    # 4e-17 to 7e-16 against 2e-10 to 2e-9 for E @ pinv(C E), C = I, cond(E) = 1e8, seeds 0-4)
    H = ((E @ Vt[:r].T) / s[:r]) @ U[:, :r].T
    return H, float(s[0] / s[r - 1])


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
        Condition number of ``C E`` (inf when E is empty: nothing inverted); the round-off left
        in eq. (15) grows with it (about eps times it, see :func:`decoupling_gain`).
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
    time the radius is scaled by ``1 - 0.05 k``), i.e. 5 % faster each: close to what was asked,
    well conditioned, and said in the info notes. A pole at 0 cannot be scaled: extra copies of
    a deadbeat pole (discrete z = 0) go to the radius ``0.05 k`` (z = 0.05: a time constant of
    ``dt / 3``, still nearly deadbeat); in continuous time s = 0 is not stable and its copies
    go to ``-0.05 k``, where the stability check refuses the design's other copies anyway.
    """
    notes: list[str] = []
    out: list[complex] = []
    counts = Counter(np.round(poles, 12).tolist())
    for value, mult in counts.items():
        keep = min(mult, max_mult)
        out.extend([value] * keep)
        extra = []
        for k in range(1, mult - keep + 1):
            if value == 0:
                extra.append(complex(0.05 * k if dt else -0.05 * k))
            elif dt:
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


def _statespace(sys_: object, C: object, dt: float | None) -> tuple[np.ndarray, np.ndarray, float]:
    """A, C and dt of a python-control ``StateSpace`` given as the model of :func:`design_uio`."""
    if C is not None:
        raise DesignError("a python-control StateSpace carries its own C; pass C=None (or pass "
                          "the matrices A and C instead of the system)")
    D = np.asarray(sys_.D, dtype=float)
    if D.size and np.any(D != 0):
        raise DesignError("the StateSpace has a non-zero D; the observer of eq. (12) has no "
                          "feedthrough: feed it y - D u and pass the system with D = 0")
    sys_dt = sys_.dt
    if sys_dt is None:  # python-control's "unspecified" timebase: continuous unless told
        sys_dt = 0.0
    if sys_dt is True:  # discrete with an unspecified period
        if not dt:
            raise DesignError("the StateSpace is discrete with an unspecified sample time "
                              "(dt=True); pass dt=<sample time in s>")
        sys_dt = dt
    sys_dt = float(sys_dt)
    if dt is not None and float(dt) != sys_dt:
        raise DesignError(f"dt = {dt} s given for a StateSpace with dt = {sys_dt} s; leave dt "
                          "out (it is read from the system)")
    return np.asarray(sys_.A, dtype=float), np.asarray(sys_.C, dtype=float), sys_dt


def _is_statespace(obj: object) -> bool:
    # A StateSpace object exists only if python-control was imported by whoever made it, so the
    # check costs no import (campaign workers never load python-control for it).
    ct = sys.modules.get("control")
    return ct is not None and isinstance(obj, ct.StateSpace)


def design_uio(
    A: np.ndarray,
    C: np.ndarray | None,
    E: np.ndarray | None,
    poles: np.ndarray,
    *,
    dt: float | None = None,
    state_names: tuple[str, ...] | None = None,
) -> tuple[UnknownInputObserver, UIOInfo]:
    """Design a full-order unknown input observer by the paper's procedure 2.2.1.

    Parameters
    ----------
    A : ndarray (n, n) or control.StateSpace
        State matrix of the model the observer runs on; or a python-control ``StateSpace``
        (then C must be None: A, C and the sample time are taken from the system, whose D must
        be zero; B is not needed, the input enters the observer as ``T B u``).
    C : ndarray (p, n) or None
        Output matrix of the outputs the observer is driven by. Rows may be dependent (a
        variable measured twice): the design runs on an orthonormal basis of the row space and
        the gains are mapped back to all p outputs.
    E : ndarray (n, q) or None
        Unknown input distribution matrix, eq. (11); ``None`` or an empty array gives an ordinary
        (Luenberger) observer, ``H = 0``, ``T = I``.
    poles : array_like (n,)
        Wanted eigenvalues of F [1/s] (z-plane values when ``dt > 0``). With the decomposition of
        step 4 only the first ``n1`` (the observable dimension) are used; the unobservable modes
        stay as they are.
    dt : float, optional
        0 (default) for continuous time; the sample time [s] of a discrete model. For a
        StateSpace, read from the system (give it only for ``dt=True`` systems).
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
    if _is_statespace(A):
        A, C, dt = _statespace(A, C, dt)
    elif C is None:
        raise DesignError("C is needed (or pass a python-control StateSpace as A)")
    dt = 0.0 if dt is None else float(dt)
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

    # Dependent rows of C: design on an orthonormal basis C_c = W C of the row space
    # (C = U S V^T, C_c = V_r^T, W = S_r^-1 U_r^T) and map the gains back through W at the end.
    # Full row rank (every shipped design) leaves C as it is, bit for bit.
    W = None
    rank_C = _rank(C)
    if 0 < rank_C < p:
        U, sv, Vt = np.linalg.svd(C, full_matrices=False)
        W = U[:, :rank_C].T / sv[:rank_C, None]
        C_full, C = C, Vt[:rank_C]
        notes.append(f"C has dependent rows (rank {rank_C} of {p}); designed on an orthonormal "
                     "basis of its row space, gains mapped back to all outputs")

    # Step 1: existence of the decoupling H.
    rank_E = _rank(E)
    rank_CE = _rank(C @ E, np.linalg.norm(C, 2) * np.linalg.norm(E, 2)) if rank_E else 0
    if rank_E != rank_CE:
        raise DesignError(
            f"no unknown input observer exists: rank(CE) = {rank_CE} < rank(E) = {rank_E}, so "
            "these outputs cannot separate the unknown inputs; measure more outputs or decouple "
            "fewer inputs"
        )
    if rank_E < E.shape[1]:
        # The decoupling condition (15) depends only on the column space of E: use an
        # orthonormal basis of it (the info then counts the independent unknown inputs).
        E = scipy.linalg.orth(E, rcond=RANK_RTOL) if rank_E else np.zeros((n, 0))
        notes.append(f"E has dependent columns; used an orthonormal basis of rank {rank_E}")

    # Step 2: H (eq. 15), T (eq. 16), A1.
    H, cond = decoupling_gain(C, E)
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
            Kp1 = np.zeros((0, C.shape[0]))
        notes.append(
            f"(C, A1) not observable: placed {n1} poles, kept unobservable mode(s) "
            + ", ".join(_fmt(x) for x in unobservable)
        )
        K1 = Qo @ Kp1  # Kp2 = 0
        placed = np.linalg.eigvals(A1 - K1 @ C)
        placed = placed[np.argsort(placed.real)]

    # Step 5 (eq. 17-19).
    F = A1 - K1 @ C
    eig_F = np.linalg.eigvals(F)
    if not np.all(_is_stable(eig_F, dt)):
        # A mode of A1 that C cannot see (PBH: [lam I - A1; C] loses rank) stays in F whatever
        # the gain; the observability rank can miss it when decoupling leaves it exactly at the
        # stability boundary (a side gust E = A[:, beta] decoupled by the observer that does not
        # measure beta: A1 e_beta = T E = 0, C e_beta = 0). Name it instead of the poles.
        names = state_names or tuple(f"x{i + 1}" for i in range(n))
        scale = max(1.0, float(np.linalg.norm(A1, 2)), float(np.linalg.norm(C, 2)))
        for lam in eig_F[~_is_stable(eig_F, dt)]:
            M = np.vstack([lam * np.eye(n) - A1, C])
            _, sv, Vt = np.linalg.svd(M)
            if sv[-1] < 1e-8 * scale:
                vec = Vt[-1].conj()
                major = names[int(np.argmax(np.abs(vec)))]
                where = "outside the unit circle" if dt else "with non-negative real part"
                raise DesignError(
                    f"no unknown input observer exists: (C, A1) has the unobservable mode "
                    f"{_fmt(lam)} (mostly {major}) {where}, which no gain can move (the unknown "
                    "input decoupled acts like that state, which these outputs do not measure); "
                    "measure an output that sees this mode or decouple fewer unknown inputs")
        raise DesignError(f"designed F is not stable (eigenvalues {eig_F}); choose stable poles")
    if W is not None:
        # back to all p outputs: H_c y_c = H_c W y, and T = I - H_c C_c = I - (H_c W) C
        H, K1, C = H @ W, K1 @ W, C_full
    K = K1 + F @ H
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
