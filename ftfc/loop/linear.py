"""Pure-linear closed-loop simulation, many runs advanced together as arrays.

The plant ``x' = A x + B u_eff`` is discretised exactly for inputs held over the sample
(zero-order hold, :func:`ftfc.core.models.zoh`); the observers likewise
(:func:`ftfc.fdi.banks.stack_observers`). Runs are counted in iterations like the paper:
iteration k is time ``k dt``. A batch of R runs shares the design and the number of steps; each
run has its own seed (sensor noise) and its own fault, so R runs cost about as much Python as
one.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ftfc.ftc.closed_loop import ClosedLoopDesign
from ftfc.core.errors import SimulationError
from ftfc.core.faults import KIND_CODES, ActuatorFaults, FaultSpec, SensorFaults
from ftfc.core.actuators import ActuatorDynamics
from ftfc.core.models import LinearModel, zoh
from ftfc.loop.runtime import FdiRuntime, Sensors

__all__ = ["RunSpec", "BatchResult", "simulate_linear", "fault_arrays", "draw_noise"]


@dataclass(frozen=True)
class RunSpec:
    """One run of a batch: its seed and its fault (None = fault-free)."""

    seed: int
    fault: FaultSpec | None = None


@dataclass
class BatchResult:
    """Outcome of a batch: per-run decision steps and, if recorded, the time series.

    Per-run arrays (length R), -1 where there is none: ``first_detection_step`` (any time),
    ``isolation_step`` and ``isolated_fault`` (signature row of the first isolation),
    ``accommodation_step``, ``failed_segment``, ``diverged`` and ``diverged_step``; measured
    against the run's fault onset ``onset_step`` (``n_steps`` when fault-free):
    ``detected_after_onset_step``, ``isolated_after_onset_step`` and
    ``isolated_after_onset_fault``. ``peak_before`` and ``peak_after`` (R, n_residuals) are the
    largest residual norms before and from the onset. ``track_sq_cumsum`` (N, R) is the running sum of the squared tracking
    error [rad^2] (of the tracked state, or of every output when nothing is tracked).
    ``series`` maps a name to an (N, R, ...) array when recorded.
    """

    dt: float
    n_steps: int
    first_detection_step: np.ndarray
    isolation_step: np.ndarray
    isolated_fault: np.ndarray
    accommodation_step: np.ndarray
    failed_segment: np.ndarray
    n_reconfigurations: np.ndarray
    diverged: np.ndarray
    diverged_step: np.ndarray
    onset_step: np.ndarray
    detected_after_onset_step: np.ndarray
    isolated_after_onset_step: np.ndarray
    isolated_after_onset_fault: np.ndarray
    peak_before: np.ndarray
    peak_after: np.ndarray
    track_sq_cumsum: np.ndarray
    series: dict[str, np.ndarray] = field(default_factory=dict)


def draw_noise(seeds: Sequence[int], n_steps: int, width: int) -> np.ndarray:
    """Standard-normal draws (n_steps, R, width), one independent stream per seed.

    Run r's draws depend on its seed only, so a run gives the same numbers alone or in any
    batch.
    """
    out = np.empty((n_steps, len(seeds), width))
    for r, s in enumerate(seeds):
        out[:, r, :] = np.random.default_rng(int(s)).standard_normal((n_steps, width))
    return out


def fault_arrays(specs: Sequence[RunSpec], model: LinearModel, design: ClosedLoopDesign,
                 dt: float, n_steps: int) -> tuple[SensorFaults, ActuatorFaults]:
    """Vectorised fault objects of a batch (names resolved against the model)."""
    R = len(specs)
    s_idx, s_kind, s_on, s_mag = (np.full(R, -1), np.zeros(R, int), np.zeros(R, int), np.zeros(R))
    a_seg, a_kind, a_on, a_mag = (np.full(R, -1), np.zeros(R, int), np.zeros(R, int), np.zeros(R))
    has_noise = False
    for r, sp in enumerate(specs):
        f = sp.fault
        if f is None:
            continue
        onset = int(round(f.onset_s / dt))
        if f.target == "sensor":
            s_idx[r] = model.index("output", f.component)
            s_kind[r], s_on[r], s_mag[r] = KIND_CODES[f.kind], onset, f.magnitude
            has_noise |= f.kind == "noise"
        else:
            ch = model.index("input", f.component)
            a_seg[r] = design.layout.flat_index(ch, f.segment)
            a_kind[r], a_on[r], a_mag[r] = KIND_CODES[f.kind], onset, f.magnitude
    noise = None
    if has_noise:
        # A stream apart from the sensor noise (seed offset), so adding a noise fault does not
        # change the run's ordinary sensor noise. Drawn for the runs with a noise fault only
        # (the others never read theirs).
        rows = [r for r, sp in enumerate(specs) if sp.fault is not None
                and sp.fault.target == "sensor" and sp.fault.kind == "noise"]
        noise = np.zeros((n_steps, R))
        noise[:, rows] = draw_noise([specs[r].seed + 1_000_003 for r in rows], n_steps, 1)[:, :, 0]
    return (SensorFaults(s_idx, s_kind, s_on, s_mag, dt, noise),
            ActuatorFaults(a_seg, a_kind, a_on, a_mag, design.layout.segment_limits()))


def simulate_linear(
    design: ClosedLoopDesign,
    specs: Sequence[RunSpec],
    n_steps: int,
    *,
    plant: LinearModel | None = None,
    reference: np.ndarray | None = None,
    noise_std: np.ndarray | None = None,
    x0: np.ndarray | None = None,
    excitation: np.ndarray | None = None,
    record: bool = True,
    divergence_limit: float = 1e3,
) -> BatchResult:
    """Fly a batch of runs of the linear closed loop.

    Parameters
    ----------
    design : ClosedLoopDesign
    specs : sequence of RunSpec
        One per run (seed and fault).
    n_steps : int
        Iterations; time of iteration k is ``k * design.dt`` [s].
    plant : LinearModel, optional
        The plant flown (default: the design model), continuous time, same names.
    reference : ndarray (n_steps, q), optional
        Reference of the controller's tracked states (e.g. bank angle [rad]).
    noise_std : ndarray (p,), optional
        Sensor noise standard deviations [output units]; None = noise-free.
    x0 : ndarray (n,), optional
        Initial state (deviation from trim); default zero.
    excitation : ndarray (n_steps, m), optional
        Open-loop inputs added to the channel commands [input units].
    record : bool
        Keep the time series (for few runs); False keeps only the per-run outcome.
    divergence_limit : float
        A run whose state norm exceeds this (or turns NaN) is marked diverged and frozen.

    Returns
    -------
    BatchResult
    """
    plant = plant or design.model
    if plant.dt:
        raise SimulationError("the plant must be a continuous-time model")
    dt, R, N = design.dt, len(specs), int(n_steps)
    if N < 1 or R < 1:
        raise SimulationError("need at least one run and one step")
    n, m, p = plant.n_states, plant.n_inputs, plant.n_outputs
    Ad, Bd = zoh(plant.A, plant.B, dt)
    AdT, BdT, CT = Ad.T.copy(), Bd.T.copy(), plant.C.T.copy()
    layout = design.layout
    Ssum = layout.summing_matrix()
    rt = FdiRuntime(design, R)
    sup = rt.supervisor
    s_faults, a_faults = fault_arrays(specs, plant, design, dt, N)
    noise = None
    if noise_std is not None and np.any(noise_std):
        noise = draw_noise([sp.seed for sp in specs], N, 2 * p)
    sensors = Sensors(np.zeros(p) if noise_std is None else noise_std, noise, s_faults)
    act = ActuatorDynamics(layout, dt, R)
    ref = None if reference is None else np.asarray(reference, dtype=float).reshape(N, -1)
    tracked = [plant.index("output", nm) for nm in design.controller.reference_names]

    x = np.zeros((R, n)) if x0 is None else np.tile(np.asarray(x0, dtype=float), (R, 1))
    y_p, y_r, y_u = (np.zeros((R, p)) for _ in range(3))
    diverged = np.zeros(R, dtype=bool)
    diverged_step = np.full(R, -1)
    onset = np.array([N if sp.fault is None else int(round(sp.fault.onset_s / dt)) for sp in specs])
    det_after, iso_after, iso_after_f = np.full(R, -1), np.full(R, -1), np.full(R, -1)
    n_res = design.observers.n_observers
    peak_before, peak_after = np.zeros((R, n_res)), np.zeros((R, n_res))
    # One running peak per run, handed over to peak_before at the run's onset and restarted:
    # the same maxima over the same samples as two masked maxima, at one np.maximum per step.
    peak = np.zeros((R, n_res))
    onset_rows = {int(k): np.flatnonzero(onset == k) for k in np.unique(onset) if k < N}
    track = np.zeros((N, R))
    run_sum = np.zeros(R)
    # work arrays (the same operations as the expressions in the comments, without temporaries)
    S = layout.n_segments
    y_true = np.zeros((R, p))
    seg_out = np.zeros((R, S))
    u_eff, u_known = np.zeros((R, m)), np.zeros((R, m))
    sq, sq_sum = np.zeros((R, p)), np.zeros(R)
    x_next, x_tmp = np.zeros((R, n)), np.zeros((R, n))
    x_abs = np.zeros(R)
    compare_sensors = sup.sensor_threshold is not None  # the sensor-pair comparison is used
    series: dict[str, np.ndarray] = {}
    if record:
        series = {
            "x": np.zeros((N, R, n)), "y_used": np.zeros((N, R, p)), "y_primary": np.zeros((N, R, p)),
            "y_redundant": np.zeros((N, R, p)), "u_cmd": np.zeros((N, R, m)), "u_eff": np.zeros((N, R, m)),
            "segments": np.zeros((N, R, S)), "gains": np.zeros((N, R, S)),
            "u_known": np.zeros((N, R, m)),
            "norms": np.zeros((N, R, n_res)), "fired": np.zeros((N, R, n_res), dtype=bool),
            "detected": np.zeros((N, R), dtype=bool), "label": np.zeros((N, R), dtype=np.int16),
            "sensor_switched": np.zeros((N, R, p), dtype=bool),
            "reference": np.zeros((N, R, max(len(tracked), 0))),
        }
    for k in range(N):
        np.matmul(x, CT, out=y_true)  # y = x C^T
        sensors.measure(k, y_true, sup.sensor_switched, y_p, y_r, y_u)
        if compare_sensors:
            sup.monitor_sensors(y_p, y_r)
        rk = None if ref is None else ref[k:k + 1]
        u = rt.control(y_u, rk, None if excitation is None else excitation[k])
        seg_cmd = rt.segment_commands(u)
        healthy = act.step(seg_cmd)
        np.copyto(seg_out, healthy)
        a_faults.apply(k, seg_cmd, seg_out)
        np.matmul(seg_out, Ssum, out=u_eff)
        np.matmul(healthy, Ssum, out=u_known)
        norms = rt.monitor(k, y_u, u_known, healthy, seg_out)
        rows = onset_rows.get(k)
        if rows is not None:
            peak_before[rows] = peak[rows]
            peak[rows] = 0.0
        np.maximum(peak, norms, out=peak)
        if sup.detected.any():
            new = np.flatnonzero(sup.detected)
            new = new[(k >= onset[new]) & (det_after[new] < 0)]
            det_after[new] = k
        iso = rt.isolated_rows
        if iso.size:
            iso = iso[(k >= onset[iso]) & (iso_after[iso] < 0)]
            iso_after[iso] = k
            iso_after_f[iso] = sup.label[iso]
        if tracked:
            e = y_true[:, tracked] - (rk if rk is not None else 0.0)
            run_sum += np.sum(e * e, axis=1) * dt
        else:
            # run_sum += sum(y * y, axis=1) dt; np.sum over p <= 8 values adds them in order
            np.multiply(y_true, y_true, out=sq)
            if p <= 8:
                np.copyto(sq_sum, sq[:, 0])
                for j in range(1, p):
                    sq_sum += sq[:, j]
            else:
                np.sum(sq, axis=1, out=sq_sum)
            sq_sum *= dt
            run_sum += sq_sum
        track[k] = run_sum
        if record:
            series["x"][k] = x
            series["y_used"][k] = y_u
            series["y_primary"][k] = y_p
            series["y_redundant"][k] = y_r
            series["u_cmd"][k] = u
            series["u_eff"][k] = u_eff
            series["u_known"][k] = u_known
            series["segments"][k] = seg_out
            series["gains"][k] = sup.gains
            series["norms"][k] = norms
            series["fired"][k] = rt.evaluator.fired
            series["detected"][k] = sup.detected
            series["label"][k] = sup.label
            series["sensor_switched"][k] = sup.sensor_switched
            if tracked:
                series["reference"][k] = rk if rk is not None else 0.0
        # x = x Ad^T + u_eff Bd^T, into the spare array, then swapped in
        np.matmul(x, AdT, out=x_next)
        np.matmul(u_eff, BdT, out=x_tmp)
        x_next += x_tmp
        x, x_next = x_next, x
        # diverged: |x| beyond the limit or not finite (a NaN fails every comparison)
        np.abs(x, out=x_tmp)
        np.copyto(x_abs, x_tmp[:, 0])
        for j in range(1, n):  # the largest |x_j| of each run (NaN propagates)
            np.maximum(x_abs, x_tmp[:, j], out=x_abs)
        if not x_abs.max() <= divergence_limit:
            bad = ~(x_abs <= divergence_limit)
            new = bad & ~diverged
            diverged |= bad
            diverged_step[new] = k + 1
            x[bad] = 0.0  # frozen: a diverged run's later samples are not meaningful
    onset_late = onset >= N  # fault-free (or onset after the end): every sample is "before"
    peak_before[onset_late] = peak[onset_late]
    peak_after[~onset_late] = peak[~onset_late]
    return BatchResult(
        dt=dt, n_steps=N,
        first_detection_step=sup.first_detection_step.copy(),
        isolation_step=sup.isolation_step.copy(),
        isolated_fault=sup.isolated_fault.copy(),
        accommodation_step=sup.accommodation_step.copy(),
        failed_segment=sup.failed_segment.copy(),
        n_reconfigurations=sup.n_reconfigurations.copy(),
        diverged=diverged, diverged_step=diverged_step, onset_step=onset,
        detected_after_onset_step=det_after, isolated_after_onset_step=iso_after,
        isolated_after_onset_fault=iso_after_f, peak_before=peak_before, peak_after=peak_after,
        track_sq_cumsum=track, series=series,
    )
