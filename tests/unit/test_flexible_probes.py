"""The margin probe of the flexible ascent (``analyses.trajectory.loop_perturbation``) at
the gain margins, and the predicted loop written beside the frequency-response probe.

test: reference, tolerance, why

- test_the_gain_probe_diverges_below_the_aero_margin: the aero gain margin of margins'
  sampled loop (``pitch_loop.discrete_loop`` of the flight point of the flown conditions,
  ``discrete_loop_margins`` as ``lvdyn margins``; two modes, slosh on) at the start, centre
  and end of the window 45-60 s around max qbar (11.65, 11.08, 11.88 dB: the crossing is
  the rigid body's, 0.5 rad/s, far below slosh at 7.3 and the first mode at 22 rad/s).
  The issue's 2 dB: the pitch command scaled by 2 dB below the smallest margin over the
  window (the loop then has less gain than the aerodynamic instability needs at every
  time) must diverge, the sensed attitude's deviation from the nominal flight growing
  more than 10-fold from the second to the last second of the 15 s window (measured 21),
  and 2 dB inside the largest stay bounded (less than 2-fold, measured 1.04).  At max qbar
  the rigid gain margin upward is taken at the phase crossing beside the first bending
  mode (22.2 rad/s, 5.4 dB slosh off, 9.2 dB with slosh), where 2 dB inside the flight
  still grows at the mode: that end is the next test's, with the modes filtered.
- test_the_gain_probe_diverges_above_the_rigid_gain_margin: the flexible model flown
  without bending modes (``n_modes: 0``: the rigid-body loop margins judges with the
  modes removed; slosh, actuator, sensors, filters and the 50 Hz computer kept) over
  51-61 s; the rigid gain margin of margins' loop with the same model is the phase
  crossing at 17 rad/s (12.15, 11.74, 11.55 dB at start, centre, end).  2 dB above the
  largest: more than 10-fold growth (measured 17); 2 dB below the smallest: bounded (less
  than 2-fold, measured 0.8).
- test_the_slosh_delay_margin_cannot_diverge_within_stage_1: why the delay probe with
  slosh on is not a time-domain test (issue 24's 30 %): with slosh on the delay margin at
  max qbar is the slosh crossing's (0.094 s at 7.47 rad/s, against 0.174 s for the rigid
  crossing at 3.7 rad/s), and at 1.3 times it the closed loop's (``discrete_loop`` with the
  added computation delay) fastest growth is 0.0095 s-1: a 10-fold growth takes 242 s,
  twice the whole of stage 1 (burn-out at 110 s) (the flight measures it too: the slosh angles'
  deviations from the nominal flight grow by the same forced response at 0.7 and 1.3
  times, 0.041 and 0.048 s-1 over 51-81 s).  Asserted from margins' own loop: the margin
  is the slosh crossing's and the growth rate at 1.3 times is below ln(10) / t_bo1.
- test_the_bending_moment_is_the_free_beams_statics: the bending moment of the flight
  (``model.flexible.loads``, the mode-displacement sum ``EI sum_j Z_j'' eta_j``) against
  the statics of the free beam, written here from the beam's mass distribution alone (no
  modes): a lateral force F at the fin station balanced by the inertia-relief loads of the
  rigid-body accelerations ``a = F / M``, ``alpha = F (x_f - x_c) / I`` (segments' linear
  m(x) and the point masses with their rotary inertia), ``M(x) = int_0^x q (x - s) ds``
  from the free nose.  The load case is flown: the vehicle of the flight point at 40 s
  (mass and thrust held, no gravity, no body normal force, no slosh) through air with the
  fin command held in both planes and a critically damped 1 rad/s actuator, so that the
  modes follow the load quasi-statically (the error (w_a / w_1)^2 = 2.2e-3 of the first
  mode's share; measured 3e-4 against the static modal sum); F is read from the state (the
  fin's bending-induced incidence included).  Tolerances are fractions of the peak moment
  over the stations 5-25 m (nose to fin; the kink at the fin station itself converges
  slowest).  The mode-displacement series converges slowly for a moment: its terms go as
  ``Z_j(x_f) EI Z_j'' / (M_j w_j^2) ~ 1/j^2`` (w_j ~ j^2), so its tail after N modes goes
  as 1/N: with 4 modes (the issue's configuration) the truncation measured here is 6.9 %
  (tolerance 10 %); with 16 modes 1.0 %, where the 1/N tail from 4 modes predicts at most
  6.9 % x 4 / 16 = 1.73 % (tolerance 2 %, the quasi-static 0.2 % included); and the error
  must fall from 4 to 16 modes by more than 3 times (measured 6.7), the signature of
  truncation rather than a wrong stiffness, shape or sign (a sign error is 200 %, a wrong
  EI or generalised mass scales every station).  Both planes carry the same moment per
  unit force (the yaw plane's sign convention).
- test_an_attitude_bias_shifts_the_steady_attitude_by_the_closed_form: the rigid short
  period's steady state.  In pitch ``theta'' = mu_alpha alpha + mu_c delta`` (margins'
  ``theta/delta = mu_c / (s^2 - mu_alpha)``, nose up positive, a positive deflection
  pitching nose up, docs/conventions.md) with the fin loop ``delta = -(K_a (theta + b) +
  K_r q)`` reading an IMU biased by b; through the gravity turn the loop's attitude is
  measured from the air-relative velocity, so theta is alpha, and at rest (theta'' = 0, q
  = 0) the loop holds ``d theta = -mu_c K_a b / (mu_c K_a - mu_alpha)`` (mu_alpha,
  mu_c, K_a of margins' flight point and ``autopilot_at`` at the time; -1.32 b at 53-56 s,
  the unstable airframe asking more than the bias).  The flexible ascent flown over
  50-56 s without bending (``n_modes: 0``, slosh off: the rigid loop, with the actuator,
  sensors, filters and the 50 Hz computer), with and without a 0.2 deg pitch IMU bias (no
  noise); the mean difference of the loop's attitude (the sensed attitude less b) over
  53-56 s against the closed form at 54.5 s.  Tolerance, computed in the test, the sum of:
  the closed form's change over 53-56 s (mu_alpha, mu_c, K_a along the flight: half its
  range, 0.5 %); the term the closed form leaves out, the flight path turning under the
  added incidence (``q = gamma'`` at rest: ``mu_c K_r dq / (mu_c K_a - mu_alpha)`` with dq
  the two flights' mean rate difference, 4.4 %); and what is left of the bias's step after
  3 s at the slowest decay of margins' sampled loop without drift (2.2 s^-1: 0.15 %).
  Measured 4.4 % (2.0e-4 of 4.6e-3 rad) against 5.0 %: with the rate term put in the
  balance the flight and the closed form agree to 0.1 %.  mu_alpha left out (d theta =
  -b) misses by 9.2e-4 rad, four times the tolerance; a sign error by 9e-3 rad.

The predicted loop written beside the frequency-response probe is tested with the report
section that shows it (tests/integration/test_report.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import launcher_cli.model.ascent as ASC
from launcher_cli.config import load_config
from launcher_cli.model.flexible import conditions_along, integrate, prepare_flexible
from launcher_cli.model.flight_point import flight_points
from launcher_cli.model.vehicle import autopilot_at
from launcher_cli.physics.margins.loop import discrete_loop_margins
from launcher_cli.physics.pitch_loop import discrete_loop

from ..conftest import CONFIGS

#: a given pitch rate and loose tolerances: a cheap ascent (stage 1 is what the probes use)
CHEAP = ["mission.guidance.upper_pitch_rate_deg_s=-0.18", "analyses.trajectory.rtol=1e-6",
         "analyses.trajectory.output_interval_s=2.0",
         "analyses.trajectory.flexible.mode_interval_s=20"]


@pytest.fixture(scope="module")
def rigid():
    lc = load_config(CONFIGS / "launcher.yaml", CHEAP)
    res = ASC.fly(lc, stop_at_last_burnout=True)
    return res, res.segments[0].model


def _config(extra: list[str]):
    return load_config(CONFIGS / "launcher.yaml", [*CHEAP, *extra])


def _loop(lx, fm, res, t: float, delay: float = 0.0):
    st = lx.config.analyses.trajectory.flexible
    c = conditions_along(fm, res.state_at, np.array([t]))
    fp = flight_points(lx.config, c, st.n_modes, st.element_length_m, st.slosh)[0]
    ap = autopilot_at(lx.config, fp)
    if delay:
        ap = replace(ap, computation_delay=ap.computation_delay + delay)
    return discrete_loop(fp, ap)


def _report(lx, fm, res, t: float):
    lp = _loop(lx, fm, res, t)
    return discrete_loop_margins((lp.A, lp.B, lp.C, lp.D), lp.dt)


def _fly(lx, fm, res, t0: float, t1: float):
    return integrate(prepare_flexible(lx.config, fm, res.state_at, t0, t1, res.state_at(t0)))


def _growth(rigid, base: list[str], t0: float, t1: float, gain_db: float) -> float:
    """Peak deviation of the sensed pitch attitude from the nominal flight in the last
    second of the perturbation [t0, t1] over that in its second second."""
    res, fm = rigid
    nominal = _fly(_config(base), fm, res, t0 - 1, t1)
    k = 10 ** (gain_db / 20)
    r = _fly(_config([*base, f"analyses.trajectory.loop_perturbation={{start_s: {t0}, "
                      f"end_s: {t1}, gain_scale: {k}}}"]), fm, res, t0 - 1, t1)
    dev = np.abs(r.sensed[:, 0] - nominal.sensed[:, 0])
    late = dev[(r.time >= t1 - 1) & (r.time < t1)].max()
    early = dev[(r.time >= t0 + 1) & (r.time < t0 + 2)].max()
    return float(late / early)


def test_the_gain_probe_diverges_below_the_aero_margin(rigid):
    res, fm = rigid
    base = ["analyses.trajectory.flexible.n_modes=2"]
    lx = _config(base)
    t0, t1 = 45.0, 60.0
    reps = [_report(lx, fm, res, t) for t in (t0, 0.5 * (t0 + t1), t1)]
    agm = np.array([r.aero_gain_margin for r in reps])
    for r in reps:       # the crossing is the rigid body's: far below slosh and the modes
        w = [c.omega for c in r.crossings if c.kind == "phase" and c.margin < 0]
        assert len(w) == 1 and w[0] < 1.0
    assert _growth(rigid, base, t0, t1, -(agm.max() + 2)) > 10.0
    assert _growth(rigid, base, t0, t1, -(agm.min() - 2)) < 2.0


def test_the_gain_probe_diverges_above_the_rigid_gain_margin(rigid):
    res, fm = rigid
    base = ["analyses.trajectory.flexible.n_modes=0"]
    lx = _config(base)
    t0, t1 = 51.0, 61.0
    reps = [_report(lx, fm, res, t) for t in (t0, 0.5 * (t0 + t1), t1)]
    gm = np.array([r.rigid_gain_margin for r in reps])
    for r in reps:       # a rigid-body phase crossing (actuator, filters and delays)
        w = [c.omega for c in r.crossings if c.kind == "phase" and c.margin > 0]
        assert 10.0 < min(w) < 20.0
    assert _growth(rigid, base, t0, t1, gm.max() + 2) > 10.0
    assert _growth(rigid, base, t0, t1, gm.min() - 2) < 2.0


def test_the_slosh_delay_margin_cannot_diverge_within_stage_1(rigid):
    res, fm = rigid
    lx = _config(["analyses.trajectory.flexible.n_modes=2"])
    rep = _report(lx, fm, res, 51.0)
    gains = [c for c in rep.crossings if c.kind == "gain"]
    worst = min(gains, key=lambda c: c.delay_margin)
    rigid_crossing = min(gains, key=lambda c: c.omega)
    assert worst.delay_margin == pytest.approx(rep.delay_margin)
    assert 7.0 < worst.omega < 8.0 < 3 * rigid_crossing.omega      # the slosh crossing's
    lp = _loop(lx, fm, res, 51.0, 1.3 * rep.delay_margin)          # 1.3 x the margin
    growth = np.log(np.abs(np.linalg.eigvals(lp.A - lp.B @ lp.C)).max()) / lp.dt
    assert 0.0 < growth < np.log(10.0) / res.mission.t_bo1


def test_an_attitude_bias_shifts_the_steady_attitude_by_the_closed_form(rigid):
    res, fm = rigid
    base = ["analyses.trajectory.flexible.n_modes=0", "analyses.trajectory.flexible.slosh=false"]
    b_deg, t0, t_settled, t1 = 0.2, 50.0, 53.0, 56.0
    b = float(np.radians(b_deg))
    lx = _config(base)
    nominal = _fly(lx, fm, res, t0, t1)
    biased = _fly(_config([*base, "analyses.trajectory.flexible.sensor_errors="
                           f"{{imu_bias_deg: [{b_deg}, 0.0]}}"]), fm, res, t0, t1)
    np.testing.assert_array_equal(nominal.time, biased.time)
    win = (nominal.time >= t_settled) & (nominal.time <= t1)
    d_theta = float(np.mean(biased.sensed[win, 0] - nominal.sensed[win, 0] - b))
    d_q = float(np.mean(biased.sensed[win, 1] - nominal.sensed[win, 1]))
    st = lx.config.analyses.trajectory.flexible
    closed, q_term, decay = [], [], []
    for t in (t_settled, 0.5 * (t_settled + t1), t1):
        c = conditions_along(fm, res.state_at, np.array([t]))
        fp = flight_points(lx.config, c, 0, st.element_length_m, False)[0]
        ap = autopilot_at(lx.config, fp)
        mc, ma, ka, kr = fp.mu_c, fp.mu_alpha, ap.attitude_gain, ap.rate_gain
        assert mc > 0 and ma > 0 and mc * ka > ma       # aft fins, unstable, held
        closed.append(-mc * ka * b / (mc * ka - ma))
        q_term.append(abs(mc * kr * d_q / (mc * ka - ma)))
        lp = discrete_loop(fp, ap, drift=False)
        z = np.abs(np.linalg.eigvals(lp.A - lp.B @ lp.C)).max()
        decay.append(-np.log(z) / lp.dt)
    ref = closed[1]
    tol = (0.5 * (max(closed) - min(closed)) + max(q_term)
           + abs(ref) * np.exp(-min(decay) * (t_settled - t0)))
    assert abs(ref) > 1.2 * b                  # not the bias alone: mu_alpha matters
    assert abs(d_theta - ref) < tol, (d_theta, ref, tol)
    assert tol < 0.1 * abs(ref)


def _free_beam_moment(beam, x_f: float, stations: np.ndarray) -> np.ndarray:
    """Statics of the free beam: the bending moment EI w'' [N m per N] at ``stations``
    under a unit lateral force at x_f balanced by the inertia relief of the rigid-body
    accelerations, integrated from the free nose (exact: 4-point Gauss on the cubic
    integrand of each linear-density segment)."""
    from launcher_cli.physics.massprops import mass_properties

    seg, pts = beam.segments, beam.points
    mp = mass_properties(seg, pts)
    a0, alpha = 1.0 / mp.mass, (x_f - mp.cg) / mp.pitch_inertia
    gx, gw = np.polynomial.legendre.leggauss(4)
    out = np.zeros(len(stations))
    for i, x in enumerate(stations):
        for x0, x1, m0, m1 in zip(seg.x0, seg.x1, seg.m0, seg.m1, strict=True):
            b = min(x1, x)
            if b <= x0:
                continue
            s = x0 + (b - x0) * 0.5 * (gx + 1)
            m = m0 + (m1 - m0) * (s - x0) / (x1 - x0)
            out[i] -= 0.5 * (b - x0) * np.sum(gw * m * (a0 + alpha * (s - mp.cg)) * (x - s))
        for xp, mm, ip in zip(pts.x, pts.m, pts.inertia, strict=True):
            if xp < x:      # the point mass's inertial force, and its inertial couple
                out[i] += -mm * (a0 + alpha * (xp - mp.cg)) * (x - xp) + ip * alpha
        if x_f < x:
            out[i] += x - x_f
    return out


def test_the_bending_moment_is_the_free_beams_statics():
    from launcher_cli.model.flexible import FlexRun, flex_tables, loads
    from launcher_cli.model.flight_point import Conditions
    from launcher_cli.model.mass import beam_at
    from launcher_cli.physics.earth import enu_basis, launch_state
    from launcher_cli.physics.flight.compiled import compile_flight
    from launcher_cli.physics.flight.flexible import (
        M_OMEGA,
        M_S_FIN,
        M_Z_FIN,
        N_RIGID,
        FlexModel,
        FlexParams,
    )
    from launcher_cli.physics.flight.guidance import CoastLaw
    from launcher_cli.physics.flight.quaternion import dcm_to_quat

    stations = np.array([5.0, 10.0, 15.0, 20.0, 25.0])
    cfg = load_config(CONFIGS / "launcher.yaml", [
        f"analyses.trajectory.flexible.load_stations_m={stations.tolist()}"]).config
    fp16 = replace(flight_points(cfg, [Conditions(40.0, 450.0, 40e3, 1.4)], n_modes=16)[0],
                   pendulums=())
    x_f, fin_k, speed, w_a = fp16.effector_station, 0.5, 300.0, 1.0
    ref = _free_beam_moment(beam_at(cfg.vehicle, 40.0), x_f, stations)
    lat, lon = np.radians(5.2), np.radians(-52.8)
    r0, v0 = launch_state(lat, lon, 1000.0)
    east, north, up = enu_basis(lat, lon)
    rows = np.array([[fp16.mass, fp16.cg, 0.1 * fp16.pitch_inertia, fp16.pitch_inertia]] * 2)
    rigid = compile_flight([(0.0, 1e3, np.array([0.0, 1e3]), rows)], [],
                           (np.array([0.0, 10.0]), np.zeros(2), np.zeros(2),
                            np.full(2, fp16.cg)), None, CoastLaw().packed(), s_ref=1.0,
                           wn=1.0, zeta=0.7, wn_roll=1.0, fin_k=fin_k, fin_station=x_f,
                           gravity=False, atmosphere=True, j2=False, fins_active=True)
    errors = {}
    for n_modes in (4, 16):
        fp = replace(fp16, modes=fp16.modes[:n_modes])
        tab = flex_tables([fp])
        model = FlexModel(rigid, tab, FlexParams(w_a, 1.0, 0.35, 1.0,
                                                 nozzle_station=float(fp.nozzle_station)))
        lay = model.layout
        y = np.zeros(lay.size)
        y[0:3], y[3:6] = r0, v0 + speed * east
        y[6:10] = dcm_to_quat(np.column_stack([east, north, up]))   # flying along x
        t1 = 12.0          # the actuator's critically damped rise settled to 1e-4
        y = model.step(0.0, t1, int(np.ceil(t1 * tab.modes[0, :, M_OMEGA].max())), y,
                       np.radians([2.0, -1.0]))
        run = FlexRun(np.array([t1]), y[None, :], np.zeros((1, 2)), np.zeros((1, 4)),
                      np.zeros((1, 2)), lay, tab, model.params, model, [fp], 1, 50.0)
        moment = loads(cfg, run).bending_moment[0]
        qbar = model.air(run.time, y[None, :N_RIGID])[0, 0]
        md = tab.modes[0]
        worst = 0.0
        for k in range(2):
            eta = y[lay.eta + k * n_modes:lay.eta + (k + 1) * n_modes]
            rate = y[lay.eta_rate + k * n_modes:lay.eta_rate + (k + 1) * n_modes]
            force = qbar * fin_k * (y[13 + k] - md[:, M_S_FIN] @ eta
                                    - md[:, M_Z_FIN] @ rate / speed)
            assert abs(force) > 100.0                       # a load, in both planes
            worst = max(worst, np.abs(moment[:, k] / force - ref).max() / np.abs(ref).max())
        errors[n_modes] = worst
    assert errors[16] < 0.02
    assert errors[4] < 0.10
    assert errors[4] > 3 * errors[16]
