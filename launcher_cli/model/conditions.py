"""Flight conditions, from the source the caller hands in: a trajectory results file
(``--trajectory``), a table in the config (``flight_points``), or else the ascent flown by
:mod:`launcher_cli.model.ascent` (as ``trajectory`` flies it).

The trajectory file is opened by :func:`launcher_cli.model.results_files.open_results` (the
one reader of results files, with its file-type and format checks), then checked to come
from the config's vehicle and mission.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import h5py
import numpy as np
import yaml
from numpy.typing import NDArray

from launcher_cli.config import LoadedConfig
from launcher_cli.config.schema import FlightPointTable
from launcher_cli.errors import ConfigError
from launcher_cli.model.flight_point import Conditions
from launcher_cli.model.mass import check_times, time_domains
from launcher_cli.model.results_check import trajectory_arrays
from launcher_cli.model.results_files import open_results

__all__ = ["trajectory_history", "conditions_at", "conditions_for", "check_times",
           "phase_times", "ConditionsSource", "TableSource", "TrajectoryFileSource",
           "FlownAscent", "conditions_source"]

F = NDArray[np.float64]
Progress = Callable[[int, int, str], None]

def _read_trajectory(f: h5py.File, path: Path) -> tuple[str, F, dict[str, F]]:
    """The stored config and the histories of an open trajectory file; a missing, corrupt
    or inconsistent part is a ConfigError naming the file and the dataset (the checks
    ``lvdyn report`` makes too: :func:`launcher_cli.model.results_check.trajectory_arrays`)."""
    return trajectory_arrays(f, path, "--trajectory: ")


def _first_difference(a: Any, b: Any, path: str = "") -> str | None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            d = _first_difference(a.get(k), b.get(k), f"{path}.{k}")
            if d:
                return d
        return None
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return path.lstrip(".")
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            d = _first_difference(x, y, f"{path}.{i}")
            if d:
                return d
        return None
    return None if a == b else path.lstrip(".")


def trajectory_history(loaded: LoadedConfig, path: Path) -> tuple[F, dict[str, F]]:
    """Time [s] and the histories ``relative_speed`` [m/s], ``dynamic_pressure`` [Pa],
    ``mach``, ``thrust`` [N] (and the file's flight-condition times as ``fc_time``) of a
    trajectory results file, after checking that it comes from the config's vehicle and
    mission (a ConfigError names the first differing key).

    Parameters
    ----------
    loaded : LoadedConfig
        The config the file must have been flown with (its vehicle and mission).
    path : Path
        The ``trajectory`` results file (``--trajectory``).

    Returns
    -------
    t : ndarray
        Time [s], increasing.
    histories : dict of str to ndarray
        ``relative_speed`` [m/s], ``dynamic_pressure`` [Pa], ``mach`` [1], ``thrust`` [N]
        on ``t``, and ``fc_time`` [s] (the file's flight-condition times).

    Raises
    ------
    ConfigError
        When the file is damaged, not a trajectory file, or flown with another vehicle or
        mission (naming the first differing key).
    """
    with open_results(path, "trajectory") as f:
        stored, t, hist = _read_trajectory(f, Path(path))
    now = loaded.config.model_dump(mode="json")
    try:
        then = yaml.safe_load(stored) or {}
    except yaml.YAMLError as exc:
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{path}: --trajectory: its stored config (/provenance/config_yaml)"
                          f" is not valid YAML ({first}); re-run 'lvdyn trajectory'") from None
    if not isinstance(then, dict):
        raise ConfigError(f"{path}: --trajectory: its stored config (/provenance/config_yaml)"
                          " is not a mapping; re-run 'lvdyn trajectory'")
    for part in ("vehicle", "mission"):
        d = _first_difference(now.get(part), then.get(part), part)
        if d:
            raise ConfigError(f"{path}: --trajectory: this file was made from a different "
                              f"{part} (first difference at '{d}'); re-run 'lvdyn "
                              f"trajectory' on {loaded.path}")
    return t, hist


def phase_times(t: F, speed: F, t_end: float, spacing: float, start_speed: float) -> F:
    """The default slices of the fin phase [s]: from the first time ``t`` at which
    ``speed`` [m/s] reaches ``start_speed`` to ``t_end`` (stage-1 burn-out, the end of the
    fin phase), evenly spaced at most ``spacing`` apart, both ends included.

    Parameters
    ----------
    t : ndarray
        Sample times of the ascent [s], increasing.
    speed : ndarray
        Air-relative speed [m/s] at ``t``.
    t_end : float
        End of the fin phase [s].
    spacing : float
        Largest spacing of the slices [s].
    start_speed : float
        Speed [m/s] at which the phase starts (linear between the samples around it).

    Returns
    -------
    ndarray
        The slice times [s]: empty when the speed never reaches ``start_speed`` before
        ``t_end``, the start alone when it does so only at ``t_end`` or later.
    """
    t, speed = np.asarray(t, dtype=float), np.asarray(speed, dtype=float)
    fast = np.flatnonzero((speed >= start_speed) & (t <= t_end))
    if not len(fast):
        return np.zeros(0)
    k = int(fast[0])
    t0 = float(t[k]) if k == 0 or speed[k] == speed[k - 1] else float(
        np.interp(start_speed, [speed[k - 1], speed[k]], [t[k - 1], t[k]]))
    if t_end <= t0:
        return np.array([t0])
    n = int(np.ceil((t_end - t0) / spacing - 1e-9))
    return np.linspace(t0, t_end, n + 1)


def _fin_phase_end(loaded: LoadedConfig, t_last: float) -> float:
    from launcher_cli.model.mass import stage_times

    v = loaded.config.vehicle
    times = stage_times(v) if v is not None else []
    # the fins fly while t < burn-out (model.vehicle.phase_at): the last slice just before
    return min(float(times[0].burnout) - 1e-3, t_last) if times else t_last


class ConditionsSource(Protocol):
    """Where the flight conditions come from (:func:`conditions_source` picks one): a table
    in the config (:class:`TableSource`), a trajectory results file
    (:class:`TrajectoryFileSource`) or the ascent flown now (:class:`FlownAscent`).  Each
    answers the same three questions, so the analyses take their slices from any of them
    the same way.

    Attributes
    ----------
    description : str
        Where the conditions came from, for a run's summary.
    """

    description: str

    def at(self, times: Sequence[float], key: str) -> list[Conditions]:
        """The conditions at ``times`` [s]; a time outside the source is a ConfigError
        beginning with ``key`` (the file, key and line of the times)."""
        ...

    def max_qbar(self) -> Conditions:
        """The conditions at the time of maximum dynamic pressure."""
        ...

    def fin_phase(self, loaded: LoadedConfig, spacing: float, start_speed: float
                  ) -> list[float]:
        """The default slices [s] of the fin phase (:func:`phase_times` on the source's
        own speed history; a table's rows)."""
        ...


@dataclass
class TableSource:
    """A flight-point table of the config: linear between its rows.

    Attributes
    ----------
    table : FlightPointTable
        Times [s], speeds [m/s], dynamic pressures [Pa], Mach [1], thrusts [N].
    description : str
        Its name in messages (the config key).
    """

    table: FlightPointTable
    description: str = "analyses.margins.flight_points"

    def rows(self) -> list[Conditions]:
        """The table's own rows, as given."""
        fp = self.table
        return [Conditions(fp.time_s[i], fp.velocity_m_s[i], fp.dynamic_pressure_Pa[i],
                           fp.mach[i], None if fp.thrust_N is None else fp.thrust_N[i])
                for i in range(len(fp.time_s))]

    def at(self, times: Sequence[float], key: str) -> list[Conditions]:
        fp = self.table
        tt = fp.time_s
        conds = []
        for x in times:
            if not tt[0] <= x <= tt[-1]:
                raise ConfigError(f"{key}: t = {x} s is outside {self.description} "
                                  f"({tt[0]} to {tt[-1]} s)")
            vel, qbar, mach = (float(np.interp(x, tt, vals)) for vals in (
                fp.velocity_m_s, fp.dynamic_pressure_Pa, fp.mach))
            th = None if fp.thrust_N is None else float(np.interp(x, tt, fp.thrust_N))
            conds.append(Conditions(float(x), vel, qbar, mach, th))
        return conds

    def max_qbar(self) -> Conditions:
        return self.rows()[int(np.argmax(self.table.dynamic_pressure_Pa))]

    def fin_phase(self, loaded: LoadedConfig, spacing: float, start_speed: float
                  ) -> list[float]:
        return [float(x) for x in self.table.time_s]


class TrajectoryFileSource:
    """A ``trajectory`` results file (``--trajectory``), checked to come from the config's
    vehicle and mission (:func:`trajectory_history`), its histories linear between samples.

    Parameters
    ----------
    loaded : LoadedConfig
        The config the file must have been flown with.
    path : Path
        The results file.
    """

    def __init__(self, loaded: LoadedConfig, path: Path) -> None:
        self.path = Path(path)
        self.description = f"trajectory file {path}"
        self.t, self.hist = trajectory_history(loaded, self.path)

    def at(self, times: Sequence[float], key: str) -> list[Conditions]:
        t, hist = self.t, self.hist
        lo, hi = float(t[0]), float(t[-1])
        conds = []
        for x in times:
            if not lo <= x <= hi:
                raise ConfigError(f"{key}: t = {x} s is outside the flight in {self.path} "
                                  f"({lo:.1f} to {hi:.1f} s)")
            vel, qbar, mach, thrust = (float(np.interp(x, t, hist[k])) for k in (
                "relative_speed", "dynamic_pressure", "mach", "thrust"))
            conds.append(Conditions(float(x), vel, qbar, mach, thrust))
        return conds

    def max_qbar(self) -> Conditions:
        x = float(self.t[int(np.argmax(self.hist["dynamic_pressure"]))])
        return self.at([x], "")[0]

    def fin_phase(self, loaded: LoadedConfig, spacing: float, start_speed: float
                  ) -> list[float]:
        grid = phase_times(self.t, self.hist["relative_speed"],
                           _fin_phase_end(loaded, float(self.t[-1])), spacing, start_speed)
        return [float(x) for x in grid]


class FlownAscent:
    """The ascent flown now, as ``lvdyn trajectory`` flies it
    (:func:`launcher_cli.model.ascent.fly`), its conditions computed at each time from the
    flown state (:func:`launcher_cli.model.ascent_history.flight_conditions`).

    Parameters
    ----------
    loaded : LoadedConfig
        The config (a vehicle with its solid stages, and the mission).
    progress : Progress, optional
        Told when the ascent is being flown.
    """

    description = "the ascent flown by trajectory"

    def __init__(self, loaded: LoadedConfig, progress: Progress | None = None) -> None:
        from launcher_cli.model.ascent import fly

        self.loaded = loaded
        if progress:
            progress(0, 1, "margins: flying the ascent for the flight points")
        self.res = fly(loaded)

    def _conditions(self, times: list[float] | None) -> list[Conditions]:
        from launcher_cli.model.ascent_history import flight_conditions

        fc = flight_conditions(self.loaded, self.res, times)
        return [Conditions(float(fc["time"][i]), float(fc["velocity"][i]),
                           float(fc["dynamic_pressure"][i]), float(fc["mach"][i]),
                           float(fc["thrust"][i])) for i in range(len(fc["time"]))]

    def at(self, times: Sequence[float], key: str) -> list[Conditions]:
        return self._conditions([float(x) for x in times])

    def max_qbar(self) -> Conditions:
        conds = self._conditions(None)
        return conds[int(np.argmax([c.dynamic_pressure for c in conds]))]

    def fin_phase(self, loaded: LoadedConfig, spacing: float, start_speed: float
                  ) -> list[float]:
        from launcher_cli.model.ascent_history import flight_conditions

        ts = [float(x) for x in np.arange(0.0, self.res.t_end, 0.25)]
        speed = flight_conditions(loaded, self.res, ts)["velocity"]
        grid = phase_times(np.array(ts), speed, _fin_phase_end(loaded, self.res.t_end),
                           spacing, start_speed)
        return [float(x) for x in grid]


def conditions_source(loaded: LoadedConfig, trajectory: Path | None = None,
                      table: FlightPointTable | None = None, table_name: str =
                      "analyses.margins.flight_points", progress: Progress | None = None,
                      key: str | None = None) -> ConditionsSource:
    """The source of the flight conditions, in the order a run takes them: a trajectory
    results file if given, else a table of the config if given, else the ascent flown now.

    Parameters
    ----------
    loaded : LoadedConfig
        The config.
    trajectory : Path, optional
        A ``trajectory`` results file (``--trajectory``).
    table : FlightPointTable, optional
        A flight-point table of the config.
    table_name : str
        The table's name in messages.
    progress : Progress, optional
        Told when an ascent is flown.
    key : str, optional
        What asked for the conditions, named when the ascent cannot be flown (default
        ``analyses.margins``' file, key and line).

    Returns
    -------
    ConditionsSource

    Raises
    ------
    ConfigError
        A damaged or foreign trajectory file; flying the ascent without solid stages.
    """
    if trajectory is not None:
        return TrajectoryFileSource(loaded, trajectory)
    if table is not None:
        return TableSource(table, table_name)
    cfg = loaded.config
    if cfg.vehicle is None or not cfg.vehicle.stages:
        who = key or f"{loaded.where('analyses', 'margins')}: analyses.margins"
        raise ConfigError(f"{who}: without a flight-point table or --trajectory the flight "
                          "points come from the ascent, which needs a vehicle with its solid "
                          f"stages (vehicle.stages); give {table_name} for this vehicle")
    return FlownAscent(loaded, progress)


def conditions_for(loaded: LoadedConfig, trajectory: Path | None = None,
                   progress: Progress | None = None, times: list[float] | None = None,
                   times_key: tuple[str, ...] = ("analyses", "margins", "times_s")
                   ) -> tuple[list[Conditions], str]:
    """Flight conditions of every slice, and a line saying where they came from.

    ``times`` [s] overrides ``analyses.margins.times_s`` (the refinement of the slices).
    Without either, from a trajectory (file or flown), the slices cover the fin phase
    (:func:`phase_times`).

    Parameters
    ----------
    loaded : LoadedConfig
        The config: ``analyses.margins`` (its ``flight_points`` table, ``times_s``, the
        fin-phase spacing and start speed) and the vehicle.
    trajectory : Path, optional
        A ``trajectory`` results file to take the conditions from (``--trajectory``).
    progress : Progress, optional
        Where the ascent flown here reports its progress.
    times : list of float, optional
        Slice times [s] overriding ``analyses.margins.times_s``.
    times_key : tuple of str
        The config path of the slice times, named in errors (``times``' key when given).

    Returns
    -------
    conditions : list of Conditions
        The flight conditions (SI) of each slice.
    source : str
        Where they came from, for the run's summary.
    """
    st = loaded.config.analyses.margins
    ts = list(times) if times is not None else st.times_s
    if trajectory is not None or st.flight_points is None:
        check_times(loaded, ts, *times_key)
    src = conditions_source(loaded, trajectory, st.flight_points, progress=progress)
    where = f"{loaded.where(*times_key)}: {'.'.join(times_key)}"
    if ts is None:
        if isinstance(src, TableSource):
            return src.rows(), src.description
        ts = src.fin_phase(loaded, st.slice_spacing_s, st.start_speed_m_s)
    return src.at(ts, where), src.description


def conditions_at(loaded: LoadedConfig, time: float | None, key: str,
                  table: FlightPointTable | None = None, trajectory: Path | None = None
                  ) -> tuple[Conditions, str]:
    """The flight conditions at ``time`` [s] (None: at maximum dynamic pressure), and where
    they came from: a ``--trajectory`` results file (which must come from the same vehicle
    and mission), a table given in the config, or else the ascent flown by ``trajectory``
    (as ``margins`` takes its slices).  ``key`` is the config path named in errors.

    Parameters
    ----------
    loaded : LoadedConfig
        The config (its vehicle and mission; the ascent is flown from it when neither
        ``table`` nor ``trajectory`` is given).
    time : float or None
        Flight time [s]; None: the time of maximum dynamic pressure.
    key : str
        The config key named in errors (a time outside the flight).
    table : FlightPointTable, optional
        A flight-point table (times [s], speeds [m/s], dynamic pressures [Pa], Mach [1],
        thrusts [N]), linear between its rows.
    trajectory : Path, optional
        A ``trajectory`` results file.

    Returns
    -------
    conditions : Conditions
        The flight conditions (SI) at the time.
    source : str
        Where they came from.
    """
    dom = None if loaded.config.vehicle is None else time_domains(loaded.config.vehicle)
    if table is None and time is not None and dom is not None and time > dom.conditions_end:
        raise ConfigError(f"{key}: t = {time:g} s is after the last solid burn-out "
                          f"({dom.conditions_end:g} s), where the flight conditions end")
    src = conditions_source(loaded, trajectory, table, "the flight_points table", key=key)
    return (src.max_qbar() if time is None else src.at([time], key)[0]), src.description
