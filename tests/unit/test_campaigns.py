"""In-process tests; the CLI runs of the same subject are in
tests/integration/test_campaigns_cli.py.  References and tolerances:

Monte Carlo campaigns: sampler, statistics, serial vs Dask, resume, failures, CLI.

Independent references: scipy.stats (binomtest intervals, spearmanr, truncnorm, kstest);
the Gaussian-copula rank correlation rho_S = 6/pi arcsin(rho/2) (Kruskal 1958); numpy's
SeedSequence.spawn.  Sampling tolerances are several standard errors of the statistic at
the sample size used (seeded, so the tests are deterministic).

Tolerances and equalities:

- test_binomial_intervals_match_scipy_binomtest: scipy.stats.binomtest; Wilson 1e-12 (a
  closed form: rounding of a few operations on numbers <= 1, measured 5e-21) and
  Clopper-Pearson 1e-10 (beta quantiles by root finding: scipy's and ours each converge to
  ~1e-14, measured 2.5e-15).
- test_spearman_matches_scipy_with_ties_and_nans: scipy.stats.spearmanr; 1e-12 absolute on a
  correlation in [-1, 1] built from ranks (rounding of sums over 200 terms, measured 1e-16).
- test_sample_i_is_spawn_child_i_and_independent_of_n: SeedSequence.spawn; 1e-15 relative
  (a scaling by sigma_fraction).
- test_serial_and_two_worker_cluster_give_identical_files: not bit-identical (the workers
  are other processes with another BLAS thread count); floats within the margin engine's
  accuracy rtol 1e-9 / atol 1e-12, everything else (samples, statuses, verdicts) exactly.
- test_resume_after_an_interruption_gives_the_uninterrupted_file, test_a_campaign_sample_
  is_the_margins_case_of_the_same_draw, test_the_batched_engine_agrees_with_the_exact_one
  (chunks), test_sdre_campaign_samples_are_the_analysis_dispersion_cases: bit-identical,
  provably: the same process runs the same per-sample sequence of operations (serial
  workers; the chunk only groups samples whose loops are evaluated one by one).
- test_the_batched_engine_agrees_with_the_exact_one (engines): our two margin engines, 1e-9
  (both refine crossings to machine precision), mode peaks 0.01 dB (see its docstring).
- test_the_batched_engine_judges_the_verdicts_loops: the exact engine's pass flags (the
  verdict's rule on the bending-free loop's rigid-body margins), exactly (booleans).
- test_a_flexible_campaign_sample_is_the_single_run_of_its_draw: ``lvdyn trajectory``'s
  own run (``analyses.trajectory.run`` and its /trajectory/flex datasets) on the sample's
  dispersed config; bit-identical, provably (the same process flies the same config
  through the same operations: the fixed-step RK4 sample loop and the compiled DOP853).
  The gust dispersion's effect: the larger of two gusts gives the larger peak loads
  (an ordering, no tolerance).
- test_gust_dispersions_scale_the_flexible_gust: the keys' definitions (x (1 + d)), exact
  in binary for the fractions chosen (1.25, 0.9 x 50 = 45 rounds to 45 exactly).
- test_gust_dispersions_need_the_flexible_gust: the key named, exit 2 (a ConfigError).
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from scipy import stats

from launcher_cli.analyses import margins as M
from launcher_cli.analyses.campaign_cases import (
    dispersed_ascent_config,
    trajectory_plan,
)
from launcher_cli.analyses.margins import campaign as MC
from launcher_cli.analyses.sdre_fos import sdre_plan
from launcher_cli.config import load_config
from launcher_cli.config.schema import Correlation, Dispersion
from launcher_cli.io.campaign_h5 import CampaignFile, campaign_paths, campaign_store
from launcher_cli.model import campaign as C
from launcher_cli.model.dispersions import dispersion_draws, dispersion_sample
from launcher_cli.physics import statistics as S

from ..conftest import CONFIGS

# one slice from a table, continuous loop only: a margins sample costs ~0.2 s
TABLE = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [938.0], "
         "dynamic_pressure_Pa: [45000.0], mach: [2.9]}")
CHEAP = [TABLE, "analyses.margins.times_s=null", "analyses.margins.discrete=false"]
SDRE_TABLE = ("analyses.sdre_fos.plant.flight_points={time_s: [40.0, 51.0, 60.0], "
              "velocity_m_s: [420.0, 534.47, 640.0], dynamic_pressure_Pa: [45000.0, "
              "52074.3, 48000.0], mach: [1.4, 1.811, 2.1], thrust_N: [2.3e6, 2255473.0, "
              "2.2e6]}")



def run_campaign_file(plan, out_dir, config_yaml, command, resume=False, **kw):
    """A campaign into ``out_dir``'s file, as the CLI runs it."""
    return C.run_campaign(plan, campaign_store(out_dir, plan, config_yaml, command, resume),
                          **kw)

