"""Fault injection (DESIGN §4, INTERFACES §4): each fault acts on its wire, in its window, seeded,
and leaves evidence: fault events, the bytes and cycles in the traces, and summary.json counts."""
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from wire.config import ConfigError, from_variables
from wire.inproc import run_inprocess

ROOT = Path(__file__).resolve().parents[1]


def fault_file(tmp_path: Path, *tables: str) -> str:
    tmp_path.mkdir(parents=True, exist_ok=True)
    path = tmp_path / "faults.toml"
    path.write_text("\n".join(f"[[fault]]\n{t}\n" for t in tables))
    return str(path)


def run(tmp_path, mission, room, until, *tables, seed=1, **kw):
    out = tmp_path / "run"
    s = run_inprocess(mission, room, seed=seed, until_s=until, out_dir=out,
                      faults=fault_file(tmp_path, *tables), **kw)
    return s, out


def fault_events(s, fid):
    return [e for e in s["events"] if e.get("kind") == "fault" and e["id"] == fid]


def row(s, fid):
    return next(r for r in s["faults"] if r["id"] == fid)


def serial_rows(out: Path) -> list[list[str]]:
    """serial.log's byte lines: t_s, byte, char, rx (what the UART took); # lines are comments."""
    return [line.split() for line in (out / "serial.log").read_text().splitlines()
            if not line.startswith("#")]


def serial_bytes(out: Path) -> list[int]:
    """The bytes that reached the controller's UART on the line, from serial.log."""
    return [int(r[1], 16) for r in serial_rows(out)]


def bus_cycles(out: Path) -> list[tuple[float, int, int]]:
    """(t, address, data) of every ISA cycle in bus.asc."""
    rows = []
    for line in (out / "bus.asc").read_text().splitlines():
        parts = line.split()
        if len(parts) == 7 and parts[4] == "d":
            rows.append((float(parts[0]), int(parts[2], 16), int(parts[6], 16)))
    return rows


# ---- the fault file

@pytest.mark.parametrize("table, words", [
    ('id = "a"\nwire = "isa-bus"\nkind = "bit-flip"', "does not act on isa-bus"),
    ('id = "a"\nwire = "canbus"\nkind = "glitch"', "unknown wire"),
    ('wire = "isa-bus"\nkind = "glitch"', "`id` is required"),
    ('id = "a"\nwire = "isa-bus"\nkind = "glitch"\nrate = 2.0', "`rate` must be in (0, 1]"),
    ('id = "a"\nwire = "isa-bus"\nkind = "stuck-bit"\nbit = 9\nvalue = 1', "bit` 0..7"),
    ('id = "a"\nwire = "isa-bus"\nkind = "stuck-bit"\nbit = 1\nvalue = 1\nrate = 0.5', "takes no `rate`"),
    ('id = "a"\nwire = "isa-bus"\nkind = "glitch"\ncolour = "red"', "unknown key 'colour'"),
    ('id = "a"\nwire = "isa-bus"\nkind = "glitch"\nstart = -1', "`start` must be >= 0"),
    ('id = "a"\nwire = "adc-data"\nkind = "unplug"', "does not act on adc-data"),
    ('id = "a"\nwire = "sonar-serial"\nkind = "baud-drift"', "needs `percent`"),
    ('id = "a"\nwire = "sonar-serial"\nkind = "break"\nstart = 3.0', "needs a `duration`"),
])
def test_a_bad_fault_file_is_one_clear_error(tmp_path, table, words):
    with pytest.raises(ConfigError) as e:
        from_variables({"FAULTS": fault_file(tmp_path, table)})
    assert words in str(e.value) and "fault[0]" in str(e.value)


def test_fault_ids_are_unique_and_the_file_must_exist(tmp_path):
    t = 'id = "a"\nwire = "isa-bus"\nkind = "glitch"\nrate = 0.1'
    with pytest.raises(ConfigError, match="used twice"):
        from_variables({"FAULTS": fault_file(tmp_path, t, t)})
    with pytest.raises(ConfigError, match="no such file"):
        from_variables({"FAULTS": str(tmp_path / "nope.toml")})
    (tmp_path / "bad.toml").write_text("[[fault]\n")
    with pytest.raises(ConfigError, match="not a TOML file"):
        from_variables({"FAULTS": str(tmp_path / "bad.toml")})


