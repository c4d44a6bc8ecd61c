"""Atomic writes: an interrupted write leaves the old file and no temporary files behind."""

import pytest

from transitnet.atomic import atomic_path, atomic_write_text


def test_atomic_write_replaces_whole_file(tmp_path):
    p = tmp_path / "sub" / "out.txt"
    atomic_write_text(p, "first\n")
    atomic_write_text(p, "second\n")
    assert p.read_text() == "second\n"
    assert [f.name for f in p.parent.iterdir()] == ["out.txt"]


def test_failed_write_keeps_old_content_and_cleans_up(tmp_path):
    p = tmp_path / "out.txt"
    p.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            with open(tmp, "w") as fh:
                fh.write("half")
            raise RuntimeError("disk full")
    assert p.read_text() == "old\n"
    assert [f.name for f in tmp_path.iterdir()] == ["out.txt"]