def margins_plan(n=6, seed=3):
    loaded = load_config(CONFIGS / "launcher.yaml", CHEAP)
    return loaded, M.campaign_plan(loaded, n, seed)


def _datasets(path):
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                out[name] = np.asarray(obj[()])
        f.visititems(visit)
        attrs = {k: f.attrs[k] for k in f.attrs if k not in ("created", "command", "resumed")}
    return out, attrs


def _same_file(a, b, rtol=0.0, atol=0.0):
    """Every dataset and attribute equal; floats bit-identical by default, else within
    ``rtol``/``atol`` (NaN where NaN).  Non-floats are always compared exactly, and so are
    the verdicts stored as 0/1 floats (a flip differs by 1, far beyond any tolerance)."""
    da, aa = _datasets(a)
    db, ab = _datasets(b)
    assert sorted(da) == sorted(db)
    for k in da:
        if da[k].dtype.kind == "f":
            if rtol == 0.0 and atol == 0.0:
                assert np.array_equal(da[k], db[k], equal_nan=True), k
            else:
                np.testing.assert_allclose(da[k], db[k], rtol=rtol, atol=atol,
                                           equal_nan=True, err_msg=k)
        else:
            assert np.array_equal(da[k], db[k]), k
    assert aa == ab


# ----------------------------------------------------------------------------- statistics

@pytest.mark.parametrize("k, n", [(0, 20), (3, 20), (19, 20), (20, 20), (57, 400)])
def test_binomial_intervals_match_scipy_binomtest(k, n):
    ref = stats.binomtest(k, n)
    w = ref.proportion_ci(0.95, method="wilson")
    e = ref.proportion_ci(0.95, method="exact")
    np.testing.assert_allclose(S.wilson_interval(k, n), (w.low, w.high), atol=1e-12)
    np.testing.assert_allclose(S.clopper_pearson_interval(k, n), (e.low, e.high), atol=1e-10)


def test_spearman_matches_scipy_with_ties_and_nans():
    rng = np.random.default_rng(1)
    x = np.round(rng.normal(size=200), 1)          # ties
    y = x ** 3 + rng.normal(scale=0.5, size=200)
    y[::17] = np.nan
    ok = np.isfinite(y)
    assert S.spearman(x, y) == pytest.approx(stats.spearmanr(x[ok], y[ok]).statistic,
                                             abs=1e-12)


def test_percentiles_of_finite_values():
    assert S.percentiles(np.array([4.0, np.nan, 1.0, 3.0, 2.0]), (0.0, 50.0, 100.0)) == \
        pytest.approx([1.0, 2.5, 4.0])


# ----------------------------------------------------------------------------- sampler

def test_sample_i_is_spawn_child_i_and_independent_of_n():
    d = {"a": Dispersion(kind="normal", sigma_fraction=0.1),
         "b": Dispersion(kind="normal", sigma_fraction=0.2)}
    ref = np.random.default_rng(np.random.SeedSequence(7).spawn(5)[3]).standard_normal(2)
    s = dispersion_sample(d, 7, 3)
    assert [s["a"], s["b"]] == pytest.approx([0.1 * ref[0], 0.2 * ref[1]], abs=0, rel=1e-15)
    assert dispersion_draws(d, 9, 7)[3] == s == dispersion_draws(d, 4, 7)[3]
    assert dispersion_sample(d, 7, 3, stream=1) != s     # the mission's own stream


