"""The flexible ascent (``analyses.trajectory.model: flexible``,
:mod:`launcher_cli.physics.flight.flexible`, :mod:`launcher_cli.model.flexible`).

test: reference, tolerance, why

- test_flexible_ascent_reaches_the_rigid_orbit: the rigid ascent (the same 6-DOF with the
  continuous fin law), the issue's acceptance: orbit within 2 km (perigee, apogee,
  semi-major axis), attitude within 0.1 deg over stage 1.  The two differ by physics the
  rigid model leaves out (the sampled computer and its filters, the second-order actuator
  and its delay, the quasi-static bending the sensors see), measured 0.043 deg.
- test_a_mode_rings_at_its_frequency_and_damping: the analytic single-mode solution of the
  pitch loop's thrust-follower term (physics/pitch_loop.py, "Model terms": ``w^2 + T Z(x_n)
  Z'(x_n) / M``, damping ``2 zeta w``), the mode excited by an impulse at the fins on a
  vehicle with no air, no control and fixed mass and thrust; a damped-sine least-squares fit
  of the modal coordinate over 12 cycles, 1e-3 on frequency and damping ratio (the issue
  asks 1 %; the follower moves this mode by 0.9 %, so 1e-3 resolves it; RK4 at h w = 0.2
  and the fit: measured 6e-5 and 8e-5).
- test_a_pendulum_swings_at_its_sp106_frequency: SP-106's ``w = sqrt(a / l)`` (a the axial
  acceleration, l the flight point's pendulum length), the pendulum's mass scaled to 1e-6
  (the body then does not move), 1e-3 (the issue asks 1 %; RK4 and the fit over 10
  cycles: measured 4e-5).
- test_the_coupled_pendulum_is_the_pitch_loops: the same tank, its mass 60 times the flight
  point's (so that the body's reaction moves the frequency by more than 10 %) on the free
  vehicle: the frequency of the slosh eigenvalue of ``pitch_loop.plant`` (the margins model,
  written for the non-sloshing body, a second derivation), 1e-3 (RK4 and the fit, measured
  7e-5; the 0.01 rad swing's nonlinearity moves the frequency by ~phi^2/16 = 6e-6).
- test_the_gust_is_wind_across_the_flight: a vehicle rising vertically through still air
  meets a horizontal 1-cosine gust: the total angle of attack is ``atan(W s(t) / V)``
  (s the 1-cosine shape; W perpendicular to the velocity), to rounding (1e-12 rad; measured
  2e-16).
- test_hermite_curvature_is_exact_on_a_cubic: the cubic Hermite interpolant reproduces a
  cubic, so its second derivative is the cubic's (analytic), to rounding (1e-9 relative).
- test_a_gust_drives_the_fins_to_their_rate_limit: the config's fin rate limit (60 deg/s),
  reached through a sharp gust and held exactly (the hard stop: equal to 1e-12); the
  summary says so and the loads plot (``loads_figure``, the report's function) is written;
  ``fin_verdicts`` (the rule a campaign counts) says the rate limit was reached and judges
  the deflection as the test does from the written data.
- test_a_flexible_campaign_judges_the_fins_against_their_limits: ``trajectory
  --monte-carlo`` with the flexible model plans the two fin requirements (deflection and
  rate below the config's limits, 20 deg and 60 deg/s) on per-sample 0/1 quantities; no
  sample flown (the per-sample rule is ``fin_verdicts``, tested above).
- test_discrete_filters_equal_the_margins_sampled_loop: ``pitch_loop.discrete_loop``'s
  controller block driven by the same plant-state sequence, step for step; rounding of two
  realisations of the same matrices (1e-12 relative to the signal).
- test_the_frequency_response_probe_measures_the_margins_loop: margins' sampled loop
  (``pitch_loop.discrete_loop`` of the flight point at the window's centre, max qbar), the
  issue's 1 dB and 5 deg at 2, 3.5 and 5 rad/s (away from the modes and slosh; the
  difference is the 6-DOF's time variation over the 12 s window, the second plane and the
  nonlinear terms the frozen loop leaves out: measured 0.4 dB and 2.5 deg).
- test_the_margin_probe_diverges_beyond_the_delay_margin: the delay margin of margins'
  sampled loop (``discrete_loop_margins``, as ``lvdyn margins``) at max qbar, slosh off
  (with slosh the loop's gain crosses 0 dB four more times at the slosh resonance near
  7.4 rad/s, and the rigid gain margin is taken at the first bending mode's phase
  crossing: neither is the rigid body's alone; slosh off leaves one gain crossing, at
  3.7 rad/s, a sixth of the first mode).  The issue's 30 %: 1.3 times the margin as extra
  pitch delay must diverge (the attitude deviation from the nominal flight grows more than
  10-fold from the second to the tenth second: measured 46) and 0.7 times stay bounded
  (less than 2-fold: measured 0.6).
- test_identify_response_recovers_a_known_discrete_loop: the analytic response
  ``b / (z - a)`` of a first-order discrete system under the multi-sine on ramps, 1e-9
  relative (the quadratic trend removes the ramps exactly and the transient is a^500 =
  1e-23: rounding of the least squares only).
- test_the_frequency_response_is_written_with_units: the datasets of the analysis equal the
  run's identified response (exactly) with their units; the summary line; the CLI's Bode
  plot (``frequency_response_figure``, the report's function) drawn from exactly the
  predicted curve the file holds; the roll jets' datasets in N m.
- test_a_probe_window_outside_stage_1_is_a_config_error: the key named.
- test_the_compiled_loop_is_the_python_loop: the sample loop in Python (``integrate(...,
  compiled=False)``: :class:`Computer`, :func:`advance`, :func:`advance_split`, the loop
  the scipy methods fly), both probes and the sensor errors on, 4 s at max qbar: the same
  arithmetic up to the order of a few sums (BLAS dot products in Computer), 1e-9 of each
  state's size and 1e-12 rad on the commands (measured 2e-14 and 3e-17); a roll rate at the
  start makes the roll jets act, their commands within 1e-12 N m (measured 2e-16).
- test_sensor_noise_and_bias_have_the_configured_statistics: the configured bias and
  white Gaussian noise, read back as the sensed signal minus the exact sensor reading of
  the flown state, 10 s (501 samples, two planes pooled: n = 1002 per kind): the mean
  within 4 sigma / sqrt(n), the sample standard deviation within 4 / sqrt(2 (n - 1)) of
  sigma (its standard error), the lag-1 correlation within 4 / sqrt(501) of zero
  (measured std / sigma 0.968 and 0.997 against 0.089; means 0.02 and 0.10 sigma against
  0.13); the same seed, the same draw.
- test_the_jets_valve_steps_as_its_lag: a held roll-jet command M0 on the still vehicle.
  (1) The valve's state after k RK4 steps of h is ``M0 (1 - R(-h/tau)^k)``, R the RK4
  polynomial ``1 + z + z^2/2 + z^3/6 + z^4/24`` (RK4 on the linear lag exactly, the valve
  being decoupled): to rounding, 1e-12 of M0.  (2) The closed-form step response of the lag
  ``M0 (1 - exp(-t / tau))`` and the roll rate it drives ``M0 / I_x (t - tau (1 - exp(-t /
  tau)))``: within RK4's global error at h / tau = 0.1, bounded by ``max_k |R^k -
  exp(k z)|`` (3.3e-7, computed in the test) on the valve, and the same bound times t / tau
  on the rate.  (3) Without a lag (tau = 0) the command acts at once: the rate ``M0 t /
  I_x``, exact for RK4 (a linear function), 1e-12 relative.
- test_the_roll_jets_valve_is_the_margins_jet_actuator: the roll jets' commands of a flown
  2 s window (a small roll rate at its start, the roll law unsaturated) fed to margins'
  sampled loop of the jet phase (``pitch_loop.discrete_loop`` of ``flight_points`` at 1 s
  after stage-1 burn-out: the jets' actuator with the lag and delay of
  ``vehicle.effectors.lateral_jets`` and the computation delay, discretised exactly by the
  zero-order hold with delay): its ``actuator_lag_0`` state equals the flight's valve state
  at every sample, for the config's delay (0.01 s: the jets' command switches at the
  sample) and for 0.005 s (it switches inside the fins' hold).  Tolerance: RK4's error on
  the lag, at most ``|R(z) - exp(z)| / (1 - exp(z))`` of the largest command change per
  step of the largest step ``z = -h / tau`` (computed: 6.4e-4 N m on commands up to 46 N m;
  measured 1.2e-4 and 2.0e-4 N m), the exact ZOH's being rounding; the same commands one
  sample late err by 28 N m.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import curve_fit

import launcher_cli.analyses.trajectory as traj
import launcher_cli.model.ascent as ASC
from launcher_cli.analyses.campaign_cases import trajectory_plan
from launcher_cli.config import load_config
from launcher_cli.errors import ConfigError
from launcher_cli.io.trajectory_plots import plot_flexible, plot_frequency_response
from launcher_cli.model.flexible import (
    conditions_along,
    fin_verdicts,
    flex_tables,
    hermite_curvature,
    integrate,
    prepare_flexible,
)
from launcher_cli.model.flight_point import Conditions, flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.earth import enu_basis, launch_state
from launcher_cli.physics.flight.compiled import I_JET_ROLL, compile_flight
from launcher_cli.physics.flight.flexible import (
    M_MASS,
    M_OMEGA,
    M_S_NOZ,
    M_Z_FIN,
    M_Z_NOZ,
    M_ZETA,
    Q_LENGTH,
    Q_MASS,
    Computer,
    FlexModel,
    FlexParams,
    FlexTables,
    identify_response,
    multisine,
)
from launcher_cli.physics.flight.guidance import CoastLaw
from launcher_cli.physics.margins.loop import discrete_loop_margins
from launcher_cli.physics.pitch_loop import discrete_loop, open_plant, plant

from ..conftest import CONFIGS


@pytest.fixture(scope="module")
def point():
    """The launcher frozen at t = 40 s (4 modes, the two upper-module tanks)."""
    lc = load_config(CONFIGS / "launcher.yaml")
    c = Conditions(40.0, 450.0, 40e3, 1.4)
    return lc, flight_points(lc.config, [c], n_modes=4)[0]


def _still_vehicle(fp, tables: FlexTables, thrust: float) -> FlexModel:
    """The flight point's mass properties and thrust held fixed, no air, no gravity, no
    control: the kernel's structural dynamics alone."""
    rows = np.array([[fp.mass, fp.cg, 0.1 * fp.pitch_inertia, fp.pitch_inertia]] * 2)
    rigid = compile_flight([(0.0, 1e3, np.array([0.0, 1e3]), rows)],
                           [(0.0, 1e3, 0.0, np.array([0.0, 1e3]), np.array([thrust] * 2))],
                           None, None, CoastLaw().packed(), s_ref=1.0, wn=1.0, zeta=0.7,
                           wn_roll=1.0, gravity=False, atmosphere=False, j2=False,
                           fins_active=False)
    params = FlexParams(70.0, 0.7, 0.35, 1.0, nozzle_station=float(fp.nozzle_station))
    return FlexModel(rigid, tables, params)


