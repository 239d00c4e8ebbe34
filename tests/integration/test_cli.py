"""End-to-end: commands, exit codes, results-file contract, atomic writing.

test_same_inputs_same_numbers asserts bit-identical frequencies: both runs are in this
process (CliRunner), the same sequence of operations on the same inputs, which holds on
any machine (across processes or machines only the modes' accuracy would be comparable).
"""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from launcher_cli import __version__
from launcher_cli.cli import app

runner = CliRunner()


def test_help_lists_subcommands_and_version():
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0
    for sub in ("validate", "show", "modes"):
        assert sub in r.output
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output


def test_python_dash_m_works():
    r = subprocess.run([sys.executable, "-m", "launcher_cli", "--version"],
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0 and __version__ in r.stdout


def test_modes_end_to_end_results_contract(configs, tmp_path):
    r = runner.invoke(app, ["modes", str(configs / "launcher.yaml"), "--out", str(tmp_path),
                            "--set", "analyses.modes.times_s=[0.0, 200.0]",
                            "--set", "analyses.modes.element_length_m=0.3", "--quiet"])
    assert r.exit_code == 0, r.output
    p = tmp_path / "modes.h5"
    with h5py.File(p) as f:
        assert f.attrs["filetype"] == "lvdyn/modes"
        assert f.attrs["tool_version"] == __version__
        for k in ("format_version", "created", "command"):
            assert k in f.attrs
        cfg = yaml.safe_load(f["/provenance/config_yaml"][()].decode())
        assert cfg["analyses"]["modes"]["times_s"] == [0.0, 200.0]
        nt, nm = f["/modes/frequency"].shape
        assert (nt, nm) == (2, 4)
        nn = f["/modes/x"].shape[0]
        assert f["/modes/shape"].shape == (2, 4, nn)
        assert f["/modes/slope"].attrs["units"] == "m-1"
        # after stage-1 separation the aft part of the lift-off mesh is NaN
        x = f["/modes/x"][()]
        assert np.isnan(f["/modes/shape"][1, 0, x > 19.0]).all()
        assert np.isfinite(f["/modes/shape"][0]).all()
        for name in ("imu", "rate_gyro", "imu_blend", "rate_gyro_blend", "grid_fins",
                     "lateral_jets"):
            assert f[f"/modes/stations/{name}/displacement"].shape == (2, 4)
        assert f["/modes/stations/imu_blend"].attrs["station_m"] == 11.5     # the config's
        assert np.isnan(f["/modes/stations/grid_fins/slope"][1]).all()
        for k in ("x", "mass_per_length", "EI", "point_mass_x", "point_mass", "point_inertia"):
            assert f"/modes/beam/1/{k}" in f

        def check(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.dtype.kind == "f":
                assert "units" in obj.attrs and "long_name" in obj.attrs, name

        f.visititems(check)
    assert not list(tmp_path.glob(".*tmp")), "no temporary file left behind"
    r = runner.invoke(app, ["show", str(p)])
    assert r.exit_code == 0 and "/modes/frequency" in r.output and "[Hz]" in r.output


def test_plots_are_written(configs, tmp_path):
    r = runner.invoke(app, ["modes", str(configs / "launcher.yaml"), "--out", str(tmp_path),
                            "--set", "analyses.modes.times_s=[0.0]",
                            "--set", "analyses.modes.element_length_m=0.5",
                            "--plot-format", "svg"])
    assert r.exit_code == 0, r.output
    assert (tmp_path / "modes_shapes.svg").stat().st_size > 1000
    assert (tmp_path / "modes_frequency.svg").exists()


def test_bad_config_exits_2_and_writes_nothing(configs, tmp_path):
    r = runner.invoke(app, ["modes", str(configs / "launcher.yaml"), "--out", str(tmp_path),
                            "--set", "analyses.modes.n_modes=-1"])
    assert r.exit_code == 2
    assert "n_modes" in r.output
    assert not any(tmp_path.iterdir())


def test_missing_file_exits_2(tmp_path):
    r = runner.invoke(app, ["validate", str(tmp_path / "none.yaml")])
    assert r.exit_code == 2 and "file not found" in r.output


def test_numerical_failure_exits_1(configs, tmp_path):
    """Timoshenko without shear stiffness in the structure tables is an analysis failure."""
    r = runner.invoke(app, ["modes", str(configs / "avum.yaml"), "--out", str(tmp_path),
                            "--set", "analyses.modes.theory=timoshenko",
                            "--set", "vehicle.upper_module.structure.shear_stiffness_N=null"])
    assert r.exit_code == 1, r.output
    assert "Timoshenko" in r.output and not (tmp_path / "modes.h5").exists()


def test_show_rejects_foreign_file(tmp_path):
    p = tmp_path / "x.h5"
    with h5py.File(p, "w") as f:
        f.attrs["filetype"] = "other"
    r = runner.invoke(app, ["show", str(p)])
    assert r.exit_code == 2 and "not an lvdyn" in r.output


def test_validate_prints_resolved_config(configs):
    r = runner.invoke(app, ["validate", str(configs / "launcher.yaml")])
    assert r.exit_code == 0
    data = yaml.safe_load(r.output)
    assert data["vehicle"]["upper_module"]["name"] == "AVUM"   # include inlined
    assert data["analyses"]["modes"]["theory"] == "euler-bernoulli"  # default filled


@pytest.mark.parametrize("name", ["launcher.yaml", "avum.yaml"])
def test_same_inputs_same_numbers(configs, tmp_path, name):
    outs = []
    for k in range(2):
        d = tmp_path / str(k)
        r = runner.invoke(app, ["modes", str(configs / name), "--out", str(d), "--quiet",
                                "--no-plots", "--set", "analyses.modes.element_length_m=0.4"])
        assert r.exit_code == 0, r.output
        with h5py.File(d / "modes.h5") as f:
            outs.append(f["/modes/frequency"][()])
    np.testing.assert_array_equal(outs[0], outs[1])
