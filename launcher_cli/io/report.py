"""``lvdyn report``: one self-contained HTML page from the HDF5 results files under a folder.

The page is built from the results files alone (their datasets, attributes and the resolved
config in ``/provenance/config_yaml``): nothing is recomputed, so results made elsewhere
(a cluster, last week's run) can be reported. Plots are re-drawn from the datasets with
matplotlib and embedded as PNG data URIs; the page is rendered by Jinja2 templates
(``launcher_cli/io/templates``). A summary of every requirement verdict comes first; then a
section per analysis, one subsection per results file, each stating its config file, tool
version, command and creation time. An analysis with no results file gets one line.

``build_report`` also returns the summary (key numbers and verdicts) that ``lvdyn report
--summary`` writes as JSON for CI logs.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import shlex
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from launcher_cli import __version__
from launcher_cli.errors import ConfigError, LvdynError
from launcher_cli.model.results_check import trajectory_arrays
from launcher_cli.model.results_files import open_results
from launcher_cli.registry import ANALYSES as REGISTRY
from launcher_cli.registry import resolve

__all__ = ["ANALYSES", "Verdict", "Table", "Figure", "Section", "build_report",
           "write_report", "find_results", "command_config"]


@dataclass
class Verdict:
    """One requirement checked against one results file. ``passed`` None: not applicable."""

    analysis: str
    config: str
    requirement: str
    criterion: str
    passed: bool | None
    worst: str = ""
    where: str = ""
    value: float | None = None


@dataclass
class Table:
    caption: str
    header: list[str]
    rows: list[list[str]]
    row_class: list[str] = field(default_factory=list)   # "", "pass" or "fail" per row


@dataclass
class Figure:
    caption: str
    uri: str                                            # data:image/png;base64,...


@dataclass
class Section:
    """What the report shows of one results file."""

    kind: str
    config: str                                         # results subfolder (config stem)
    path: str                                           # the file, relative to the root
    provenance: dict[str, str] = field(default_factory=dict)
    config_yaml: str = ""
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    verdicts: list[Verdict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    key_numbers: dict[str, Any] = field(default_factory=dict)
    error: str = ""


#: (kind, title, results file name): the report's sections, in order, one per row of the
#: table of analyses (:mod:`launcher_cli.registry`); ``kind`` is the analysis' name, its
#: results file's type without the ``lvdyn/`` prefix.
ANALYSES = [(a.name, a.title, a.results_file) for a in REGISTRY]
_TITLES = {k: t for k, t, _ in ANALYSES}


def _text(v: Any) -> str:
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, np.ndarray) and v.shape == ():
        return _text(v[()])
    return str(v)


def command_config(command: str) -> str:
    """The config file named in a recorded ``lvdyn SUB CONFIG [options]`` command line."""
    try:
        words = shlex.split(command)
    except ValueError:
        words = command.split()
    takes_value = {"--out", "--set", "--plot-format"}
    skip = False
    for w in words[2:]:
        if skip:
            skip = False
        elif w in takes_value:
            skip = True
        elif not w.startswith("-"):
            return w
    return ""


def _kind(f: h5py.File) -> str:
    return _text(f.attrs.get("filetype", "")).removeprefix("lvdyn/")


def _readers() -> dict[str, Any]:
    """Each analysis' report section builder, by kind (the registry's ``report``)."""
    return {a.name: resolve(a.report) for a in REGISTRY}


_KIND_OF_FILE = {fname: kind for kind, _, fname in ANALYSES}


def untrusted_reason(path: Path) -> str | None:
    """Why this results file cannot be trusted, or None when it can: the checks of ``lvdyn
    show`` (:func:`launcher_cli.io.h5.check_readable`: a readable lvdyn file of a format
    version this lvdyn reads, every object readable, the stored config there and valid
    YAML, the analysis' top group there), a file named as an analysis' results
    (``trajectory.h5``) that holds that analysis' results, and for a trajectory file the
    checks of ``--trajectory`` (:func:`launcher_cli.model.results_check.trajectory_arrays`:
    its histories there, finite, on an increasing time)."""
    from launcher_cli.io.h5 import check_readable

    try:
        check_readable(path)
        with open_results(path) as f:
            kind = _kind(f)
            named = _KIND_OF_FILE.get(path.name)
            if named is not None and kind != named:
                return (f"named {path.name} (the {named} results file) but tagged "
                        f"'lvdyn/{kind}'")
            if kind == "trajectory":
                trajectory_arrays(f, path)
    except LvdynError as exc:
        return str(exc).removeprefix(f"{path}: ")
    except (OSError, RuntimeError) as exc:
        return f"cannot be read ({' '.join(str(exc).split())})"
    return None


def find_results(root: Path) -> tuple[list[Path], list[str]]:
    """Every lvdyn results file under ``root`` (sorted), and one line per skipped file (not
    HDF5, or not lvdyn's).  A file tagged as lvdyn's, or any file with an analysis' results
    name (``trajectory.h5``: unreadable, foreign or damaged), is found: when it cannot be
    trusted its section names the failure (:func:`untrusted_reason`)."""
    found, skipped = [], []
    for p in sorted(root.rglob("*.h5")):
        if any(part.startswith(".") for part in p.relative_to(root).parts):
            continue
        if p.name in _KIND_OF_FILE:
            found.append(p)
            continue
        try:
            with h5py.File(p, "r") as f:
                ok = _text(f.attrs.get("filetype", "")).startswith("lvdyn/")
        except OSError as exc:
            skipped.append(f"{p.relative_to(root)}: not a readable HDF5 file ({exc})")
            continue
        if ok:
            found.append(p)
        else:
            skipped.append(f"{p.relative_to(root)}: not an lvdyn results file")
    return found, skipped


def _read_section(path: Path, root: Path) -> Section:
    rel = path.relative_to(root)
    config = str(rel.parent) if str(rel.parent) != "." else path.stem
    why = untrusted_reason(path)
    if why is not None:
        kind = _KIND_OF_FILE.get(path.name, "")
        if not kind:
            try:
                with h5py.File(path, "r") as f:
                    kind = _kind(f)
            except (OSError, RuntimeError):
                pass
        return Section(kind=kind or path.stem, config=config, path=str(rel),
                       provenance={"results file": str(rel)},
                       error=f"not trusted: {why}")
    with open_results(path) as f:
        kind = _kind(f)
        sec = Section(kind=kind, config=config, path=str(rel))
        cmd = _text(f.attrs.get("command", ""))
        sec.provenance = {
            "config file": command_config(cmd) or "(not recorded)",
            "tool version": _text(f.attrs.get("tool_version", "")),
            "command": cmd,
            "created": _text(f.attrs.get("created", "")),
            "results file": str(rel),
            "format version": _text(f.attrs.get("format_version", "")),
        }
        sec.config_yaml = _text(f["/provenance/config_yaml"][()])
        reader = _readers().get(kind)
        if reader is None:
            sec.notes.append(f"no report section for filetype 'lvdyn/{kind}'; "
                             f"`lvdyn show {rel}` lists its datasets")
            return sec
        try:
            reader(f, sec)
        except (KeyError, ValueError, IndexError, TypeError, OSError, RuntimeError,
                LvdynError) as exc:
            # a file show reads whose results are not in the documented layout: no
            # verdict from it, a named failure
            sec.verdicts = []
            sec.error = f"not trusted: its results cannot be read ({type(exc).__name__}: {exc})"
    return sec


def build_report(root: Path) -> tuple[str, dict[str, Any]]:
    """The HTML page and the summary (key numbers and verdicts) of the results under root."""
    from jinja2 import Environment, PackageLoader, StrictUndefined, select_autoescape

    root = Path(root)
    if not root.is_dir():
        raise ConfigError(f"{root}: no such results directory" if not root.exists()
                          else f"{root}: not a directory (lvdyn report takes the folder)")
    paths, skipped = find_results(root)
    sections = [_read_section(p, root) for p in paths]
    by_kind: dict[str, list[Section]] = {}
    for s in sections:
        by_kind.setdefault(s.kind, []).append(s)
    groups = []
    for kind, title, fname in ANALYSES:
        groups.append({"kind": kind, "title": title, "file": fname,
                       "sections": by_kind.pop(kind, [])})
    for kind, secs in sorted(by_kind.items()):
        groups.append({"kind": kind, "title": f"Other results: lvdyn/{kind}", "file": "",
                       "sections": secs})
    order = {k: i for i, (k, _, _) in enumerate(ANALYSES)}
    verdicts = sorted((v for s in sections for v in s.verdicts),
                      key=lambda v: (order.get(v.analysis, len(order)), v.config))
    applicable = [v for v in verdicts if v.passed is not None]
    n_fail = sum(1 for v in applicable if not v.passed)
    failures = [f"{s.path}: {s.error}" for s in sections if s.error]
    created = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    env = Environment(loader=PackageLoader("launcher_cli.io", "templates"),
                      autoescape=select_autoescape(["html", "j2"], default=True),
                      undefined=StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    html = env.get_template("report.html.j2").render(
        root=str(root), created=created, version=__version__, groups=groups,
        verdicts=verdicts, n_pass=len(applicable) - n_fail, n_fail=n_fail,
        n_na=len(verdicts) - len(applicable), skipped=skipped,
        missing=[g["title"] for g in groups if not g["sections"]])
    summary = {
        "results_dir": str(root),
        "tool_version": __version__,
        "created": created,
        "all_passed": (n_fail == 0 and not failures) if applicable or failures else None,
        "n_passed": len(applicable) - n_fail,
        "n_failed": n_fail,
        "verdicts": [_clean(asdict(v)) for v in verdicts],
        "results": {s.path: _clean({"analysis": s.kind, "config": s.config,
                                    **{k.replace(" ", "_"): v
                                       for k, v in s.provenance.items()},
                                    "error": s.error or None,
                                    "key_numbers": s.key_numbers})
                    for s in sections},
        "not_run": [g["kind"] for g in groups if not g["sections"]],
        "skipped": skipped,
        "failures": failures,
    }
    return html, summary


def _clean(obj: Any) -> Any:
    """JSON-safe: numpy scalars to Python, NaN and inf to None."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(float(obj)) else None
    return obj


def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(tmp, 0o666 & ~umask)       # mkstemp's 0600 would keep the page private
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_report(root: Path, out: Path | None = None,
                 summary: Path | None = None) -> tuple[Path, dict[str, Any]]:
    """Write the page to ``out`` (default ``<root>/report/index.html``) and, if asked, the
    summary JSON; both atomically. Returns the page's path and the summary."""
    root = Path(root)
    html, summ = build_report(root)
    out = Path(out) if out is not None else root / "report" / "index.html"
    _write_atomic(out, html)
    summ["report"] = str(out)
    if summary is not None:
        _write_atomic(Path(summary), json.dumps(summ, indent=2) + "\n")
    return out, summ
