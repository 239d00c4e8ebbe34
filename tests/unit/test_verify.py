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
- ``test_open_plants_equal_per_vehicle``: the vectorised assembly (``open_plants``) against
  the per-vehicle one (``open_plant(disperse(...))``, the second method) on eight drawn
  vehicles plus one with every scalar dispersion at +-10 % (slosh_mass moving liquid out of
  the body included), at two slices, whole and with the bending modes removed: A, B, C to
  1e-12 of each matrix's largest entry (the same operations on arrays: only the
  summation order of the batched matrix products may differ, ~1e-16 x the entries times
  the mass-matrix condition), the actuator delay, mu_alpha and every mode frequency
  exactly (elementwise scalar operations, bit for bit).
- ``test_vectorised_verify_equals_per_vehicle``: the verification of 12 vehicles on the
  vectorised path against the per-vehicle path (``verify(per_vehicle=True)``, the
  previous implementation): the same failed vehicles, first missed requirement (its text,
  values to 4 significant figures) and slice, with and without judging the failed
  vehicles at later slices (tolerance: none, the verdicts; the plants agree to 1e-12 and
  the sampled engine's real-arithmetic peak search to 1e-12 dB, far inside the 4 figures
  the text prints and no margin of these vehicles lies that close to its limit).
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


@pytest.fixture(scope="module")
def two_slices() -> tuple:
    """The shipped launcher's nominal margins at 30 and 72 s (no vertex cases)."""
    loaded = load_config(ROOT / "configs" / "launcher.yaml",
                         ["analyses.margins.vertices=false", "analyses.margins.times_s=[30,72]",
                          "analyses.margins.verify=12"])
    return loaded, compute_margins(loaded)


def test_open_plants_equal_per_vehicle(two_slices: tuple) -> None:
    from dataclasses import replace

    from launcher_cli.analyses.stability.evaluation import mode_frequencies, vehicle_length
    from launcher_cli.physics.pitch_loop import dispersion_arrays, open_plant, open_plants

    loaded, res = two_slices
    cfg = loaded.config
    st = cfg.analyses.margins
    disp = vehicle_dispersions(cfg.vehicle, st.n_modes)
    cases = verification_draws(disp, 8, 5, cfg.vehicle.dispersion_correlations)
    scalar = ["mass", "pitch_inertia", "cg", "centre_of_pressure", "normal_force_slope",
              "axial_force", "control_effectiveness", "actuator_bandwidth", "slosh_mass",
              "slosh_frequency", "slosh_damping", "bending_frequency", "structural_damping",
              "sensor_slope", "effector_displacement"]
    cases.append({k: 0.1 * (-1) ** i for i, k in enumerate(scalar)})
    length = vehicle_length(cfg.vehicle)
    d = dispersion_arrays(cases)
    for fp in res.points:
        assert fp.modes and fp.pendulums
        for with_modes in (True, False):
            ps = open_plants(fp, d, len(cases), length, st.drift, with_modes)
            for i, vals in enumerate(cases):
                fpd = disperse(fp, vals, length)
                if not with_modes:
                    fpd = replace(fpd, modes=())
                p = open_plant(fpd, st.drift)
                for ref, got in ((p.A, ps.A[i]), (p.B, ps.B[i]), (p.C, ps.C[i])):
                    assert ref.shape == got.shape
                    assert np.abs(ref - got).max() <= 1e-12 * np.abs(ref).max()
                assert ps.delay[i] == p.delay
                assert ps.mu_alpha[i] == fpd.mu_alpha
                freqs = mode_frequencies(fpd)
                assert {k for k, w in ps.mode_omega.items() if np.isfinite(w[i])} == set(freqs)
                for k, w in freqs.items():
                    assert ps.mode_omega[k][i] == w


def test_vectorised_verify_equals_per_vehicle(two_slices: tuple) -> None:
    loaded, res = two_slices
    cfg = loaded.config
    st = cfg.analyses.margins
    for judge_failed in (False, True):
        fast = verify(res, cfg.vehicle, st, 12, judge_failed=judge_failed)
        slow = verify(res, cfg.vehicle, st, 12, per_vehicle=True, judge_failed=judge_failed)
        assert fast.failed == slow.failed
        assert fast.failed_requirement == slow.failed_requirement
        assert np.array_equal(fast.failed_time, slow.failed_time)
        assert fast.n_fallback == slow.n_fallback


def test_verify_counts_failures(two_slices: tuple) -> None:
    loaded, res = two_slices
    cfg = loaded.config
    st = cfg.analyses.margins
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
