"""The one reader of lvdyn results files (``lvdyn show``, ``report``, ``compare``,
``--trajectory``): :func:`open_results` checks the file type and format version, and that
every object reads (:func:`launcher_cli.model.results_check.check_objects`).

Files of format 2 and older spelled some analyses differently from their command
(``filter_opt.h5`` holding ``/filter_opt``, ``hopf.h5``, ``/sdre_fos`` in
``sdre-fos-sim.h5``, the registry's ``legacy`` names): such a file is opened as an
in-memory copy under today's names (file type ``lvdyn/<command>``, top group
``/<command>``), so every reader sees one layout.  Read with h5py here: the model layer
does not use ``io``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py

from launcher_cli.errors import ConfigError
from launcher_cli.model.results_check import check_objects
from launcher_cli.registry import ANALYSES, legacy_name

__all__ = ["open_results", "legacy_renames", "READABLE_MAJORS", "LEGACY_MAJORS"]


#: Major format versions of a results file this lvdyn reads (``lvdyn show``, ``report``,
#: ``compare`` and the flight-condition reader alike: :func:`open_results`).
READABLE_MAJORS = ("1", "2", "3")
#: Major format versions whose files may use the former spellings (``registry.legacy``)
LEGACY_MAJORS = ("1", "2")


def open_results(path: str | Path, subcommand: str | None = None) -> h5py.File:
    """Open a results file for reading, checking its file type and format version.

    Parameters
    ----------
    path : str or pathlib.Path
        The results file.
    subcommand : str, optional
        The analysis it must come from (filetype ``lvdyn/<subcommand>``); any lvdyn
        results file when None.

    Returns
    -------
    h5py.File
        Open for reading; the caller closes it.  A missing, non-HDF5, foreign,
        unreadable-version or damaged file (an object that cannot be read:
        :func:`launcher_cli.model.results_check.check_objects`) is a :class:`ConfigError`
        naming the path.
    """
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: file not found")
    if p.is_dir():
        raise ConfigError(f"{p}: is a directory, not a results file")
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        if _has_hdf5_signature(p):
            why = " ".join(str(exc).split())
            raise ConfigError(f"{p}: an HDF5 file that cannot be opened: truncated or "
                              f"corrupted ({why}); re-run the analysis that wrote it") \
                from None
        raise ConfigError(f"{p}: not an HDF5 file (lvdyn results files are HDF5, e.g. "
                          "results/launcher/modes.h5)") from None
    ft = str(f.attrs.get("filetype", ""))
    if not ft.startswith("lvdyn/"):
        f.close()
        raise ConfigError(f"{p}: not an lvdyn{' ' + subcommand if subcommand else ''} "
                          f"results file (filetype '{ft}')")
    version = f.attrs.get("format_version")
    major = str(version if version is not None else "0").split(".")[0]
    if major not in READABLE_MAJORS:
        f.close()               # the version read before: a closed file has no attributes
        raise ConfigError(f"{p}: format version {version} is not "
                          f"readable by this lvdyn (reads {', '.join(READABLE_MAJORS)}.x)")
    try:
        check_objects(f, p)         # a damaged inside: bad input naming the file
    except ConfigError:
        f.close()
        raise
    if major in LEGACY_MAJORS:
        filetype, renames = legacy_renames(ft, list(f))
        if filetype != ft or renames:
            try:
                translated = _translated(f, p, filetype, renames)
            finally:
                f.close()
            f, ft = translated, filetype
    if subcommand and ft != f"lvdyn/{subcommand}":
        f.close()
        raise ConfigError(f"{p}: not an lvdyn {subcommand} results file (filetype '{ft}')")
    return f


def legacy_renames(filetype: str, top: list[str]) -> tuple[str, dict[str, str]]:
    """Today's file type of a format-2 (or older) file type, and its top groups to rename.

    Parameters
    ----------
    filetype : str
        The file's ``filetype`` attribute, e.g. ``lvdyn/filter_opt`` or
        ``lvdyn/sdre_fos_campaign``.
    top : list of str
        The names of the file's top-level groups and datasets.

    Returns
    -------
    tuple
        The file type under the analysis' command name (``lvdyn/filter-opt``) and
        ``{old top group: new top group}`` (``{"/filter_opt": "/filter-opt"}``); the
        file type unchanged and ``{}`` when nothing was spelled differently.
    """
    base = filetype.removeprefix("lvdyn/")
    suffix = "_campaign" if base.endswith("_campaign") else ""
    base = base.removesuffix(suffix)
    name = legacy_name(base) or base
    renames = {f"/{old}": f"/{a.name}" for a in ANALYSES if a.name == name
               for old in a.legacy if old in top}
    return f"lvdyn/{name}{suffix}", renames


def _translated(f: h5py.File, path: Path, filetype: str, renames: dict[str, str]
                ) -> h5py.File:
    """An in-memory copy of ``f`` with the file type and top groups renamed: every group,
    dataset and attribute (a path of the file named in a text attribute, e.g. a
    ``long_name`` "units in /filter_opt/...", renamed too), and the dimension scales attached
    again by their new paths (a copied HDF5 object reference would still point into
    ``f``)."""
    def new(name: str) -> str:
        top, _, rest = ("/" + name.lstrip("/")).partition("/")[2].partition("/")
        head = renames.get(f"/{top}", f"/{top}")
        return head + (f"/{rest}" if rest else "")

    scale_attrs = ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME")   # made anew below
    mem = h5py.File(f"lvdyn-legacy-{id(f)}-{path.name}", "w", driver="core",
                    backing_store=False)

    def copy_attrs(src: Any, dst: Any) -> None:
        for k in src.attrs:
            if k in scale_attrs:
                continue
            value = filetype if (src.name == "/" and k == "filetype") else src.attrs[k]
            if isinstance(value, str | bytes):   # a text naming a path of the file itself
                text = value.decode() if isinstance(value, bytes) else value
                for old, new_group in renames.items():
                    text = text.replace(f"{old}/", f"{new_group}/")
                changed = text != (value.decode() if isinstance(value, bytes) else value)
                value = text.encode() if isinstance(value, bytes) else text
                if changed:                      # longer: a fixed-length string cannot hold it
                    dst.attrs[k] = value
                    continue
            dst.attrs.create(k, data=value, dtype=src.attrs.get_id(k).dtype)

    datasets: list[h5py.Dataset] = []

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            dst = mem.create_dataset(new(name), data=obj[()], dtype=obj.dtype)
            datasets.append(obj)
        else:
            dst = mem.require_group(new(name))
        copy_attrs(obj, dst)

    copy_attrs(f, mem)
    f.visititems(visit)
    for ds in datasets:
        if ds.is_scale:
            name = h5py.h5ds.get_scale_name(ds.id)
            mem[new(ds.name)].make_scale(name.decode() if name else "")
    for ds in datasets:
        if "DIMENSION_LIST" not in ds.attrs:
            continue
        for axis, dim in enumerate(ds.dims):
            for scale in dim.values():
                mem[new(ds.name)].dims[axis].attach_scale(mem[new(scale.name)])
    return mem


_HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def _has_hdf5_signature(p: Path) -> bool:
    """The file begins with HDF5's signature (its superblock at offset 0, as h5py writes)."""
    try:
        with open(p, "rb") as fh:
            return fh.read(8) == _HDF5_SIGNATURE
    except OSError:
        return False
