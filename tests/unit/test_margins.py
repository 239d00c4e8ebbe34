"""In-process tests; the CLI runs of the same subject are in
tests/integration/test_margins_cli.py.  References and tolerances:

``lvdyn margins`` end to end: results contract, cases, requirements, bad input.

Tolerances and equalities:

- test_pade_order_follows_the_band_with_loop_gain: python-control's Pade-12 closed-loop
  poles, counted by sign: the nearest to the axis is at Re = -2.1e-3, its own error (Newton
  step of 1 + L Pade, evaluated by hand) 2e-15.
- test_discrete_margins_converge_to_the_continuous_ones: a convergence rate (differences
  91 down to 6.6e-3 deg, far above the engine's rounding).
- test_blended_sensors_slopes_against_the_nodal_shape: np.gradient of the nodal shape (a
  first-order difference between nodes); 2 % of the largest slope.
- test_vertices_and_monte_carlo_cases_are_seeded_and_stable: the case count from the
  config by hand (one at a time at each dispersion's scan points, per sensor unit and mode,
  then 2^m corners); exact.
- test_discrete_margins_at_high_sample_rates: strict xfail recording the sampled-loop
  engine's lost crossing at 1 kHz and above; 0.1 deg against the continuous loop.
- test_summary_states_the_shortfall_and_how_each_mode_is_judged: the stored datasets of the
  same run (min over cases, limit - worst); exact to the printed 3-4 significant digits.
- test_wrapped_phase_lies_in_its_window_and_is_congruent: the definition (window, mod 360);
  1e-12 turns.
"""

from __future__ import annotations

import numpy as np
import pytest

from launcher_cli.analyses import margins as M
from launcher_cli.config import load_config
from launcher_cli.physics.margins import MarginsError, loop_margins

from ..conftest import CONFIGS

NO_TIMES = "analyses.margins.times_s=null"     # the table's own times
# two dispersions with their four corners: 1 nominal + 2 x 2 extremes + 2^2 corners = 9
# cases (the shipped vehicle's 26 expanded dispersions make 97: too slow for these tests)
SMALL_DISPERSIONS = ["vehicle.dispersions={mass: {kind: normal, sigma_fraction: 0.02}, "
                     "normal_force_slope: {kind: uniform, range_fraction: 0.3}}",
                     "analyses.margins.vertex_corners=[mass, normal_force_slope]"]


def test_vertices_and_monte_carlo_cases_are_seeded_and_stable():
    """The shipped vehicle's case set, counted from its config by hand: every dispersion
    one at a time at its scan points (a uniform or normal one at its two extremes, a
    searched one at its search points less the nominal 0), the sensor slope once per
    sensor unit and mode and the effector displacement once per mode, then the 2^m corners
    of ``vertex_corners``; then the Monte Carlo cases."""
    loaded = load_config(CONFIGS / "launcher.yaml", ["analyses.margins.monte_carlo=5",
                                                     "analyses.margins.seed=7"])
    v, st = loaded.config.vehicle, loaded.config.analyses.margins
    cases = M.design_cases(v, st, loaded.where)
    units = [v.sensors.imu.station_m] + ([v.sensors.imu.blend.station_m]
                                         if v.sensors.imu.blend else [])
    gyro = v.sensors.rate_gyro
    if gyro is not None:                  # a rate gyro on a unit of its own adds its slopes
        units += [x for x in [gyro.station_m] + ([gyro.blend.station_m] if gyro.blend
                                                  else []) if x not in units]
    per_key = {"sensor_slope": len(units) * st.n_modes, "effector_displacement": st.n_modes}
    n_one = 0
    for key, d in v.dispersions.items():
        points = d.search_points - (d.search_points % 2) if d.kind == "search" else 2
        n_one += per_key.get(key, 1) * points
    corners = [k for k in st.vertex_corners if k in v.dispersions]
    n_vert = n_one + 2 ** len(corners)
    assert len(cases) == 1 + n_vert + 5
    assert len(v.dispersions) == 16 and len(units) == 2 and st.n_modes == 4   # 1 + 96 + 5
    assert cases[0] == ("nominal", {})
    # one at a time at +-range (uniform) and +-3 sigma (normal)
    one = dict(cases[1:1 + n_one])
    assert one["vertex:normal_force_slope=-0.3"] == {"normal_force_slope": pytest.approx(-0.3)}
    assert one["vertex:mass=+0.06"] == {"mass": pytest.approx(0.06)}
    # the first corner: every corner dispersion at its lower end
    first = cases[1 + n_one]
    assert first[0] == "vertex:corner" + "-" * len(corners)
    assert first[1]["normal_force_slope"] == pytest.approx(-0.3)
    assert first[1]["mass"] == pytest.approx(-0.06)
    mc = 1 + n_vert
    assert [c[0] for c in cases[mc:]] == [f"mc{i:05d}" for i in range(5)]
    again = M.design_cases(v, st.model_copy(update={"monte_carlo": 9}), loaded.where)
    # a Monte Carlo case does not depend on how many cases there are (SeedSequence.spawn)
    assert again[mc:mc + 5] == cases[mc:]
    other = M.design_cases(v, st.model_copy(update={"seed": 8}), loaded.where)
    assert other[mc] != cases[mc]


