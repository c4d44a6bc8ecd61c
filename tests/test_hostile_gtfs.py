"""Hostile and broken GTFS input (issue 17): zip bombs and hostile archives refused before a byte
is inflated (nothing extracted, memory bounded), every broken table a one-line error naming the
feed, the member and the line, a feed held to the same route rules as a routes file, and the
export's dates and clock checked once."""

from __future__ import annotations

import json
import os
import re
import tempfile
import time
import tracemalloc
import zipfile

import numpy as np
import pytest
from typer.testing import CliRunner

from transitnet.cli import app
from transitnet.data.city import City
from transitnet.errors import DataError, RouteError, TransitnetError
from transitnet.network import RouteNetwork
from transitnet.data import gtfs_feed
from transitnet.data.gtfs_feed import read_feed
from transitnet.outputs.gtfs import feed_tables, parse_clock, parse_date, write_feed_zip
from transitnet.outputs.gtfs_import import read_gtfs_network

runner = CliRunner()


def _line_city():
    """Three nodes 600 m apart near Bloomington (UTM 16N)."""
    dem = np.zeros((3, 3))
    dem[0, 2] = dem[2, 0] = 20.0
    return City(name="line", node_ids=["a", "b", "c"],
                xy=np.array([[536000.0, 4335000.0], [536600.0, 4335000.0], [537200.0, 4335000.0]]),
                link_ends=np.array([[0, 1], [1, 2]]), link_length=np.array([600.0, 600.0]),
                link_speed=np.array([10.0, 10.0]), demand=dem, crs="EPSG:32616")


def _members(c=None) -> dict[str, bytes]:
    """The members of a good feed of the line city's one route a-b-c."""
    c = c or _line_city()
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "f.zip")
        write_feed_zip(feed_tables(c, RouteNetwork(c, [(0, 1, 2)]), alpha=1.0,
                                   start_date="20260105"), path)
        with zipfile.ZipFile(path) as zf:
            return {n: zf.read(n) for n in zf.namelist()}


def _zip(path, members: dict[str, bytes], **kw):
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, **kw) as zf:
        for n, data in members.items():
            zf.writestr(n, data)
    return path


def _edit(members, name, fn) -> dict[str, bytes]:
    """`members` with member `name`'s text replaced by fn(text)."""
    out = dict(members)
    out[name] = fn(members[name].decode()).encode()
    return out


def _err(fn, *args, **kw) -> str:
    with pytest.raises(TransitnetError) as info:
        fn(*args, **kw)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def _tmp_entries() -> set[str]:
    return set(os.listdir(tempfile.gettempdir()))


# ----------------------------------------------------------------------------------------------
# archives
# ----------------------------------------------------------------------------------------------
def test_a_real_zip_bomb_is_refused_before_inflating(tmp_path):
    """A stops.txt of 200 MiB of zeros deflates to ~200 KiB: refused by its ratio from the
    archive's directory, fast, in little memory, with nothing written to disk."""
    path = tmp_path / "bomb.zip"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for n, data in _members().items():
            if n != "stops.txt":
                zf.writestr(n, data)
        with zf.open("stops.txt", "w", force_zip64=True) as f:
            f.write(b"stop_id,stop_name,stop_lat,stop_lon\n")
            chunk = b"0" * (10 * 2**20)
            for _ in range(20):
                f.write(chunk)
    assert path.stat().st_size < 2**20
    read_gtfs_network(_zip(tmp_path / "good.zip", _members()), _line_city())  # imports warm
    before = _tmp_entries()
    tracemalloc.start()
    t0 = time.monotonic()
    try:
        msg = _err(read_gtfs_network, path, _line_city())
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert time.monotonic() - t0 < 5 and peak < 20 * 2**20
    assert re.search(r"bomb\.zip, member 'stops\.txt': expands [\d,]+-fold .* the limit is "
                     r"100-fold \(a zip bomb\?\)", msg), msg
    assert _tmp_entries() == before
    # the commands say the same in one line
    for cmd in (["simulate", "--city", "bloomington", "--routes", str(path), "--alpha", "0.3"],
                ["network", "check", "--city", "bloomington", "--routes", str(path)],
                ["map", "--city", "bloomington", "--routes", f"gtfs:{path}", "--out",
                 str(tmp_path / "m.html")]):
        r = runner.invoke(app, cmd)
        assert r.exit_code == 2 and "zip bomb" in r.output and "Traceback" not in r.output, cmd
        assert r.output.count("\n") <= 2, r.output
    assert not (tmp_path / "m.html").exists() and _tmp_entries() == before


