"""The bus trace in every BUSLOG format, serial.log, summary.json and the console, read back as a
user would: python-can's `can.LogReader`, a line count, `json`, `python -m wire.sim --help`."""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

import can
import pytest

from wire.config import RunConfig
from wire.inproc import run_inprocess
from wire.sim import VARIABLES, print_map

ROOT = Path(__file__).resolve().parents[1]
RUN = dict(mission="wander", room="empty", seed=1, until_s=3)     # first bus cycle at 2.000002 s


def bus_messages(out: Path, fmt: str) -> list[can.Message]:
    return list(can.LogReader(str(out / f"bus.{fmt}")))


@pytest.fixture(scope="module")
def asc(tmp_path_factory):
    """The reference run's cycles, from bus.asc: (address, data, is_rx, timestamp, channel)."""
    out = tmp_path_factory.mktemp("asc")
    run_inprocess(out_dir=out, **RUN)
    rows = [(m.arbitration_id, bytes(m.data), m.is_rx, m.timestamp, m.channel)
            for m in bus_messages(out, "asc")]
    assert len(rows) > 4000 and rows[0][3] == 2.000002 and rows[0][4] == 0
    return rows


def run_format(tmp_path: Path, fmt: str) -> list[can.Message]:
    run_inprocess(out_dir=tmp_path, bus_format=fmt, **RUN)
    return bus_messages(tmp_path, fmt)


def test_blf_reads_back_every_cycle_at_its_virtual_time(asc, tmp_path):
    got = run_format(tmp_path, "blf")
    assert len(got) == len(asc)
    for m, (address, data, is_rx, t, channel) in zip(got, asc):
        assert (m.arbitration_id, bytes(m.data), m.is_rx, m.channel) == (address, data, is_rx, channel)
        assert round(m.timestamp, 6) == t                   # ASC keeps microseconds
    assert got[0].timestamp == pytest.approx(2.000002, abs=1e-6)     # not 2.0 s early


def test_blf_holds_each_cycles_own_nanosecond(tmp_path):
    """The writer's truncating `int(t * 1e9)` lands on the cycle's ns (a time whose float is
    below it would lose a ns without the half ns the writer adds)."""
    from wire.buslog import VirtualTimeBLFWriter
    cycles = [(2_000_002_000, 0x303, 0x80, False), (2_990_079_123, 0x300, 0xFF, True),
              (123_456_789_999, 0x301, 0x01, False), (7, 0x302, 0x00, True)]
    w = VirtualTimeBLFWriter(str(tmp_path / "t.blf"))
    w.log_cycles(sorted(cycles))
    w.stop()
    got = [(round(m.timestamp * 1e9), m.arbitration_id, m.data[0], m.is_rx)
           for m in can.LogReader(str(tmp_path / "t.blf"))]
    assert got == sorted(cycles)


def test_blf_is_the_same_bytes_every_run(tmp_path):
    """No wall time in the header: two equal runs give equal files."""
    run_inprocess(out_dir=tmp_path / "a", bus_format="blf", **RUN)
    run_inprocess(out_dir=tmp_path / "b", bus_format="blf", **RUN)
    assert (tmp_path / "a/bus.blf").read_bytes() == (tmp_path / "b/bus.blf").read_bytes()


def test_log_reads_back_at_virtual_time_since_power_on(asc, tmp_path):
    got = run_format(tmp_path, "log")
    assert (tmp_path / "bus.log").read_text().startswith("(2.000002) can0 303#80 T\n")
    assert [(m.arbitration_id, bytes(m.data), m.is_rx, m.timestamp) for m in got] == \
        [row[:4] for row in asc]
    assert {m.channel for m in got} == {"can0"}            # candump's name for channel 0


def test_csv_warns_once_and_keeps_what_the_format_has(asc, tmp_path, capsys):
    got = run_format(tmp_path, "csv")
    err = [line for line in capsys.readouterr().err.splitlines() if "BUSLOG=csv" in line]
    assert len(err) == 1 and "direction" in err[0] and "channel" in err[0]
    assert [(m.arbitration_id, bytes(m.data), m.timestamp) for m in got] == \
        [(a, d, t) for a, d, _, t, _ in asc]
    # what the format cannot carry, as the warning says: every write reads back as a read
    assert {m.is_rx for m in got} == {True} and {m.channel for m in got} == {None}
    assert not all(row[2] for row in asc)