def _y0(model: FlexModel) -> np.ndarray:
    y = np.zeros(model.layout.size)
    y[0] = 6.5e6
    y[6] = 1.0
    return y


def _fit(t, x):
    """(natural frequency [rad/s], damping ratio) of a damped sine fitted to x(t)."""
    i0 = np.argmax(np.abs(np.fft.rfft(x - x.mean()))[1:]) + 1
    w0 = 2 * np.pi * i0 / (t[-1] - t[0])

    def f(tt, a, s, w, ph, c):
        return a * np.exp(-s * tt) * np.sin(w * tt + ph) + c

    p, _ = curve_fit(f, t, x, p0=[np.abs(x).max(), 0.1, w0, 0.0, 0.0], maxfev=20000)
    wn = np.hypot(p[2], p[1])
    return wn, p[1] / wn


def _simulate(model: FlexModel, y, t1: float, h: float, index: int):
    n = int(round(t1 / h))
    ts = np.arange(n + 1) * h
    out = np.empty(n + 1)
    out[0] = y[index]
    for k in range(n):
        y = model.step(ts[k], ts[k + 1], 1, y, np.zeros(2))
        out[k + 1] = y[index]
    return ts, out


def test_a_mode_rings_at_its_frequency_and_damping(point):
    _, fp = point
    fp = replace(fp, pendulums=())
    tab = flex_tables([fp])
    thrust = 2.0e6
    model = _still_vehicle(fp, tab, thrust)
    lay = model.layout
    j = 0
    md = tab.modes[0, j]
    y = _y0(model)
    impulse = 1e3                                      # [N s] lateral, at the fins
    for jj in range(lay.n_modes):                      # every mode gets its share
        y[lay.eta + jj] = 0.0
        y[lay.eta_rate + jj] = tab.modes[0, jj, M_Z_FIN] * impulse / tab.modes[0, jj, M_MASS]
    w2 = md[M_OMEGA] ** 2 + thrust * md[M_Z_NOZ] * md[M_S_NOZ] / md[M_MASS]
    w_ref = np.sqrt(w2)
    zeta_ref = md[M_ZETA] * md[M_OMEGA] / w_ref
    h = 0.2 / tab.modes[0, :, M_OMEGA].max()
    ts, eta = _simulate(model, y, 12 * 2 * np.pi / w_ref, h, lay.eta + j)
    wn, zeta = _fit(ts, eta)
    assert wn == pytest.approx(w_ref, rel=1e-3)
    assert zeta == pytest.approx(zeta_ref, rel=1e-3)


