"""First 10 free-free modes of a uniform 2,000-element beam: lvdyn versus dense eigh.

Both solve the same K, M.  The project's solver: shift-invert Lanczos on the sparse
factorisation plus a Rayleigh-Ritz step on element curvatures.  The alternative: dense
``scipy.linalg.eigh(K, M, subset_by_index=[0, 11])``.  Errors against the analytic
frequencies (roots of cos(bL) cosh(bL) = 1, Blevins 1979).  Target: >= 200x faster with
every frequency within 1e-7 (relative) of the analytic value.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from _common import best_time, write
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
                               energy=lambda v: strain_energy_matrix(seg, mesh, v)).omega

    kd, md = k.toarray(), m.toarray()

    def dense():
        w = sla.eigh(kd, md, subset_by_index=[0, NM + 1], eigvals_only=True)
        return np.sqrt(np.abs(w[2:]))

    t_ours, w_ours = best_time(ours, 7)
    t_dense, w_dense = best_time(dense, 2)
    err_ours = np.abs(w_ours / exact - 1)
    err_dense = np.abs(w_dense / exact - 1)
    write("modes", {
        "problem": f"uniform free-free beam, {NE} Hermite elements, first {NM} modes",
        "time_ours_s": t_ours, "time_dense_s": t_dense, "ratio": t_dense / t_ours,
        "target": 200.0, "target_accuracy": 1e-7,
        "agreement": float(np.max(np.abs(w_ours / w_dense - 1))),
        "max_rel_error_ours": float(err_ours.max()),
        "max_rel_error_dense": float(err_dense.max()),
        "rel_error_ours": err_ours.tolist(), "rel_error_dense": err_dense.tolist(),
        "met": bool(t_dense / t_ours >= 200.0 and err_ours.max() < 1e-7),
    })


if __name__ == "__main__":
    main()
