"""The commands' runtime: the consoles, the one guard that maps every failure to one line
and an exit code (:mod:`launcher_cli.errors`; a traceback only with ``--debug``), SIGTERM
and Python warnings as one line, the output checks made before any work, the progress bar
and the one-line usage error.  The commands themselves are in :mod:`launcher_cli.cli`.
"""

from __future__ import annotations

import os
import re
import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import typer
from rich.console import Console

from launcher_cli.errors import LvdynError, disk_error
from launcher_cli.io.staging import check_output_file

__all__ = ["err", "out", "DEBUG", "WRITING", "fail", "warn_unread", "escape_markup",
           "Terminated", "guard", "public_path", "internal_error", "check_outputs",
           "progress_bar", "write_plain", "usage_line"]

# soft_wrap: never wrap long lines (piped output must read back, e.g. validate > r.yaml)
err = Console(stderr=True, highlight=False, soft_wrap=True)
out = Console(highlight=False, soft_wrap=True)
DEBUG = {"on": os.environ.get("LVDYN_DEBUG", "") not in ("", "0")}
# where the running command writes: named by a disk error whose exception has no path
WRITING: dict[str, Path | None] = {"to": None}



def fail(exc: LvdynError) -> typer.Exit:
    for line in str(exc).splitlines():
        err.print(f"[bold red]{exc.kind}:[/] {escape_markup(line)}", markup=True)
    return typer.Exit(exc.exit_code)


def warn_unread(loaded: Any) -> None:
    from launcher_cli.config.usage import unread_warnings

    for line in unread_warnings(loaded.locations, loaded.config):
        err.print(f"warning: {line}", markup=False, soft_wrap=True)


def escape_markup(text: str) -> str:
    from rich.markup import escape

    return escape(text)


class Terminated(BaseException):
    """SIGTERM, raised in the main thread so that the output stage is cleaned up."""


def on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def show_warning(message: Any, category: type[Warning], filename: str, lineno: int,
                  file: Any = None, line: str | None = None) -> None:
    """A Python warning as one line, without the source path and line of the library that
    raised it (those are for --debug)."""
    text = " ".join(str(message).split())
    err.print(f"warning: {text} ({category.__name__})", markup=False)


@contextmanager
def guard() -> Iterator[None]:
    """Map every failure to one message and an exit code; a traceback only with --debug.
    Python warnings (numpy's RuntimeWarning, ...) are one line each, once per message."""
    import warnings

    try:
        previous = signal.signal(signal.SIGTERM, on_sigterm)
    except ValueError:          # not the main thread (embedded use): leave SIGTERM alone
        previous = None
    shown = warnings.showwarning
    if not DEBUG["on"]:
        warnings.showwarning = show_warning
    try:
        yield
    except typer.Exit:
        raise
    except LvdynError as exc:
        if DEBUG["on"]:
            raise
        raise fail(exc) from None
    except KeyboardInterrupt:
        err.print("interrupted: no output written")
        raise typer.Exit(130) from None
    except Terminated:
        err.print("terminated: no output written")
        raise typer.Exit(143) from None
    except MemoryError:
        if DEBUG["on"]:
            raise
        err.print("[bold red]analysis failed:[/] out of memory (reduce the problem size: "
                  "finer meshes, grids and more cases need more memory)", markup=True)
        raise typer.Exit(1) from None
    except OSError as exc:
        if DEBUG["on"]:
            raise
        disk = disk_error(exc)
        if disk is None:
            raise internal_error(exc) from None
        why, path = disk
        where = public_path(path) if path else None
        where = where or (str(WRITING["to"]) if WRITING["to"] is not None else "the output")
        err.print(f"[bold red]analysis failed:[/] {escape_markup(where)}: cannot write ({why})",
                  markup=True)
        raise typer.Exit(1) from None
    except Exception as exc:
        if DEBUG["on"]:
            raise
        raise internal_error(exc) from None
    finally:
        warnings.showwarning = shown
        WRITING["to"] = None
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


TEMP_NAME = re.compile(r"^\.(.+)\.\d+-[0-9a-f]{8}\.tmp$")


def public_path(path: str) -> str:
    """The final path of a file being written under a temporary name (``unique_temp_name``)
    inside a private stage: ``OUT/.modes.<pid>-<hex>.tmp/.modes.h5.<pid>-<hex>.tmp`` is
    ``OUT/modes.h5``."""
    parts = list(Path(path).parts)
    if not parts:
        return path
    m = TEMP_NAME.match(parts[-1])
    if m:
        parts[-1] = m.group(1)
    kept = [p for p in parts[:-1] if not TEMP_NAME.match(p)] + parts[-1:]
    return str(Path(*kept))


def internal_error(exc: BaseException) -> typer.Exit:
    """An exception lvdyn did not expect: one line saying it is a bug."""
    msg = " ".join(str(exc).split()) or "(no message)"
    err.print(f"[bold red]internal error:[/] {type(exc).__name__}: {escape_markup(msg)} (this is "
              "a bug in lvdyn; run 'lvdyn --debug ...' for the traceback and report it)",
              markup=True)
    return typer.Exit(1)


def check_outputs(target: Path, names: list[str], prefixes: list[str]) -> None:
    """Before any work: refuse the run's output files ``target/NAME`` and ``target/PREFIX*``
    that exist and are not regular files, or are symbolic links (``check_output_file``)."""
    paths = {target / n for n in names}
    if target.is_dir():
        for prefix in prefixes:
            paths.update(p for p in target.glob(f"{prefix}*")
                         if p.is_symlink() or not p.is_dir())
    for p in sorted(paths):
        check_output_file(p, "--out: output")


@contextmanager
def progress_bar(quiet: bool) -> Iterator[Callable[[int, int, str], None] | None]:
    if quiet or not sys.stdout.isatty():
        yield None
        return
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task("working", total=None)

        def step(done: int, total: int, what: str) -> None:
            bar.update(task, completed=done, total=total, description=what)

        yield step


def write_plain(text: str) -> None:
    """Plain text to stdout: no markup, no wrapping (it must read back when piped)."""
    sys.stdout.write(text if text.endswith("\n") else text + "\n")
    sys.stdout.flush()


def usage_line(exc: Any) -> str:
    """A click usage error (a bad option value, an unknown option, a missing argument) as
    one line naming the option and the command's help, instead of typer's boxed text."""
    msg = " ".join(exc.format_message().split())
    ctx = getattr(exc, "ctx", None)
    cmd = ctx.command_path if ctx is not None else "lvdyn"
    return f"usage error: {cmd}: {msg} (see '{cmd} --help')"