def _one_tank(fp, scale: float):
    p = fp.pendulums[0]
    fp1 = replace(fp, modes=(), pendulums=(replace(p, mass=p.mass * scale),))
    return fp1, flex_tables([fp1])


def test_a_pendulum_swings_at_its_sp106_frequency(point):
    _, fp = point
    fp1, tab = _one_tank(fp, 1e-6)
    thrust = 2.0e6
    model = _still_vehicle(fp1, tab, thrust)
    lay = model.layout
    y = _y0(model)
    y[lay.phi] = 0.02
    a = thrust / fp.mass
    w_ref = np.sqrt(a / tab.pendulums[0, 0, Q_LENGTH])
    ts, phi = _simulate(model, y, 10 * 2 * np.pi / w_ref, 0.2 / w_ref, lay.phi)
    wn, _ = _fit(ts, phi)
    assert wn == pytest.approx(w_ref, rel=1e-3)


def test_the_coupled_pendulum_is_the_pitch_loops(point):
    _, fp = point
    fp1, tab = _one_tank(fp, 60.0)        # a heavy tank: the coupling is large
    thrust = 2.0e6
    model = _still_vehicle(fp1, tab, thrust)
    lay = model.layout
    y = _y0(model)
    y[lay.phi] = 0.01
    # the pitch loop's vehicle: the non-sloshing body of the same frozen vehicle
    p = fp1.pendulums[0]
    m, l = tab.pendulums[0, 0, Q_MASS], tab.pendulums[0, 0, Q_LENGTH]
    xb = p.hinge_station + l
    m0 = fp.mass - m
    x0 = (fp.mass * fp.cg - m * xb) / m0
    i0 = fp.pitch_inertia - m * (xb - fp.cg) ** 2 - m0 * (x0 - fp.cg) ** 2
    ref = replace(fp1, thrust=thrust, axial_force=0.0, normal_force_slope=0.0,
                  effector_force=0.0, body_mass=m0, body_cg=x0, body_inertia=i0,
                  velocity=0.0)
    ev = np.linalg.eigvals(plant(ref, drift=True).A)
    osc = ev[np.abs(ev.imag) > 1e-6]
    w_ref = float(np.abs(osc).max())
    ts, phi = _simulate(model, y, 10 * 2 * np.pi / w_ref, 0.2 / w_ref, lay.phi)
    wn, _ = _fit(ts, phi)
    assert wn == pytest.approx(w_ref, rel=1e-3)
    # the coupling is visible: the free vehicle's frequency is not the held one's
    assert abs(w_ref / np.sqrt(thrust / fp.mass / l) - 1) > 0.1


