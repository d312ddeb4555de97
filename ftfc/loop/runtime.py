"""The run-time side of a closed loop, shared by the linear and the JSBSim simulations.

:class:`Sensors` makes the primary and redundant readings (seeded noise, sensor faults) and
selects which one is used; :class:`FdiRuntime` runs the controller, the stacked observer banks,
the evaluation and the supervisor for a batch of runs. A plant (linear or JSBSim) only has to
produce true outputs and apply segment commands. Per step the work is a handful of small matrix
products on preallocated arrays; nothing here allocates pandas objects or looks up names.

The JSBSim loop flies one run at a time, where numpy's per-call cost would dominate: it steps
the same maths as one compiled kernel (:mod:`ftfc.loop.kernel`), with this module's
:class:`FdiRuntime` providing its matrices and supervisor (``tests/test_runtime_paths.py``
keeps the two equal).
"""

from __future__ import annotations

import numpy as np

from ftfc.ftc.accommodation import Supervisor
from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.fdi.evaluation import ResidualEvaluator, ResidualFilter
from ftfc.core.faults import SensorFaults

__all__ = ["Sensors", "FdiRuntime"]


class Sensors:
    """Primary and redundant sensor of every output, for a batch of runs.

    Parameters
    ----------
    noise_std : ndarray (p,)
        Standard deviation of the white noise of each sensor [output unit]; both sensors of a
        variable have the same level and independent noise.
    noise : ndarray (n_steps, n_runs, 2p) or None
        Standard-normal draws (seeded by the caller, one stream per run).
    faults : SensorFaults
        Act on the primary sensors.
    """

    def __init__(self, noise_std: np.ndarray, noise: np.ndarray | None, faults: SensorFaults) -> None:
        self.std = np.asarray(noise_std, dtype=float)
        self.noise = noise
        self.faults = faults
        self.p = self.std.size

    def measure(self, k: int, y_true: np.ndarray, switched: np.ndarray,
                primary: np.ndarray, redundant: np.ndarray, used: np.ndarray) -> None:
        """Fill ``primary``, ``redundant`` and ``used`` (n_runs, p) for step ``k`` in place."""
        if self.noise is None:
            primary[...] = y_true
            redundant[...] = y_true
        else:
            nk = self.noise[k]
            np.multiply(nk[:, :self.p], self.std, out=primary)
            primary += y_true
            np.multiply(nk[:, self.p:], self.std, out=redundant)
            redundant += y_true
        self.faults.apply(k, primary)
        np.copyto(used, primary)
        np.copyto(used, redundant, where=switched)


