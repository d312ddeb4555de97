"""Accommodation: sensor switching and actuator gain redistribution (paper section 3.1).

The :class:`Supervisor` turns each sample's fired-residual pattern into decisions for a batch of
runs: the first detection, the isolation (the pattern equals a row of the signature table for
``isolation_persistence`` samples), and the reconfiguration, which takes effect at the next
sample:

* **sensor j isolated**: the controller and both banks switch from the primary to the redundant
  sensor of that variable (the paper assumes every sensor has a redundant twin);
* **actuator channel i isolated**: the observer bank names the *channel* (the n actuators of a
  channel share one column of B, so no residual can tell them apart). The faulty actuator within
  the channel is identified by actuator position monitoring, as fly-by-wire actuator monitors do:
  every actuator's measured position is compared with what a healthy actuator would do with the
  same command, and the actuator with the largest smoothed mismatch is declared failed. Its gain
  goes to 0 and the others of the channel to ``1/(n-1)`` (``1/(number left)`` in general).

After a reconfiguration the residuals are ignored for a settling time (the observers' transient
after the switch) and monitoring goes on against the reconfigured system. A component is
reconfigured at most once: a pattern naming an already accommodated component changes nothing,
so the configuration cannot chatter.
"""

from __future__ import annotations


import numpy as np

from ftfc.core.actuators import SegmentLayout
from ftfc.core.settings import AccommodationSettings
from ftfc.fdi.signature import SignatureTable
from ftfc.fdi.evaluation import ResidualEvaluator

__all__ = ["Supervisor", "redistribute", "SINGLE_CANDIDATE_MIN_COSINE"]

#: Directional rule with both monitors on: the cosine that suffices for the only candidate the
#: monitors leave (against 0.9 for a winner among several).
SINGLE_CANDIDATE_MIN_COSINE = 0.5


def redistribute(gains: np.ndarray, layout: SegmentLayout, segment: int) -> None:
    """Set a failed actuator's gain to 0 and share its channel among the others, in place.

    ``gains`` is (S,) or (n_runs, S); with n actuators and one failed the others get
    ``1/(n-1)`` (section 3.1); a channel with no healthy actuator left keeps all gains at 0.
    """
    ch = layout.channel_of
    same = np.nonzero(ch == ch[segment])[0]
    g = gains if gains.ndim == 2 else gains[None, :]
    g[:, segment] = 0.0
    healthy = g[:, same] > 0
    n_left = healthy.sum(axis=1, keepdims=True)
    g[:, same] = np.where(healthy, 1.0 / np.maximum(n_left, 1), 0.0)


