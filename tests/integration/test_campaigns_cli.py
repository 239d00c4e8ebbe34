"""Monte Carlo campaigns through the CLI (typer's CliRunner): the config checks, a failing
sample, a trajectory campaign, resume, the scheduler; the sampler, statistics, serial vs
Dask and resume in-process are tests/unit/test_campaigns.py.

References and tolerances:

- the bad-input and exit-code tests: the contract of docs/errors.md (exit 2, one line naming
  the key or ``--set``, nothing written; exit 1 naming what failed); exact (exit codes and
  messages).
- test_a_failing_sample_is_recorded_and_the_campaign_exits_1: the sample patched to raise
  is the one recorded failed (its index and message), every other sample ok; exact.
- test_trajectory_campaign_through_the_cli: the parameter names and statuses exactly; the two
  samples' perigees differ by more than 1 km (the dispersions act) and the maximum dynamic
  pressure lies in this vehicle class's 20-100 kPa; the statistics' shape.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from launcher_cli.analyses.margins import campaign as MC
from launcher_cli.cli import app
from launcher_cli.physics import statistics as S

from ..conftest import CONFIGS
from ..unit.test_campaigns import CHEAP, margins_plan

runner = CliRunner()
# a given pitch rate (no apogee shooting) and loose tolerances: an ascent in ~2 s
ASCENT = ["mission.guidance.upper_pitch_rate_deg_s=-0.18", "analyses.trajectory.rtol=1e-6",
          "analyses.trajectory.output_interval_s=2.0",
          "mission.dispersions={thrust: {kind: normal, sigma_fraction: 0.01}, isp: "
          "{kind: truncated_normal, sigma_fraction: 0.005, truncation_sigmas: 3.0}}"]


def test_a_non_positive_definite_correlation_is_a_config_error(tmp_path):
    r = runner.invoke(app, ["validate", str(CONFIGS / "launcher.yaml"), "--set",
                            "vehicle.dispersion_correlations=[{a: mass, b: normal_force_slope, "
                            "rho: 0.9}, {a: normal_force_slope, b: control_effectiveness, rho: "
                            "0.9}, {a: mass, b: control_effectiveness, rho: -0.9}]"])
    assert r.exit_code == 2
    assert "not positive definite" in r.output
    r = runner.invoke(app, ["validate", str(CONFIGS / "launcher.yaml"), "--set",
                            "vehicle.dispersion_correlations=[{a: mass, b: wind, rho: 0.5}]"])
    assert r.exit_code == 2 and "'wind' is not a dispersion" in r.output


def test_a_failing_sample_is_recorded_and_the_campaign_exits_1(tmp_path, monkeypatch):
    _, plan = margins_plan(5)
    bad = plan.values(2)
    real = MC._campaign_sample

    def flaky(ctx, vals):
        if vals == bad:
            raise np.linalg.LinAlgError("singular matrix in sample two")
        return real(ctx, vals)

    monkeypatch.setattr(MC, "_campaign_sample", flaky)
    args = ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path), "--seed", "3",
            "--monte-carlo", "5", "--workers", "1", "--no-plots"]
    for s in CHEAP:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 1, r.output
    assert "sample 2: LinAlgError: singular matrix in sample two" in r.output
    assert "1 of 5 samples failed" in r.output
    assert "P(stable) = " in r.output and "worst sample" in r.output
    with h5py.File(tmp_path / "margins_campaign.h5", "r") as f:
        assert f.attrs["complete"] == 1
        assert list(f["/campaign/status"][()]) == [1, 1, 2, 1, 1]
        assert "singular matrix" in f["/campaign/error"][2].decode()
        assert np.isnan(f["/campaign/results/phase_margin"][2]).all()
        # a computed sample has its margins (the aero GM exists for every sample here; a
        # dispersed crossover inside a mode band leaves the rigid PM undefined, as margins says)
        assert np.isnan(f["/campaign/results/aero_gain_margin"][2]).all()
        assert np.isfinite(f["/campaign/results/aero_gain_margin"][3]).all()
        assert f["/campaign/statistics/n_ok"][()] == 4
        p = f["/campaign/statistics/probability"][()]
        assert np.all((p >= 0) & (p <= 1))


# ----------------------------------------------------------------------------- analyses

def test_trajectory_campaign_through_the_cli(tmp_path):
    # the mission's dispersions only (the parameter names checked below); that the
    # vehicle's keys act on the ascent is tested above, and the shipped vehicle's
    # dispersions fly (docs/campaigns.md: 8 of 8 samples reach orbit)
    args = ["trajectory", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
            "--monte-carlo", "2", "--workers", "1", "--quiet", "--set", "vehicle.dispersions={}"]
    for s in ASCENT:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 0, r.output
    with h5py.File(tmp_path / "trajectory_campaign.h5", "r") as f:
        names = [x.decode() for x in f["/campaign/parameter_names"][()]]
        assert names == ["thrust", "isp"]
        per = f["/campaign/results/perigee_altitude"][()]
        q = f["/campaign/results/max_dynamic_pressure"][()]
        assert np.all(f["/campaign/status"][()] == 1)
        assert abs(per[0] - per[1]) > 1e3 and np.all((q > 2e4) & (q < 1e5))
        assert f["/campaign/statistics/percentiles"].shape == (9, len(S.PERCENTILES))
    assert sorted(p.name for p in tmp_path.glob("*.png"))[0].startswith("trajectory_campaign")


def test_resume_without_a_partial_campaign_is_bad_input(tmp_path):
    args = ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
            "--monte-carlo", "2", "--workers", "1", "--resume"]
    for s in CHEAP:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "no partial campaign to resume" in r.output


def test_wind_dispersion_without_a_wind_profile_is_bad_input(tmp_path):
    r = runner.invoke(app, ["trajectory", str(CONFIGS / "launcher.yaml"), "--out",
                            str(tmp_path), "--monte-carlo", "2", "--set",
                            "mission.dispersions={wind: {kind: normal, sigma_fraction: 0.2}}"])
    assert r.exit_code == 2 and "no wind profile" in r.output
    assert not list(tmp_path.glob("*.h5"))


def test_a_bad_scheduler_address_is_bad_input_and_writes_nothing(tmp_path):
    """A malformed --scheduler is exit 2 naming the flag, before any partial file exists
    (a partial file would block the next run)."""
    args = ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path / "o"),
            "--monte-carlo", "2", "--scheduler", "notaurl", "--no-plots"]
    for s in CHEAP:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2 and "--scheduler 'notaurl'" in r.output, r.output
    assert not list(tmp_path.rglob("*.h5"))


@pytest.mark.parametrize("flag", [["--workers", "2"], ["--resume"], ["--chunk", "3"],
                                  ["--scheduler", "tcp://127.0.0.1:1"]])
def test_campaign_flags_without_monte_carlo_are_bad_input(tmp_path, flag):
    r = runner.invoke(app, ["trajectory", str(CONFIGS / "launcher.yaml"), "--out",
                            str(tmp_path), *flag])
    assert r.exit_code == 2 and "need --monte-carlo" in r.output, r.output
    assert not list(tmp_path.iterdir())
