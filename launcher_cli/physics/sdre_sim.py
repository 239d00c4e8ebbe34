"""Closed-loop simulation of the SDRE-FOS autopilot on a truth plant.

Timing: the control ``u_k`` is computed at ``t_k = kT`` and held over ``[kT, (k+1)T)``;
outputs are sampled at ``kT + j Delta`` (j = 0..N-1); at ``(k+1)T`` the FOS estimate
``x_hat = Ly y + Lu u_k`` uses those N samples and the matrices of step k.  The initial state
is known (the paper's assumption).

Tracking (the paper's law): regulation about the trim point of the command,
``u = u_trim - K (x_hat - x_trim)``, the command saturated to the actuator limits.  With
integral action (``integral_weight > 0``) the controller's model gains the state
``xi' = y_t - r`` (y_t the tracked state, r the command), the Riccati equation is solved
for the augmented model and ``u = u_trim - K_x (x_hat - x_trim) - K_i xi``.  ``xi`` is the
controller's own state, summed at the fast rate from the output samples: ``y_t = a.y +
b.integral(y) + c`` (``track_from_outputs``; the integral by the trapezoid rule, c from the
known initial state), so a truth plant whose aerodynamics differ from the model's still
settles on the command; without such rows, from the estimate.
The Riccati equation is that of ``riccati_states`` (the plant's scheduling states out: K
is zero on them).

Modelled actuator (``n_est``): FOS rebuilds the plant's states from the samples; the
actuator's states are known, propagated by the model from the commands that acted
(``x_k = Ly y + Lu u + Lk x_known,k-1``).

Actuator delay: the truth's actuator sees the command ``d`` seconds late.  A controller
that models it (``delay_periods = d / T``, a whole number) feeds FOS the command that
actually acted over the last interval and predicts the state ``d`` ahead through the
model's (G, H) with the commands already sent, so both the estimate and the control stay
exact on a linear plant.

The truth plant (its own, possibly scaled, parameters, plus the actuator: second order
with rate and position limits, and the delay) is integrated by RK4 with a fixed number of
steps per Delta; sensors add bias, Gaussian noise (seeded) and quantisation.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.plants import Plant
from launcher_cli.physics.sdre import (
    RANK_TOL,
    SdreFailure,
    dare,
    dare_newton,
    expm_small,
    fos_gains_partial,
    gain,
    riccati_residual,
    uncontrollable_unstable,
    zoh_fast_slow,
)
from launcher_cli.physics.sdre_kernel import fast_step

__all__ = ["ControllerSettings", "TruthSettings", "SimRecord", "simulate_sdre_fos",
           "sdrefos_step", "SdreFosController", "augment_integral"]

F = NDArray[np.float64]


@dataclass(frozen=True)
class ControllerSettings:
    period: float                  # T [s]
    n_sub: int                     # N
    q: F                           # (n, n)
    r: F                           # (m, m)
    c: F                           # (p, n) measured outputs
    u_max: F                       # (m,) command limits
    q_fn: Callable[[F], F] | None = None
    r_fn: Callable[[F], F] | None = None
    residual_tol: float = 1e-8
    integral_weight: float = 0.0   # Q weight of the integral state; 0: no integral action
    track_from_outputs: tuple[F, F] | None = None   # (a, b): y_t = a.y + b.int(y) + c
    delay_periods: int = 0         # truth actuator delay the controller compensates [T]
    rate_limit: float = np.inf     # modelled actuator: keep its rate within this [rad/s]
    actuator: tuple[float, float] | None = None   # modelled actuator (w_n, zeta)
    # FOS rebuilds the first n_est states from the output samples; states n_est.. of the
    # model (the modelled actuator's) are known: propagated from the commands by the model.
    # None: FOS rebuilds them all
    n_est: int | None = None
    # states of the Riccati model (indices into the model, integral state included); the
    # others (scheduling states) get no gain; an integral state is always in.  None: all
    riccati_states: tuple[int, ...] | None = None


@dataclass(frozen=True)
class TruthSettings:
    steps_per_sub: int = 10
    actuator_wn: float | None = None
    actuator_zeta: float = 0.7
    rate_limit: float = np.inf     # [rad/s]
    noise_sigma: F | None = None   # (p,)
    bias: F | None = None
    quantum: F | None = None
    seed: int = 0
    actuator_delay: float = 0.0    # [s]


@dataclass
class SimRecord:
    time: F                        # (K,) control instants
    state: F                       # (K, n) truth at kT
    estimate: F                    # (K, n)
    reference: F                   # (K, n) trim state of the command
    control: F                     # (K, m) commanded
    gain: F                        # (K, m, n [+ 1 with integral action])
    fine_time: F                   # (K N + 1,)
    fine_state: F                  # (K N + 1, n)
    deflection: F                  # (K N + 1, m) actual actuator position
    at_limit: F                    # (K N + 1, m) bool: position or rate limit active
    newton_fallbacks: int = 0
    notes: list[str] = field(default_factory=list)
    integral: F | None = None      # (K,) integral state xi [tracked unit s]


def _f64(x: F) -> F:
    """x as a C-contiguous float array, without a copy when it already is one."""
    if isinstance(x, np.ndarray) and x.dtype == np.float64 and x.flags.c_contiguous:
        return x
    return np.ascontiguousarray(x, dtype=float)


_RIC_CACHE: dict[tuple[tuple[int, ...] | None, int, int], tuple[NDArray[np.int64], bool]] = {}


def _riccati_index(s: ControllerSettings, n: int) -> tuple[NDArray[np.int64], bool]:
    """The states of the Riccati model (``s.riccati_states`` plus the integral states
    ``s.q.shape[0]..n``) and whether they are all ``n`` states in order (cached: the
    controller asks every period)."""
    key = (None if s.riccati_states is None else tuple(s.riccati_states), s.q.shape[0], n)
    hit = _RIC_CACHE.get(key)
    if hit is None:
        nq = s.q.shape[0]
        ric = np.arange(n) if s.riccati_states is None else np.concatenate(
            [np.asarray(s.riccati_states, dtype=np.int64), np.arange(nq, n)])   # + integral
        ric = ric.astype(np.int64)
        ric.flags.writeable = False
        hit = (ric, bool(len(ric) == n and np.array_equal(ric, np.arange(n))))
        _RIC_CACHE[key] = hit
    return hit


def sdrefos_step(a: F, b: F, s: ControllerSettings, k_prev: F | None, q: F, r: F
                 ) -> tuple[F, F, F, F, bool, F, F, F]:
    """One controller update: ZOH at both rates, Riccati, gain, FOS matrices.

    Returns K, P, Ly, Lu, whether the warm Newton path was used, the slow-rate (G, H) and
    Lk (FOS gain on the known states, :func:`~launcher_cli.physics.sdre.fos_gains_partial`).
    FOS rebuilds the first ``s.n_est`` of the ``s.c.shape[1]`` states (further states:
    integral action); the Riccati equation is that of ``s.riccati_states`` (K, full size,
    is zero on the others; P is of those states).
    The warm path runs compiled (:func:`launcher_cli.physics.sdre_kernel.fast_step`)."""
    n = a.shape[0]
    ric, every = _riccati_index(s, n)
    n_est = s.c.shape[1] if s.n_est is None else s.n_est
    qr = q if every else q[np.ix_(ric, ric)]
    if k_prev is not None:
        k, p, ly, lu, status, res, gg, hh, lk = fast_step(
            _f64(a), _f64(b), _f64(s.c), s.period / s.n_sub, s.n_sub, _f64(qr), _f64(r),
            _f64(k_prev if every else k_prev[:, ric]), n_est, ric, RANK_TOL)
        if status == 2:
            fos_gains_partial(zoh_fast_slow(a, b, s.c, s.period / s.n_sub, s.n_sub), n_est)
            raise SdreFailure("the stacked output samples C0 cannot rebuild the state "
                              f"(rank tolerance {RANK_TOL:g})")      # pragma: no cover
        if status == 0 and math.isfinite(res) and res <= s.residual_tol:
            return k, p, ly, lu, True, gg, hh, lk
    # cold start, or the warm Newton did not settle: the direct solution, Newton-polished
    fm = zoh_fast_slow(a, b, s.c, s.period / s.n_sub, s.n_sub)
    gr, hr = fm.G[np.ix_(ric, ric)], fm.H[ric]
    p = dare(gr, hr, qr, r)
    kr = gain(gr, hr, r, p)
    p2, k2, ok2 = dare_newton(gr, hr, qr, r, kr, max_iter=4)
    if ok2:
        p, kr = p2, k2
    ly, lu, lk = fos_gains_partial(fm, n_est)
    res = float(riccati_residual(gr, hr, qr, r, p, kr))
    if not np.isfinite(res) or res > s.residual_tol:
        raise SdreFailure(f"Riccati residual {res:.2e} exceeds {s.residual_tol:g}")
    if np.any(np.abs(np.linalg.eigvals(gr - hr @ kr)) >= 1.0):
        bad = uncontrollable_unstable(gr, hr)
        raise SdreFailure("(G, H) is not stabilisable" + (f": uncontrollable eigenvalues "
                          f"{np.round(bad, 6).tolist()}" if bad else ""))
    k = np.zeros((b.shape[1], n))
    k[:, ric] = kr
    return k, p, ly, lu, False, fm.G, fm.H, lk


class SdreFosController:
    """The per-period update with memory: the Newton iteration starts from a linear
    extrapolation of the last two gains (second order in the state change), falling back
    to the last gain and then to a direct solve."""

    def __init__(self, settings: ControllerSettings):
        self.s = settings
        self.k1: F | None = None
        self.k2: F | None = None
        self.fallbacks = 0
        self.G: F | None = None
        self.H: F | None = None
        self.lk: F | None = None       # FOS gain on the known states (last update)

    def update(self, a: F, b: F, q: F, r: F) -> tuple[F, F, F]:
        """K, Ly, Lu of the model (a, b) (``self.lk``: the gain on the known states)."""
        guess = self.k1 if self.k2 is None or self.k1 is None else 2.0 * self.k1 - self.k2
        k, _, ly, lu, warm, self.G, self.H, self.lk = sdrefos_step(a, b, self.s, guess, q,
                                                                   r)
        if not warm and self.k1 is not None:
            self.fallbacks += 1
        self.k2, self.k1 = self.k1, k
        return k, ly, lu


def augment_integral(a: F, b: F, q: F, track: int, weight: float) -> tuple[F, F, F]:
    """The model with the integral of the tracked state appended: ``xi' = x_track`` (in
    deviation from the trim point), ``Q`` with ``weight`` on xi."""
    n, m = b.shape
    aa = np.zeros((n + 1, n + 1))
    aa[:n, :n] = a
    aa[n, track] = 1.0
    bb = np.vstack([b, np.zeros((1, m))])
    qq = np.zeros((n + 1, n + 1))
    qq[:n, :n] = q
    qq[n, n] = weight
    return aa, bb, qq


def simulate_sdre_fos(truth: Plant, nominal: Plant, x0: F, t_end: float,
                      alpha_cmd: Callable[[float], float], ctl: ControllerSettings,
                      tr: TruthSettings, alpha_index: int | None = 0,
                      u0: F | None = None) -> SimRecord:
    """Simulate ``t_end`` seconds; raises SdreFailure naming the time and the state.

    ``x0`` is the truth plant's state.  A controller model with more states than the truth
    (an :class:`~launcher_cli.physics.plants.ActuatedPlant`) sees the truth's actuator
    positions and rates as its extra states; records are in the controller's coordinates.
    ``alpha_index``: the tracked state (``alpha_cmd`` its command); None: regulation to 0.
    """
    n = len(x0)
    m = ctl.r.shape[0]
    n_ctl = ctl.q.shape[0]
    extra = n_ctl - n
    if extra not in (0, 2 * m):
        raise ValueError(f"controller model has {n_ctl} states, truth {n}: the difference "
                         f"must be 0 or twice the number of inputs ({2 * m})")
    integral = ctl.integral_weight > 0 and alpha_index is not None
    n_steps = int(round(t_end / ctl.period))
    delta_t = ctl.period / ctl.n_sub
    dt = delta_t / tr.steps_per_sub
    rng = np.random.default_rng(tr.seed)
    has_act = tr.actuator_wn is not None
    # truth state: plant, actuator position, actuator rate
    u_init = np.zeros(m) if u0 is None else np.asarray(u0, dtype=float)
    z = np.concatenate([x0, u_init, np.zeros(m)])
    sent: list[F] = []             # commands u_0, u_1, ... (u_k acts from kT + delay)

    def applied(tau: float) -> F:
        """The command the actuator sees at time tau (the delay included)."""
        k = int(np.floor((tau - tr.actuator_delay) / ctl.period + 1e-9))
        return u_init if k < 0 else sent[min(k, len(sent) - 1)]

    def deriv(zz: F, u_cmd: F) -> F:
        x, d, w = zz[:n], zz[n:n + m], zz[n + m:]
        d_eff = np.clip(d if has_act else u_cmd, -ctl.u_max, ctl.u_max)
        out = np.empty_like(zz)
        out[:n] = truth.f(x) + truth.b(x) @ d_eff
        if has_act:
            wn = float(tr.actuator_wn)  # type: ignore[arg-type]
            out[n:n + m] = np.clip(w, -tr.rate_limit, tr.rate_limit)
            out[n + m:] = wn * wn * (u_cmd - d) - 2 * tr.actuator_zeta * wn * w
        else:
            out[n:n + m] = 0.0
            out[n + m:] = 0.0
        return out

    def view(zz: F) -> F:
        """The truth state in the controller's coordinates."""
        return zz[:n] if extra == 0 else zz[:n + 2 * m].copy()

    def sense(x: F) -> F:
        y = ctl.c @ x
        if tr.bias is not None:
            y = y + tr.bias
        if tr.noise_sigma is not None:
            y = y + tr.noise_sigma * rng.standard_normal(len(y))
        if tr.quantum is not None:
            qn = np.where(tr.quantum > 0, tr.quantum, 1.0)
            y = np.where(tr.quantum > 0, np.round(y / qn) * qn, y)
        return y

    rec_t, rec_x, rec_xh, rec_ref, rec_u, rec_k, rec_xi = [], [], [], [], [], [], []
    fine_t, fine_x, fine_d, fine_lim = [0.0], [view(z).copy()], [z[n:n + m].copy()], \
        [np.zeros(m, dtype=bool)]
    xhat = view(z).copy()
    controller = SdreFosController(ctl)
    ly = lu = None
    ybuf: list[F] = []
    jd = ctl.delay_periods
    n_est = n_ctl if ctl.n_est is None else ctl.n_est
    # integral action: the tracked state from the outputs, its offset from the known x0
    xi = 0.0
    w_int = np.zeros(ctl.c.shape[0])
    y_last: F | None = None
    tfo = ctl.track_from_outputs if integral else None
    c_off = 0.0
    if tfo is not None and alpha_index is not None:
        c_off = float(xhat[alpha_index] - tfo[0] @ (ctl.c @ xhat))
    for k in range(n_steps):
        t = k * ctl.period
        if k > 0:
            assert ly is not None and lu is not None
            # the command that acted over the last interval (the delay modelled)
            u_act = sent[k - 1 - jd] if k - 1 - jd >= 0 else u_init
            xhat_new = ly @ np.concatenate(ybuf) + lu @ u_act
            if n_est < len(xhat):      # the known states at the start of the interval
                assert controller.lk is not None
                xhat_new = xhat_new + controller.lk @ xhat[n_est:]
            xhat = xhat_new
            if integral and alpha_index is not None:
                if tfo is not None:
                    for j, yj in enumerate(ybuf):
                        if y_last is not None:
                            w_int = w_int + 0.5 * delta_t * (y_last + yj)
                        y_last = yj
                        yt = float(tfo[0] @ yj + tfo[1] @ w_int) + c_off
                        xi += delta_t * (yt - alpha_cmd(t - ctl.period + j * delta_t))
                else:
                    xi += ctl.period * (xhat[alpha_index] - alpha_cmd(t - ctl.period))
        # the state when this command starts to act: predicted over the delay
        xpred = xhat
        if jd:
            nf = len(xhat)
            if controller.G is None or controller.H is None:
                fm = zoh_fast_slow(*nominal.sdc(xhat), ctl.c, delta_t, ctl.n_sub)
                gg, hh = fm.G, fm.H
            else:
                gg, hh = controller.G, controller.H
            for i in range(jd):
                ui = sent[k - jd + i] if k - jd + i >= 0 else u_init
                xpred = gg[:nf, :nf] @ xpred + hh[:nf] @ ui
        try:
            if alpha_index is not None:
                x_ref, u_ref = nominal.trim(alpha_cmd(t + jd * ctl.period), xpred)
            else:
                x_ref, u_ref = np.zeros(n_ctl), np.zeros(m)
            a, b = nominal.sdc(xpred)
            q = ctl.q_fn(xpred) if ctl.q_fn is not None else ctl.q
            r = ctl.r_fn(xpred) if ctl.r_fn is not None else ctl.r
            if integral and alpha_index is not None:
                a, b, q = augment_integral(a, b, q, alpha_index, ctl.integral_weight)
            gk, ly, lu = controller.update(a, b, q, r)
        except (SdreFailure, np.linalg.LinAlgError, ArithmeticError) as exc:
            raise SdreFailure(f"at t = {t:.4f} s, x_hat = {np.round(xhat, 6).tolist()}: "
                              f"{exc}") from None
        err = xpred - x_ref
        if integral:
            err = np.append(err, xi)
        u = np.clip(u_ref - gk @ err, -ctl.u_max, ctl.u_max)
        if ctl.actuator is not None and np.isfinite(ctl.rate_limit):
            u = _rate_feasible(u, xpred[n_ctl - 2 * m:], ctl, m)
        sent.append(u)
        rec_t.append(t)
        rec_x.append(view(z).copy())
        rec_xh.append(xhat.copy())
        rec_ref.append(x_ref)
        rec_u.append(u)
        rec_k.append(gk)
        rec_xi.append(xi)
        ybuf = []
        for j in range(ctl.n_sub):
            ybuf.append(sense(view(z)))
            t_sub = t + j * delta_t
            for i_s in range(tr.steps_per_sub):
                ua = applied(t_sub + (i_s + 0.5) * dt)
                if not has_act:
                    z[n:n + m] = ua
                k1 = deriv(z, ua)
                k2 = deriv(z + 0.5 * dt * k1, ua)
                k3 = deriv(z + 0.5 * dt * k2, ua)
                k4 = deriv(z + dt * k3, ua)
                z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(z)):
                raise SdreFailure(f"at t = {t + (j + 1) * delta_t:.4f} s the "
                                  f"truth state diverged (x = {np.round(z[:n], 4).tolist()})")
            fine_t.append(t + (j + 1) * delta_t)
            fine_x.append(view(z).copy())
            d = z[n:n + m]
            fine_d.append(np.clip(d, -ctl.u_max, ctl.u_max))
            lim = np.abs(d) >= ctl.u_max * (1 - 1e-9)
            if has_act:
                lim |= np.abs(z[n + m:]) >= tr.rate_limit
            fine_lim.append(lim)
    return SimRecord(np.array(rec_t), np.array(rec_x), np.array(rec_xh), np.array(rec_ref),
                     np.array(rec_u), np.array(rec_k), np.array(fine_t), np.array(fine_x),
                     np.array(fine_d), np.array(fine_lim), controller.fallbacks,
                     integral=np.array(rec_xi))


