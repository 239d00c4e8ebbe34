"""In-process tests; the CLI runs of the same subject are in
tests/integration/test_trajectory_cli.py.  References and tolerances:

6-DOF trajectory: rocket equation, torque-free motion, orbits with and without J2,
US76 against published values, attitude algebra against scipy, geodetic against pymap3d,
the shipped ascent, bad input; the physics tests run on both right-hand sides (the readable
reference ``physics.flight.reference.rhs`` and the compiled ``physics.flight.compiled``),
and the compiled path flies the reference's ascent.  The kernels both share (geodetic,
atmosphere, gravity, quaternion, interpolation) are each tested against an independent
implementation (pymap3d, fluids, closed-form orbits, scipy's Rotation, numpy).

Tolerances against a reference (u = machine epsilon):

- test_rocket_equation_..., test_torque_free_axisymmetric_body, test_point_mass_orbit_...,
  test_attitude_kinematics_...: scipy's DOP853 at rtol 1e-12 on our right-hand sides
  against closed forms; the stated rtol per step accumulates over the 9..1188 steps to
  ~N rtol (at most 1.2e-9); 1e-9 relative (1e-8 absolute on w, 1e-9 on the DCM); measured
  at most 2e-11.
- test_j2_nodal_regression_...: 1 %, the first-order secular J2 rate against the
  orbit-averaged drift of the integrated orbit (measured 1.5e-4).
- test_us76_against_published_table: the table's printed digits, 1e-3 (speed of sound
  1e-4).
- test_us76_kernel_matches_fluids: ``fluids.ATMOSPHERE_1976`` (an independent
  implementation of the same formulas, run by numpy with its own SIMD exp/log/power, chosen
  by the CPU) against the compiled kernel (libm): a few ulps times the exponents (<= 34),
  below 1e-14; 1e-13.
- test_quaternion_algebra_against_scipy_rotation: scipy's Rotation, products of unit
  quaternion components (a few u); atol 1e-14 (with assert_allclose's default rtol 1e-7).
- test_fast_geodetic_matches_pymap3d: pymap3d's forward map is a closed form (error ~u R =
  1e-9 m, 1e-16 rad), so the tolerances (1e-9 deg, 1 mm) are our closed-form inverse's;
  the compiled kernel and its Python (``py_func``) run: the same IEEE operations, equal.
- test_interpolation_kernel_is_numpys_interp: ``np.interp`` itself; equal to the bit (the
  kernel repeats numpy's arithmetic, which the compiled tables rely on to agree with the
  reference's ``np.interp`` tables).
- test_guidance_layout_round_trips: the laws themselves: a law rebuilt from its packed
  vector (``unpack``) packs to the same vector and commands the same frame (equal: the
  same numbers in the same code).
- test_pymap3d_against_published_wgs84_values: the published constants' digits (1e-4 m, and
  1e-6 m for a); pymap3d's inverse at the pole (iterative, used by physics.earth) to the 1 mm
  the trajectory needs, not to its last digits (measured 1.8e-7 m).
- test_jet_valve_step_response_is_the_first_order_lag: the lag's closed form (delivered
  moment and its integral, the body rate) under a saturated command; scipy's DOP853 at rtol
  1e-12: 1e-9 relative (measured 1.0e-12).
- test_the_compiled_path_flies_the_reference_ascent: fixed-step RK4, so the step times do
  not depend on the right-hand side: exactly equal on any machine; states 1e-6 m, 1e-9 rad,
  the jets' valve moments 1e-6 N m through the jet phase (the two right-hand sides agree to
  rounding, amplified by the ascent); the valve's lag lengthened to 0.06 s for RK4's
  stability at 0.1 s steps.
- test_compiled_dop853_is_scipys_dop853: the same algorithm: equal evaluation counts as
  long as no step's error norm lies within the estimate's rounding of the acceptance
  threshold 1 (the step times differ by 1.3e-5 relative, i.e. error norms by ~1e-4; the
  nearest norm to 1 is 1.6e-2 away, measured); times 1e-4, states 1e-6 m.
- test_compiled_integrator_stops_at_the_ground_like_scipy: the ground times (54.234151,
  54.234149 s) differ by 2.6e-6 s, 8.5e-4 s from a 0.01 s rounding boundary of the message.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pymap3d
import pytest
from scipy.integrate import DenseOutput, OdeSolver, solve_ivp
from scipy.spatial.transform import Rotation

import launcher_cli.analyses.trajectory as traj
import launcher_cli.model.ascent as ASC
import launcher_cli.model.flight_model as FM
import launcher_cli.model.mass_tables as MT
from launcher_cli.config import load_config
from launcher_cli.physics.earth import (
    J2,
    MU,
    R_EQ,
    launch_state,
    nodal_regression_rate,
    orbit_elements,
)
from launcher_cli.physics.flight.atmosphere import TOP, us76, us76_kernel
from launcher_cli.physics.flight.compiled import compile_flight
from launcher_cli.physics.flight.geodetic import geodetic
from launcher_cli.physics.flight.gravity import gravity_j2
from launcher_cli.physics.flight.guidance import CoastLaw
from launcher_cli.physics.flight.interpolation import interp
from launcher_cli.physics.flight.quaternion import dcm_to_quat, quat_to_dcm
from launcher_cli.physics.flight.reference import FlightModel, rhs
from launcher_cli.physics.propulsion import G0

from ..conftest import CONFIGS


def free_model(**kw) -> FlightModel:
    base = dict(mass_props=lambda t: (1000.0, 5.0, 200.0, 3000.0), thrust=lambda t: (0.0, 0.0),
                aero=None, s_ref=1.0, command=lambda t, r, v: np.eye(3), wn=0.0, wn_roll=0.0,
                gravity=False, atmosphere=False)
    base.update(kw)
    return FlightModel(**base)


def _compiled_free(mass: tuple[float, ...], m_dot: float = 0.0, thrust: float = 0.0,
                   t_end: float = 1e6, **kw):
    """The compiled twin of free_model: mass m0 - m_dot t (linear: exact in the table),
    constant vacuum thrust; the command is never used (gains zero)."""
    m0, xcg, ix, it = mass
    rows = np.array([[m0, xcg, ix, it], [m0 - m_dot * t_end, xcg, ix, it]])
    th = [(0.0, t_end, 0.0, np.array([0.0, t_end]), np.array([thrust, thrust]))] if thrust \
        else []
    opts = dict(s_ref=1.0, wn=0.0, zeta=0.8, wn_roll=0.0, gravity=False, atmosphere=False)
    opts.update(kw)
    return compile_flight([(0.0, t_end, np.array([0.0, t_end]), rows)], th, None, None,
                          CoastLaw().packed(), **opts).rhs


def y0(r=(R_EQ + 500e3, 0.0, 0.0), v=(0.0, 0.0, 0.0), q=(1.0, 0, 0, 0), w=(0, 0, 0)):
    return np.concatenate([r, v, q, w, [0.0, 0.0], [0.0, 0.0, 0.0]]).astype(float)


@pytest.mark.parametrize("path", ["reference", "compiled"])
def test_rocket_equation_in_vacuum_without_gravity(path):
    """Constant thrust along the axis, mass falling at T/(Isp g0): dv = Isp g0 ln(m0/m1)."""
    thrust, isp, m0, tb = 20e3, 300.0, 1000.0, 60.0
    mdot = thrust / (isp * G0)
    fm = free_model(mass_props=lambda t: (m0 - mdot * t, 5.0, 200.0, 3000.0),
                    thrust=lambda t: (thrust, 0.0))
    f = (lambda t, y: rhs(t, y, fm)) if path == "reference" else _compiled_free(
        (m0, 5.0, 200.0, 3000.0), mdot, thrust, t_end=tb)
    sol = solve_ivp(f, (0, tb), y0(), method="DOP853", rtol=1e-12, atol=1e-12)
    dv = np.linalg.norm(sol.y[3:6, -1])
    assert dv == pytest.approx(isp * G0 * np.log(m0 / (m0 - mdot * tb)), rel=1e-9)


@pytest.mark.parametrize("path", ["reference", "compiled"])
def test_torque_free_axisymmetric_body(path):
    """Angular momentum (inertial) and energy conserved to 1e-9 over many periods; the body
    rates precess at lambda = (Ix - It)/It * wx (Goldstein, Classical Mechanics, 5.6)."""
    ix, it = 200.0, 3000.0
    fm = free_model(mass_props=lambda t: (1000.0, 5.0, ix, it))
    w0 = np.array([2.0, 0.3, 0.0])
    lam = (ix - it) / it * w0[0]
    t_end = 40 * 2 * np.pi / abs(lam)
    f = (lambda t, y: rhs(t, y, fm)) if path == "reference" else _compiled_free(
        (1000.0, 5.0, ix, it))
    sol = solve_ivp(f, (0, t_end), y0(w=w0), method="DOP853",
                    rtol=1e-12, atol=1e-13, dense_output=True)
    inertia = np.array([ix, it, it])
    h0 = quat_to_dcm(y0()[6:10]) @ (inertia * w0)
    e0 = 0.5 * w0 @ (inertia * w0)
    for t in np.linspace(0, t_end, 15):
        y = sol.sol(t)
        q = y[6:10] / np.linalg.norm(y[6:10])
        w = y[10:13]
        h = quat_to_dcm(q) @ (inertia * w)
        assert np.linalg.norm(h - h0) < 1e-9 * np.linalg.norm(h0)
        assert 0.5 * w @ (inertia * w) == pytest.approx(e0, rel=1e-9)
        wy = w0[1] * np.cos(lam * t)
        wz = -w0[1] * np.sin(lam * t)   # dw_y/dt = -lam w_z, dw_z/dt = lam w_y with this sign
        assert abs(w[1] - wy) < 1e-8 and abs(abs(w[2]) - abs(wz)) < 1e-8
        assert abs(np.linalg.norm(y[6:10]) - 1.0) < 1e-9, "unit quaternion"


@pytest.mark.parametrize("path", ["reference", "compiled"])
def test_point_mass_orbit_conserves_energy_and_momentum(path):
    """Full right-hand side, spherical gravity, one orbit: 1e-9 relative."""
    r = R_EQ + 700e3
    vc = np.sqrt(MU / r)
    fm = free_model(gravity=True, j2=False)
    f = (lambda t, y: rhs(t, y, fm)) if path == "reference" else _compiled_free(
        (1000.0, 5.0, 200.0, 3000.0), gravity=True, j2=False)
    state = y0(r=(r, 0, 0), v=(0, 0.8 * vc, 0.7 * vc))
    el0 = orbit_elements(state[0:3], state[3:6])
    period = 2 * np.pi * np.sqrt(el0.a**3 / MU)
    sol = solve_ivp(f, (0, period), state, method="DOP853", rtol=1e-12, atol=1e-6)
    el1 = orbit_elements(sol.y[0:3, -1], sol.y[3:6, -1])
    assert el1.energy == pytest.approx(el0.energy, rel=1e-9)
    assert np.linalg.norm(el1.h - el0.h) < 1e-9 * np.linalg.norm(el0.h)


def test_j2_nodal_regression_matches_the_analytic_rate():
    """A 700 km, 98.2 deg orbit over a day: RAAN drift within 1 % of -1.5 n J2 (R/p)^2 cos i
    (Vallado Eq. 9-41), orbit-averaged to remove the short-period terms."""
    r = R_EQ + 700e3
    inc = np.radians(98.2)
    v = np.sqrt(MU / r)
    s0 = np.array([r, 0, 0, 0, v * np.cos(inc), v * np.sin(inc)])
    sol = solve_ivp(lambda t, s: np.concatenate([s[3:], gravity_j2(*s[:3], J2)]),
                    (0, 86400.0), s0, method="DOP853", rtol=1e-11, atol=1e-4, dense_output=True)
    el = orbit_elements(s0[:3], s0[3:])
    period = 2 * np.pi * np.sqrt(el.a**3 / MU)

    def mean_raan(t0):
        ts = np.linspace(t0, t0 + period, 200)
        return np.mean(np.unwrap([orbit_elements(sol.sol(t)[:3], sol.sol(t)[3:]).raan
                                  for t in ts]))

    t_last = 86400.0 - period
    rate = (mean_raan(t_last) - mean_raan(0.0)) / t_last
    # mean elements: use the orbit-averaged semi-major axis for the analytic rate
    a_mean = np.mean([orbit_elements(sol.sol(t)[:3], sol.sol(t)[3:]).a
                      for t in np.linspace(0, period, 200)])
    ref = nodal_regression_rate(a_mean, 0.0, inc)
    assert rate == pytest.approx(ref, rel=0.01)
    assert ref > 0, "sun-synchronous-like orbits regress eastward"


def test_j2_nodal_regression_on_the_compiled_right_hand_side():
    """The same check through the compiled 18-state right-hand side (its own J2 gravity)."""
    r = R_EQ + 700e3
    inc = np.radians(98.2)
    v = np.sqrt(MU / r)
    f = _compiled_free((1000.0, 5.0, 200.0, 3000.0), gravity=True, j2=True, t_end=1e6)
    s0 = y0(r=(r, 0, 0), v=(0, v * np.cos(inc), v * np.sin(inc)))
    sol = solve_ivp(f, (0, 86400.0), s0, method="DOP853", rtol=1e-11,
                    atol=np.r_[[1e-4] * 6, [1e-6] * 12], dense_output=True)
    el = orbit_elements(s0[:3], s0[3:6])
    period = 2 * np.pi * np.sqrt(el.a**3 / MU)

    def mean_el(t0, key):
        return np.mean(np.unwrap([getattr(orbit_elements(sol.sol(t)[:3], sol.sol(t)[3:6]), key)
                                  for t in np.linspace(t0, t0 + period, 200)]))

    t_last = 86400.0 - period
    rate = (mean_el(t_last, "raan") - mean_el(0.0, "raan")) / t_last
    ref = nodal_regression_rate(np.mean([orbit_elements(sol.sol(t)[:3], sol.sol(t)[3:6]).a
                                         for t in np.linspace(0, period, 200)]), 0.0, inc)
    assert rate == pytest.approx(ref, rel=0.01)


@pytest.mark.parametrize("path", ["reference", "compiled"])
def test_jet_valve_step_response_is_the_first_order_lag(path):
    """The jets' valve in the rigid 6-DOF (lateral_jets' tau + delay, one lag per axis):
    a saturated pitch and yaw command (0.2-0.3 rad attitude errors, the jets' limit 200 N m
    far below the 5e3 N m asked) from a valve at rest gives ``M(t) = u (1 - e^(-t/tau))`` and,
    the body still at rest in roll so Euler's coupling is zero, ``w(t) = u/I_t (t - tau (1 -
    e^(-t/tau)))`` (closed form of the lag and its integral).  u is read from the same
    model without a valve (tau 0: the command itself acts) and is the limit.  scipy's
    DOP853 at rtol 1e-12 over 300 steps at most: 1e-9 relative (measured 1.0e-12)."""
    tau, lim, it = 0.03, 200.0, 3000.0
    kw = dict(wn=3.0, zeta=0.8, jet_force=100.0, jet_station=7.0, fins_active=False)
    state = y0(r=(R_EQ + 500e3, 0.0, 0.0), v=(7000.0 * np.cos(0.3), 1500.0,
                                              7000.0 * np.sin(0.3)))
    law = CoastLaw()
    if path == "reference":
        def model(t_j):
            fm = free_model(mass_props=lambda t: (1000.0, 5.0, 200.0, it), command=law.command,
                            jet_tau=t_j, **kw)
            return lambda t, y: rhs(t, y, fm)
    else:
        def model(t_j):
            return _compiled_free((1000.0, 5.0, 200.0, it), jet_tau=t_j, **kw)
    d0 = model(0.0)(0.0, state)
    u = it * d0[11:13]                        # the commands (pitch, yaw) acting at once
    assert np.allclose(np.abs(u), lim, rtol=1e-12), u
    f = model(tau)
    assert np.all(f(0.0, state)[10:13] == 0.0), "a valve at rest delivers nothing"
    ts = np.linspace(0.0, 10 * tau, 31)
    sol = solve_ivp(f, (0.0, ts[-1]), state, method="DOP853", rtol=1e-12, atol=1e-12,
                    t_eval=ts)
    m_want = np.outer(u, 1 - np.exp(-ts / tau))
    w_want = np.outer(u / it, ts - tau * (1 - np.exp(-ts / tau)))
    np.testing.assert_allclose(sol.y[16:18], m_want, rtol=1e-9, atol=1e-9 * lim)
    np.testing.assert_allclose(sol.y[11:13], w_want, rtol=1e-9, atol=1e-9 * lim / it * tau)
    assert np.all(sol.y[15] == 0.0) and np.all(sol.y[10] == 0.0), "no roll jets here"


# Published US76 layer boundaries (geopotential H [m]: T [K], p [Pa], rho [kg/m3]),
# U.S. Standard Atmosphere 1976 (NOAA/NASA/USAF), as tabulated at each layer base.
US76 = [(0.0, 288.15, 101325.0, 1.2250), (11000.0, 216.65, 22632.1, 0.363918),
        (20000.0, 216.65, 5474.89, 0.088035), (32000.0, 228.65, 868.019, 0.013225),
        (47000.0, 270.65, 110.906, 0.0014275), (71000.0, 214.65, 3.95642, 6.4211e-5)]


@pytest.mark.parametrize("h_geopot, t, p, rho", US76)
def test_us76_against_published_table(h_geopot, t, p, rho):
    z = 6356766.0 * h_geopot / (6356766.0 - h_geopot)     # geometric altitude
    a = us76(z)
    assert a.temperature == pytest.approx(t, rel=1e-3)
    assert a.pressure == pytest.approx(p, rel=1e-3)
    assert a.density == pytest.approx(rho, rel=1e-3)
    assert a.speed_of_sound == pytest.approx(np.sqrt(1.4 * 287.0531 * t), rel=1e-4)


def test_us76_kernel_matches_fluids():
    """The compiled US76 against fluids' ATMOSPHERE_1976 (1e-13); above 86 km fluids' 86 km
    temperature and speed of sound, no air; below 0 the sea-level state."""
    from fluids.atmosphere import ATMOSPHERE_1976

    for z in np.concatenate([np.linspace(-500.0, 100e3, 4001), [0.0, 11e3, 86e3]]):
        ref = ATMOSPHERE_1976(min(max(float(z), 0.0), TOP))
        t, p, rho, snd = us76_kernel(float(z))
        above = z >= TOP
        assert t == pytest.approx(ref.T, rel=1e-13)
        assert p == pytest.approx(0.0 if above else ref.P, rel=1e-13, abs=1e-300)
        assert rho == pytest.approx(0.0 if above else ref.rho, rel=1e-13, abs=1e-300)
        assert snd == pytest.approx(ref.v_sonic, rel=1e-13)


def test_atmosphere_is_zero_above_86_km():
    a = us76(90e3)
    assert a.density == 0.0 and a.pressure == 0.0 and a.speed_of_sound > 250


def test_quaternion_algebra_against_scipy_rotation():
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        ref = Rotation.from_quat(q, scalar_first=True).as_matrix()
        np.testing.assert_allclose(quat_to_dcm(q), ref, atol=1e-14)
        back = dcm_to_quat(ref)
        assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-12


@pytest.mark.parametrize("path", ["reference", "compiled"])
def test_attitude_kinematics_match_a_known_rotation(path):
    """Constant body rate on a sphere: the attitude after t is exp(w t) (scipy rotvec)."""
    fm = free_model(mass_props=lambda t: (1000.0, 5.0, 300.0, 300.0))
    f = (lambda t, y: rhs(t, y, fm)) if path == "reference" else _compiled_free(
        (1000.0, 5.0, 300.0, 300.0))
    w = np.array([0.3, -0.2, 0.5])
    sol = solve_ivp(f, (0, 7.0), y0(w=w), method="DOP853", rtol=1e-12, atol=1e-13)
    q = sol.y[6:10, -1] / np.linalg.norm(sol.y[6:10, -1])
    ref = Rotation.from_rotvec(w * 7.0).as_matrix()
    np.testing.assert_allclose(quat_to_dcm(q), ref, atol=1e-9)


def test_fast_geodetic_matches_pymap3d():
    rng = np.random.default_rng(4)
    cases = [(rng.uniform(-89, 89), rng.uniform(-180, 180), rng.uniform(-100.0, 2000e3))
             for _ in range(50)] + [(90.0, 0.0, 1000.0), (-90.0, 0.0, 50e3)]
    for lat, lon, h in cases:
        x, y, z = pymap3d.geodetic2ecef(lat, lon, h)
        la, lo, hh = geodetic(x, y, z)
        assert geodetic.py_func(x, y, z) == (la, lo, hh)
        assert abs(np.degrees(la) - lat) < 1e-9 and abs(hh - h) < 1e-3
        if abs(lat) < 90.0:                     # the pole's longitude is any
            assert abs(np.degrees(lo) - lon) < 1e-9


def test_interpolation_kernel_is_numpys_interp():
    """At nodes, between them, beyond both ends, on a table with a repeated value."""
    rng = np.random.default_rng(6)
    xp = np.cumsum(rng.uniform(0.1, 2.0, 40))
    fp = rng.normal(size=40)
    fp[10:13] = fp[10]
    xs = np.concatenate([xp, rng.uniform(xp[0] - 5.0, xp[-1] + 5.0, 2000), [xp[0], xp[-1]]])
    np.testing.assert_array_equal([interp(x, xp, fp) for x in xs], np.interp(xs, xp, fp))


def test_guidance_layout_round_trips():
    """Every law: unpack(packed()) is the same law (its vector and its command)."""
    from launcher_cli.physics.flight.guidance import (
        AscentLaw,
        CircularisationLaw,
        PitchProgramme,
        unpack,
    )

    n = np.array([0.1, -0.9, 0.3]) / np.linalg.norm([0.1, -0.9, 0.3])
    y_pl = np.array([0.0, 1.0, 0.0])
    laws = [AscentLaw(8.0, 14.0, 0.25, y_pl),
            AscentLaw(8.0, 14.0, 0.25, y_pl, PitchProgramme(120.0, 0.4, -0.004, n)),
            CoastLaw(), CircularisationLaw(n)]
    r, v = np.array([R_EQ + 2e5, 1e5, 3e5]), np.array([100.0, 6500.0, 2000.0])
    for law in laws:
        back = unpack(*law.packed())
        assert type(back) is type(law)
        np.testing.assert_array_equal(back.packed()[1], law.packed()[1])
        for t in (5.0, 10.0, 60.0, 200.0):
            np.testing.assert_array_equal(back.command(t, r, v), law.command(t, r, v))


def test_pymap3d_against_published_wgs84_values():
    """WGS-84 (NIMA TR8350.2): the pole lies at the semi-minor axis b = 6356752.314245 m,
    the equator/Greenwich point at a = 6378137 m."""
    assert pymap3d.geodetic2ecef(90.0, 0.0, 0.0)[2] == pytest.approx(6356752.314245, abs=1e-4)
    assert pymap3d.geodetic2ecef(0.0, 0.0, 0.0)[0] == pytest.approx(6378137.0, abs=1e-6)
    lat, lon, h = pymap3d.ecef2geodetic(0.0, 0.0, 6356752.314245 + 1000.0)
    assert lat == pytest.approx(90.0) and h == pytest.approx(1000.0, abs=1e-3)


def test_launch_pad_rotates_with_the_earth():
    r, v = launch_state(np.radians(5.236), np.radians(-52.775), 0.0)
    assert np.linalg.norm(v) == pytest.approx(7.2921150e-5 * np.hypot(r[0], r[1]))
    assert np.linalg.norm(v) == pytest.approx(463.0, abs=2.0)


# ----------------------------------------------------------------------------- fast path

class _RK4(OdeSolver):
    """Classical RK4 at a fixed step (cubic Hermite dense output): its steps do not depend
    on the right-hand side, so two right-hand sides that agree to rounding fly the same
    trajectory to rounding (an adaptive integrator's step choice amplifies an ulp to its
    own error level across the control law's switches)."""

    h = 0.1

    def __init__(self, fun, t0, y0, t_bound, vectorized=False, **_):
        super().__init__(fun, t0, y0, t_bound, vectorized)
        self.f = self.fun(self.t, self.y)
        self.t_old = self.y_old = self.f_old = None

    def _step_impl(self):
        t, y, k1 = self.t, self.y, self.f
        h = min(self.h, self.t_bound - t)
        k2 = self.fun(t + h / 2, y + h / 2 * k1)
        k3 = self.fun(t + h / 2, y + h / 2 * k2)
        k4 = self.fun(t + h, y + h * k3)
        self.t_old, self.y_old, self.f_old = t, y, k1
        self.t = t + h if self.t_bound - (t + h) > 1e-12 else self.t_bound
        self.y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.f = self.fun(self.t, self.y)
        return True, None

    def _dense_output_impl(self):
        return _Hermite(self.t_old, self.t, self.y_old, self.y, self.f_old, self.f)


class _Hermite(DenseOutput):
    def __init__(self, t0, t1, y0, y1, f0, f1):
        super().__init__(t0, t1)
        self.y0, self.y1, self.f0, self.f1, self.h = y0, y1, f0, f1, t1 - t0

    def _call_impl(self, t):
        s = (np.atleast_1d(t) - self.t_old) / self.h
        h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
        h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
        out = (np.outer(self.y0, h00) + np.outer(self.f0, h10 * self.h) +
               np.outer(self.y1, h01) + np.outer(self.f1, h11 * self.h))
        return out[:, 0] if np.ndim(t) == 0 else out


def _attitude_angle(qa, qb):
    qa, qb = qa / np.linalg.norm(qa), qb / np.linalg.norm(qb)
    return 2 * np.arccos(min(1.0, abs(float(qa @ qb))))


def test_the_compiled_path_flies_the_reference_ascent():
    """Today's trajectory (the readable ``physics.flight.rhs``) and the compiled path, the
    same integrator steps, lift-off to the last solid burn-out (stage 1 on the fins, the
    pitch programme on the jets through their valve, at the shipped solved rate): 1e-6 m
    and 1e-9 rad, the valve's moments 1e-6 N m.  The valve's lag is 0.06 s here (0.05 s
    plus the 0.01 s delay; shipped 0.03 s): RK4's stability interval on the real axis is
    h / tau < 2.785, and 0.1 s steps on a 0.03 s lag diverge."""
    lc = load_config(CONFIGS / "launcher.yaml",
                     ["mission.guidance.upper_pitch_rate_deg_s=-0.1909",
                      "vehicle.effectors.lateral_jets.time_constant_s=0.05"])
    fast = traj.fly(lc, method=_RK4, stop_at_last_burnout=True)
    ref = traj.fly(lc, method=_RK4, stop_at_last_burnout=True, reference=True)
    assert fast.rhs_evaluations == ref.rhs_evaluations
    for sf, sr in zip(fast.segments, ref.segments, strict=True):
        np.testing.assert_array_equal(sf.t, sr.t)
    a, b = fast.segments[-1].y[-1], ref.segments[-1].y[-1]
    assert fast.segments[-1].t[-1] == pytest.approx(fast.mission.t_last)
    assert np.linalg.norm(a[0:3] - b[0:3]) < 1e-6
    assert np.linalg.norm(a[3:6] - b[3:6]) < 1e-8
    assert _attitude_angle(a[6:10], b[6:10]) < 1e-9
    assert np.abs(a[10:15] - b[10:15]).max() < 1e-9
    assert np.abs(a[15:18] - b[15:18]).max() < 1e-6


def test_compiled_right_hand_side_matches_the_reference_in_every_phase():
    """Random states through each phase's model (fins, programme, coast, circularisation):
    the same derivative to rounding; the thrust table is thrust_of exactly."""
    from launcher_cli.physics.flight.compiled import thrust_kernel
    from launcher_cli.physics.flight.guidance import (
        AscentLaw,
        CircularisationLaw,
        PitchProgramme,
    )

    lc = load_config(CONFIGS / "launcher.yaml")
    ms = traj.build_mission(lc.config, lc.where)
    t_rel, s0 = ASC.release(ms)
    n = np.array([0.1, -0.9, 0.3]) / np.linalg.norm([0.1, -0.9, 0.3])
    ascent = AscentLaw(8.0, 14.0, np.radians(14.0), ms.y_plane)
    laws = [(ascent, True, (0.0, ms.t_bo1)),
            (AscentLaw(8.0, 14.0, np.radians(14.0), ms.y_plane,
                       PitchProgramme(ms.t_bo1, 0.4, -0.004, n)), False, (ms.t_bo1, ms.t_last)),
            (CoastLaw(), False, (ms.t_last, ms.t_last + 600.0)),
            (CircularisationLaw(n), False, (ms.t_last, ms.t_last + 600.0))]
    rng = np.random.default_rng(3)
    for law, fins, (t0, t1) in laws:
        ref = FM.reference_model(ms, law.command, ms.tables, ms.thrust, fins)
        fast = FM.compiled_model(ms, law, ms.tables, ms.thrust_table, fins)
        for _ in range(200):
            t = rng.uniform(t0, t1)
            y = s0.copy()
            y[0:3] *= 1 + rng.uniform(0, 0.05)
            y[3:6] += rng.normal(0, 1500.0, 3)
            y[6:10] += rng.normal(0, 0.3, 4)
            y[10:13], y[13:15] = rng.normal(0, 0.1, 3), rng.normal(0, 0.1, 2)
            y[15:18] = rng.normal(0, 500.0, 3)
            a, b = fast.rhs(t, y), rhs(t, y, ref)
            assert ref.jet_tau > 0 and np.any(b[15:18] != 0.0)
            scale = np.r_[[np.abs(b[0:3]).max()] * 3, [np.abs(b[3:6]).max()] * 3,
                          [np.abs(b[6:10]).max()] * 4, [np.abs(b[10:13]).max()] * 3,
                          [np.abs(b[13:15]).max()] * 2, [np.abs(b[15:18]).max()] * 3] + 1e-300
            assert np.abs(a - b).max(initial=0) <= 1e-9 * scale.max()
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * float(np.abs(b).max()))
            assert np.all(np.abs(a - b) <= 1e-9 * scale), (t, a - b, scale)
    tab = FM.compiled_model(ms, ascent, ms.tables, ms.thrust_table)
    for t in np.linspace(-1.0, ms.t_last + 5.0, 5001):
        assert thrust_kernel(t, tab.thrust_seg, tab.thrust_t, tab.thrust_f, tab.thrust_n) == \
            ms.thrust(float(t))


