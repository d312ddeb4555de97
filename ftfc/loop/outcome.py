"""What a run is asked to do and what it did: :class:`RunSpec`, :class:`BatchResult`.

Both drivers (:mod:`ftfc.loop.batch`, :mod:`ftfc.loop.jsbsim`) collect their runs' outcomes
from the runs' float arrays (:func:`collect`) into one :class:`BatchResult`, so everything
downstream (summaries, metrics, campaigns) reads one type whatever the plant.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ftfc.core.faults import FaultSpec
from ftfc.fdi.isolation import PAIR_STEP_RECORD, PAIR_STEP_WIDTH
from ftfc.ftc.accommodation import (SV_ACCOMMODATION_STEP, SV_FAILED_SEGMENT, SV_FIRST_DETECTION,
                                    SV_ISOLATED_FAULT, SV_ISOLATION_STEP, SV_N_RECONF,
                                    SV_UNACCOMMODATED)
from ftfc.loop.layout import (AIR_DATA, M_AIR_SWITCH_STEP, M_AIR_SWITCHED, M_DET_AFTER,
                              M_ISO_AFTER, M_ISO_AFTER_FAULT, M_ONSET, M_PAIR_VOTE,
                              M_PAIR_VOTE_SENSOR, M_RUNSUM, field as step_field, record_columns)

__all__ = ["RunSpec", "BatchResult", "draw_noise", "sensor_index", "AIR_NOISE_SEED_OFFSET", "collect", "split_record", "record_starts",
           "series_from_record", "concat",
           "FAULT_NOISE_SEED_OFFSET"]

#: A noise fault draws its own stream from the run's seed plus this offset, apart from the
#: ordinary sensor noise (adding a noise fault does not change a run's sensor noise).
FAULT_NOISE_SEED_OFFSET = 1_000_003
#: The air-data sensors' noise, likewise a stream apart.
AIR_NOISE_SEED_OFFSET = 2_000_003


def sensor_index(model, component: str) -> int:
    """The step's index of a sensor: an output of the model, or an air-data sensor
    (:data:`ftfc.loop.layout.AIR_DATA`, after the outputs)."""
    if component in AIR_DATA:
        return model.n_outputs + AIR_DATA.index(component)
    return model.index("output", component)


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
    ``accommodation_step``, ``failed_segment``, ``unaccommodated_fault`` (a channel isolated
    while no actuator of it was flagged by its position monitor, so none was switched off),
    ``diverged`` (bool), ``diverged_step`` and ``diverged_code`` (a ``CODE_*`` of
    :mod:`ftfc.loop.layout`); measured against the run's fault onset ``onset_step``
    (``n_steps`` when fault-free): ``detected_after_onset_step``,
    ``isolated_after_onset_step`` and ``isolated_after_onset_fault``. ``peak_before`` and
    ``peak_after`` (R, n_residuals) are the largest residual norms before and from the onset.
    ``track_sq_cumsum`` (N, R) is the running integral of the squared tracking error
    [rad^2 s] (of the tracked outputs, or of every output when nothing is tracked).
    ``series`` maps a name to an (N, R, ...) array when recorded.
    """

    dt: float
    n_steps: int
    first_detection_step: np.ndarray
    isolation_step: np.ndarray
    isolated_fault: np.ndarray
    accommodation_step: np.ndarray
    failed_segment: np.ndarray
    unaccommodated_fault: np.ndarray
    n_reconfigurations: np.ndarray
    diverged: np.ndarray
    diverged_step: np.ndarray
    diverged_code: np.ndarray
    onset_step: np.ndarray
    detected_after_onset_step: np.ndarray
    isolated_after_onset_step: np.ndarray
    isolated_after_onset_fault: np.ndarray
    peak_before: np.ndarray
    peak_after: np.ndarray
    track_sq_cumsum: np.ndarray
    series: dict[str, np.ndarray] = field(default_factory=dict)
    #: per run: the sample an air-data sensor was switched to its redundant twin (-1: none) and
    #: which (index into :data:`ftfc.loop.layout.AIR_DATA`, -1: none)
    air_switch_step: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    air_switched: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: per run, the first vote of the sensor-pair detector (1: the primary blamed, 0: the
    #: redundant, -1: none) and its sensor (output index, -1: none)
    pair_vote: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    pair_vote_sensor: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    #: per run (R, 2p): the pair step test's largest statistic while each pair agreed before
    #: the onset, then its statistic at each pair's first disagreement (-1: none)
    pair_step: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    #: per sample, when the whole record was not kept: ``y_true`` (N, R, p) the true output
    #: deviations and ``u_cmd`` (N, R, m) the channel commands
    light: dict[str, np.ndarray] = field(default_factory=dict)
    #: (R, n_residuals): the largest CUSUM statistic before the onset [threshold-seconds]
    #: (zeros when the CUSUM is off; what ``ftfc calibrate --cusum`` calibrates on)
    cusum_peak_before: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def draw_noise(seeds: Sequence[int], n_steps: int, width: int, scale: np.ndarray | None = None,
               out: np.ndarray | None = None) -> np.ndarray:
    """Standard-normal draws (R, n_steps, width), one independent stream per seed, each times
    ``scale`` (width,) when given; written into ``out`` (R, n_steps, width, a view may do) when
    given, one run at a time, so a batch needs no temporary of its own size.

    Run r's draws depend on its seed only, so a run gives the same numbers alone or in any
    batch, in either plant.
    """
    if out is None:
        out = np.empty((len(seeds), n_steps, width))
    for r, s in enumerate(seeds):
        z = np.random.default_rng(int(s)).standard_normal((n_steps, width))
        if scale is not None:
            z *= scale
        out[r] = z
    return out


def record_starts(dims: dict[str, int]) -> dict[str, int]:
    """The first column of each named block of a record row."""
    cols = record_columns(dims["p"], dims["m"], dims["no"], dims["S"], dims["q"])
    out, c = {}, 0
    for name, w in cols.items():
        out[name] = c
        c += w
    return out


def split_record(record: np.ndarray, dims: dict[str, int]) -> dict[str, np.ndarray]:
    """The record (..., cr) as named column blocks (views), see
    :func:`ftfc.loop.layout.record_columns`."""
    cols = record_columns(dims["p"], dims["m"], dims["no"], dims["S"], dims["q"])
    out, c = {}, 0
    for name, w in cols.items():
        out[name] = record[..., c:c + w]
        c += w
    return out


def collect(bufs: np.ndarray, ip: np.ndarray, dt: float, n_steps: int,
            codes: np.ndarray, last: np.ndarray, track: np.ndarray,
            series: dict[str, np.ndarray] | None = None) -> BatchResult:
    """A :class:`BatchResult` from the runs' float arrays (R, L) after their last step.

    ``codes`` and ``last``: per run, why it stopped (``CODE_OK`` when it flew to the end) and
    the step it stopped at; ``track`` (N, R) the running tracking integral. Each field is
    copied out of ``bufs`` for all runs at once (the result keeps no view of ``bufs``).
    """
    bufs = np.atleast_2d(bufs)
    sv = np.array(step_field(bufs, ip, "sv"))
    misc = np.array(step_field(bufs, ip, "misc"))
    ints = lambda a: np.asarray(a, dtype=np.int64)  # noqa: E731
    codes = ints(codes)
    return BatchResult(
        dt=dt, n_steps=n_steps,
        first_detection_step=ints(sv[:, SV_FIRST_DETECTION]),
        isolation_step=ints(sv[:, SV_ISOLATION_STEP]),
        isolated_fault=ints(sv[:, SV_ISOLATED_FAULT]),
        accommodation_step=ints(sv[:, SV_ACCOMMODATION_STEP]),
        failed_segment=ints(sv[:, SV_FAILED_SEGMENT]),
        unaccommodated_fault=ints(sv[:, SV_UNACCOMMODATED]),
        n_reconfigurations=ints(sv[:, SV_N_RECONF]),
        diverged=codes != 0,
        diverged_step=np.where(codes != 0, ints(last), -1),
        diverged_code=codes,
        onset_step=ints(misc[:, M_ONSET]),
        detected_after_onset_step=ints(misc[:, M_DET_AFTER]),
        isolated_after_onset_step=ints(misc[:, M_ISO_AFTER]),
        isolated_after_onset_fault=ints(misc[:, M_ISO_AFTER_FAULT]),
        peak_before=np.array(step_field(bufs, ip, "peak_before")),
        peak_after=np.array(step_field(bufs, ip, "peak_after")),
        track_sq_cumsum=track,
        series=series or {},
        air_switch_step=ints(misc[:, M_AIR_SWITCH_STEP]),
        air_switched=ints(misc[:, M_AIR_SWITCHED]),
        pair_vote=ints(misc[:, M_PAIR_VOTE]),
        pair_vote_sensor=ints(misc[:, M_PAIR_VOTE_SENSOR]),
        pair_step=np.array(_pair_step_record(bufs, ip)),
        cusum_peak_before=np.array(step_field(bufs, ip, "cg_peak")),
    )


def _pair_step_record(buf: np.ndarray, ip: np.ndarray) -> np.ndarray:
    """The pair step test's record (2p, along the last axis): each pair's largest statistic
    while it agreed before the onset, then its statistic at its first disagreement (-1: none)
    (:func:`ftfc.fdi.isolation.pair_vote`)."""
    st = step_field(buf, ip, "pair_step")
    p = st.shape[-1] // PAIR_STEP_WIDTH
    return st[..., PAIR_STEP_RECORD * p:(PAIR_STEP_RECORD + 2) * p]


def final_runsum(buf: np.ndarray, ip: np.ndarray) -> float:
    """The run's tracking integral after its last step [rad^2 s]."""
    return float(step_field(buf, ip, "misc")[M_RUNSUM])


def series_from_record(rec: np.ndarray, x_rec: np.ndarray | None, last: np.ndarray,
                       dims: dict[str, int]) -> dict[str, np.ndarray]:
    """The recorded series (N, R, ...) from the per-run records (R, N, cr).

    ``x_rec`` (R, N, n): the plant's states (None: the true outputs stand for the states, as
    in the lateral JSBSim loop where y = x). A run that stopped early (``last`` < N): its
    later samples hold zeros, its tracking integral stays at its end. The series are views of
    the records (written there for the stopped runs), not copies.
    """
    cols = split_record(rec, dims)
    N = rec.shape[1]
    tr = lambda a: np.swapaxes(a, 0, 1)  # noqa: E731  (views of the record: no copy)
    bits = cols["fired_bits"][..., 0].astype(np.int64)
    series = {
        "x": tr(cols["y_true"] if x_rec is None else x_rec), "y_used": tr(cols["y_used"]),
        "y_primary": tr(cols["y_primary"]), "y_redundant": tr(cols["y_redundant"]),
        "u_cmd": tr(cols["u_cmd"]), "u_eff": tr(cols["u_eff"]), "u_known": tr(cols["u_known"]),
        "segments": tr(cols["segments"]), "gains": tr(cols["gains"]),
        "norms": tr(cols["norms"]),
        "fired": tr((bits[..., None] >> np.arange(dims["no"])) & 1 != 0),
        "detected": tr(cols["detected"][..., 0] != 0),
        "label": tr(cols["label"][..., 0].astype(np.int16)),
        "sensor_switched": tr(cols["switched"] != 0),
        "reference": tr(cols["reference"]),
        "air": tr(cols["air"]), "air_used": tr(cols["air_used"]), "bank_abs_rad": tr(cols["bank_abs_rad"][..., 0]),
        "track": tr(cols["track"][..., 0]),
    }
    for r in np.flatnonzero(last < N):
        k = int(last[r])
        for name, v in series.items():
            if name == "track":
                v[k:, r] = v[k - 1, r] if k > 0 else 0.0
            else:
                v[k:, r] = 0
    return series


def concat(a: BatchResult, b: BatchResult) -> BatchResult:
    """Two batches as one (a's runs first), e.g. a JSBSim run and its fault-free twin."""
    out = {}
    for name in ("first_detection_step", "isolation_step", "isolated_fault", "accommodation_step",
                 "failed_segment", "unaccommodated_fault", "n_reconfigurations", "diverged",
                 "diverged_step", "diverged_code", "onset_step", "detected_after_onset_step",
                 "isolated_after_onset_step", "isolated_after_onset_fault", "peak_before",
                 "peak_after", "air_switch_step", "air_switched", "pair_vote",
                 "pair_vote_sensor", "pair_step", "cusum_peak_before"):
        out[name] = np.concatenate([getattr(a, name), getattr(b, name)])
    out["track_sq_cumsum"] = np.concatenate([a.track_sq_cumsum, b.track_sq_cumsum], axis=1)
    out["series"] = {k: np.concatenate([a.series[k], b.series[k]], axis=1) for k in a.series
                     if k in b.series}
    return BatchResult(dt=a.dt, n_steps=a.n_steps, **out)
