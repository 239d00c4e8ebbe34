"""The crossing search shared by the batched engines (:mod:`.batch`, continuous loops, and
:mod:`.sampled`, sampled loops): the two evaluators of ``L`` and ``d log L / dw``, the
safeguarded Newton refinement and the bracket scan over a grid, compiled once for both (the
evaluator chosen by ``kind``: 0 continuous, 1 sampled; a function argument would not be
cached by numba)."""

from __future__ import annotations

import math

from numba import njit

__all__ = ["eval_continuous", "eval_sampled", "crossing_eval", "fvals", "refine",
           "scan_crossings"]


@njit(cache=True, nogil=True)
def eval_continuous(lam, res, d, tau, w):  # pragma: no cover - compiled
    """L(jw) and d log L / dw from the poles with Im >= 0 (conjugate pairs in real form)."""
    g_re, g_im = d, 0.0
    p_re, p_im = 0.0, 0.0                      # dG/ds
    w2 = w * w
    for k in range(lam.shape[0]):
        al, be = lam[k].real, lam[k].imag
        x, y = res[k].real, res[k].imag
        if be > 0.0:
            # (2x s - 2 Re(r conj(lam))) / (s^2 - 2 al s + |lam|^2) at s = jw
            n_re, n_im = -2.0 * (x * al + y * be), 2.0 * x * w
            q_re, q_im = al * al + be * be - w2, -2.0 * al * w
        elif be == 0.0:
            # x / (s - al) = x (-al - jw) / (al^2 + w^2)
            n_re, n_im = x, 0.0
            q_re, q_im = -al, w
        else:
            continue
        iq = 1.0 / (q_re * q_re + q_im * q_im)
        iq_re, iq_im = q_re * iq, -q_im * iq
        t_re = n_re * iq_re - n_im * iq_im
        t_im = n_re * iq_im + n_im * iq_re
        g_re += t_re
        g_im += t_im
        if be > 0.0:
            # d/ds: (2x - term (2s - 2 al)) / Q
            u_re = 2.0 * x - (t_re * (-2.0 * al) - t_im * (2.0 * w))
            u_im = -(t_re * (2.0 * w) + t_im * (-2.0 * al))
        else:
            # -term / (s - al)
            u_re, u_im = -t_re, -t_im
        p_re += u_re * iq_re - u_im * iq_im
        p_im += u_re * iq_im + u_im * iq_re
    g = complex(g_re, g_im)
    gp = complex(p_re, p_im)
    lv = g if tau == 0.0 else g * complex(math.cos(w * tau), -math.sin(w * tau))
    dlog = 1j * gp / g - 1j * tau
    return lv, dlog


@njit(cache=True, nogil=True)
def eval_sampled(pz, rz, d, dt, nd, w):  # pragma: no cover - compiled
    """L(e^(jwT)) and d log L / dw of ``z^-nd (d + sum r / (z - p))``."""
    z = complex(math.cos(w * dt), math.sin(w * dt))
    g = d + 0j
    gp = 0j
    for k in range(pz.shape[0]):
        # 1 / (z - p) as conj(z - p) / |z - p|^2: no complex division (its scaling
        # branches cost twice as much)
        e = z - pz[k]
        q = 1.0 / (e.real * e.real + e.imag * e.imag)
        inv = complex(e.real * q, -e.imag * q)
        t = rz[k] * inv
        g += t
        gp -= t * inv
    ph = -w * dt * nd
    lv = g * complex(math.cos(ph), math.sin(ph))
    dlog = 1j * dt * z * gp / g - 1j * dt * nd
    return lv, dlog


@njit(cache=True, nogil=True)
def crossing_eval(kind, p, r, d, s1, s2, w):  # pragma: no cover - compiled
    """``L`` and ``d log L / dw`` at ``w``: ``kind`` 0 :func:`eval_continuous` (``p, r`` the
    poles and residues, ``d`` the feedthrough (real part), ``s1`` the delay [s]), 1
    :func:`eval_sampled` (``p, r`` the z-plane poles and residues, ``s1`` the period [s],
    ``s2`` the delay in samples)."""
    if kind == 0:
        return eval_continuous(p, r, d.real, s1, w)
    return eval_sampled(p, r, d, s1, s2, w)