def test_discrete_filters_equal_the_margins_sampled_loop(point):
    lc, fp = point
    ap = autopilot_at(lc.config, fp)
    assert ap.attitude_filter and ap.rate_filter and ap.sample_rate > 0
    loop = discrete_loop(fp, ap)
    ic = [i for i, s in enumerate(loop.states) if "filter" in s]
    ip = [i for i in range(len(loop.states)) if i not in ic]
    a, c = loop.A, loop.C
    c1 = np.hstack([open_plant(fp).C, np.zeros((2, len(ip) - open_plant(fp).A.shape[0]))])
    comp = Computer(ap.attitude_filter, ap.rate_filter, 1.0 / ap.sample_rate)
    rng = np.random.default_rng(7)
    xc = np.zeros(len(ic))
    worst = 0.0
    for _ in range(400):
        xp = rng.normal(size=len(ip)) * 1e-2
        ref = float(c[0, ip] @ xp + c[0, ic] @ xc)
        xc = a[np.ix_(ic, ic)] @ xc + a[np.ix_(ic, ip)] @ xp
        th, q = c1 @ xp
        u = comp.command(np.array([th, q, th, q]), ap.attitude_gain, ap.rate_gain)
        assert u[0] == u[1]
        worst = max(worst, abs(-u[0] - ref) / max(abs(ref), 1e-3))
    assert worst < 1e-12


@pytest.fixture(scope="module")
def ascents():
    lc = load_config(CONFIGS / "launcher.yaml")
    lf = load_config(CONFIGS / "launcher.yaml", ["analyses.trajectory.model=flexible"])
    return ASC.fly(lc), ASC.fly(lf)


def test_flexible_ascent_reaches_the_rigid_orbit(ascents):
    rigid, flex = ascents
    assert flex.flex is not None and rigid.flex is None
    for k in ("perigee_altitude_m", "apogee_altitude_m", "semi_major_axis_m"):
        assert abs(flex.orbit[k] - rigid.orbit[k]) < 2e3, k
    worst = 0.0
    for t in flex.flex.time[::10]:
        qa, qb = rigid.state_at(float(t))[6:10], flex.state_at(float(t))[6:10]
        worst = max(worst, 2 * np.degrees(np.arccos(min(1.0, abs(float(qa @ qb))))))
    assert worst < 0.1


