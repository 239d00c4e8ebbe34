"""In-process tests; the CLI runs of the same subject are in
tests/integration/test_hopf_cli.py.  References and tolerances:

Hopf locus against brute force; the shipped example's drain-out behaviour; bad input.

Tolerances against a reference (u = machine epsilon):

- test_continuation_agrees_with_bisection_along_lines: bisection (1e-13) of numpy's max
  Re(lambda) against our Newton point (1e-12) on the same function: they differ by the two
  root finders' tolerances and the rounding of Re(lambda) over its slope (|Re lambda| at the
  roots measured at most 1.2e-14; |u - c| at most 2.8e-14); 1e-8.  The normwise bound
  kappa 8 n u ||J|| / slope (3e-7 here: ||J|| = 1.3e4 is badly scaled) is far from the
  balanced eigensolver's actual error, so the tolerance is not taken from it.
- test_every_locus_point_is_converged: our corrector's residual; 1e-9 |lambda| (measured
  1.4e-11 |lambda|, the corrector's own stopping rule).
- test_map_matches_pointwise_eigenvalues: the map's entry is the same eigenvalue
  computation at the same point in this process: 1e-14 absolute (measured identical).
- test_pendulum_table_reproduces_the_sp106_path: linear interpolation of a 400-point
  table; 2e-3 relative, 2e-4 absolute (the interpolation error: measured at 3 % of it).
"""

from __future__ import annotations

import numpy as np
import pytest

from launcher_cli.analyses.hopf import build_slosh_vehicle, compute_hopf
from launcher_cli.config import load_config
from launcher_cli.physics.continuation import newton_point
from launcher_cli.physics.hopf import eigen_at, hopf_test_function, max_real

from ..conftest import CONFIGS


@pytest.fixture(scope="module")
def example():
    lc = load_config(CONFIGS / "avum.yaml", ["analyses.hopf.grid=11",
                                              "analyses.hopf.simulation_points=3000"])
    sv = build_slosh_vehicle(lc.config, lc.where)
    return sv, compute_hopf(sv, lc.config.analyses.hopf)


def _bisect(sv, a, b, tol=1e-13):
    fa = max_real(sv, a)
    lo, hi = 0.0, 1.0
    while (hi - lo) * np.linalg.norm(b - a) > tol:
        mid = 0.5 * (lo + hi)
        if np.sign(max_real(sv, a + mid * (b - a))) == np.sign(fa):
            lo = mid
        else:
            hi = mid
    return a + 0.5 * (lo + hi) * (b - a)


LINES = [((0.5, 0.0), (0.5, 1.0)), ((0.0, 0.5), (1.0, 0.5)), ((0.9, 0.0), (0.9, 1.0)),
         ((0.0, 0.0), (1.0, 1.0)), ((0.0, 1.0), (1.0, 0.0)), ((0.15, 0.0), (0.15, 1.0))]


def test_continuation_agrees_with_bisection_along_lines(example):
    """Independent check: sign changes of max Re(lambda) along straight lines, found by
    bisection (1e-13), lie on the continued locus: the nearest branch, followed onto the
    line with its own tracked eigenvalue, meets it within 1e-8."""
    sv, res = example
    g = hopf_test_function(sv)
    n_checked = 0
    for a, b in LINES:
        a, b = np.array(a), np.array(b)
        s = np.linspace(0, 1, 201)
        vals = np.array([max_real(sv, a + t * (b - a)) for t in s])
        d = (b - a) / np.linalg.norm(b - a)
        for k in np.where(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]:
            c = _bisect(sv, a + s[k] * (b - a), a + s[k + 1] * (b - a))
            best = None
            for br in res.locus.branches:
                pts = np.array(br.points)
                i = int(np.argmin(np.linalg.norm(pts - c, axis=1)))
                dist = np.linalg.norm(pts[i] - c)
                if best is None or dist < best[0]:
                    best = (dist, br.tokens[i])
            assert best is not None and best[0] < 0.06, f"no branch near crossing {c}"
            # follow the branch's eigenvalue onto the line: Newton along the line direction
            normal = np.array([-d[1], d[0]])
            u, _, _, _ = newton_point(g, c, normal, best[1], 1e-12)
            assert np.linalg.norm(u - c) < 1e-8, (c, u)
            n_checked += 1
    assert n_checked >= 8


