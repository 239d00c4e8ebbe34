"""Plots of ``lvdyn trajectory``: time histories, ground track, event timeline; the flexible
stage 1's loads and frequency response.

One function per figure: :func:`loads_figure` and :func:`frequency_response_figure` draw
the flexible figures both of ``lvdyn trajectory`` (:func:`plot_flexible`, from the run) and
of the report (``io.report_sections``, from the results file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from launcher_cli.io.plots import new_figure, save_figure

__all__ = ["plot_trajectory", "plot_flexible", "plot_frequency_response", "loads_figure",
           "frequency_response_figure"]


def _events(ax, events) -> None:
    for _, t in events:
        ax.axvline(t, color="0.7", lw=0.6, ls=":")


def plot_trajectory(payload, out: Path, fmt: str) -> list[Path]:
    """``payload``: (TrajectoryResult, TrajectoryHistory) of ``analyses.trajectory.run``."""
    res, h = payload
    ts = h.time
    paths = []
    panels = [("altitude", 1e-3, "altitude [km]"),
              ("inertial_speed", 1e-3, "inertial speed [km/s]"),
              ("dynamic_pressure", 1e-3, "dynamic pressure [kPa]"),
              ("mach", 1.0, "Mach number [1]"),
              ("alpha", np.degrees(1.0), "angle of attack [deg]"),
              ("mass", 1e-3, "mass [t]"),
              ("pitch_angle", np.degrees(1.0), "attitude: pitch angle [deg]"),
              ("axial_load_factor", 1.0, "axial load [g]")]
    fig, axes = new_figure(4, 2, 11.0, 10.0, sharex=True)
    for ax, (name, scale, label) in zip(axes.ravel(), panels, strict=True):
        attitude = name == "pitch_angle"
        ax.plot(ts, getattr(h, name) * scale, lw=1.0, label="body axis" if attitude else None)
        if attitude:
            ax.plot(ts, np.degrees(h.flight_path_angle), lw=0.8, ls="--",
                    label="flight path (air)")
            ax.legend(fontsize=7)
        _events(ax, res.events)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("flight time [s]")
    fig.suptitle("Ascent time histories (dotted: events)")
    paths.append(save_figure(fig, out, "trajectory", "histories", fmt))

    lon, lat = np.degrees(h.longitude), np.degrees(h.latitude)
    fig, ax = new_figure(1, 1, 7.0, 6.0)
    ax.plot(lon, lat, "-")
    ax.plot(lon[0], lat[0], "k^", label="launch site")
    for name, t in res.events:
        i = int(np.searchsorted(ts, t).clip(0, len(ts) - 1))
        ax.plot(lon[i], lat[i], "o", ms=4)
        ax.annotate(name, (lon[i], lat[i]), fontsize=6, xytext=(4, 2),
                    textcoords="offset points")
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("geodetic latitude [deg]")
    ax.set_title("Ground track")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    paths.append(save_figure(fig, out, "trajectory", "ground_track", fmt))

    fig, ax = new_figure(1, 1, 10.0, 0.35 * len(res.events) + 1.5)
    for i, (name, t) in enumerate(res.events):
        ax.plot([t], [i], "o", color="tab:blue")
        ax.annotate(f"{name}  ({t:.1f} s)", (t, i), xytext=(6, -3), textcoords="offset points",
                    fontsize=8)
    ax.set_yticks([])
    ax.set_xlabel("flight time [s]")
    ax.set_title("Event timeline")
    ax.set_xlim(-10, max(t for _, t in res.events) * 1.35 + 10)
    paths.append(save_figure(fig, out, "trajectory", "events", fmt))

    fig, ax = new_figure(1, 1, 7.0, 4.5)
    ax.plot(ts, np.degrees(np.linalg.norm(h.omega_body, axis=1)), lw=0.8, label="|omega|")
    ax2 = ax.twinx()
    ax2.plot(ts, np.degrees(h.fin_pitch), "r-", lw=0.8, label="fin pitch")
    ax.set_xlabel("flight time [s]")
    ax.set_ylabel("body rate magnitude [deg/s]")
    ax2.set_ylabel("grid-fin pitch deflection [deg]", color="r")
    ax.set_title("Attitude: body rates and fin deflection")
    paths.append(save_figure(fig, out, "trajectory", "attitude", fmt))
    if res.flex is not None and res.flex.loads is not None:
        paths += plot_flexible(res.flex, out, fmt)
    return paths


def plot_flexible(run, out: Path, fmt: str) -> list[Path]:
    """The flexible stage 1 (``model.flexible.FlexRun`` with its loads): the report's
    figures, drawn by the same functions from the run's arrays: :func:`loads_figure` (fin
    deflection and rate against their limits, q-alpha, bending deflection at the sensor
    stations, slosh angles; the gust shaded) and, with the excitation probe,
    :func:`frequency_response_figure` (the identified response over margins' predicted
    loop, when the analysis set it: ``FrequencyResponse.curve``)."""
    ld, lay, p = run.loads, run.layout, run.params
    y = run.y
    npd = lay.n_pend
    slosh = (np.stack([y[:, lay.phi:lay.phi + npd], y[:, lay.phi + npd:lay.phi + 2 * npd]],
                      axis=1) if npd else None)
    names = [f"{x:g} m" for x in ld.sensor_stations]
    fig = loads_figure(run.time, y[:, 13:15], y[:, lay.act_rate:lay.act_rate + 2], p.fin_max,
                       p.fin_rate, ld.q_alpha, ld.bending_deflection, names, slosh,
                       (p.gust_t0, p.gust_length) if p.gust_length > 0 else None)
    return [save_figure(fig, out, "trajectory", "flex_loads", fmt)] + plot_frequency_response(
        run, out, fmt)


def plot_frequency_response(run, out: Path, fmt: str) -> list[Path]:
    """The excitation probe's Bode figure of a flexible run (:func:`frequency_response_figure`
    of the identified response and margins' predicted curve), if it has both; else none."""
    fr = run.frequency_response
    if fr is None or fr.curve is None:
        return []
    fig = frequency_response_figure(fr.omega, fr.gain_db, fr.phase_deg, fr.curve_omega,
                                    20 * np.log10(np.abs(fr.curve)),
                                    np.degrees(np.angle(fr.curve)), fr.time)
    return [save_figure(fig, out, "trajectory", "flex_frequency_response", fmt)]


