"""Crossing search of one loop: the frequency grid, bracketing (hidden root pairs included),
Illinois refinement, the mode-band peaks and the disk-margin peak; see
:mod:`launcher_cli.physics.margins` (Method, *Crossings*)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import minimize_scalar

from launcher_cli.physics.margins.common import LOW_SPAN, T_ADAPT, MarginsError


def continuous_features(lam: np.ndarray) -> np.ndarray:
    """Nonzero pole magnitudes [rad/s] that set the default frequency range."""
    mag = np.abs(lam)
    big = mag.max() if mag.size else 1.0
    return mag[mag > 1e-9 * max(1.0, big)]


def default_range(lam_c: np.ndarray) -> tuple[float, float]:
    f = continuous_features(lam_c)
    if f.size == 0:
        return 1e-3, 1e3
    return float(f.min()) / LOW_SPAN, float(f.max()) * 10.0


def adapted_points(points_c: np.ndarray, lo: float, hi: float, t: np.ndarray) -> np.ndarray:
    """Points ``omega_d + t sigma`` around the lightly damped complex roots ``points_c``."""
    out = []
    for p in points_c:
        wd, sig = abs(p.imag), abs(p.real)
        if wd <= 0 or sig > 0.5 * wd:
            continue
        sig = max(sig, 1e-12 * wd)
        out.append(wd + t * sig)
    if not out:
        return np.zeros(0)
    x = np.concatenate(out)
    return x[(x > lo) & (x < hi)]


def search_grid(lo: float, hi: float, roots_c: np.ndarray, per_decade: int = 100) -> np.ndarray:
    nb = max(32, int(math.ceil(per_decade * math.log10(hi / lo))) + 1)
    base = np.geomspace(lo, hi, nb)
    return np.unique(np.concatenate([base, adapted_points(roots_c, lo, hi, T_ADAPT)]))


def illinois(f: Callable[[np.ndarray], np.ndarray], a: np.ndarray, b: np.ndarray,
              fa: np.ndarray, fb: np.ndarray, iters: int = 200) -> np.ndarray:
    """Vectorised Illinois regula falsi on brackets ``[a, b]`` with ``fa fb <= 0``."""
    a, b, fa, fb = (np.array(x, dtype=float) for x in (a, b, fa, fb))
    side = np.zeros(a.shape, int)
    done = (fa == 0) | (fb == 0)
    x = np.where(fa == 0, a, b)
    for _ in range(iters):
        act = ~done & (np.abs(b - a) > 4e-16 * np.maximum(np.abs(a), np.abs(b)))
        if not act.any():
            break
        xi = np.where(act, (a * fb - b * fa) / np.where(act, fb - fa, 1.0), x)
        bad = act & ~((xi > np.minimum(a, b)) & (xi < np.maximum(a, b)))
        xi = np.where(bad, 0.5 * (a + b), xi)
        fx = np.zeros_like(xi)
        fx[act] = f(xi[act])
        x = np.where(act, xi, x)
        zero = act & (fx == 0)
        done |= zero
        left = act & ~zero & (np.sign(fx) == np.sign(fa))
        right = act & ~zero & ~left
        # left: the root lies in [x, b]
        a = np.where(left, xi, a)
        fa = np.where(left, fx, fa)
        fb = np.where(left & (side == 1), 0.5 * fb, fb)
        b = np.where(right, xi, b)
        fb = np.where(right, fx, fb)
        fa = np.where(right & (side == -1), 0.5 * fa, fa)
        side = np.where(left, 1, np.where(right, -1, side))
    return np.where(done, x, 0.5 * (a + b))


def pm_deg(phase_deg: np.ndarray) -> np.ndarray:
    """Phase margin 180 + arg L wrapped to (-180, 180] [deg]."""
    return 180.0 - np.mod(-np.asarray(phase_deg, dtype=float), 360.0)


def phase_360(lv: np.ndarray) -> np.ndarray:
    """arg L in (-360, 0] [deg]."""
    ph = np.degrees(np.angle(lv))
    return np.where(ph > 0, ph - 360.0, ph)


def delay_margins(pm_deg: np.ndarray, w: np.ndarray) -> np.ndarray:
    pm = np.radians(pm_deg)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(pm < 0, pm + 2 * np.pi, pm) / w


def padded_crossings(wg: np.ndarray, lg: np.ndarray, ng: np.ndarray, wp: np.ndarray,
                     lp: np.ndarray, npc: np.ndarray) -> dict[str, np.ndarray]:
    """The batched engines' crossing arrays (n_loops, max_crossings), NaN-padded, cut to the
    widest loop and sorted by frequency, with what the classification reads: ``wc`` [rad/s],
    ``gain_lv`` (complex L), ``gain_phase_deg``, ``pm`` [deg], ``dm`` [s], ``gain_gain_db``
    of the gain crossings; ``w180`` [rad/s], ``phase_lv``, ``phase_gain_db`` of the phase
    crossings."""
    width = max(int(ng.max(initial=0)), int(npc.max(initial=0)), 1)
    wg, lg, wp, lp = wg[:, :width], lg[:, :width], wp[:, :width], lp[:, :width]
    og = np.argsort(np.where(np.isfinite(wg), wg, np.inf), axis=1)
    op = np.argsort(np.where(np.isfinite(wp), wp, np.inf), axis=1)
    wg, lg = np.take_along_axis(wg, og, 1), np.take_along_axis(lg, og, 1)
    wp, lp = np.take_along_axis(wp, op, 1), np.take_along_axis(lp, op, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ph_g = phase_360(lg)
        pm = pm_deg(ph_g)
        return {"wc": wg, "gain_lv": lg, "gain_phase_deg": ph_g, "pm": pm,
                "dm": delay_margins(pm, wg), "gain_gain_db": 20 * np.log10(np.abs(lg)),
                "w180": wp, "phase_lv": lp, "phase_gain_db": 20 * np.log10(np.abs(lp))}


def hidden_pairs(f: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, fv: np.ndarray,
                  near: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Brackets of root pairs hidden between grid points.

    At every interior local minimum of ``|f|`` with no sign change around it (and ``near``
    true), a vectorised golden-section search for the minimum of ``sign(f) f`` over the two
    neighbouring intervals; where it dips through zero, the two brackets either side.
    """
    empty = np.zeros(0)
    if grid.size < 3:
        return empty, empty, empty, empty
    fm, f0, fp_ = fv[:-2], fv[1:-1], fv[2:]
    sg = np.sign(f0)
    with np.errstate(invalid="ignore"):
        cand = ((np.sign(fm) == sg) & (np.sign(fp_) == sg) & (sg != 0)
                & (sg * f0 <= sg * fm) & (sg * f0 <= sg * fp_) & near[1:-1]
                & np.isfinite(fm) & np.isfinite(fp_))
    k = np.nonzero(cand)[0] + 1
    if k.size == 0:
        return empty, empty, empty, empty
    sk = np.sign(fv[k])
    lo, hi = grid[k - 1].copy(), grid[k + 1].copy()
    r = 0.5 * (math.sqrt(5.0) - 1.0)
    x1, x2 = hi - r * (hi - lo), lo + r * (hi - lo)
    g1, g2 = sk * f(x1), sk * f(x2)
    for _ in range(60):
        left = g1 < g2                      # minimum in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        xn = np.where(left, hi - r * (hi - lo), lo + r * (hi - lo))
        gn = sk * f(xn)
        x1, x2, g1, g2 = (np.where(left, xn, x2), np.where(left, x1, xn),
                          np.where(left, gn, g2), np.where(left, g1, gn))
        if np.all((np.minimum(g1, g2) < 0) | (hi - lo < 1e-13 * hi)):
            break
    xm = np.where(g1 < g2, x1, x2)
    gm = np.minimum(g1, g2)
    dip = gm < 0
    xm, k, sk = xm[dip], k[dip], sk[dip]
    fx = sk * gm[dip]
    return (np.concatenate([grid[k - 1], xm]), np.concatenate([xm, grid[k + 1]]),
            np.concatenate([fv[k - 1], fx]), np.concatenate([fx, fv[k + 1]]))