def _rate_feasible(u: F, act: F, ctl: ControllerSettings, m: int, n_pts: int = 16) -> F:
    """The command nearest ``u`` whose linear actuator response over the next period keeps
    the rate within the limit (from the modelled actuator state ``act`` = positions, rates),
    so the truth's actuator stays linear and the controller's model exact."""
    assert ctl.actuator is not None
    wn, zeta = ctl.actuator
    a = np.array([[0.0, 1.0], [-wn * wn, -2 * zeta * wn]])
    out = u.copy()
    lim = ctl.rate_limit * (1 - 1e-6)
    for j in range(m):
        lo, hi = -np.inf, np.inf
        for i in range(1, n_pts + 1):
            tau = ctl.period * i / n_pts
            aug = np.zeros((3, 3))
            aug[:2, :2], aug[:2, 2] = a * tau, np.array([0.0, wn * wn]) * tau
            e = expm_small(aug)
            w_free = e[1, :2] @ np.array([act[j], act[m + j]])
            gam = e[1, 2]
            if abs(gam) > 1e-12:
                b1, b2 = (-lim - w_free) / gam, (lim - w_free) / gam
                lo, hi = max(lo, min(b1, b2)), min(hi, max(b1, b2))
        if lo <= hi:
            out[j] = float(np.clip(u[j], lo, hi))
        else:
            out[j] = float(0.5 * (lo + hi))
    return np.clip(out, -ctl.u_max, ctl.u_max)
