"""Results files: one HDF5 file per run, written atomically.

Root attributes: ``filetype`` ("lvdyn/<subcommand>"), ``format_version``, ``tool_version``,
``created`` (ISO 8601 UTC), ``command``.  ``/provenance/config_yaml`` holds the resolved
config.  Every numeric dataset has ``units`` (UDUNITS) and ``long_name`` attributes.
"""

from __future__ import annotations

import datetime as _dt
import os
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from launcher_cli import __version__
from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.io.staging import unique_temp_name
from launcher_cli.model.results_check import check_complete, damaged
from launcher_cli.model.results_files import open_results

__all__ = ["FORMAT_VERSION", "write_results", "describe", "read_dataset", "open_results",
           "check_readable"]

# 2.0: sdre-fos-sim results moved from /sim (units "SI" on mixed arrays) to /sdre_fos, one
# dataset per state and input with UDUNITS units; dimension scales everywhere.
# 3.0: one spelling per analysis, its command (launcher_cli.registry): filter-opt.h5 holding
# /filter-opt (was filter_opt.h5, /filter_opt, lvdyn/filter_opt), hopf-locus.h5 holding
# /hopf-locus (was hopf.h5, /hopf, lvdyn/hopf), /sdre-fos-sim in sdre-fos-sim.h5 (was
# /sdre_fos), sdre-fos-sim_campaign.h5 (was sdre_fos_campaign.h5).  open_results reads 1.x
# and 2.x files under these names.
FORMAT_VERSION = "3.0"


def _store(f: h5py.File, path: str, data: Any) -> h5py.Dataset:
    if isinstance(data, list) and data and isinstance(data[0], str):
        return f.create_dataset(path, data=np.array(data, dtype=object),
                                dtype=h5py.string_dtype())
    if isinstance(data, str):
        return f.create_dataset(path, data=data, dtype=h5py.string_dtype())
    arr = np.asarray(data)
    if arr.dtype.kind in "US":
        return f.create_dataset(path, data=arr.astype(object), dtype=h5py.string_dtype())
    return f.create_dataset(path, data=arr)


