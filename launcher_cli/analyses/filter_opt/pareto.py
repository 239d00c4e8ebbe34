"""The Pareto front of filter-opt's competing objectives by NSGA-II (pymoo, issue 23 item 3).

Objectives (each minimised; names of ``analyses.filter_opt.pareto.objectives``):

- ``rigid_phase_margin``: minus the worst rigid-body phase margin over the design cases
  [deg] (a case without one counts as 0 deg);
- ``bending_attenuation``: the worst bending-mode peak |L| over the design cases [dB];
- ``filter_lag``: the worst phase lag of either filter at the design cases' rigid
  crossovers [deg] (C2's quantity).

Each is evaluated by the optimiser's own batched inner evaluation (``filter_opt.score``: the
continuous loop with the half-sample delay, the design cases of ``analyses.filter_opt``),
not by the sampled verdict; the front is a map of the trade, its points are judged by
``lvdyn margins`` like any design.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["OBJECTIVES", "ParetoFront", "nsga2_front", "non_dominated"]

F = NDArray[np.float64]

#: objective name -> (units, description)
OBJECTIVES = {"rigid_phase_margin": ("degree", "minus the worst rigid-body phase margin"),
              "bending_attenuation": ("dB", "worst bending-mode peak |L|"),
              "filter_lag": ("degree", "worst filter phase lag at the rigid crossovers")}


@dataclass
class ParetoFront:
    x: F              # (n_front, n_var) in the problem's own variables
    f: F              # (n_front, n_obj) the minimised objectives
    names: list[str]
    n_evaluations: int


def nsga2_front(fun: Callable[[F], F], lower: F, upper: F, n_obj: int, pop_size: int,
                n_gen: int, seed: int, names: list[str] | None = None) -> ParetoFront:
    """The non-dominated set NSGA-II (pymoo) finds for ``fun`` (x -> n_obj objectives, all
    minimised) over the box ``[lower, upper]``; seeded, so repeatable."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    count = [0]

    class _P(Problem):
        def __init__(self) -> None:
            super().__init__(n_var=len(lower), n_obj=n_obj, xl=np.asarray(lower, float),
                             xu=np.asarray(upper, float))

        def _evaluate(self, x, out, *args, **kwargs):  # noqa: ANN001
            count[0] += len(x)
            out["F"] = np.array([fun(np.asarray(xi, dtype=float)) for xi in x])

    with warnings.catch_warnings():
        # pymoo 0.6.1 calls numpy aliases numpy 2 deprecates (np.row_stack)
        warnings.simplefilter("ignore", DeprecationWarning)
        res = minimize(_P(), NSGA2(pop_size=pop_size), ("n_gen", n_gen), seed=seed,
                       verbose=False)
    x = np.atleast_2d(np.asarray(res.X, dtype=float))
    f = np.atleast_2d(np.asarray(res.F, dtype=float))
    keep = non_dominated(f)
    return ParetoFront(x[keep], f[keep], names or [f"f{i}" for i in range(n_obj)], count[0])


def non_dominated(f: F) -> NDArray[np.bool_]:
    """Which rows of ``f`` (minimised objectives) no other row dominates (<= in every
    objective, < in one)."""
    f = np.asarray(f, dtype=float)
    le = np.all(f[:, None, :] <= f[None, :, :], axis=2)
    lt = np.any(f[:, None, :] < f[None, :, :], axis=2)
    dom = le & lt                       # dom[i, j]: i dominates j
    return ~dom.any(axis=0)