def test_truncated_normal_and_uniform_have_their_distributions():
    n, sig, c, r = 20000, 0.05, 2.0, 0.3
    d = {"t": Dispersion(kind="truncated_normal", sigma_fraction=sig, truncation_sigmas=c),
         "u": Dispersion(kind="uniform", range_fraction=r)}
    x = np.array([[v["t"], v["u"]] for v in dispersion_draws(d, n, 11)])
    assert np.abs(x[:, 0]).max() <= c * sig
    crit = 1.95 / np.sqrt(n)            # Kolmogorov-Smirnov, 0.1 % level
    assert stats.kstest(x[:, 0], stats.truncnorm(-c, c, scale=sig).cdf).statistic < crit
    assert stats.kstest(x[:, 1], stats.uniform(-r, 2 * r).cdf).statistic < crit
    tn = stats.truncnorm(-c, c, scale=sig)
    se = np.sqrt((tn.moment(4) - tn.var() ** 2) / n)
    assert abs(np.var(x[:, 0]) - tn.var()) < 5 * se


def test_correlations_act_on_the_standard_normals():
    n, rho = 20000, 0.6
    d = {"a": Dispersion(kind="normal", sigma_fraction=0.1),
         "b": Dispersion(kind="normal", sigma_fraction=0.3),
         "u": Dispersion(kind="uniform", range_fraction=0.2)}
    corr = [Correlation(a="a", b="b", rho=rho), Correlation(a="a", b="u", rho=rho)]
    x = np.array([[v["a"], v["b"], v["u"]] for v in dispersion_draws(d, n, 5, corr)])
    se = (1 - rho ** 2) / np.sqrt(n)
    assert abs(np.corrcoef(x[:, 0], x[:, 1])[0, 1] - rho) < 5 * se
    # Gaussian copula: Spearman's rho of the uniform against the normal
    assert abs(stats.spearmanr(x[:, 0], x[:, 2]).statistic
               - 6 / np.pi * np.arcsin(rho / 2)) < 5 / np.sqrt(n)
    assert np.std(x[:, 1]) == pytest.approx(0.3, rel=5 / np.sqrt(2 * n))


def test_every_ascent_dispersion_changes_the_dispersed_config():
    loaded = load_config(CONFIGS / "launcher.yaml", [
        "mission.atmosphere.wind={altitude_m: [0.0, 10000.0], east_m_s: [5.0, 30.0], "
        "north_m_s: [0.0, 10.0]}"])
    cfg = loaded.config
    base = cfg.model_dump()
    for key, path in (("wind", ("mission", "atmosphere", "wind", "east_m_s")),
                      ("thrust", ("vehicle", "stages", 0, "motor", "thrust_vac_N", "thrust_N")),
                      ("isp", ("vehicle", "upper_module", "engine", "isp_s")),
                      ("normal_force_slope", ("vehicle", "aerodynamics",
                                              "normal_force_slope_per_rad")),
                      ("centre_of_pressure", ("vehicle", "aerodynamics",
                                              "centre_of_pressure_station_m")),
                      ("control_effectiveness", ("vehicle", "effectors", "grid_fins",
                                                 "normal_force_slope_per_rad")),
                      ("control_effectiveness", ("vehicle", "effectors", "lateral_jets",
                                                 "thrust_N"))):
        new = dispersed_ascent_config(cfg, {key: 0.1}).model_dump()
        a, b = base, new
        for p in path:
            a, b = a[p], b[p]
        assert a != b, key
    # a thrust computed from the Isp is scaled by both
    s1 = dispersed_ascent_config(cfg, {"isp": 0.1}).vehicle.stages[1].motor
    s0 = cfg.vehicle.stages[1].motor
    assert s0.thrust_vac_N is None and s1.isp_vac_s == pytest.approx(1.1 * s0.isp_vac_s)
    st = cfg.vehicle.stages[1]          # the schema's default: propellant Isp g0 / burn time
    assert float(s1.thrust_vac_N) == pytest.approx(
        st.propellant_mass_kg * 1.1 * s0.isp_vac_s * 9.80665 / s0.burn_time_s, rel=1e-12)
    assert cfg.vehicle.stages[1].motor.thrust_vac_N is None       # the original untouched


# ----------------------------------------------------------------------------- engine

