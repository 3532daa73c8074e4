"""The sonar board running the App. 3 firmware on the AT89C55 core (SONAR=firmware): its packets
against the behavioural board's, skipping against stepping, a user's image, stalls and faults."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from emulators.boards.sonar import SonarBoard
from emulators.boards.sonar_firmware import SonarFirmwareBoard
from wire.config import ConfigError, from_variables
from wire.sched import MS, S, Scheduler

ROOT = Path(__file__).resolve().parents[1]


def echoes(i: int) -> list[int]:
    """What transducer i hears: one echo, 8..9 ms (about 54..61 in), not on a tick boundary."""
    return [8 * MS + 123_457 * i]


def run(cls, until_ns: int, ping=None, **kw):
    sched, frames, pins, events = Scheduler(), [], [], []
    board = cls(sched, events.append, ping=ping or (lambda idx: [echoes(i) for i in idx]),
                tx=lambda t, byte, bit: frames.append((t, byte)),
                on_pin=lambda net, level: pins.append((sched.now, net, level)), **kw)
    board.start()
    sched.run_until(until_ns)
    return board, frames, pins, events


def packets(frames) -> list[tuple[int, bytes]]:
    data = bytes(b for _, b in frames)
    out, i = [], data.find(b"S")
    while 0 <= i and i + 29 <= len(data):
        out.append((frames[i][0], data[i:i + 29]))
        i = data.find(b"S", i + 29)
    return out


@pytest.fixture(scope="module")
def both():
    return run(SonarBoard, 2 * S), run(SonarFirmwareBoard, 2 * S)


def test_the_firmware_sends_the_packets_the_model_does(both):
    (_, f_model, _, _), (board, f_fw, _, _) = both
    model, fw = packets(f_model), packets(f_fw)
    assert len(fw) == len(model) == 4
    for (_, a), (_, b) in zip(model, fw):
        ra = [int(a[1 + 3 * k:4 + 3 * k]) for k in range(9)]
        rb = [int(b[1 + 3 * k:4 + 3 * k]) for k in range(9)]
        # the same readings, but for the echo-wait loop's polling latency (the model sees an
        # echo the cycle it rises; the loop takes up to ~40 cycles = 0.3 in to look): at most 1 in
        assert all(abs(x - y) <= 1 for x, y in zip(ra, rb)), (a, b)
        assert b.startswith(b"S") and b.endswith(b"E")
    assert board.stats()["bit_ns"] == 416_667 and not board.stalled


def test_measured_timing_against_the_model_estimate(both):
    """The firmware's first packet starts later than FirmwareTiming estimates, and its period is
    longer: the README gives the figures (the float code and printf take longer than 12 ms)."""
    (_, f_model, _, _), (_, f_fw, _, _) = both
    model, fw = packets(f_model), packets(f_fw)
    first = fw[0][0] - model[0][0]
    period_fw, period_model = fw[1][0] - fw[0][0], model[1][0] - model[0][0]
    assert 3 * MS < first < 8 * MS
    assert 3 * MS < period_fw - period_model < 7 * MS
    for (t0, _), (t1, _) in zip(f_fw, f_fw[1:29]):            # back to back within a packet
        assert t1 - t0 == 10 * 416_667 or abs(t1 - t0 - 4_166_667) <= 1


def test_skipping_polling_loops_gives_the_stepped_timeline():
    """The same pins (INIT, BINH, ECHO, gates) at the same ns and the same bytes at the same ns,
    with every instruction dispatched one by one and with the Python core's fast paths (polling
    loops worked out, straight-line blocks in one call); the compiled core too, when it builds."""
    until = 450 * MS                                            # one whole packet
    skip = run(SonarFirmwareBoard, until, core="python")
    step = run(SonarFirmwareBoard, until, skip_polling=False)
    assert skip[1] == step[1] and len(packets(skip[1])) == 1
    assert skip[2] == step[2] and len(skip[2]) > 30
    assert skip[0].core.cycles == step[0].core.cycles
    assert skip[0].stats()["skipped_cycles"] > 0.9 * skip[0].core.cycles
    fast = run(SonarFirmwareBoard, until)                       # the default: compiled if it builds
    assert fast[1] == step[1] and fast[2] == step[2] and fast[0].core.cycles == step[0].core.cycles


def test_a_module_that_never_echoes_stalls_the_board_as_the_listing_would():
    def ping(idx):
        return [[] if i == 3 else echoes(i) for i in idx]      # SENSOR_135, module 2, group 1
    board, frames, _, events = run(SonarFirmwareBoard, 1 * S, ping=ping)
    stalls = [e for e in events if e.get("what") == "echo-wait-stalled"]
    assert len(stalls) == 1 and stalls[0]["modules"] == [2] and stalls[0]["transducers"] == [3]
    assert board.stalled and frames == [] and board.sched.next_time() is None


def hex_image(tmp_path, program: bytes) -> Path:
    rows = []
    for addr in range(0, len(program), 16):
        chunk = program[addr:addr + 16]
        raw = bytes([len(chunk), addr >> 8, addr & 0xFF, 0]) + chunk
        rows.append(":" + (raw + bytes([(-sum(raw)) & 0xFF])).hex().upper())
    path = tmp_path / "fw.ihx"
    path.write_text("\n".join(rows + [":00000001FF"]) + "\n")
    return path


def test_a_users_image_runs_and_a_jump_into_empty_flash_is_an_event_with_the_pc(tmp_path):
    # CLR P2.0 (SENSOR_0 gate off); LJMP 1000H: never programmed
    image = hex_image(tmp_path, bytes([0xC2, 0xA0, 0x02, 0x10, 0x00]))
    board, frames, pins, events = run(SonarFirmwareBoard, 10 * MS, image=image)
    assert (0, "SENSOR_0", 0) in pins or any(p[1:] == ("SENSOR_0", 0) for p in pins)
    faults = [e for e in events if e.get("what") == "unprogrammed-memory"]
    assert len(faults) == 1 and faults[0]["pc"] == 0x1000 and faults[0]["pc_hex"] == "0x1000"
    assert board.sched.next_time() is None and board.core.halted == ("unprogrammed-memory", 0x1000)


def test_the_undefined_opcode_is_an_event_with_the_pc(tmp_path):
    board, _, _, events = run(SonarFirmwareBoard, 10 * MS, image=hex_image(tmp_path, bytes([0x00, 0xA5])))
    assert [e["pc"] for e in events if e.get("what") == "undefined-opcode"] == [1]


def test_sonar_variables_are_validated(tmp_path):
    assert from_variables({"SONAR": "firmware"}).sonar == "firmware"
    assert from_variables({}).sonar == "model"
    with pytest.raises(ConfigError, match="SONAR='emulated': must be model or firmware"):
        from_variables({"SONAR": "emulated"})
    bad = tmp_path / "bad.ihx"
    bad.write_text(":0300000002004079\n:00000001FF\n")
    with pytest.raises(ConfigError, match="bad checksum"):
        from_variables({"SONAR_IMAGE": str(bad)})
    with pytest.raises(ConfigError, match="needs SONAR=firmware"):
        from_variables({"SONAR": "model", "SONAR_IMAGE": str(bad)})
    good = hex_image(tmp_path, bytes([0x80, 0xFE]))
    cfg = from_variables({"SONAR_IMAGE": str(good)})
    assert cfg.sonar == "firmware" and cfg.sonar_image == str(good.resolve())


def test_a_bad_image_is_one_line_and_exit_2_before_the_run(tmp_path):
    big = tmp_path / "big.ihx"
    big.write_text(":01500000AA05\n:00000001FF\n")
    r = subprocess.run([sys.executable, "-m", "wire.sim", f"SONAR_IMAGE={big}", f"OUT={tmp_path / 'run'}"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "beyond the AT89C55's 20 KB flash" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "run").exists()


def test_a_whole_run_with_the_firmware_board_traces_its_pins_and_line(tmp_path):
    """SONAR=firmware in a run: its packets go onto the line, wires.vcd has the board's nets
    (the behavioural board's set) with INIT1 toggling, serial.log its bytes."""
    from wire.inproc import run_inprocess
    summary = run_inprocess("wander", "empty", seed=1, until_s=1.5, out_dir=tmp_path, sonar="firmware", vcd=True)
    assert summary["sonar"]["packets_sent"] >= 2 and summary["inputs"]["SONAR"] == "firmware"
    vcd = (tmp_path / "wires.vcd").read_text()
    scope = vcd.split("$scope module sonar $end", 1)[1].split("$upscope", 1)[0]
    names = [line.split()[4] for line in scope.strip().splitlines()]
    assert names == [f"{s}{m}" for m in (1, 2, 3) for s in ("INIT", "BINH", "ECHO")] + \
        [f"SENSOR_{b}" for b in (0, 45, 90, 135, 180, 225, 270, 315, 360)] + ["TXD"]
    code = scope.strip().splitlines()[0].split()[3]                  # INIT1's identifier
    changes = [line for line in vcd.split("$enddefinitions", 1)[1].splitlines() if line[1:] == code]
    assert len(changes) >= 6
    assert sum(1 for line in (tmp_path / "serial.log").read_text().splitlines() if line.split()[1:3] == ["53", "S"]) >= 2


def test_the_model_with_timings_measured_on_the_core_starts_its_packets_within_one_bit():
    from emulators.boards.sonar import MEASURED_TIMING
    fw = packets(run(SonarFirmwareBoard, 3 * S)[1])
    model = packets(run(SonarBoard, 3 * S, timing=MEASURED_TIMING)[1])
    assert len(fw) == len(model) == 6
    assert all(abs(b[0] - a[0]) < 416_667 for a, b in zip(model, fw)), [b[0] - a[0] for a, b in zip(model, fw)]
