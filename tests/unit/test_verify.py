"""``lvdyn margins --verify``: the verification vehicles and their statistics.

test: reference, tolerance, why

- ``test_clopper_pearson_against_scipy``: the exact binomial bound by its definition,
  ``P(Binomial(n, p_u) <= k) = 0.05`` with ``scipy.stats.binom.cdf``, to 1e-9 (the beta
  quantile's accuracy); and the k = 0 closed form ``1 - 0.05^(1/n)``.
- ``test_verification_disjoint_from_design_cases``: the verification draws and the design
  cases' Monte Carlo draws of the same seed share no vehicle (every parameter vector
  differs; continuous distributions, so an equal pair would mean a shared stream), and the
  verification draws are reproducible (the same seed gives the same vehicles exactly).
- ``test_verify_counts_failures``: a small verification of the shipped launcher on two
  slices: each failed vehicle re-judged one by one on the exact engine (``evaluate`` of its
  values, the sampled verdict) fails too, and a vehicle the batched run passes passes
  exactly (tolerance: none, the verdicts themselves; these 12 vehicles lie at no limit, where
  the engines could differ by their 1e-4 dB / 1e-3 deg / 1e-5 s agreement).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import binom

from launcher_cli.analyses.margins.verify import (
    failure_probability_upper,
    verification_draws,
    verify,
)
from launcher_cli.analyses.stability.evaluation import compute_margins, design_cases, evaluate
from launcher_cli.config import load_config
from launcher_cli.model.flight_point import vehicle_dispersions
from launcher_cli.physics.pitch_loop import disperse

from ..conftest import ROOT


@pytest.mark.parametrize(("k", "n"), [(0, 100), (1, 2000), (7, 2000), (30, 300)])
def test_clopper_pearson_against_scipy(k: int, n: int) -> None:
    p = failure_probability_upper(k, n)
    assert abs(binom.cdf(k, n, p) - 0.05) < 1e-9
    if k == 0:
        assert abs(p - (1 - 0.05 ** (1 / n))) < 1e-12


def test_verification_disjoint_from_design_cases() -> None:
    loaded = load_config(ROOT / "configs" / "launcher.yaml",
                         ["analyses.margins.monte_carlo=50", "analyses.margins.seed=3",
                          "analyses.margins.vertices=false"])
    cfg = loaded.config
    st = cfg.analyses.margins
    mc = [vals for name, vals in design_cases(cfg.vehicle, st, loaded.where)
          if name.startswith("mc")]
    disp = vehicle_dispersions(cfg.vehicle, st.n_modes)
    ver = verification_draws(disp, 50, 3, cfg.vehicle.dispersion_correlations)
    names = list(disp)
    a = np.array([[d[k] for k in names] for d in mc])
    b = np.array([[d[k] for k in names] for d in ver])
    assert a.shape == b.shape == (50, len(names))
    # no verification vehicle equals any design case
    diff = np.abs(a[:, None, :] - b[None, :, :]).max(axis=2)
    assert diff.min() > 0
    again = verification_draws(disp, 50, 3, cfg.vehicle.dispersion_correlations)
    assert np.array_equal(b, np.array([[d[k] for k in names] for d in again]))


def test_verify_counts_failures() -> None:
    loaded = load_config(ROOT / "configs" / "launcher.yaml",
                         ["analyses.margins.vertices=false", "analyses.margins.times_s=[30,72]",
                          "analyses.margins.verify=12"])
    cfg = loaded.config
    st = cfg.analyses.margins
    res = compute_margins(loaded)
    ver = verify(res, cfg.vehicle, st, 12)
    assert ver.n_samples == 12
    assert ver.upper == failure_probability_upper(ver.n_failures, 12)
    disp = vehicle_dispersions(cfg.vehicle, st.n_modes)
    draws = verification_draws(disp, 12, st.verify_seed, cfg.vehicle.dispersion_correlations)
    from launcher_cli.analyses.stability.evaluation import vehicle_length

    length = vehicle_length(cfg.vehicle)
    reqs = res.requirements
    for i, vals in enumerate(draws):
        fails = False
        for fp, ap in zip(res.points, res.autopilots, strict=True):
            ev = evaluate(fp, ap, vals, length, st, st.drift, st.discrete)
            fails = fails or not all(ev.judged(disperse(fp, vals, length), st, reqs))
        assert fails == (i in ver.failed), i
