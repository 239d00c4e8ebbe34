"""The out-of-sample verdict's statistics: the upper confidence bound on the probability of
failure from k failures in n independent vehicles (Clopper and Pearson, "The use of
confidence or fiducial limits illustrated in the case of the binomial", Biometrika 26(4),
1934: the exact binomial bound)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import beta

__all__ = ["failure_probability_upper", "Verification", "verification_draws", "verify",
           "VERIFY_STREAM"]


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


#: the verification vehicles' stream of ``dispersion_sample`` (``spawn_key = (i, stream)``):
#: disjoint from the design cases' Monte Carlo draws (``spawn_key = (i,)``) for any seeds
VERIFY_STREAM = 0x766572


@dataclass
class Verification:
    """The out-of-sample verdict: ``n`` vehicles, the indices of the failed ones, their
    parameters and the first requirement each missed (with the slice time)."""

    n_samples: int
    failed: list[int]
    parameter_names: list[str]
    parameters: np.ndarray              # (n_failed, n_params) fractions
    failed_requirement: list[str]
    failed_time: np.ndarray             # [s]
    max_failure_probability: float
    n_fallback: int = 0

    @property
    def n_failures(self) -> int:
        return len(self.failed)

    @property
    def upper(self) -> float:
        """95 % upper Clopper-Pearson bound on the failure probability [1]."""
        return failure_probability_upper(self.n_failures, self.n_samples)

    @property
    def ok(self) -> bool:
        return self.upper <= self.max_failure_probability


def verification_draws(disp: dict[str, Any], n: int, seed: int,
                       correlations: Any = ()) -> list[dict[str, float]]:
    """The ``n`` verification vehicles (fractions) from the expanded dispersions, on their
    own stream (:data:`VERIFY_STREAM`)."""
    from launcher_cli.model.dispersions import dispersion_sample

    return [dispersion_sample(disp, seed, i, correlations, VERIFY_STREAM) for i in range(n)]


def verify(res: Any, v: Any, st: Any, n: int, chunk: int = 500,
           progress: Callable[[int, int, str], None] | None = None,
           per_vehicle: bool = False, judge_failed: bool = False) -> Verification:
    """Judge ``n`` vehicles drawn from ``vehicle.dispersions`` (expanded per unit and mode) at
    every slice of ``res`` on the batched sampled engine (the verdict's rule,
    ``Requirements.judge``); a vehicle fails if it misses any requirement at any slice (its
    first failure, in slice order, is recorded, and it is not judged at the later slices).

    The open plants of a slice's vehicles are assembled at once
    (:func:`~launcher_cli.analyses.stability.evaluation.judge_sampled`) where the flight
    computer samples; ``per_vehicle=True`` (or a continuous computer) assembles each
    vehicle's plant on its own (:func:`~launcher_cli.analyses.stability.evaluation.
    evaluate_batch`), the same verdict more slowly (the benchmark's alternative).
    ``judge_failed=True`` judges the failed vehicles at the later slices too (the same
    verdict; the cost of a design whose vehicles survive, for the benchmark)."""
    from launcher_cli.analyses.stability.evaluation import (
        evaluate_batch,
        judge_sampled,
        vehicle_length,
    )
    from launcher_cli.model.flight_point import vehicle_dispersions
    from launcher_cli.physics.pitch_loop import disperse, dispersion_arrays

    disp = vehicle_dispersions(v, st.n_modes)
    draws = verification_draws(disp, n, st.verify_seed, v.dispersion_correlations)
    arrays = dispersion_arrays(draws)
    length = vehicle_length(v)
    reqs = res.requirements
    first: dict[int, tuple[str, float]] = {}
    n_fb = 0
    total = len(res.points) * n
    done = 0
    for fp, ap in zip(res.points, res.autopilots, strict=True):
        # a vehicle that failed at an earlier slice has its verdict: judge only the others
        alive = [i for i in range(n) if judge_failed or i not in first]
        done += n - len(alive)
        fast = not per_vehicle and st.discrete and ap.sample_rate > 0
        for s0 in range(0, len(alive), chunk):
            idx = alive[s0:s0 + chunk]
            part = [draws[i] for i in idx]
            if fast:
                sel = np.asarray(idx)
                bad_of, fb = judge_sampled(fp, ap, part, length, st, res.mode_names, reqs,
                                           st.drift, {k: x[sel] for k, x in arrays.items()})
                n_fb += fb
            else:
                bs = evaluate_batch(fp, ap, part, length, st, res.mode_names, st.drift,
                                    st.discrete, continuous=False, crossings=False)
                n_fb += bs.n_fallback
                bad_of = []
                for ev, vals in zip(bs.evaluations, part, strict=True):
                    mu = disperse(fp, vals, length).mu_alpha
                    verdicts = reqs.verdicts(ev.margins_at(mu, reqs.delay_name, True))
                    bad_of.append(next((q.name + ": " + w for q, w in
                                        zip(reqs, verdicts, strict=True) if w), None))
            for i, bad in zip(idx, bad_of, strict=True):
                if bad and i not in first:
                    first[i] = (bad, fp.time)
            done += len(part)
            if progress:
                progress(done, total, f"verify: t = {fp.time:g} s")
    failed = sorted(first)
    names = list(disp)
    params = np.array([[draws[i][k] for k in names] for i in failed]).reshape(
        len(failed), len(names))
    return Verification(n, failed, names, params, [first[i][0] for i in failed],
                        np.array([first[i][1] for i in failed]), st.max_failure_probability,
                        n_fb)
