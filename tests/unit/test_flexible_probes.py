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
