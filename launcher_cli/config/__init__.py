"""Config layer: YAML loading with locations, the typed schema, physical checks."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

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
        return yaml.safe_dump(self.config.model_dump(mode="json"), sort_keys=False)

    def where(self, *path: str | int) -> str:
        return self.locations.describe(tuple(path))


def _fmt_pydantic(err: ValidationError, locs: Locations) -> list[str]:
    out = []
    for e in err.errors():
        loc = tuple(x for x in e["loc"] if not (isinstance(x, str) and x.startswith("function")))
        # pydantic puts the union member tag into loc for unions; drop type names
        loc = tuple(x for x in loc if not (isinstance(x, str) and x in
                                           ("ThrustTable", "float", "constrained-float")))
        msg = e["msg"].removeprefix("Value error, ")
        if e["type"] == "extra_forbidden":
            msg = "unknown key (misspelt?)"
        elif e["type"] == "finite_number":
            msg = "must be a finite number (no inf or nan)"
        out.append(f"{locs.describe(loc)}: {_join(loc) or '<top level>'}: {msg}")
    return out


def load_config(path: str | Path, overrides: list[str] | None = None) -> LoadedConfig:
    """Read, override, validate and check a config; raise ``ConfigError`` listing every problem."""
    path = Path(path)
    tree, locs = load_yaml_tree(path)
    apply_overrides(tree, list(overrides or []), locs)
    try:
        cfg = Config.model_validate(tree)
    except ValidationError as err:
        raise ConfigError(_fmt_pydantic(err, locs)) from None
    problems = physical_problems(cfg)
    if problems:
        raise ConfigError([f"{locs.describe(p)}: {_join(p)}: {m}" for p, m in problems])
    return LoadedConfig(cfg, path, locs)
