"""The whole fin phase: the default slices of ``margins`` and their refinement (issue 22,
item 3: a design cannot pass by being tuned at a few instants).

Test: reference, tolerance, why

- test_phase_times_cover_the_phase: the grid's definition written out here (the start by
  linear interpolation of the speed samples, equal steps at most ``spacing``); 1e-12 s, the
  rounding of ``linspace`` on times of order 100 s.
- test_default_slices_cover_the_fin_phase_and_refine_where_a_verdict_changes: the ascent
  flown here (``model.ascent.fly``) gives the start (first time at the start speed) and the
  end (stage-1 burn-out; the start speed to 1e-3 m/s, the linear interpolation of speeds
  sampled 0.25 s apart); the rule "halve an interval whose ends differ in which
  requirements fail" checked on the returned pass matrix; exact (times are compared to
  1e-9 s, the same floats pass through the same arithmetic).
"""

from __future__ import annotations

import numpy as np

from launcher_cli.analyses.stability.evaluation import compute_margins
from launcher_cli.config import load_config
from launcher_cli.model.conditions import phase_times
from launcher_cli.model.mass import stage_times

from ..conftest import CONFIGS


def test_phase_times_cover_the_phase():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    speed = np.array([0.0, 10.0, 25.0, 40.0, 60.0])
    grid = phase_times(t, speed, t_end=13.0, spacing=4.0, start_speed=30.0)
    t0 = 2.0 + (30.0 - 25.0) / (40.0 - 25.0)
    assert abs(grid[0] - t0) < 1e-12 and abs(grid[-1] - 13.0) < 1e-12
    steps = np.diff(grid)
    assert np.all(steps <= 4.0 + 1e-12) and np.ptp(steps) < 1e-12
    assert len(grid) == int(np.ceil((13.0 - t0) / 4.0)) + 1
    # never reaching the start speed: no slice; starting at the end: one
    assert phase_times(t, speed, 13.0, 4.0, 100.0).size == 0
    assert list(phase_times(t, speed, 0.0, 4.0, 0.0)) == [0.0]


def test_default_slices_cover_the_fin_phase_and_refine_where_a_verdict_changes():
    spacing = 15.0
    loaded = load_config(CONFIGS / "launcher.yaml", [
        "analyses.margins.times_s=null", "analyses.margins.vertices=false",
        "analyses.margins.n_modes=2", f"analyses.margins.slice_spacing_s={spacing}",
        "analyses.margins.refine_levels=1", "analyses.margins.refine_fraction=0.0"])
    res = compute_margins(loaded)
    times = np.asarray(res.times)
    burnout = stage_times(loaded.config.vehicle)[0].burnout
    st = loaded.config.analyses.margins
    # the first slice is where the vehicle reaches the start speed; the last one just
    # before burn-out, still on the fins
    # (the start is interpolated linearly between speeds sampled 0.25 s apart: its error
    # is h^2/8 |V''| < 1e-3 m/s for |V''| < 0.1 m/s^3 at lift-off)
    assert abs(res.points[0].velocity - st.start_speed_m_s) < 1e-3
    assert burnout - 0.01 < times[-1] < burnout
    assert np.all(np.diff(times) <= spacing + 1e-9)
    # the first-level grid: equal steps from the first to the last slice
    n = int(np.ceil((times[-1] - times[0]) / spacing - 1e-9))
    grid = np.linspace(times[0], times[-1], n + 1)
    on_grid = [int(np.argmin(np.abs(times - g))) for g in grid]
    assert np.allclose(times[on_grid], grid, atol=1e-9)
    verdict = np.all(res.passed, axis=1)               # (slices, requirements)
    changed = 0
    for a, b in zip(on_grid[:-1], on_grid[1:], strict=True):
        mid = 0.5 * (times[a] + times[b])
        has_mid = bool(np.any(np.abs(times - mid) < 1e-9))
        differs = not np.array_equal(verdict[a], verdict[b])
        assert has_mid == differs, (times[a], times[b])
        changed += differs
    assert changed, "the shipped launcher's verdict changes somewhere in its fin phase"


def test_a_plot_time_is_a_slice_of_its_own():
    """Issue 25 class 10: ``plot_times_s: [33.3]`` plots t = 33.3 s (the slice is added), not
    the nearest slice; exact times."""
    loaded = load_config(CONFIGS / "launcher.yaml", [
        "analyses.margins.times_s=[30.0, 51.0]", "analyses.margins.vertices=false",
        "analyses.margins.n_modes=1", "analyses.margins.plot_times_s=[33.3]"])
    res = compute_margins(loaded)
    assert list(res.times) == [30.0, 33.3, 51.0]
    assert [res.times[k] for k in res.plot_slices] == [33.3]
