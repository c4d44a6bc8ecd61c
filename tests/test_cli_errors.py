"""The CLI's one error funnel: each expected failure class becomes one line and its exit code."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys

import pytest
import typer
from typer.testing import CliRunner

from transitnet.cli.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, user_errors, user_path
from transitnet.errors import DataError, ExperimentInterrupted

runner = CliRunner()


def _app_raising(exc: BaseException) -> typer.Typer:
    """A one-command app whose command raises `exc` inside the funnel."""
    app = typer.Typer()

    @app.command()
    @user_errors
    def boom():
        raise exc

    return app


def _run(exc: BaseException):
    return runner.invoke(_app_raising(exc), [])


def _one_error_line(res) -> str:
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1, res.output
    assert lines[0].startswith("error: ") and "Traceback" not in res.output
    return lines[0][len("error: "):]


@pytest.mark.parametrize("exc, expected", [
    (DataError("negative demand -1", file="demand.csv", line=7), "demand.csv, line 7: negative demand -1"),
    (FileNotFoundError(errno.ENOENT, "No such file or directory", "routes.json"),
     "routes.json: file or folder not found"),
    (IsADirectoryError(errno.EISDIR, "Is a directory", "runs/out"), "runs/out: is a folder, expected a file"),
    (NotADirectoryError(errno.ENOTDIR, "Not a directory", "notes.txt/x.json"),
     "notes.txt/x.json: a part of this path is a file, not a folder"),
    (PermissionError(errno.EACCES, "Permission denied", "/ro/m.json"), "/ro/m.json: permission denied"),
    (OSError(errno.ENOSPC, "No space left on device"), "no space left on the device"),
    (OSError(errno.EIO, "Input/output error", "disk.csv"), "disk.csv: input/output error"),
    (UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte"), "not UTF-8 text (invalid start byte at byte 0)"),
    (json.JSONDecodeError("Expecting value", "[\n  x", 4), "invalid JSON: Expecting value (line 2, column 3)"),
    (MemoryError(), "not enough memory for this run"),
])
def test_expected_failures_are_one_line_exit_2(exc, expected):
    res = _run(exc)
    assert res.exit_code == EXIT_BAD_INPUT
    assert _one_error_line(res) == expected


def test_an_atomic_writes_temp_file_is_reported_as_its_target():
    """The temporary file `.m.json.k3j2_x9a.tmp` of an atomic write is the user's m.json."""
    tmp = os.path.join("/ro", ".m.json.k3j2_x9a.tmp")
    res = _run(PermissionError(errno.EACCES, "Permission denied", tmp))
    assert _one_error_line(res) == "/ro/m.json: permission denied"
    # os.replace(temp, target) names both: reported once, as the target
    res = _run(IsADirectoryError(errno.EISDIR, "Is a directory", tmp, "/ro/m.json"))
    assert _one_error_line(res) == "/ro/m.json: is a folder, expected a file"
    assert user_path("/a/.results.csv.abc_1234.tmp") == "/a/results.csv"
    assert user_path("/a/.hidden.json") == "/a/.hidden.json"  # not a temp name: unchanged


def test_ctrl_c_is_one_line_exit_130():
    res = _run(KeyboardInterrupt())
    assert res.exit_code == EXIT_INTERRUPTED == 130
    assert _one_error_line(res) == "interrupted"
    res = _run(ExperimentInterrupted())
    assert res.exit_code == 130
    assert "rerun the same command to resume" in _one_error_line(res)


def test_a_bug_keeps_its_traceback():
    """Only expected failure classes are turned into messages; a bug is not hidden."""
    res = _run(ZeroDivisionError("division by zero"))
    assert res.exit_code == 1 and isinstance(res.exception, ZeroDivisionError)


def test_every_command_runs_inside_the_funnel():
    from transitnet.cli import app

    def commands(typer_app):
        for c in typer_app.registered_commands:
            yield c.callback
        for g in typer_app.registered_groups:
            yield from commands(g.typer_instance)

    callbacks = list(commands(app))
    assert len(callbacks) >= 6
    for cb in callbacks:  # functools.wraps leaves the wrapped function at __wrapped__
        assert getattr(cb, "__wrapped__", None) is not None, cb.__name__
        assert cb.__code__ is user_errors(lambda: None).__code__, cb.__name__


def test_a_folder_given_for_a_file_is_not_file_not_found(tmp_path):
    from transitnet.cli import app

    (tmp_path / "routes").mkdir()
    res = runner.invoke(app, ["static-eval", "--city", "mandl", "--routes", str(tmp_path / "routes")])
    assert res.exit_code == 2
    assert _one_error_line(res) == f"{tmp_path / 'routes'}: is a folder, expected a file"
    res = runner.invoke(app, ["city", "show", str(tmp_path / "nope.csv")])
    assert res.exit_code == 2 and "nope.csv" in res.output
    (tmp_path / "nodes.csv").write_text("name,x,y\n")
    res = runner.invoke(app, ["city", "show", str(tmp_path / "nodes.csv")])
    assert res.exit_code == 2 and "is a file, expected a city folder" in _one_error_line(res)


def test_non_utf8_routes_file_names_the_file(tmp_path):
    from transitnet.cli import app

    f = tmp_path / "latin1.json"
    f.write_bytes('[{"name": "Zürich", "nodes": ["1", "2"]}]'.encode("latin-1"))
    res = runner.invoke(app, ["static-eval", "--city", "mandl", "--routes", str(f)])
    assert res.exit_code == 2
    msg = _one_error_line(res)
    assert str(f) in msg and "not UTF-8" in msg


def test_offline_download_prints_only_the_error(tmp_path, data_dir):
    """No "Downloading data from ..." line before the error (a real process, real stderr)."""
    (tmp_path / "no_data").mkdir()
    env = dict(os.environ, TRANSITNET_DATA=str(tmp_path / "no_data"),
               TRANSITNET_CACHE=str(tmp_path / "cache"),
               TRANSITNET_DATA_URL="http://127.0.0.1:9", COLUMNS="60")
    for var in ("http_proxy", "https_proxy", "HTTP_PROXY", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"):
        env.pop(var, None)
    p = subprocess.run([sys.executable, "-m", "transitnet.cli", "city", "show", "sioux_falls"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, p.stderr
    lines = [ln for ln in (p.stdout + p.stderr).splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    assert "download failed" in lines[0] and "Downloading" not in lines[0]