def test_stage1_fins_fly_the_margins_autopilot():
    """One model of the vehicle: while the fins are active the trajectory's fin command (both
    right-hand sides) is the margins loop's law at the same t, ``autopilot_at`` gains and
    pitch_loop's ``delta = -(K_a theta + K_r q)`` (theta nose up; in yaw psi nose right, the
    mirror image, effectors.py's +y force aft giving a negative yaw moment: ``K_a psi + K_r
    r``).  The state's fins are set to that command: the actuator rate must be zero (tau
    (ddelta/dt) below 1e-6 rad: the 6-DOF's error is sin(theta), K_a theta^3/6 <= 3e-7 rad
    at 5 mrad and K_a <= 15, the errors scaled by 10 s / K_r where K_r > 10 s), and moving
    them by 0.01 rad gives -0.01/tau.  The jets carry no pitch or yaw then (roll only)."""
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.flight.guidance import AscentLaw

    lc = load_config(CONFIGS / "launcher.yaml")
    cfg = lc.config
    ms = traj.build_mission(cfg, lc.where)
    g = cfg.mission.guidance
    law = AscentLaw(g.vertical_rise_s, g.vertical_rise_s + g.kick_duration_s,
                    np.radians(g.pitch_kick_deg), ms.y_plane)
    t_rel, s0 = ASC.release(ms)
    ref = FM.reference_model(ms, law.command, ms.tables, ms.thrust, True)
    fast = FM.compiled_model(ms, law, ms.tables, ms.thrust_table, True)
    tau = ref.fin_tau
    rng = np.random.default_rng(7)
    for t in (5.0, 25.0, 45.5, 90.0):              # before, inside and after the schedule
        fp = flight_points(cfg, [Conditions(t, 300.0, 20e3, 0.9)], n_modes=0, slosh=False)[0]
        ap = autopilot_at(cfg, fp)
        assert fp.phase == "fins"
        y = s0.copy()
        y[0:3] *= 1 + 5e3 / np.linalg.norm(y[0:3])   # 5 km up: qbar > 0
        y[3:6] = 400.0 * y[0:3] / np.linalg.norm(y[0:3]) + rng.normal(0, 30.0, 3)
        c_ci = law.command(t, y[0:3], y[3:6])
        # the errors scaled down where the gains are large (K_r up to 90 s at low dynamic
        # pressure, before 16 s) so that the command stays inside the fins' 20 deg
        k = min(1.0, 10.0 / ap.rate_gain)
        theta, psi = k * rng.uniform(-5e-3, 5e-3, 2)
        rot = Rotation.from_rotvec([0.0, theta, 0.0]) * Rotation.from_rotvec([0, 0, psi])
        y[6:10] = dcm_to_quat(c_ci @ rot.as_matrix())
        y[10:13] = k * rng.normal(0, 5e-3, 3)
        q, r = y[11], y[12]
        want_p = -(ap.attitude_gain * theta + ap.rate_gain * q)
        want_y = ap.attitude_gain * psi + ap.rate_gain * r
        assert max(abs(want_p), abs(want_y)) < np.radians(20.0)     # not at the limit
        assert abs(want_p) > 1e-3
        y[13], y[14] = want_p, want_y
        for f in (fast.rhs, lambda tt, yy: rhs(tt, yy, ref)):
            d = f(t, y)
            assert abs(d[13]) * tau < 1e-6 and abs(d[14]) * tau < 1e-6, (t, d[13:15])
            y2 = y.copy()
            y2[13] += 0.01
            assert f(t, y2)[13] == pytest.approx(-0.01 / tau, rel=1e-4)
        # no pitch/yaw jet moment: the pitch acceleration is the fins' and aerodynamics' only
        no_jets = FM.reference_model(ms, law.command, ms.tables, ms.thrust, True)
        no_jets = type(no_jets)(**{**no_jets.__dict__, "jet_force": 0.0})
        np.testing.assert_allclose(rhs(t, y, no_jets)[11:13], rhs(t, y, ref)[11:13],
                                   rtol=1e-12, atol=1e-15)


