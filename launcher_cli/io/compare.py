"""``lvdyn compare``: what changed between two runs, dataset by dataset.

Every results file present under both folders (same relative path) is compared: every
dataset and every attribute of every group and dataset. Numbers are equal within
``|b - a| <= atol + rtol |a|`` elementwise (NaN equals NaN; complex by modulus), strings
and booleans exactly; a change of shape, a dataset or attribute present on one side only,
and a change of file type are changes. The run's provenance is not a result: the root
attributes ``created``, ``command``, ``tool_version`` and a campaign's ``resumed`` (how
many times it was continued) are listed apart, as provenance, and never make the exit
code 4 (the resolved config in ``/provenance/config_yaml`` is compared: a different config
is a change).

Runs of different format versions compare: every file is read through
:func:`~launcher_cli.model.results_files.open_results`, which reads a format-2 file under
today's names (``filter_opt.h5`` pairs with ``filter-opt.h5``, ``/filter_opt`` with
``/filter-opt``), and the root attribute ``format_version`` is provenance too (a change of
layout shows as datasets added or removed).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from launcher_cli.errors import ConfigError
from launcher_cli.io.h5 import check_readable, open_results
from launcher_cli.registry import legacy_name

__all__ = ["Change", "Comparison", "compare_runs", "compare_files", "render_comparison",
           "IGNORED_ROOT_ATTRS", "provenance_differences"]

#: root attributes that say how and when a file was made, not what it holds
IGNORED_ROOT_ATTRS = frozenset({"created", "command", "tool_version", "format_version",
                                "resumed"})
#: HDF5 dimension-scale bookkeeping: object references differ between files; the scales a
#: dataset is labelled with are compared by name instead (``@dims``)
SCALE_ATTRS = frozenset({"DIMENSION_LIST", "REFERENCE_LIST"})


@dataclass
class Change:
    file: str
    name: str                      # dataset path, or "path@attribute"
    kind: str                      # value, shape, dtype, added, removed, filetype
    detail: str
    max_abs_change: float | None = None
    max_rel_change: float | None = None
    index: list[int] | None = None
    n_changed: int | None = None
    size: int | None = None


@dataclass
class Comparison:
    a: str
    b: str
    rtol: float
    atol: float
    files: list[str] = field(default_factory=list)
    only_in_a: list[str] = field(default_factory=list)
    only_in_b: list[str] = field(default_factory=list)
    changes: list[Change] = field(default_factory=list)
    n_compared: int = 0
    provenance: list[Change] = field(default_factory=list)     # listed, never a change

    @property
    def changed(self) -> bool:
        return bool(self.changes)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["changed"] = self.changed
        d["n_datasets_compared"] = self.n_compared
        return d


def _items(f: h5py.File) -> tuple[dict[str, h5py.Dataset], dict[str, h5py.Group]]:
    ds: dict[str, h5py.Dataset] = {}
    gr: dict[str, h5py.Group] = {"/": f}

    def visit(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset):
            ds["/" + name] = obj
        elif isinstance(obj, h5py.Group):
            gr["/" + name] = obj

    f.visititems(visit)
    return ds, gr


def _decode(v: Any) -> Any:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return v


def _is_text(a: np.ndarray) -> bool:
    return a.dtype.kind in "OSU"


def _text_array(a: np.ndarray) -> np.ndarray:
    return np.vectorize(lambda x: _decode(x) if isinstance(x, bytes) else str(x),
                        otypes=[object])(a) if a.size else a.astype(object)


def _short(v: Any, n: int = 60) -> str:
    s = repr(_decode(v))
    return s if len(s) <= n else s[: n - 3] + "..."


def _compare_values(a: Any, b: Any, rtol: float, atol: float, file: str,
                    name: str) -> Change | None:
    a, b = np.asarray(a), np.asarray(b)
    if a.shape != b.shape:
        return Change(file, name, "shape", f"shape {a.shape} -> {b.shape}")
    if _is_text(a) or _is_text(b):
        if not (_is_text(a) and _is_text(b)):
            return Change(file, name, "dtype", f"dtype {a.dtype} -> {b.dtype}")
        ta, tb = _text_array(a), _text_array(b)
        diff = ta != tb
        if not np.any(diff):
            return None
        idx = np.unravel_index(int(np.argmax(diff)), diff.shape) if diff.ndim else ()
        sa, sb = str(ta[idx]), str(tb[idx])
        la, lb = sa.splitlines(), sb.splitlines()
        if len(la) > 1 or len(lb) > 1:      # multi-line (the config): first line differing
            pairs = zip(la, lb, strict=False)
            i = next((i for i, (x, y) in enumerate(pairs) if x != y), min(len(la), len(lb)))
            what = (f"line {i + 1}: {_short(la[i] if i < len(la) else '')} -> "
                    f"{_short(lb[i] if i < len(lb) else '')}")
        else:
            what = f"{_short(sa)} -> {_short(sb)}"
        return Change(file, name, "value", what,
                      index=[int(i) for i in idx], n_changed=int(np.sum(diff)),
                      size=int(a.size))
    if a.dtype.kind == "b" or b.dtype.kind == "b" or a.dtype.kind not in "biufc" \
            or b.dtype.kind not in "biufc":
        if a.dtype.kind in "biufc" and b.dtype.kind in "biufc":
            diff = a.astype(bool) != b.astype(bool) if a.dtype.kind == b.dtype.kind == "b" \
                else a != b
        else:
            diff = np.asarray(a.tobytes() != b.tobytes())
        if not np.any(diff):
            return None
        idx = np.unravel_index(int(np.argmax(diff)), diff.shape) if diff.ndim else ()
        return Change(file, name, "value", f"{_short(a[idx])} -> {_short(b[idx])}",
                      index=[int(i) for i in idx], n_changed=int(np.sum(diff)),
                      size=int(a.size))
    fa = a.astype(complex if "c" in (a.dtype.kind, b.dtype.kind) else float)
    fb = b.astype(fa.dtype)
    nan_a, nan_b = np.isnan(fa), np.isnan(fb)
    with np.errstate(invalid="ignore", over="ignore"):
        d = np.abs(fb - fa)
        same_inf = np.isinf(fa) & (fa == fb)
        d = np.where(same_inf, 0.0, d)
        tol = atol + rtol * np.abs(fa)
        bad = (nan_a != nan_b) | (~nan_a & ~nan_b & ~(d <= tol))
    if not np.any(bad):
        return None
    n = int(np.sum(bad))
    dd = np.where(bad & ~nan_a & ~nan_b, d, -1.0)
    if np.any(dd >= 0):
        k = int(np.nanargmax(np.where(np.isnan(dd), np.inf, dd)))
    else:
        k = int(np.argmax(bad))
    idx = np.unravel_index(k, bad.shape) if bad.ndim else ()
    va, vb = fa[idx], fb[idx]
    dk = float(d[idx]) if np.isfinite(d[idx]) else float("inf")
    if np.isnan(va) or np.isnan(vb):
        dk = float("nan")
    rel = dk / abs(va) if np.isfinite(dk) and va != 0 else None
    return Change(file, name, "value",
                  f"{_fmt(va)} -> {_fmt(vb)} ({n} of {a.size} beyond tolerance)",
                  max_abs_change=None if np.isnan(dk) else dk,
                  max_rel_change=None if rel is None or not np.isfinite(rel) else float(rel),
                  index=[int(i) for i in idx], n_changed=n, size=int(a.size))


def _fmt(v: Any) -> str:
    if isinstance(v, complex | np.complexfloating):
        return f"{complex(v):.6g}"
    return f"{float(v):.9g}"


def _compare_attrs(oa: Any, ob: Any, where: str, file: str, rtol: float, atol: float,
                   ignore: frozenset[str]) -> list[Change]:
    out = []
    ka, kb = set(oa.attrs) - ignore, set(ob.attrs) - ignore
    for k in sorted(ka - kb):
        out.append(Change(file, f"{where}@{k}", "removed", "attribute only in A"))
    for k in sorted(kb - ka):
        out.append(Change(file, f"{where}@{k}", "added", "attribute only in B"))
    for k in sorted(ka & kb):
        c = _compare_values(oa.attrs[k], ob.attrs[k], rtol, atol, file, f"{where}@{k}")
        if c is not None:
            out.append(c)
    return out


def _dim_names(ds: Any) -> list[list[str]]:
    """The names of the dimension scales attached to each axis of a dataset."""
    return [[str(sc.name) for sc in d.values()] for d in ds.dims] if ds.ndim else []


def compare_files(pa: Path, pb: Path, rtol: float, atol: float,
                  label: str | None = None) -> tuple[list[Change], int]:
    """Changes from ``pa`` to ``pb`` and the number of datasets compared. ConfigError if
    either is not an lvdyn results file."""
    label = label or pb.name
    for p in (pa, pb):
        check_readable(p)
    with open_results(pa) as fa, open_results(pb) as fb:
        out: list[Change] = []
        if fa.attrs["filetype"] != fb.attrs["filetype"]:
            return [Change(label, "/", "filetype",
                           f"{_decode(fa.attrs['filetype'])} -> "
                           f"{_decode(fb.attrs['filetype'])}")], 0
        da, ga = _items(fa)
        db, gb = _items(fb)
        for n in sorted(set(da) - set(db)):
            out.append(Change(label, n, "removed", f"dataset only in A, shape {da[n].shape}"))
        for n in sorted(set(db) - set(da)):
            out.append(Change(label, n, "added", f"dataset only in B, shape {db[n].shape}"))
        for n in sorted(set(ga) - set(gb)):
            out.append(Change(label, n, "removed", "group only in A"))
        for n in sorted(set(gb) - set(ga)):
            out.append(Change(label, n, "added", "group only in B"))
        common = sorted(set(da) & set(db))
        for n in common:
            c = _compare_values(da[n][()], db[n][()], rtol, atol, label, n)
            if c is not None:
                out.append(c)
            out += _compare_attrs(da[n], db[n], n, label, rtol, atol, SCALE_ATTRS)
            dims_a, dims_b = _dim_names(da[n]), _dim_names(db[n])
            if dims_a != dims_b:
                out.append(Change(label, f"{n}@dims", "value", f"{dims_a} -> {dims_b}"))
        for n in sorted(set(ga) & set(gb)):
            out += _compare_attrs(ga[n], gb[n], n, label, rtol, atol,
                                  IGNORED_ROOT_ATTRS if n == "/" else frozenset())
    return out, len(common)


def _current_name(rel: Path) -> str:
    """A results file's relative path under today's name: a format-2 file name
    (``filter_opt.h5``, ``sdre_fos_campaign.h5``) as the analysis' command names it."""
    stem = rel.stem
    suffix = "_campaign" if stem.endswith("_campaign") else ""
    new = legacy_name(stem.removesuffix(suffix))
    return str(rel.with_name(f"{new}{suffix}.h5") if new else rel)


