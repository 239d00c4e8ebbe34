"""``lvdyn sdre-fos-sim`` and ``validate`` through the CLI (typer's CliRunner): an
unobservable sensor set, bad settings, a user expression plant end to end, an
ill-conditioned FOS; the Riccati, FOS and integration tests in-process are
tests/unit/test_sdre.py.

References and tolerances:

- the bad-input and exit-code tests: the contract of docs/errors.md (exit 2, one line naming
  the key or ``--set``, nothing written; exit 1 naming what failed); exact (exit codes and
  messages).
- test_user_expression_plant_runs_end_to_end: exit 0; x1 settles within 10 % of its initial
  0.3 (a stable LQR loop of the oscillator); the gain's layout, one dataset per state on the
  time grid; exact.
"""

from __future__ import annotations

import textwrap

import pytest
from typer.testing import CliRunner

from launcher_cli.cli import app

from ..conftest import CONFIGS
from ..unit.test_sdre import LAUNCHER_TABLE

runner = CliRunner()


def test_launcher_rate_gyro_alone_is_refused_as_unobservable_over_one_period():
    """q alone: theta and the drift velocity reach q only through alpha = theta + z'/V;
    they separate only through the thrust's lateral component in the drift equation, a
    change of 1e-3 of theta over the 20 ms period, so C0's sigma ratio is 2.5e-9 whatever N
    (the window, not the count, decides). Bad input: exit 2 naming the outputs."""
    r = runner.invoke(app, ["validate", str(CONFIGS / "launcher.yaml"), "--set",
                            LAUNCHER_TABLE, "--set", "analyses.sdre_fos.outputs=[q]"])
    assert r.exit_code == 2, r.output
    assert "analyses.sdre_fos.outputs ['q']" in r.output and "not observable" in r.output


def _bench_with(tmp_path, extra: str, replace: tuple[str, str] | None = None):
    text = (CONFIGS / "sdre_benchmark.yaml").read_text()
    if replace:
        text = text.replace(*replace)
    p = tmp_path / "c.yaml"
    p.write_text(text + textwrap.dedent(extra))
    return p


@pytest.mark.parametrize("sets, text", [
    (["analyses.sdre_fos.R=-1.0"], "R must be symmetric positive definite"),
    (["analyses.sdre_fos.Q_diag=[100, -1, 23, 100]"], "positive semidefinite"),
    (["analyses.sdre_fos.subintervals=1"], "below the observability index 2"),
    (["analyses.sdre_fos.subintervals=1", "analyses.sdre_fos.fos_actuator_states=outputs"],
     "below the observability index 3"),
    (["analyses.sdre_fos.integration_step_s=0.0007"], "does not divide"),
    (["analyses.sdre_fos.outputs=[q, mach]"], "not observable"),
    (["analyses.sdre_fos.outputs=[q, beta]"], "are not states"),
])
def test_bad_settings_exit_2(tmp_path, sets, text):
    args = ["sdre-fos-sim", str(CONFIGS / "sdre_benchmark.yaml"), "--out", str(tmp_path)]
    for s in sets:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert text in r.output
    assert not (tmp_path / "sdre-fos-sim.h5").exists()


USER = """\
analyses:
  sdre_fos:
    plant:
      kind: expressions
      states: [x1, x2]
      inputs: [u]
      constants: {k: 2.0}
      f: ["x2", "k*sin(x1)"]
      B: [["0"], ["1"]]
      A: [["0", "1"], ["k*sinc(x1/pi)", "0"]]
      aero_constants: [k]
    initial_state: [0.3, 0.0]
    Q_diag: [10.0, 1.0]
    R: 1.0
    outputs: [x1]
    duration_s: 2.0
    actuator: {natural_frequency_rad_s: null, max_deflection_deg: [600.0]}
"""


def test_user_expression_plant_runs_end_to_end(tmp_path):
    p = tmp_path / "u.yaml"
    p.write_text(USER)
    r = runner.invoke(app, ["sdre-fos-sim", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    assert r.exit_code == 0, r.output
    import h5py
    with h5py.File(tmp_path / "o" / "sdre-fos-sim.h5") as f:
        g = f["/sdre-fos-sim/cases/nominal"]
        x1 = g["state/x1"][()]
        assert abs(x1[-1]) < 0.1 * 0.3
        assert sorted(g["gain/u"]) == ["x1", "x2"]
        assert g["gain/u/x1"].shape == g["time"].shape


@pytest.mark.parametrize("old, new, text", [
    ('"k*sin(x1)"', '"k*sin(x3)"', "unknown name 'x3'"),
    ('"k*sin(x1)"', '"k.imag"', "not allowed"),
    ('["k*sinc(x1/pi)", "0"]', '["k", "0"]', "does not reproduce f(x)"),
])
def test_bad_user_plant_exit_2(tmp_path, old, new, text):
    p = tmp_path / "u.yaml"
    p.write_text(USER.replace(old, new))
    r = runner.invoke(app, ["sdre-fos-sim", str(p), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert text in r.output


def test_an_ill_conditioned_fos_is_bad_input_before_the_run(tmp_path):
    """One measured position of a two-state user plant with the modelled second-order
    actuator (4 states) that FOS is to rebuild from the samples (fos_actuator_states:
    outputs): the stacked samples are too ill-conditioned to rebuild the state at the rank
    tolerance. That is a config problem (exit 2, naming the outputs and what to change),
    found before any step, not a failure mid-run (exit 1); with the actuator's states from
    the commands (the default) the same plant runs."""
    from typer.testing import CliRunner

    from launcher_cli.cli import app

    from .test_cli_errors import EXPR  # the two-state user plant measuring x1

    p = tmp_path / "u.yaml"
    p.write_text(EXPR.replace("F2", "-x1") + "    duration_s: 1.0\n"
                 "    fos_actuator_states: outputs\n")
    r = CliRunner().invoke(app, ["sdre-fos-sim", str(p), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2, r.output
    assert "analyses.sdre_fos.outputs ['x1']" in r.output
    assert "controller_actuator_model: false" in r.output
    assert "fos_actuator_states: commands" in r.output and "RANK_TOL" in r.output
    assert not (tmp_path / "o").exists()
    p.write_text(EXPR.replace("F2", "-x1") + "    duration_s: 0.2\n")
    r = CliRunner().invoke(app, ["sdre-fos-sim", str(p), "--out", str(tmp_path / "o"),
                                 "--no-plots"])
    assert r.exit_code == 0, r.output