class Supervisor:
    """Detection, isolation and reconfiguration state of a batch of runs.

    Parameters
    ----------
    signature : SignatureTable
    evaluator : ResidualEvaluator
    layout : SegmentLayout
        The actuators of each input channel.
    settings : AccommodationSettings
    dt : float
        Sample time [s].
    n_runs : int

    Attributes (arrays over runs)
    -----------------------------
    sensor_switched : bool (n_runs, p)
        True where the redundant sensor is in use.
    gains : (n_runs, S)
        Actuator allocation gains ``a_k``.
    first_detection_step, isolation_step, accommodation_step : int, -1 if none
    isolated_fault : int
        Row of the signature table first isolated, -1 if none.
    failed_segment : int
        Flat index of the actuator declared failed, -1 if none.
    """

    def __init__(self, signature: SignatureTable, evaluator: ResidualEvaluator,
                 layout: SegmentLayout, settings: AccommodationSettings, dt: float,
                 n_runs: int = 1) -> None:
        self.signature = signature
        self.evaluator = evaluator
        self.layout = layout
        self.settings = settings
        self.dt = dt
        n_f = len(signature.faults)
        self.n_sensors = sum(f.startswith("sensor:") for f in signature.faults)
        self.sensor_switched = np.zeros((n_runs, self.n_sensors), dtype=bool)
        self.gains = np.tile(layout.default_gains(), (n_runs, 1))
        self.handled = np.zeros((n_runs, n_f), dtype=bool)
        self.candidate = np.full(n_runs, -1)
        self.cand_count = np.zeros(n_runs, dtype=np.int64)
        self.blank_until = np.zeros(n_runs, dtype=np.int64)
        self.first_detection_step = np.full(n_runs, -1)
        self.isolation_step = np.full(n_runs, -1)
        self.accommodation_step = np.full(n_runs, -1)
        self.isolated_fault = np.full(n_runs, -1)
        self.failed_segment = np.full(n_runs, -1)
        self.n_reconfigurations = np.zeros(n_runs, dtype=np.int64)
        self.mismatch = np.zeros((n_runs, layout.n_segments))
        self.sensor_mismatch = np.zeros((n_runs, self.n_sensors))
        thr = settings.sensor_monitor_threshold
        self.sensor_threshold = None if thr is None else np.asarray(thr, dtype=float)
        if self.sensor_threshold is not None and self.sensor_threshold.shape != (self.n_sensors,):
            raise ValueError(f"sensor_monitor_threshold has {self.sensor_threshold.size} "
                             f"values for {self.n_sensors} sensors")
        tau = settings.monitor_tau_s
        self.mon_alpha = 1.0 - np.exp(-dt / tau) if tau > 0 else 1.0
        self.settle_steps = int(round(settings.settle_s / dt))
        self.iso_persistence = int(evaluator.settings.isolation_persistence)
        self.detected = np.zeros(n_runs, dtype=bool)
        self.label = np.full(n_runs, -1)
        self.rule = evaluator.settings.isolation_rule
        self.window_steps = int(round(evaluator.settings.isolation_window_s / dt))
        self.window_end = np.full(n_runs, -1)
        self.union = np.zeros((n_runs, len(signature.residuals)), dtype=bool)
        self.wmax = np.zeros((n_runs, len(signature.residuals)))
        self.threshold = evaluator.threshold
        self._none = np.zeros(0, dtype=int)
        self.reconfigured_rows = self._none
        self._mtmp = np.zeros_like(self.mismatch)
        # The isolation match depends on the fired pattern only: for a handful of residuals
        # it is tabulated once for every pattern, and a step looks it up by the pattern's code
        # (bit j = residual j, one small matrix product for all runs).
        n_res = len(signature.residuals)
        self._pow2 = 2.0 ** np.arange(n_res) if n_res <= 30 else None
        self._table = None
        if n_res <= 10 and self.rule in ("bankwise", "strict"):
            codes = np.arange(2 ** n_res)
            patterns = ((codes[:, None] >> np.arange(n_res)) & 1).astype(bool)
            self._table = signature.match(patterns, self.rule)

    def _match(self, fired: np.ndarray, codes: np.ndarray | None = None) -> np.ndarray:
        """:meth:`SignatureTable.match` of each run's pattern (a fresh array)."""
        if self._table is None:
            return self.signature.match(fired, self.rule)
        if codes is None:
            codes = np.asarray(fired, dtype=bool) @ self._pow2
        return self._table[codes.astype(np.intp)]

    def _decide_direction(self, rows: np.ndarray) -> np.ndarray:
        """Directional isolation of ``rows`` at the end of their window, with the monitor.

        The actuator position monitor is evidence both ways (and so is the sensor comparison,
        when on: a sensor is a candidate only while its primary and redundant readings
        disagree). An actuator channel is a candidate only while its monitor flags one of its
        actuators (an actuator fault the residuals can see moves the actuator away from what a
        healthy one does with the same command; one that does not, cannot show in the
        residuals either). A clear winner (cosine >= 0.9,
        ahead of the next by 0.02) is isolated. With the sensor comparison on, a candidate
        left alone by both monitors is isolated from a cosine of
        :data:`SINGLE_CANDIDATE_MIN_COSINE` on. When a flagged actuator channel and a sensor
        are within 0.02 of each other, the flagged channel is taken (a sensor fault leaves the
        actuators healthy); any other tie isolates nothing.
        """
        from ftfc.fdi.signature import pick_direction

        cos = self.signature.direction_cosines(self.wmax[rows], self.threshold)
        n_ch = len(self.layout.channels)
        flagged = np.zeros((len(rows), n_ch), dtype=bool)
        bad = self.mismatch[rows] > self.settings.monitor_threshold_rad
        for c in range(n_ch):
            flagged[:, c] = bad[:, self.layout.channel_of == c].any(axis=1)
            cos[~flagged[:, c], self.n_sensors + c] = -np.inf
        if self.sensor_threshold is not None:  # a sensor only while its pair disagrees
            agree = self.sensor_mismatch[rows] <= self.sensor_threshold
            cos[:, :self.n_sensors][agree] = -np.inf
        out = pick_direction(cos)
        for i in np.nonzero(out < 0)[0]:
            best = np.max(cos[i])
            if self.sensor_threshold is not None:
                # Both monitors vetted every hypothesis: when they leave exactly one, its
                # direction need only broadly agree with the residuals'.
                left = np.flatnonzero(np.isfinite(cos[i]))
                if left.size == 1 and best >= SINGLE_CANDIDATE_MIN_COSINE:
                    out[i] = left[0]
                    continue
            if not best >= 0.9:
                continue
            cand = np.nonzero(cos[i] >= best - 0.02)[0]
            acts = [f for f in cand if f >= self.n_sensors]  # flagged ones only (see above)
            if len(acts) == 1:
                out[i] = acts[0]
        return out

    def rest(self, k: int, run: int = 0) -> tuple[bool, int]:
        """After :meth:`step` at sample ``k``: ``(idle, quiet_until)`` of one run. ``idle``: a
        later sample on which nothing fires would leave every state of this run as it is;
        ``quiet_until``: inside a settling time with such a state, the samples before it
        change nothing whatever fires (0 if not). Lets a single-run loop skip those steps."""
        clean = bool(self.window_end[run] < 0 and self.cand_count[run] == 0
                     and self.label[run] == -1 and not self.detected[run])
        blanked = self.blank_until[run] > k + 1
        return clean and not blanked, int(self.blank_until[run]) if clean and blanked else 0

    def monitor_sensors(self, primary: np.ndarray, redundant: np.ndarray) -> None:
        """Update the smoothed ``|primary - redundant|`` of every sensor pair (n_runs, p)."""
        d = np.abs(primary - redundant)
        d -= self.sensor_mismatch
        d *= self.mon_alpha
        self.sensor_mismatch += d

    def monitor(self, expected: np.ndarray, measured: np.ndarray) -> None:
        """Update the smoothed |measured - expected| of every actuator (n_runs, S)."""
        # mismatch += alpha (|measured - expected| - mismatch), without temporaries
        t = self._mtmp
        np.subtract(measured, expected, out=t)
        np.abs(t, out=t)
        t -= self.mismatch
        t *= self.mon_alpha
        self.mismatch += t

    def step(self, k: int, fired: np.ndarray, norms: np.ndarray | None = None) -> np.ndarray:
        """Decide at sample ``k`` from the fired pattern (n_runs, n_res).

        Returns the rows whose fault was newly isolated at this sample (:attr:`label` holds the
        matched signature row of every run). Rows reconfigured now are in
        :attr:`reconfigured_rows`; their new configuration (:attr:`sensor_switched`,
        :attr:`gains`) applies from sample k + 1.
        """
        # Per-run bookkeeping touches only the rows concerned (np.flatnonzero), so its cost
        # follows what fires, not the number of runs.
        active = k >= self.blank_until
        all_active = bool(active.all())
        codes = None
        if self._pow2 is not None:
            codes = np.asarray(fired, dtype=bool) @ self._pow2
            self.detected = codes != 0
        else:
            self.detected = fired.any(axis=1)
        if not all_active:
            self.detected &= active
        det = np.flatnonzero(self.detected)
        if det.size:
            new_det = det[self.first_detection_step[det] < 0]
            self.first_detection_step[new_det] = k
        self.reconfigured_rows = self._none
        if (self.window_steps and all_active and self.window_end.min() >= 0
                and k < self.window_end.min()):
            # Every run inside an open window that does not end now (the common case of a
            # single JSBSim run deciding): only the window's union and maxima grow. The same
            # as the general branch below, without its bookkeeping.
            self.union |= fired
            if norms is not None:
                np.maximum(self.wmax, norms / self.threshold, out=self.wmax)
            self.label = (np.full(len(self.window_end), -1) if self.rule == "directional"
                          else self._match(self.union))
            return self._none
        if self.window_steps:
            # Decision window: open at a detection, collect every residual that fires, decide
            # at its end on the union; a window that ends without a match closes unisolated.
            if det.size:
                opening = det[self.window_end[det] < 0]
                self.window_end[opening] = k + self.window_steps
                self.union[opening] = False
                self.wmax[opening] = 0.0
            open_ = self.window_end >= 0
            if not all_active:
                open_ &= active
            o = np.flatnonzero(open_)
            if o.size:
                self.union[o] |= fired[o]
                if norms is not None:
                    self.wmax[o] = np.maximum(self.wmax[o], norms[o] / self.threshold)
            if not all_active:
                off = np.flatnonzero(~active)
                self.union[off] = False
                self.window_end[off] = -1
            deciding = np.flatnonzero((self.window_end >= 0) & (k >= self.window_end))
            if self.rule == "directional":
                idx = np.full(len(self.window_end), -1)
                if deciding.size:
                    idx[deciding] = self._decide_direction(deciding)
                self.label = idx
            else:
                idx = self._match(self.union)
                self.label = np.where(open_, idx, -1)
                chosen = np.full(len(idx), -1)
                chosen[deciding] = idx[deciding]
                idx = chosen
            self.window_end[deciding] = -1
            rows = np.flatnonzero(idx >= 0)
        else:
            idx = self._match(fired, codes)
            if not all_active:
                idx[~active] = -1
            self.label = idx
            same = (idx == self.candidate) & (idx >= 0)
            self.cand_count = np.where(same, self.cand_count + 1, (idx >= 0).astype(np.int64))
            self.candidate = idx
            rows = np.flatnonzero(self.cand_count >= self.iso_persistence)
        if rows.size:
            rows = rows[~self.handled[rows, idx[rows]]]
        if rows.size == 0:
            return self._none
        fault = idx[rows]
        first = self.isolated_fault[rows] < 0
        self.isolated_fault[rows[first]] = fault[first]
        self.isolation_step[rows[first]] = k
        self.handled[rows, fault] = True
        if not self.settings.enabled:
            return rows
        done = []
        for r, f in zip(rows, fault):
            if f < self.n_sensors:
                if self.sensor_switched[r, f]:
                    continue  # no redundant sensor left for this variable
                self.sensor_switched[r, f] = True
            else:
                ch = f - self.n_sensors
                segs = np.nonzero((self.layout.channel_of == ch) & (self.gains[r] > 0))[0]
                if segs.size <= 1:
                    continue  # no healthy actuator left to take over
                seg = int(segs[np.argmax(self.mismatch[r, segs])])
                redistribute(self.gains[r], self.layout, seg)
                if self.failed_segment[r] < 0:
                    self.failed_segment[r] = seg
            if self.accommodation_step[r] < 0:
                self.accommodation_step[r] = k + 1
            self.n_reconfigurations[r] += 1
            self.blank_until[r] = k + 1 + self.settle_steps
            done.append(r)
        self.reconfigured_rows = np.array(done, dtype=int)
        self.window_end[self.reconfigured_rows] = -1
        self.evaluator.reset_runs(self.reconfigured_rows)
        return rows
