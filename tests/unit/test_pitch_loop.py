"""The flight-point model and the linear pitch loop, against independent references.

Tolerances against a reference (u = machine epsilon; ``_tf`` evaluates C (sI - A)^-1 B + D
by numpy's LU solve, backward stable, so its error is ~u cond(sI - A), below 1e-15 at the
points used):

- test_rigid_limit_is_mu_c_over_s2_minus_mu_alpha, test_drift_model_against_the_closed_form,
  test_filter_state_space_equals_the_section_product: closed forms; 1e-12 (1e-11 with the
  drift's extra pole), 10^3..10^4 above the measured 6e-16.
- test_bending_generalised_force_and_sensor_slopes: the model's own inputs; exact or 1e-9.
- test_trajectory_pitch_moment_per_fin_deflection_equals_the_linear_model: central
  differences of the 6-DOF right-hand side (h = 1e-4: truncation ~h^2 = 1e-8); 1e-6, and
  1e-4 for the tilt (its own second-order terms).
- test_upper_module_loop_reproduces_the_hopf_model: two of our models' eigenvalues (numpy
  eig and the complex-step Jacobian's); 1e-8 of max(1, |lambda|), measured 3e-15.
- test_zoh_with_fractional_delay_against_quadrature: quad_vec's own error estimate (x 2)
  plus expm's 16 (n + 1) max(kappa_exp, 1) u; Phi against scipy's expm by the same bound.
- test_prewarped_tustin_is_exact_at_the_notch: an identity of the bilinear map, 1e-12
  (rounding of a 2-state solve, measured 7e-16).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm, expm_cond

from launcher_cli.config import load_config
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.pitch_loop import (
    FlightPoint,
    Section,
    _tustin,
    _zoh_with_delay,
    filter_system,
    loop,
    plant,
    rigid_plant,
    sections_response,
)

from ..conftest import CONFIGS

MAXQ = Conditions(72.0, 938.0, 45000.0, 2.9)


def _tf(sys, s):
    n = sys.A.shape[0]
    return np.array([(sys.C @ np.linalg.solve(x * np.eye(n) - sys.A, sys.B) + sys.D)
                     for x in s])


@pytest.fixture(scope="module")
def launcher():
    return load_config(CONFIGS / "launcher.yaml")


@pytest.fixture(scope="module")
def fp72(launcher) -> FlightPoint:
    return flight_points(launcher.config, [MAXQ], n_modes=2, element_length=0.15)[0]


def test_rigid_limit_is_mu_c_over_s2_minus_mu_alpha(fp72):
    """No drift, slosh or bending: theta/delta = mu_c / (s^2 - mu_alpha) exactly
    (REFERENCE: the Greensite rigid pitch model; 1e-12 relative)."""
    sys = rigid_plant(fp72, drift=False)
    s = np.array([0.3j, 1.0 + 2.0j, 7.0j, -0.5 + 40j])
    got = _tf(sys, s)[:, 0, 0]          # output 0 = theta_imu
    want = fp72.mu_c / (s * s - fp72.mu_alpha)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    # and the rate gyro reads s theta
    np.testing.assert_allclose(_tf(sys, s)[:, 1, 0], s * want, rtol=1e-12)


def test_drift_model_against_the_closed_form(fp72):
    """With the lateral drift z' the rigid theta/delta is, eliminating Z from
    (s - a_zz) Z = a_zt T + b_z D and s^2 T = mu_a (T + Z/V) + mu_c D (written here from the
    equations of Greensite's model, independently of the assembly):
    T/D = (mu_c + mu_a b_z / (V (s - a_zz))) / (s^2 - mu_a - mu_a a_zt / (V (s - a_zz)))."""
    fp = fp72
    m, v, na = fp.mass, fp.velocity, fp.normal_force_slope
    a_zz = -na / (m * v)
    a_zt = -(fp.thrust - fp.axial_force + na) / m
    b_z = fp.effector_force / m
    mu_a, mu_c = fp.mu_alpha, fp.mu_c
    s = np.array([0.05j, 0.4 + 0.3j, 3.0j, 25j])
    want = (mu_c + mu_a * b_z / (v * (s - a_zz))) / (s * s - mu_a - mu_a * a_zt / (
        v * (s - a_zz)))
    got = _tf(rigid_plant(fp, drift=True), s)[:, 0, 0]
    np.testing.assert_allclose(got, want, rtol=1e-11)


def test_bending_generalised_force_and_sensor_slopes(fp72):
    """Each mode is driven by Z(x_fin) F / M_i per unit deflection and seen by the IMU with its
    slope (the paper's Eq. 14 with the point force of REFERENCES.md, C-BEND; sensor equation).
    The pendulums' hinge coupling is off here: it puts the pendulum accelerations into the
    mode's row (tested in tests/unit/test_uncertainty.py)."""
    fp72 = replace(fp72, slosh_bending=False)
    sys = plant(fp72)
    for md in fp72.modes:
        i = sys.states.index(f"eta_{md.name}_rate")
        # B row of eta'' less the aero part (alpha does not move on a unit-deflection impulse)
        assert sys.B[i, 0] == pytest.approx(md.effector_displacement * fp72.effector_force
                                            / md.generalized_mass, rel=1e-9)
        j = sys.states.index(f"eta_{md.name}")
        assert sys.C[0, j] == pytest.approx(md.imu_slope, rel=1e-15, abs=1e-18)
        assert sys.C[1, sys.states.index(f"eta_{md.name}_rate")] == pytest.approx(
            md.gyro_slope, rel=1e-15, abs=1e-18)


def test_trajectory_pitch_moment_per_fin_deflection_equals_the_linear_model(launcher):
    """The 6-DOF right-hand side of ``trajectory`` and the flight-point model give the same
    fin force and pitch moment per radian, and the same aerodynamic moment per alpha, at the
    same state (finite differences of trajectory's rhs; 1e-6)."""
    from launcher_cli.model.flight_model import build_mission
    from launcher_cli.model.flight_model import reference_model as _model
    from launcher_cli.physics.flight import derived, rhs

    cfg = launcher.config
    ms = build_mission(cfg, launcher.where)
    # a node of the trajectory's mass-property tables (the beam model exactly), near 38 s
    nodes = np.concatenate([ts for _, _, ts, _ in ms.tables])
    t = float(nodes[np.argmin(np.abs(nodes - 38.0))])
    # the jets off: trajectory's allocation would give them the fins' moment error
    fm = replace(_model(ms, lambda *_: np.eye(3), ms.tables, ms.thrust), jet_force=0.0,
                 jet_roll_moment=0.0)
    r = np.array([6378137.0 + 9000.0, 0.0, 0.0])
    # body axes = ECI axes: body x up along r, air velocity along body x (no alpha)
    q_up = np.array([1.0, 0.0, 0.0, 0.0])
    from launcher_cli.physics.earth import OMEGA_E
    v_air = np.array([450.0, 0.0, 0.0])
    v = v_air + np.array([-OMEGA_E * r[1], OMEGA_E * r[0], 0.0])
    y = np.concatenate([r, v, q_up, np.zeros(3), [0.0, 0.0], np.zeros(3)])
    d = derived(t, y, fm)
    assert abs(float(d["alpha"])) < 1e-9
    qbar, mach, xcg, inertia = float(d["qbar"]), float(d["mach"]), float(d["xcg"]), \
        float(d["it"])
    h = 1e-4
    yp, ym = y.copy(), y.copy()
    yp[13], ym[13] = h, -h
    dw = (rhs(t, yp, fm)[10:13] - rhs(t, ym, fm)[10:13]) / (2 * h)
    moment_traj = dw[1] * inertia
    fp = flight_points(cfg, [Conditions(t, float(d["speed"]), qbar, mach)], n_modes=0,
                       slosh=False)[0]
    assert fp.cg == pytest.approx(xcg, rel=1e-9)
    assert fp.pitch_inertia == pytest.approx(inertia, rel=1e-9)
    assert moment_traj == pytest.approx(fp.mu_c * fp.pitch_inertia, rel=1e-6)
    # the rigid linear model's q' per delta (no slosh, no modes)
    sys = rigid_plant(fp, drift=True)
    iq = sys.states.index("q")
    assert sys.B[iq, 0] == pytest.approx(moment_traj / inertia, rel=1e-6)
    # aerodynamic moment per alpha: tilt the air velocity by a small angle in the pitch plane
    dv = 1e-4
    ya, yb = y.copy(), y.copy()
    c_bi = np.asarray(d["c_bi"])
    ya[3:6] = v + c_bi @ np.array([0.0, 0.0, dv * 450.0])
    yb[3:6] = v - c_bi @ np.array([0.0, 0.0, dv * 450.0])
    dm = (rhs(t, ya, fm)[11] - rhs(t, yb, fm)[11]) * inertia / (2 * dv)
    # the control law acts on the attitude error only (unchanged here)
    assert dm == pytest.approx(fp.mu_alpha * fp.pitch_inertia, rel=1e-4)


def test_upper_module_loop_reproduces_the_hopf_model():
    """The margins model of the upper composite, closed with its jet law, has the closed-loop
    eigenvalues of ``hopf``'s complex-step Jacobian of the nonlinear slosh model at the same
    fills (plus the cyclic drift at zero); no delay, ideal sensors (1e-8 relative)."""
    from launcher_cli.analyses.hopf import build_slosh_vehicle
    from launcher_cli.physics.hopf import eigen_at

    loaded = load_config(CONFIGS / "avum.yaml", [
        "vehicle.effectors.lateral_jets.time_constant_s=0.0",
        "vehicle.sensors.imu.anti_alias_hz=0"])
    cfg = loaded.config
    # a near-continuous loop: 1 MHz, beyond the config's limit (10 kHz, a run's work) but
    # what this model-level comparison needs
    cfg.vehicle.autopilot.sample_rate_hz = 1000000.0
    sv = build_slosh_vehicle(cfg, loaded.where)
    for eps in ([0.9, 0.9], [0.15, 0.6], [0.5, 0.12]):
        fp = flight_points(cfg, [Conditions(400.0, 7000.0, 0.0, 0.0, None, tuple(eps))],
                           n_modes=0)[0]
        assert fp.phase == "upper_module"
        ap = autopilot_at(cfg, fp)
        sys = loop(fp, ap)
        acl = sys.A - sys.B @ np.linalg.solve(np.eye(1) + sys.D, sys.C)
        ours = np.linalg.eigvals(acl)
        ours = np.delete(ours, np.argmin(np.abs(ours)))
        ref = eigen_at(sv, np.array(eps))
        assert len(ours) == len(ref)
        for lam in ref:
            assert np.min(np.abs(ours - lam)) < 1e-8 * max(1.0, abs(lam))


def test_zoh_with_fractional_delay_against_quadrature():
    """Gamma blocks of the delayed zero-order hold against direct quadrature of
    int e^(A (T - s)) B over the interval where each input sample acts.  Tolerances: the
    quadrature's own error estimate (quad_vec's, x 2; ~7e-16 here) plus the exponential's
    16 (n + 1) max(kappa_exp, 1) u (expm_cond, computed here); Phi against scipy's expm
    within 2 x 16 n max(kappa_exp, 1) u (was: fixed 1e-12)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4))
    b = rng.normal(size=(4, 1))
    dt = 0.02
    eps = np.finfo(float).eps
    kappa = max(expm_cond(a * dt), 1.0)
    for delay in (0.0, 0.3 * dt, dt, 1.7 * dt):
        phi, g0, gam = _zoh_with_delay(a, b, dt, delay)
        ref = expm(a * dt)
        assert np.linalg.norm(phi - ref) <= 2 * 16 * 4 * kappa * eps * np.linalg.norm(ref)
        nd = int(np.floor(delay / dt + 1e-12))
        frac = delay - nd * dt
        want_rest, err_rest = quad_vec(lambda s: expm(a * (dt - s)) @ b, frac, dt)
        want_frac, err_frac = (quad_vec(lambda s: expm(a * (dt - s)) @ b, 0.0, frac) if frac
                               else (0 * b, 0.0))
        for got, want, err in ((gam[nd], want_rest, err_rest),
                               (gam[nd + 1], want_frac, err_frac)):
            tol = 2 * err + 16 * 5 * kappa * eps * np.abs(want).max(initial=0.0)
            np.testing.assert_allclose(got, want, rtol=0, atol=tol)
        assert g0 is gam[0]


def test_prewarped_tustin_is_exact_at_the_notch():
    """A bilinear transform prewarped at w maps s = j w to z = e^(j w T) exactly
    (Franklin-Powell, sec. 6.3.1): the discrete notch matches the continuous one there."""
    sec = (Section(23.0, 0.05, 23.0, 0.5),)
    dt = 0.02
    cont = filter_system(sec, "f", "x")
    disc = _tustin(cont, dt, 23.0)
    z = np.exp(1j * 23.0 * dt)
    hd = disc.C @ np.linalg.solve(z * np.eye(2) - disc.A, disc.B) + disc.D
    assert hd[0, 0] == pytest.approx(sections_response(sec, np.array([23.0]))[0], rel=1e-12)
    # unit DC gain of the section
    assert sections_response(sec, np.array([0.0]))[0] == pytest.approx(1.0)


def test_filter_state_space_equals_the_section_product():
    secs = (Section(30.0, 0.05, 30.0, 0.5), Section(60.0, 0.1, 45.0, 0.6))
    sys = filter_system(secs, "f", "x")
    w = np.array([0.1, 5.0, 30.0, 60.0, 300.0])
    got = _tf(sys, 1j * w)[:, 0, 0]
    np.testing.assert_allclose(got, sections_response(secs, w), rtol=1e-12)
