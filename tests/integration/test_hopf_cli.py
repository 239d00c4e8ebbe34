"""``lvdyn hopf`` through the CLI (typer's CliRunner): bad input, no equilibrium, a launcher
without tanks; the locus against brute force in-process is tests/unit/test_hopf.py.

References and tolerances:

- the bad-input and exit-code tests: the contract of docs/errors.md (exit 2, one line naming
  the key or ``--set``, nothing written; exit 1 naming what failed); exact (exit codes and
  messages).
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
