"""Exact confidence intervals of the campaign rates.

- :func:`garwood_interval`: a Poisson rate (false alarms per flight hour), Garwood [1]_;
- :func:`clopper_pearson_interval`: a binomial proportion (detection, isolation), Clopper and
  Pearson [2]_.

References
----------
.. [1] F. Garwood, "Fiducial limits for the Poisson distribution", Biometrika 28, 1936.
.. [2] C. J. Clopper, E. S. Pearson, "The use of confidence or fiducial limits illustrated in the
   case of the binomial", Biometrika 26, 1934.
"""

from __future__ import annotations

import math

from ftfc.core.errors import FtfcError, ScenarioError

__all__ = ["garwood_interval", "clopper_pearson_interval", "check_confidence"]


def check_confidence(confidence: float) -> float:
    """The confidence level as a float in (0, 1); a :class:`ScenarioError` otherwise."""
    c = float(confidence)
    if not 0.0 < c < 1.0:
        raise ScenarioError(
            f"confidence level {confidence!r} is outside (0, 1); use e.g. 0.95 for a 95 % interval"
        )
    return c


def garwood_interval(events: int, exposure: float, confidence: float = 0.95) -> tuple[float, float]:
    """Exact two-sided confidence interval of a Poisson rate (Garwood [1]_).

    ``lower = chi2.ppf(a/2, 2k) / (2T)`` (0 for k = 0) and ``upper = chi2.ppf(1 - a/2, 2k + 2) /
    (2T)`` with ``a = 1 - confidence``, k events and exposure T. For k = 0 the upper bound is
    ``-ln(a/2) / T``, finite.

    Parameters
    ----------
    events : int
        Number of events, >= 0.
    exposure : float
        Exposure (e.g. flight hours [h]); the rate is per unit of it. NaN bounds if 0.
    confidence : float, optional
        Two-sided confidence level, default 0.95.

    Returns
    -------
    (float, float)
        Lower and upper bound of the rate [1/unit of exposure].
    """
    c = check_confidence(confidence)
    k = int(events)
    if k < 0 or not exposure >= 0:
        raise FtfcError(
            f"garwood_interval: events={events}, exposure={exposure}; both must be >= 0"
        )
    if exposure == 0:
        return math.nan, math.nan
    a = 1.0 - c
    import scipy.stats  # here: the per-run metrics of a campaign worker do not need it

    lower = 0.0 if k == 0 else float(scipy.stats.chi2.ppf(a / 2, 2 * k)) / (2 * exposure)
    upper = float(scipy.stats.chi2.ppf(1 - a / 2, 2 * k + 2)) / (2 * exposure)
    return lower, upper


def clopper_pearson_interval(
    successes: int, trials: int, confidence: float = 0.95
) -> tuple[float, float]:
    """Exact two-sided confidence interval of a binomial proportion (Clopper-Pearson [2]_).

    ``lower = beta.ppf(a/2, k, n - k + 1)`` (0 for k = 0), ``upper = beta.ppf(1 - a/2, k + 1,
    n - k)`` (1 for k = n), ``a = 1 - confidence``. NaN bounds for n = 0.
    """
    c = check_confidence(confidence)
    k, n = int(successes), int(trials)
    if not 0 <= k <= n:
        raise FtfcError(f"clopper_pearson_interval: need 0 <= successes <= trials, got {k}, {n}")
    if n == 0:
        return math.nan, math.nan
    a = 1.0 - c
    import scipy.stats

    lower = 0.0 if k == 0 else float(scipy.stats.beta.ppf(a / 2, k, n - k + 1))
    upper = 1.0 if k == n else float(scipy.stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lower, upper
