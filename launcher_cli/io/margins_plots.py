"""The figures of ``lvdyn margins``, one plotting function per figure, drawn from the results
layout (``/margins``, or filter-opt's ``margins_before``/``_after``): the CLI hands them its
result through :func:`result_getter`, the report the results file through
:func:`group_getter`, so both show the same figure from the same numbers.

- :func:`margins_figure`: every judged margin over flight time, the verdict's loop (the
  sampled loop where the computer samples, rigid-body margins of the loop with its bending
  modes removed): the nominal case, the dispersion envelope (min/max over the cases), the
  continuous loop's nominal beside it and the requirement line;
- :func:`mode_peaks_figure`: each mode's peak gain over flight time with its envelope;
- :func:`bode_figure`, :func:`nichols_figure`: the nominal and dispersed loops at a slice,
  phase wrapped to one 360 degree window (:func:`wrap_phase`), the Nichols chart zoomed on
  the critical point with each requirement's exclusion band drawn around it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_margins", "wrap_phase", "group_getter", "result_getter", "judged_name",
           "margin_envelope", "margins_figure", "mode_peaks_figure", "bode_figure",
           "nichols_figure", "PHASE_WINDOW"]

#: A dataset of the margins layout by its path relative to the group (None: absent);
#: ``@name`` an attribute of the group, ``requirements@name`` one of its requirements.
Getter = Callable[[str], Any]

#: The phase window of Bode and Nichols [deg]: one turn with the critical point -180 in the
#: middle (-540, -900, ... and +180 are the same point modulo 360).
PHASE_WINDOW = (-360.0, 0.0)

_RIGID = ("aero_gain_margin", "rigid_gain_margin", "phase_margin", "rigid_delay_margin",
          "delay_margin")
_PANELS = [("aero_gain_margin", "aero gain margin [dB]"),
           ("rigid_gain_margin", "rigid gain margin [dB]"),
           ("phase_margin", "phase margin [deg]"),
           ("delay", "delay margin [s]")]



def _envelope(vals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row, the smallest and largest finite value (NaN where a row has none), without
    numpy's all-NaN warning."""
    finite = np.isfinite(vals)
    lo = np.where(finite, vals, np.inf).min(axis=1)
    hi = np.where(finite, vals, -np.inf).max(axis=1)
    none = ~finite.any(axis=1)
    lo[none] = np.nan
    hi[none] = np.nan
    return lo, hi

def group_getter(g: Any) -> Getter:
    """A :data:`Getter` on an open HDF5 group of the margins layout."""
    def get(name: str) -> Any:
        if "@" in name:
            where, attr = name.split("@", 1)
            obj = g[where] if where else g
            if where and where not in g:
                return None
            v = obj.attrs.get(attr)
            return v.decode() if isinstance(v, bytes) else v
        if name not in g or not hasattr(g[name], "shape"):
            return None
        v = g[name][()]
        if isinstance(v, np.ndarray) and v.dtype.kind in "OS":
            return [x.decode() if isinstance(x, bytes) else str(x) for x in v.ravel()]
        return v
    return get


def result_getter(res: Any, group: str = "/margins") -> Getter:
    """A :data:`Getter` on a :class:`~launcher_cli.analyses.stability.MarginsResult`: the
    datasets :func:`~launcher_cli.analyses.stability.write_margins` writes for it."""
    from launcher_cli.analyses.common import AnalysisResult
    from launcher_cli.analyses.stability import write_margins

    ar = AnalysisResult("margins")
    write_margins(res, ar, group)

    def get(name: str) -> Any:
        if "@" in name:
            where, attr = name.split("@", 1)
            return ar.attributes.get(f"{group}/{where}".rstrip("/"), {}).get(attr)
        ds = ar.datasets.get(f"{group}/{name}")
        if ds is None:
            return None
        return list(ds.data) if isinstance(ds.data, list) else np.asarray(ds.data)
    return get


def wrap_phase(phase_deg: Any, window: tuple[float, float] = PHASE_WINDOW) -> np.ndarray:
    """Phase [deg] wrapped into ``[window[0], window[0] + 360)``, congruent to the input
    modulo 360 degree (``window[1] - window[0]`` must be 360)."""
    lo = window[0]
    return lo + np.mod(np.asarray(phase_deg, dtype=float) - lo, 360.0)


