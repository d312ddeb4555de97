"""Redundant actuators: each input channel realised by n actuators (segments).

The paper's Figure 3: channel command ``u_i`` goes to actuators 1..n of that channel through the
gains ``a_1..a_n`` (all ``1/n`` when healthy); the channel's effective input is the *sum* of the
actuator outputs, so n healthy actuators deliver ``u_i``. Each actuator here is a first-order
lag with a rate limit and a position limit (in units of its contribution to the effective
deflection: a segment carries ``1/n`` of the channel's authority, so its limit is the channel
limit divided by n). With ``lag_s = 0`` and no limits an actuator is ideal (paper mode).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ftfc.core.errors import ScenarioError

__all__ = ["SegmentLayout", "ActuatorDynamics"]


@dataclass(frozen=True)
class SegmentLayout:
    """Which segment belongs to which channel, and the actuator parameters.

    Parameters
    ----------
    channels : tuple of str
        Input channel names (the model's input names).
    per_channel : tuple of int
        Number of actuators n of each channel (>= 1).
    lag_s : tuple of float
        First-order time constant of each channel's actuators [s]; 0 = instantaneous.
    rate_limit : tuple of float
        Rate limit of each channel's *effective* deflection [rad/s] (inf = none).
    limit : tuple of float
        Position limit of each channel's effective deflection [rad] (inf = none).
    """

    channels: tuple[str, ...]
    per_channel: tuple[int, ...]
    lag_s: tuple[float, ...]
    rate_limit: tuple[float, ...]
    limit: tuple[float, ...]

    def __post_init__(self) -> None:
        m = len(self.channels)
        for name in ("per_channel", "lag_s", "rate_limit", "limit"):
            if len(getattr(self, name)) != m:
                raise ScenarioError(f"actuators.{name} needs one value per channel {self.channels}")
        if any(int(n) != n or n < 1 for n in self.per_channel):
            raise ScenarioError(f"actuators per channel {self.per_channel} must be whole numbers >= 1")
        if any(v < 0 for v in self.lag_s) or any(v <= 0 for v in self.rate_limit) or any(
                v <= 0 for v in self.limit):
            raise ScenarioError("actuator lag must be >= 0 s, rate and position limits > 0")

    @classmethod
    def uniform(cls, channels: Sequence[str], n: int | Sequence[int] = 2, lag_s: float | Sequence[float] = 0.0,
                rate_limit: float | Sequence[float] = np.inf, limit: float | Sequence[float] = np.inf
                ) -> SegmentLayout:
        """The same parameters (or per-channel sequences) for every channel."""
        m = len(channels)

        def per(v):
            return tuple(float(x) for x in (v if isinstance(v, Sequence) else [v] * m))

        n_ = tuple(int(x) for x in (n if isinstance(n, Sequence) else [n] * m))
        return cls(tuple(channels), n_, per(lag_s), per(rate_limit), per(limit))

    @property
    def n_segments(self) -> int:
        """Total number of actuators."""
        return int(sum(self.per_channel))

    @property
    def channel_of(self) -> np.ndarray:
        """Channel index of each flat segment."""
        return np.repeat(np.arange(len(self.channels)), self.per_channel)

    def flat_index(self, channel: int, segment: int) -> int:
        """Flat index of segment ``segment`` (from 0) of channel ``channel``."""
        if not 0 <= segment < self.per_channel[channel]:
            raise ScenarioError(
                f"channel {self.channels[channel]} has {self.per_channel[channel]} actuators; "
                f"segment {segment + 1} does not exist")
        return int(sum(self.per_channel[:channel]) + segment)

    def segment_names(self) -> tuple[str, ...]:
        """``aileron_1, aileron_2, rudder_1, ...`` (counted from 1)."""
        return tuple(f"{c}_{k + 1}" for c, n in zip(self.channels, self.per_channel) for k in range(n))

    def default_gains(self) -> np.ndarray:
        """``a_k = 1/n`` for every segment (section 3.1, no fault)."""
        return np.concatenate([np.full(n, 1.0 / n) for n in self.per_channel])

    def summing_matrix(self) -> np.ndarray:
        """(S, m) matrix adding segment outputs into channel effective inputs."""
        Sm = np.zeros((self.n_segments, len(self.channels)))
        Sm[np.arange(self.n_segments), self.channel_of] = 1.0
        return Sm

    def segment_limits(self) -> np.ndarray:
        """Position limit of each segment's contribution: channel limit / n [rad]."""
        return np.concatenate([np.full(n, lim / n) for n, lim in zip(self.per_channel, self.limit)])


class ActuatorDynamics:
    """First-order lag, rate limit and clip of every segment, for a batch of runs.

    The same discrete form as JSBSim's ``<actuator>`` (FGActuator: Tustin lag
    ``y[k] = ca (c[k] + c[k-1]) + cb y[k-1]`` with ``ca = dt w / (2 + dt w)``,
    ``cb = (2 - dt w) / (2 + dt w)``, ``w = 1 / lag``, then a rate limit on the lag output, then
    the clip of the *output only*: the internal states are not clipped, so a saturated actuator
    winds up and comes off its stop late, as JSBSim's does). Used as the plant's actuators in
    linear mode and, in both modes, as the healthy replica the observers and the position
    monitor compare against.
    """

    def __init__(self, layout: SegmentLayout, dt: float, n_runs: int) -> None:
        self.layout = layout
        ch = layout.channel_of
        n = np.asarray(layout.per_channel, dtype=float)[ch]
        lag = np.asarray(layout.lag_s)[ch]
        self.ideal = bool(np.all(lag == 0) and np.all(np.isinf(layout.rate_limit))
                          and np.all(np.isinf(layout.limit)))
        w = np.where(lag > 0, 1.0 / np.where(lag > 0, lag, 1.0), 0.0)
        self.has_lag = lag > 0
        self.ca = np.where(self.has_lag, dt * w / (2.0 + dt * w), 0.0)
        self.cb = np.where(self.has_lag, (2.0 - dt * w) / (2.0 + dt * w), 0.0)
        self.max_step = np.asarray(layout.rate_limit)[ch] / n * dt
        self.limit = layout.segment_limits()
        self.all_lag = bool(np.all(self.has_lag))
        self.rate_limited = bool(np.any(np.isfinite(self.max_step)))
        shape = (n_runs, layout.n_segments)
        self.lag_in = np.zeros(shape)
        self.lag_out = np.zeros(shape)
        self.rate_out = np.zeros(shape)
        self.out = np.zeros(shape)
        self._tmp = np.zeros(shape)

    def step(self, command: np.ndarray) -> np.ndarray:
        """Advance one sample with segment commands (n_runs, S); returns the outputs (own array)."""
        if self.ideal:
            np.copyto(self.out, command)
            return self.out
        tmp = self._tmp
        if self.all_lag:
            # lag_out = ca (c + lag_in) + cb lag_out, on the state arrays themselves
            np.add(command, self.lag_in, out=tmp)
            tmp *= self.ca
            self.lag_out *= self.cb
            self.lag_out += tmp
        else:
            lagged = np.where(self.has_lag,
                              self.ca * (command + self.lag_in) + self.cb * self.lag_out, command)
            self.lag_out[...] = lagged
        self.lag_in[...] = command
        # rate limit on the lag output, then the clip of the output only (JSBSim wind-up)
        np.subtract(self.lag_out, self.rate_out, out=tmp)
        if self.rate_limited:
            np.clip(tmp, -self.max_step, self.max_step, out=tmp)
        self.rate_out += tmp
        np.clip(self.rate_out, -self.limit, self.limit, out=self.out)
        return self.out