def test_stage1_fin_schedule_the_trajectory_cannot_fly_is_bad_input():
    """An integral gain (no integrator state in the 6-DOF) or no schedule with grid fins:
    a ConfigError naming the key, before anything is flown."""
    from launcher_cli.errors import ConfigError

    n = len(load_config(CONFIGS / "launcher.yaml").config.vehicle.autopilot.gains.time_s)
    lc = load_config(CONFIGS / "launcher.yaml",
                     [f"vehicle.autopilot.gains.integral={[0.0] * (n - 1) + [0.5]}"])
    with pytest.raises(ConfigError, match="gains.integral: 'lvdyn trajectory' flies"):
        traj.build_mission(lc.config, lc.where)
    lc = load_config(CONFIGS / "launcher.yaml", [f"vehicle.autopilot.gains.integral={[0.0] * n}"])
    assert traj.build_mission(lc.config, lc.where).fin_gains is not None
    lc = load_config(CONFIGS / "launcher.yaml", ["vehicle.autopilot.gains=null"])
    with pytest.raises(ConfigError, match="vehicle.autopilot.gains: the trajectory"):
        traj.build_mission(lc.config, lc.where)


# ----------------------------------------------------------------------------- integrator

def _kepler(r0, v0, ts):
    """Two-body positions at the times ts from (r0, v0): Kepler's equation by Newton in the
    perifocal frame (Vallado, Fundamentals of Astrodynamics, Algorithm 2), and the time of
    the next apogee (eccentric anomaly pi)."""
    h = np.cross(r0, v0)
    e_vec = np.cross(v0, h) / MU - r0 / np.linalg.norm(r0)
    e = np.linalg.norm(e_vec)
    p_hat = e_vec / e
    q_hat = np.cross(h, p_hat) / np.linalg.norm(h)
    a = 1.0 / (2.0 / np.linalg.norm(r0) - v0 @ v0 / MU)
    n = np.sqrt(MU / a**3)
    e0 = np.arctan2((r0 @ v0) / (e * np.sqrt(MU * a)), (1 - np.linalg.norm(r0) / a) / e)
    m0 = e0 - e * np.sin(e0)
    out = []
    for t in ts:
        m = m0 + n * t
        ecc = m
        for _ in range(50):
            ecc -= (ecc - e * np.sin(ecc) - m) / (1 - e * np.cos(ecc))
        out.append(a * (np.cos(ecc) - e) * p_hat + a * np.sqrt(1 - e * e) * np.sin(ecc) * q_hat)
    return np.array(out), ((np.pi - m0) % (2 * np.pi)) / n


