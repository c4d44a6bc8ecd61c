"""Outputs never overwrite inputs: one check for every command that writes a file or folder.

`simulate --json routes.json` once replaced the routes file it had just read. Paths are compared
after resolving symbolic links (and as the same file on disk, which also catches hard links).
"""

from __future__ import annotations

import os
from typing import Iterable

from transitnet.errors import TransitnetError


def _same(a: str, b: str) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet): not the same file
        return False


def refuse_overwriting_inputs(output, inputs: Iterable, *, option: str = "--json") -> None:
    """TransitnetError when the file `output` (given as `option`) is one of `inputs`.

    A command that writes a folder checks each file it will write there."""
    if output is None:
        return
    out = os.fspath(output)
    for inp in inputs:
        if inp is not None and _same(out, os.fspath(inp)):
            raise TransitnetError(f"{option} {out}: is an input of this command "
                                  f"({os.fspath(inp)}); choose another output file")


def city_input_files(city) -> list[str]:
    """The files a city was read from (none for a city built in code)."""
    return list(getattr(city, "source_files", ()) or ())