@pytest.fixture(scope="module")
def cluster_client():
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           host="127.0.0.1",
                           dashboard_address="127.0.0.1:0")
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_serial_and_two_worker_cluster_give_identical_files(tmp_path, cluster_client):
    """The same samples (drawn in this process), statuses, verdicts and counts exactly; the
    margins and statistics within the margin engine's accuracy (rtol 1e-9, atol 1e-12: the
    agreement of our two engines, test_the_batched_engine_agrees_with_the_exact_one).  The
    workers are other processes, whose BLAS/LAPACK may run another thread count (Dask sets
    OPENBLAS_NUM_THREADS=1 there) and so round differently: bit-identity is not a property
    of the campaign.  A verdict could only flip for a margin within rounding of its limit;
    the nearest here is 1.9e-3 dB from it (bending_1 of sample 0)."""
    loaded, plan = margins_plan(6)
    yaml = loaded.resolved_yaml()
    a = run_campaign_file(plan, tmp_path / "serial", yaml, "x", workers=1, chunk=4)
    b = run_campaign_file(plan, tmp_path / "dask", yaml, "x", client=cluster_client, chunk=1)
    assert a.n_failed == b.n_failed == 0
    _same_file(a.path, b.path, rtol=1e-9, atol=1e-12)
    with h5py.File(a.path, "r") as f:
        assert f.attrs["complete"] == 1
        assert np.all(f["/campaign/status"][()] == 1)
        pm = f["/campaign/results/phase_margin"][()]
        assert np.isfinite(pm).sum() >= 3 and np.nanmax(pm) > np.nanmin(pm)   # they differ
        np.testing.assert_array_equal(f["/campaign/parameters"][()], plan.parameters)


# dispersions without a per-member family (no sensor slope, no effector displacement)
PLAIN = ["vehicle.dispersions={mass: {kind: normal, sigma_fraction: 0.02}, "
         "normal_force_slope: {kind: uniform, range_fraction: 0.3}, "
         "control_effectiveness: {kind: uniform, range_fraction: 0.3}}"]


@pytest.mark.parametrize("sets", [PLAIN, []], ids=["plain_dispersions",
                                                  "shipped_dispersions"])
def test_a_campaign_sample_is_the_margins_case_of_the_same_draw(sets):
    """The campaign's sample i equals analyses.margins' Monte Carlo case i: the same draw
    (exactly: one sampler, the dispersion families expanded alike) and the same margins
    within the agreement of the two engines (margins judges its non-nominal cases on the
    batched engine, the campaign sample on the exact one: rtol 1e-9, atol 1e-12,
    test_the_batched_engine_agrees_with_the_exact_one); the verdicts exactly."""
    loaded = load_config(CONFIGS / "launcher.yaml", CHEAP + sets)
    plan = M.campaign_plan(loaded, 3, 4)
    out = C.run_chunk(plan.prepare, plan.evaluate, "batched-margins", plan.recipe, [0, 1, 2],
                      [plan.values(i) for i in range(3)])[1]
    ref = M.compute_margins(load_config(CONFIGS / "launcher.yaml", CHEAP + sets + [
        "analyses.margins.vertices=false", "analyses.margins.monte_carlo=3",
        "analyses.margins.seed=4"]))
    for i in range(3):
        assert ref.case_values[i + 1] == plan.values(i)
        rep = ref.evaluations[0][i + 1].report
        for name in M.MARGIN_NAMES:
            if name == "disk_margin":         # margins' batched engine does not compute it
                assert np.isnan(getattr(rep, name))
                continue
            np.testing.assert_allclose(out[i][name][0], getattr(rep, name), rtol=1e-9,
                                       atol=1e-12, err_msg=name)
        np.testing.assert_array_equal(out[i]["pass"][0], ref.passed[0, i + 1])


@pytest.fixture(scope="module")
def both_engines():
    """Six samples of the one-slice continuous plan through each campaign engine."""
    loaded = load_config(CONFIGS / "launcher.yaml", CHEAP + [
        "analyses.margins.campaign_engine=batched"])
    plan = M.campaign_plan(loaded, 6, 3)
    samples = [plan.values(i) for i in range(6)]
    b = MC._campaign_evaluate(plan.recipe, samples)
    e = [MC._campaign_sample(plan.recipe, v) for v in samples]
    return plan, samples, b, e


