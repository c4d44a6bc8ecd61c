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


@pytest.mark.parametrize("umask, want", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_new_file_gets_the_mode_the_umask_gives(tmp_path, umask, want):
    """Not mkstemp's private 0600: what an ordinary open() would create."""
    import os
    import stat

    old = os.umask(umask)
    try:
        atomic_write_text(tmp_path / "new.txt", "x\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "new.txt").st_mode) == want


def test_replaced_file_keeps_its_mode(tmp_path):
    import os
    import stat

    p = tmp_path / "kept.txt"
    p.write_text("old\n")
    os.chmod(p, 0o640)
    old = os.umask(0o077)
    try:
        atomic_write_text(p, "new\n")
    finally:
        os.umask(old)
    assert p.read_text() == "new\n"
    assert stat.S_IMODE(os.stat(p).st_mode) == 0o640


def test_remove_stale_temp_files_takes_only_the_writers_temp_names(tmp_path):
    from transitnet.atomic import remove_stale_temp_files

    stale = [tmp_path / ".results.csv.k2j3h4.tmp", tmp_path / "sub" / ".a.json.x1.tmp"]
    keep = [tmp_path / "results.csv", tmp_path / "notes.tmp", tmp_path / ".lock"]
    for p in stale + keep:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text("x")
    removed = remove_stale_temp_files(tmp_path)
    assert sorted(removed) == sorted(stale)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)