def provenance_differences(pa: Path, pb: Path, label: str) -> list[Change]:
    """The differences of the provenance-only root attributes (``IGNORED_ROOT_ATTRS``),
    kind ``provenance``: listed by ``lvdyn compare``, never counted as a change."""
    out = []
    with open_results(pa) as fa, open_results(pb) as fb:
        for k in sorted(IGNORED_ROOT_ATTRS & (set(fa.attrs) | set(fb.attrs))):
            va = _decode(fa.attrs[k]) if k in fa.attrs else None
            vb = _decode(fb.attrs[k]) if k in fb.attrs else None
            if k in ("created", "command"):
                continue            # differ between any two runs: not worth a line
            if va is None or vb is None or str(va) != str(vb):
                out.append(Change(label, f"/@{k}", "provenance",
                                  f"{_short(va)} -> {_short(vb)}"))
    return out


def _results_files(root: Path) -> dict[str, Path]:
    return {_current_name(p.relative_to(root)): p for p in sorted(root.rglob("*.h5"))
            if not any(s.startswith(".") for s in p.relative_to(root).parts)}


def compare_runs(a: Path, b: Path, rtol: float = 1e-6, atol: float = 1e-9) -> Comparison:
    """Compare two results folders (or two results files)."""
    a, b = Path(a), Path(b)
    if rtol < 0 or atol < 0 or not (np.isfinite(rtol) and np.isfinite(atol)):
        raise ConfigError(f"--rtol {rtol} / --atol {atol}: tolerances must be finite and >= 0")
    for p in (a, b):
        if not p.exists():
            raise ConfigError(f"{p}: no such results directory or file")
    cmp = Comparison(str(a), str(b), rtol, atol)
    if a.is_file() and b.is_file():
        cmp.files = [b.name]
        cmp.changes, cmp.n_compared = compare_files(a, b, rtol, atol, b.name)
        cmp.provenance = provenance_differences(a, b, b.name)
        return cmp
    if a.is_file() != b.is_file():
        raise ConfigError(f"{a}, {b}: give two results directories or two results files")
    fa, fb = _results_files(a), _results_files(b)
    cmp.only_in_a = sorted(set(fa) - set(fb))
    cmp.only_in_b = sorted(set(fb) - set(fa))
    cmp.files = sorted(set(fa) & set(fb))
    if not cmp.files:
        raise ConfigError(f"{a} and {b} have no results file (.h5, same relative path) in "
                          "common")
    for rel in cmp.files:
        ch, n = compare_files(fa[rel], fb[rel], rtol, atol, rel)
        cmp.changes += ch
        cmp.n_compared += n
        cmp.provenance += provenance_differences(fa[rel], fb[rel], rel)
    return cmp