def test_the_batched_engine_agrees_with_the_exact_one(both_engines):
    """campaign_engine: batched (batch_margins + batch_unstable on a chunk) against the
    per-sample exact evaluation (loop_margins, Nyquist cross-check), like with like: the
    margins of the same loop, the whole continuous loop with its bending modes (what both
    engines store), within 1e-9; mode peaks within 0.01 dB (the shipped blended gyros
    nearly cancel the first mode: a sharp pole-zero pair whose top the batched zooms reach
    to 2.4e-3 dB; 4e-6 dB on a plain resonance).  The batched engine's pass flags are the
    verdict's rule on the verdict's loops (test_the_batched_engine_judges_the_verdicts_loops),
    not on these whole-loop margins."""
    plan, samples, b, e = both_engines
    for name in ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "delay_margin",
                 "rigid_delay_margin", "stable"):
        np.testing.assert_allclose([o[name] for o in b], [o[name] for o in e], rtol=1e-9,
                                   atol=1e-12, err_msg=name)
    np.testing.assert_allclose([o["mode_peak_gain"] for o in b],
                               [o["mode_peak_gain"] for o in e], atol=1e-2)
    assert np.isnan([o["disk_margin"] for o in b]).all()


def test_the_batched_engine_judges_the_verdicts_loops(both_engines):
    """The batched engine's pass flags are the verdict's (the exact engine's, which judges
    the bending-free loop's rigid-body margins): exact (booleans)."""
    _, _, b, e = both_engines
    np.testing.assert_array_equal([o["pass"][:, :5] for o in b], [o["pass"][:, :5] for o in e])


def test_the_batched_engine_chunks_alike(both_engines):
    """A sample's numbers do not depend on its chunk (bit-identical, see the module
    docstring)."""
    plan, samples, b, _ = both_engines
    # a sample's numbers do not depend on its chunk: one at a time and in chunks of 2 and 6
    # give identical arrays (the Pade order is the slice's, each loop evaluated alone)
    for size in (1, 2):
        c = [o for k in range(0, 6, size)
             for o in MC._campaign_evaluate(plan.recipe, samples[k:k + size])]
        for name in b[0]:
            np.testing.assert_array_equal([o[name] for o in c], [o[name] for o in b],
                                          err_msg=f"{name}, chunks of {size}")


class _Stop(KeyboardInterrupt):
    pass


def test_resume_after_an_interruption_gives_the_uninterrupted_file(tmp_path, monkeypatch):
    """Serial runs in this process: each sample is the same sequence of operations whatever
    the chunking and the interruption, so the files are bit-identical."""
    loaded, plan = margins_plan(6)
    yaml = loaded.resolved_yaml()
    full = run_campaign_file(plan, tmp_path / "full", yaml, "x", workers=1, chunk=2)

    def stop_after_two(done, total, what):
        if done >= 2:
            raise _Stop()

    with pytest.raises(_Stop):
        run_campaign_file(plan, tmp_path / "cut", yaml, "x", workers=1, chunk=2,
                          progress=stop_after_two)
    final, partial = campaign_paths(tmp_path / "cut", "margins")
    assert partial.exists() and not final.exists()
    with h5py.File(partial, "r") as f:
        assert f.attrs["complete"] == 0
    kept = CampaignFile(partial, plan, yaml, "x", resume=True)
    assert list(kept.status) == [1, 1, 0, 0, 0, 0]
    with pytest.raises(Exception, match="unfinished campaign"):
        run_campaign_file(plan, tmp_path / "cut", yaml, "x", workers=1)
    calls = []
    real = MC._campaign_sample
    monkeypatch.setattr(MC, "_campaign_sample", lambda ctx, v: calls.append(v) or real(ctx, v))
    done = run_campaign_file(plan, tmp_path / "cut", yaml, "x", resume=True, workers=1,
                             chunk=3)
    assert calls == [plan.values(i) for i in range(2, 6)]   # only the missing ones
    assert not partial.exists()
    _same_file(full.path, done.path)