def test_the_gust_is_wind_across_the_flight(point):
    _, fp = point
    lat, lon = np.radians(5.2), np.radians(-52.8)
    r0, v0 = launch_state(lat, lon, 0.0)
    east, north, up = enu_basis(lat, lon)
    w, t0, ln, speed = 25.0, 1.0, 2.0, 300.0
    base = _still_vehicle(replace(fp, pendulums=(), modes=()), flex_tables([replace(
        fp, pendulums=(), modes=())]), 1e6)
    rigid = compile_flight([(0.0, 1e3, np.array([0.0, 1e3]), np.array(
        [[fp.mass, fp.cg, 1e4, fp.pitch_inertia]] * 2))], [], None, None,
        CoastLaw().packed(), s_ref=1.0, wn=1.0, zeta=0.7, wn_roll=1.0, gravity=False,
        atmosphere=True, j2=False, fins_active=False)
    model = FlexModel(rigid, base.tables, replace(base.params, gust_t0=t0, gust_length=ln,
                                                  gust_east=w * 0.6, gust_north=w * 0.8))
    from launcher_cli.physics.flight.quaternion import dcm_to_quat
    y = np.zeros(model.layout.size)
    y[0:3], y[3:6] = r0, v0 + speed * up
    y[6:10] = dcm_to_quat(np.column_stack([up, east, np.cross(up, east)]))
    ts = np.array([0.5, t0 + ln / 4, t0 + ln / 2, t0 + ln])
    air = model.air(ts, np.tile(y[:15], (len(ts), 1)))
    shape = 0.5 * (1 - np.cos(2 * np.pi * np.clip(ts - t0, 0, ln) / ln))
    np.testing.assert_allclose(air[:, 1], np.arctan(w * shape / speed), rtol=0, atol=1e-12)


def test_hermite_curvature_is_exact_on_a_cubic():
    nodes = np.array([0.0, 0.7, 1.5, 3.0])
    f = [lambda x: 2 * x**3 - x**2 + 3, lambda x: 6 * x**2 - 2 * x]
    vec = np.empty((8, 1))
    vec[0::2, 0], vec[1::2, 0] = f[0](nodes), f[1](nodes)
    x = np.linspace(0.0, 3.0, 17)
    np.testing.assert_allclose(hermite_curvature(nodes, vec, x)[:, 0], 12 * x - 2,
                               rtol=1e-9, atol=1e-9)


def test_a_gust_drives_the_fins_to_their_rate_limit(tmp_path):
    lc = load_config(CONFIGS / "launcher.yaml", [
        "analyses.trajectory.model=flexible", "mission.guidance.upper_pitch_rate_deg_s=-0.1909",
        "analyses.trajectory.flexible.gust={time_s: 50.0, duration_s: 0.4, east_m_s: -100.0}",
        "analyses.trajectory.flexible.load_stations_m=[20.0]"])
    out = traj.run(lc)
    res, _ = out.payload
    run = res.flex
    limit = np.radians(lc.config.vehicle.effectors.grid_fins.max_rate_deg_s)
    rate = out.datasets["/trajectory/flex/fin_rate"].data
    assert np.abs(rate).max() == pytest.approx(limit, rel=1e-12)
    hit = np.flatnonzero(np.abs(rate).max(axis=1) >= limit * (1 - 1e-9))
    assert 50.0 <= run.time[hit[0]] <= 51.0          # in the gust, not before
    assert any("RATE LIMIT reached" in line for line in out.summary)
    # the verdict a campaign counts: the rate limit reached, the deflection's by the data
    d = np.abs(out.datasets["/trajectory/flex/fin_deflection"].data).max()
    fin_max = np.radians(lc.config.vehicle.effectors.grid_fins.max_deflection_deg)
    assert fin_verdicts(run) == {"deflection": bool(d < fin_max * (1 - 1e-6)), "rate": False}
    paths = plot_flexible(run, tmp_path, "png")
    assert any(p.name.endswith("flex_loads.png") and p.stat().st_size > 0 for p in paths)


@pytest.fixture(scope="module")
def max_qbar():
    """The rigid ascent, its stage-1 compiled flight and the (whole-second) time of max
    qbar."""
    lc = load_config(CONFIGS / "launcher.yaml")
    res = ASC.fly(lc)
    best = (0.0, 0.0)
    for seg in res.segments:
        if seg.t[0] >= res.mission.t_bo1 - 1e-9:
            break
        tt = np.linspace(seg.t[0], seg.t[-1], 200)
        o = seg.model.outputs(tt, np.array([seg.sol(x) for x in tt]))
        i = int(np.argmax(o["qbar"]))
        best = max(best, (float(o["qbar"][i]), float(tt[i])))
    return res, res.segments[0].model, float(round(best[1]))


def _window(res, fm, t0: float, t1: float, overrides: list[str]):
    """The flexible model flown over [t0, t1] [s] from the rigid ascent's state (2 modes)."""
    lx = load_config(CONFIGS / "launcher.yaml", ["analyses.trajectory.flexible.n_modes=2",
                                                 "analyses.trajectory.flexible."
                                                 "mode_interval_s=20", *overrides])
    pb = prepare_flexible(lx.config, fm, res.state_at, t0, t1, res.state_at(t0))
    return lx, integrate(pb)


def _margins_loop(lx, fm, res, t: float):
    """margins' sampled loop at time t: the flight point of the rigid ascent's conditions."""
    st = lx.config.analyses.trajectory.flexible
    c = conditions_along(fm, res.state_at, np.array([t]))
    fp = flight_points(lx.config, c, st.n_modes, st.element_length_m, st.slosh)[0]
    ap = autopilot_at(lx.config, fp)
    return fp, ap, discrete_loop(fp, ap)