def test_the_five_process_csv_run_warns_on_stderr(tmp_path):
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=empty", "UNTIL=0.5",
                        "BUSLOG=csv", f"OUT={tmp_path / 'run'}"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert sum("BUSLOG=csv" in line for line in r.stderr.splitlines()) == 1


def test_wire_buslog_converts_between_the_formats_keeping_virtual_time(tmp_path):
    """python-can's own ASC writer would rebase to the first message (at 0.000000, 1970); the
    converter's round trip asc -> blf -> asc gives the run's bus.asc back byte for byte."""
    run_inprocess(out_dir=tmp_path / "run", **RUN)
    src = tmp_path / "run" / "bus.asc"
    for argv in ((src, tmp_path / "x.blf"), (tmp_path / "x.blf", tmp_path / "x.asc"),
                 (tmp_path / "x.asc", tmp_path / "x.log")):
        r = subprocess.run([sys.executable, "-m", "wire.buslog", *map(str, argv)], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
    assert (tmp_path / "x.asc").read_bytes() == src.read_bytes()
    first = next(iter(can.LogReader(str(tmp_path / "x.log"))))
    assert first.timestamp == 2.000002 and not first.is_rx


# ------------------------------------------------------------------------------------ serial.log
def serial(out: Path) -> tuple[list[str], list[list[str]]]:
    lines = (out / "serial.log").read_text().splitlines()
    return [x for x in lines if x.startswith("#")], [x.split() for x in lines if not x.startswith("#")]


def test_serial_log_has_a_header_and_one_line_per_byte(tmp_path):
    s = run_inprocess("map", "thesis-fig81", seed=1, until_s=10, out_dir=tmp_path)
    comments, rows = serial(tmp_path)
    assert comments[1].split()[1:5] == ["t_s", "byte", "char", "rx"]
    assert len(rows) == s["sonar"]["bytes"] > 500
    assert all(len(r) == 4 for r in rows)                  # no space char splits a line
    times = [float(r[0]) for r in rows]
    assert times == sorted(times) and len(set(times)) == len(times)
    assert {r[3] for r in rows} == {"ok", "OE"}            # overruns before the program reads
    assert all(r[3] == "ok" for r in rows if float(r[0]) > 2.1)
    assert bytes(int(r[1], 16) for r in rows[:1]) == b"S"


def test_a_receive_error_is_on_its_bytes_own_line(tmp_path):
    faults = tmp_path / "f.toml"
    faults.write_text('[[fault]]\nid = "brk"\nwire = "sonar-serial"\nkind = "break"\nstart = 5.0\n'
                      'duration = 1.0\n\n[[fault]]\nid = "slow"\nwire = "sonar-serial"\n'
                      'kind = "baud-drift"\npercent = 8.0\nstart = 10.0\nduration = 3.0\n')
    s = run_inprocess("cruise", "empty", seed=1, until_s=16, out_dir=tmp_path / "run",
                      faults=str(faults))
    comments, rows = serial(tmp_path / "run")
    assert len(rows) == s["sonar"]["bytes"]                # errors add no lines
    fe = [r for r in rows if "FE" in r[3]]
    assert fe and all(10.0 <= float(r[0]) < 13.1 and ":" in r[3] for r in fe)   # with what it took
    assert any(r[3].startswith("ok:") for r in rows)      # a wrong byte taken without an error
    held = [r for r in rows if 5.0 < float(r[0]) < 5.99]
    assert held and {r[3] for r in held} == {"none"}       # the line held at space: no character
    brk = [c for c in comments if " rx 00 BI,FE" in c]
    assert len(brk) == 1 and 5.0 <= float(brk[0].split()[1]) < 5.01


def test_bytes_the_run_ended_on_are_listed_as_end(tmp_path):
    """A run that ends inside a packet (the first leaves at 0.318 s, 121 ms long): the bytes of the
    last quantum never reach COM2 (the line is a quantum behind) and a byte whose stop bit comes
    after the end is undecided; serial.log still lists every byte the board sent, with rx `end`,
    as sigrok decodes them from wires.vcd's TXD; the five processes write the same file."""
    s = run_inprocess("cruise", "empty", seed=1, until_s=0.4, out_dir=tmp_path / "one", vcd=True)
    _, rows = serial(tmp_path / "one")
    assert len(rows) == s["sonar"]["bytes"] == 20
    ended = [r for r in rows if r[3] == "end"]
    assert ended == rows[-len(ended):] and 1 <= len(ended) <= 3
    assert all(float(r[0]) + 9.5 / 2400 > 0.395 for r in ended)   # stop bit after the last feed
    assert {r[3] for r in rows[:-len(ended)]} == {"ok", "OE"}
    from tests.test_vcd import sigrok
    rx = sigrok("-i", str(tmp_path / "one" / "wires.vcd"), "-I", "vcd:downsample=1000", "-P",
                "uart:rx=TXD:baudrate=2400", "-A", "uart=rx-data")
    assert [int(line.split()[-1], 16) for line in rx.splitlines()] == [int(r[1], 16) for r in rows]
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=empty", "UNTIL=0.4",
                        f"OUT={tmp_path / 'five'}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "five/serial.log").read_bytes() == (tmp_path / "one/serial.log").read_bytes()


# ------------------------------------------------------------------------------------ summary.json
def test_normal_pose_folds_the_heading_as_the_trajectory_does():
    from wire.summary import normal_pose
    assert normal_pose([1.0, 2.0, -271.95]) == [1.0, 2.0, 88.05]
    assert normal_pose([0, 0, 540.0])[2] == -180.0 and normal_pose([0, 0, 179.99])[2] == 179.99
    assert normal_pose(None) is None


def test_summary_records_the_inputs_and_a_command_that_repeats_the_run(tmp_path):
    out = tmp_path / "first"
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=fuzzy", "ROOM=obstacles", "UNTIL=3",
                        "START=0.5,0.5,10", "TARGET=3,2.5", "DEFUZZ=mom", "SEED=4", f"OUT={out}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["variables"]["DEFUZZ"] == "mom" and s["variables"]["OUT"] == str(out)
    assert s["command"].startswith("python -m wire.sim MISSION=fuzzy ")
    i = s["inputs"]
    assert {k: i[k] for k in ("MISSION", "ROOM", "SEED", "UNTIL", "START", "TARGET", "DEFUZZ")} == \
        {"MISSION": "fuzzy", "ROOM": "obstacles", "SEED": "4", "UNTIL": "3.0",
         "START": "0.5,0.5,10.0", "TARGET": "3.0,2.5", "DEFUZZ": "MOM"}
    assert set(i) == set(VARIABLES) - {"OUT", "OVERWRITE", "WATCHDOG", "AFFINITY", "VIEW", "PAUSED", "CONSOLE"}
    again = tmp_path / "again"
    argv = s["repeat"].split()[3:] + [f"OUT={again}"]
    r = subprocess.run([sys.executable, "-m", "wire.sim", *argv], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s2 = json.loads((again / "summary.json").read_text())
    assert s2["digests"] == s["digests"] and s2["inputs"] == s["inputs"]


def test_a_room_file_given_relative_is_recorded_absolute_so_the_run_reads_from_anywhere(tmp_path):
    """ROOM=tests/long_wall.toml: summary.json's room_source and repeat name the file absolutely
    (as FAULTS, MAP, PROGRAM), so world.snapshot run from another directory finds the room."""
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=tests/long_wall.toml",
                        "UNTIL=0.3", f"OUT={out}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    room = str(ROOT / "tests" / "long_wall.toml")
    assert s["room_source"] == s["inputs"]["ROOM"] == room and f"ROOM={room} " in s["repeat"]
    r = subprocess.run([sys.executable, "-m", "world.snapshot", str(out), "0.2"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0 and (out / "sonar-0.2.png").exists(), r.stderr


def test_equal_runs_in_different_directories_have_equal_digests(tmp_path):
    """A map run to closure writes its map (the map-written event names the files); it ends
    turned by more than a half turn, and summary.json gives the heading as trajectory.csv does,
    whose last row is the pose at the run's end."""
    short = tmp_path / "s"
    long_ = tmp_path / ("a_much_longer_run_directory_name_" * 4) / "deeper" / "run"
    got = []
    for out in (short, long_):
        s = run_inprocess("map", "thesis-fig81", seed=1, out_dir=out)
        assert s["outcome"] == "success" and (out / "location.map").exists()
        files = ("bus.asc", "serial.log", "events.jsonl", "sonar.csv", "trajectory.csv",
                 "location.map", "nodes.txt")
        got.append((s["digests"], {f: hashlib.sha256((out / f).read_bytes()).hexdigest() for f in files}))
    assert got[0] == got[1] and None not in (got[0][0]["events"], got[0][0]["serial"], got[0][0]["bus"])
    written = [json.loads(x) for x in (short / "events.jsonl").read_text().splitlines()
               if '"map-written"' in x]
    assert written[0]["paths"] == ["nodes.txt", "location.map"]
    assert str(tmp_path) not in (short / "events.jsonl").read_text()
    saved = json.loads((short / "summary.json").read_text())
    last = (short / "trajectory.csv").read_text().splitlines()[-1].split(",")
    assert -180 <= saved["final_pose"][2] < 180
    # the run ends between two 0.1 s samples (the map closes): the last row is the end pose
    assert float(last[0]) == saved["virtual_seconds"] and float(last[0]) * 10 % 1 != 0
    assert [float(v) for v in last[1:4]] == saved["final_pose"]


# ------------------------------------------------------------------------------------ the console
def test_help_lists_the_variables_with_defaults_and_the_missions():
    r = subprocess.run([sys.executable, "-m", "wire.sim", "--help"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0
    rows = {line.split()[0]: line for line in r.stdout.splitlines() if line.startswith("  ")}
    assert set(VARIABLES) <= set(rows)
    d = RunConfig()
    for var, default in (("MISSION", d.mission), ("ROOM", d.room), ("SEED", d.seed),
                         ("DEST", d.dest), ("SENSOR7", d.sensor7), ("DEFUZZ", d.defuzz),
                         ("BUSLOG", d.bus_format), ("WATCHDOG", f"{d.watchdog_s:g}")):
        assert rows[var].endswith(f"; default {default}"), rows[var]
    for mission in ("cruise", "wander", "light", "edge", "map", "navigate", "fuzzy"):
        assert mission in rows


def test_the_map_tables_columns_line_up_under_their_headers(capsys):
    nodes = [{"type": t, "distance_to_next": d} for t, d in
             (("concave", 84), ("convex", 49), ("concave", 58), ("concave", 103), ("concave", 137),
              ("concave", 1058))]
    print_map({"room": "thesis-fig81", "map": nodes})
    lines = [x for x in capsys.readouterr().out.splitlines() if x.strip()]
    head, rows = lines[0], lines[1:]
    assert "thesis Fig. 81 (6.3.3) type" in head and len(rows) == 6
    assert [r.split()[0] for r in rows] == [str(k) for k in range(6)]   # 0-based, as location.map
    spans, pos = [], 0
    for name in ("node", "robot type", "robot in", "thesis Fig. 81 (6.3.3) type", "in", "true edge in"):
        pos = head.index(name, pos) + len(name)
        spans.append((pos - len(name), pos))
    for k, (start, end) in enumerate(spans):         # text columns left-aligned, numbers right
        side = 0 if k in (1, 3) else 1
        assert all(_cells(r)[k][side] == (start, end)[side] for r in rows), (head, rows, k)


def _cells(line: str) -> list[tuple[int, int]]:
    """(start, end) of each whitespace-separated cell."""
    cells, i = [], 0
    for word in line.split():
        i = line.index(word, i)
        cells.append((i, i + len(word)))
        i += len(word)
    return cells
