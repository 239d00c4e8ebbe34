"""The batched sampled-loop engine (``physics/margins/sampled.py``) and the verdict on it.

test: reference, tolerance, why

- ``test_zoh_modal_matches_cont2discrete``: ``scipy.signal.cont2discrete(method='zoh')`` of a
  small plant (a lightly damped pair, a real pole and a pole at the origin) with the
  fractional delay as the standard augmented-state form (Franklin, Powell and Workman, sec.
  4.3.4, built here with ``scipy.linalg.expm``); the pulse-transfer function compared at 40
  points of the unit circle, tolerance 1e-10 relative: both are exact formulas evaluated in
  double precision on a system of condition ~1e2.
- ``test_zoh_modal_small_pole``: the closed form at ``lambda = 1e-12`` (``expm1`` limit)
  against the integrator's exact pulse response (``a0 = T - theta``, ``b = T``), 1e-12
  relative.
- ``test_batched_matches_exact_engine``: ``discrete_loop`` + ``discrete_loop_margins`` (the
  exact engine) on dispersed loops of the shipped launcher at max qbar.  Crossings are
  refined by both until ``| |L| - 1 | < 1e-7`` (1e-6 dB) with ``Im L / |L|`` to 1e-7 at phase
  crossings, so margins agree to 1e-5 dB, 1e-4 deg, 1e-6 s (10x that resolution, the modal
  sums adding ``cond(V) eps ~ 1e-12``); the counts of crossings and of unstable closed-loop
  poles exactly.  Mode peaks: the exact engine refines around its best grid point only and
  may sit on a lower local maximum, so the batched peak must be at least the exact one less
  1e-4 dB (its bounded refinement's accuracy) and at most a dense evaluation of the exact
  loop's response (20,001 log-spaced points per band) plus
  1e-3 dB (that grid's resolution on a damping ratio of 0.002) where the two differ.
- ``test_mode_peak_is_band_maximum``: loops of two lightly damped modes 0.5-5 % apart (each
  inside the other's band, damping ratios 1e-4 to 3e-3, the second mode's damping set so
  its ``-24 sigma`` search point falls on the first resonance, where a search refining only
  its best sample can sit on the lower peak), through a zero-order hold and a discrete lag;
  reference: ``scipy.signal.cont2discrete`` of the state-space plant in series with the
  controller's state-space form, ``|L|`` on 1,001 log points over each band plus
  4,001 points over ``omega_d +- 4 sigma`` of each mode (spacing ``sigma / 500``).  The
  batched peak must be at least that grid's maximum less 1e-9 dB (any grid value is a value
  of ``|L|`` in the band; the two evaluations agree to ``cond ~ 1e2`` times the rounding)
  and at most its maximum plus 1e-5 dB (a spacing of ``sigma / 500`` misses a resonance's
  top by at most ``10 log10(1 + (1/1000)^2) = 4e-6`` dB; 1e-5 for a background that
  sharpens it).
- ``test_ill_conditioned_flagged``: a defective (Jordan) plant, whose eigenvector matrix is
  singular, must be flagged (no reference value: the flag is the contract).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.signal import cont2discrete

from launcher_cli.analyses.stability.evaluation import (
    design_cases,
    discrete_report,
    mode_frequencies,
    vehicle_length,
)
from launcher_cli.config import load_config
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.margins import batch_sampled_margins, zoh_modal
from launcher_cli.physics.pitch_loop import discrete_controller, discrete_loop, disperse, open_plant

from ..conftest import ROOT


def _small_plant() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    a = np.array([[0.0, 1.0, 0.0, 0.0], [-25.0, -0.4, 0.0, 0.0], [0.0, 0.0, -3.0, 0.0],
                  [1.0, 0.0, 0.0, 0.0]])
    b = np.array([[0.0], [25.0], [3.0], [0.0]])
    c = np.array([[1.0, 0.0, 1.0, 0.5], [0.0, 1.0, 0.0, 0.0]])
    return a, b, c


def _reference_zoh(a, b, c, dt, tau, z):
    """G_d(z) of the augmented-state ZOH with the input delay tau (cont2discrete for the
    whole-sample parts, expm for the split sample)."""
    n = a.shape[0]
    m = int(np.floor(tau / dt + 1e-12))
    theta = tau - m * dt
    phi, gam_full, _, _, _ = cont2discrete((a, b, c, np.zeros((2, 1))), dt, method="zoh")

    def blocks(h):
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[:n, n:] = a * h, b * h
        e = expm(big)
        return e[:n, :n], e[:n, n:]

    phi_rest, gam_rest = blocks(dt - theta)
    _, gam_frac = blocks(theta)
    g1 = gam_rest
    g2 = phi_rest @ gam_frac
    assert np.allclose(g1 + g2, gam_full, rtol=1e-12, atol=1e-14)
    out = []
    for zk in z:
        x = np.linalg.solve(zk * np.eye(n) - phi, g1 * zk ** -m + g2 * zk ** -(m + 1))
        out.append((c @ x)[:, 0])
    return np.array(out)


def test_zoh_modal_matches_cont2discrete() -> None:
    a, b, c = _small_plant()
    dt, tau = 0.02, 0.0337
    lam, v = np.linalg.eig(a)
    res = (c @ v) * np.linalg.solve(v, b)[:, 0][None, :]      # (n_out, n)
    p, a0, bb, m1 = zoh_modal(lam[None], res[None], dt, np.array([tau]))
    z = np.exp(1j * np.linspace(0.05, np.pi - 0.05, 40))
    got = np.array([a0[0] + (bb[0] / (zk - p[0])).sum(axis=1) for zk in z]) * (
        z[:, None] ** -float(m1[0]))
    ref = _reference_zoh(a, b, c, dt, tau, z)
    assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-10


def test_zoh_modal_small_pole() -> None:
    dt, tau = 0.02, 0.013
    p, a0, bb, m1 = zoh_modal(np.array([[1e-12 + 0j]]), np.array([[[1.0 + 0j]]]), dt, tau)
    assert int(m1[0]) == 1
    assert abs(a0[0, 0] - (dt - tau)) < 1e-12 * dt
    assert abs(bb[0, 0, 0] - dt) < 1e-12 * dt
    assert abs(p[0, 0] - 1.0) < 1e-12


@pytest.fixture(scope="module")
def shipped():
    loaded = load_config(ROOT / "configs" / "launcher.yaml")
    cfg = loaded.config
    st = cfg.analyses.margins
    fp = flight_points(cfg, [Conditions(51.0, 800.0, 51000.0, 2.4)], st.n_modes,
                       st.element_length_m, st.slosh)[0]
    ap = autopilot_at(cfg, fp)
    cases = design_cases(cfg.vehicle, st, loaded.where)
    return fp, ap, st, vehicle_length(cfg.vehicle), cases


def test_batched_matches_exact_engine(shipped) -> None:
    fp, ap, st, length, cases = shipped
    rng = np.random.default_rng(7)
    pick = [cases[0]] + [cases[int(i)] for i in rng.choice(np.arange(1, len(cases)), 24,
                                                           replace=False)]
    names = [f"bending_{j + 1}" for j in range(st.n_modes)] + [
        f"slosh_{p.name}" for p in fp.pendulums]
    dt = 1.0 / ap.sample_rate
    fpds = [disperse(fp, vals, length) for _, vals in pick]
    plants = [open_plant(f, st.drift) for f in fpds]
    taus = np.array([p.delay + ap.computation_delay * (1 + vals.get("delay", 0.0))
                     for p, (_, vals) in zip(plants, pick, strict=True)])
    mw = np.array([[mode_frequencies(f).get(n, np.nan) for n in names] for f in fpds])
    ctl = discrete_controller(ap, dt)
    r = batch_sampled_margins(np.stack([p.A for p in plants]), np.stack([p.B for p in plants]),
                              np.stack([p.C for p in plants]), taus, dt, ctl.A, ctl.B, ctl.C,
                              ctl.D, mode_omega=mw, band=st.mode_band)
    assert not r["ill_conditioned"].any()
    tol = {"aero_gain_margin": 1e-5, "rigid_gain_margin": 1e-5, "phase_margin": 1e-4,
           "delay_margin": 1e-6, "rigid_delay_margin": 1e-6}
    for i, (_, vals) in enumerate(pick):
        rep = discrete_report(fpds[i], ap, vals, st, st.drift, mode_frequencies(fpds[i]))
        assert rep is not None
        assert rep.n_unstable_closed_loop == r["n_unstable"][i]
        assert sum(c.kind == "gain" for c in rep.crossings) == r["n_gain"][i]
        assert sum(c.kind == "phase" for c in rep.crossings) == r["n_phase"][i]
        for k, t in tol.items():
            x, y = float(getattr(rep, k)), float(r[k][i])
            assert np.isnan(x) == np.isnan(y), k
            if np.isfinite(x):
                assert abs(x - y) <= t, (k, x, y)
        dsys = discrete_loop(fpds[i], replace(ap, computation_delay=ap.computation_delay * (
            1 + vals.get("delay", 0.0))), st.drift)
        for j, n in enumerate(names):
            ex, got = rep.mode_peak_gain_db[n], r["mode_peak_gain_db"][i, j]
            assert got >= ex - 1e-4, (n, ex, got)
            if got <= ex + 1e-4:
                continue                  # agree; else the batched one must be a true peak
            w = mw[i, j]
            lo, hi = w / (1 + st.mode_band), min(w * (1 + st.mode_band), 1.5 * np.pi / dt)
            g = np.geomspace(lo, hi, 20001)
            dense = float(np.max(20 * np.log10(np.abs(dsys.response(g)))))
            assert got <= max(dense, ex) + 1e-3, (n, dense, got)


def _two_mode_plant(w1: float, z1: float, w2: float, z2: float, g1: float, g2: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A first-order lag (2 rad/s) plus two modes ``g w^2 / (s^2 + 2 z w s + w^2)``."""
    a, b, c = np.zeros((5, 5)), np.zeros((5, 1)), np.zeros((1, 5))
    a[0, 0], b[0, 0], c[0, 0] = -2.0, 2.0, 1.0
    for j, (w, z, g) in enumerate(((w1, z1, g1), (w2, z2, g2))):
        i = 1 + 2 * j
        a[i, i + 1], a[i + 1, i], a[i + 1, i + 1] = 1.0, -w * w, -2.0 * z * w
        b[i + 1, 0], c[0, i] = g * w * w, 1.0
    return a, b, c