def loads_figure(t, fin, rate, fin_max: float, fin_rate: float, q_alpha, deflection,
                 sensor_names: list[str], slosh=None, gust: tuple[float, float] | None = None):
    """The flexible stage 1's loads on one figure (arrays of ``/trajectory/flex``, SI): fin
    deflection (n, 2) [rad] and rate [rad/s] against their limits, q-alpha (n,) [Pa rad],
    bending deflection at the sensor stations (n, n_s, 2) [m] and slosh angles (n, 2,
    n_tanks) [rad]; ``gust``: (start, duration) [s] shaded."""
    fig, axes = new_figure(5 if slosh is not None else 4, 1, 10.0, 11.0, sharex=True)
    planes = ("pitch", "yaw")
    for k, pl in enumerate(planes):
        axes[0].plot(t, np.degrees(fin[:, k]), lw=0.8, label=pl)
        axes[1].plot(t, np.degrees(rate[:, k]), lw=0.8, label=pl)
    for ax, lim, label in ((axes[0], fin_max, "fin deflection [deg]"),
                           (axes[1], fin_rate, "fin rate [deg/s]")):
        for sgn in (1, -1):
            ax.axhline(sgn * np.degrees(lim), color="r", ls="--", lw=0.8,
                       label="limit" if sgn > 0 else None)
        ax.set_ylabel(label)
    axes[2].plot(t, np.asarray(q_alpha) / 1e3, lw=0.9)
    axes[2].set_ylabel("q-alpha [kPa rad]")
    for i, name in enumerate(sensor_names):
        for k, pl in enumerate(planes):
            axes[3].plot(t, 1e3 * deflection[:, i, k], lw=0.7, label=f"{name}, {pl}")
    axes[3].set_ylabel("bending at sensors [mm]")
    if slosh is not None:
        for k, pl in enumerate(planes):
            for i in range(slosh.shape[2]):
                axes[4].plot(t, np.degrees(slosh[:, k, i]), lw=0.7, label=f"tank {i + 1}, {pl}")
        axes[4].set_ylabel("slosh angle [deg]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, ncol=2)
        if gust is not None and gust[1] > 0:
            ax.axvspan(gust[0], gust[0] + gust[1], color="orange", alpha=0.2)
    axes[-1].set_xlabel("flight time [s]")
    fig.suptitle("Flexible stage 1: fins against their limits, q-alpha, bending at the "
                 "sensors and slosh")
    return fig


def frequency_response_figure(omega, gain_db, phase_deg, curve_omega, curve_gain_db,
                              curve_phase_deg, time: float):
    """Bode figure: the broken-loop response identified in flight (points) over margins'
    predicted sampled loop at the same time (line); omega [rad/s], gains [dB], phases
    [deg], ``time`` [s] the window's centre."""
    fig, axes = new_figure(2, 1, 8.0, 6.5, sharex=True)
    axes[0].semilogx(curve_omega, curve_gain_db, "-", lw=1.0, label="margins' loop (predicted)")
    axes[0].semilogx(omega, gain_db, "o", ms=6, mfc="none", label="identified in flight")
    axes[0].axhline(0.0, color="0.5", lw=0.6)
    # phases unwrapped along the line; each point put on the line's branch at its frequency
    cp = np.degrees(np.unwrap(np.radians(curve_phase_deg)))
    ref = np.interp(np.log(omega), np.log(curve_omega), cp)
    pts = np.asarray(phase_deg) + 360.0 * np.round((ref - np.asarray(phase_deg)) / 360.0)
    axes[1].semilogx(curve_omega, cp, "-", lw=1.0)
    axes[1].semilogx(omega, pts, "o", ms=6, mfc="none")
    axes[0].set_ylabel("|L| [dB]")
    axes[1].set_ylabel("phase of L [deg]")
    axes[1].set_xlabel("frequency [rad/s]")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Broken-loop response at the pitch actuator command, t = {time:g} s")
    return fig
