"""The out-of-sample verdict's statistics: the upper confidence bound on the probability of
failure from k failures in n independent vehicles (Clopper and Pearson, "The use of
confidence or fiducial limits illustrated in the case of the binomial", Biometrika 26(4),
1934: the exact binomial bound)."""

from __future__ import annotations

from scipy.stats import beta

__all__ = ["failure_probability_upper"]


def failure_probability_upper(k: int, n: int, confidence: float = 0.95) -> float:
    """One-sided upper Clopper-Pearson bound on a failure probability [1].

    Parameters
    ----------
    k : int
        Vehicles that failed [1], ``0 <= k <= n``.
    n : int
        Vehicles judged [1], ``n >= 1``.
    confidence : float
        Confidence level of the bound [1], in (0, 1).

    Returns
    -------
    float
        ``p_u`` with ``P(Binomial(n, p_u) <= k) = 1 - confidence``, i.e. the
        ``confidence`` quantile of ``Beta(k + 1, n - k)``; 1 when ``k = n``.
    """
    if not (n >= 1 and 0 <= k <= n and 0.0 < confidence < 1.0):
        raise ValueError(f"need 0 <= k <= n, n >= 1 and 0 < confidence < 1 (k = {k}, "
                         f"n = {n}, confidence = {confidence})")
    if k == n:
        return 1.0
    return float(beta.ppf(confidence, k + 1, n - k))
