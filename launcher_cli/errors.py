"""Exceptions shared by every layer, mapped to exit codes by the CLI.

``ConfigError`` (exit 2) is bad input; ``AnalysisError`` (exit 1) is a numerical failure
(a singular matrix, a non-converged continuation, an uncontrollable SDC point).
"""

from __future__ import annotations

__all__ = ["ConfigError", "AnalysisError", "LvdynError"]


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
