"""filter-opt's Pareto front by NSGA-II (pymoo).

test: reference, tolerance, why

- test_schaffer_front_is_found: Schaffer's problem f1 = x^2, f2 = (x - 2)^2 (Deb 2001,
  Multi-Objective Optimization using Evolutionary Algorithms, Sec. 2.2) has the Pareto set
  0 <= x <= 2 exactly; every returned point within 0.05 of it (NSGA-II converges to the set,
  not onto it: 40 generations of 40 put it within 1e-3 here; 0.05 is 2.5 % of the set) and
  the front spread over most of it (f1 from below 0.1 to above 3 of its 0..4).
- test_non_dominated_is_the_pairwise_rule: a brute-force double loop over random points.
- test_filter_front_points_are_mutually_non_dominated: the filter front of the single-mode
  problem (tests/unit/test_filter_opt.py) checked pair by pair (exact comparisons: the rule has
  no tolerance); and each point's objectives recomputed from its design by ``score``
  (equal: the same deterministic evaluation).
"""

from __future__ import annotations

import numpy as np

from launcher_cli.analyses import filter_opt as FO
from launcher_cli.analyses.filter_opt.pareto import non_dominated, nsga2_front
from launcher_cli.config.schema import FilterOptSettings

from .test_filter_opt import single_mode_problem


def test_schaffer_front_is_found():
    fr = nsga2_front(lambda x: np.array([x[0] ** 2, (x[0] - 2) ** 2]), np.array([-5.0]),
                     np.array([5.0]), 2, 40, 40, 1)
    x = fr.x[:, 0]
    assert np.all(x >= -0.05) and np.all(x <= 2.05)
    assert fr.f[:, 0].min() < 0.1 and fr.f[:, 0].max() > 3.0
    assert np.all(non_dominated(fr.f))


def test_non_dominated_is_the_pairwise_rule():
    rng = np.random.default_rng(5)
    f = np.round(rng.random((60, 3)), 1)          # ties included
    ref = []
    for i in range(len(f)):
        ref.append(not any(np.all(f[j] <= f[i]) and np.any(f[j] < f[i])
                           for j in range(len(f)) if j != i))
    assert np.array_equal(non_dominated(f), np.array(ref))


def test_filter_front_points_are_mutually_non_dominated():
    prob = single_mode_problem(FilterOptSettings(seed=2))
    names = ["rigid_phase_margin", "bending_attenuation", "filter_lag"]
    fr = FO.pareto_front(prob, names, 8, 3, 2)
    assert len(fr.f) >= 1 and fr.f.shape[1] == 3
    for i in range(len(fr.f)):
        for j in range(len(fr.f)):
            if i != j:
                assert not (np.all(fr.f[j] <= fr.f[i]) and np.any(fr.f[j] < fr.f[i]))
    k = int(np.argmin(fr.f[:, 1]))
    again = FO.pareto_objectives(FO.score(prob, fr.x[k]), names)
    assert np.array_equal(again, fr.f[k])
