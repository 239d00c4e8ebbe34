"""Exceptions shared by every layer, mapped to exit codes by the CLI.

``ConfigError`` (exit 2) is bad input; ``AnalysisError`` (exit 1) is a numerical failure
(a singular matrix, a non-converged continuation, an uncontrollable SDC point).
"""

from __future__ import annotations

import errno
import os
import re

__all__ = ["ConfigError", "AnalysisError", "LvdynError", "DISK_ERRNOS", "disk_error"]

#: errors of the disk or file system, not of lvdyn: reported as one line naming the path
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG})
_ERRNO_RE = re.compile(r"errno = (\d+)")
_NAME_RE = re.compile(r"name = '([^']*)'")


class LvdynError(Exception):
    """Base class of lvdyn's own errors."""

    exit_code = 1


class ConfigError(LvdynError):
    """Bad input: the message names the file, the key path and, where known, the line."""

    exit_code = 2

    def __init__(self, problems: list[str] | str):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class AnalysisError(LvdynError):
    """A numerical failure: the message says what failed and where."""

    exit_code = 1


def disk_error(exc: BaseException) -> tuple[str, str | None] | None:
    """``(reason, path)`` if ``exc`` is an ``OSError`` of the disk (full, over quota,
    read-only, I/O error, file too large), else None.  HDF5's errors carry no ``errno``
    attribute: their message names it (``errno = 28``) and the file (``name = '...'``)."""
    if not isinstance(exc, OSError):
        return None
    code = exc.errno
    text = str(exc)
    if code is None:
        m = _ERRNO_RE.search(text)
        code = int(m.group(1)) if m else None
    if code not in DISK_ERRNOS:
        return None
    path = exc.filename
    if path is None:
        m = _NAME_RE.search(text)
        path = m.group(1) if m else None
    return os.strerror(code), None if path is None else str(path)