def test_every_dispersion_key_changes_the_loop():
    """Each key the model understands moves the nominal loop's frequency response."""
    from launcher_cli.config.schema import DISPERSION_KEYS
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.pitch_loop import disperse, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(72.0, 938.0, 45000.0, 2.9)])[0]
    ap = autopilot_at(cfg, fp)
    w = np.logspace(-1, 2.3, 400)
    base = loop(fp, ap).response(w)
    for key in DISPERSION_KEYS:
        if key == "delay":
            continue                      # applied to the loop by analyses.margins.evaluate
        got = loop(disperse(fp, {key: 0.1}, 30.4), ap).response(w)
        assert np.max(np.abs(got - base) / np.abs(base)) > 1e-4, key


def test_discrete_margins_converge_to_the_continuous_ones():
    """At a rising sample rate the exact sampled loop's margins approach those of the
    continuous loop with its half-sample delay (difference shrinking with dt)."""
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.margins import discrete_loop_margins
    from launcher_cli.physics.pitch_loop import discrete_loop, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(100.0, 1600.0, 20000.0, 5.0)], n_modes=0,
                       slosh=False)[0]
    diffs = []
    for rate in RATES:
        ap = autopilot_at(cfg, fp)
        ap = type(ap)(ap.attitude_gain, ap.rate_gain, ap.attitude_filter, ap.rate_filter, rate,
                      ap.computation_delay)
        c = loop_margins(loop(fp, ap).to_control(), loop(fp, ap).delay)
        d_sys = discrete_loop(fp, ap)
        d = discrete_loop_margins((d_sys.A, d_sys.B, d_sys.C, d_sys.D), d_sys.dt)
        diffs.append(abs(c.phase_margin - d.phase_margin))
    # second order in dt (the half-sample delay is the first-order term): each 2x faster
    # sampling divides the difference by about 4 (measured 7.1, 4.5, 4.1), where a first
    # order error would halve it: at least 3 here
    assert all(b < a / 3 for a, b in zip(diffs, diffs[1:], strict=False)), diffs
    assert diffs[-1] < 0.2                         # degrees (measured 0.10)


#: the sample rates [Hz] of the convergence test: the sampled-loop engine loses a phase
#: crossing at 1 kHz and above on this loop (test_discrete_margins_at_high_sample_rates)
RATES = (100.0, 200.0, 400.0, 800.0)


@pytest.mark.xfail(strict=True, raises=MarginsError, reason=(
    "physics.margins.discrete_loop_margins: 'phase crossing lost in refinement' near "
    "1.0-1.7 krad/s on the rigid loop at 100 s sampled at 1 kHz and above (the crossing "
    "lost was dropped silently before issue 22; now it raises): an engine defect"))
