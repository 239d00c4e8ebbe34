"""Run the CLI as a child process of a pre-imported interpreter (a fork server).

A test that runs ``lvdyn`` in a fresh interpreter pays for Python's start and the imports of
numpy, scipy, numba, h5py and every analysis module (about 2 s of CPU) before the command
does anything, and the suite does this about ninety times.  The server below is a fresh
interpreter started once per pytest process with those modules imported and nothing run;
for each command it forks a child, which is the fresh interpreter the test asked for with
the imports already done: its own stdout and stderr (files read back by the test), stdin on
/dev/null, the working directory, the umask and the environment of the request, and the
exit status a subprocess would have (negative for a signal).  The child runs the atexit
handlers an interpreter would run before it exits.

What the server cannot give is a run that patches a module before the CLI imports it (the
``code`` of :func:`tests.conftest.lvdyn`): those runs use a plain subprocess, and so does
every run when the server's own start printed anything (an import-time warning would then
be hidden).  When the environment has changed since the server started (a library the
tests import may set a variable), the server is restarted in the new one.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

_SERVER = r'''
import atexit, importlib, io, json, os, signal, sys, time, traceback
import launcher_cli.cli
from launcher_cli.registry import ANALYSES
for _a in ANALYSES:                     # each analysis's modules, as its command imports them
    for _path in (_a.run, _a.plot, _a.report, _a.check, _a.campaign):
        if _path:
            importlib.import_module(_path.partition(":")[0])
for _m in ("launcher_cli.io.report", "launcher_cli.io.compare", "launcher_cli.io.h5"):
    importlib.import_module(_m)
_enc, _errors = sys.stdout.encoding, sys.stdout.errors
reply = sys.stdout
reply.write("ready\n")
reply.flush()
for line in sys.stdin:
    req = json.loads(line)
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            fd = os.open(os.devnull, os.O_RDONLY)
            os.dup2(fd, 0)
            for n, path in ((1, req["stdout"]), (2, req["stderr"])):
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
                os.dup2(fd, n)
                os.close(fd)
            sys.stdin = open(0, "r", closefd=False)
            sys.stdout = io.TextIOWrapper(io.FileIO(1, "w", closefd=False), encoding=_enc,
                                          errors=_errors)
            sys.stderr = io.TextIOWrapper(io.FileIO(2, "w", closefd=False), encoding=_enc,
                                          errors="backslashreplace", line_buffering=True)
            os.chdir(req["cwd"])
            os.environ.clear()
            os.environ.update(req["env"])
            if req["umask"] is not None:
                os.umask(req["umask"])
            sys.argv = ["lvdyn", *req["args"]]
            try:
                launcher_cli.cli.main()
                code = 0
            except SystemExit as exc:
                if exc.code is None:
                    code = 0
                elif isinstance(exc.code, int):
                    code = exc.code
                else:
                    print(exc.code, file=sys.stderr)
                    code = 1
            except BaseException:
                traceback.print_exc()
                code = 1
            atexit._run_exitfuncs()
        finally:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
            finally:
                os._exit(code & 0xFF)
    deadline, timed_out = time.monotonic() + req["timeout"], False
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:         # the run's timeout, as subprocess.run's
            os.kill(pid, signal.SIGKILL)
            _, status = os.waitpid(pid, 0)
            timed_out = True
            break
        time.sleep(0.005)
    reply.write(json.dumps({"returncode": os.waitstatus_to_exitcode(status),
                            "timed_out": timed_out}) + "\n")
    reply.flush()
'''


#: set by pytest to the running test's name: the child gets the current one, and it is no
#: difference in how the interpreter started
_PER_TEST = {"PYTEST_CURRENT_TEST"}


def _startup_env(env: os._Environ[str] | dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in env.items() if k not in _PER_TEST}


class CliServer:
    """One fork server (started on first use), answering one command at a time."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._env: dict[str, str] = {}
        self._dir = Path(tempfile.mkdtemp(prefix="lvdyn-cli-"))
        self._n = 0
        self.usable = True

    def _start(self) -> None:
        self._env = dict(os.environ)
        err = self._dir / "server.err"
        with open(err, "w") as f:
            self._proc = subprocess.Popen([sys.executable, "-c", _SERVER], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, stderr=f, text=True)
        assert self._proc.stdout is not None
        ready = self._proc.stdout.readline()
        if ready != "ready\n" or err.read_text():       # it could not start, or it spoke
            self.close()
            self.usable = False

    def close(self) -> None:
        if self._proc is not None:
            if self._proc.stdin:
                self._proc.stdin.close()
            self._proc.wait(timeout=30)
            if self._proc.stdout:
                self._proc.stdout.close()
            self._proc = None

    def shutdown(self) -> None:
        """Stop the server and remove its directory of outputs (at the process's exit)."""
        self.close()
        shutil.rmtree(self._dir, ignore_errors=True)

    def run(self, args: list[str], cwd: Path | None, umask: int | None,
            timeout: float) -> subprocess.CompletedProcess | None:
        """The command's result, or None where the server cannot stand in for a subprocess."""
        if self._proc is not None and _startup_env(os.environ) != _startup_env(self._env):
            self.close()                # a library set a variable: start as a new process would
        if self._proc is None and self.usable:
            self._start()
        if self._proc is None:
            return None
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._n += 1
        out, err = self._dir / f"{self._n}.out", self._dir / f"{self._n}.err"
        req = {"args": list(args), "cwd": str(cwd or os.getcwd()), "umask": umask,
               "env": dict(os.environ), "stdout": str(out), "stderr": str(err),
               "timeout": timeout}
        self._proc.stdin.write(json.dumps(req) + "\n")
        self._proc.stdin.flush()
        reply = json.loads(self._proc.stdout.readline())   # the server enforces the timeout
        if reply["timed_out"]:
            raise subprocess.TimeoutExpired(args, timeout)
        result = subprocess.CompletedProcess(["lvdyn", *args], reply["returncode"],
                                             out.read_text(), err.read_text())
        out.unlink()
        err.unlink()
        return result
