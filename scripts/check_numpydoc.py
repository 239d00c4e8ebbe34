"""List the public functions and methods whose docstring has no numpydoc ``Parameters``
section (issue 21: every public function documents its parameters with their units).

    python scripts/check_numpydoc.py FILE...     # "file:line:name(args)" per miss; exit 1

A function or method counts when its name has no leading underscore and it takes an
argument besides ``self`` / ``cls`` (positional or keyword-only; ``*args`` and ``**kw``
alone do not count); properties are skipped.  Only module-level functions and the methods
of module-level classes are read (no nested definitions).  It checks that the section is
there, not what it says: that its names match the signature is numpydoc's own check
(``numpydoc.validate``, PR01/PR02), and the units are the reviewer's.

Not in ``make lint``: the package as a whole still has misses (``launcher_cli/model`` is
clean but for ``flexible.py`` and ``campaign.py``).
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def _args(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> list[str]:
    return [a.arg for a in fn.args.posonlyargs + fn.args.args + fn.args.kwonlyargs
            if a.arg not in ("self", "cls")]


def _is_property(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return any(isinstance(d, ast.Name) and d.id == "property" for d in fn.decorator_list)


def _miss(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    return bool(_args(fn)) and "Parameters" not in (ast.get_docstring(fn) or "")


def misses(path: Path) -> list[str]:
    """The undocumented public functions and methods of one source file.

    Parameters
    ----------
    path : pathlib.Path
        A Python source file.

    Returns
    -------
    list of str
        ``"file:line:name(args)"`` of each function or method (``Class.method``) that
        takes arguments and whose docstring has no ``Parameters`` section.
    """
    tree = ast.parse(path.read_text(), filename=str(path))
    out = []
    funcs = (ast.FunctionDef, ast.AsyncFunctionDef)
    for node in tree.body:
        if isinstance(node, funcs) and not node.name.startswith("_") and _miss(node):
            out.append(f"{path}:{node.lineno}:{node.name}({', '.join(_args(node))})")
        if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            for m in node.body:
                if isinstance(m, funcs) and not m.name.startswith("_") and \
                        not _is_property(m) and _miss(m):
                    out.append(f"{path}:{m.lineno}:{node.name}.{m.name}"
                               f"({', '.join(_args(m))})")
    return out


def main(argv: list[str]) -> int:
    if not argv:
        usage = next(ln for ln in __doc__.splitlines() if "python scripts/" in ln)
        print("usage:", usage.strip(), file=sys.stderr)

        return 2
    found = [line for p in argv for line in misses(Path(p))]
    for line in found:
        print(line)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
