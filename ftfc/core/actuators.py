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

__all__ = ["SegmentLayout"]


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