def _kepler_case():
    cf = compile_flight

    rows = np.array([[1000.0, 5.0, 200.0, 3000.0]] * 2)
    fm = cf([(0.0, 1e7, np.array([0.0, 1e7]), rows)], [], None, None, CoastLaw().packed(),
            s_ref=1.0, wn=0.0, zeta=0.8, wn_roll=0.0, gravity=True, atmosphere=False, j2=False)
    r = R_EQ + 700e3
    vc = np.sqrt(MU / r)
    return fm, y0(r=(r, 0, 0), v=(0.1 * vc, 0.8 * vc, 0.7 * vc), w=(0.01, 0.02, 0.0))


def test_compiled_dop853_flies_a_kepler_orbit_and_finds_its_apogee():
    """Spherical gravity, e = 0.15, one and a half periods at rtol 1e-11 (atol rtol x
    ATOL_SCALE): the dense output at 500 times within 1e-5 m of the two-body solution (a
    tolerance of 1e-11 x 7e6 m = 7e-5 m per step; observed 1.8e-7 m over 650 steps), the
    apogee event within 1e-8 s of the analytic time of eccentric anomaly pi (observed
    1.4e-11 s)."""
    from launcher_cli.physics.flight import integrator as fi

    fm, s0 = _kepler_case()
    rtol = 1e-11
    atol = rtol * FM.ATOL_SCALE
    _, t_apo = _kepler(s0[0:3], s0[3:6], [0.0])
    period = 2 * np.pi * np.sqrt((1.0 / (2 / np.linalg.norm(s0[0:3]) -
                                         s0[3:6] @ s0[3:6] / MU)) ** 3 / MU)
    run = fi.dop853(fm, 0.0, 1.5 * period, s0, rtol, atol, 60.0)
    assert run.status == fi.STATUS_FINISHED and run.t[-1] == 1.5 * period
    ts = np.linspace(0.0, 1.5 * period, 500)
    exact, _ = _kepler(s0[0:3], s0[3:6], ts)
    err = np.linalg.norm(run.sol(ts)[0:3].T - exact, axis=1)
    assert err.max() < 1e-5, err.max()
    assert np.linalg.norm(run.y[0:3, -1] - exact[-1]) < 1e-5
    ev = fi.dop853(fm, 0.0, 1.5 * period, s0, rtol, atol, 60.0, fi.EVENT_APOGEE)
    assert ev.status == fi.STATUS_EVENT and ev.t[-1] == ev.t_events[1][0]
    assert abs(ev.t[-1] - t_apo) < 1e-8, (ev.t[-1], t_apo)
    assert abs(ev.y[0:3, -1] @ ev.y[3:6, -1]) < 1e-3 * np.linalg.norm(ev.y[0:3, -1])
    # the event's last step keeps its whole interpolant: the state at the event is it
    np.testing.assert_allclose(ev.sol(ev.t[-1]), ev.y[:, -1], rtol=0, atol=1e-9)