def test_discrete_margins_at_high_sample_rates():
    """The sampled-loop engine evaluates the loop of the convergence test sampled at 1, 1.6,
    2 and 3.2 kHz (reference: the same loop's continuous margins with its half-sample
    delay, which the engine finds; 0.1 deg, the trend of the convergence test)."""
    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.margins import discrete_loop_margins
    from launcher_cli.physics.pitch_loop import discrete_loop, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(100.0, 1600.0, 20000.0, 5.0)], n_modes=0,
                       slosh=False)[0]
    for rate in (1000.0, 1600.0, 2000.0, 3200.0):
        ap = autopilot_at(cfg, fp)
        ap = type(ap)(ap.attitude_gain, ap.rate_gain, ap.attitude_filter, ap.rate_filter, rate,
                      ap.computation_delay)
        c = loop_margins(loop(fp, ap).to_control(), loop(fp, ap).delay)
        d_sys = discrete_loop(fp, ap)
        d = discrete_loop_margins((d_sys.A, d_sys.B, d_sys.C, d_sys.D), d_sys.dt)
        assert abs(c.phase_margin - d.phase_margin) < 0.1, rate


def test_pade_order_follows_the_band_with_loop_gain():
    """A dispersed shipped loop at t = 100 s has a phase-stabilised bending mode at 85 rad/s,
    where omega x delay = 3.4: Pade orders 1-3 put a closed-loop pair there in the right
    half-plane, orders 4-11 do not, and neither does the Nyquist count. The verdict must be
    the converged one (checked here against order 12 with python-control)."""
    import control

    from launcher_cli.model.flight_point import Conditions, flight_points
    from launcher_cli.model.vehicle import autopilot_at
    from launcher_cli.physics.pitch_loop import disperse, loop

    cfg = load_config(CONFIGS / "launcher.yaml").config
    fp = flight_points(cfg, [Conditions(100.0, 1698.7, 2614.7, 5.198, 1.95e6)])[0]
    vals = {"mass": 0.06, "normal_force_slope": -0.3, "control_effectiveness": 0.3,
            "bending_frequency": 0.15}
    sys = loop(disperse(fp, vals, 30.4), autopilot_at(cfg, fp))
    rep = loop_margins((sys.A, sys.B, sys.C, sys.D), sys.delay)
    num, den = control.pade(sys.delay, 12)
    cl = control.feedback(control.series(control.ss(control.tf(num, den)), sys.to_control()),
                          1).poles()
    assert rep.stable == bool(np.all(cl.real < 0))
    assert rep.n_unstable_closed_loop == int(np.sum(cl.real > 0))
    assert rep.pade_order >= 4


@pytest.mark.parametrize("sets", [
    [],                                            # shipped: both blended alike
    ["vehicle.sensors.rate_gyro.blend={station_m: 14.0, time_s: [20.0, 100.0], "
     "weight: [0.6, 0.2]}"],                       # each channel its own partner and schedule
    ["vehicle.sensors.imu.blend=null"],
    ["vehicle.sensors.imu=null"],                  # the rate gyro (and its blend) is the IMU
    ["vehicle.sensors.rate_gyro=null"],            # the IMU (and its blend) gives the rate
])
def test_blended_sensors_slopes_against_the_nodal_shape(sets):
    """``vehicle.sensors.<imu|rate_gyro>.blend``: a sensor's slope is (1 - w) Z'(x_sensor) +
    w Z'(x_blend), w interpolated in the schedule; a sensor standing in for a missing one
    brings its blend.  Reference: each mode's slope at the stations by central differences of
    the nodal mode shape of ``lvdyn modes`` (np.gradient, interpolated), not its Hermite slope
    field; tolerance 2 % of the largest slope at the stations involved.  The shipped schedule
    cancels the first mode's blended slope to 5 % of the single sensor's at every margins
    slice."""
    from launcher_cli.analyses.modes import compute_modes
    from launcher_cli.model.flight_point import Conditions, flight_points

    cfg = load_config(CONFIGS / "launcher.yaml", sets).config
    sens = cfg.vehicle.sensors
    channels = {"imu_slope": sens.imu or sens.rate_gyro,
                "gyro_slope": sens.rate_gyro or sens.imu}
    times = [20.0, 51.0, 66.0, 100.0]              # 66 s lies between schedule points
    conds = [Conditions(t, 500.0, 30000.0, 1.5) for t in times]
    pts = flight_points(cfg, conds, n_modes=2, slosh=False)
    res = compute_modes(cfg.vehicle, times, 2, cfg.analyses.margins.element_length_m)
    for k, (t, fp) in enumerate(zip(times, pts, strict=True)):
        sl = res.slices[k]
        for j, m in enumerate(fp.modes):
            def slope(x, j=j, sl=sl):
                return float(np.interp(x, sl.nodes, np.gradient(sl.shape[j], sl.nodes)))
            for field, g in channels.items():
                xs = [g.station_m] + ([g.blend.station_m] if g.blend is not None else [])
                w = 0.0 if g.blend is None else float(np.interp(t, g.blend.time_s,
                                                                g.blend.weight))
                ref = (1 - w) * slope(xs[0]) + w * slope(xs[-1])
                scale = max(abs(slope(x)) for x in xs)
                assert abs(getattr(m, field) - ref) <= 0.02 * scale, (field, t, j)
                if not sets and j == 0 and t in g.blend.time_s:
                    assert abs(getattr(m, field)) <= 0.05 * abs(slope(g.station_m)), t