def test_mode_peak_is_band_maximum() -> None:
    rng = np.random.default_rng(11)
    dt, band = 0.02, 0.25
    ak, bk, ck, dk = (np.array([[0.5]]), np.array([[0.5]]), np.array([[1.0]]),
                      np.array([[-0.7]]))
    cases = []
    for i in range(8):
        w1 = 7.4
        w2 = w1 * (1 + rng.uniform(0.005, 0.05))
        z1 = 10 ** rng.uniform(-4, -2.5)
        z2 = (w2 - w1) / 24 / w2 if i % 2 else 10 ** rng.uniform(-4, -2.5)
        g1 = 10 ** rng.uniform(-2.5, -1)
        cases.append((w1, z1, w2, z2, g1, g1 * 10 ** rng.uniform(-0.5, 0.5)))
    plants = [_two_mode_plant(*c) for c in cases]
    mw = np.array([[c[0], c[2]] for c in cases])
    r = batch_sampled_margins(np.stack([p[0] for p in plants]),
                              np.stack([p[1] for p in plants]),
                              np.stack([p[2] for p in plants]), np.zeros(len(cases)), dt,
                              ak, bk, ck, dk, mode_omega=mw, band=band)
    assert not r["ill_conditioned"].any()
    for i, ((a, b, c), cs) in enumerate(zip(plants, cases, strict=True)):
        phi, gam, cd, _, _ = cont2discrete((a, b, c, np.zeros((1, 1))), dt, method="zoh")
        for j, w in enumerate((cs[0], cs[2])):
            grid = [np.geomspace(w / (1 + band), w * (1 + band), 1001)]
            for wm, zm in ((cs[0], cs[1]), (cs[2], cs[3])):
                sig, wd = zm * wm, wm * np.sqrt(1 - zm * zm)
                grid.append(np.linspace(wd - 4 * sig, wd + 4 * sig, 4001))
            g = np.concatenate(grid)
            g = g[(g >= w / (1 + band)) & (g <= w * (1 + band))]
            z = np.exp(1j * g * dt)
            x = np.linalg.solve(z[:, None, None] * np.eye(5) - phi, np.broadcast_to(
                gam, (g.size, 5, 1)))
            kz = dk[0, 0] + ck[0, 0] * bk[0, 0] / (z - ak[0, 0])
            ref = float(np.max(20 * np.log10(np.abs(kz * (cd @ x)[:, 0, 0]))))
            got = float(r["mode_peak_gain_db"][i, j])
            assert ref - 1e-9 <= got <= ref + 1e-5, (i, j, ref, got)


def test_ill_conditioned_flagged() -> None:
    a = np.array([[-1.0, 1.0], [0.0, -1.0]])          # a Jordan block: V singular
    b = np.array([[0.0], [1.0]])
    c = np.array([[1.0, 0.0], [0.0, 1.0]])
    r = batch_sampled_margins(a[None], b[None], c[None], np.array([0.01]), 0.02,
                              np.zeros((1, 0, 0)), np.zeros((1, 0, 2)), np.zeros((1, 1, 0)),
                              np.array([[[1.0, 0.1]]]))
    assert bool(r["ill_conditioned"][0])