def test_a_failed_write_leaves_the_campaign_resumable(tmp_path, monkeypatch):
    """Issue 25: a disk that fills up while a chunk is written (ENOSPC from the write) is one
    error naming the file (exit 1), leaves no partial chunk, keeps the chunks written before
    it, and --resume then gives the uninterrupted run's file; so does a full disk when the
    final file is written.  Reference: the uninterrupted run, bit-identical (same process,
    same operations: test_resume_after_an_interruption_gives_the_uninterrupted_file)."""
    import errno

    from launcher_cli.errors import AnalysisError
    from launcher_cli.io import campaign_h5 as H

    loaded, plan = margins_plan(6)
    yaml = loaded.resolved_yaml()
    full = run_campaign_file(plan, tmp_path / "full", yaml, "x", workers=1, chunk=2)
    real_savez, calls = np.savez, []

    def savez_full_on_second(fh, **kw):
        calls.append(1)
        if len(calls) == 2:
            fh.write(b"half a chunk")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_savez(fh, **kw)

    monkeypatch.setattr(H.np, "savez", savez_full_on_second)
    with pytest.raises(AnalysisError, match="No space left on device.*--resume") as e:
        run_campaign_file(plan, tmp_path / "cut", yaml, "x", workers=1, chunk=2)
    assert e.value.exit_code == 1 and "\n" not in str(e.value)
    final, partial = campaign_paths(tmp_path / "cut", "margins")
    assert not final.exists()
    assert sorted(c.name for c in H.chunk_dir(partial).iterdir()) == [
        H.OWNER, "chunk-000000000-00002.npz"]        # no half-written chunk
    monkeypatch.setattr(H.np, "savez", real_savez)
    real_copy = H.shutil.copyfile

    def copy_full(a, b):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(H.shutil, "copyfile", copy_full)
    with pytest.raises(AnalysisError, match="finished campaign"):
        run_campaign_file(plan, tmp_path / "cut", yaml, "x", resume=True, workers=1, chunk=2)
    assert not final.exists() and partial.exists()
    monkeypatch.setattr(H.shutil, "copyfile", real_copy)
    done = run_campaign_file(plan, tmp_path / "cut", yaml, "x", resume=True, workers=1)
    assert not partial.exists() and not H.chunk_dir(partial).exists()
    _same_file(full.path, done.path)


def test_resume_of_another_campaign_is_refused(tmp_path):
    loaded, plan = margins_plan(4)
    with pytest.raises(KeyboardInterrupt):
        run_campaign_file(plan, tmp_path, loaded.resolved_yaml(), "x", workers=1, chunk=1,
                          progress=lambda d, t, w: (_ for _ in ()).throw(_Stop()) if d else 0)
    other = M.campaign_plan(loaded, 4, 99)
    with pytest.raises(Exception, match="different campaign.*seed 3 there, 99 now"):
        run_campaign_file(other, tmp_path, loaded.resolved_yaml(), "x", resume=True,
                          workers=1)


def _raises_outside_the_sample_guard(ctx, samples):
    raise RuntimeError("the whole chunk broke")


def test_a_chunk_that_raises_fails_its_samples_not_the_campaign(tmp_path, cluster_client):
    loaded, plan = margins_plan(4)
    plan.evaluate = _raises_outside_the_sample_guard
    for kw in ({"workers": 1}, {"client": cluster_client}):
        out = run_campaign_file(plan, tmp_path / str(len(kw)) / next(iter(kw)),
                                loaded.resolved_yaml(), "x", chunk=2, **kw)
        assert out.n_failed == 4
        assert all("task failed: RuntimeError: the whole chunk broke" in m
                   for _, m in out.errors)


def test_sdre_campaign_samples_are_the_analysis_dispersion_cases():
    """Sample i: the vehicle draw of margins' sample i, simulated as sdre-fos-sim's own
    dispersion case i (compute_sdre, the analysis path) gives the same metrics."""
    from launcher_cli.analyses.sdre_fos import compute_sdre

    sets = [SDRE_TABLE, "analyses.sdre_fos.duration_s=1.0", "analyses.sdre_fos.command=null",
            "analyses.sdre_fos.seed=3"]
    plan = sdre_plan(load_config(CONFIGS / "launcher.yaml", sets), 2, 3)
    _, mplan = margins_plan(2, seed=3)
    for i in range(2):
        mv = mplan.values(i)
        assert plan.values(i) == {k: mv[k] for k in plan.parameter_names}
    assert "bending_frequency" not in plan.parameter_names
    outs = C.run_chunk(plan.prepare, plan.evaluate, "s", plan.recipe, [0, 1],
                       [plan.values(0), plan.values(1)])[1]
    ref = compute_sdre(load_config(CONFIGS / "launcher.yaml", sets + [
        "analyses.sdre_fos.cases={nominal: {}}", "analyses.sdre_fos.dispersion.n=2"]))
    for i in range(2):
        case = ref.cases[i + 1]
        assert case.dispersion == plan.values(i)
        for k, x in outs[i].items():
            np.testing.assert_equal(x, case.metrics.get(k, np.nan), err_msg=k)
    assert outs[0]["peak_control"] != outs[1]["peak_control"]