@njit(cache=True, nogil=True)
def fvals(lv, dlog, which):  # pragma: no cover - compiled
    """f and df/dw: which 0 -> log|L|, 1 -> Im L / |L| (sin arg L)."""
    m = abs(lv)
    if which == 0:
        return math.log(m) if m > 0 else -1e300, dlog.real
    return lv.imag / m, (lv.real / m) * dlog.imag


@njit(cache=True, nogil=True)
def refine(kind, p, r, d, s1, s2, a, b, fa, fb, which):  # pragma: no cover - compiled
    """Safeguarded Newton on a bracket [a, b] with fa fb < 0."""
    x = a - fa * (b - a) / (fb - fa)
    if not (x > a and x < b):
        x = 0.5 * (a + b)
    for _ in range(100):
        lv, dl = crossing_eval(kind, p, r, d, s1, s2, x)
        f, fd = fvals(lv, dl, which)
        if f == 0.0:
            return x
        if (f > 0) == (fa > 0):
            a, fa = x, f
        else:
            b, fb = x, f
        xn = x - f / fd if fd != 0.0 else 0.5 * (a + b)
        if not (xn > a and xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 1e-15 * abs(x) or b - a <= 4e-16 * b:
            return xn
        x = xn
    return x


@njit(cache=True, nogil=True)
def scan_crossings(kind, p, r, d, s1, s2, grid, lv, dl, wg, lg, ng, wp, lp, npc, maxc,
                   stack_a, stack_b):  # pragma: no cover - compiled
    """Gain (``|L| = 1``) and phase (``L`` real negative) crossings of one loop between the
    points of ``grid`` (``lv``, ``dl``: ``L`` and ``d log L / dw`` there): each interval
    whose ends differ in sign is refined (:func:`refine`); one whose end slopes point to a
    hidden pair of roots is halved (up to 31 levels).  Appends to ``wg, lg`` (gain) and
    ``wp, lp`` (phase) from the counts ``ng``, ``npc``; returns the new counts, whether more
    than ``maxc`` were found and whether a refined root failed its test while ``|L|`` was
    in ``(1e-9, 1e9)`` (a crossing lost in refinement)."""
    overflow = False
    lost = False
    m = grid.shape[0]
    for which in range(2):
        for i in range(m - 1):
            stack_a[0], stack_b[0] = grid[i], grid[i + 1]
            top = 1
            fa_i, da_i = fvals(lv[i], dl[i], which)
            fb_i, db_i = fvals(lv[i + 1], dl[i + 1], which)
            first = True
            while top > 0:
                top -= 1
                a, b = stack_a[top], stack_b[top]
                if first:
                    fa, da, fb, db = fa_i, da_i, fb_i, db_i
                    first = False
                else:
                    la, dla = crossing_eval(kind, p, r, d, s1, s2, a)
                    lb, dlb = crossing_eval(kind, p, r, d, s1, s2, b)
                    fa, da = fvals(la, dla, which)
                    fb, db = fvals(lb, dlb, which)
                if fb == 0.0:
                    continue
                if (fa > 0) != (fb > 0) or fa == 0.0:
                    if fa == 0.0:
                        x = a
                    else:
                        x = refine(kind, p, r, d, s1, s2, a, b, fa, fb, which)
                    lx, _ = crossing_eval(kind, p, r, d, s1, s2, x)
                    ax = abs(lx)
                    if which == 0:
                        if abs(ax - 1.0) < 1e-7:
                            if ng < maxc:
                                wg[ng] = x
                                lg[ng] = lx
                                ng += 1
                            else:
                                overflow = True
                        elif 1e-9 < ax < 1e9:
                            lost = True
                    else:
                        if lx.real < 0 and abs(lx.imag) <= 1e-7 * ax:
                            if npc < maxc:
                                wp[npc] = x
                                lp[npc] = lx
                                npc += 1
                            else:
                                overflow = True
                        elif 1e-9 < ax < 1e9 and abs(lx.imag) > 1e-7 * ax:
                            lost = True
                    continue
                sgn = 1.0 if fa > 0 else -1.0
                if sgn * da < 0 and sgn * db > 0 and top < 62 and b - a > 1e-10 * b:
                    xs = (fb - fa + da * a - db * b) / (da - db)
                    ys = fa + da * (xs - a)
                    if sgn * ys < 0:
                        mid = 0.5 * (a + b)
                        stack_a[top], stack_b[top] = mid, b
                        stack_a[top + 1], stack_b[top + 1] = a, mid
                        top += 2
    return ng, npc, overflow, lost