def find_crossings(ev: Callable[[np.ndarray], np.ndarray], grid: np.ndarray,
                    l0: complex | None, l_end: tuple[float, complex] | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gain and phase crossings of ``ev`` (L at real frequencies) on ``grid``, refined.

    Returns (w_gain, L_gain, w_phase, L_phase); ``l0`` is L(0) (phase crossing at 0 if real
    negative), ``l_end`` an end point (omega, L) included likewise (the discrete Nyquist
    frequency).
    """
    lv = ev(grid)
    with np.errstate(divide="ignore", invalid="ignore"):
        fg = np.log(np.abs(lv))
        fp = lv.imag / np.abs(lv)

    def f_gain(w: np.ndarray) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return np.log(np.abs(ev(w)))

    def f_phase(w: np.ndarray) -> np.ndarray:
        v = ev(w)
        return v.imag / np.abs(v)

    ok = np.isfinite(fg[:-1]) & np.isfinite(fg[1:])
    i = np.nonzero(ok & (np.sign(fg[:-1]) * np.sign(fg[1:]) <= 0) & (fg[:-1] != fg[1:]))[0]
    i = i[fg[i] != 0] if i.size else i
    # exact grid zeros of fg counted once (kept by the bracket to their right)
    ga, gb, gfa, gfb = hidden_pairs(f_gain, grid, fg, np.abs(fg) < 3.0)
    ga, gb = np.concatenate([grid[i], ga]), np.concatenate([grid[i + 1], gb])
    gfa, gfb = np.concatenate([fg[i], gfa]), np.concatenate([fg[i + 1], gfb])
    wg = illinois(f_gain, ga, gb, gfa, gfb) if ga.size else np.zeros(0)
    okp = ok & np.isfinite(fp[:-1]) & np.isfinite(fp[1:])
    j = np.nonzero(okp & (np.sign(fp[:-1]) * np.sign(fp[1:]) <= 0) & (fp[:-1] != fp[1:])
                   & (lv.real[:-1] + lv.real[1:] < 0))[0]
    j = j[fp[j] != 0] if j.size else j
    pa, pb, pfa, pfb = hidden_pairs(f_phase, grid, fp, lv.real < 0)
    pa, pb = np.concatenate([grid[j], pa]), np.concatenate([grid[j + 1], pb])
    pfa, pfb = np.concatenate([fp[j], pfa]), np.concatenate([fp[j + 1], pfb])
    wp = illinois(f_phase, pa, pb, pfa, pfb) if pa.size else np.zeros(0)
    lg = ev(wg) if wg.size else np.zeros(0, complex)
    lp = ev(wp) if wp.size else np.zeros(0, complex)
    keep = (lp.real < 0) & (np.abs(lp.imag) <= 1e-7 * np.abs(lp)) & np.isfinite(lp)
    # a sign change of Im L / |L| that ends on the positive real axis is not a phase
    # crossing; one that ends off the axis (L finite and nonzero) is a crossing lost
    off = np.isfinite(lp) & (np.abs(lp) > 1e-9) & (np.abs(lp) < 1e9) & (
        np.abs(lp.imag) > 1e-7 * np.abs(lp))
    if off.any():
        k = int(np.argmax(off))
        raise MarginsError(f"phase crossing lost in refinement near {wp[k]:.6g} rad/s "
                           f"(arg L = {np.degrees(np.angle(lp[k])):.4g} deg there)")
    wp, lp = wp[keep], lp[keep]
    keep_g = np.isfinite(lg) & (np.abs(np.abs(lg) - 1.0) < 1e-7)
    # a bracket of log|L| is continuous unless a pole or zero lies on the axis inside it
    # (|L| infinite or 0 there); any other refinement that does not end on |L| = 1 is a
    # crossing lost, an error rather than a silent drop
    singular = ~np.isfinite(lg) | (np.abs(lg) < 1e-9) | (np.abs(lg) > 1e9)
    lost = ~keep_g & ~singular
    if lost.any():
        k = int(np.argmax(lost))
        raise MarginsError(f"gain crossing lost in refinement near {wg[k]:.6g} rad/s "
                           f"(|L| = {abs(lg[k]):.6g} there, not 1)")
    wg, lg = wg[keep_g], lg[keep_g]
    if l0 is not None and np.isfinite(l0) and l0.real < 0:
        wp, lp = np.concatenate([[0.0], wp]), np.concatenate([[l0], lp])
    if l_end is not None and np.isfinite(l_end[1]) and l_end[1].real < 0:
        wp, lp = np.concatenate([wp, [l_end[0]]]), np.concatenate([lp, [l_end[1]]])
    return wg, lg, wp, lp


def band_peaks(ev: Callable[[np.ndarray], np.ndarray], modes: dict[str, float], band: float,
                roots_c: np.ndarray, w_max: float) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, wm in modes.items():
        lo, hi = wm / (1 + band), min(wm * (1 + band), w_max)
        if not hi > lo:
            out[name] = math.nan
            continue
        g = np.unique(np.concatenate([np.geomspace(lo, hi, 401),
                                      adapted_points(roots_c, lo, hi, T_ADAPT)]))
        with np.errstate(divide="ignore"):
            mag = np.log(np.abs(ev(g)))
        k = int(np.argmax(mag))
        best = float(mag[k])
        a, b = g[max(k - 1, 0)], g[min(k + 1, g.size - 1)]
        if b > a:
            res = minimize_scalar(lambda x: -float(np.log(np.abs(ev(np.array([x]))[0]))),
                                  bounds=(a, b), method="bounded",
                                  options={"xatol": 1e-12 * b, "maxiter": 200})
            best = max(best, -float(res.fun))
        out[name] = 20.0 / math.log(10.0) * best
    return out


def disk_peak(ev: Callable[[np.ndarray], np.ndarray], grid: np.ndarray, l_inf: complex,
          ) -> tuple[float, float]:
    """max over the grid (refined) of |(1 - L) / (2 (1 + L))| and its frequency."""

    def g(w: np.ndarray) -> np.ndarray:
        v = ev(w)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.abs((1 - v) / (2 * (1 + v)))
        return np.where(np.isfinite(r), r, np.where(np.isinf(v), 0.5, np.inf))

    vals = g(grid)
    k = int(np.argmax(vals))
    best, w_best = float(vals[k]), float(grid[k])
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    if b > a and np.isfinite(best):
        res = minimize_scalar(lambda x: -float(g(np.array([x]))[0]), bounds=(a, b),
                              method="bounded", options={"xatol": 1e-12 * b, "maxiter": 200})
        if -res.fun > best:
            best, w_best = -float(res.fun), float(res.x)
    tail = abs((1 - l_inf) / (2 * (1 + l_inf)))
    if tail > best:
        best, w_best = tail, math.inf
    return best, w_best
