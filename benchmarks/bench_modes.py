"""First 10 free-free modes of a uniform 2,000-element beam: lvdyn versus dense eigh.

Both solve the same K, M.  The project's solver (``free_free_modes``): block shift-invert
subspace iteration on the banded matrices (compiled banded Cholesky and solves), started
from the uniform free-free beam's modes, then a Rayleigh-Ritz step on element curvatures.
The alternative: dense ``scipy.linalg.eigh(K, M, subset_by_index=[0, 11])``.  Errors
against the analytic frequencies (roots of cos(bL) cosh(bL) = 1, Blevins 1979).  Target:
>= 200x faster with every frequency within 1e-7 (relative) of the analytic value.

Each side is timed under the machine's default BLAS threads and under one thread and taken
at its best (``ratio``; both in ``per_threads``, the BLAS in ``environment``): the dense
solver is bound by the BLAS (its tridiagonal reduction), so the ratio depends on how the
machine's BLAS is built and threaded, and is recorded with it.

The start block is this benchmark's answer in the continuum (a uniform beam), which the
iteration reaches in few steps; ``nonuniform`` times ours on a stepped beam with point masses
of the same size (2,000 elements; the tests' transfer-matrix beam), where the start is only
a smooth basis with free ends: the dense solver's cost does not depend on the values, so
``ratio_nonuniform`` divides the same dense time.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from _common import best_time_threads, write
from scipy.optimize import brentq

from launcher_cli.physics.beam import (
    PointMasses,
    Segments,
    assemble,
    free_free_modes,
    make_mesh,
    strain_energy_matrix,
)

L, EI, M_L, NE, NM = 10.0, 2e7, 100.0, 2000, 10


def _stepped() -> tuple[Segments, PointMasses]:
    """tests/unit/test_beam.py's STEPPED beam: three segments, three point masses."""
    edges = np.array([0.0, 3.0, 7.0, 10.0])
    m, e = np.array([100.0, 60.0, 150.0]), np.array([2e7, 5e6, 3e7])
    pts = np.array([(2.0, 50.0, 3.0), (7.5, 80.0, 0.0), (10.0, 40.0, 1.0)])
    return (Segments(edges[:-1], edges[1:], m, m, e, e),
            PointMasses(pts[:, 0], pts[:, 1], pts[:, 2]))


def main() -> None:
    a = np.array
    seg = Segments(a([0.0]), a([L]), a([M_L]), a([M_L]), a([EI]), a([EI]))
    mesh = make_mesh(seg, L / NE)
    k, m = assemble(seg, mesh, PointMasses())
    f = lambda b: np.cos(b) * np.cosh(b) - 1.0  # noqa: E731
    roots = [brentq(f, (n + 0.5) * np.pi - 0.3, (n + 0.5) * np.pi + 0.3, xtol=1e-14)
             for n in range(1, NM + 1)]
    exact = np.array(roots) ** 2 * np.sqrt(EI / (M_L * L**4))

    def ours():
        return free_free_modes(k, m, mesh.nodes, NM,
                               energy=lambda v: strain_energy_matrix(seg, mesh, v))

    kd, md = k.toarray(), m.toarray()

    def dense():
        w = sla.eigh(kd, md, subset_by_index=[0, NM + 1], eigvals_only=True)
        return np.sqrt(np.abs(w[2:]))

    ss, sp = _stepped()
    mesh_s = make_mesh(ss, L / NE, sp.x)
    k_s, m_s = assemble(ss, mesh_s, sp)

    def ours_stepped():
        return free_free_modes(k_s, m_s, mesh_s.nodes, NM,
                               energy=lambda v: strain_energy_matrix(ss, mesh_s, v))

    ours()                                     # warm-up (compiled kernels loaded)
    tim_ours, modes = best_time_threads(ours, 7)
    tim_dense, w_dense = best_time_threads(dense, 2)
    tim_step, modes_s = best_time_threads(ours_stepped, 5)
    w_ours = modes.omega
    t_ours, t_dense = tim_ours["best_s"], tim_dense["best_s"]
    err_ours = np.abs(w_ours / exact - 1)
    err_dense = np.abs(w_dense / exact - 1)
    write("modes", {
        "problem": f"uniform free-free beam, {NE} Hermite elements, first {NM} modes",
        "time_ours_s": t_ours, "time_dense_s": t_dense, "ratio": t_dense / t_ours,
        "threads_ours": tim_ours["best_threads"], "threads_dense": tim_dense["best_threads"],
        "per_threads": {lab: {"time_ours_s": tim_ours["seconds"][lab],
                              "time_dense_s": tim_dense["seconds"][lab],
                              "ratio": tim_dense["seconds"][lab] / tim_ours["seconds"][lab]}
                        for lab in tim_ours["seconds"]},
        "iterations_ours": modes.iterations,
        "target": 200.0, "target_accuracy": 1e-7,
        "agreement": float(np.max(np.abs(w_ours / w_dense - 1))),
        "max_rel_error_ours": float(err_ours.max()),
        "max_rel_error_dense": float(err_dense.max()),
        "rel_error_ours": err_ours.tolist(), "rel_error_dense": err_dense.tolist(),
        "nonuniform": {"problem": f"stepped beam, 3 segments, 3 point masses, "
                                  f"{len(mesh_s.nodes) - 1} elements, first {NM} modes",
                       "time_ours_s": tim_step["best_s"],
                       "threads_ours": tim_step["best_threads"],
                       "iterations_ours": modes_s.iterations,
                       "ratio_nonuniform": t_dense / tim_step["best_s"]},
        "met": bool(t_dense / t_ours >= 200.0 and err_ours.max() < 1e-7),
    })


if __name__ == "__main__":
    main()
