"""Config layer: YAML loading with locations, the typed schema, physical checks."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from launcher_cli.config.checks import physical_problems
from launcher_cli.config.loader import Locations, _join, apply_overrides, load_yaml_tree
from launcher_cli.config.schema import Config
from launcher_cli.errors import ConfigError

__all__ = ["LoadedConfig", "load_config", "Config"]


@dataclass(frozen=True)
class LoadedConfig:
    """A validated config with where it came from."""

    config: Config
    path: Path
    locations: Locations

    @property
    def stem(self) -> str:
        return self.path.stem

    def resolved_yaml(self) -> str:
        """The fully defaulted config, includes inlined (what a results file stores)."""
        return yaml.safe_dump(self.config.model_dump(mode="json"), sort_keys=False,
                              width=1_000_000)   # no folding: long values stay on one line

    def where(self, *path: str | int) -> str:
        return self.locations.describe(tuple(path))


# |x| above this (in SI units) is no physical input and overflows the models' products
MAX_MAGNITUDE = 1e20
_TYPE_ERRORS = {"int_type", "float_type", "bool_type", "string_type", "list_type",
                "dict_type", "model_type", "int_from_float", "literal_error"}


def _describe_input(v: object) -> str:
    kind = {bool: "a boolean", str: "a string", int: "an integer", float: "a number",
            list: "a list", dict: "a mapping", type(None): "null"}.get(type(v), type(v).__name__)
    text = repr(v) if not isinstance(v, bool) else str(v).lower()
    if len(text) > 60:
        text = text[:57] + "..."
    return f"got {text}, {kind}"


def _union_noise(errors: list, e: Any) -> bool:
    """A union member's type mismatch next to a real error of another member for the same
    value (a thrust table: 'not a number' beside 'not monotonic') only misleads.  Pydantic
    puts the member's tag (e.g. 'constrained-float') at the end of such a location."""
    if e["type"] not in _TYPE_ERRORS or len(e["loc"]) < 2:
        return False
    tag, loc = e["loc"][-1], e["loc"][:-1]
    if not isinstance(tag, str) or not ("-" in tag or "[" in tag or tag in ("float", "int")):
        return False
    return any(o is not e and len(o["loc"]) > len(loc) + 1 and o["loc"][:len(loc)] == loc
               and o["loc"][len(loc)] != tag and o["type"] not in _TYPE_ERRORS
               for o in errors)


def _magnitude_problems(tree: object, path: tuple, locs: Locations) -> list[str]:
    out: list[str] = []
    if isinstance(tree, dict):
        for k, v in tree.items():
            out += _magnitude_problems(v, path + (k,), locs)
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            out += _magnitude_problems(v, path + (i,), locs)
    elif isinstance(tree, (int, float)) and not isinstance(tree, bool):
        if math.isfinite(tree) and abs(tree) > MAX_MAGNITUDE:
            out.append(f"{locs.describe(path)}: {_join(path)}: {tree:g} is out of range: lvdyn "
                       f"accepts |value| <= {MAX_MAGNITUDE:g} in SI units (the models' "
                       "products would overflow); check the unit of the key")
    return out


def _fmt_pydantic(err: ValidationError, locs: Locations) -> list[str]:
    out = []
    errors = err.errors()
    for e in errors:
        if _union_noise(errors, e):
            continue
        loc = tuple(x for x in e["loc"] if not (isinstance(x, str) and x.startswith("function")))
        # pydantic puts the union member tag into loc for unions; drop type names
        loc = tuple(x for x in loc if not (isinstance(x, str) and x in
                                           ("ThrustTable", "float", "constrained-float")))
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (misspelt?)"
        elif e["type"] == "finite_number":
            msg = "must be a finite number (no inf or nan)"
        elif e["type"] in _TYPE_ERRORS and "input" in e:
            msg = f"{msg} ({_describe_input(e['input'])})"
        out.append(f"{locs.describe(loc)}: {_join(loc) or '<top level>'}: {msg}")
    return out


def load_config(path: str | Path, overrides: list[str] | None = None) -> LoadedConfig:
    """Read, override, validate and check a config; raise ``ConfigError`` listing every problem."""
    path = Path(path)
    tree, locs = load_yaml_tree(path)
    apply_overrides(tree, list(overrides or []), locs)
    too_big = _magnitude_problems(tree, (), locs)
    if too_big:
        raise ConfigError(too_big)
    try:
        cfg = Config.model_validate(tree)
    except ValidationError as err:
        raise ConfigError(_fmt_pydantic(err, locs)) from None
    problems = physical_problems(cfg)
    if problems:
        raise ConfigError([f"{locs.describe(p)}: {_join(p)}: {m}" for p, m in problems])
    return LoadedConfig(cfg, path, locs)
