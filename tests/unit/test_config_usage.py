"""Every config key is read by some analysis, or listed as unread and warned about."""

from __future__ import annotations

import re

from pydantic import BaseModel

from launcher_cli.config import schema
from launcher_cli.config.usage import NOT_READ

from ..conftest import ROOT

PKG = ROOT / "launcher_cli"


def test_every_schema_field_is_read_or_listed_as_unread():
    """Static check: each field name appears as an attribute read (``.name``) somewhere in
    the package outside the schema, or its key is in ``config.usage.NOT_READ``."""
    src = "\n".join(p.read_text() for p in PKG.rglob("*.py")
                    if p.name not in ("schema.py", "usage.py"))
    listed = {k[-1] for k in NOT_READ}
    missing = []
    for name in dir(schema):
        cls = getattr(schema, name)
        if isinstance(cls, type) and issubclass(cls, BaseModel) and cls is not BaseModel:
            for f in cls.model_fields:
                if f in listed:
                    continue
                if not re.search(r"\." + re.escape(f) + r"\b", src):
                    missing.append(f"{cls.__name__}.{f}")
    assert not missing, f"config keys no code reads: {missing}"
