"""User-facing errors: bad input is reported with the file, line and value, never a traceback."""

from __future__ import annotations


def plain_value(v) -> str:
    """A value for a message: its repr, but a numpy scalar as the number it holds (`-3.0`, not
    `np.float64(-3.0)`, which means nothing to the user)."""
    if type(v).__module__ == "numpy" and getattr(v, "ndim", None) == 0:
        v = v.item()
    return repr(v)


def shown_text(text, limit: int = 100) -> str:
    """An option's text for a message: its repr (control characters escaped), cut to `limit`
    characters, so a megabyte of input is not echoed back."""
    text = str(text)
    return repr(text if len(text) <= limit else text[:limit] + "…")


class TransitnetError(Exception):
    """Base class of every error the CLI reports to the user (exit code 2)."""


class DataError(TransitnetError):
    """Malformed or inconsistent input data.

    The message names the file, the 1-based line (where known) and the offending value.
    """

    def __init__(self, message: str, file: str | None = None, line: int | None = None,
                 value: object = None):
        self.file, self.line, self.value = file, line, value
        where = ""
        if file is not None:
            where = f"{file}"
            if line is not None:
                where += f", line {line}"
            where += ": "
        super().__init__(f"{where}{message}")


class RouteError(TransitnetError):
    """A route or route network that breaks the transit rules (docs/model.md §3).

    `route` is the 0-based position of the offending route in its network (None: the network as
    a whole), so that a reader of a routes file can add the file and line to the message.
    """

    def __init__(self, message: str, route: int | None = None):
        self.route = route
        super().__init__(message)


class ExperimentInterrupted(TransitnetError):
    """Ctrl-C during an experiment: the rows already recorded are kept, a rerun resumes."""

    def __init__(self, message: str = "interrupted; rerun the same command to resume"):
        super().__init__(message)


class DataWarning(UserWarning):
    """Something in a city's own data that was repaired, not refused (e.g. a route's stops that
    are not adjacent, expanded along the road). Python callers get an ordinary warning; the
    command line shows each one once per command as one line `warning: …` (cli.errors)."""