def test_the_frequency_response_probe_measures_the_margins_loop(max_qbar, tmp_path):
    res, fm, tq = max_qbar
    omegas = [2.0, 3.5, 5.0]
    lx, run = _window(res, fm, tq - 7, tq + 6, [
        f"analyses.trajectory.excitation={{start_s: {tq - 6}, end_s: {tq + 6}, "
        f"frequencies_rad_s: {omegas}, amplitude_deg: 0.1}}"])
    fr = run.frequency_response
    assert fr is not None and fr.time == pytest.approx(tq)
    _, _, loop = _margins_loop(lx, fm, res, fr.time)
    ref = loop.response(np.array(omegas))
    np.testing.assert_allclose(fr.gain_db, 20 * np.log10(np.abs(ref)), atol=1.0)
    dphi = np.degrees(np.angle(fr.response / ref))
    assert np.all(np.abs(dphi) < 5.0), dphi


def _growth(res, fm, tq: float, extra: list[str], nominal) -> float:
    """The margin probe's divergence measure: the largest deviation of the sensed pitch
    attitude from the nominal flight in the last second of the 10 s perturbation over that
    in its second second (the first holds the switch-on transient)."""
    t1 = tq + 10
    _, r = _window(res, fm, tq - 1, t1, extra)
    dev = np.abs(r.sensed[:, 0] - nominal.sensed[:, 0])
    late = dev[(r.time >= t1 - 1) & (r.time < t1)].max()
    early = dev[(r.time >= tq + 1) & (r.time < tq + 2)].max()
    return float(late / early)


def test_the_margin_probe_diverges_beyond_the_delay_margin(max_qbar):
    res, fm, tq = max_qbar
    base = ["analyses.trajectory.flexible.slosh=false"]
    lx, nominal = _window(res, fm, tq - 1, tq + 10, base)
    _, _, loop = _margins_loop(lx, fm, res, tq)
    rep = discrete_loop_margins((loop.A, loop.B, loop.C, loop.D), loop.dt)
    gains = [c for c in rep.crossings if c.kind == "gain"]
    assert len(gains) == 1 and gains[0].omega < 0.5 * min(
        m.omega for m in _margins_loop(lx, fm, res, tq)[0].modes)   # cleanly defined
    assert rep.stable
    dm = rep.delay_margin

    def probe(f: float) -> list[str]:
        return [*base, f"analyses.trajectory.loop_perturbation={{start_s: {tq}, end_s: "
                f"{tq + 10}, extra_delay_s: {f * dm}}}"]

    assert _growth(res, fm, tq, probe(1.3), nominal) > 10.0
    assert _growth(res, fm, tq, probe(0.7), nominal) < 2.0


def test_identify_response_recovers_a_known_discrete_loop():
    dt, a, b = 0.02, 0.9, 0.3
    omegas = np.array([1.3, 2.9, 6.1])
    t = dt * np.arange(1500)
    u = multisine(t, omegas, 1e-3) + 0.05 + 0.01 * t          # the probe on a slow trend
    y = np.zeros_like(t)
    for k in range(len(t) - 1):
        y[k + 1] = a * y[k] + b * u[k]
    c = -y + 1e-4 * (t - 10.0) ** 2                             # and a trend of its own
    got = identify_response(t, u, c, omegas, 10.0, t[-1])
    ref = b / (np.exp(1j * omegas * dt) - a)
    # the ramp in u leaves a ramp in y that the quadratic removes exactly; the transient
    # a^500 is 1e-23
    np.testing.assert_allclose(got, ref, rtol=1e-9)


def test_the_frequency_response_is_written_with_units(tmp_path):
    lc = load_config(CONFIGS / "launcher.yaml", [
        "analyses.trajectory.model=flexible", "analyses.trajectory.flexible.n_modes=2",
        "analyses.trajectory.excitation={start_s: 45, end_s: 57, frequencies_rad_s: [2.0, "
        "3.5], amplitude_deg: 0.1}"])
    out = traj.run(lc)
    fr = out.payload[0].flex.frequency_response
    w = "/trajectory/frequency_response"
    units = {k: out.datasets[f"{w}/{k}"].units for k in ("time", "omega", "gain_db",
                                                          "phase_deg")}
    assert units == {"time": "s", "omega": "rad s-1", "gain_db": "dB", "phase_deg": "deg"}
    assert out.datasets[f"{w}/time"].data == pytest.approx(51.0)
    np.testing.assert_array_equal(out.datasets[f"{w}/gain_db"].data,
                                  20 * np.log10(np.abs(fr.response)))
    assert any(line.startswith("frequency response at t = 51 s") for line in out.summary)
    # the CLI's Bode plot draws the curve the report reads from the file
    c = f"{w}/predicted_curve"
    np.testing.assert_array_equal(fr.curve_omega, out.datasets[f"{c}/omega"].data)
    np.testing.assert_array_equal(20 * np.log10(np.abs(fr.curve)),
                                  out.datasets[f"{c}/gain_db"].data)
    paths = plot_frequency_response(out.payload[0].flex, tmp_path, "png")
    assert [p.name for p in paths] == ["trajectory_flex_frequency_response.png"]
    assert paths[0].stat().st_size > 0
    # the roll jets: command and valve output, in N m
    assert {out.datasets[f"/trajectory/flex/{k}"].units
            for k in ("roll_jet_command", "roll_jet_moment")} == {"N m"}