def test_member_size_total_and_count_limits(tmp_path, monkeypatch):
    good = _zip(tmp_path / "good.zip", _members())
    net, _ = read_gtfs_network(good, _line_city())  # within the limits: read
    assert net.routes[0].nodes == (0, 1, 2)
    monkeypatch.setattr(gtfs_feed, "MAX_MEMBER_BYTES", 300)
    msg = _err(read_feed, good)
    assert re.search(r"good\.zip, member '(shapes|stop_times|routes)\.txt': expands to [\d.]+ KiB; "
                     r"the limit is 0\.3 KiB per member", msg), msg
    monkeypatch.setattr(gtfs_feed, "MAX_MEMBER_BYTES", 2**20)
    monkeypatch.setattr(gtfs_feed, "MAX_FEED_BYTES", 1000)
    assert "good.zip: not a GTFS feed: the members expand to" in _err(read_feed, good)
    monkeypatch.setattr(gtfs_feed, "MAX_FEED_BYTES", 2**30)
    many = _zip(tmp_path / "many.zip", {**_members(), **{f"x{k}.txt": b"" for k in range(200)}})
    msg = _err(read_feed, many)
    assert "many.zip: not a GTFS feed: the archive holds 209 members; the limit is 200" in msg
    # a small member may deflate well: the ratio is checked above 1 MiB only
    small = _zip(tmp_path / "small.zip", {**_members(), "notes.txt": b"0" * 500_000})
    assert read_feed(small).stops is not None
    # a folder feed: the same per-table and total limits
    folder = tmp_path / "dir"
    folder.mkdir()
    for n, data in _members().items():
        (folder / n).write_bytes(data)
    monkeypatch.setattr(gtfs_feed, "MAX_MEMBER_BYTES", 300)
    assert re.search(r"dir/\w+\.txt: is [\d.]+ KiB; the limit is 0\.3 KiB per table",
                     _err(read_feed, folder))


@pytest.mark.parametrize("name", ["../stops.txt", "/etc/stops.txt", "a/../../b.txt",
                                  "..\\..\\stops.txt", "C:\\feed\\stops.txt", "x/.."])
def test_zip_slip_members_are_refused(tmp_path, name):
    path = _zip(tmp_path / "slip.zip", {**_members(), name: b"stop_id\n1\n"})
    msg = _err(read_feed, path)
    assert msg.startswith(f"{path}, member {name!r}: refused: an absolute path or a '..'")


