"""Config keys that no analysis reads: a user who sets one gets a warning naming it.

Every other schema field is read by at least one analysis (``tests/unit/test_config_usage.py``
checks that each field of the schema is either read somewhere in the package or listed here,
so a new unread key cannot slip in silently).
"""

from __future__ import annotations

from typing import Any

from launcher_cli.config.loader import Locations

__all__ = ["NOT_READ", "unread_warnings"]

#: key path (list indices dropped) -> why nothing reads it
NOT_READ: dict[tuple[str, ...], str] = {
    ("vehicle", "aerodynamics", "reference_length_m"):
        "no analysis uses a moment coefficient (the centre of pressure carries the "
        "aerodynamic moment)",
}


def _value(config: Any, path: tuple) -> Any:
    node = config
    for p in path:
        node = node[p] if isinstance(p, int) else getattr(node, p, None)
        if node is None:
            return None
    return node


def unread_warnings(locs: Locations, config: Any = None) -> list[str]:
    """One line per user-given key that no analysis reads, with its file and line.  With
    ``config``, a key given as null (its default, as the resolved config writes it) is not
    warned about."""
    out = []
    for path in sorted(locs, key=str):
        key = tuple(p for p in path if isinstance(p, str))
        if config is not None and _value(config, path) is None:
            continue
        if key in NOT_READ and len(key) == len([p for p in path if isinstance(p, str)]):
            out.append(f"{locs.describe(path)}: {'.'.join(map(str, path))}: no analysis "
                       f"reads this key ({NOT_READ[key]})")
    return sorted(set(out))
