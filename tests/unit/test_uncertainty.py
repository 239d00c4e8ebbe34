"""The uncertainty model of the field and the pitch loop's bending coupling terms.

test: reference, tolerance, why.

- test_one_unit_slope_error_breaks_a_cancelling_blend: closed form of the blend (the
  blended slope is 0.15 (1 - w) s_1 when unit 1 is 15 % off); 1e-12 relative (a two-term
  sum); the loop's IMU-channel change equals the modal closed form ``0.15 (1 - w) s_1
  Z(x_e) F / (M (s^2 + 2 zeta w s + w^2))`` to 1e-9 (LU solve of an 8-state system near
  the mode, cond ~1e4: ~1e-12, x 1e3 margin).
- test_thrust_follower_shifts_the_mode_by_the_closed_form: the mode of a body made rigid by a
  huge mass and inertia (1e15: the back-coupling is 1e-15 relative) has
  ``w'^2 = w^2 + T Z(x_n) Z'(x_n) / M``; eigenvalues to 1e-9 relative (eig of a well
  separated 6x6, ~1e-14; the residual back-coupling 1e-12).
- test_bending_aerodynamics_against_the_closed_form: the same body, aero and fins: the mode's
  polynomial ``s^2 + (2 zeta w + sum N Z^2 / (V M)) s + w^2 + sum N Z Z' / M``; 1e-9.
- test_slosh_bending_two_mass_closed_form: a mode and a pendulum on the same huge body:
  ``lambda^2 (M l - m l Z^2) - lambda M (a + w^2 l) + M w^2 a = 0`` (lambda = omega^2,
  Lagrange's equations of the hinge moving with the mode); 1e-8 relative (a quadratic's
  roots, cancellation ~1e-12).
- test_terms_switch_off_to_the_old_model: switches off give the plant without the terms
  exactly (the same arithmetic, 0 tolerance on A).
- test_zoh_aliases_a_mode_above_nyquist: the sampled loop against the z-transform closed form
  of the ZOH of ``mu/s^2`` and of one lightly damped mode at 1.6 x Nyquist (step response
  transform, Franklin-Powell-Workman tables); 1e-9 relative to the peak (expm of a 6x6
  at dt, 1e-14; the closed form's own rounding near the pole, 1e-11); its peak sits at the
  alias ``2 pi / T - w_d`` to the grid step.
- test_anti_alias_filter_in_the_continuous_loop: the channel's response divided by the loop
  without it equals the Butterworth ``w^2 / (w^2 - v^2 + i sqrt(2) w v)``; 1e-12.
- test_slosh_mass_keeps_the_liquid: the total mass and first moment of the frozen vehicle
  are kept (closed form); 1e-12.
- test_vertex_set_is_bounded_and_has_each_extreme, test_scan_points_and_search_draws,
  test_expand_members: the construction's own definition (counts, values), exact.
- test_shipped_configs_carry_the_field_uncertainty: the shipped vehicles load with every
  default of the D-CASES table on and expand to one slope per unit and mode; exact.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from launcher_cli.config import load_config
from launcher_cli.config.schema import Dispersion
from launcher_cli.model.dispersions import (
    dispersion_sample,
    expand_members,
    scan_points,
    vertex_set,
)
from launcher_cli.physics.pitch_loop import (
    Autopilot,
    FlightPoint,
    Mode,
    Pendulum,
    discrete_loop,
    disperse,
    loop,
    member_keys,
    plant,
    unit_key,
)

from ..conftest import CONFIGS

BIG = 1.0e15


def _tf(sys, s, i=0):
    n = sys.A.shape[0]
    return np.array([(sys.C[i] @ np.linalg.solve(x * np.eye(n) - sys.A, sys.B[:, 0])
                      + sys.D[i, 0]) for x in s])


def _point(modes=(), pendulums=(), mass=1.0e4, inertia=1.0e4, **kw) -> FlightPoint:
    base = dict(time=10.0, velocity=300.0, dynamic_pressure=0.0, mach=1.0, thrust=0.0,
                axial_force=0.0, mass=mass, cg=5.0, pitch_inertia=inertia,
                body_mass=mass - sum(p.mass for p in pendulums), body_cg=5.0,
                body_inertia=inertia, normal_force_slope=0.0, cp_station=4.0,
                effector="fins", effector_station=10.0, effector_force=1.0e4,
                actuator_kind="second", actuator_frequency=None, actuator_damping=0.7,
                actuator_time_constants=(), actuator_delay=0.0, imu_station=1.0,
                gyro_station=1.0, imu_bandwidth=None, gyro_bandwidth=None,
                modes=tuple(modes), pendulums=tuple(pendulums), phase="fins",
                bending_aerodynamics=False)
    base.update(kw)
    return FlightPoint(**base)


def _mode_eigs(sys, w0):
    lam = np.linalg.eigvals(sys.A)
    lam = lam[np.abs(lam) > 0.2 * w0]
    return np.sort_complex(lam[lam.imag > 0])


def test_one_unit_slope_error_breaks_a_cancelling_blend():
    s1, s2, w = 0.035, -0.066, None
    w = s1 / (s1 - s2)                        # (1 - w) s1 + w s2 = 0
    md = Mode("bending_1", 60.0, 0.005, 2000.0, 0.8, 0.1, (s1, s2), (s1, s2),
              (1 - w, w), (1 - w, w))
    fp = _point([md], imu_units=("imu", "imu.blend"), gyro_units=("imu", "imu.blend"))
    assert abs(md.imu_slope) < 1e-17
    fpd = disperse(fp, {unit_key("imu", "bending_1"): 0.15}, 30.0)
    got = fpd.modes[0].imu_slope
    assert got == pytest.approx(0.15 * (1 - w) * s1, rel=1e-12)
    assert fpd.modes[0].gyro_slope == pytest.approx(0.15 * (1 - w) * s1, rel=1e-12)
    # a blanket slope error keeps the cancellation (what mode_slope did)
    assert abs(disperse(fp, {"mode_slope": 0.15}, 30.0).modes[0].imu_slope) < 1e-17
    assert abs(disperse(fp, {"sensor_slope": 0.15}, 30.0).modes[0].imu_slope) < 1e-17
    s = 1j * np.array([40.0, 59.0, 60.0, 61.0, 90.0])
    diff = _tf(plant(fpd), s) - _tf(plant(fp), s)
    want = got * md.effector_displacement * fp.effector_force / md.generalized_mass / (
        s * s + 2 * md.damping_ratio * md.omega * s + md.omega**2)
    np.testing.assert_allclose(diff, want, rtol=1e-9)
    # and the whole loop's response near the mode moves by the same modal term
    ap = Autopilot(2.0, 0.3)
    lw = np.array([59.0, 60.0, 61.0])
    dl = loop(fpd, ap).response(lw) - loop(fp, ap).response(lw)
    # (the rate gyro's units are the same two: K_r s times the same modal term)
    np.testing.assert_allclose(dl, (ap.attitude_gain + ap.rate_gain * s[1:4]) * want[1:4],
                               rtol=1e-9)
    # the member names: one per distinct unit and mode
    assert member_keys(fp)["sensor_slope"] == [unit_key("imu", "bending_1"),
                                               unit_key("imu.blend", "bending_1")]


def test_thrust_follower_shifts_the_mode_by_the_closed_form():
    zn, sn, w0, gm, thrust = 0.9, 0.047, 40.0, 3000.0, 2.3e6
    md = Mode("bending_1", w0, 0.0, gm, 0.5, 0.0, 0.01, 0.01, nozzle_displacement=zn,
              nozzle_slope=sn)
    fp = _point([md], mass=BIG, inertia=BIG, thrust=thrust, nozzle_station=30.0)
    want = np.sqrt(w0**2 + thrust * zn * sn / gm)
    got = _mode_eigs(plant(fp, drift=False), w0)
    np.testing.assert_allclose(got, [1j * want], rtol=1e-9)
    off = _mode_eigs(plant(replace(fp, thrust_follower=False), drift=False), w0)
    np.testing.assert_allclose(off, [1j * w0], rtol=1e-9)
    # the force reaches the rigid body too: lateral -T Z'(x_n) per unit eta
    sys = plant(fp, drift=True)
    i_eta = sys.states.index("eta_bending_1")
    i_zdd = sys.states.index("drift_velocity")
    assert sys.A[i_zdd, i_eta] == pytest.approx(-thrust * sn / BIG, rel=1e-12)


def test_bending_aerodynamics_against_the_closed_form():
    w0, z0, gm, v = 50.0, 0.01, 2500.0, 400.0
    zc, sc, ze, se = 0.3, -0.02, -0.9, 0.05
    n_a, f = 2.0e6, 1.5e5
    md = Mode("bending_1", w0, z0, gm, ze, zc, 0.01, 0.01, effector_slope=se, cp_slope=sc)
    fp = _point([md], mass=BIG, inertia=BIG, velocity=v, normal_force_slope=n_a,
                effector_force=f, cp_station=5.0, bending_aerodynamics=True)
    damp = 2 * z0 * w0 + (n_a * zc**2 + f * ze**2) / (v * gm)
    stiff = w0**2 + (n_a * zc * sc + f * ze * se) / gm
    want = np.roots([1.0, damp, stiff])
    got = _mode_eigs(plant(fp, drift=True), w0)
    np.testing.assert_allclose(got, [want[want.imag > 0][0]], rtol=1e-9)
    off = _mode_eigs(plant(replace(fp, bending_aerodynamics=False), drift=True), w0)
    np.testing.assert_allclose(off, [np.roots([1.0, 2 * z0 * w0, w0**2])[0].conjugate()
                                     if np.roots([1.0, 2 * z0 * w0, w0**2])[0].imag < 0
                                     else np.roots([1.0, 2 * z0 * w0, w0**2])[0]],
                               rtol=1e-9)


def test_slosh_bending_two_mass_closed_form():
    w0, gm, zh = 30.0, 4000.0, 0.7
    m, length, accel = 800.0, 1.2, 20.0
    pend = Pendulum("tank", m, length, 8.0, 0.0)
    md = Mode("bending_1", w0, 0.0, gm, 0.5, 0.0, 0.01, 0.01, hinge_displacements=(zh,))
    # thrust chosen so that the axial acceleration is accel
    fp = _point([md], [pend], mass=BIG, inertia=BIG, thrust=accel * BIG)
    # Lagrange's equations (rigid body at rest): lambda = omega^2
    lam = np.roots([gm * length - m * length * zh**2, -gm * (accel + w0**2 * length),
                    gm * w0**2 * accel])
    want = np.sort(np.sqrt(lam))
    ev = np.linalg.eigvals(plant(fp, drift=False).A)
    got = np.sort(ev.imag[(ev.imag > 0.5)])
    np.testing.assert_allclose(got, want, rtol=1e-8)
    off = np.linalg.eigvals(plant(replace(fp, slosh_bending=False), drift=False).A)
    np.testing.assert_allclose(np.sort(off.imag[off.imag > 0.5]),
                               np.sort([np.sqrt(accel / length), w0]), rtol=1e-8)


def test_terms_switch_off_to_the_old_model():
    md = Mode("bending_1", 40.0, 0.01, 3000.0, 0.5, 0.2, 0.01, 0.02, nozzle_displacement=0.9,
              nozzle_slope=0.05, hinge_displacements=(0.4,))
    fp = _point([md], [Pendulum("t", 300.0, 1.0, 8.0, 0.02)], normal_force_slope=1e5,
                thrust=1e6, nozzle_station=30.0)
    # the switches remove exactly the terms the data feed
    a_off = plant(replace(fp, thrust_follower=False, slosh_bending=False)).A
    a_nodata = plant(replace(fp, nozzle_station=None, modes=(replace(
        md, hinge_displacements=()),))).A
    np.testing.assert_array_equal(a_off, a_nodata)
    assert not np.array_equal(plant(fp).A, a_off)


def _zoh_mode(z, w0, zeta, b, dt):
    """ZOH transform of b / (s^2 + 2 zeta w0 s + w0^2): (1 - 1/z) Z{step response}."""
    sig, wd = zeta * w0, w0 * np.sqrt(1 - zeta**2)
    r, th = np.exp(-sig * dt), wd * dt
    den = z * z - 2 * z * r * np.cos(th) + r * r
    step = (b / w0**2) * (z / (z - 1) - (z * z - z * r * np.cos(th)) / den
                          - (sig / wd) * z * r * np.sin(th) / den)
    return (1 - 1 / z) * step


def test_zoh_aliases_a_mode_above_nyquist():
    rate = 50.0
    dt = 1.0 / rate
    w_nyq = np.pi * rate
    w0, zeta = 1.6 * w_nyq, 0.02
    md = Mode("bending_1", w0, zeta, 2000.0, 0.8, 0.0, 0.05, 0.05)
    fp = _point([md])
    ap = Autopilot(1.0, 0.0, sample_rate=rate)
    sys = discrete_loop(fp, ap, drift=False)
    omega = np.linspace(5.0, w_nyq - 1.0, 400)
    got = sys.response(omega)
    z = np.exp(1j * omega * dt)
    mu = fp.mu_c
    b = md.imu_slope * md.effector_displacement * fp.effector_force / md.generalized_mass
    want = mu * dt**2 * (z + 1) / (2 * (z - 1) ** 2) + _zoh_mode(z, w0, zeta, b, dt)
    modal = want - mu * dt**2 * (z + 1) / (2 * (z - 1) ** 2)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * np.max(np.abs(want)))
    alias = 2 * np.pi / dt - w0 * np.sqrt(1 - zeta**2)
    peak = omega[np.argmax(np.abs(modal))]
    got_modal = got - mu * dt**2 * (z + 1) / (2 * (z - 1) ** 2)
    assert abs(omega[np.argmax(np.abs(got_modal))] - alias) <= 2 * (omega[1] - omega[0])
    assert abs(peak - alias) <= 2 * (omega[1] - omega[0])


def test_anti_alias_filter_in_the_continuous_loop():
    wc = 2 * np.pi * 12.5
    fp = _point([])
    ap = Autopilot(1.0, 0.0)
    v = np.array([1.0, 10.0, 50.0, 78.5, 200.0])
    ratio = loop(replace(fp, imu_anti_alias=wc), ap).response(v) / loop(fp, ap).response(v)
    want = wc**2 / (wc**2 - v**2 + 1j * np.sqrt(2) * wc * v)
    np.testing.assert_allclose(ratio, want, rtol=1e-12)
    # in the sampled loop too, before the sampler (its states are in the sampled plant)
    d = discrete_loop(replace(fp, imu_anti_alias=wc), Autopilot(1.0, 0.0, sample_rate=50.0))
    assert "imu_aa_1" in d.states


def test_slosh_mass_keeps_the_liquid():
    p = Pendulum("t", 500.0, 1.0, 12.0, 0.01)
    fp = _point([], [p], mass=1.0e4, inertia=2.0e5)
    fpd = disperse(fp, {"slosh_mass": 0.4}, 30.0)
    assert fpd.pendulums[0].mass == pytest.approx(700.0, rel=1e-12)
    tot = fpd.body_mass + fpd.pendulums[0].mass
    assert tot == pytest.approx(fp.body_mass + p.mass, rel=1e-12)
    xb = p.hinge_station + p.length
    mom = fpd.body_mass * fpd.body_cg + fpd.pendulums[0].mass * xb
    assert mom == pytest.approx(fp.body_mass * fp.body_cg + p.mass * xb, rel=1e-12)
    inert = (fpd.body_inertia + fpd.body_mass * (fpd.body_cg - 5.0) ** 2
             + fpd.pendulums[0].mass * (xb - 5.0) ** 2)
    assert inert == pytest.approx(fp.body_inertia + p.mass * (xb - 5.0) ** 2, rel=1e-12)


def _u(r):
    return Dispersion(kind="uniform", range_fraction=r)


def test_vertex_set_is_bounded_and_has_each_extreme():
    disp = {f"k{i}": _u(0.05 * (i + 1)) for i in range(15)}
    disp["bending_frequency"] = Dispersion(kind="search", range_fraction=0.15,
                                           search_points=7)
    disp["zero"] = _u(0.0)
    cases = vertex_set(disp, 3.0, corners=("k0", "k1", "k2"))
    # 15 x 2 extremes, 7 scan points less the duplicate nominal (0), none for a zero width,
    # 2^3 corners
    assert len(cases) == 30 + 6 + 8
    vals = [c for _, c in cases]
    for i in range(15):
        for sgn in (-1, 1):
            assert {f"k{i}": sgn * 0.05 * (i + 1)} in vals
    bf = sorted(c["bending_frequency"] for c in vals if list(c) == ["bending_frequency"])
    np.testing.assert_allclose(bf, [-0.15, -0.1, -0.05, 0.05, 0.1, 0.15])
    corners = [c for n, c in cases if n.startswith("corner")]
    assert {tuple(np.sign(list(c.values()))) for c in corners} == {
        (a, b, c) for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)}
    with pytest.raises(ValueError):
        vertex_set(disp, 3.0, corners=("nope",))
    with pytest.raises(ValueError):
        vertex_set(disp, 3.0, corners=tuple(f"k{i}" for i in range(11)))


def test_scan_points_and_search_draws():
    d = Dispersion(kind="search", range_fraction=0.15, search_points=31)
    pts = scan_points(d)
    assert len(pts) == 31 and pts[0] == -0.15 and pts[-1] == 0.15 and 0.0 in pts
    n = Dispersion(kind="normal", sigma_fraction=0.02)
    np.testing.assert_allclose(scan_points(n, 3.0), [-0.06, 0.06])
    draws = [dispersion_sample({"b": d}, 7, i)["b"] for i in range(200)]
    assert max(draws) <= 0.15 and min(draws) >= -0.15
    assert max(draws) > 0.1 and min(draws) < -0.1     # it spreads over the interval


def test_expand_members():
    disp = {"mass": _u(0.02), "sensor_slope": _u(0.2),
            "sensor_slope[imu.blend,bending_1]": _u(0.05)}
    members = {"sensor_slope": [unit_key(u, m) for m in ("bending_1", "bending_2")
                                for u in ("imu", "imu.blend")]}
    out = expand_members(disp, members)
    assert list(out) == ["mass"] + members["sensor_slope"]
    assert out["sensor_slope[imu.blend,bending_1]"].range_fraction == 0.05
    assert out["sensor_slope[imu,bending_2]"].range_fraction == 0.2
    # independent draws per member
    vals = dispersion_sample(out, 3, 0)
    assert len({vals[k] for k in members["sensor_slope"]}) == 4


@pytest.mark.parametrize("name", ["launcher.yaml", "avum.yaml"])
def test_shipped_configs_carry_the_field_uncertainty(name):
    from launcher_cli.model.flight_point import vehicle_dispersions

    cfg = load_config(CONFIGS / name).config
    keys = set(cfg.vehicle.dispersions)
    want = {"sensor_slope", "effector_displacement", "bending_frequency",
            "structural_damping", "mass", "cg", "pitch_inertia", "normal_force_slope",
            "centre_of_pressure", "axial_force", "control_effectiveness",
            "actuator_bandwidth", "delay", "slosh_frequency", "slosh_damping", "slosh_mass"}
    assert want <= keys
    assert cfg.vehicle.dispersions["bending_frequency"].kind == "search"
    exp = vehicle_dispersions(cfg.vehicle, 4)
    slopes = [k for k in exp if k.startswith("sensor_slope[")]
    units = {k[len("sensor_slope["):].split(",")[0] for k in slopes}
    assert len(slopes) == 4 * len(units)
    assert "sensor_slope" not in exp