def test_not_a_zip_truncated_empty_encrypted_damaged_duplicate(tmp_path):
    good = _zip(tmp_path / "good.zip", _members()).read_bytes()
    cases = {"text.zip": b"stop_id,stop_lat\n1,2\n", "empty.zip": b"",
             "truncated.zip": good[: len(good) // 2]}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        msg = _err(read_feed, tmp_path / name)
        assert msg.startswith(f"{tmp_path / name}: not a readable GTFS feed (not a zip "
                              f"archive"), msg
    # its head cut off: the directory is read, the members are not where it says
    (tmp_path / "tail.zip").write_bytes(good[len(good) // 3:])
    assert re.match(rf"{re.escape(str(tmp_path))}/tail\.zip, member \w+\.txt: a damaged member",
                    _err(read_feed, tmp_path / "tail.zip"))
    # an encrypted member: the flag bit set in the archive's directory
    enc = _zip(tmp_path / "enc.zip", _members())
    raw = bytearray(enc.read_bytes())
    k = raw.index(b"PK\x01\x02")  # the directory's first entry
    while raw[k + 46: k + 46 + 9] != b"stops.txt":
        k = raw.index(b"PK\x01\x02", k + 4)
    raw[k + 8] |= 0x1  # general purpose flag bit 0: encrypted (the directory's copy)
    enc.write_bytes(bytes(raw))
    assert "enc.zip, member 'stops.txt': is encrypted" in _err(read_feed, enc)
    # a damaged member: its deflated bytes overwritten (the directory intact)
    members = _members()
    dam = _zip(tmp_path / "dam.zip", members)
    with zipfile.ZipFile(dam) as zf:
        info = zf.getinfo("stop_times.txt")
    raw = bytearray(dam.read_bytes())
    start = info.header_offset + 30 + len(info.filename.encode()) + len(info.extra)
    raw[start + 5: start + 25] = b"\xff" * 20
    dam.write_bytes(bytes(raw))
    msg = _err(read_feed, dam)
    assert msg.startswith(f"{dam}, member stop_times.txt: a damaged member"), msg
    dup = tmp_path / "dup.zip"
    with pytest.warns(UserWarning):  # zipfile warns of the duplicate name it writes
        with zipfile.ZipFile(dup, "w") as zf:
            for n, data in members.items():
                zf.writestr(n, data)
            zf.writestr("stops.txt", members["stops.txt"])
    assert "dup.zip, member 'stops.txt': appears twice" in _err(read_feed, dup)


# ----------------------------------------------------------------------------------------------
# tables
# ----------------------------------------------------------------------------------------------
def _header_only(text: str) -> str:
    return text.split("\n", 1)[0] + "\n"


BROKEN = [
    ("trips.txt", _header_only, r"member trips\.txt: has a header but no rows \(0 trips\): "
                                r"nothing to import"),
    ("stop_times.txt", lambda t: "", r"member stop_times\.txt: is an empty file \(0 stop times\)"),
    ("stops.txt", _header_only, r"member stops\.txt: has a header but no rows \(0 stops\)"),
    ("trips.txt", lambda t: t.replace("route_1,weekday,route_1_1", "zzz,weekday,route_1_1"),
     r"member trips\.txt, line 3: trip 'route_1_1' names route_id 'zzz', which routes\.txt "
     r"lacks"),
    ("stop_times.txt", lambda t: t.replace("route_1_1,", "ghost,", 1),
     r"member stop_times\.txt, line 5: names trip_id 'ghost', which trips\.txt lacks"),
    ("stop_times.txt", lambda t: t.replace(",b,2,", ",nowhere,2,", 1),
     r"member stop_times\.txt, line 3: names stop_id 'nowhere', which stops\.txt lacks"),
    ("stops.txt", lambda t: re.sub(r"(\nb,node b,)[^,]*", r"\1", t),
     r"member stops\.txt, line 3: stop 'b' has no valid position \(stop_lat empty, stop_lon "
     r"-86\.\d+; latitude -90\.\.90"),
    ("stops.txt", lambda t: re.sub(r"(\nb,node b,)[^,]*", r"\1abc", t),
     r"member stops\.txt, line 3: stop_lat must be a number, got 'abc'"),
    ("stops.txt", lambda t: re.sub(r"(\nc,node c,)[^,]*", r"\g<1>95.0", t),
     r"member stops\.txt, line 4: stop 'c' has no valid position \(stop_lat 95, stop_lon -86"),
    ("stops.txt", lambda t: re.sub(r"(\nc,node c,[^,]*,)[^,]*", r"\1inf", t),
     r"member stops\.txt, line 4: stop_lon must be a number, got 'inf'"),
    ("stop_times.txt", lambda t: t.replace(",b,2,", ",b,two,", 1),
     r"member stop_times\.txt, line 3: stop_sequence must be a whole number in "
     r"-2147483648\.\.2147483647, got 'two'"),
    ("stop_times.txt", lambda t: t.replace(",b,2,", ",b,1,", 1),
     r"member stop_times\.txt, line 3: trip 'route_1_0' has two stops at stop_sequence 1"),
    ("stops.txt", lambda t: t.replace("stop_lat", "latitude"),
     r"member stops\.txt, line 1: lacks the column stop_lat \(header: stop_id, stop_name, "
     r"latitude"),
    ("stops.txt", lambda t: t + "a,again,39.1,-86.5,0\n",
     r"member stops\.txt, line 5: stop_id 'a' appears twice \(also line 2\)"),
    ("stops.txt", lambda t: t.replace("\nb,node b,", "\nb,node b,1,2,"),
     r"member stops\.txt, line 3: expected 5 fields \(as in the header\), saw 7"),
    ("trips.txt", lambda t: t.replace("\nroute_1,weekday,route_1_1", "\nroute_1,weekday,"),
     r"member trips\.txt, line 3: trip_id is empty"),
    ("frequencies.txt", lambda t: t.replace(",0\n", ",0\n", 1).replace(
        t.split("\n")[1].split(",")[3], "0", 1),
     r"member frequencies\.txt, line 2: headway_secs must be a whole number of seconds >= 1, "
     r"got 0"),
    ("frequencies.txt", lambda t: t.replace(t.split("\n")[1].split(",")[3], "99999", 1),
     r"member frequencies\.txt, line 2: headway_secs must be a whole number in "
     r"-32768\.\.32767, got '99999'"),
]


@pytest.mark.parametrize("member,edit,pattern", BROKEN,
                         ids=[f"{m}-{k}" for k, (m, _, _) in enumerate(BROKEN)])
def test_broken_tables_name_member_and_line(tmp_path, member, edit, pattern):
    path = _zip(tmp_path / "feed.zip", _edit(_members(), member, edit))
    msg = _err(read_gtfs_network, path, _line_city())
    assert re.search(pattern, msg), msg
    assert msg.startswith(str(path))


def test_missing_tables_are_named(tmp_path):
    m = _members()
    for drop, named in ((["routes.txt"], "routes.txt"), (["trips.txt", "stops.txt"],
                                                         "stops.txt, trips.txt")):
        path = _zip(tmp_path / "f.zip", {n: d for n, d in m.items() if n not in drop})
        msg = _err(read_gtfs_network, path, _line_city())
        assert msg == (f"{path}: the feed lacks {named} (an import needs stops.txt, routes.txt, "
                       f"trips.txt and stop_times.txt)")
    # a member in a subfolder is not read (as gtfs-kit): the feed lacks it
    path = _zip(tmp_path / "sub.zip", {("gtfs/" + n if n == "trips.txt" else n): d
                                      for n, d in m.items()})
    assert "lacks trips.txt" in _err(read_gtfs_network, path, _line_city())


def test_encodings_bom_latin1_utf16(tmp_path):
    c = _line_city()
    m = _members()
    # a UTF-8 BOM (as Excel writes) is dropped: the same network
    bom = _zip(tmp_path / "bom.zip", {n: (b"\xef\xbb\xbf" + d) for n, d in m.items()})
    assert read_gtfs_network(bom, c)[0].routes[0].nodes == (0, 1, 2)
    assert list(read_feed(bom).stops.columns)[0] == "stop_id"
    latin = _edit(m, "stops.txt", lambda t: t.replace("node b", "Zürich"))
    latin["stops.txt"] = latin["stops.txt"].decode().encode("latin-1")
    msg = _err(read_gtfs_network, _zip(tmp_path / "l1.zip", latin), c)
    assert re.search(r"l1\.zip, member stops\.txt, line 3: not UTF-8 text \(byte b'\\xfc' at "
                     r"column \d+\); save the file as UTF-8", msg), msg
    u16 = dict(m, **{"trips.txt": m["trips.txt"].decode().encode("utf-16")})
    msg = _err(read_gtfs_network, _zip(tmp_path / "u16.zip", u16), c)
    assert "u16.zip, member trips.txt, line 1: not UTF-8 text" in msg
    # through a command: one line, exit 2
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes",
                            str(tmp_path / "l1.zip")])
    assert r.exit_code == 2 and "not UTF-8 text" in r.output and "Traceback" not in r.output


# ----------------------------------------------------------------------------------------------
# one rule check for every route source
# ----------------------------------------------------------------------------------------------
def _verdict(r) -> tuple[int, str]:
    """(exit code, the message without its location: 'route ...' or 'network has ...')."""
    if r.exit_code == 0:
        return 0, "valid"
    line = r.output.strip().splitlines()[-1]
    m = re.search(r"((?:route '[^']*'|network has).*)$", line)
    return r.exit_code, m.group(1) if m else line


def test_feed_and_json_of_one_network_get_one_verdict(data_dir, bloomington, tmp_path):
    feed = tmp_path / "feed.zip"
    r = runner.invoke(app, ["export", "gtfs", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--start-date", "20260105", "--out", str(feed)])
    assert r.exit_code == 0, r.output
    net = RouteNetwork.existing(bloomington)
    js = tmp_path / "net.json"
    js.write_text(json.dumps([{"name": r_.name, "nodes": bloomington.ids(r_.nodes)}
                              for r_ in net.routes]))
    verdicts = {}
    for extra in ([], ["--n-routes", "5", "--max-nodes", "6"], ["--max-nodes", "24"],
                  ["--n-routes", "5", "--max-nodes", "24"], ["--min-nodes", "9",
                                                            "--max-nodes", "24"]):
        got = {}
        for src in (str(feed), f"gtfs:{feed}", str(js)):
            r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", src,
                                    *extra])
            got[src] = _verdict(r)
            assert "Traceback" not in r.output
        assert len(set(got.values())) == 1, (extra, got)
        verdicts[tuple(extra)] = got[str(js)]
    assert verdicts[()] == (2, "route '1': has 18 nodes; allowed 2..14")
    assert verdicts[("--n-routes", "5", "--max-nodes", "6")] == (
        2, "route '1': has 18 nodes; allowed 2..6")
    assert verdicts[("--max-nodes", "24")] == (0, "valid")
    assert verdicts[("--n-routes", "5", "--max-nodes", "24")] == (
        2, "network has 16 routes; bloomington requires 5")
    assert verdicts[("--min-nodes", "9", "--max-nodes", "24")] == (
        2, "route '2 South': has 8 nodes; allowed 9..24")
    # the feed's message names the member and the route's line in routes.txt
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", str(feed),
                            "--n-routes", "5", "--max-nodes", "6"])
    assert f"{feed}, member routes.txt, line 2: route '1'" in r.output
    # 'existing': the city's own limits do not apply to its published routes; typed ones do
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", "existing"])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["network", "check", "--city", "bloomington", "--routes", "existing",
                            "--n-routes", "5", "--max-nodes", "6"])
    assert _verdict(r) == (2, "route '1': has 18 nodes; allowed 2..6")
    # the library call takes the same constraints
    from transitnet.cli.support import design_constraints

    with pytest.raises(RouteError, match=r"network has 16 routes; bloomington requires 5"):
        read_gtfs_network(feed, bloomington,
                          constraints=design_constraints(bloomington, 5, None, 24))
    # without design rules (simulate, map) a feed is read as it is
    assert read_gtfs_network(feed, bloomington)[0].n_routes == 16


