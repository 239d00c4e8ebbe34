"""Read YAML configs keeping file and line of every key; includes and ``--set`` overrides.

- Duplicate keys are errors (PyYAML silently keeps the last one).
- Plain scalars such as ``1e10`` that YAML 1.1 reads as strings are read as floats
  (yaml/pyyaml#173).
- A string value ending in ``.yaml`` or ``.yml`` is an include: the named file, relative to
  the file that names it, is read in its place (a mission config naming its vehicle file).
- Every value's location is kept in a ``Locations`` map from key path to (file, line), so
  schema errors can name the line; a ``--set`` override becomes the location of what it set.
- Limits (a config is data, it must not exhaust the machine): a file of at most
  ``MAX_FILE_BYTES``, at most ``MAX_VALUES`` values after YAML aliases are expanded (an
  "alias bomb" of nested anchors grows exponentially), nesting at most ``MAX_DEPTH`` deep,
  includes at most ``_MAX_INCLUDE_DEPTH`` deep and without cycles.  Text must be UTF-8.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

from launcher_cli.errors import ConfigError

__all__ = ["Locations", "load_yaml_tree", "apply_overrides", "parse_override"]

_FLOAT_RE = re.compile(r"^[-+]?(\d+(\.\d*)?|\.\d+)([eE][-+]?\d+)$")
_MAX_INCLUDE_DEPTH = 8
MAX_FILE_BYTES = 4_000_000
MAX_VALUES = 200_000
MAX_DEPTH = 100

Path_t = tuple[str | int, ...]


class Locations(dict):
    """Map from key path (tuple of keys and list indices) to ``(file, line)``."""

    def find(self, path: Path_t) -> tuple[str, int | None]:
        """Location of ``path`` or of its nearest ancestor that has one."""
        p = tuple(path)
        while p:
            if p in self:
                return self[p]
            p = p[:-1]
        return self.get((), ("<config>", None))

    def describe(self, path: Path_t) -> str:
        """``file, line N`` (or the ``--set`` that gave the value) of ``path``.  A problem
        found on a whole mapping or list (a cross-field check: an unsorted table, a grain
        beyond its stage, correlations) whose own location is a file, while a ``--set``
        changed something under it, also names those ``--set``s: the user's last change
        is the likely cause."""
        file, line = self.find(path)
        where = f"{file}, line {line}" if line is not None else str(file)
        p = tuple(path)
        if not p or str(file).startswith("--set "):
            return where
        sets = sorted({str(f) for k, (f, _) in self.items()
                       if len(k) > len(p) and k[:len(p)] == p and str(f).startswith("--set ")})
        if sets:
            where += f" (after {', '.join(sets)})"
        return where


def _scalar(loader: yaml.SafeLoader, node: yaml.ScalarNode) -> Any:
    value = loader.construct_object(node)
    if isinstance(value, str) and node.style is None and _FLOAT_RE.match(value):
        return float(value)
    return value


class _Budget:
    """Counts the values built from one file, aliases expanded."""

    def __init__(self, file: str):
        self.file = file
        self.values = 0

    def take(self, node: yaml.Node, depth: int) -> None:
        self.values += 1
        if self.values > MAX_VALUES:
            raise ConfigError(
                f"{self.file}, line {node.start_mark.line + 1}: more than {MAX_VALUES:,} values "
                "once YAML aliases (*name) are expanded; a config is not that big (nested "
                "aliases multiply: an 'alias bomb'?)")
        if depth > MAX_DEPTH:
            raise ConfigError(f"{self.file}, line {node.start_mark.line + 1}: values nested "
                              f"more than {MAX_DEPTH} deep")


def _to_python(node: yaml.Node, loader: yaml.SafeLoader, file: str, path: Path_t,
               locs: Locations, budget: _Budget | None = None) -> Any:
    if budget is None:
        budget = _Budget(file)
    budget.take(node, len(path))
    locs[path] = (file, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        loader.flatten_mapping(node)
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            key = loader.construct_object(key_node)
            if not isinstance(key, str):
                key = str(key)
            if key in out:
                raise ConfigError(
                    f"{file}, line {key_node.start_mark.line + 1}: duplicate key "
                    f"'{_join(path + (key,))}' (first given on line {locs[path + (key,)][1]})")
            locs[path + (key,)] = (file, key_node.start_mark.line + 1)
            out[key] = _to_python(value_node, loader, file, path + (key,), locs, budget)
            locs[path + (key,)] = (file, key_node.start_mark.line + 1)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_to_python(v, loader, file, path + (i,), locs, budget)
                for i, v in enumerate(node.value)]
    return _scalar(loader, node)  # type: ignore[arg-type]


def _join(path: Path_t) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _read_text(file: Path) -> str:
    try:
        size = file.stat().st_size
        if file.is_dir():
            raise ConfigError(f"{file}: is a directory, not a config file")
        if size > MAX_FILE_BYTES:
            raise ConfigError(f"{file}: {size:,} bytes: too big for a config (the limit is "
                              f"{MAX_FILE_BYTES:,}); is it the right file?")
        raw = file.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{file}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read ({exc.strerror})") from None
    if b"\0" in raw:
        raise ConfigError(f"{file}: a binary file (it holds NUL bytes), not a YAML config")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ConfigError(f"{file}, line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} "
                          f"at offset {exc.start}); save the file as UTF-8") from None


def _yaml_error(file: Path, text: str, exc: yaml.YAMLError) -> ConfigError:
    """The error with a line inside the file: at the end of the file PyYAML's mark is one
    line past the last, so name the line where the unclosed construct began instead."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
    n_lines = max(1, len(text.splitlines()))
    if mark is None:
        return ConfigError(f"{file}: not valid YAML ({problem})")
    line = mark.line + 1
    if line > n_lines or mark.index >= len(text.rstrip()):
        ctx = getattr(exc, "context_mark", None)
        context = getattr(exc, "context", None)
        if ctx is not None and context:
            return ConfigError(f"{file}, line {ctx.line + 1}: not valid YAML ({context} begun "
                               f"on line {ctx.line + 1}: {problem} at the end of the file)")
        return ConfigError(f"{file}, line {n_lines}: not valid YAML ({problem} at the end of "
                           "the file)")
    return ConfigError(f"{file}, line {line}: not valid YAML ({problem})")