def write_results(result: AnalysisResult, out_dir: Path, config_yaml: str,
                  command: str) -> Path:
    """Write ``<out_dir>/<subcommand>.h5`` through a unique temporary file and an atomic
    rename, then the result's text ``files`` beside it (each the same way).  The files get
    the permissions of the umask, as any new file (not 0600)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / f"{result.subcommand}.h5"
    tmp = unique_temp_name(final)
    try:
        with h5py.File(tmp, "x") as f:
            f.attrs["filetype"] = f"lvdyn/{result.subcommand}"
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["tool_version"] = __version__
            f.attrs["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(
                timespec="seconds")
            f.attrs["command"] = command
            f.create_dataset("/provenance/config_yaml", data=config_yaml,
                             dtype=h5py.string_dtype())
            f["/provenance/config_yaml"].attrs["long_name"] = "resolved config (YAML)"
            for path, ds in result.datasets.items():
                d = _store(f, path, ds.data)
                d.attrs["units"] = ds.units
                d.attrs["long_name"] = ds.long_name
            _attach_scales(f, result)
            for path, attrs in result.attributes.items():
                obj = f.require_group(path) if path not in f else f[path]
                for k, v in attrs.items():
                    obj.attrs[k] = v
        os.replace(tmp, final)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    for name, text in result.files.items():       # e.g. filter-opt's filters.yaml
        tmp_text = unique_temp_name(out_dir / name)
        tmp_text.write_text(text)                 # the umask's permissions, as any new file
        os.replace(tmp_text, out_dir / name)
    return final


def _default_dims(result: AnalysisResult, path: str, data: Any) -> tuple[str | None, ...]:
    """A 1-D dataset of the length of its group's ``time`` dataset lies on that time.  Only
    1-D: h5netcdf refuses a variable with some axes labelled and others not."""
    shape: tuple[int, ...] = np.shape(data) if not isinstance(data, str) else ()
    group = path.rsplit("/", 1)[0]
    t = result.datasets.get(f"{group}/time")
    if len(shape) != 1 or t is None or f"{group}/time" == path or np.ndim(t.data) != 1 or \
            len(t.data) != shape[0]:
        return ()
    return (f"{group}/time",)


def _attach_scales(f: h5py.File, result: AnalysisResult) -> None:
    """Make the datasets named in ``dims`` dimension scales and attach them."""
    # a dataset another one names as its scale is an axis itself: never default-attached
    scales = {p for ds in result.datasets.values() if ds.dims for p in ds.dims if p}
    for path, ds in result.datasets.items():
        if ds.dims is not None:
            dims = ds.dims
        else:
            dims = () if path in scales else _default_dims(result, path, ds.data)
        for axis, scale_path in enumerate(dims):
            if scale_path is None:
                continue
            if scale_path not in result.datasets:
                raise ValueError(f"{path}: dimension scale {scale_path} is not in the result")
            scale = f[scale_path]
            if scale.ndim != 1 or scale.shape[0] != f[path].shape[axis]:
                raise ValueError(f"{path}: axis {axis} has length {f[path].shape[axis]}, its "
                                 f"scale {scale_path} has shape {scale.shape}")
            if not scale.is_scale:
                scale.make_scale(scale_path.rsplit("/", 1)[-1])
            if scale_path != path:
                try:
                    f[path].dims[axis].attach_scale(scale)
                except RuntimeError as exc:
                    raise RuntimeError(f"{path}: attaching {scale_path}: {exc}") from None


def read_dataset(path: str | Path, name: str) -> np.ndarray:
    with open_results(path) as f:
        return np.asarray(f[name][()])


def check_readable(path: str | Path) -> None:
    """Check a results file as ``lvdyn show`` does before listing it: read by
    :func:`open_results` (file type, format version, every object readable), then complete
    (:func:`launcher_cli.model.results_check.check_complete`: the stored config, valid
    YAML, and the analysis' top group).

    Raises
    ------
    ConfigError
        Naming the file and the problem.
    """
    with open_results(path) as f:
        check_complete(f, path)


def describe(path: str | Path) -> str:
    """A text listing of a results file: attributes, groups, datasets, shapes, units."""
    lines: list[str] = []
    with open_results(path) as f:
        lines.append(f"{path}")
        for k in ("filetype", "format_version", "tool_version", "created", "command"):
            lines.append(f"  {k}: {f.attrs.get(k, '')}")

        def visit(name: str, obj: Any) -> None:
            if isinstance(obj, h5py.Dataset):
                u = obj.attrs.get("units", "")
                ln = obj.attrs.get("long_name", "")
                dims = ""
                if obj.ndim and any(len(d) for d in obj.dims):
                    dims = " (" + ", ".join(d[0].name.rsplit("/", 1)[-1] if len(d) else "-"
                                            for d in obj.dims) + ")"
                lines.append(f"  /{name}  {obj.shape}{dims} {obj.dtype}  [{u}]  {ln}")
            else:
                extra = ", ".join(f"{k}={v}" for k, v in obj.attrs.items())
                lines.append(f"  /{name}/" + (f"  ({extra})" if extra else ""))

        if str(f.attrs.get("format_version", "")).startswith("1."):
            lines.append("  layout: format 1 (sdre-fos-sim results under /sim, one array per "
                         "quantity with units 'SI'; format 2 writes /sdre_fos)")
        if f.driver == "core":
            lines.append(f"  layout: format {f.attrs.get('format_version', '')} names, read "
                         f"as today's (the analysis' command for its file type and top "
                         f"group, {FORMAT_VERSION})")
        cfg = check_complete(f, path)
        try:
            f.visititems(visit)     # every object's attributes were listed by open_results
        except (RuntimeError, KeyError, OSError, ValueError) as exc:
            raise damaged(path, exc) from None      # ... an attribute's value, a dimension
        lines.append(f"  provenance: resolved config, {len(cfg.splitlines())} lines")
    return "\n".join(lines)
