"""Statistics of Monte Carlo campaigns: sampling transforms and summary statistics.

Pure functions on arrays (no I/O, no config):

- :func:`correlate`: standard normals correlated through the Cholesky factor of a
  correlation matrix (Gaussian copula, REFERENCES.md, MC-STATS);
- :func:`from_standard_normal`: a standard normal mapped to N(0, sigma), U(-r, r) or
  N(0, sigma) truncated at +-c sigma by the probability integral transform;
- :func:`percentiles`, :func:`wilson_interval`, :func:`clopper_pearson_interval`,
  :func:`spearman`: the campaign summary (tests check them against ``scipy.stats``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy import special, stats

__all__ = ["correlate", "from_standard_normal", "percentiles", "wilson_interval",
           "clopper_pearson_interval", "spearman", "PERCENTILES"]

F = NDArray[np.float64]

#: the percentiles every campaign quantity gets [%]
PERCENTILES = (0.135, 1.0, 5.0, 50.0, 95.0, 99.0, 99.865)


def correlate(z: F, corr: F) -> F:
    """``L z`` with ``L`` the lower Cholesky factor of ``corr`` (n, n): independent standard
    normals ``z`` (..., n) become normals with that correlation.  Raises ``ValueError`` when
    ``corr`` is not positive definite."""
    try:
        low = np.linalg.cholesky(np.asarray(corr, float))
    except np.linalg.LinAlgError:
        raise ValueError("the correlation matrix is not positive definite") from None
    return np.asarray(z, float) @ low.T


def from_standard_normal(z: F | float, kind: str, spread: float,
                         truncation: float | None = None) -> F:
    """The dispersion (fraction) of a standard normal ``z``: ``normal`` sigma z,
    ``uniform`` -r + 2 r Phi(z), ``truncated_normal`` sigma Phi^-1(Phi(-c) + Phi(z)
    (Phi(c) - Phi(-c))), i.e. each with its own distribution and the normals' ranks."""
    zz = np.asarray(z, float)
    if kind == "normal":
        return spread * zz
    if kind == "uniform":
        return spread * (2.0 * special.ndtr(zz) - 1.0)
    if kind == "truncated_normal":
        if truncation is None or truncation <= 0:
            raise ValueError("a truncated normal needs a positive truncation")
        lo = special.ndtr(-truncation)
        u = lo + special.ndtr(zz) * (1.0 - 2.0 * lo)
        return spread * np.clip(special.ndtri(u), -truncation, truncation)
    raise ValueError(f"unknown distribution kind '{kind}'")


def percentiles(x: F, q: tuple[float, ...] = PERCENTILES) -> F:
    """Percentiles ``q`` [%] of the finite values of ``x`` (linear interpolation between
    order statistics, numpy's default); NaN for every q when none is finite."""
    v = np.asarray(x, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return np.full(len(q), np.nan)
    return np.percentile(v, q)


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (NaN for n = 0)."""
    if n <= 0:
        return float("nan"), float("nan")
    z = float(special.ndtri(0.5 + confidence / 2.0))
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion k / n, from the beta
    quantiles (NaN for n = 0)."""
    if n <= 0:
        return float("nan"), float("nan")
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return lo, hi


def _ranks(x: F) -> F:
    """Ranks 1..n with ties given their average rank."""
    order = np.argsort(x, kind="mergesort")
    xs = x[order]
    r = np.empty(len(x))
    i = 0
    while i < len(x):
        j = i
        while j + 1 < len(x) and xs[j + 1] == xs[i]:
            j += 1
        r[order[i:j + 1]] = 0.5 * (i + j) + 1.0
        i = j + 1
    return r


def spearman(x: F, y: F) -> float:
    """Spearman rank correlation of the pairs where both are finite (Pearson correlation of
    the average ranks); NaN with fewer than 3 pairs or a constant side."""
    xa, ya = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(xa) & np.isfinite(ya)
    if ok.sum() < 3:
        return float("nan")
    rx, ry = _ranks(xa[ok]), _ranks(ya[ok])
    rx -= rx.mean()
    ry -= ry.mean()
    den = float(np.sqrt((rx @ rx) * (ry @ ry)))
    return float("nan") if den == 0.0 else float(rx @ ry / den)
