"""The checks of a results file read back, one implementation for every reader.

``lvdyn show``, ``compare``, ``report`` and ``--trajectory`` read results files through
:func:`launcher_cli.model.results_files.open_results` (file type, format version, and
:func:`check_objects`: every object readable); ``show``, ``compare`` and ``report`` then
require a complete file (:func:`check_complete`: the stored config, valid YAML, and the
analysis' top group), and a trajectory file's histories are checked by
:func:`trajectory_arrays` (``--trajectory`` and ``report``).  Pure h5py, in the model
layer so that the flight-condition reader (model) and io's readers share it.

Every problem is a :class:`~launcher_cli.errors.ConfigError` naming the file (exit 2).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import yaml
from numpy.typing import NDArray

from launcher_cli.errors import ConfigError
from launcher_cli.registry import ANALYSES

__all__ = ["check_objects", "check_complete", "damaged", "expected_group", "trajectory_arrays",
           "TRAJECTORY_HISTORIES"]

F = NDArray[np.float64]

#: the histories of ``/trajectory`` the flight-condition reader interpolates
TRAJECTORY_HISTORIES = ("relative_speed", "dynamic_pressure", "mach", "thrust")

_GROUPS = {a.name: a.group for a in ANALYSES}
#: top groups of format-1 files that format 2 renamed without a legacy spelling
_FORMAT1_GROUPS = {"sdre-fos-sim": "/sim"}


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def damaged(path: str | Path, exc: BaseException) -> ConfigError:
    """The error of a results file whose inside cannot be read (``exc``: HDF5's error).

    Parameters
    ----------
    path : str or pathlib.Path
        The file, for the message.
    exc : BaseException
        The error reading it raised.

    Returns
    -------
    ConfigError
        The error to raise (exit 2), naming the file and ``exc`` on one line.
    """
    return ConfigError(f"{path}: truncated or corrupted HDF5 file (an object cannot be read: "
                       f"{_one_line(exc)})")


def check_objects(f: h5py.File, path: str | Path) -> None:
    """Visit every group and dataset of an open results file and list its attributes, so
    that a damaged inside (a bad symbol table, a cut B-tree: HDF5's ``RuntimeError``) is bad
    input naming the file, not an internal error later.

    Parameters
    ----------
    f : h5py.File
        The file, open for reading.
    path : str or pathlib.Path
        Its path, for the message.

    Raises
    ------
    ConfigError
        When an object or its attributes cannot be read.
    """
    def touch(name: str, obj: Any) -> None:
        list(obj.attrs.keys())

    try:
        list(f.attrs.keys())
        f.visititems(touch)
    except (RuntimeError, KeyError, OSError, ValueError) as exc:
        raise damaged(path, exc) from None


def expected_group(filetype: str, format_version: str = "") -> tuple[str, ...]:
    """The top group(s) a results file of this type holds its results in (any one of them),
    or ``()`` for a file type this lvdyn has no layout for.

    Parameters
    ----------
    filetype : str
        Today's file type (``lvdyn/<command>`` or ``lvdyn/<command>_campaign``).
    format_version : str, default ""
        The file's format version (format 1 kept sdre-fos-sim's results under ``/sim``).

    Returns
    -------
    tuple of str
        The HDF5 paths of the possible top groups (``/campaign`` for a campaign file), or
        ``()``.
    """
    kind = filetype.removeprefix("lvdyn/")
    if kind.endswith("_campaign") and kind.removesuffix("_campaign") in _GROUPS:
        return ("/campaign",)
    if kind not in _GROUPS:
        return ()
    if str(format_version).startswith("1.") and kind in _FORMAT1_GROUPS:
        return (_GROUPS[kind], _FORMAT1_GROUPS[kind])
    return (_GROUPS[kind],)


def check_complete(f: h5py.File, path: str | Path) -> str:
    """Check that an open results file is complete: its resolved config
    (``/provenance/config_yaml``) is there and is valid YAML, and its analysis' top group is
    there.  Returns the stored config.

    Parameters
    ----------
    f : h5py.File
        The file as :func:`launcher_cli.model.results_files.open_results` opened it.
    path : str or pathlib.Path
        Its path, for the message.

    Returns
    -------
    str
        The stored config (YAML text).

    Raises
    ------
    ConfigError
        Naming the file and what is missing or unreadable.
    """
    ft = f.attrs.get("filetype", "")
    ft = ft.decode() if isinstance(ft, bytes) else str(ft)
    if "/provenance/config_yaml" not in f:
        raise ConfigError(f"{path}: tagged '{ft}' but it has no /provenance/config_yaml: not "
                          "a complete lvdyn results file (written by another program, or "
                          "truncated)")
    try:
        cfg = f["/provenance/config_yaml"][()]
    except (OSError, RuntimeError, ValueError, TypeError) as exc:
        raise ConfigError(f"{path}: the stored config (/provenance/config_yaml) cannot be "
                          f"read ({_one_line(exc)})") from None
    cfg = cfg.decode("utf-8", "replace") if isinstance(cfg, bytes) else str(cfg)
    try:
        yaml.safe_load(cfg)
    except yaml.YAMLError as exc:
        why = _one_line(getattr(exc, "problem", None) or exc)
        raise ConfigError(f"{path}: the stored config (/provenance/config_yaml) is not "
                          f"valid YAML ({why})") from None
    groups = expected_group(ft, str(f.attrs.get("format_version", "")))
    if groups and not any(g in f and isinstance(f[g], h5py.Group) for g in groups):
        raise ConfigError(f"{path}: tagged '{ft}' but it has no {groups[0]} group: not a "
                          "complete lvdyn results file (written by another program, or "
                          "truncated)")
    return cfg


def trajectory_arrays(f: h5py.File, path: str | Path, what: str = ""
                      ) -> tuple[str, F, dict[str, F]]:
    """The stored config and the histories of an open trajectory results file, checked:
    every dataset there, readable, finite, 1-D on ``/trajectory/time``, which increases;
    every other history of ``/trajectory`` on that time (``alpha``, ``position_eci``, ...)
    finite too.

    Parameters
    ----------
    f : h5py.File
        A ``lvdyn/trajectory`` file, open for reading.
    path : str or pathlib.Path
        Its path, for the message.
    what : str
        Who reads it, put after the path in a message (``"--trajectory: "``).

    Returns
    -------
    stored : str
        The stored config (YAML text).
    t : ndarray
        Time [s], increasing.
    histories : dict of str to ndarray
        :data:`TRAJECTORY_HISTORIES` on ``t`` (``relative_speed`` [m/s],
        ``dynamic_pressure`` [Pa], ``mach`` [1], ``thrust`` [N]) and ``fc_time`` [s] (the
        file's flight-condition times).

    Raises
    ------
    ConfigError
        Naming the file and the dataset.
    """
    names = ["/provenance/config_yaml", "/trajectory/time"] + [
        f"/trajectory/{k}" for k in TRAJECTORY_HISTORIES]
    for name in names:
        if name not in f:
            raise ConfigError(f"{path}: {what}tagged 'lvdyn/trajectory' but it has no "
                              f"{name}: not a complete trajectory results file (written by "
                              "another program, or truncated); re-run 'lvdyn trajectory'")
    try:
        stored = f["/provenance/config_yaml"][()]
        g = f["/trajectory"]
        t = np.asarray(g["time"][()], dtype=float)
        hist = {k: np.asarray(g[k][()], dtype=float) for k in TRAJECTORY_HISTORIES}
        hist["fc_time"] = np.asarray(g["flight_conditions/time"][()], dtype=float) \
            if "flight_conditions/time" in g else t
    except (OSError, RuntimeError, ValueError, TypeError, KeyError) as exc:
        raise ConfigError(f"{path}: {what}its datasets cannot be read (corrupted or "
                          f"truncated: {_one_line(exc)}); re-run 'lvdyn trajectory'") from None
    stored = stored.decode("utf-8", "replace") if isinstance(stored, bytes) else str(stored)
    for k, v in [("time", t), *hist.items()]:
        if v.ndim != 1 or (len(v) != len(t) and k != "fc_time") or not np.all(np.isfinite(v)):
            name = "flight_conditions/time" if k == "fc_time" else k
            raise ConfigError(f"{path}: {what}/trajectory/{name} is not a finite 1-D "
                              f"history of {len(t)} values (shape {v.shape})")
    if len(t) < 2 or np.any(np.diff(t) <= 0):
        raise ConfigError(f"{path}: {what}/trajectory/time is not increasing")
    for k, ds in g.items():                 # every other history on the time: finite too
        if k in hist or not isinstance(ds, h5py.Dataset) or ds.dtype.kind not in "fc" \
                or not ds.shape or ds.shape[0] != len(t):
            continue
        try:
            finite = bool(np.all(np.isfinite(ds[()])))
        except (OSError, RuntimeError, ValueError, TypeError) as exc:
            raise ConfigError(f"{path}: {what}/trajectory/{k} cannot be read (corrupted or "
                              f"truncated: {_one_line(exc)}); re-run 'lvdyn trajectory'"
                              ) from None
        if not finite:
            raise ConfigError(f"{path}: {what}/trajectory/{k} holds a value that is not "
                              "finite (NaN or inf); re-run 'lvdyn trajectory'")
    return stored, t, hist
