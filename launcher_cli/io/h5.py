"""Results files: one HDF5 file per run, written atomically.

Root attributes: ``filetype`` ("lvdyn/<subcommand>"), ``format_version``, ``tool_version``,
``created`` (ISO 8601 UTC), ``command``.  ``/provenance/config_yaml`` holds the resolved
config.  Every numeric dataset has ``units`` (UDUNITS) and ``long_name`` attributes.
"""

from __future__ import annotations

import datetime as _dt
import os
import tempfile
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from launcher_cli import __version__
from launcher_cli.analyses.common import AnalysisResult
from launcher_cli.errors import ConfigError

__all__ = ["FORMAT_VERSION", "write_results", "describe", "read_dataset", "open_results"]

FORMAT_VERSION = "1.0"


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
    """Write ``<out_dir>/<subcommand>.h5`` through a temporary file and an atomic rename,
    then the result's text ``files`` beside it (each the same way)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    final = out_dir / f"{result.subcommand}.h5"
    fd, tmp = tempfile.mkstemp(prefix=f".{result.subcommand}.", suffix=".h5.tmp", dir=out_dir)
    os.close(fd)
    try:
        with h5py.File(tmp, "w") as f:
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
            for path, attrs in result.attributes.items():
                obj = f.require_group(path) if path not in f else f[path]
                for k, v in attrs.items():
                    obj.attrs[k] = v
        os.replace(tmp, final)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    for name, text in result.files.items():       # e.g. filter-opt's filters.yaml
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out_dir)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, out_dir / name)
    return final


def open_results(path: str | Path, subcommand: str | None = None) -> h5py.File:
    """Open a results file for reading, checking its file type and format version."""
    p = Path(path)
    try:
        f = h5py.File(p, "r")
    except (OSError, FileNotFoundError) as exc:
        raise ConfigError(f"{p}: not a readable HDF5 file ({exc})") from None
    ft = str(f.attrs.get("filetype", ""))
    if not ft.startswith("lvdyn/") or (subcommand and ft != f"lvdyn/{subcommand}"):
        f.close()
        raise ConfigError(f"{p}: not an lvdyn{' ' + subcommand if subcommand else ''} "
                          f"results file (filetype '{ft}')")
    major = str(f.attrs.get("format_version", "0")).split(".")[0]
    if major != FORMAT_VERSION.split(".")[0]:
        f.close()
        raise ConfigError(f"{p}: format version {f.attrs.get('format_version')} is not "
                          f"readable by this lvdyn (reads {FORMAT_VERSION})")
    return f


def read_dataset(path: str | Path, name: str) -> np.ndarray:
    with open_results(path) as f:
        return np.asarray(f[name][()])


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
                lines.append(f"  /{name}  {obj.shape} {obj.dtype}  [{u}]  {ln}")
            else:
                extra = ", ".join(f"{k}={v}" for k, v in obj.attrs.items())
                lines.append(f"  /{name}/" + (f"  ({extra})" if extra else ""))

        f.visititems(visit)
        cfg = f["/provenance/config_yaml"][()]
        cfg = cfg.decode() if isinstance(cfg, bytes) else str(cfg)
        lines.append(f"  provenance: resolved config, {len(cfg.splitlines())} lines")
    return "\n".join(lines)