def render_comparison(cmp: Comparison, console: Any, as_json: bool = False) -> None:
    """Print the comparison: a rich table of the changes, or JSON."""
    import json

    if as_json:
        console.print_json(json.dumps(_json_safe(cmp.to_dict())))
        return
    from rich.table import Table

    console.print(f"compared {len(cmp.files)} results file(s), {cmp.n_compared} datasets "
                  f"(rtol {cmp.rtol:g}, atol {cmp.atol:g})")
    for side, files in (("A", cmp.only_in_a), ("B", cmp.only_in_b)):
        if files:
            console.print(f"only in {side} (not compared): {', '.join(files)}")
    for c in cmp.provenance:
        console.print(f"provenance only (not a change): {c.file} {c.name}: {c.detail}",
                      markup=False)
    if not cmp.changes:
        console.print("no change beyond tolerance")
        return
    from rich import box

    t = Table(title=f"{len(cmp.changes)} change(s) beyond tolerance", box=box.SIMPLE,
              title_justify="left")
    for h in ("file", "dataset", "kind", "largest change", "rel.", "at", "A -> B"):
        t.add_column(h, overflow="fold")
    for c in cmp.changes:
        t.add_row(c.file, c.name, c.kind,
                  "" if c.max_abs_change is None else f"{c.max_abs_change:.3g}",
                  "" if c.max_rel_change is None else f"{c.max_rel_change:.3g}",
                  "" if not c.index else str(c.index), c.detail)
    # CI logs are not terminals: do not fold the table into 80 columns there
    if not console.is_terminal:
        from rich.console import Console

        console = Console(highlight=False, width=max(console.width, 200))
    console.print(t)


def _json_safe(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_json_safe(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj
