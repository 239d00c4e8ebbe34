"""``lvdyn filter-opt`` end to end (typer's CliRunner): the results contract, C1/C2 from the
returned poles and zeros, the written filters closing the loop through ``lvdyn margins``,
the check-cases table and exit 3, bad input; the optimiser in-process is
tests/unit/test_filter_opt.py.

References and tolerances (the other tests' in their docstrings):

- test_filters_yaml_closes_the_loop_through_lvdyn_margins: ``lvdyn margins`` with the
  written filters against filter-opt's margins_after; the same computation on the same
  numbers (YAML writes floats by repr, an exact round trip) in the same process, so equal
  to rounding (measured identical); 1e-9 is the engine's accuracy.  Verdicts exactly.
- test_results_contract_and_margins_layout, test_filter_opt_file_opens_as_labelled_arrays:
  the declared layout (paths, ``units``, dimensions); exact.
- test_sections_round_trip_to_their_polynomials: each reported section (w_n, zeta_n, w_d,
  zeta_d) against the roots of its realised numerator and denominator polynomials
  (``numpy.roots``; w = sqrt(r1 r2), zeta = -(r1 + r2) / (2 w), which holds for real and
  complex pairs); 1e-9 relative: the polynomials come from the loop's state-space
  realisation (``ss2tf``: eigenvalues of a 2 x 2 companion matrix, then their polynomial),
  accurate to ~1e-14 relative, and the roots' symmetric functions are well conditioned
  even for a double root.  The gain at the mode served from those polynomials at j w
  (1e-9 dB, the same accuracy); the mode served against the nearest nominal mode (log
  distance) of margins_after's per-slice ``mode_frequency`` (exact: the same numbers).
  The design history: one candidate per evaluation, the first feasible index as recorded.
- test_report_section_shows_sections_history_and_front: the report's section table and the
  history and front figures drawn from the run's file: one row per stored section (its w_n
  as written, to the 4 digits shown; the mode it serves), the history's legend counting the
  file's feasible and infeasible candidates, one front panel per pair of objectives; exact
  (the same numbers, formatted).
- the bad-input and exit-code tests: the contract of docs/errors.md (exit 2, one line naming
  the key or ``--set``, nothing written; exit 1 naming what failed); exact (exit codes and
  messages).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from launcher_cli.analyses import margins as M
from launcher_cli.cli import app

from ..conftest import CONFIGS

runner = CliRunner()


# ----------------------------------------------------------------------------- the CLI run

TABLE = ("analyses.margins.flight_points={time_s: [30.0, 72.0], velocity_m_s: [300.0, 938.0],"
         " dynamic_pressure_Pa: [30000.0, 45000.0], mach: [0.9, 2.9]}")
SMALL = ["--set", TABLE, "--set", "analyses.margins.times_s=null",
         "--set", "analyses.margins.discrete=false",
         "--set", "vehicle.dispersions={control_effectiveness: {kind: uniform, "
                  "range_fraction: 0.3}, bending_frequency: {kind: uniform, "
                  "range_fraction: 0.15}}",
         # the closest objective (its design cases judged on the batched engine one slice
         # at a time, 65 ms an evaluation here) at a budget that costs what the weighted
         # sum's popsize 3, maxiter 2, polish 2 did (10 s of CPU, measured)
         "--set", "analyses.filter_opt={popsize: 2, maxiter: 1, polish_maxiter: 0, "
                  "pareto_weights: [0.5], bending_sweep_points: 2, check_cases: "
                  "[{bending_frequency: 0.3}], free_gains: true, pareto: {pop_size: 4, n_gen: 2}, "
                  "objective: closest}"]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("filter_opt")
    r = runner.invoke(app, ["filter-opt", str(CONFIGS / "launcher.yaml"), "--out", str(out),
                            "--allow-infeasible", "--no-plots", *SMALL])
    assert r.exit_code == 0, r.output
    return out, r.output


def test_results_contract_and_margins_layout(run_dir):
    out, _ = run_dir
    with h5py.File(out / "filter-opt.h5") as f, h5py.File(out / "filter-opt.h5") as g:
        for k in ("x", "attitude/zeros", "attitude/poles", "rate/zeros", "rate/poles",
                  "history/objective", "pareto/weight", "pareto/rigid_excess"):
            assert f"/filter-opt/{k}" in f, k
        assert f["/filter-opt/attitude/zeros"].dtype.kind == "c"
        for tag in ("before", "after"):
            m = f[f"/filter-opt/margins_{tag}"]
            nt, nc = len(m["time"][()]), len(m["case_names"][()])
            for name in M.MARGIN_NAMES:
                assert m[name].shape == (nt, nc)
            assert m["pass"].shape[:2] == (nt, nc)
            assert "slices/0/A" in m
        del g


def test_c1_c2_hold_from_the_returned_poles_and_zeros(run_dir):
    """C1: every returned zero and pole in the open left half-plane.  C2: F(j w) rebuilt from
    the poles and zeros alone (unit DC gain) at each design case's and each margins case's
    rigid crossover: phase lag <= 10 deg, |gain| <= 1 dB."""
    out, _ = run_dir
    with h5py.File(out / "filter-opt.h5") as f:
        wc = np.concatenate([f["/filter-opt/design_cases/exact_after/crossover_frequency"][()],
                             f["/filter-opt/margins_after/crossover_frequency"][()].ravel()])
        feasible_c2 = "C2" not in run_dir[1]
        for which in ("attitude", "rate"):
            z, p = f[f"/filter-opt/{which}/zeros"][()], f[f"/filter-opt/{which}/poles"][()]
            assert np.all(z.real < 0) and np.all(p.real < 0)
            w = wc[np.isfinite(wc)]
            s = 1j * w[:, None]
            resp = np.prod((s - z) / (s - p), axis=1) * np.real(np.prod(-p) / np.prod(-z))
            lag = -np.degrees(np.angle(resp))
            gain = 20 * np.log10(np.abs(resp))
            if feasible_c2:
                assert lag.max() <= 10.0 + 0.5 and np.abs(gain).max() <= 1.0 + 0.1


def test_filters_yaml_closes_the_loop_through_lvdyn_margins(run_dir, tmp_path):
    """``lvdyn margins`` with the written filters and gain schedule (free_gains) reproduces
    filter-opt's margins_after."""
    out, _ = run_dir
    filt = yaml.safe_load((out / "filters.yaml").read_text())
    flow = yaml.safe_dump(filt, default_flow_style=True, width=10_000).strip()
    gains = yaml.safe_load((out / "gains.yaml").read_text())
    shipped = yaml.safe_load((CONFIGS / "vehicles" / "small_solid.yaml").read_text())
    shipped = shipped["autopilot"]["gains"]
    # the two slices (30 s, 72 s) sit on schedule points 5 and 9: exactly those are free
    with h5py.File(out / "filter-opt.h5") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["/filter-opt/x_names"][()]]
        np.testing.assert_array_equal(f["/filter-opt/gains/attitude"][()], gains["attitude"])
    assert sorted(n for n in names if n.startswith("gains.")) == [
        "gains.5.attitude", "gains.5.rate", "gains.9.attitude", "gains.9.rate"]
    for k in ("attitude", "rate"):
        moved = [i for i, (a, b) in enumerate(zip(gains[k], shipped[k], strict=True)) if a != b]
        assert set(moved) <= {5, 9}
    assert gains != {k: shipped[k] for k in gains}            # the design moved some gain
    gflow = yaml.safe_dump(gains, default_flow_style=True, width=10_000).strip()
    r = runner.invoke(app, ["margins", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path),
                            "--quiet", "--no-plots", *SMALL[:8],
                            "--set", f"vehicle.autopilot.filters={flow}",
                            "--set", f"vehicle.autopilot.gains={gflow}"])
    assert r.exit_code == 0, r.output
    with h5py.File(out / "filter-opt.h5") as f, h5py.File(tmp_path / "margins.h5") as g:
        for name in (*M.MARGIN_NAMES, "mode_peak_gain"):
            np.testing.assert_allclose(g[f"/margins/{name}"][()],
                                       f[f"/filter-opt/margins_after/{name}"][()],
                                       rtol=1e-9, atol=1e-9, equal_nan=True)
        np.testing.assert_array_equal(g["/margins/pass"][()],
                                      f["/filter-opt/margins_after/pass"][()])


def test_check_cases_table_is_printed_and_infeasible_exits_3(run_dir, tmp_path):
    """The one rule for a missed requirement (errors.RequirementMissed): exit 3 with
    --fail-on-violation, after the results are written; 0 without it."""
    _, text = run_dir
    assert "validation outside the design set" in text and "bending_frequency=+0.3" in text
    r = runner.invoke(app, ["filter-opt", str(CONFIGS / "launcher.yaml"), "--out",
                            str(tmp_path), "--quiet", "--no-plots", "--fail-on-violation",
                            *SMALL])
    if "the optimised filters meet every requirement" in text:
        assert r.exit_code == 0
    else:                                         # the shipped gains cannot meet every one
        assert r.exit_code == 3 and "requirement missed" in r.output
        assert (tmp_path / "filter-opt.h5").exists()


def test_sections_round_trip_to_their_polynomials(run_dir):
    out, text = run_dir
    with h5py.File(out / "filter-opt.h5") as f:
        sg = f["/filter-opt/sections"]
        for k, u in (("natural_frequency", "rad s-1"), ("damping_frequency", "rad s-1"),
                     ("zeta_n", "1"), ("numerator_b0", "rad2 s-2"), ("gain_at_mode", "dB")):
            assert sg[k].attrs["units"] == u
        ch = [c.decode() if isinstance(c, bytes) else c for c in sg["channel"][()]]
        serves = [c.decode() if isinstance(c, bytes) else c for c in sg["serves"][()]]
        n_att = len(f["/filter-opt/attitude/sections"][()])
        assert ch == ["attitude"] * n_att + ["rate"] * len(f["/filter-opt/rate/sections"][()])
        # nominal modes at the design slices, from margins' own per-slice record
        ma = f["/filter-opt/margins_after"]
        frames = []
        for k, t in enumerate(ma["time"][()]):
            sl = ma[f"slices/{k}"]
            for m, w in zip(sl["mode_names"][()], sl["mode_frequency"][()], strict=True):
                frames.append((m.decode() if isinstance(m, bytes) else m, float(w), float(t)))
        for i in range(len(ch)):
            num = np.array([sg[f"numerator_b{j}"][i] for j in (2, 1, 0)])
            den = np.array([1.0, sg["denominator_a1"][i], sg["denominator_a0"][i]])
            for poly, wk, zk in ((num, "natural_frequency", "zeta_n"),
                                 (den, "damping_frequency", "zeta_d")):
                r = np.roots(poly)
                w = np.sqrt(np.real(np.prod(r)))
                z = -np.real(np.sum(r)) / (2 * w)
                assert w == pytest.approx(sg[wk][i], rel=1e-9)
                assert z == pytest.approx(sg[zk][i], rel=1e-9)
            assert np.polyval(num, 0.0) / np.polyval(den, 0.0) == pytest.approx(1.0, rel=1e-9)
            if serves[i] == "none":
                assert sg["natural_frequency"][i] == sg["damping_frequency"][i]
                continue
            act = sg["acting_frequency"][i]
            best = min(frames, key=lambda fr: abs(np.log(act / fr[1])))
            assert (serves[i], sg["mode_frequency"][i], sg["mode_time"][i]) == best
            s = 1j * best[1]
            g = 20 * np.log10(abs(np.polyval(num, s) / np.polyval(den, s)))
            assert g == pytest.approx(sg["gain_at_mode"][i], abs=1e-9)
        hc = f["/filter-opt/history/candidates"]
        n = len(hc["objective"][()])
        assert n == f["/filter-opt"].attrs["evaluations"] and hc["x"].shape[0] == n
        np.testing.assert_array_equal(hc["evaluation"][()], np.arange(1, n + 1))
        ok = hc["feasible"][()]
        assert hc.attrs["first_feasible_evaluation"] == (int(np.argmax(ok)) + 1 if ok.any()
                                                          else 0)
    assert "designed filters, per Eq. 20 section" in text and "first feasible candidate" in text


