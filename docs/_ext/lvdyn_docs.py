"""Sphinx directives of the lvdyn docs: pages rendered from the code and the records.

``lvdyn-config-reference``
    Every model of ``launcher_cli.config.schema``, reached from ``Config`` down, in the order a
    config is written, one section per model titled with its key path; each section is the
    model's ``autopydantic_model`` entry, so the reference *is* the schema's field
    descriptions. Every field must have a description, and every numeric field a unit in
    square brackets: a field without them is a build warning (so ``make docs`` fails).
``lvdyn-benchmarks``
    One table of the JSON records in ``results/bench/*.json`` (``make bench``): name, ratio,
    target, met, agreement and the BLAS kernel when the record names it; without records, a
    note on how to make them.
"""

from __future__ import annotations

import json
import re
import typing
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util import logging
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

LOG = logging.getLogger(__name__)
ROOT = Path(__file__).resolve().parents[2]
UNIT = re.compile(r"\[[^\]]+\]")


# --- config reference -------------------------------------------------------------------

def _models_in(annotation: object) -> list[type]:
    """The pydantic models an annotation names (through Optional, list, dict, unions)."""
    from pydantic import BaseModel

    out: list[type] = []
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    for arg in typing.get_args(annotation):
        for m in _models_in(arg):
            if m not in out:
                out.append(m)
    return out


def _is_numeric(annotation: object) -> bool:
    if annotation in (int, float):
        return True
    return any(_is_numeric(a) for a in typing.get_args(annotation))


def _path_suffix(annotation: object) -> str:
    """``[i]`` for a list of models, ``.<name>`` for a dict of them, else nothing."""
    origin = typing.get_origin(annotation)
    if origin is list:
        return "[i]"
    if origin is dict:
        return ".<name>"
    for arg in typing.get_args(annotation):
        s = _path_suffix(arg)
        if s:
            return s
    return ""


def config_tree(root: type) -> list[tuple[type, list[str]]]:
    """Every model reachable from ``root``, depth first in field order, with the key paths
    at which a config holds it."""
    order: list[type] = []
    paths: dict[type, list[str]] = {}

    def visit(model: type, path: str) -> None:
        if model in paths:
            if path not in paths[model]:
                paths[model].append(path)
            return
        order.append(model)
        paths[model] = [path]
        for name, info in model.model_fields.items():
            key = info.alias or name
            for sub in _models_in(info.annotation):
                visit(sub, f"{path}.{key}{_path_suffix(info.annotation)}".lstrip("."))

    visit(root, "")
    return [(m, paths[m]) for m in order]


def undocumented_fields(models: list[type]) -> list[str]:
    """``Model.field`` of every field without a description, or numeric without a unit."""
    bad = []
    for model in models:
        for name, info in model.model_fields.items():
            d = info.description or ""
            if not d.strip():
                bad.append(f"{model.__name__}.{name}: no description")
            elif _is_numeric(info.annotation) and not UNIT.search(d):
                bad.append(f"{model.__name__}.{name}: no [unit] in its description")
    return bad


class ConfigReference(SphinxDirective):
    has_content = False
    option_spec: typing.ClassVar[dict] = {}

    def run(self) -> list[nodes.Node]:
        from launcher_cli.config import schema

        tree = config_tree(schema.Config)
        for problem in undocumented_fields([m for m, _ in tree]):
            LOG.warning("config schema: %s (launcher_cli/config/schema*.py)", problem,
                        location=(self.env.docname, self.lineno))
        lines: list[str] = []
        for model, paths in tree:
            title = "``" + (paths[0] or "(config file)") + "``"
            lines += [title, "-" * len(title), ""]
            if len(paths) > 1:
                lines += ["Also at " + ", ".join(f"``{p}``" for p in paths[1:]) + ".", ""]
            lines += [f".. autopydantic_model:: {model.__module__}.{model.__name__}", ""]
        content = StringList(lines, source="lvdyn-config-reference")
        node = nodes.section()
        node.document = self.state.document
        nested_parse_with_titles(self.state, content, node)
        return node.children


# --- benchmarks -------------------------------------------------------------------------

def _fmt(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "**no**"
    if isinstance(v, float):
        return f"{v:.3g}"
    return str(v)


def _blas(rec: dict) -> str:
    b = rec.get("blas")
    if b is None:
        return ""
    if isinstance(b, dict):
        keys = ("kernel", "architecture", "internal_api", "version", "num_threads")
        return ", ".join(f"{k} {b[k]}" for k in keys if b.get(k) not in (None, ""))
    if isinstance(b, list):
        return "; ".join(_blas({"blas": x}) for x in b)
    return str(b)


class Benchmarks(SphinxDirective):
    has_content = False
    option_spec: typing.ClassVar[dict] = {}

    def run(self) -> list[nodes.Node]:
        folder = ROOT / "results" / "bench"
        files = sorted(folder.glob("*.json"))
        for f in files:
            self.env.note_dependency(str(f))
        if not files:
            text = ("No benchmark records yet: run ``make bench`` (all benchmarks, a few "
                    "minutes to an hour on two cores; each writes "
                    "``results/bench/<name>.json``), then ``make docs`` again to see them "
                    "here.")
            para = nodes.paragraph()
            self.state.nested_parse(StringList([text]), 0, para)
            return [para]
        head = ["name", "ratio", "target", "met", "agreement", "BLAS kernel"]
        rows = []
        for f in files:
            try:
                rec = json.loads(f.read_text())
            except (OSError, ValueError) as e:
                LOG.warning("benchmark record %s: %s", f, e)
                continue
            rows.append([_fmt(rec.get("name", f.stem)), _fmt(rec.get("ratio")),
                         _fmt(rec.get("target")), _fmt(rec.get("met")),
                         _fmt(rec.get("agreement")), _blas(rec)])
        table = nodes.table()
        tgroup = nodes.tgroup(cols=len(head))
        table += tgroup
        for _ in head:
            tgroup += nodes.colspec(colwidth=1)
        thead = nodes.thead()
        tgroup += thead
        tbody = nodes.tbody()
        tgroup += tbody
        for target, cells in ((thead, head), *((tbody, r) for r in rows)):
            row = nodes.row()
            for c in cells:
                entry = nodes.entry()
                p = nodes.paragraph()
                self.state.nested_parse(StringList([c]), 0, p)
                entry += p.children or nodes.paragraph()
                row += entry
            target += row
        note = nodes.paragraph(text=f"From {len(rows)} record(s) in results/bench/.")
        return [table, note]


_RST_SPECIAL = re.compile(r"([\\|*`_])")


def _literal_field_descriptions() -> None:
    """A schema field's description is plain text (``|Re lambda|``, ``x_l``): the field
    documenter of autodoc-pydantic gets it with the characters reStructuredText would read
    as markup escaped."""
    from sphinxcontrib.autodoc_pydantic.directives.autodocumenters import (
        PydanticFieldDocumenter,
    )

    plain = PydanticFieldDocumenter._get_field_description
    if getattr(plain, "_lvdyn", False):
        return

    def escaped(self) -> str:  # noqa: ANN001
        text = plain(self)
        return _RST_SPECIAL.sub(r"\\\1", text) if isinstance(text, str) else text

    escaped._lvdyn = True  # type: ignore[attr-defined]
    PydanticFieldDocumenter._get_field_description = escaped


def setup(app):  # noqa: ANN001, ANN201 - Sphinx's extension hook
    _literal_field_descriptions()
    app.add_directive("lvdyn-config-reference", ConfigReference)
    app.add_directive("lvdyn-benchmarks", Benchmarks)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
