"""Atomic file writes: a file is either its old self or complete, never half-written.

Every writer in the pipeline (route files, results tables, figures, JSON, caches) goes through
`atomic_path`: write to a temporary file `.<name>.<random>.tmp` in the target's folder, then
`os.replace` it into place (atomic on POSIX and Windows); on any error the temporary file is
removed. The result gets the mode an ordinary `open()` would give it (0o666 less the umask, or
the mode of the file it replaces), not `mkstemp`'s private 0600. A process killed outright
(SIGKILL) can still leave a temporary file: `remove_stale_temp_files` clears them.
"""

from __future__ import annotations

import os
import re
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

TEMP_NAME = re.compile(r"^\..+\.tmp$")
"""Names of the temporary files of `atomic_path` (`.<target name>.<random>.tmp`)."""


def current_umask() -> int:
    """The process umask (read without changing it where the OS allows)."""
    try:  # Linux: read it, no window in which another thread sees umask 0
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _target_mode(path: Path) -> int:
    try:
        return stat.S_IMODE(os.stat(path).st_mode)  # keep the mode of the file replaced
    except OSError:
        return 0o666 & ~current_umask()


@contextmanager
def atomic_path(path, *, make_parents: bool = True):
    """Yield a temporary path next to `path`; on success it replaces `path`, else it is removed."""
    path = Path(path)
    if make_parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, _target_mode(path))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def atomic_write_text(path, text: str) -> None:
    """Write `text` to `path` atomically (flushed to disk before the rename), as UTF-8; a lone
    surrogate (a typed path with bytes that are not UTF-8) is written as its escape, `\\udcff`,
    rather than failing the write after the work is done."""
    with atomic_path(path) as tmp:
        with open(tmp, "w", newline="", encoding="utf-8", errors="backslashreplace") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())


def remove_stale_temp_files(folder) -> list[Path]:
    """Delete the temporary files of interrupted atomic writes in `folder` and its subfolders.

    Only safe while no other process writes there (the experiment runner holds its folder's
    lock when it calls this). Returns the paths removed.
    """
    removed = []
    for root, _dirs, files in os.walk(folder):
        for name in files:
            if TEMP_NAME.match(name):
                p = Path(root) / name
                try:
                    p.unlink()
                except FileNotFoundError:
                    continue
                removed.append(p)
    return removed
