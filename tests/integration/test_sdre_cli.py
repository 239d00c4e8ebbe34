"""The CLI runs (typer's CliRunner) of the tests below; the in-process tests are in
tests/unit/test_sdre.py.  The references and tolerances of both modules:

SDRE-FOS: Riccati and gains against scipy/python-control, FOS exactness, the benchmark's
SDC, zero-order hold against scipy.signal, the seed example, integration convergence, and
bad input.

Tolerances against a reference (u = machine epsilon; a third party's accuracy is never
asserted, only used, as its own residual computed here allows):

- test_expm_small_matches_scipy: scipy.linalg.expm; 2 x 16 n max(kappa_exp, 1) u relative,
  kappa_exp from scipy.linalg.expm_cond (each result's error ~ condition x backward error).
- test_zoh_matches_scipy_cont2discrete_at_both_rates: scipy.signal.cont2discrete; the same
  expm bound on [g h], x (N + 1) at the slow rate (ours is the N-th power).
- test_fos_blocks_are_the_errata_definitions: the blocks from numpy matrix powers;
  componentwise 2 N (n + 1) u |C| |g|^j (|h|) (rounding of both product orders).
- test_sdre_gain_on_lti_plant_equals_discrete_lqr, test_compiled_step_matches_numpy_
  implementation, test_batched_newton_matches_scipy, test_integral_gain_on_lti_plant_equals_
  lqr_of_the_augmented_system: scipy.linalg.solve_discrete_are, control.dlqr, SLICOT SB02OD
  (``dare``); P and K within the sum of both solutions' first-order error bounds, each
  ||res||_F / sep (sep: smallest singular value of I - kron(Acl', Acl'), computed here),
  x 2 (``_same_dare_solution``).  Ours: its residual within the rounding of the residual's
  own evaluation (4 n u |G'||P||G| ..., Higham 2002, 3.5).
- test_compiled_step_matches_numpy_implementation (FOS gains): kernel against the numpy path,
  8 cond(C0)^2 u relative (normal equations, Higham 2002, 20.4).
- test_closed_loop_eigenvalues_with_fos_are_those_of_g_minus_hk_plus_zeros: numpy eig of
  the lifted loop against eig(G - HK) and zeros; kappa(lambda) ||big|| u (cond(C0)^2 + n^2),
  kappa from left and right eigenvectors (the spectral projector for the semisimple zero).
- test_benchmark_sdc_reproduces_f_on_random_states: A(x) x = f(x) exactly in exact
  arithmetic; 256 u (|A| |x| + |f|) componentwise (measured at most 31 u).
- test_observability_index_and_fos_rank_test_are_one_tolerance: integer indices decided by
  sigma_min / sigma_max against RANK_TOL = 1e-7; the nearest ratios are 8.9e-8 (N = 8) and
  1.3e-7 (N = 9), 11 % and 30 % from it, while rounding moves a ratio by ~u / ratio (2e-9).
- test_fos_estimate_is_exact_on_noise_free_lti_plant, test_fos_estimate_exact_with_a_
  second_order_actuator: against the RK4 truth; 1e-10 absolute (measured 1.2e-14) and 1e-8
  of each state's range: the truth's own RK4 truncation at 10 steps per Delta with the
  60 rad/s actuator (measured 6.56e-9, the same to five digits on every BLAS kernel tried:
  truncation, not rounding).
- The other closed-loop runs (settling, README figures) are lvdyn's own results; their
  docstrings state the measured values and margins.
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