def test_make_sim_refuses_a_bad_fault_file_with_one_line(tmp_path):
    path = fault_file(tmp_path, 'id = "x"\nwire = "sonar-serial"\nkind = "stall"')
    r = subprocess.run([sys.executable, "-m", "wire.sim", f"FAULTS={path}"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "stall" in r.stderr


# ---- the sonar line

def test_bit_flips_on_the_sonar_line_reach_the_uart_and_the_parser(tmp_path):
    s, out = run(tmp_path, "wander", "empty", 20,
                 'id = "noisy"\nwire = "sonar-serial"\nkind = "bit-flip"\nrate = 0.01\nstart = 5.0')
    clean = run_inprocess("wander", "empty", seed=1, until_s=20)
    flips = fault_events(s, "noisy")
    assert flips and all(e["t"] >= 5.0 and e["byte"] != e["sent"] for e in flips)
    assert row(s, "noisy")["fired"] and row(s, "noisy")["first_t"] >= 5.0
    assert s["sonar"]["packets_rejected"] > clean["sonar"]["packets_rejected"]
    line = serial_bytes(out)                          # what the UART received
    assert any(e["sent"] in line for e in flips)
    assert line.count(ord("S")) != line.count(ord("E")) or s["sonar"]["packets_accepted"] < \
        clean["sonar"]["packets_accepted"]


def test_dropped_and_inserted_bytes_change_what_the_uart_receives(tmp_path):
    drop, d_out = run(tmp_path / "d", "cruise", "empty", 10,
                      'id = "d"\nwire = "sonar-serial"\nkind = "drop-byte"\nrate = 0.05')
    ins, i_out = run(tmp_path / "i", "cruise", "empty", 10,
                     'id = "i"\nwire = "sonar-serial"\nkind = "insert-byte"\nrate = 0.05')
    sent = drop["sonar"]["bytes"]
    assert ins["sonar"]["bytes"] == sent                   # the board sent the same bytes
    dropped, inserted = row(drop, "d")["count"], row(ins, "i")["count"]
    assert dropped > 0 and inserted > 0
    assert len(serial_bytes(d_out)) == sent - dropped
    assert len(serial_bytes(i_out)) == sent + inserted


def test_a_break_and_a_baud_drift_show_in_the_uarts_line_status(tmp_path):
    s, out = run(tmp_path, "cruise", "empty", 16,
                 'id = "brk"\nwire = "sonar-serial"\nkind = "break"\nstart = 5.0\nduration = 1.0',
                 'id = "slow"\nwire = "sonar-serial"\nkind = "baud-drift"\npercent = 8.0\nstart = 10.0\nduration = 3.0')
    clean = run_inprocess("cruise", "empty", seed=1, until_s=16)
    comments = [line.split() for line in (out / "serial.log").read_text().splitlines()
                if line.startswith("# ") and " rx " in line]
    breaks = [float(c[1]) for c in comments if c[3] == "00" and c[4].startswith("BI,FE")]
    rows = serial_rows(out)
    framing = [float(r[0]) for r in rows if r[3].startswith("FE")]
    assert len(breaks) == 1 and 5.0 <= breaks[0] < 6.0            # one 0x00 with BI+FE per break
    assert all(not 5.0 < float(r[0]) < 5.99 or r[3] == "none" for r in rows)   # held at space
    assert framing and all(10.0 <= t < 13.1 for t in framing)      # 8 %: the stop bit sampled in D7
    assert len(rows) == s["sonar"]["bytes"]                        # one line per byte sent
    assert row(s, "brk")["count"] == 1 and row(s, "slow")["count"] > 100
    assert s["sonar"]["packets_accepted"] < clean["sonar"]["packets_accepted"] - 5
    assert s["sonar"]["bytes"] == clean["sonar"]["bytes"]          # the board sent them all


def test_a_missing_echo_hangs_the_sonar_board_as_the_firmware_would(tmp_path):
    s, _ = run(tmp_path, "wander", "empty", 10,
               'id = "deaf"\nwire = "sonar-echo"\nkind = "no-echo"\nrate = 1.0\nstart = 3.0')
    assert row(s, "deaf")["fired"] and row(s, "deaf")["first_t"] >= 3.0
    stalls = [e for e in s["events"] if e.get("what") == "echo-wait-stalled"]
    assert stalls and stalls[0]["t"] >= 3.0
    packets = s["sonar"]["packets_sent"]
    assert 0 < packets <= 3.0 / 0.42 + 1                # nothing after the first deaf ping


def test_ghost_echoes_make_short_readings(tmp_path):
    s, out = run(tmp_path, "cruise", "empty", 10,
                 'id = "g"\nwire = "sonar-echo"\nkind = "ghost"\nrate = 0.2\nrange_m = 0.3')
    clean = run_inprocess("cruise", "empty", seed=1, until_s=10, out_dir=tmp_path / "clean")
    def short(d):
        rows = (d / "sonar.csv").read_text().splitlines()[1:]
        return sum(1 for r in rows for v in r.split(",")[1:] if int(v) <= 12)
    assert row(s, "g")["count"] > 0
    assert short(out) > short(tmp_path / "clean")


# ---- the ISA bus and the boards

def test_a_stuck_data_bit_shows_on_the_bus_only_in_its_window(tmp_path):
    s, out = run(tmp_path, "cruise", "empty", 6,
                 'id = "d3"\nwire = "isa-bus"\nkind = "stuck-bit"\nbit = 3\nvalue = 1\nstart = 2.0\nduration = 1.0')
    ev = fault_events(s, "d3")
    assert ev and all(2.0 <= e["t"] < 3.0 and e["bus"] == e["value"] | 8 for e in ev)
    cycles = bus_cycles(out)
    inside = [d for t, _, d in cycles if 2.0 <= t < 3.0]
    after = [d for t, _, d in cycles if t >= 3.0]
    assert inside and all(d & 0x08 for d in inside)
    assert after and any(not d & 0x08 for d in after)


def test_an_unplugged_locomotion_board_floats_its_range_and_stops_the_wheels(tmp_path):
    s, _ = run(tmp_path, "cruise", "empty", 12,
               'id = "gone"\nwire = "board-locomotion"\nkind = "unplug"\nstart = 4.0')
    clean = run_inprocess("cruise", "empty", seed=1, until_s=12)
    assert row(s, "gone")["fired"] and all(e["t"] >= 4.0 for e in fault_events(s, "gone"))
    assert s["distance_travelled_m"] < clean["distance_travelled_m"] - 0.5
    pose = [r for r in s["trajectory"] if r[0] >= 5.0]
    assert math.dist(pose[0][1:3], pose[-1][1:3]) < 0.02       # parked from a second after


def test_a_cut_ale_line_leaves_the_left_hctl_without_an_address(tmp_path):
    """The left HCTL's ALE (PPI #1 PA1) cut before Cruise starts: its input pull-up holds it high,
    the chip never latches a register address, the left wheel never gets its velocity."""
    s, _ = run(tmp_path, "cruise", "empty", 10,
               'id = "ale"\nwire = "ppi1-porta"\nkind = "stuck-bit"\nbit = 1\nvalue = 1\nstart = 1.0')
    clean = run_inprocess("cruise", "empty", seed=1, until_s=10)
    ev = fault_events(s, "ale")
    assert ev and all(e["line"] & 0x02 and not e["before"] & 0x02 for e in ev)
    lost = [e for e in s["events"] if e.get("what") == "write-no-address"]
    assert lost and not [e for e in clean["events"] if e.get("what") == "write-no-address"]
    assert s["distance_travelled_m"] < 0.6 * clean["distance_travelled_m"]
    assert turned(s) > turned(clean) + 90                 # the right wheel alone: it spins


def turned(summary) -> float:
    """Degrees turned over the run, from the trajectory's headings (each in [-180, 180))."""
    hs = [row[3] for row in summary["trajectory"]]
    return sum(abs((b - a + 180) % 360 - 180) for a, b in zip(hs, hs[1:]))


def test_a_stalled_motor_and_a_slipping_encoder_bend_the_cruise(tmp_path):
    clean = run_inprocess("cruise", "empty", seed=1, until_s=10)
    stall, _ = run(tmp_path, "cruise", "empty", 10, 'id = "m"\nwire = "motor-left"\nkind = "stall"\nstart = 3.0')
    slip, _ = run(tmp_path, "cruise", "empty", 10, 'id = "e"\nwire = "encoder-right"\nkind = "slip"\nrate = 0.3')
    heading = lambda r: r["final_pose"][2]                     # noqa: E731
    assert abs(heading(stall) - heading(clean)) > 20           # the right wheel drives it round
    assert abs(heading(slip) - heading(clean)) > 10            # the HCTL speeds the slipping wheel up
    assert row(stall, "m")["fired"] and row(slip, "e")["count"] > 100


def test_a_fault_that_never_fired_says_so(tmp_path):
    s, _ = run(tmp_path, "cruise", "empty", 3, 'id = "late"\nwire = "motor-right"\nkind = "stall"\nstart = 100')
    assert s["faults"] == [{"id": "late", "wire": "motor-right", "kind": "stall", "fired": False,
                            "count": 0, "first_t": None}]


def test_faults_are_seeded_and_deterministic(tmp_path):
    t = 'id = "n"\nwire = "isa-bus"\nkind = "glitch"\nrate = 0.001'
    a, _ = run(tmp_path / "a", "cruise", "empty", 5, t)
    b, _ = run(tmp_path / "b", "cruise", "empty", 5, t)
    c, _ = run(tmp_path / "c", "cruise", "empty", 5, t, seed=2)
    assert fault_events(a, "n") == fault_events(b, "n") and a["digests"] == b["digests"]
    assert fault_events(a, "n") != fault_events(c, "n")


def test_faults_in_the_five_process_run(tmp_path):
    path = fault_file(tmp_path, 'id = "noisy"\nwire = "sonar-serial"\nkind = "bit-flip"\nrate = 0.01')
    out = tmp_path / "sim"
    r = subprocess.run([sys.executable, "-m", "wire.sim", "MISSION=cruise", "ROOM=empty", "UNTIL=8",
                        f"FAULTS={path}", f"OUT={out}"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    s = json.loads((out / "summary.json").read_text())
    assert s["faults"][0]["id"] == "noisy" and s["faults"][0]["count"] > 0
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    flips = [e for e in events if e.get("kind") == "fault"]
    assert flips and flips[0]["source"] == "sonar-board"
    inproc = run_inprocess("cruise", "empty", seed=1, until_s=8, faults=path, out_dir=tmp_path / "inproc")
    assert inproc["digests"]["serial"] == s["digests"]["serial"]


def test_a_stuck_adc_line_and_crosstalk_reach_the_controller(tmp_path):
    """Follow_Light reads the ADC: with D7 (as the bus sees it) held high every reading is >= 128.
    Crosstalk: a receiver also hears its group's other first echoes, so some readings shorten."""
    s, out = run(tmp_path / "a", "light", "empty", 8,
                 'id = "d7"\nwire = "adc-data"\nkind = "stuck-bit"\nbit = 7\nvalue = 1')
    ev = fault_events(s, "d7")
    assert ev and all(e["bus"] == e["value"] | 0x80 for e in ev)
    reads = [int(p[6], 16) for p in map(str.split, (out / "bus.asc").read_text().splitlines())
             if len(p) == 7 and p[3] == "Rx" and 0x310 <= int(p[2], 16) < 0x318]
    assert reads and all(d & 0x80 for d in reads)
    x, x_out = run(tmp_path / "x", "cruise", "empty", 8,
                   'id = "x"\nwire = "sonar-echo"\nkind = "crosstalk"\nrate = 0.5')
    assert row(x, "x")["count"] > 10
    assert all(e["from_transducer"] != e["transducer"] for e in fault_events(x, "x"))


# ---- the shipped examples (wire/fault_examples/, FAULTS=<name>)

def example_run(tmp_path, name, mission="wander", room="empty", until=14):
    cfg = from_variables({"FAULTS": name})
    s = run_inprocess(mission, room, seed=1, until_s=until, out_dir=tmp_path / name, faults=cfg.faults)
    assert s["faults"] and all(r["fired"] for r in s["faults"]), s["faults"]
    return s


def test_the_shipped_examples_are_found_by_name_and_each_fires(tmp_path):
    from wire.faults import examples
    assert examples() == ["cut-ale", "dead-sonar-board", "missing-echoes", "noisy-line", "stuck-bus-bit"]
    clean = run_inprocess("wander", "empty", seed=1, until_s=14)
    rejected = lambda s: sum(1 for e in s["events"] if e.get("kind") == "packet-rejected")
    whats = lambda s: {e.get("what") for e in s["events"]}

    noisy = example_run(tmp_path, "noisy-line")
    assert rejected(noisy) > rejected(clean)
    assert "write-no-address" in whats(example_run(tmp_path, "cut-ale"))
    assert example_run(tmp_path, "stuck-bus-bit")["trajectory"] != clean["trajectory"]
    dead = example_run(tmp_path, "dead-sonar-board")
    rows = (tmp_path / "dead-sonar-board" / "sonar.csv").read_text().splitlines()[1:]
    assert rows and max(float(r.split(",")[0]) for r in rows) < 10.2       # nothing parsed after 10 s
    assert dead["sonar"]["packets_accepted"] < clean["sonar"]["packets_accepted"]
    deaf = example_run(tmp_path, "missing-echoes", until=60)
    assert "echo-wait-stalled" in whats(deaf)


def test_an_unknown_fault_name_lists_the_shipped_examples():
    with pytest.raises(ConfigError, match=r"no such file, nor a shipped example \(cut-ale, "):
        from_variables({"FAULTS": "cosmic-rays"})
