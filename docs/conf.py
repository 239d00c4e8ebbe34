"""Sphinx configuration of the lvdyn documentation (``make docs``)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))
sys.path.insert(0, str(HERE.parent))

project = "lvdyn"
author = "the lvdyn developers"
copyright = "the lvdyn developers, MIT licence"  # noqa: A001 - Sphinx's name
try:
    from importlib.metadata import version as _version

    release = _version("lvdyn")
except Exception:  # noqa: BLE001 - docs of an uninstalled tree
    release = "0.1.0"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "numpydoc",
    "sphinxcontrib.autodoc_pydantic",
    "lvdyn_docs",
]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
html_theme = "alabaster"
html_static_path: list[str] = []
html_theme_options = {"page_width": "1180px", "sidebar_width": "240px"}

# MyST: the prose pages.  Headings get anchors so [text](page.md#anchor) links resolve.
myst_enable_extensions = ["dollarmath", "deflist"]
myst_heading_anchors = 3

# numpydoc: docstrings of the public modules; no member tables (autodoc lists them).
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()

# autodoc
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options: dict[str, object] = {}

# autodoc-pydantic: the config reference is the schema itself, field by field.
autodoc_pydantic_model_show_json = False
autodoc_pydantic_model_show_config_summary = False
autodoc_pydantic_model_show_config_member = False
autodoc_pydantic_model_show_validator_summary = False
autodoc_pydantic_model_show_validator_members = False
autodoc_pydantic_model_show_field_summary = False
autodoc_pydantic_model_member_order = "bysource"
autodoc_pydantic_model_undoc_members = True
autodoc_pydantic_model_members = True
autodoc_pydantic_model_signature_prefix = "section"
autodoc_pydantic_field_list_validators = False
autodoc_pydantic_field_show_constraints = True
autodoc_pydantic_field_show_alias = False
autodoc_pydantic_field_signature_prefix = "key"
autodoc_pydantic_field_doc_policy = "description"
autodoc_pydantic_model_hide_paramlist = True
autodoc_pydantic_model_show_field_list = False