def test_compiled_dop853_is_scipys_dop853():
    """The same algorithm as scipy's solve_ivp(method='DOP853') on the same compiled
    right-hand side: the same number of evaluations and steps, the steps' times within 1e-4
    relative (after the first, tiny, steps the error estimate is ~2.5e-9 m, a few ulps of a
    7e6 m position: its rounding depends on the summation order of the stages, and sets the
    next step through err^(-1/8); observed 1.5e-5), the state and the dense output within
    1e-6 m, the apogee within 1e-9 s."""
    from launcher_cli.physics.flight import integrator as fi

    fm, s0 = _kepler_case()
    rtol = 1e-9
    atol = rtol * FM.ATOL_SCALE
    calls = [0]

    def f(t, y):
        calls[0] += 1
        return fm.rhs(t, y)

    def apogee(t, y):
        return y[0:3] @ y[3:6]

    apogee.terminal, apogee.direction = True, -1
    ref = solve_ivp(f, (0.0, 9000.0), s0, method="DOP853", rtol=rtol, atol=atol,
                    max_step=60.0, dense_output=True, events=[apogee])
    ours = fi.dop853(fm, 0.0, 9000.0, s0, rtol, atol, 60.0, fi.EVENT_APOGEE)
    assert ours.nfev == calls[0] and len(ours.t) == len(ref.t)
    np.testing.assert_allclose(ours.t, ref.t, rtol=1e-4)
    assert abs(ours.t_events[1][0] - ref.t_events[0][0]) < 1e-9
    assert np.abs(ours.y[0:3, -1] - ref.y[0:3, -1]).max() < 1e-6
    tq = np.linspace(0.0, ref.t[-1], 301)
    assert np.abs(ours.sol(tq)[0:3] - ref.sol(tq)[0:3]).max() < 1e-6


