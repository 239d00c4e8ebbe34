"""All-or-nothing outputs: a run writes into a private stage inside its output directory;
the files are renamed into place together at the end, or the stage is removed.

The output directory is checked before any work (:func:`check_output_dir`); directories the
run had to create are removed again if it fails.  Temporary names are unique (several runs
may share one output directory); files keep the permissions the umask gives them.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import shutil
import signal
import stat
import time
from pathlib import Path
from types import TracebackType

from launcher_cli.errors import ConfigError

__all__ = ["check_output_dir", "check_output_file", "OutputStage", "unique_temp_name",
           "remove_stale_temporaries"]

_SIGNALS = {signal.SIGINT, signal.SIGTERM}
#: the plot formats a run writes (``--plot-format``)
PLOT_SUFFIXES = (".png", ".pdf", ".svg")


def unique_temp_name(final: Path) -> Path:
    """A hidden name next to ``final`` that no other process uses (pid and random token)."""
    return final.with_name(f".{final.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")


_TEMP_RE = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp$")
#: a temporary younger than this is left alone even if its process seems gone (its
#: process may run on another machine sharing the directory) [s]
STALE_AGE_S = 600.0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:                 # EPERM: it exists, another user's
        return True
    return True


def remove_stale_temporaries(target: Path) -> list[Path]:
    """Remove the temporaries (``.NAME.<pid>-<hex>.tmp``, stages and files) that a killed
    run left in ``target``: those whose process no longer exists on this machine and that
    are older than ``STALE_AGE_S``.  Returns what was removed; errors are ignored (another
    run may be removing the same one)."""
    removed: list[Path] = []
    try:
        entries = list(target.iterdir())
    except OSError:
        return removed
    now = time.time()
    for p in entries:
        m = _TEMP_RE.match(p.name)
        if m is None or int(m.group("pid")) == os.getpid() or _alive(int(m.group("pid"))):
            continue
        try:
            st = os.lstat(p)
            if now - st.st_mtime < STALE_AGE_S:
                continue
            if stat.S_ISDIR(st.st_mode):
                shutil.rmtree(p)
            else:
                p.unlink()
            removed.append(p)
        except OSError:
            continue
    return removed


def _why(exc: OSError) -> str:
    return exc.strerror or type(exc).__name__


def check_output_dir(target: Path) -> None:
    """Raise ``ConfigError`` (exit 2) unless ``target`` is, or can be created as, a writable
    directory.  Nothing is created here."""
    where = f"--out '{target}'"
    try:
        if target.exists():
            if not target.is_dir():
                raise ConfigError(f"{where}: exists and is not a directory (give a directory)")
            probe = target
        else:
            probe = target.parent
            while not probe.exists() and probe != probe.parent:
                probe = probe.parent
            if probe.exists() and not probe.is_dir():
                raise ConfigError(f"{where}: cannot be created: '{probe}' is not a directory")
        if not os.access(probe, os.W_OK | os.X_OK):
            raise ConfigError(f"{where}: '{probe}' is not writable (permission denied)")
    except OSError as exc:
        raise ConfigError(f"{where}: cannot be used ({_why(exc)})") from None


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"),
          (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISSOCK, "a socket"))


def check_output_file(path: Path, what: str) -> None:
    """Raise ``ConfigError`` (exit 2) if the output file ``path`` exists and is not a regular
    file, or is a symbolic link.

    Outputs are written to a temporary name and renamed over ``path``: the rename would
    replace a device node, a FIFO or a socket by a regular file (``/dev/null`` as root), and
    a symbolic link by a file (the link's target left as it was).  lvdyn does not follow a
    link to an output file: it refuses it, and an existing regular file is replaced."""
    where = f"{what} '{path}'"
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise ConfigError(f"{where}: cannot be used ({_why(exc)})") from None
    if stat.S_ISLNK(st.st_mode):
        raise ConfigError(f"{where}: is a symbolic link; lvdyn replaces an output file by an "
                          "atomic rename and does not follow links (remove the link or give "
                          "the target's path)")
    if not stat.S_ISREG(st.st_mode):
        kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
        raise ConfigError(f"{where}: exists and is {kind}; lvdyn writes only regular files "
                          "and would replace it (give another path)")


class OutputStage:
    """``with OutputStage(out_dir, sub) as stage``: write into ``stage.dir``, then call
    ``stage.commit()`` to rename every file into ``out_dir``.  Leaving the block without a
    commit (an exception, Ctrl-C, SIGTERM) removes the stage and any directory created for
    it."""

    def __init__(self, target: Path, name: str):
        self.target = target
        self.name = name
        self.dir = target
        self._created: list[Path] = []
        self._committed = False

    def __enter__(self) -> OutputStage:
        missing = []
        p = self.target
        while not p.exists() and p != p.parent:
            missing.append(p)
            p = p.parent
        try:
            for d in reversed(missing):
                try:
                    d.mkdir()
                    self._created.append(d)
                except FileExistsError:     # a concurrent run made it first: not ours
                    if not d.is_dir():
                        raise
            remove_stale_temporaries(self.target)
            self.dir = self.target / f".{self.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp"
            self.dir.mkdir()
        except OSError as exc:
            self._cleanup()
            raise ConfigError(f"--out '{self.target}': cannot write there ({_why(exc)})") \
                from None
        return self

    def commit(self) -> list[Path]:
        """Rename every staged file into the output directory; return the final paths.

        SIGINT and SIGTERM are held while the files are renamed (microseconds), so the set
        is either all renamed or, if the signal came first, none."""
        files = sorted(p for p in self.dir.iterdir() if p.is_file())
        finals = [self.target / p.name for p in files]
        for dst in finals:            # a special file or link made there during the run
            check_output_file(dst, f"--out '{self.target}': output")
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
        try:
            if _SIGNALS & signal.sigpending():
                raise KeyboardInterrupt        # interrupted just before the commit
            with _dir_lock(self.target):
                for src, dst in zip(files, finals, strict=True):
                    os.replace(src, dst)
                self._remove_stale_plots(set(finals))
            self._committed = True
            # a signal that arrived during the renames found the outputs complete
            while signal.sigtimedwait(_SIGNALS, 0) is not None:
                pass
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        self._cleanup()
        return finals

    def _remove_stale_plots(self, written: set[Path]) -> None:
        """A run owns its plots, ``OUT/<name>_*.{png,pdf,svg}``: those of an earlier run
        that this one did not write (other slices, another format, --no-plots) would sit
        beside results they do not show.  A campaign's (``<name>_campaign_*``) are not
        this run's."""
        for p in self.target.glob(f"{self.name}_*"):
            if p in written or p.name.startswith(f"{self.name}_campaign") or \
                    p.suffix not in PLOT_SUFFIXES or p.is_symlink() or not p.is_file():
                continue
            with contextlib.suppress(OSError):
                p.unlink()

    def _cleanup(self) -> None:
        if self.dir != self.target:
            shutil.rmtree(self.dir, ignore_errors=True)
        if not self._committed:
            for d in reversed(self._created):
                with contextlib.suppress(OSError):
                    d.rmdir()                  # only if still empty

    def __exit__(self, et: type[BaseException] | None, ev: BaseException | None,
                 tb: TracebackType | None) -> None:
        if not self._committed:
            self._cleanup()


@contextlib.contextmanager
def _dir_lock(target: Path):
    """An advisory lock on the output directory, so that two runs committing into it at the
    same moment do not interleave their files."""
    import fcntl

    try:
        fd = os.open(target, os.O_RDONLY)
    except OSError:
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError as exc:
            if exc.errno not in (errno.ENOLCK, errno.EINVAL, errno.EOPNOTSUPP):
                raise
        yield
    finally:
        os.close(fd)
