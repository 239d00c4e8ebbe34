"""Shared paths, fixtures and helpers of the test suite.

``tests/unit/`` holds fast in-process tests of one module each; ``tests/integration/`` the
tests that run the CLI (in a subprocess or typer's CliRunner), the make rules and whole
analyses end to end.  Paths and the CLI helpers both use live here.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli_server import CliServer

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
DATA = ROOT / "tests" / "data"
LAUNCHER = str(CONFIGS / "launcher.yaml")
AVUM = str(CONFIGS / "avum.yaml")
#: the modes analysis at one time on a coarse mesh: a run in well under a second
FAST_MODES = ["--set", "analyses.modes.times_s=[0.0]",
              "--set", "analyses.modes.element_length_m=0.5"]


@pytest.fixture
def configs() -> Path:
    return CONFIGS


_SERVER = CliServer()
atexit.register(_SERVER.shutdown)


@pytest.fixture
def cli_server() -> CliServer:
    """The fork server every :func:`lvdyn` run of this process goes through."""
    return _SERVER


def lvdyn(*args: str, cwd: Path | None = None, umask: int | None = None,
          code: str | None = None) -> subprocess.CompletedProcess:
    """Run the CLI (or ``code`` before it, e.g. a patch) in a fresh interpreter: a child of
    the pre-imported fork server (tests/cli_server.py) where it can stand in for one, else
    a new process."""
    if code is None and os.environ.get("LVDYN_TEST_NO_SERVER") is None:
        r = _SERVER.run(list(args), cwd, umask, timeout=600)
        if r is not None:
            return r
    pre = None if umask is None else (lambda: os.umask(umask))
    prog = [sys.executable, "-c", (code or "") + "\nfrom launcher_cli.cli import main\n"
            "import sys\nsys.argv[0] = 'lvdyn'\nmain()", *args]
    return subprocess.run(prog, capture_output=True, text=True, cwd=cwd, preexec_fn=pre,
                          check=False, timeout=600)


def one_line(r: subprocess.CompletedProcess, *needles: str, bug: bool = False) -> str:
    """The run printed exactly one line on stderr, no traceback, containing ``needles``.

    Unless ``bug`` (a test of the internal-error report itself), the line is not the
    internal error's "this is a bug" either."""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert bug or "this is a bug" not in r.stderr, r.stderr
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def listing(d: Path) -> list[str]:
    """The sorted names in directory ``d`` (empty when it does not exist)."""
    return sorted(p.name for p in d.iterdir()) if d.exists() else []


def _module_fixture(item: pytest.Item) -> bool:
    """The test uses a fixture of its own module computed once per module (or wider)."""
    info = getattr(item, "_fixtureinfo", None)
    defs = getattr(info, "name2fixturedefs", {}) or {}
    return any(d.scope in ("module", "package", "session") and d.baseid.endswith(".py")
               for ds in defs.values() for d in ds)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """For pytest-xdist's ``--dist loadgroup``: the tests of a module whose fixture is
    computed once per module form one group (one worker computes it, instead of both after
    a work split), and those groups are handed out first, the longest work first; every
    other test is scheduled on its own and fills the cores at the end."""
    grouped: dict[str, int] = {}
    for it in items:
        if _module_fixture(it):
            mod = it.nodeid.split("::")[0]
            it.add_marker(pytest.mark.xdist_group(mod))
            grouped[mod] = grouped.get(mod, 0) + 1
    items.sort(key=lambda it: 0 if it.nodeid.split("::")[0] in grouped else 1)