class FdiRuntime:
    """Controller, observer banks, evaluation and supervisor of a batch of runs.

    Call per step, in this order: :meth:`control` (gives the channel commands from the used
    measurements), then :meth:`monitor` (residuals of this step, decisions, then the observer
    update), so that the decisions of step k act from step k + 1.
    """

    def __init__(self, design: ClosedLoopDesign, n_runs: int) -> None:
        self.design = design
        obs = design.observers
        self.evaluator = ResidualEvaluator(design.evaluation, design.signature, design.dt, n_runs)
        self.supervisor = Supervisor(design.signature, self.evaluator, design.layout,
                                     design.accommodation, design.dt, n_runs)
        c = design.controller
        self.KT = c.K.T.copy()
        self.GT = c.reference_gain.T.copy()
        self.u0 = c.u0
        self.AdT, self.BuT, self.ByT = obs.Ad.T.copy(), obs.Bu.T.copy(), obs.By.T.copy()
        self.MyT, self.CzT = obs.My.T.copy(), obs.Cz.T.copy()
        self.groups = obs.groups
        self.z = np.zeros((n_runs, obs.n_states))
        self.r = np.zeros((n_runs, obs.My.shape[0]))
        self.norms = np.zeros((n_runs, obs.n_observers))
        self.filter = ResidualFilter(design.evaluation.filter_tau_s, design.dt, self.r.shape)
        # Observer restart after a reconfiguration: with C of full column rank the state is
        # x_hat = pinv(C) y, and each observer's z = x_hat - H S y (eq. 12), so z = R0 y.
        C = design.model.C
        self.R0 = None
        if np.linalg.matrix_rank(C) == C.shape[1]:
            Cp = np.linalg.pinv(C)
            blocks = []
            for o in design.sensor_bank.observers + design.actuator_bank.observers:
                S = np.eye(C.shape[0])[list(o.outputs), :]
                blocks.append(Cp - o.observer.H @ S)
            self.R0T = np.vstack(blocks).T.copy()
            self.R0 = True
        self.pending_reset = np.zeros(0, dtype=int)
        self.channel_of = design.layout.channel_of
        self.isolated_rows = np.zeros(0, dtype=int)
        # Work arrays of the per-step products (same operations, in the same order, as the
        # plain expressions in the comments; preallocated because at a few hundred runs each
        # fresh temporary is a page-faulted allocation).
        R, m, q = n_runs, self.KT.shape[1], self.r.shape[1]
        self._u = np.zeros((R, m))
        self._um = np.zeros((R, m))
        self._seg = np.zeros((R, self.channel_of.size))
        self._ry, self._rz = np.zeros((R, q)), np.zeros((R, q))
        self._rr = np.zeros((R, q))
        self._n2 = np.zeros((R, obs.n_observers))
        self._zn, self._zt = np.zeros_like(self.z), np.zeros_like(self.z)

    def control(self, y_used: np.ndarray, ref: np.ndarray | None,
                excitation: np.ndarray | None = None) -> np.ndarray:
        """Channel commands ``u = u0 + G r - K y (+ excitation)`` (n_runs, m), own array."""
        u, um = self._u, self._um
        np.matmul(y_used, self.KT, out=um)  # u = u0 - y K^T
        np.subtract(self.u0, um, out=u)
        if ref is not None and self.GT.size:
            u += ref @ self.GT
        if excitation is not None:
            u += excitation
        return u

    def segment_commands(self, u: np.ndarray) -> np.ndarray:
        """Split channel commands into actuator commands ``a_k u_i`` (n_runs, S), own array."""
        seg = np.take(u, self.channel_of, axis=1, out=self._seg)
        seg *= self.supervisor.gains
        return seg

    def monitor(self, k: int, y_used: np.ndarray, u: np.ndarray,
                seg_expected: np.ndarray | None = None, seg_measured: np.ndarray | None = None
                ) -> np.ndarray:
        """Residuals of step ``k``, evaluation, decisions, then the observer update.

        ``u`` is the input the observers take as known: the channel inputs a *healthy* set of
        actuators would deliver for this step's commands (a replica of the actuator dynamics,
        :class:`ftfc.core.actuators.ActuatorDynamics`, summed per channel). With ideal actuators that
        is the command itself; with real ones it keeps the known actuator lag out of the
        residuals, so only a deviation from healthy actuator behaviour shows. ``seg_expected``
        and ``seg_measured`` feed the actuator position monitor of the supervisor.

        Returns the residual norms (n_runs, n_observers), this runtime's own array.
        """
        pending = self.pending_reset
        if pending.size and self.R0 is not None:
            # Restart the observers of reconfigured runs from the measurements now in use
            # (their states hold the faulty signal of before the switch).
            self.z[pending] = y_used[pending] @ self.R0T
        # r = y My^T - z Cz^T
        np.matmul(y_used, self.MyT, out=self._ry)
        np.matmul(self.z, self.CzT, out=self._rz)
        np.subtract(self._ry, self._rz, out=self.r)
        if pending.size and self.filter.alpha != 1.0 and self.filter.started:
            self.filter.state[pending] = self.r[pending]
        rf = self.filter.step(self.r)
        # norms = sqrt((rf * rf) @ groups), :func:`residual_norms`
        np.multiply(rf, rf, out=self._rr)
        np.matmul(self._rr, self.groups, out=self._n2)
        np.sqrt(self._n2, out=self.norms)
        if seg_expected is not None:
            self.supervisor.monitor(seg_expected, seg_measured)
        fired = self.evaluator.step(self.norms)
        self.isolated_rows = self.supervisor.step(k, fired, self.norms)
        self.pending_reset = self.supervisor.reconfigured_rows
        # z = z Ad^T + u Bu^T + y By^T, into the spare array, then swapped in
        zn, zt = self._zn, self._zt
        np.matmul(self.z, self.AdT, out=zn)
        np.matmul(u, self.BuT, out=zt)
        zn += zt
        np.matmul(y_used, self.ByT, out=zt)
        zn += zt
        self._zn, self.z = self.z, zn
        return self.norms