# ----------------------------------------------------------------------------------------------
# the export's dates and clock
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["99991231", "00010101", "18991231", "20990102", "20260230",
                                   "2026010", " 20260105", "２０２６０１０５", "20261301", ""])
def test_start_date_out_of_range_is_one_line(data_dir, tmp_path, value):
    out = tmp_path / "f.zip"
    r = runner.invoke(app, ["export", "gtfs", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--start-date", value, "--out", str(out)])
    assert r.exit_code == 2 and not out.exists()
    assert ("--start-date must be a real calendar date YYYYMMDD from 19000101 to 20990101 (the "
            "365-day calendar must end by 20991231); got") in r.output, r.output
    assert "Traceback" not in r.output and "extra space" not in r.output


def test_date_and_clock_bounds():
    assert parse_date("19000101").year == 1900 and parse_date("20990101").day == 1
    assert parse_date("20991201", days=31).month == 12  # a shorter calendar may start later
    with pytest.raises(TransitnetError, match="from 19000101 to 20991202"):
        parse_date("20991203", days=30)
    with pytest.raises(DataError.__mro__[1], match="--service-start must be a time HH:MM:SS"):
        parse_clock("24:00")
    assert parse_clock("47:59:59") == 47 * 3600 + 59 * 60 + 59 and parse_clock("7:00:00") == 25200
    for bad in ("48:00:00", "+7:00:00", " 07:00:00", "07:60:00", "０7:00:00", "7:0:00"):
        with pytest.raises(TransitnetError, match="from 00:00:00 to 47:59:59"):
            parse_clock(bad)


def test_start_date_at_the_end_of_the_range_exports(data_dir, tmp_path):
    out = tmp_path / "f.zip"
    r = runner.invoke(app, ["export", "gtfs", "--city", "bloomington", "--routes", "existing",
                            "--alpha", "0.3", "--start-date", "20990101", "--out", str(out)])
    assert r.exit_code == 0 and "gtfs-kit validate: no errors" in r.output, r.output
    cal = read_feed(out).calendar
    assert (cal.start_date.iloc[0], cal.end_date.iloc[0]) == ("20990101", "20991231")
