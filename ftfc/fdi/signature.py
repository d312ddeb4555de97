"""Fault signature table of observer banks, derived from the designs.

For one observer with selected outputs ``y_s = S_y y``, with a sensor fault ``f_s`` added to the
outputs (``y = C x + f_s``) and an actuator fault ``f_a`` added to the input channels
(``x' = A x + B (u + f_a) + E d``), the error ``eps = z - T x`` obeys (from eq. 12 and 15-19)

    eps' = F eps + K S_y f_s - T B f_a,
    r    = -C_s eps + (I - C_s H) S_y f_s,

independent of ``u``, ``d`` and ``x``. (For the actuator bank ``T b_i = 0``, so channel i drops
out, which is eq. (27).) The residual is *structurally* sensitive to a fault when this transfer
is not identically zero, i.e. when its Markov parameters ``D, C B, C F B, ...`` are not all zero.
The table combines both banks: a sensor fault generally trips the actuator residuals too, and an
actuator fault the sensor residuals, so the pair of patterns tells sensor from actuator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ftfc.core.errors import DesignError
from ftfc.fdi.banks import BankObserver, ObserverBank

__all__ = ["SignatureTable", "fault_signature", "fault_to_residual"]


# A Markov parameter counts as zero below this fraction of the scale of the product of norms it
# is made of: exact zeros come out at 1e-16 relative, real couplings of flight models above 1e-8.
SENSITIVITY_RTOL = 1e-9


def fault_to_residual(obs: BankObserver, n_outputs: int, B: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State-space ``(F, Bf, Cf, Df)`` from ``[f_s; f_a]`` (all outputs, all inputs) to ``r``.

    Each fault enters with unit size: a unit step on one output, or on one input channel.
    """
    o = obs.observer
    S_y = np.eye(n_outputs)[list(obs.outputs), :]
    C_s = obs.Cz
    Bf = np.hstack([o.K @ S_y, -o.T @ B])
    Cf = -C_s
    Df = np.hstack([(np.eye(len(obs.outputs)) - C_s @ o.H) @ S_y, np.zeros((len(obs.outputs), B.shape[1]))])
    return o.F, Bf, Cf, Df


@dataclass(frozen=True)
class SignatureTable:
    """Which residual responds to which fault.

    Attributes
    ----------
    faults : tuple of str
        ``"sensor:<output>"`` for each output, then ``"actuator:<input>"`` for each input.
    residuals : tuple of str
        Residual names of the banks, in the order they are evaluated.
    sensitive : ndarray of bool (n_faults, n_residuals)
        True where the residual responds to the fault (structurally, from the design).
    dc_gain : ndarray (n_faults, n_residuals)
        Norm of the steady-state response of the residual to a unit step fault
        (0 where a bias fault is seen only transiently) [residual unit per fault unit].
    peak_gain : ndarray (n_faults, n_residuals)
        Largest gain over frequency (sampled from 1e-3 to 1e3 rad/s) [same units].
    step_peak : ndarray (n_faults, n_residuals)
        Largest residual norm after a unit step fault (over ten time constants of the slowest
        observer pole; at least n + 1 samples of a discrete design): the expected residual
        *direction* of an abrupt fault, used by the ``"directional"`` isolation rule.
    """

    faults: tuple[str, ...]
    residuals: tuple[str, ...]
    sensitive: np.ndarray
    dc_gain: np.ndarray
    peak_gain: np.ndarray
    step_peak: np.ndarray

    def not_isolable_pairs(self) -> list[tuple[str, str]]:
        """Pairs of faults with the same structural signature, which no pattern of fired
        residuals can tell apart (eq. 22 / 27 need distinct rows); empty if every fault has its
        own row."""
        out = []
        for i in range(len(self.faults)):
            for j in range(i + 1, len(self.faults)):
                if np.array_equal(self.sensitive[i], self.sensitive[j]):
                    out.append((self.faults[i], self.faults[j]))
        return out

    @property
    def own_bank(self) -> np.ndarray:
        """(n_faults, n_residuals) bool: the residual belongs to the bank made for the fault's class."""
        fc = np.array([f.split(":", 1)[0] for f in self.faults])
        rb = np.array([r.split(":", 1)[0] for r in self.residuals])
        return fc[:, None] == rb[None, :]

    def as_frame(self):
        """The table as a pandas DataFrame of 0/1 (faults as rows, residuals as columns)."""
        import pandas as pd

        return pd.DataFrame(self.sensitive.astype(int), index=list(self.faults),
                            columns=list(self.residuals))

    def as_dict(self) -> dict:
        """JSON-ready view."""
        return {
            "faults": list(self.faults),
            "residuals": list(self.residuals),
            "sensitive": self.sensitive.astype(int).tolist(),
            "dc_gain": np.round(self.dc_gain, 9).tolist(),
            "peak_gain": np.round(self.peak_gain, 9).tolist(),
            "step_peak": np.round(self.step_peak, 9).tolist(),
        }