def test_compiled_integrator_flies_the_scipy_ascent():
    """The shipped ascent to the last solid burn-out (rate fixed at the shipped solution),
    compiled DOP853 loop against scipy's DOP853, both at rtol 1e-8 on the compiled
    right-hand side: each within 1 m (the benchmark's accuracy target) of an rtol 1e-12
    flight (observed 0.04 m and 0.01 m), so within 2 m of each other, and about the same
    work (their step sequences differ by rounding only: evaluations within 5 %, observed
    1.2 %)."""
    lc = load_config(CONFIGS / "launcher.yaml",
                     ["mission.guidance.upper_pitch_rate_deg_s=-0.1909"])
    ours = traj.fly(lc, rtol=1e-8, stop_at_last_burnout=True)
    sci = traj.fly(lc, rtol=1e-8, stop_at_last_burnout=True, integrator="scipy")
    best = traj.fly(lc, rtol=1e-12, stop_at_last_burnout=True)
    a, b, c = (r.segments[-1].y[-1] for r in (ours, sci, best))
    assert np.linalg.norm(a[0:3] - c[0:3]) < 1.0 and np.linalg.norm(b[0:3] - c[0:3]) < 1.0
    assert np.linalg.norm(a[0:3] - b[0:3]) < 2.0
    assert abs(ours.rhs_evaluations - sci.rhs_evaluations) < 0.05 * sci.rhs_evaluations
    # the same dense output through the segments (history at 1 s), within 2 m
    ha, hb = traj.history(ours, 1.0), traj.history(sci, 1.0)
    np.testing.assert_array_equal(ha.time, hb.time)
    assert np.abs(ha.position_eci - hb.position_eci).max() < 2.0


