"""Closed-loop simulation of the SDRE-FOS autopilot on a truth plant.

Timing: the control ``u_k`` is computed at ``t_k = kT`` and held over ``[kT, (k+1)T)``;
outputs are sampled at ``kT + j Delta`` (j = 0..N-1); at ``(k+1)T`` the FOS estimate
``x_hat = Ly y + Lu u_k`` uses those N samples and the matrices of step k.  The initial state
is known (the paper's assumption).  Tracking: regulation about the trim point of the
commanded angle of attack, ``u = u_trim - K (x_hat - x_trim)``, the command saturated to the
actuator limits.  The truth plant (its own, possibly scaled, parameters, plus the actuator:
second order with rate and position limits) is integrated by RK4 with a fixed number of
steps per Delta; sensors add bias, Gaussian noise (seeded) and quantisation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from launcher_cli.physics.plants import Plant
from launcher_cli.physics.sdre import (
    SdreFailure,
    dare,
    dare_newton,
    fos_gains,
    gain,
    riccati_residual,
    uncontrollable_unstable,
    zoh_fast_slow,
)
from launcher_cli.physics.sdre_kernel import fast_step

__all__ = ["ControllerSettings", "TruthSettings", "SimRecord", "simulate_sdre_fos",
           "sdrefos_step", "SdreFosController"]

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


@dataclass
class SimRecord:
    time: F                        # (K,) control instants
    state: F                       # (K, n) truth at kT
    estimate: F                    # (K, n)
    reference: F                   # (K, n) trim state of the command
    control: F                     # (K, m) commanded
    gain: F                        # (K, m, n)
    fine_time: F                   # (K N + 1,)
    fine_state: F                  # (K N + 1, n)
    deflection: F                  # (K N + 1, m) actual actuator position
    at_limit: F                    # (K N + 1, m) bool: position or rate limit active
    newton_fallbacks: int = 0
    notes: list[str] = field(default_factory=list)


def sdrefos_step(a: F, b: F, s: ControllerSettings, k_prev: F | None, q: F, r: F
                 ) -> tuple[F, F, F, F, bool]:
    """One controller update: ZOH at both rates, Riccati, gain, FOS matrices.

    Returns K, P, Ly, Lu and whether the warm Newton path was used.  The warm path runs
    compiled (:func:`launcher_cli.physics.sdre_kernel.fast_step`)."""
    if k_prev is not None:
        k, p, ly, lu, status, res = fast_step(
            np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float),
            np.ascontiguousarray(s.c, dtype=float), s.period / s.n_sub, s.n_sub,
            np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(r, dtype=float),
            np.ascontiguousarray(k_prev, dtype=float))
        if status == 2:
            raise SdreFailure("C0 has no full column rank: N is below the observability index")
        if status == 0 and np.isfinite(res) and res <= s.residual_tol:
            return k, p, ly, lu, True
    # cold start, or the warm Newton did not settle: the direct solution, Newton-polished
    fm = zoh_fast_slow(a, b, s.c, s.period / s.n_sub, s.n_sub)
    p = dare(fm.G, fm.H, q, r)
    k = gain(fm.G, fm.H, r, p)
    p2, k2, ok2 = dare_newton(fm.G, fm.H, q, r, k, max_iter=4)
    if ok2:
        p, k = p2, k2
    ly, lu = fos_gains(fm)
    res = float(riccati_residual(fm.G, fm.H, q, r, p, k))
    if not np.isfinite(res) or res > s.residual_tol:
        raise SdreFailure(f"Riccati residual {res:.2e} exceeds {s.residual_tol:g}")
    if np.any(np.abs(np.linalg.eigvals(fm.G - fm.H @ k)) >= 1.0):
        bad = uncontrollable_unstable(fm.G, fm.H)
        raise SdreFailure("(G, H) is not stabilisable" + (f": uncontrollable eigenvalues "
                          f"{np.round(bad, 6).tolist()}" if bad else ""))
    return k, p, ly, lu, False


class SdreFosController:
    """The per-period update with memory: the Newton iteration starts from a linear
    extrapolation of the last two gains (second order in the state change), falling back
    to the last gain and then to a direct solve."""

    def __init__(self, settings: ControllerSettings):
        self.s = settings
        self.k1: F | None = None
        self.k2: F | None = None
        self.fallbacks = 0

    def update(self, a: F, b: F, q: F, r: F) -> tuple[F, F, F]:
        guess = self.k1 if self.k2 is None or self.k1 is None else 2.0 * self.k1 - self.k2
        k, _, ly, lu, warm = sdrefos_step(a, b, self.s, guess, q, r)
        if not warm and self.k1 is not None:
            self.fallbacks += 1
        self.k2, self.k1 = self.k1, k
        return k, ly, lu


def simulate_sdre_fos(truth: Plant, nominal: Plant, x0: F, t_end: float,
                      alpha_cmd: Callable[[float], float], ctl: ControllerSettings,
                      tr: TruthSettings, alpha_index: int | None = 0,
                      u0: F | None = None) -> SimRecord:
    """Simulate ``t_end`` seconds; raises SdreFailure naming the time and the state.

    ``x0`` is the truth plant's state.  A controller model with more states than the truth
    (an :class:`~launcher_cli.physics.plants.ActuatedPlant`) sees the truth's actuator
    positions as its extra states; records are in the controller's coordinates.
    """
    n = len(x0)
    m = ctl.r.shape[0]
    n_ctl = ctl.q.shape[0]
    extra = n_ctl - n
    if extra not in (0, m):
        raise ValueError(f"controller model has {n_ctl} states, truth {n}: the difference "
                         f"must be 0 or the number of inputs ({m})")
    n_steps = int(round(t_end / ctl.period))
    dt = ctl.period / ctl.n_sub / tr.steps_per_sub
    rng = np.random.default_rng(tr.seed)
    has_act = tr.actuator_wn is not None
    # truth state: plant, actuator position, actuator rate
    z = np.concatenate([x0, np.zeros(m) if u0 is None else u0, np.zeros(m)])

    def deriv(zz: F, u_cmd: F) -> F:
        x, d, w = zz[:n], zz[n:n + m], zz[n + m:]
        d_eff = np.clip(d, -ctl.u_max, ctl.u_max)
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
        return zz[:n] if extra == 0 else np.concatenate([zz[:n], zz[n:n + m]])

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

    rec_t, rec_x, rec_xh, rec_ref, rec_u, rec_k = [], [], [], [], [], []
    fine_t, fine_x, fine_d, fine_lim = [0.0], [view(z).copy()], [z[n:n + m].copy()], \
        [np.zeros(m, dtype=bool)]
    xhat = view(z).copy()
    controller = SdreFosController(ctl)
    ly = lu = None
    u_prev = np.zeros(m)
    ybuf: list[F] = []
    for k in range(n_steps):
        t = k * ctl.period
        if k > 0:
            assert ly is not None and lu is not None
            xhat = ly @ np.concatenate(ybuf) + lu @ u_prev
        try:
            if alpha_index is not None:
                x_ref, u_ref = nominal.trim(alpha_cmd(t), xhat)
            else:
                x_ref, u_ref = np.zeros(n_ctl), np.zeros(m)
            a, b = nominal.sdc(xhat)
            q = ctl.q_fn(xhat) if ctl.q_fn is not None else ctl.q
            r = ctl.r_fn(xhat) if ctl.r_fn is not None else ctl.r
            gk, ly, lu = controller.update(a, b, q, r)
        except (SdreFailure, np.linalg.LinAlgError) as exc:
            raise SdreFailure(f"at t = {t:.4f} s, x_hat = {np.round(xhat, 6).tolist()}: "
                              f"{exc}") from None
        u = np.clip(u_ref - gk @ (xhat - x_ref), -ctl.u_max, ctl.u_max)
        if not has_act:
            z[n:n + m] = u
        rec_t.append(t)
        rec_x.append(view(z).copy())
        rec_xh.append(xhat.copy())
        rec_ref.append(x_ref)
        rec_u.append(u)
        rec_k.append(gk)
        ybuf = []
        for j in range(ctl.n_sub):
            ybuf.append(sense(view(z)))
            for _ in range(tr.steps_per_sub):
                k1 = deriv(z, u)
                k2 = deriv(z + 0.5 * dt * k1, u)
                k3 = deriv(z + 0.5 * dt * k2, u)
                k4 = deriv(z + dt * k3, u)
                z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.all(np.isfinite(z)):
                raise SdreFailure(f"at t = {t + (j + 1) * ctl.period / ctl.n_sub:.4f} s the "
                                  f"truth state diverged (x = {np.round(z[:n], 4).tolist()})")
            fine_t.append(t + (j + 1) * ctl.period / ctl.n_sub)
            fine_x.append(view(z).copy())
            d = z[n:n + m]
            fine_d.append(np.clip(d, -ctl.u_max, ctl.u_max))
            lim = np.abs(d) >= ctl.u_max * (1 - 1e-9)
            if has_act:
                lim |= np.abs(z[n + m:]) >= tr.rate_limit
            fine_lim.append(lim)
        u_prev = u
    return SimRecord(np.array(rec_t), np.array(rec_x), np.array(rec_xh), np.array(rec_ref),
                     np.array(rec_u), np.array(rec_k), np.array(fine_t), np.array(fine_x),
                     np.array(fine_d), np.array(fine_lim), controller.fallbacks)
