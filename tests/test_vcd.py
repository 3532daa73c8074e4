"""wires.vcd: the pins of every board, merged by virtual time into one waveform file."""
import json
from pathlib import Path

import pytest

from wire.inproc import run_inprocess

BIT_NS = 416_667                        # one bit at 2400 baud


def read_vcd(path: Path) -> dict[str, list[tuple[int, int]]]:
    """{"scope.sub.name": [(t_ns, value), ...]} from a VCD file (the subset pyvcd writes)."""
    ids, scope, waves, t = {}, [], {}, 0
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "$scope":
            scope.append(parts[2])
        elif parts[0] == "$upscope":
            scope.pop()
        elif parts[0] == "$var":
            ids[parts[3]] = ".".join(scope + [parts[4]])
            waves[ids[parts[3]]] = []
        elif parts[0].startswith("#"):
            t = int(parts[0][1:])
        elif parts[0][0] in "01" and parts[0][1:] in ids:
            waves[ids[parts[0][1:]]].append((t, int(parts[0][0])))
        elif parts[0][0] == "b" and len(parts) == 2 and parts[1] in ids and "x" not in parts[0]:
            waves[ids[parts[1]]].append((t, int(parts[0][1:], 2)))
    return waves


@pytest.fixture(scope="module")
def wander(tmp_path_factory):
    out = tmp_path_factory.mktemp("vcd")
    run_inprocess("wander", "empty", seed=1, until_s=6, out_dir=out, vcd=True)
    return out, read_vcd(out / "wires.vcd")


def level_at(wave, t):
    v = None
    for tt, value in wave:
        if tt > t:
            break
        v = value
    return v


def test_the_sonar_lines_txd_waveform_decodes_to_the_packets_sent(wander):
    out, w = wander
    txd = w["sonar.TXD"]
    falls = [txd[0][0]] + [t for (t, v), (_, prev) in zip(txd[1:], txd) if v == 0 and prev == 1]
    decoded, t_free = [], 0
    for t in falls:                                    # start bits, as a UART would hunt them
        if t < t_free:
            continue
        bits = [level_at(txd, t + int((k + 0.5) * BIT_NS)) for k in range(10)]
        assert bits[0] == 0 and bits[9] == 1
        decoded.append(sum(b << k for k, b in enumerate(bits[1:9])))
        t_free = t + 10 * BIT_NS - 200_000
    sent = [int(line.split()[1], 16) for line in (out / "serial.log").read_text().splitlines()
            if " rx " not in line]                       # error notes are extra lines
    assert bytes(decoded[:58]) == bytes(sent[:58]) and bytes(decoded[:1]) == b"S"


def test_each_ping_raises_init_and_an_echo_follows(wander):
    _, w = wander
    init, echo = w["sonar.INIT1"], w["sonar.ECHO1"]
    rises = [t for t, v in init if v == 1]
    assert len(rises) >= 10
    for t in rises[:10]:
        after = [te for te, v in echo if v == 1 and te > t]
        assert after and after[0] - t < 62_000_000           # within the 6500's 35 ft window


def test_the_listings_write_strobes_show_on_the_hctl_pins(wander):
    _, w = wander
    ale, cs, pa = w["locomotion.hctl_left.ALE"], w["locomotion.hctl_left.CS"], w["locomotion.ppi1.PA"]
    assert {0xFD, 0xFA, 0xFE, 0xFF} <= {v for _, v in pa}             # Write_To_Register's PA steps
    low = [t for t, v in ale if v == 0]
    assert low and all(level_at(pa, t) & 0x02 == 0 for t in low[:50])   # ALE = PA1 (platform.toml)
    assert any(v == 0 for _, v in cs)
    pwm = w["locomotion.hctl_left.PWM"]
    assert any(v > 0 for _, v in pwm)


def test_without_vcd_1_it_is_left_out_and_the_rest_unchanged(tmp_path, wander):
    out, _ = wander
    s = run_inprocess("wander", "empty", seed=1, until_s=6, out_dir=tmp_path)
    assert not (tmp_path / "wires.vcd").exists() and s["digests"]["wires"] is None
    assert (tmp_path / "bus.asc").read_bytes() == (out / "bus.asc").read_bytes()
    first = json.loads((out / "summary.json").read_text())["digests"]
    assert first["wires"] and first["bus"] == s["digests"]["bus"]


def test_a_spilled_pin_log_gives_the_same_part(tmp_path):
    """In a run's process the log is spilled to disk as it grows (flat memory); the part is the
    same bytes as the log kept whole."""
    from wire.vcd import PinLog, load

    class Clock:
        now = 0
    parts = []
    for spill in (False, True):
        log = PinLog(Clock(), prefix="t.")
        log.SPILL_AT = 30                  # every ten changes
        if spill:
            log.spill_to(tmp_path / "p.pins.data")
        for k in range(1000):
            Clock.now = 10 * k
            log.log("A", k % 2)
            log.log("D", k % 5, 8)
        if spill:
            assert len(log.data) < 30      # most of it is on disk
        log.save(tmp_path / f"p{spill}.pins")
        parts.append(load(tmp_path / f"p{spill}.pins"))
    assert parts[0] == parts[1] and len(parts[0][2]) == 2000 * 24