# ----------------------------------------------------------------------------- messages, plots
def test_summary_states_the_shortfall_and_how_each_mode_is_judged():
    """The summary's requirement lines against values computed here from the stored
    datasets of the same run: the worst judged margin (the sampled bending-free loop's
    minimum over the cases), its shortfall ``limit - worst`` (printed to 3 significant
    digits: exact to that rounding), and a mode whose peak is above 0 dB said to be judged
    by its phase margin (the smallest stored sampled-loop phase margin of that mode)."""
    from launcher_cli.analyses.margins import run as run_margins

    at_72 = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [938.0], "
             "dynamic_pressure_Pa: [45000.0], mach: [2.9]}")
    loaded = load_config(CONFIGS / "launcher.yaml", [at_72, NO_TIMES] + SMALL_DISPERSIONS)
    out = run_margins(loaded)
    lines = {ln.split()[1].rstrip(":"): ln for ln in out.summary
             if ln.strip().split()[:1] in (["pass"], ["FAIL"])}
    d = out.datasets
    lim = float(d["/margins/requirements/limit"].data[4])
    worst = float(np.nanmin(d["/margins/discrete/rigid_body/rigid_delay_margin"].data))
    assert worst < lim                       # the shipped loop misses it at 72 s
    line = lines["rigid_delay_margin"]
    assert line.lstrip().startswith("FAIL")
    assert f"worst {worst:.4g} s" in line
    assert f"{lim - worst:.3g} s below the limit {lim:g} s" in line
    modes = list(d["/margins/mode_names"].data)
    j = modes.index("slosh_oxidiser")
    peak = d["/margins/discrete/mode_peak_gain"].data[:, :, j]
    pm = d["/margins/discrete/mode_phase_margin"].data[:, :, j]
    assert (peak > 0).all()                  # phase-stabilised in every case
    line = lines["mode:slosh_oxidiser"]
    assert "phase-stabilised" in line and "judged by its phase margin" in line
    assert f"smallest {np.nanmin(pm):.1f} deg" in line and "-6 dB" not in line
    assert lines["stable"].split(":")[1].strip().startswith("closed loop")
    assert "limit 1" not in lines["stable"]


@pytest.mark.parametrize("phase", [np.linspace(-2500.0, 500.0, 301), np.array([-180.0, 0.0,
                                                                                -360.0])])
def test_wrapped_phase_lies_in_its_window_and_is_congruent(phase):
    """wrap_phase against the definition: in [-360, 0) and equal to the input modulo 360
    (1e-9 deg: a subtraction of multiples of 360 from numbers below 3000)."""
    from launcher_cli.io.margins_plots import PHASE_WINDOW, wrap_phase

    w = wrap_phase(phase)
    assert (w >= PHASE_WINDOW[0]).all() and (w < PHASE_WINDOW[1]).all()
    turns = (phase - w) / 360.0
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)
