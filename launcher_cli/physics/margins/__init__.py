"""Stability margins of a SISO loop: every crossing, classified, with a checked stability verdict.

Loop and conventions
--------------------
``L(s) = (C (sI - A)^-1 B + D) e^(-s delay)``, SISO, negative feedback (closed loop
``1 / (1 + L)``).  Frequencies in rad/s, gains in dB, phases in degrees, delays in s.

* A **gain crossing** is a frequency where ``|L| = 1``; its ``margin`` is the phase margin
  ``PM = 180 + arg L`` wrapped to (-180, 180] [deg] and its delay margin is
  ``PM_rad / omega`` (``PM < 0``: ``(PM_rad + 2 pi) / omega``, as MATLAB's ``allmargin``).
* A **phase crossing** is a frequency where ``L`` is real and negative (``arg L = -180 mod
  360``), including ``omega = 0`` when ``L(0) < 0``; its ``margin`` is ``-20 log10 |L|`` [dB]:
  positive, the gain may rise by that much; negative, it may fall by ``|margin|`` dB.
* ``phase_deg`` is ``arg L`` in (-360, 0].

Method
------
*Evaluation.*  :func:`frequency_response` reduces ``A`` to upper Hessenberg form
``H = Q^T A Q`` (orthogonal, so no conditioning is lost) and solves ``(sI - H) x = Q^T B``
at every frequency at once by Gaussian elimination with adjacent-row pivoting, O(n^2) per
frequency: accurate for lightly damped and for defective (Jordan) systems, unlike
transfer-function polynomials.  The root refinement's few-point calls use the modal sum
``D + sum_k r_k / (s - lambda_k)`` instead where the eigenvector matrix is well conditioned
(cond < 1e5, relative error ~ cond eps), the Hessenberg solve otherwise.
:func:`batch_margins` uses the eigen-decomposition ``A = V diag(lambda) V^-1``
throughout (``L = D + sum_k r_k / (s - lambda_k)``, residues
``r_k = (C V)_k (V^-1 B)_k``), with the analytic derivative, in a compiled kernel.

*Crossings.*  The grid is log-spaced over ``[min |lambda| / 10, 10 max |lambda|]`` (nonzero
open-loop poles; ``omega_range`` overrides) plus, around every complex pole (and, in
:func:`loop_margins`, zero) ``lambda = -sigma + j omega_d``, points ``omega_d + t sigma``
for ``|t|`` up to 150, so a mode of damping ratio 0.005 is sampled across its half-power
width.  Sign changes of ``log |L|`` (gain) and of ``Im L / |L|`` with ``Re L < 0`` (phase)
bracket the crossings, which are refined to machine precision (Illinois regula falsi in
:func:`loop_margins`, safeguarded Newton in :func:`batch_margins`; the batch kernel also
subdivides an interval whose end slopes point to a hidden pair of roots).  The two paths
share nothing but the grid rule and find the same crossings (``tests/unit/test_loop_margins.py``).

*Stability.*  Closed-loop poles: eigenvalues of ``A - B (1 + D)^-1 C``, the delay in series
as a Pade approximant whose order rises (from ``ceil(w delay / 2) + 1``, w the highest
frequency where ``|L| > 0.01``) until the count of unstable poles is the same for three
consecutive orders (``MarginReport.pade_order`` is the last).  Nyquist: the
change of ``arg(1 + L)`` along ``s = eps + j omega``, ``omega`` from 0 to far above the last
pole, doubled by conjugate symmetry, gives ``N`` counter-clockwise encirclements of -1 and
``Z = P - N`` (``P``: open-loop poles with ``Re > eps``).  The grid is refined wherever the
phase of ``1 + L`` moves by more than pi/4 between neighbours.  ``eps = 0`` unless an
open-loop pole lies on the imaginary axis (``|Re| <= 1e-9 max(1, |lambda|_max)``); then
``eps`` is ten times that tolerance, and poles in between count on the stable side in both
counts.  Hidden (uncontrollable or unobservable) modes enter both ``P`` and the closed-loop
eigenvalues alike.  Disagreement raises :class:`MarginsError` with both counts.  A pole
with ``|Re| <= tol`` is marginal: not counted unstable, noted in ``reasons["stable"]``; the
Nyquist count may include or exclude it (it lies on the contour to that tolerance), so the
two agree when ``Z`` lies between the unstable count and that count plus the marginal ones.
Discrete loops use ``z = r e^(j omega dt)`` on the unit circle (``r = 1``, or slightly more
with poles on the circle) and eigenvalues outside the unit circle.

*Disk margin* (Seiler, Packard and Gahinet, "An introduction to disk margins", IEEE Control
Systems Magazine 40(5), 2020; skew sigma = 0, the balanced case): ``alpha = 1 / max_w
|S - T| / 2 = 1 / max_w |(1 - L) / (2 (1 + L))|`` (python-control's ``disk_margins`` with
``skew = 0``), disk gain margin ``20 log10((1 + alpha/2) / (1 - alpha/2))`` dB (infinite for
``alpha >= 2``) and disk phase margin ``2 atan(alpha / 2)`` deg; 0 when the closed loop is
unstable.  The maximum is found on the Nyquist grid and refined by bounded scalar search.

Classification
--------------
``modes`` maps flexible and slosh mode names to natural frequencies [rad/s].  A crossing
within a factor ``1 + band`` of a mode's frequency (nearest mode in log-frequency) gets that
mode's name as ``source``; the others are rigid-band (``"rigid"``).  The **rigid-body
crossover** is the rigid-band gain crossing nearest (in log-frequency) to
``rigid_crossover`` if given, else the highest-frequency rigid-band gain crossing.
Rigid-band *gain* crossings below 0.3 x the crossover are ``"drift"`` (the lateral-drift
mode; their delay margins still count in ``delay_margin``).

* ``aero_gain_margin`` [dB, gain reduction]: min of ``20 log10 |L|`` over rigid-band phase
  crossings below the crossover with ``|L| > 1`` (``omega = 0`` included).
* ``rigid_gain_margin`` [dB, gain increase]: min of ``-20 log10 |L|`` over rigid-band phase
  crossings above the crossover with ``|L| < 1``.
* Without a rigid-band gain crossing these two take every rigid-band phase crossing with
  ``|L| > 1``, respectively ``|L| < 1``, and ``phase_margin`` is NaN.
* ``phase_margin``: PM at the crossover; ``delay_margin``: min over every gain crossing
  (as MATLAB's ``allmargin`` reports it); ``rigid_delay_margin``: min over the rigid-band
  and drift gain crossings only (the rigid-body delay margin of the field's conventions, a
  phase-stabilised mode being judged by its own phase margin; REFERENCES.md, D-CASES).
* ``mode_peak_gain_db[name]``: max ``20 log10 |L|`` over ``[w / (1 + band), w (1 + band)]``
  (dense grid, then bounded scalar refinement; a sampled loop's bands end at 1.5 x the
  Nyquist frequency); ``mode_phase_margin_deg[name]``: min ``|PM|``
  over the gain crossings in that band (a crossing nearer to a neighbouring mode whose band
  overlaps counts for both), NaN (gain-stabilised) if there are none.

A margin that does not exist is NaN with the reason in ``reasons[<field name>]`` (per mode:
``reasons["mode_phase_margin_deg:<name>"]``).

Modules: :mod:`.response` (frequency response), :mod:`.crossings` (grid, brackets,
refinement), :mod:`.stability` (Pade, closed-loop poles, Nyquist), :mod:`.classify`,
:mod:`.loop` (the single-loop entry points), :mod:`.batch` (the compiled batch kernel),
:mod:`.sampled` (batched sampled loops: the zero-order hold in closed modal form, no
``expm``, the discrete controller in series, a compiled kernel on the unit circle).
"""

from launcher_cli.physics.margins.batch import batch_margins, batch_unstable
from launcher_cli.physics.margins.common import Crossing, MarginReport, MarginsError
from launcher_cli.physics.margins.loop import discrete_loop_margins, loop_margins
from launcher_cli.physics.margins.response import frequency_response
from launcher_cli.physics.margins.sampled import batch_sampled_margins, zoh_modal

__all__ = ["Crossing", "MarginReport", "MarginsError", "batch_margins", "batch_unstable",
           "batch_sampled_margins", "discrete_loop_margins", "frequency_response",
           "loop_margins", "zoh_modal"]