def test_trajectory_plan_needs_ascent_dispersions():
    loaded = load_config(CONFIGS / "launcher.yaml", ["vehicle.dispersions={}"])
    with pytest.raises(Exception, match="needs ascent dispersions"):
        trajectory_plan(loaded, 2, 0)


def test_control_effectiveness_changes_the_ascent():
    """The fins fly stage 1 closed loop: 30 % more fin force must move the burn-out state
    (a dispersion key the ascent reads changes its result; the pitch rate is solved again,
    so the burn-out point moves, by about 23 km here)."""
    from launcher_cli.analyses.trajectory import fly
    from launcher_cli.config import LoadedConfig

    loaded = load_config(CONFIGS / "launcher.yaml", [])
    ends = []
    for d in (0.0, 0.3):
        cfg = dispersed_ascent_config(loaded.config, {"control_effectiveness": d})
        res = fly(LoadedConfig(cfg, loaded.path, loaded.locations), stop_at_last_burnout=True)
        ends.append(res.state_at(res.segments[-1].t[-1]))
    moved = float(np.linalg.norm(ends[1][:3] - ends[0][:3]))
    assert moved > 1e3, moved


def test_a_truncated_normal_vertex_stays_inside_its_support():
    """margins' vertices and filter-opt's bending sweep: +-min(normal_vertex_sigmas,
    truncation_sigmas) sigma (the support of the truncated normal ends there)."""
    from launcher_cli.model.dispersions import vertex_half_width

    t = Dispersion(kind="truncated_normal", sigma_fraction=0.02, truncation_sigmas=2.0)
    n = Dispersion(kind="normal", sigma_fraction=0.02)
    u = Dispersion(kind="uniform", range_fraction=0.3)
    assert vertex_half_width(t, 3.0) == pytest.approx(0.04)
    assert vertex_half_width(t, 1.5) == pytest.approx(0.03)
    assert vertex_half_width(n, 3.0) == pytest.approx(0.06)
    assert vertex_half_width(u, 3.0) == pytest.approx(0.3)
    loaded = load_config(CONFIGS / "launcher.yaml", [
        *CHEAP, "vehicle.dispersions={mass: {kind: truncated_normal, sigma_fraction: 0.02, "
        "truncation_sigmas: 2.0}}"])
    cases = M.design_cases(loaded.config.vehicle, loaded.config.analyses.margins,
                           loaded.where)
    assert sorted(c[1]["mass"] for c in cases if c[0].startswith("vertex")) == \
        pytest.approx([-0.04, 0.04])


#: a cheap flexible ascent (about 1 s): the pitch rate given, one mode, no slosh, a 25 Hz
#: computer (half the samples of the Python sample loop), 6 RK4 steps a sample, flight
#: points 40 s apart, a strong gust at 50 s that sets the peak loads, the mission's gust
#: the only dispersion
FLEX_CAMPAIGN = ["mission.guidance.upper_pitch_rate_deg_s=-0.18",
                 "analyses.trajectory.rtol=1e-6", "analyses.trajectory.output_interval_s=2.0",
                 "analyses.trajectory.model=flexible",
                 "analyses.trajectory.flexible.mode_interval_s=40",
                 "analyses.trajectory.flexible.n_modes=1",
                 "analyses.trajectory.flexible.steps_per_sample=6",
                 "analyses.trajectory.flexible.slosh=false",
                 "vehicle.autopilot.sample_rate_hz=25",
                 "analyses.trajectory.flexible.load_stations_m=[10.0, 20.0]",
                 "analyses.trajectory.flexible.gust={time_s: 50.0, duration_s: 2.0, "
                 "east_m_s: 50.0}", "vehicle.dispersions={}",
                 "mission.dispersions={gust: {kind: uniform, range_fraction: 0.4}}"]