def test_a_probe_window_outside_stage_1_is_a_config_error(max_qbar):
    res, fm, tq = max_qbar
    with pytest.raises(ConfigError, match="analyses.trajectory.loop_perturbation"):
        _window(res, fm, tq - 1, tq + 1, [
            f"analyses.trajectory.loop_perturbation={{start_s: {tq}, end_s: {tq + 5}, "
            "gain_scale: 2.0}"])


def _problem(res, fm, t0: float, t1: float, overrides: list[str]):
    """:func:`_window`'s flexible problem, not flown."""
    lx = load_config(CONFIGS / "launcher.yaml", ["analyses.trajectory.flexible.n_modes=2",
                                                 "analyses.trajectory.flexible."
                                                 "mode_interval_s=20", *overrides])
    return prepare_flexible(lx.config, fm, res.state_at, t0, t1, res.state_at(t0))


ERRORS = ("analyses.trajectory.flexible.sensor_errors={imu_bias_deg: [0.2, -0.1], "
          "gyro_bias_deg_s: [0.05, 0.0], imu_noise_deg: 0.02, gyro_noise_deg_s: 0.1, "
          "seed: 7}")


def test_the_compiled_loop_is_the_python_loop(max_qbar):
    res, fm, tq = max_qbar
    pb = _problem(res, fm, tq - 1, tq + 3, [
        ERRORS, f"analyses.trajectory.excitation={{start_s: {tq - 1}, end_s: {tq + 2}, "
        "frequencies_rad_s: [5.0, 9.0], amplitude_deg: 0.1}",
        f"analyses.trajectory.loop_perturbation={{start_s: {tq}, end_s: {tq + 3}, "
        "gain_scale: 1.2, extra_delay_s: 0.05}"])
    pb.y0[10] = 2e-4                             # a roll rate: the roll jets act
    fast, slow = integrate(pb), integrate(pb, compiled=False)
    scale = np.abs(slow.y).max(axis=0) + 1e-300       # each state's own size
    assert np.all(np.abs(fast.y - slow.y).max(axis=0) <= 1e-9 * scale)
    for a, b in ((fast.command, slow.command), (fast.control, slow.control),
                 (fast.applied, slow.applied), (fast.sensed, slow.sensed),
                 (fast.jet_command, slow.jet_command)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_sensor_noise_and_bias_have_the_configured_statistics(max_qbar):
    res, fm, tq = max_qbar
    run = integrate(_problem(res, fm, tq - 1, tq + 9, [ERRORS]))
    exact = np.array([run.model.measure(float(t), y) for t, y in zip(run.time, run.y,
                                                                      strict=True)])
    err = run.sensed - exact                     # what the computer read beyond the sensors
    bias = np.radians([0.2, 0.05, -0.1, 0.0])
    for cols, sigma in (((0, 2), np.radians(0.02)), ((1, 3), np.radians(0.1))):
        e = (err[:, cols] - bias[list(cols)]).ravel()
        n = e.size
        assert abs(e.mean()) < 4 * sigma / np.sqrt(n)
        assert abs(e.std(ddof=1) / sigma - 1) < 4 / np.sqrt(2 * (n - 1))
        for c in cols:                           # white: no correlation sample to sample
            x = err[:, c] - bias[c]
            assert abs(np.corrcoef(x[:-1], x[1:])[0, 1]) < 4 / np.sqrt(len(x))
    # seeded: the same seed, the same draw
    again = integrate(_problem(res, fm, tq - 1, tq + 9, [ERRORS]))
    np.testing.assert_array_equal(again.sensed, run.sensed)


def _rk4_factor(z: float) -> float:
    """RK4's amplification of ``x' = x / tau`` over a step, z = h / tau (h < 0 decays)."""
    return 1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24


def _jet_vehicle(fp, tau: float) -> FlexModel:
    """:func:`_still_vehicle` with roll jets (roll moment 1e4 N m) behind a valve of lag
    tau [s], no modes, no tanks."""
    rows = np.array([[fp.mass, fp.cg, 0.1 * fp.pitch_inertia, fp.pitch_inertia]] * 2)
    rigid = compile_flight([(0.0, 1e3, np.array([0.0, 1e3]), rows)],
                           [(0.0, 1e3, 0.0, np.array([0.0, 1e3]), np.array([0.0] * 2))],
                           None, None, CoastLaw().packed(), s_ref=1.0, wn=1.0, zeta=0.7,
                           wn_roll=1.0, gravity=False, atmosphere=False, j2=False,
                           fins_active=False, jet_roll_moment=1e4)
    tables = FlexTables(np.array([0.0]), np.zeros((1, 0, 11)), np.zeros((1, 0, 4)))
    return FlexModel(rigid, tables, FlexParams(70.0, 0.7, 0.35, 1.0, valve_tau=tau))


def test_the_jets_valve_steps_as_its_lag(point):
    _, fp = point
    tau, m0, n = 0.02, 300.0, 100
    h = 0.1 * tau
    ix = 0.1 * fp.pitch_inertia
    model = _jet_vehicle(fp, tau)
    iv = model.layout.valve
    y = _y0(model)
    t = h * np.arange(1, n + 1)
    valve, rate = np.empty(n), np.empty(n)
    for k in range(n):
        y = model.step(k * h, (k + 1) * h, 1, y, np.array([0.0, 0.0, m0]))
        valve[k], rate[k] = y[iv], y[10]
    k = np.arange(1, n + 1)
    np.testing.assert_allclose(valve, m0 * (1 - _rk4_factor(-h / tau) ** k), rtol=0,
                               atol=1e-12 * m0)
    bound = np.max(np.abs(_rk4_factor(-h / tau) ** k - np.exp(-k * h / tau)))
    assert bound < 5e-7        # ~ k |z|^5 / 120 exp(-k |z|) at its peak k = 1/|z|: 3e-7
    np.testing.assert_allclose(valve, m0 * (1 - np.exp(-t / tau)), rtol=0, atol=bound * m0)
    exact = m0 / ix * (t - tau * (1 - np.exp(-t / tau)))
    np.testing.assert_allclose(rate, exact, rtol=0,
                               atol=bound * m0 / ix * t[-1] + 1e-12 * exact[-1])
    # no lag: the command acts at once
    model0 = _jet_vehicle(fp, 0.0)
    y = model0.step(0.0, n * h, n, _y0(model0), np.array([0.0, 0.0, m0]))
    assert y[10] == pytest.approx(m0 * n * h / ix, rel=1e-12)


@pytest.mark.parametrize("delay", [None, 0.005])
def test_the_roll_jets_valve_is_the_margins_jet_actuator(max_qbar, delay):
    res, fm, tq = max_qbar
    over = [] if delay is None else [f"vehicle.effectors.lateral_jets.delay_s={delay}"]
    pb = _problem(res, fm, tq, tq + 2, over)
    pb.y0[10] = 2e-4                              # a small roll rate for the roll law
    run = integrate(pb)
    u = run.jet_command
    jet_roll = float(fm.params[I_JET_ROLL])       # the roll law's clip [N m]
    assert np.abs(u).max() < 0.9 * jet_roll and np.ptp(u) > 0.1 * np.abs(u).max()
    # margins' loop of the jet phase, from the same config
    lx = load_config(CONFIGS / "launcher.yaml", over)
    tj = res.mission.t_bo1 + 1.0
    fj = flight_points(lx.config, [Conditions(tj, 1500.0, 5e3, 4.5)], n_modes=0,
                       slosh=False)[0]
    assert fj.phase == "jets"
    loop = discrete_loop(fj, autopilot_at(lx.config, fj), drift=False)
    i = loop.states.index("actuator_lag_0")
    x = np.zeros(loop.A.shape[0])
    ref = np.empty(len(u))
    for k in range(len(u)):
        ref[k] = x[i]
        x = loop.A @ x + loop.B[:, 0] * u[k]
    # the error bound of RK4 on the lag at the largest step of a sample's pieces
    tau, dt = run.params.valve_tau, pb.dt
    cuts = sorted({0.0, dt, pb.frac, pb.jet_frac})
    h = max((b - a) / max(1, round(pb.n_sub * (b - a) / dt))
            for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a)
    z = -h / tau
    tol = abs(_rk4_factor(z) - np.exp(z)) / (1 - np.exp(z)) * 2 * np.abs(u).max()
    np.testing.assert_allclose(run.y[:, run.layout.valve], ref, rtol=0, atol=tol)


def test_a_flexible_campaign_judges_the_fins_against_their_limits():
    lc = load_config(CONFIGS / "launcher.yaml", [
        "analyses.trajectory.model=flexible",
        "analyses.trajectory.flexible.gust={time_s: 50.0, duration_s: 2.0, east_m_s: 50.0}",
        "vehicle.dispersions={}", "mission.dispersions={gust: {kind: uniform, "
        "range_fraction: 0.4}}"])
    plan = trajectory_plan(lc, 2, 5)
    assert plan.requirements == [
        ("fin deflection below its limit", "fins_off_deflection_limit", "20 deg"),
        ("fin rate below its limit", "fins_off_rate_limit", "60 deg/s")]
    for _, q, _ in plan.requirements:
        assert plan.quantities[q].units == "1" and plan.summary[q] == -1