def _broken(x: np.ndarray) -> np.ndarray:
    """``x`` with NaN where the wrapped phase jumps a turn (no line across the chart)."""
    y = np.array(x, dtype=float)
    jump = np.abs(np.diff(y)) > 180.0
    y[1:][jump] = np.nan
    return y


def _requirements(get: Getter) -> dict[str, float]:
    names, limits = get("requirements/name"), get("requirements/limit")
    if names is None or limits is None:
        return {}
    return dict(zip(names, np.atleast_1d(np.asarray(limits, dtype=float)).tolist(),
                    strict=True))


def judged_name(get: Getter, name: str) -> tuple[str | None, str | None]:
    """The datasets a margin requirement judges: (the verdict's, the continuous loop's).
    The verdict is the sampled loop's where it exists; a rigid-body margin is that of the
    loop with its bending modes removed (``rigid_body``) where that loop exists."""
    def first(cands: list[str]) -> str | None:
        return next((c for c in cands if get(c) is not None), None)
    rb = name in _RIGID
    cont = first(([f"rigid_body/{name}"] if rb else []) + [name])
    samp = first(([f"discrete/rigid_body/{name}"] if rb else []) + [f"discrete/{name}"])
    return (samp or cont), cont


def margin_envelope(get: Getter, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The verdict's values of margin ``name`` (n_t, n_c) and their envelope over the cases:
    (values, min over cases, max over cases; NaN where no case has the margin)."""
    ds, _ = judged_name(get, name)
    if ds is None:
        raise KeyError(name)
    v = np.asarray(get(ds), dtype=float)
    with np.errstate(all="ignore"):
        finite = np.isfinite(v).any(axis=1)
        lo = np.where(finite, np.nanmin(np.where(np.isfinite(v), v, np.inf), axis=1), np.nan)
        hi = np.where(finite, np.nanmax(np.where(np.isfinite(v), v, -np.inf), axis=1), np.nan)
    return v, lo, hi


def margins_figure(get: Getter, title: str = "Pitch-loop stability margins versus flight "
                   "time") -> Any:
    """Every rigid-body margin and the delay margin over flight time (a figure)."""
    t = np.asarray(get("time"), dtype=float)
    req = _requirements(get)
    delay = next((n for n in req if n.endswith("delay_margin")), "rigid_delay_margin")
    sampled = get("discrete/stable") is not None
    fig, axes = new_figure(2, 2, 11.0, 7.0, sharex=True, squeeze=False)
    for ax, (name, lab) in zip(axes.ravel(), _PANELS, strict=True):
        if name == "delay":
            name = delay
            lab = ("rigid-body " if delay.startswith("rigid") else "") + lab
        try:
            v, lo, hi = margin_envelope(get, name)
        except KeyError:
            continue
        loop = "sampled" if sampled else "continuous"
        if v.shape[1] > 1:
            ax.fill_between(t, lo, hi, color="tab:blue", alpha=0.2,
                            label=f"{loop}: dispersion envelope ({v.shape[1]} cases)")
        ax.plot(t, v[:, 0], "o-", color="tab:blue", ms=3, label=f"{loop}: nominal")
        _, cont = judged_name(get, name)
        if sampled and cont is not None:
            ax.plot(t, np.asarray(get(cont), dtype=float)[:, 0], "s--", color="tab:orange",
                    ms=3, lw=1.0, label="continuous: nominal")
        if name in req:
            ax.axhline(req[name], color="tab:red", lw=1.2, ls=":", label="requirement")
            miss = ~np.isfinite(v).all(axis=1)
            if miss.any() and not (name == "aero_gain_margin" and not np.isfinite(v).any()):
                ax.plot(t[miss], np.full(miss.sum(), req[name]), "x", color="tab:red", ms=8,
                        mew=2, label="not found in some case")
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes[1]:
        ax.set_xlabel("flight time [s]")
    fig.suptitle(title + (" (verdict: sampled loop; rigid-body margins of the loop with its "
                          "bending modes removed)" if sampled else ""), fontsize=10)
    return fig


def mode_peaks_figure(get: Getter) -> Any:
    """Each mode's peak open-loop gain over flight time with its envelope (a figure)."""
    t = np.asarray(get("time"), dtype=float)
    req = _requirements(get)
    modes = get("mode_names") or []
    ds = "discrete/mode_peak_gain" if get("discrete/mode_peak_gain") is not None \
        else "mode_peak_gain"
    peaks = np.asarray(get(ds), dtype=float)
    fig, ax = new_figure(1, 1, 9.0, 4.5)
    for j, m in enumerate(modes):
        vals = peaks[:, :, j]
        line = ax.plot(t, vals[:, 0], "o-", ms=3, label=m)[0]
        if vals.shape[1] > 1 and np.isfinite(vals).any():
            lo, hi = _envelope(vals)
            ax.fill_between(t, lo, hi, color=line.get_color(), alpha=0.15)
    lim = next((v for n, v in req.items() if n.startswith("mode:")), None)
    if lim is not None:
        ax.axhline(lim, color="tab:red", ls=":", label="gain-stabilised limit")
    ax.axhline(0.0, color="0.5", lw=0.8, label="above 0 dB: phase-stabilised, judged by "
               "its phase margin")
    ax.set_xlabel("flight time [s]")
    ax.set_ylabel("peak |L| near the mode [dB]")
    ax.set_title("Mode peak gains" + (" (sampled loop)" if ds.startswith("discrete") else ""))
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return fig


def _responses(get: Getter, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """omega, gain [dB] and unwrapped phase [deg] of the nominal (row 0) and every case."""
    f = f"frequency_response/{k}"
    w = np.asarray(get(f"{f}/omega"), dtype=float)
    g = get(f"{f}/cases_gain_db")
    if g is None:
        return (w, np.asarray(get(f"{f}/gain_db"), dtype=float)[None],
                np.asarray(get(f"{f}/phase_deg"), dtype=float)[None])
    return w, np.asarray(g, dtype=float), np.asarray(get(f"{f}/cases_phase_deg"), dtype=float)


def _sampled_response(get: Getter, k: int) -> tuple[np.ndarray, np.ndarray] | None:
    """Gain [dB] and unwrapped phase [deg] of the nominal sampled loop at slice ``k`` (NaN
    above the Nyquist frequency), or None where the flight computer does not sample."""
    g = get(f"frequency_response/{k}/sampled_gain_db")
    if g is None:
        return None
    return (np.asarray(g, dtype=float),
            np.asarray(get(f"frequency_response/{k}/sampled_phase_deg"), dtype=float))


_SAMPLED = dict(color="tab:orange", lw=1.4, ls="--", zorder=4,
                label="nominal, sampled loop (the verdict's)")


def bode_figure(get: Getter, k: int) -> Any:
    """Bode of the nominal and dispersed continuous loops at slice ``k``, and of the nominal
    sampled loop (the flight computer's, up to its Nyquist frequency), phase wrapped."""
    t = np.asarray(get("time"), dtype=float)
    w, gain, phase = _responses(get, k)
    sampled = _sampled_response(get, k)
    fig, (ag, ap) = new_figure(2, 1, 9.0, 7.0, sharex=True)
    for c in range(gain.shape[0])[::-1]:
        kw: dict[str, Any] = (dict(color="tab:blue", lw=1.6, zorder=3, label="nominal")
                              if c == 0 else dict(color="0.6", lw=0.6, alpha=0.6,
                                                  label="dispersed" if c == 1 else None))
        ag.semilogx(w, gain[c], **kw)
        ap.semilogx(w, _broken(wrap_phase(phase[c])), **kw)
    if sampled is not None:
        ag.semilogx(w, sampled[0], **_SAMPLED)
        ap.semilogx(w, _broken(wrap_phase(sampled[1])), **_SAMPLED)
    ag.axhline(0, color="k", lw=0.8)
    ap.axhline(-180.0, color="k", lw=0.6, ls=":")
    ap.set_ylim(*PHASE_WINDOW)
    ap.set_yticks(np.arange(PHASE_WINDOW[0], PHASE_WINDOW[1] + 1, 90.0))
    ag.set_ylabel("|L| [dB]")
    ap.set_ylabel("arg L [deg], modulo 360")
    ap.set_xlabel("frequency [rad/s]")
    ag.legend(fontsize=8)
    ag.grid(True, which="both", alpha=0.3)
    ap.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"Open loop at t = {t[k]:g} s (broken at the actuator command; continuous"
                 + (" and sampled" if sampled is not None else "") + ")")
    return fig


def nichols_figure(get: Getter, k: int) -> Any:
    """Nichols chart of the nominal and dispersed continuous loops at slice ``k`` and of the
    nominal sampled loop (the verdict's, up to its Nyquist frequency): phase
    wrapped to :data:`PHASE_WINDOW`, zoomed on the critical point, with the exclusion bands
    of the requirements around it: the gain margin band (a phase crossing, arg L = -180,
    must lie outside -aero .. +rigid gain margin) and the phase margin band (a gain
    crossing, |L| = 0 dB, outside -180 +- the phase margin)."""
    t = np.asarray(get("time"), dtype=float)
    req = _requirements(get)
    w, gain, phase = _responses(get, k)
    del w
    sampled = _sampled_response(get, k)
    gm_up = req.get("rigid_gain_margin", 6.0)
    gm_dn = req.get("aero_gain_margin", 6.0)
    pm = req.get("phase_margin", 30.0)
    span = max(20.0, 2.5 * max(gm_up, gm_dn))
    fig, an = new_figure(1, 1, 8.0, 6.5)
    for c in range(gain.shape[0])[::-1]:
        kw: dict[str, Any] = (dict(color="tab:blue", lw=1.6, zorder=3, label="nominal")
                              if c == 0 else dict(color="0.6", lw=0.6, alpha=0.6,
                                                  label="dispersed" if c == 1 else None))
        an.plot(_broken(wrap_phase(phase[c])), gain[c], **kw)
    if sampled is not None:
        an.plot(_broken(wrap_phase(sampled[1])), sampled[0], **_SAMPLED)
    x0 = -180.0
    an.fill([x0 - 2, x0 + 2, x0 + 2, x0 - 2], [-gm_dn, -gm_dn, gm_up, gm_up],
            color="tab:red", alpha=0.45,
            label=f"gain margin band: -{gm_dn:g} .. +{gm_up:g} dB at -180 deg")
    an.fill([x0 - pm, x0 + pm, x0 + pm, x0 - pm], [-0.6, -0.6, 0.6, 0.6], color="tab:purple",
            alpha=0.45, label=f"phase margin band: -180 +- {pm:g} deg at 0 dB")
    an.plot([x0 - pm, x0 + pm, x0 + pm, x0 - pm, x0 - pm], [-gm_dn, -gm_dn, gm_up, gm_up,
                                                            -gm_dn],
            color="tab:red", lw=0.8, ls="--", label="exclusion zone")
    an.plot(x0, 0.0, "k+", ms=12, mew=2, label="critical point (-180 deg mod 360, 0 dB)")
    lim = next((v for n, v in req.items() if n.startswith("mode:")), None)
    if lim is not None:
        an.axhline(lim, color="tab:red", lw=0.8, ls=":",
                   label=f"gain-stabilised mode limit {lim:g} dB")
    an.axhline(0.0, color="0.5", lw=0.6)
    an.set_xlim(*PHASE_WINDOW)
    an.set_xticks(np.arange(PHASE_WINDOW[0], PHASE_WINDOW[1] + 1, 45.0))
    an.set_ylim(-span, span)
    an.set_xlabel("arg L [deg], modulo 360")
    an.set_ylabel("|L| [dB]")
    an.grid(True, alpha=0.3)
    an.legend(fontsize=7, loc="lower left")
    an.set_title(f"Nichols chart at t = {t[k]:g} s (continuous"
                 + (" and sampled" if sampled is not None else "") + " loop)")
    return fig


def plot_margins(res: Any, out: Path, fmt: str) -> list[Path]:
    """The margins figures of a result, saved as ``margins_<what>.<fmt>`` in ``out``."""
    get = result_getter(res)
    t = res.times
    paths = [save_figure(margins_figure(get), out, "margins", "versus_time", fmt)]
    if res.mode_names:
        paths.append(save_figure(mode_peaks_figure(get), out, "margins", "mode_peak_gain",
                                 fmt))
    for k in res.plot_slices:
        paths.append(save_figure(bode_figure(get, k), out, "margins", f"bode_t{t[k]:g}", fmt))
        paths.append(save_figure(nichols_figure(get, k), out, "margins", f"nichols_t{t[k]:g}",
                                 fmt))
    return paths