def test_compiled_integrator_stops_at_the_ground_like_scipy():
    """A 75 deg pitch kick flies into the ground: both integrators stop there with the same
    message (exit 1 in the CLI), at the same time to the 0.01 s printed."""
    from launcher_cli.errors import AnalysisError

    lc = load_config(CONFIGS / "launcher.yaml",
                     ["mission.guidance.upper_pitch_rate_deg_s=-0.1909",
                      "mission.guidance.pitch_kick_deg=75.0"])
    msgs = []
    for integrator in ("compiled", "scipy"):
        with pytest.raises(AnalysisError, match="hit the ground at t = ") as e:
            traj.fly(lc, rtol=1e-8, stop_at_last_burnout=True, integrator=integrator)
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1]


def test_mission_tables_are_rebuilt_for_another_vehicle():
    """The solid phases' mass tables are cached per vehicle: the same config reuses them
    (read-only), a dispersed payload mass gets its own (the lift-off mass moves by the
    payload difference, checked against the beam model directly)."""
    lc = load_config(CONFIGS / "launcher.yaml")
    a = traj.build_mission(lc.config, lc.where)
    b = traj.build_mission(lc.config, lc.where)
    assert a.tables[0][3] is b.tables[0][3] and not a.tables[0][3].flags.writeable
    m_pay = lc.config.vehicle.payload.mass_kg
    lc2 = load_config(CONFIGS / "launcher.yaml", [f"vehicle.payload.mass_kg={m_pay + 100.0}"])
    c = traj.build_mission(lc2.config, lc2.where)
    assert c.tables[0][3][0, 0] == pytest.approx(a.tables[0][3][0, 0] + 100.0, rel=1e-12)
    direct = MT.mass_row(lc2.config.vehicle, 0.0, None, c.diam)
    assert c.tables[0][3][0, 0] == direct[0]


def test_numba_cache_of_the_flight_is_dropped_when_its_dependencies_change(tmp_path):
    """numba checks only a function's own file: the integrator compiles in the compiled
    right-hand side, which compiles in the kernels and earth's constants, so the package's
    cache is dropped when the sources it depends on hash differently from the stamp, and
    kept when they do not; every module of the package and physics/earth.py are hashed."""
    from launcher_cli.physics.flight import cache

    here = Path(cache.__file__).parent
    assert set(cache.CACHE_DEPENDENCIES) == {p.name for p in here.glob("*.py")} | {
        "../earth.py"}
    files = ["integrator._dop853-1.py311.nbi", "compiled.rhs_kernel-2.py311.1.nbc",
             "geodetic.geodetic-3.py311.nbi"]
    for n in files:
        (tmp_path / n).write_text("x")
    (tmp_path / cache.STAMP).write_text("an older source")
    assert cache.drop_stale_cache(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [cache.STAMP]
    (tmp_path / files[0]).write_text("x")
    assert not cache.drop_stale_cache(tmp_path) and (tmp_path / files[0]).exists()