def test_a_flexible_campaign_sample_is_the_single_run_of_its_draw():
    """``trajectory --monte-carlo`` with the flexible model: sample i is ``lvdyn
    trajectory`` (``analyses.trajectory.run``, the analysis path and its datasets) on the
    sample's dispersed config, bit-identical (the same process runs the same operations on
    the same config); the per-sample loads are those datasets' peaks.  The gust dispersion
    acts on the loads: the two draws' gusts differ (peak 50 m/s x (1 + d)), and the larger
    gust gives the larger peak q-alpha, fin deflection and rate and bending moment: the
    gust at 50 s sets the peaks (asserted for q-alpha, whose peak is in the gust for both
    draws; without it the peak is 2.4 kPa rad at 30 s, with the draws' 57.8 and 63.7 m/s
    6.8 and 7.5 kPa rad at 51 s).  The cheap settings (one mode, 25 Hz, 6 RK4 steps a
    sample, h w = 1 on the actuator, within RK4's stability) are the same in both runs."""
    from launcher_cli.analyses import trajectory as traj
    from launcher_cli.config import LoadedConfig

    loaded = load_config(CONFIGS / "launcher.yaml", FLEX_CAMPAIGN)
    plan = trajectory_plan(loaded, 2, 5)
    assert plan.parameter_names == ["gust"]
    for k in ("max_q_alpha", "max_q_alpha_time", "max_fin_deflection", "max_fin_rate",
              "max_bending_moment"):
        assert k in plan.quantities and k in plan.summary
    assert plan.quantities["max_bending_moment"].units == "N m"
    out = C.run_chunk(plan.prepare, plan.evaluate, "flexible-gust", plan.recipe, [0, 1],
                      [plan.values(0), plan.values(1)])[1]
    d = [plan.values(i)["gust"] for i in range(2)]
    assert abs(d[0] - d[1]) > 0.1
    big = int(np.argmax(d))
    cfg = dispersed_ascent_config(loaded.config, plan.values(big))
    assert cfg.analyses.trajectory.flexible.gust.east_m_s == 50.0 * (1 + d[big])
    single = traj.run(LoadedConfig(cfg, loaded.path, loaded.locations))
    ds = {k.rsplit("/", 1)[1]: v.data for k, v in single.datasets.items()
          if k.startswith("/trajectory/flex/")}
    res = single.payload[0]
    i = int(np.argmax(ds["q_alpha"]))
    assert out[big] == {**{k: out[big][k] for k in out[big]},
                        "max_q_alpha": ds["q_alpha"][i],
                        "max_q_alpha_time": ds["time"][i],
                        "max_fin_deflection": np.abs(ds["fin_deflection"]).max(),
                        "max_fin_rate": np.abs(ds["fin_rate"]).max(),
                        "max_bending_moment": np.abs(ds["bending_moment"]).max(),
                        "perigee_altitude": res.orbit["perigee_altitude_m"],
                        "apogee_altitude": res.orbit["apogee_altitude_m"]}
    small = 1 - big
    assert 50.0 <= out[small]["max_q_alpha_time"] <= 52.0      # in the gust, both
    assert 50.0 <= out[big]["max_q_alpha_time"] <= 52.0
    for k in ("max_q_alpha", "max_fin_deflection", "max_fin_rate", "max_bending_moment"):
        assert out[big][k] > out[small][k], k


def test_gust_dispersions_need_the_flexible_gust():
    for sets in (["analyses.trajectory.model=rigid"],
                 ["analyses.trajectory.flexible.gust=null"]):
        loaded = load_config(CONFIGS / "launcher.yaml", [*FLEX_CAMPAIGN, *sets])
        with pytest.raises(Exception, match=r"mission\.dispersions\.gust disperses"):
            trajectory_plan(loaded, 2, 0)


def test_gust_dispersions_scale_the_flexible_gust():
    loaded = load_config(CONFIGS / "launcher.yaml", [
        *FLEX_CAMPAIGN, "analyses.trajectory.flexible.gust={time_s: 50.0, duration_s: 2.0, "
        "east_m_s: 30.0, north_m_s: -20.0}"])
    g0 = loaded.config.analyses.trajectory.flexible.gust
    g = dispersed_ascent_config(loaded.config, {"gust": 0.25, "gust_time": -0.1}) \
        .analyses.trajectory.flexible.gust
    assert (g.east_m_s, g.north_m_s, g.time_s, g.duration_s) == (37.5, -25.0, 45.0, 2.0)
    assert (g0.east_m_s, g0.time_s) == (30.0, 50.0)                # the original untouched
    assert dispersed_ascent_config(loaded.config, {"wind": 0.1}).analyses == \
        loaded.config.analyses
