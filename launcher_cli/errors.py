"""Exceptions shared by every layer, mapped to exit codes by the CLI.

=====  ==========================  ====================================================
exit   exception                   meaning
=====  ==========================  ====================================================
1      ``AnalysisError``           a numerical failure (a singular matrix, a
                                   non-converged continuation, an uncontrollable SDC
                                   point), or an internal error
2      ``ConfigError``             bad input: usage, config, output directory
3      ``RequirementMissed``       a requirement is missed and ``--fail-on-violation``
                                   was given (the results are written first)
4      ``ResultsDiffer``           ``lvdyn compare``: the two runs differ beyond
                                   tolerance
=====  ==========================  ====================================================

130 (Ctrl-C) and 143 (SIGTERM) are signals, not exceptions of lvdyn.
"""

from __future__ import annotations

import errno
import os
import re

__all__ = ["ConfigError", "AnalysisError", "LvdynError", "RequirementMissed",
           "ResultsDiffer", "EXIT_CODES", "DISK_ERRNOS", "disk_error"]

#: errors of the disk or file system, not of lvdyn: reported as one line naming the path
DISK_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EIO, errno.EFBIG})
_ERRNO_RE = re.compile(r"errno = (\d+)")
_NAME_RE = re.compile(r"name = '([^']*)'")


class LvdynError(Exception):
    """Base class of lvdyn's own errors; ``exit_code`` is the process' exit status."""

    exit_code = 1
    #: the word the CLI prints before the message
    kind = "analysis failed"


class ConfigError(LvdynError):
    """Bad input: the message names the file, the key path and, where known, the line."""

    exit_code = 2
    kind = "config error"

    def __init__(self, problems: list[str] | str):
        if isinstance(problems, str):
            problems = [problems]
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


class AnalysisError(LvdynError):
    """A numerical failure: the message says what failed and where."""

    exit_code = 1


class RequirementMissed(LvdynError):
    """A requirement is missed and the user asked to fail on it (``--fail-on-violation``).

    Raised after the results are written: the results file holds every verdict."""

    exit_code = 3
    kind = "requirement missed"


class ResultsDiffer(LvdynError):
    """``lvdyn compare``: something changed beyond the tolerance between the two runs."""

    exit_code = 4
    kind = "results differ"


#: exit status -> meaning, for the help texts (the README and docs/errors.md list the same)
EXIT_CODES = {
    0: "success",
    1: "the analysis failed numerically (or an internal error)",
    2: "bad usage, bad config or bad output directory",
    3: "a requirement is missed (with --fail-on-violation; results written)",
    4: "lvdyn compare: the results differ beyond tolerance",
    130: "interrupted (Ctrl-C)",
    143: "terminated (SIGTERM)",
}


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
