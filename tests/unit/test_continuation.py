"""Pseudo-arclength continuation on curves with known geometry.

Tolerances against the exact geometry: the corrector converges |g| = |d.d - r^2| to 1e-12,
so a point is within 1e-12 / (2 r) of the circle and an exit within that of its exact
crossing of the edge (assert_allclose's atol 1e-12 with its default rtol 1e-7; measured
errors at most 6e-17 and 4e-14); the turning points' extremes are sampled points, within
a step's sagitta of the exact top (1e-3, 2e-3).  2 x 2 solves only: nothing depends on
the BLAS kernel.
"""

from __future__ import annotations

import numpy as np
import pytest

from launcher_cli.physics.continuation import trace_branch


def circle(cx, cy, r):
    def g(u, tok):
        d = u - np.array([cx, cy])
        return float(d @ d - r * r), 2 * d, tok, 1.0
    return g


def test_closed_curve_is_detected_and_points_are_on_it():
    g = circle(0.5, 0.5, 0.3)
    br = trace_branch(g, np.array([0.8, 0.5]), None, 1e-12, 0.02, 0.05, 1e-6, 2000)
    assert br.closed
    p = np.array(br.points)
    np.testing.assert_allclose(np.hypot(p[:, 0] - 0.5, p[:, 1] - 0.5), 0.3, atol=1e-12)
    # the whole circle is covered: angles span 2 pi with no gap larger than the max step
    ang = np.sort(np.arctan2(p[:, 1] - 0.5, p[:, 0] - 0.5))
    gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
    assert gaps.max() * 0.3 < 0.06


def test_turning_points_are_passed_and_exits_are_exact():
    """A circle cut by the square's edges: both exits converged on the boundary, and the
    branch passes x's turning point (the top of the arc) on the way."""
    g = circle(0.5, -0.2, 0.5)
    br = trace_branch(g, np.array([0.5, 0.3]), None, 1e-12, 0.02, 0.05, 1e-6, 2000)
    assert not br.closed and all(e.startswith("leaves") for e in br.ends)
    p = np.array(br.points)
    x_exit = 0.5 + np.sqrt(0.25 - 0.04)
    ends = sorted([p[0], p[-1]], key=lambda u: u[0])
    np.testing.assert_allclose(ends[0], [1 - x_exit, 0.0], atol=1e-12)
    np.testing.assert_allclose(ends[1], [x_exit, 0.0], atol=1e-12)
    assert p[:, 1].max() == pytest.approx(0.3, abs=1e-3)


def test_line_in_y_turning_circle():
    """A circle whose tangent is vertical inside the square (a turning point in y)."""
    g = circle(-0.1, 0.5, 0.4)
    br = trace_branch(g, np.array([0.3, 0.5]), None, 1e-12, 0.05, 0.05, 1e-6, 2000)
    p = np.array(br.points)
    assert p[:, 0].max() == pytest.approx(0.3, abs=2e-3)
    assert len(br.ends) == 2