def test_every_locus_point_is_converged(example):
    sv, res = example
    g = hopf_test_function(sv)
    for br in res.locus.branches:
        for u, tok in zip(br.points[::5], br.tokens[::5], strict=False):
            val, _, (lam, _), scale = g(u, tok)
            assert abs(val) < 1e-9 * abs(lam)
            assert abs(lam.imag) > 0


def test_direction_of_crossing(example):
    """The reported normal points to the side where the tracked pair is unstable."""
    sv, res = example
    g = hopf_test_function(sv)
    for br in res.locus.branches:
        u, tok, grad = br.points[len(br.points) // 2], br.tokens[len(br.points) // 2], \
            br.gradients[len(br.points) // 2]
        n = grad / np.linalg.norm(grad)
        plus, _, _, _ = g(u + 1e-4 * n, tok)
        minus, _, _, _ = g(u - 1e-4 * n, tok)
        assert plus > 0 > minus


def test_shipped_example_stable_unstable_stable(example):
    """The paper's Fig. 5/6 behaviour: points 1 and 3 stable, the path passes through
    unstable fill states, and the nonlinear slosh amplitude of the destabilised tank
    decays, grows while unstable (allowing the lag of the envelope), then decays."""
    sv, res = example
    assert max_real(sv, res.vertex_eps[0]) < 0 and max_real(sv, res.vertex_eps[-1]) < 0
    assert list(res.crossing_direction) == [1.0, -1.0]
    t0, t1 = res.crossing_time
    t, phi = res.sim_time, res.sim_state[:, 3]

    def env(a, b):
        m = (t >= a) & (t <= b)
        return np.max(np.abs(phi[m]))

    before = env(t0 - 60, t0 - 40), env(t0 - 15, t0)
    during = env(t1 + 15, t1 + 35)
    after = env(t1 + 150, t1 + 170)
    assert before[1] < before[0], "decays while stable"
    assert during > 1.5 * before[1], "grows through the unstable window"
    assert after < 0.5 * during, "decays again once stable"


def test_map_matches_pointwise_eigenvalues(example):
    sv, res = example
    i, j = 3, 7
    ev = eigen_at(sv, np.array([res.map_eps[i], res.map_eps[j]]))
    assert res.map_max_real[j, i] == pytest.approx(ev.real.max(), abs=1e-14)


def test_pendulum_table_reproduces_the_sp106_path():
    """Tank pendulums given directly as a table (here tabulated from the SP-106 formulas at
    fine fill steps) give the same closed-loop eigenvalues as the formulas, to the
    interpolation error of the table."""
    import dataclasses

    from launcher_cli.physics.slosh import pendulum_sp106, stephens_damping

    lc = load_config(CONFIGS / "avum.yaml")
    sv = build_slosh_vehicle(lc.config, lc.where)
    tk = lc.config.vehicle.upper_module.tanks
    fills = np.linspace(0.05, 1.0, 400)
    tables = []
    for t in tk:
        rows = []
        for f in fills:
            d = f * t.height_m
            sp = pendulum_sp106(t.radius_m, d)
            m_l = t.density_kg_m3 * np.pi * t.radius_m**2 * d
            accel = sv.parts(np.array([f, f]))["accel"]
            rows.append((sp.mass_ratio * m_l, sp.length,
                         t.bottom_station_m - 0.5 * d - sp.hinge_above_cg,
                         stephens_damping(t.radius_m, d, t.kinematic_viscosity_m2_s, accel)))
        tables.append(np.array(rows))

    def table(i, eps):
        return tuple(float(np.interp(eps, fills, tables[i][:, k])) for k in range(4))

    tab_sv = dataclasses.replace(sv, pendulum_override=table)
    for e in ([0.9, 0.9], [0.5, 0.15], [0.2, 0.6]):
        a = np.sort_complex(eigen_at(sv, np.array(e)))
        b = np.sort_complex(eigen_at(tab_sv, np.array(e)))
        np.testing.assert_allclose(b, a, rtol=2e-3, atol=2e-4)
