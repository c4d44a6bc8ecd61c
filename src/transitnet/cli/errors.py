"""The command line's one error funnel: every expected failure becomes one line on stderr.

`user_errors` wraps every command. Bad input (TransitnetError), file-system trouble (a missing
file, a folder where a file belongs, a path through a file, no permission, a full disk),
undecodable text and malformed JSON are reported as `error: <what>` with exit code 2; Ctrl-C as
`interrupted` with exit code 130 (the shell's code for SIGINT). Anything else is a bug and keeps
its traceback. Paths in messages are the user's: the temporary file of an atomic write
(`.<name>.<random>.tmp`, see `transitnet.atomic`) is reported as the file it was to become.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import re
import warnings
from contextlib import contextmanager

import typer
from rich.console import Console

from transitnet.outputs.console_text import labelled
from transitnet.errors import DataWarning, ExperimentInterrupted, TransitnetError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130

_TEMP_NAME = re.compile(r"^\.(?P<target>.+)\.[A-Za-z0-9_]+\.tmp$")

err_console = Console(stderr=True)


def user_path(filename) -> str | None:
    """The path a user gave for `filename`: an atomic write's temp file maps to its target."""
    if filename is None:
        return None
    name = os.fsdecode(filename)
    folder, base = os.path.split(name)
    m = _TEMP_NAME.match(base)
    return os.path.join(folder, m.group("target")) if m else name


def _os_error_message(exc: OSError) -> str:
    paths = [p for p in (user_path(exc.filename), user_path(exc.filename2)) if p]
    # os.replace(temp, target) names both; after mapping they are the same path
    where = " -> ".join(dict.fromkeys(paths))
    prefix = f"{where}: " if where else ""
    if isinstance(exc, IsADirectoryError):
        return f"{prefix}is a folder, expected a file"
    if isinstance(exc, NotADirectoryError):
        return f"{prefix}a part of this path is a file, not a folder"
    if isinstance(exc, FileNotFoundError):
        return f"{prefix}file or folder not found"
    if isinstance(exc, PermissionError):
        return f"{prefix}permission denied"
    if exc.errno == errno.ENOSPC:
        return f"{prefix}no space left on the device"
    reason = exc.strerror or str(exc) or type(exc).__name__
    return f"{prefix}{reason[0].lower() + reason[1:] if reason else reason}"


def user_message(exc: BaseException) -> str | None:
    """The one-line message for an expected failure, or None for a bug (keeps its traceback)."""
    if isinstance(exc, TransitnetError):
        return str(exc)
    if isinstance(exc, OSError):
        return _os_error_message(exc)
    if isinstance(exc, UnicodeDecodeError):  # readers name the file; this is the fallback
        return f"not UTF-8 text ({exc.reason} at byte {exc.start})"
    if isinstance(exc, json.JSONDecodeError):
        return f"invalid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno})"
    if isinstance(exc, MemoryError):
        return "not enough memory for this run"
    return None


def report_error(message: str) -> None:
    """Print `error: message` as one line whatever the terminal width; never as markup, and a
    newline or control character from a file's name or contents is shown escaped."""
    err_console.print(labelled("error:", "bold red", message), highlight=False, soft_wrap=True)


_SHOWN_DATA_WARNINGS: set[str] = set()
"""The data warnings this command has said (or will say at its end): each is said once."""
_PENDING: list[str] = []
"""Data warnings waiting for the command to end well (a refused command says only why)."""


def report_data_warning(message: str) -> None:
    """Queue `warning: message` for stderr, once per command (a city loaded twice says it
    once)."""
    if message in _SHOWN_DATA_WARNINGS:
        return
    _SHOWN_DATA_WARNINGS.add(message)
    _PENDING.append(message)


def data_warnings_shown(messages) -> None:
    """Note data warnings a command printed its own way (`demo`'s city section): said once."""
    _SHOWN_DATA_WARNINGS.update(str(m) for m in messages)


@contextmanager
def data_warnings_as_lines():
    """Within: a DataWarning (a repaired flaw of a city's data) is one line `warning: …` on
    stderr, once per command, without Python's source line, said when the command has ended
    well (`flush_data_warnings`); other libraries' UserWarnings stay silent."""
    _SHOWN_DATA_WARNINGS.clear()  # a new command (CliRunner runs several in one process)
    _PENDING.clear()
    with warnings.catch_warnings():
        original = warnings.showwarning
        warnings.simplefilter("ignore", UserWarning)
        warnings.simplefilter("always", DataWarning)  # deduplicated here, by the text

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, DataWarning):
                report_data_warning(str(message))
            else:
                original(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        try:
            yield
        finally:
            _PENDING.clear()  # what was not flushed (a refused command) is not said


def flush_data_warnings() -> None:
    """Print the queued data warnings (the command ended well)."""
    for message in _PENDING:
        err_console.print(labelled("warning:", "yellow", message), highlight=False,
                          soft_wrap=True)
    _PENDING.clear()


def user_errors(fn):
    """Run a command; turn every expected failure into one line and its exit code."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            with data_warnings_as_lines():
                try:
                    result = fn(*args, **kwargs)
                except typer.Exit as exc:
                    if exc.exit_code in (0, 1):  # a finding (e.g. network check), not an error
                        flush_data_warnings()
                    raise
                flush_data_warnings()
                return result
        except typer.Exit:
            raise
        except (KeyboardInterrupt, ExperimentInterrupted) as exc:
            text = str(exc) if isinstance(exc, ExperimentInterrupted) else "interrupted"
            report_error(text)
            raise typer.Exit(code=EXIT_INTERRUPTED) from None
        except Exception as exc:
            message = user_message(exc)
            if message is None:
                raise
            report_error(message)
            raise typer.Exit(code=EXIT_BAD_INPUT) from None

    return wrapper
