"""Residual evaluation: norms, thresholds, persistence and isolation (paper eq. 22 and 27).

Each observer's residual vector is optionally smoothed by a first-order low-pass filter (for
noisy runs; off in paper mode), reduced to its Euclidean norm ("the length of its own", as the
paper says) and compared with its threshold. The filter acts on the residual *vector*, before
the norm: zero-mean sensor noise averages out there, whereas a norm rectifies it first. A residual *fires* when its norm has been at or
above the threshold for ``persistence`` consecutive samples (1 = the paper's instantaneous test).

Isolation matches the pattern of fired residuals of both banks against the fault signature
table (:mod:`ftfc.fdi.signature`): the fault whose row equals the pattern is isolated. For
the sensor bank alone this is eq. (22) (``||r^j|| < T^j`` and ``||r^k|| >= T^k`` for k != j), for
the actuator bank eq. (27); together, a sensor fault is told from an actuator fault by the other
bank's pattern.
"""

from __future__ import annotations


import numpy as np

from ftfc.fdi.signature import SignatureTable
from ftfc.core.settings import EvaluationSettings

__all__ = ["ResidualEvaluator", "ResidualFilter", "residual_norms"]


def residual_norms(r: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Euclidean norm of each observer's slice of the stacked residual ``r`` (..., n_r)."""
    return np.sqrt((r * r) @ groups)


class ResidualEvaluator:
    """Run-time evaluation for a batch of runs: filter, threshold, persistence, isolation.

    Parameters
    ----------
    settings : EvaluationSettings
    signature : SignatureTable
        Gives the residual order and the patterns to isolate against.
    dt : float
        Sample time [s].
    n_runs : int
    """

    def __init__(self, settings: EvaluationSettings, signature: SignatureTable, dt: float,
                 n_runs: int = 1) -> None:
        self.settings = settings
        self.signature = signature
        self.threshold = settings.vector(signature.residuals)
        n_res = len(signature.residuals)
        self.count = np.zeros((n_runs, n_res), dtype=np.int64)
        self.persistence = int(settings.persistence)
        self.fired = np.zeros((n_runs, n_res), dtype=bool)
        self._over: np.ndarray | None = None  # output buffers of step()
        self._fired: np.ndarray | None = None

    def step(self, norms: np.ndarray) -> np.ndarray:
        """Evaluate one sample of (filtered) residual norms (n_runs, n_res); the fired pattern.

        The pattern is this evaluator's own array, overwritten by the next call.
        """
        if self._over is None or self._over.shape != norms.shape:
            self._over = np.empty(norms.shape, dtype=bool)
            self._fired = np.empty(norms.shape, dtype=bool)
        over = np.greater_equal(norms, self.threshold, out=self._over)
        if self.persistence == 1:
            self.fired = over
        else:
            # count = where(over, count + 1, 0), in place: (count + 1) * over
            np.add(self.count, 1, out=self.count)
            np.multiply(self.count, over, out=self.count)
            self.fired = np.greater_equal(self.count, self.persistence, out=self._fired)
        return self.fired

    def reset_runs(self, rows: np.ndarray) -> None:
        """Forget the filter and persistence history of some runs (after a reconfiguration)."""
        self.count[rows] = 0


class ResidualFilter:
    """First-order low-pass filter of stacked residual vectors (n_runs, n_r), exact for held samples.

    ``rf[k] = rf[k-1] + (1 - exp(-dt/tau)) (r[k] - rf[k-1])``, started at the first sample;
    ``tau = 0`` passes the residuals through.
    """

    def __init__(self, tau_s: float, dt: float, shape: tuple[int, int]) -> None:
        self.alpha = 1.0 - np.exp(-dt / tau_s) if tau_s > 0 else 1.0
        self.state = np.zeros(shape)
        self._tmp = np.zeros(shape)
        self.started = False

    def step(self, r: np.ndarray) -> np.ndarray:
        """Filter one sample; returns the filtered residuals (the filter's own array)."""
        if self.alpha == 1.0:
            return r
        if not self.started:
            self.state[...] = r
            self.started = True
        else:
            # state += alpha (r - state), without temporaries
            tmp = self._tmp
            np.subtract(r, self.state, out=tmp)
            tmp *= self.alpha
            self.state += tmp
        return self.state
