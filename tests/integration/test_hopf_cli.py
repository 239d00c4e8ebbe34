"""The CLI runs (typer's CliRunner) of the tests below; the in-process tests are in
tests/unit/test_hopf.py.  The references and tolerances of both modules:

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

import pytest
from typer.testing import CliRunner

from launcher_cli.cli import app

from ..conftest import CONFIGS

runner = CliRunner()


@pytest.mark.parametrize("override, code, text", [
    ("vehicle.upper_module.tanks.0.fill_fraction=1.2", 2, "fill_fraction"),
    ("vehicle.upper_module.tanks.1.bottom_station_m=9.0", 2, "outside the upper module"),
    ("analyses.hopf.path.1.eps=[1.1, 0.0]", 2, "must stay in the square"),
    ("vehicle.autopilot.upper_module=null", 2, "autopilot.upper_module"),
])
def test_bad_input_exit_2(tmp_path, override, code, text):
    r = runner.invoke(app, ["hopf", str(CONFIGS / "avum.yaml"), "--out", str(tmp_path),
                            "--set", override])
    assert r.exit_code == code, r.output
    assert text in r.output
    assert not (tmp_path / "hopf-locus.h5").exists()


def test_no_equilibrium_exits_1(tmp_path):
    """Zero attitude gain with a disturbance moment: no equilibrium exists."""
    r = runner.invoke(app, ["hopf", str(CONFIGS / "avum.yaml"), "--out", str(tmp_path),
                            "--set", "vehicle.autopilot.upper_module.attitude_gain_N_m_per_rad=0",
                            "--set", "vehicle.autopilot.upper_module.disturbance_moment_N_m=5"])
    assert r.exit_code == 1, r.output
    assert "equilibrium" in r.output and "eps =" in r.output
    assert not (tmp_path / "hopf-locus.h5").exists()


def test_launcher_without_tanks_names_the_key(tmp_path):
    r = runner.invoke(app, ["hopf", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
                            "--set", "vehicle.upper_module.tanks=[]"])
    assert r.exit_code == 2 and "vehicle.upper_module.tanks" in r.output
