"""Classification of crossings into rigid, drift and mode bands and the classified margins;
see :mod:`launcher_cli.physics.margins` (Classification)."""

from __future__ import annotations

import math

import numpy as np

from launcher_cli.physics.margins.common import DRIFT_CODE, DRIFT_FACTOR, RIGID_CODE


def classify(wg: np.ndarray, pmg: np.ndarray, dmg: np.ndarray, wp: np.ndarray,
              gdbp: np.ndarray, mode_w: np.ndarray, rigid_crossover: float | None,
              band: float) -> dict[str, np.ndarray]:
    """Sources and classified margins from NaN-padded crossing arrays (n_loops, k)."""

    def source(w: np.ndarray) -> np.ndarray:
        src = np.full(w.shape, RIGID_CODE, dtype=np.int64)
        if mode_w.size:
            with np.errstate(divide="ignore", invalid="ignore"):
                dist = np.abs(np.log(w[..., None] / mode_w))
            dist = np.where(np.isfinite(dist), dist, np.inf)
            k = np.argmin(dist, axis=-1)
            inb = np.take_along_axis(dist, k[..., None], -1)[..., 0] <= math.log1p(band)
            src = np.where(inb, k, src)
        return src

    src_g, src_p = source(wg), source(wp)
    valid_g, valid_p = np.isfinite(wg), np.isfinite(wp)
    rig = valid_g & (src_g == RIGID_CODE)
    nl = wg.shape[0]
    any_rig = rig.any(axis=1)
    if rigid_crossover is not None:
        with np.errstate(divide="ignore", invalid="ignore"):
            key = np.where(rig, np.abs(np.log(wg / rigid_crossover)), np.inf)
        ic = np.argmin(key, axis=1) if wg.shape[1] else np.zeros(nl, int)
    else:
        ic = np.argmax(np.where(rig, wg, -np.inf), axis=1) if wg.shape[1] else np.zeros(nl, int)
    rows = np.arange(nl)
    wc = np.where(any_rig, wg[rows, ic] if wg.shape[1] else np.nan, np.nan)
    pm = np.where(any_rig, pmg[rows, ic] if wg.shape[1] else np.nan, np.nan)
    with np.errstate(invalid="ignore"):
        src_g = np.where(rig & (wg < DRIFT_FACTOR * wc[:, None]), DRIFT_CODE, src_g)
    dm = np.where(valid_g, dmg, np.inf).min(axis=1) if wg.shape[1] else np.full(nl, np.inf)
    dm = np.where(np.isfinite(dm), dm, np.nan)
    body = valid_g & ((src_g == RIGID_CODE) | (src_g == DRIFT_CODE))
    dmr = np.where(body, dmg, np.inf).min(axis=1) if wg.shape[1] else np.full(nl, np.inf)
    dmr = np.where(np.isfinite(dmr), dmr, np.nan)
    rigp = valid_p & (src_p == RIGID_CODE)
    has_c = np.isfinite(wc)[:, None]
    with np.errstate(invalid="ignore"):
        below = np.where(has_c, wp < wc[:, None], True)
        above = np.where(has_c, wp > wc[:, None], True)
        aero_sel = rigp & below & (gdbp > 0)
        rig_sel = rigp & above & (gdbp < 0)
    aero = np.where(aero_sel, gdbp, np.inf).min(axis=1) if wp.shape[1] else np.full(nl, np.inf)
    rgm = np.where(rig_sel, -gdbp, np.inf).min(axis=1) if wp.shape[1] else np.full(nl, np.inf)
    return {"gain_source": np.where(valid_g, src_g, RIGID_CODE),
            "phase_source": np.where(valid_p, src_p, RIGID_CODE),
            "crossover_omega": wc, "phase_margin": pm, "delay_margin": dm,
            "rigid_delay_margin": dmr,
            "aero_gain_margin": np.where(np.isfinite(aero), aero, np.nan),
            "rigid_gain_margin": np.where(np.isfinite(rgm), rgm, np.nan)}