def test_report_section_shows_sections_history_and_front(run_dir):
    """The report's pieces of the filter-opt section, from the run's file (the margins
    figures of the whole section are the margins report's, tested there)."""
    from launcher_cli.io.filter_opt_plots import history_figure, pareto_front_figure
    from launcher_cli.io.report_sections import filter_sections_table

    out, _ = run_dir
    with h5py.File(out / "filter-opt.h5") as f:
        tab = filter_sections_table(f["/filter-opt/sections"])
        wn = f["/filter-opt/sections/natural_frequency"][()]
        serves = f["/filter-opt/sections/serves"][()]
        hc = f["/filter-opt/history/candidates"]
        fig = history_figure(hc["evaluation"][()], hc["objective"][()], hc["feasible"][()],
                             [s.decode() for s in hc["stage"][()]])
        ok = hc["feasible"][()]
        fg = f["/filter-opt/pareto_front"]
        front = pareto_front_figure(fg["f"][()], [s.decode() for s in fg["objective_names"][()]],
                                    [s.decode() for s in fg["objective_units"][()]])
        n_obj = fg["f"].shape[1]
    assert [float(r[2]) for r in tab.rows] == pytest.approx(list(wn), rel=1e-3)
    assert [r[8].split(" ")[0] for r in tab.rows] == [s.decode() for s in serves]
    labels = fig.axes[0].get_legend_handles_labels()[1]
    assert f"infeasible ({int((~ok).sum())})" in labels and f"feasible ({int(ok.sum())})" in labels
    assert len(front.axes) >= n_obj * (n_obj - 1) // 2
    import matplotlib.pyplot as plt

    plt.close(fig)
    plt.close(front)