def _read_one(file: Path) -> tuple[yaml.Node | None, yaml.SafeLoader]:
    text = _read_text(file)
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
    except yaml.YAMLError as exc:
        raise _yaml_error(file, text, exc) from None
    except RecursionError:
        raise ConfigError(f"{file}: values nested too deeply") from None
    return node, loader


def _load(file: Path, path: Path_t, locs: Locations, chain: tuple[Path, ...]) -> Any:
    key = file.resolve()
    if key in chain:
        names = " -> ".join(str(c.name) for c in (*chain[chain.index(key):], key))
        raise ConfigError(f"{locs.describe(path)}: '{_join(path)}': include cycle: {names}")
    if len(chain) > _MAX_INCLUDE_DEPTH:
        raise ConfigError(f"{file}: includes nested more than {_MAX_INCLUDE_DEPTH} deep")
    node, loader = _read_one(file)
    if node is None:
        raise ConfigError(f"{file}: the file is empty")
    tree = _to_python(node, loader, str(file), path, locs)
    return _resolve_includes(tree, file, path, locs, (*chain, key))


def _resolve_includes(tree: Any, file: Path, path: Path_t, locs: Locations,
                      chain: tuple[Path, ...]) -> Any:
    if isinstance(tree, dict):
        for k, v in tree.items():
            tree[k] = _resolve_includes(v, file, path + (k,), locs, chain)
        return tree
    if isinstance(tree, list):
        return [_resolve_includes(v, file, path + (i,), locs, chain)
                for i, v in enumerate(tree)]
    if isinstance(tree, str) and tree.endswith((".yaml", ".yml")):
        target = file.parent / tree
        if not target.exists():
            raise ConfigError(
                f"{locs.describe(path)}: '{_join(path)}' names the file '{tree}', which does "
                f"not exist (looked for {target})")
        return _load(target, path, locs, chain)
    return tree


def load_yaml_tree(file: str | Path) -> tuple[dict[str, Any], Locations]:
    """Read ``file`` and its includes into plain Python data and a location map."""
    file = Path(file)
    locs = Locations()
    tree = _load(file, (), locs, ())
    if not isinstance(tree, dict):
        raise ConfigError(f"{file}: the top level must be a mapping of keys to values")
    return tree, locs


def parse_override(text: str) -> tuple[list[str | int], Any]:
    """Split ``a.b[2].c=VALUE`` (or ``a.b.2.c=VALUE``) into a key path and a YAML value."""
    if "=" not in text:
        raise ConfigError(f"--set '{text}': expected KEY=VALUE, e.g. structure.damping=0.01")
    key, raw = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ConfigError(f"--set '{text}': the key is empty")
    parts: list[str | int] = []
    for piece in re.split(r"\.|\[|\]", key):
        if piece == "":
            continue
        if re.fullmatch(r"-\d+", piece):
            raise ConfigError(f"--set '{text}': index {piece}: list indices count from 0 "
                              "(negative indices are not supported)")
        parts.append(int(piece) if piece.isdigit() else piece)
    try:
        node = yaml.SafeLoader(raw).get_single_node()
        value = None if node is None else _to_python(node, yaml.SafeLoader(raw), "--set", (),
                                                     Locations())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        why = " ".join(str(getattr(exc, "problem", None) or exc).split())
        at = f" at column {mark.column + 1} of the value" if mark is not None else ""
        raise ConfigError(f"--set '{text}': the value is not valid YAML ({why}{at})") from None
    return parts, value


def apply_overrides(tree: dict[str, Any], overrides: list[str], locs: Locations) -> None:
    """Apply ``--set KEY=VALUE`` overrides in place.  The ``--set`` becomes the location of
    what it set (the key, everything below it, and any mapping it had to create), so an
    error in a value given by ``--set`` names the ``--set``, not the config file."""
    for text in overrides:
        parts, value = parse_override(text)
        here = (f"--set {text}", None)
        node: Any = tree
        for i, part in enumerate(parts[:-1]):
            nxt = parts[i + 1]
            if isinstance(node, dict):
                if part not in node or node[part] is None:
                    node[part] = [] if isinstance(nxt, int) else {}
                    locs[tuple(parts[:i + 1])] = here
                node = node[part]
            elif isinstance(node, list) and isinstance(part, int):
                if part >= len(node):
                    raise ConfigError(f"--set '{text}': index {part} is out of range "
                                      f"(the list has {len(node)} items)")
                node = node[part]
            else:
                raise ConfigError(f"--set '{text}': '{_join(tuple(parts[:i + 1]))}' is not a "
                                  "mapping or list")
        last = parts[-1]
        if isinstance(node, dict):
            node[last] = value
        elif isinstance(node, list) and isinstance(last, int) and last < len(node):
            node[last] = value
        else:
            raise ConfigError(f"--set '{text}': cannot set '{_join(tuple(parts))}'")
        n = len(parts)
        for k in [k for k in locs if len(k) > n and k[:n] == tuple(parts)]:
            del locs[k]
        locs[tuple(parts)] = here

