"""The test suite's fork server (tests/cli_server.py) stands in for a fresh interpreter.

Reference: the same command run by a new ``python`` process.  Property: identical exit
status, stdout and stderr, and the same files written with the same permission bits, for
a success, a bad-input refusal (exit 2, one line) and a run under another umask; exact
equality (the two runs execute the same code on the same inputs in the same order).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from ..conftest import AVUM, FAST_MODES, LAUNCHER, listing


def _fresh(args: list[str], cwd: Path, umask: int | None) -> subprocess.CompletedProcess:
    pre = None if umask is None else (lambda: os.umask(umask))
    return subprocess.run([sys.executable, "-c", "from launcher_cli.cli import main\n"
                           "import sys\nsys.argv[0] = 'lvdyn'\nmain()", *args],
                          capture_output=True, text=True, cwd=cwd, preexec_fn=pre,
                          check=False, timeout=300)


def _same(text: str, d: Path) -> list[str]:
    """``text``'s lines with the run's directory and the results' creation time (the two
    things that differ between two runs) replaced."""
    return [("created: T" if ln.strip().startswith("created:") else ln.replace(str(d), "D"))
            for ln in text.splitlines()]


@pytest.mark.parametrize("args, umask", [
    (["validate", LAUNCHER, "--set", "analyses.margins.seed=-1"], None),
    (["modes", AVUM, *FAST_MODES, "--no-plots", "--out", "out"], 0o077),
])
def test_a_server_run_is_a_fresh_interpreter_run(tmp_path, cli_server, args, umask):
    runs = []
    for k, run in enumerate((lambda d: cli_server.run(args, d, umask, 300),
                             lambda d: _fresh(args, d, umask))):
        d = tmp_path / str(k)
        d.mkdir()
        r = run(d)
        assert r is not None
        modes = {p.name: p.stat().st_mode for p in (d / "out").glob("*")}
        runs.append((r.returncode, _same(r.stdout, d), _same(r.stderr, d),
                     listing(d / "out"), modes))
    assert runs[0][:3] == runs[1][:3]
    assert runs[0][3:] == runs[1][3:]
    assert runs[0][0] == (2 if args[0] == "validate" else 0)