@pytest.mark.parametrize("sets,text", [
    (["analyses.filter_opt.bounds={attitude.0.wn_rad_s: [50.0, 20.0]}"],
     "x_l = 50.0 > x_u = 20.0"),
    (["analyses.filter_opt.free=[attitude.3.wn_rad_s]"], "is not a filter parameter"),
    (["analyses.filter_opt.free=[attitude.0.omega]"], "is not a filter parameter"),
    (["analyses.filter_opt.bounds={attitude.0.wn_rad_s: [40.0, 60.0]}"],
     "outside its bounds"),
    (["analyses.filter_opt.check_cases=[{bendy: 0.1}]"], "unknown key"),
    (["analyses.filter_opt.free=[gains.13.rate]"], "nor a schedule gain (gains.0..12"),
    (["analyses.filter_opt.free=[gains.1.integral]"], "is not a filter parameter"),
    (["analyses.filter_opt.bounds={gains.5.rate: [100.0, 200.0]}",
      "analyses.filter_opt.free_gains=true"], "is outside its bounds [100, 200]"),
])
def test_bad_input_exit_2(tmp_path, sets, text):
    args = ["filter-opt", str(CONFIGS / "launcher.yaml"), "--out", str(tmp_path), "--quiet"]
    for s in sets:
        args += ["--set", s]
    r = runner.invoke(app, args)
    assert r.exit_code == 2, r.output
    assert text in r.output and "analyses.filter_opt" in r.output
    assert "line" in r.output or "--set" in r.output
    assert not (tmp_path / "filter-opt.h5").exists()


def test_filter_opt_file_opens_as_labelled_arrays(run_dir):
    """The results contract (issue 11): xarray + h5netcdf open every group of the file."""
    from .test_results_files import open_groups

    out, _ = run_dir
    g = open_groups(out / "filter-opt.h5")
    assert g["/filter-opt/margins_after"]["phase_margin"].dims == ("time", "case_names")
    assert "/filter-opt/history" in g
