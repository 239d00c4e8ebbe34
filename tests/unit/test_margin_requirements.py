"""The margins verdict (issue 22): the sampled loop judged, rigid-body margins by physics, a
missing margin fails, the out-of-sample statistics.

test: reference, tolerance, why

- test_pass_matrix_follows_the_sampled_loop: the stored sampled and continuous phase
  margins of the same run, a limit set between them; exact (a comparison of stored numbers
  with the limit, which lies 1/4 of their difference away from either).
- test_rigid_gain_margin_inside_a_mode_band_is_the_truncated_loops: a closed form of the
  rigid loop ``L(jw)`` and scipy's brentq on ``Im L = 0``; 1e-9 relative (brentq to 1e-14
  in frequency, the engine refines to machine precision; a gain at a simple root moves by
  |dL/dw| dw, ~1e-12).
- test_a_missing_margin_fails_with_its_reason: the rule as docs/margins.md states it (a
  margin that does not exist fails, except the aerodynamic one of an aerodynamically stable
  vehicle and a mode absent at the slice); exact (booleans).
- test_clopper_pearson_against_scipy: scipy.stats.binomtest(k, n).proportion_ci(
  method="exact") at 90 % two-sided, whose upper end is the one-sided 95 % bound; 1e-12
  relative (two evaluations of the same Beta quantile).
"""

from __future__ import annotations

import control
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import binomtest

from launcher_cli.analyses import stability as S
from launcher_cli.analyses.margins.verify import failure_probability_upper
from launcher_cli.config import load_config
from launcher_cli.physics.margins import loop_margins

from ..conftest import CONFIGS

ONE = ("analyses.margins.flight_points={time_s: [72.0], velocity_m_s: [938.0], "
       "dynamic_pressure_Pa: [45000.0], mach: [2.9]}")
SMALL = [ONE, "analyses.margins.times_s=null", "analyses.margins.vertices=false"]


def test_pass_matrix_follows_the_sampled_loop() -> None:
    res = S.compute_margins(load_config(CONFIGS / "launcher.yaml", SMALL))
    ev = res.evaluations[0][0]
    assert res.verdict_loop == "sampled" and ev.discrete is not None
    fp = res.points[0]
    cont = ev.margins(fp, load_config(CONFIGS / "launcher.yaml", SMALL).config.analyses.margins,
                      sampled=False).phase_margin
    samp = ev.margins(fp, load_config(CONFIGS / "launcher.yaml", SMALL).config.analyses.margins,
                      sampled=True).phase_margin
    assert np.isfinite(cont) and np.isfinite(samp) and abs(cont - samp) > 0.1
    # a limit between the two: the verdict follows the sampled loop, the continuous pass
    # matrix (reported beside it) the continuous one
    lim = 0.5 * (cont + samp)
    res2 = S.compute_margins(load_config(CONFIGS / "launcher.yaml", SMALL + [
        f"analyses.margins.requirements.phase_margin_deg={lim}"]))
    j = res2.requirements.names.index("phase_margin")
    assert bool(res2.passed[0, 0, j]) == (samp >= lim)
    assert res2.passed_continuous is not None
    assert bool(res2.passed_continuous[0, 0, j]) == (cont >= lim)
    assert res2.passed[0, 0, j] != res2.passed_continuous[0, 0, j]


MU_A, MU_C, W_A, Z_A, KA, KR, TAU = 3.38, 4.56, 70.0, 0.7, 1.5, 0.4, 0.03


def _rigid_closed_form(w: float) -> complex:
    act = W_A**2 / (W_A**2 - w**2 + 2j * Z_A * W_A * w)
    return complex((KA + 1j * KR * w) * act * MU_C / (-(w**2) - MU_A) * np.exp(-1j * w * TAU))


def test_rigid_gain_margin_inside_a_mode_band_is_the_truncated_loops() -> None:
    s = control.tf("s")
    rigid = (KA + KR * s) * W_A**2 / (s**2 + 2 * Z_A * W_A * s + W_A**2) * MU_C / (s**2 - MU_A)
    # the rigid loop's high-frequency phase crossing, by hand
    w180 = brentq(lambda w: _rigid_closed_form(w).imag, 15.0, 40.0, xtol=1e-14)
    gm_ref = -20 * np.log10(abs(_rigid_closed_form(w180)))
    # a lightly damped bending mode 15 % above it: its band (25 %) holds the rigid crossing
    wb = 1.15 * w180
    mode = 1 + 0.02 * s**2 / (s**2 + 2 * 0.01 * wb * s + wb**2)
    full = loop_margins(control.ss(rigid * mode), TAU, modes={"bending_1": wb})
    trunc = loop_margins(control.ss(rigid), TAU, modes={})
    # the crossing at w180 is filed under bending_1: the whole loop's classification misses
    # it (NaN, or a later crossing's far larger value)
    assert not (full.rigid_gain_margin <= gm_ref + 1.0)
    assert trunc.rigid_gain_margin == pytest.approx(gm_ref, rel=1e-9)
    m = S.loop_margins_of(full, trunc, 3.0, "rigid_delay_margin")
    assert m.rigid_gain_margin == trunc.rigid_gain_margin
    assert m.mode_peak_gain_db == full.mode_peak_gain_db     # the modes: the whole loop


def test_a_missing_margin_fails_with_its_reason() -> None:
    st = load_config(CONFIGS / "launcher.yaml").config.analyses.margins
    reqs = S.requirement_table(st, ["bending_1"])
    good = dict(stable=True, aero_gain_margin=10.0, rigid_gain_margin=10.0,
                phase_margin=45.0, delay_margin=0.2, mode_peak_gain_db={"bending_1": -20.0},
                mode_phase_margin_deg={}, mu_alpha=3.0)
    assert all(reqs.judge(S.LoopMargins(**good)))
    why = "no rigid-band phase crossing; searched 0.0001 to 157 rad/s"
    miss = S.LoopMargins(**{**good, "rigid_gain_margin": float("nan")},
                         reasons={"rigid_gain_margin": why})
    verdicts = reqs.verdicts(miss)
    j = reqs.names.index("rigid_gain_margin")
    assert verdicts[j] is not None and why in verdicts[j]
    assert sum(v is not None for v in verdicts) == 1
    for name in ("phase_margin", "delay_margin"):
        assert not all(reqs.judge(S.LoopMargins(**{**good, name: float("nan")})))
    # no aerodynamic margin: a failure when the vehicle is aerodynamically unstable only
    aero = {**good, "aero_gain_margin": float("nan")}
    assert not all(reqs.judge(S.LoopMargins(**aero)))
    assert all(reqs.judge(S.LoopMargins(**{**aero, "mu_alpha": -1.0})))
    # a mode absent at the slice
    assert all(reqs.judge(S.LoopMargins(**{**good, "mode_peak_gain_db": {}})))


@pytest.mark.parametrize(("k", "n"), [(0, 2000), (1, 2000), (5, 2000), (3, 10), (0, 1),
                                      (7, 7)])
def test_clopper_pearson_against_scipy(k: int, n: int) -> None:
    ref = binomtest(k, n).proportion_ci(confidence_level=0.90, method="exact").high
    assert failure_probability_upper(k, n, 0.95) == pytest.approx(ref, rel=1e-12)