def _gains(F, Bf, Cf, Df, dt: float, scale: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per fault column: structural sensitivity, DC gain norm, peak gain norm.

    ``scale[c]`` is the size fault c would have on the error dynamics without decoupling (so a
    ``T b_i`` that is zero up to round-off is not mistaken for a coupling).
    """
    n, q = Bf.shape
    sens = np.zeros(q, dtype=bool)
    scale_F = max(np.linalg.norm(F, 2), 1.0)
    markov = [Df]
    P = Bf
    for k in range(n):
        markov.append(Cf @ P)
        P = F @ P
    for c in range(q):
        ref = scale[c] * max(np.linalg.norm(Cf, 2), 1.0)
        if ref == 0:
            continue
        for k, Mk in enumerate(markov):
            bound = ref * (scale_F ** max(k - 1, 0))
            if np.linalg.norm(Mk[:, c]) > SENSITIVITY_RTOL * bound:
                sens[c] = True
                break
    I = np.eye(n)
    if dt:
        dc = Df + Cf @ np.linalg.solve(I - F, Bf)
        w = np.logspace(-3, np.log10(np.pi / dt), 200)
        zs = np.exp(1j * w * dt)
    else:
        dc = Df - Cf @ np.linalg.solve(F, Bf)
        zs = 1j * np.logspace(-3, 3, 200)
    peak = np.zeros(q)
    for s in zs:
        G = Df + Cf @ np.linalg.solve(s * I - F, Bf)
        peak = np.maximum(peak, np.linalg.norm(G, axis=0))
    return sens, np.linalg.norm(dc, axis=0), peak


def _step_peak(F, Bf, Cf, Df, dt: float) -> np.ndarray:
    """Largest norm of the residual after a unit step on each fault column.

    Over ten time constants of the slowest pole; in discrete time over at least ``n + 1``
    samples, so every Markov parameter ``Cf F^k Bf`` (k < n) takes part: a deadbeat design
    (poles at z = 0, time constant 0) has its whole response in the first n samples.
    """
    from ftfc.core.models import zoh

    ev = np.linalg.eigvals(F)
    if dt:
        rho = float(np.max(np.abs(ev))) if ev.size else 0.0
        n_steps = F.shape[0] + 1
        if rho > 0.0:  # log(0): a deadbeat design keeps n + 1
            slow = max(-np.log(rho) / dt, 1e-3)
            n_steps = max(n_steps, int(np.ceil(10.0 / slow / dt)))
        Ad, Bd = F, Bf
    else:
        slow = max(-np.max(ev.real), 1e-3)
        n_steps = 400
        h = 10.0 / slow / n_steps
        Ad, Bd = zoh(F, Bf, h)
    x = np.zeros_like(Bf)
    peak = np.linalg.norm(Df, axis=0)
    for _ in range(n_steps):
        x = Ad @ x + Bd
        peak = np.maximum(peak, np.linalg.norm(Cf @ x + Df, axis=0))
    return peak


def fault_signature(banks: Sequence[ObserverBank]) -> SignatureTable:
    """Derive the signature table of one or more banks designed on the same model.

    Parameters
    ----------
    banks : sequence of ObserverBank
        Usually ``(sensor_bank, actuator_bank)``.

    Returns
    -------
    SignatureTable
        Rows: a fault in each sensor (output) and each actuator channel (input); columns: every
        residual of every bank. :meth:`SignatureTable.not_isolable_pairs` lists the faults that
        share a pattern.
    """
    if not banks:
        raise DesignError("no banks given")
    model = banks[0].model
    for b in banks[1:]:
        if b.model is not model and not (np.array_equal(b.model.A, model.A)
                                         and np.array_equal(b.model.B, model.B)
                                         and np.array_equal(b.model.C, model.C)):
            raise DesignError("the banks were designed on different models")
    p, m = model.n_outputs, model.n_inputs
    faults = tuple(f"sensor:{n}" for n in model.output_names) + tuple(
        f"actuator:{n}" for n in model.input_names)
    residuals = tuple(o.name for b in banks for o in b.observers)
    sens = np.zeros((p + m, len(residuals)), dtype=bool)
    dc = np.zeros((p + m, len(residuals)))
    peak = np.zeros((p + m, len(residuals)))
    step = np.zeros((p + m, len(residuals)))
    col = 0
    for b in banks:
        for o in b.observers:
            o_ = o.observer
            scale = np.concatenate([
                np.full(p, np.linalg.norm(o_.K, 2) + np.linalg.norm(
                    np.eye(len(o.outputs)) - o.Cz @ o_.H, 2)),
                np.linalg.norm(o_.T, 2) * np.linalg.norm(model.B, axis=0),
            ])
            sys_ = fault_to_residual(o, p, model.B)
            s, d, pk = _gains(*sys_, model.dt, scale)
            sens[:, col], dc[:, col], peak[:, col] = s, d, pk
            step[:, col] = np.where(s, _step_peak(*sys_, model.dt), 0.0)
            col += 1
    for arr in (sens, dc, peak, step):
        arr.setflags(write=False)
    return SignatureTable(faults, residuals, sens, dc, peak, step)
