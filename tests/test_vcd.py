"""wires.vcd: the pins of every board, merged by virtual time into one waveform file, read back
as a user would: a VCD reader, sigrok-cli (Debian's, as PulseView reads it) and GTKWave's save file."""
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from wire.inproc import run_inprocess

BIT_NS = 416_667                        # one bit at 2400 baud
UNTIL_S = 4                             # HCTL strobes from ~2 s, the first ADC read at ~2.0 s
TRACES = ("bus.asc", "serial.log", "events.jsonl", "sonar.csv", "trajectory.csv")


def read_vcd(path: Path) -> tuple[dict[str, list[tuple[int, str]]], list[str]]:
    """({"scope.name": [(t_ns, value), ...]}, var names in header order) from a VCD file (the
    subset pyvcd writes); the $dumpvars values are the changes at t = 0, as written ('x' too)."""
    ids, scope, waves, names, t = {}, [], {}, [], 0
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "$scope":
            scope.append(parts[2])
        elif parts[0] == "$upscope":
            scope.pop()
        elif parts[0] == "$var":
            assert parts[2] == "1", f"{parts[4]}: only 1-bit wires (sigrok reads no vectors)"
            ids[parts[3]] = ".".join(scope + [parts[4]])
            waves[ids[parts[3]]] = []
            names.append(parts[4])
        elif parts[0].startswith("#"):
            t = int(parts[0][1:])
        elif parts[0][0] in "01xz" and parts[0][1:] in ids:
            waves[ids[parts[0][1:]]].append((t, parts[0][0]))
    return waves, names


def level_at(wave, t):
    v = None
    for tt, value in wave:
        if tt > t:
            break
        v = value
    return v


def bus(w, name: str) -> list[tuple[int, int]]:
    """An 8-bit net from its eight wires NAME0..NAME7: [(t, value)] at each change."""
    waves = [w[f"{name}{b}"] for b in range(8)]
    times = sorted({t for wave in waves for t, _ in wave})
    out = []
    for t in times:
        value = sum(int(level_at(wave, t)) << b for b, wave in enumerate(waves))
        if not out or out[-1][1] != value:
            out.append((t, value))
    return out


def ints(wave):
    return [(t, int(v)) for t, v in wave]


@pytest.fixture(scope="module")
def light(tmp_path_factory):
    out = tmp_path_factory.mktemp("vcd")
    run_inprocess("light", "light", seed=1, until_s=UNTIL_S, out_dir=out, vcd=True)
    return out, *read_vcd(out / "wires.vcd")


def sigrok(*args: str) -> str:
    """sigrok-cli's output; on a developer's machine without it the test says so and skips,
    in CI (.ci/run installs it) a missing sigrok-cli fails."""
    if shutil.which("sigrok-cli") is None:
        why = "sigrok-cli is not installed (apt-get install sigrok-cli)"
        if os.environ.get("CI"):
            pytest.fail(why + ": .ci/run should have installed it")
        pytest.skip(why)
    return subprocess.run(["sigrok-cli", *args], capture_output=True, text=True, check=True,
                          timeout=300).stdout


def test_every_signal_has_its_reset_level_from_time_0(light):
    _, w, _ = light
    at0 = {name: wave[0] for name, wave in w.items()}
    assert all(t == 0 and v in "01" for t, v in at0.values()), \
        [name for name, (t, v) in at0.items() if t or v not in "01"]
    level = {name: int(v) for name, (_, v) in at0.items()}
    assert level["sonar.TXD"] == level["controller.com2_SIN"] == 1          # mark
    for side in ("left", "right"):                                          # strobes idle high
        assert all(level[f"locomotion.hctl_{side}_{p}"] for p in ("ALE", "CS", "RW", "OE"))
        assert all(level[f"locomotion.hctl_{side}_PWM{b}"] == 0 for b in range(8))
    for port in ("ppi1_PA", "ppi1_PB", "ppi1_PC", "ppi2_PA", "ppi2_PB", "ppi2_PC"):
        assert bus(w, f"locomotion.{port}")[0] == (0, 0xFF)                 # RESET: inputs
    assert [level[f"light.adc_{p}"] for p in ("ALE", "START", "OE", "EOC")] == [0, 0, 0, 1]
    assert [level[f"sonar.INIT{m}"] for m in (1, 2, 3)] == [0, 0, 0]
    assert level["sonar.SENSOR_0"] == 1                                     # P2 latch 0xFF


def test_the_sonar_lines_txd_waveform_decodes_to_the_packets_sent(light):
    out, w, _ = light
    txd = ints(w["sonar.TXD"])
    falls = [t for (t, v), (_, prev) in zip(txd[1:], txd) if v == 0 and prev == 1]
    decoded, t_free = [], 0
    for t in falls:                                    # start bits, as a UART would hunt them
        if t < t_free:
            continue
        bits = [level_at(txd, t + int((k + 0.5) * BIT_NS)) for k in range(10)]
        assert bits[0] == 0 and bits[9] == 1
        decoded.append(sum(b << k for k, b in enumerate(bits[1:9])))
        t_free = t + 10 * BIT_NS - 200_000
    sent = [int(line.split()[1], 16) for line in (out / "serial.log").read_text().splitlines()
            if line[:1].isdigit() and " rx " not in line]      # not a header or an error note
    assert bytes(decoded[:58]) == bytes(sent[:58]) and bytes(decoded[:1]) == b"S"


def test_each_ping_raises_init_and_an_echo_follows(light):
    _, w, _ = light
    init, echo = ints(w["sonar.INIT1"]), ints(w["sonar.ECHO1"])
    rises = [t for t, v in init if v == 1]
    assert len(rises) >= 10
    for t in rises[:10]:
        after = [te for te, v in echo if v == 1 and te > t]
        assert after and after[0] - t < 62_000_000           # within the 6500's 35 ft window


def test_the_listings_write_strobes_show_on_the_hctl_pins(light):
    _, w, _ = light
    ale, cs = ints(w["locomotion.hctl_left_ALE"]), ints(w["locomotion.hctl_left_CS"])
    pa = bus(w, "locomotion.ppi1_PA")
    assert {0xFD, 0xFA, 0xFE, 0xFF} <= {v for _, v in pa}             # Write_To_Register's PA steps
    low = [t for t, v in ale if v == 0]
    assert low and all(level_at(pa, t) & 0x02 == 0 for t in low[:50])   # ALE = PA1 (platform.toml)
    assert any(v == 0 for _, v in cs)
    assert any(v > 0 for _, v in bus(w, "locomotion.hctl_left_PWM"))


def test_each_adc_read_shows_an_oe_pulse_as_wide_as_the_isa_read_cycle(light):
    from emulators import platform
    out, w, _ = light
    cycle_ns = platform.load()["isa"]["cycle_ns"]
    oe = ints(w["light.adc_OE"])
    pulses = [(t1 - t0) for (t0, v0), (t1, v1) in zip(oe, oe[1:]) if v0 == 1 and v1 == 0]
    assert len(pulses) >= 4 and set(pulses) == {cycle_ns}
    assert len(oe) == 1 + 2 * len(pulses)                                # no pulse lost in a merge
    csv = sigrok("-i", str(out / "wires.vcd"), "-I", "vcd:downsample=1000", "-C", "adc_OE",
                 "-O", "csv")                                              # 1 MHz samples
    levels = [line for line in csv.splitlines() if line in ("0", "1")]
    rises = sum(a == "0" and b == "1" for a, b in zip(levels, levels[1:]))
    assert rises == len(pulses)                                            # each one shows there


def test_every_signal_name_is_unique_without_its_scope(light):
    out, w, names = light
    assert len(names) == len(set(names)) == len(w)
    shown = [line[2:].split(":")[0] for line in sigrok("-i", str(out / "wires.vcd"), "-I", "vcd",
                                                       "--show").splitlines()
             if line.startswith("- ")]
    assert shown == names                                  # sigrok's channel list, no scopes


def test_sigrok_reads_the_whole_run_and_decodes_the_first_sonar_packet(light):
    out, w, names = light
    vcd = str(out / "wires.vcd")
    show = sigrok("-i", vcd, "-I", "vcd:downsample=1000", "--show")           # 1 MHz samples
    count = int(show.split("Logic sample count:")[1].split()[0])
    assert UNTIL_S * 1_000_000 <= count < (UNTIL_S + 0.1) * 1_000_000
    assert f"Channels: {len(names)}" in show
    rx = sigrok("-i", vcd, "-I", "vcd:downsample=1000", "-P", "uart:rx=TXD:baudrate=2400",
                "-A", "uart=rx-data")
    decoded = bytes(int(line.split()[-1], 16) for line in rx.splitlines())
    first = decoded[:decoded.index(b"E") + 1]
    assert first.startswith(b"S") and len(first) == 29      # S, nine 3-digit distances, E
    sent = [line for line in (out / "serial.log").read_text().splitlines() if line[:1].isdigit()]
    assert decoded == bytes(int(line.split()[1], 16) for line in sent)    # every byte of the run


def gtkw_signals(path: Path) -> list[str]:
    """The signal names a GTKWave save file refers to (plain traces and combined vectors)."""
    out = []
    for line in path.read_text().splitlines():
        if line.startswith("#{"):
            out += line.split("} ", 1)[1].split()
        elif line and line[0] not in "[@-*":
            out.append(line)
    return out


def test_the_shipped_gtkwave_save_file_names_only_signals_of_the_run(light):
    out, w, _ = light
    shipped = Path(__file__).parents[1] / "wire" / "wires.gtkw"
    assert (out / "wires.gtkw").read_bytes() == shipped.read_bytes()       # copied beside the VCD
    named = gtkw_signals(shipped)
    assert set(named) <= set(w), sorted(set(named) - set(w))
    assert set(named) == set(w)                                             # and every one of them
    text = shipped.read_text().splitlines()
    groups = [text[i + 1] for i, line in enumerate(text) if line == "@800200"]
    assert groups == ["-sonar board", "-locomotion board", "-light board", "-controller"]


def gtkwave(vcd: Path, gtkw: Path, tcl: str) -> str:
    """GTKWave itself (Debian's, under xvfb-run: it needs a display) loading the VCD with the
    save file and running a Tcl script; its stdout. Missing: fails in CI, skips elsewhere."""
    if shutil.which("gtkwave") is None or shutil.which("xvfb-run") is None:
        why = "gtkwave or xvfb-run is not installed (apt-get install gtkwave xvfb xauth)"
        if os.environ.get("CI"):
            pytest.fail(why + ": .ci/run should have installed them")
        pytest.skip(why)
    script = vcd.with_name("check.tcl")
    script.write_text(f"catch {{\n{tcl}\n}} err\nputs \"ERR $err\"\ngtkwave::/File/Quit\n")  # always quit
    return subprocess.run(["xvfb-run", "-a", "gtkwave", "-S", str(script), str(vcd), str(gtkw)],
                          capture_output=True, text=True, check=True, timeout=120).stdout


def test_gtkwave_opens_the_run_with_its_save_file_and_reads_the_values_the_vcd_has(light):
    """Every signal of the save file displayed, the run's whole length, and at chosen times the
    values GTKWave shows (1-bit pins and the ports it combines into hex) are the VCD's."""
    out, w, _ = light
    pc = bus(w, "locomotion.ppi1_PC")        # probed 1 ns after a change (not at its instant)
    t_pc, v_pc = next((t + 1, v) for t, v in pc if t > 2_000_000_000 and v not in (0, 0xFF))
    duty = bus(w, "locomotion.hctl_left_PWM")
    t_duty, v_duty = next((t + 1, v) for t, v in reversed(duty) if v)
    probes = [(0, "sonar.TXD"), (0, "locomotion.hctl_left_ALE"), (t_pc, "locomotion.ppi1_PC[7:0]"),
              (t_duty, "locomotion.hctl_left_PWM[7:0]")]
    tcl = [f"puts \"N [llength [gtkwave::getDisplayedSignals]] T [gtkwave::getMaxTime]\""]
    for k, (t, name) in enumerate(probes):
        tcl += [f"gtkwave::setMarker {t}",
                f"puts \"V {k} [gtkwave::getTraceValueAtMarkerFromName {{{name}}}]\""]
    lines = gtkwave(out / "wires.vcd", out / "wires.gtkw", "\n".join(tcl)).splitlines()
    head = next(x.split() for x in lines if x.startswith("N "))
    assert int(head[1]) == len(gtkw_signals(out / "wires.gtkw")) and int(head[3]) == UNTIL_S * 10**9
    got = [x.split()[2] for x in lines if x.startswith("V ")]
    assert got[:2] == ["1", "1"]                    # TXD idle, ALE high from t = 0, not x
    assert [int(got[2], 16), int(got[3])] == [v_pc, v_duty]     # ports in hex, the duty in %


def test_without_vcd_1_it_is_left_out_and_the_traces_are_the_same(tmp_path, light):
    out, _, _ = light
    s = run_inprocess("light", "light", seed=1, until_s=UNTIL_S, out_dir=tmp_path)
    assert not (tmp_path / "wires.vcd").exists() and s["digests"]["wires"] is None
    for name in TRACES:                                 # pin logging changes no behaviour
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes(), name
    first = json.loads((out / "summary.json").read_text())["digests"]
    assert first["wires"] and first["bus"] == s["digests"]["bus"]


def test_two_signals_of_one_name_are_refused(tmp_path):
    from wire.vcd import write_vcd
    part = (["a.OE"], [1], b"")
    with pytest.raises(ValueError, match="OE"):
        write_vcd(tmp_path / "w.vcd", [part, (["b.OE"], [1], b"")])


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


def generated_parts(seed: int, binary: bool = True) -> list:
    """PinLog parts of three hosts: 1-bit and 8-bit nets, some never declared (x until their
    first change), repeated levels, equal times across hosts, an END row."""
    import random
    from array import array
    rng = random.Random(seed)
    parts = []
    for h in range(3):
        names = [f"h{h}.S{h}_{k}" for k in range(4)] + [f"h{h}.V{h}_{k}_" for k in range(3)]
        widths = [1] * 4 + [8] * 3
        data = array("q")
        for i, width in enumerate(widths):
            if rng.random() < 0.7:                               # declared at t = 0
                data.extend((0, i, rng.randrange(2 if width == 1 else 256)))
        t = 0
        for _ in range(400):
            t += rng.choice((0, 0, 1, 7, 1000))
            i = rng.randrange(len(widths))
            top = 2 if widths[i] == 1 else 256
            level = rng.randrange(top) if binary or widths[i] > 1 else rng.randrange(3)
            data.extend((t, i, level))
        data.extend((t + 5, -1, 0))                              # END
        parts.append((names, widths, data.tobytes()))
    return parts


@pytest.mark.parametrize("seed", range(6))
def test_the_vcd_changes_written_at_once_are_pyvcds_byte_for_byte(tmp_path, seed):
    """`write_vcd` works the change lines out with numpy; pyvcd's `change`, bit by bit, is the
    reference. Generated logs (undeclared nets, repeats, equal times, several hosts), and a
    1-bit net at level 2 (pyvcd compares raw values: the reference path is taken)."""
    from wire.vcd import write_vcd
    for binary in (True, False):
        parts = generated_parts(seed, binary)
        fast, ref = tmp_path / f"fast{binary}.vcd", tmp_path / f"ref{binary}.vcd"
        assert write_vcd(fast, parts) == write_vcd(ref, parts, reference=True)
        assert fast.read_bytes() == ref.read_bytes() and fast.stat().st_size > 5000


def test_a_runs_vcd_is_pyvcds_byte_for_byte(tmp_path, light):
    """The light mission's pins (every board, the ADC's and the UART's) through both writers."""
    from wire import inproc
    from wire.vcd import write_vcd
    got = {}

    def keep(path, parts):
        got["parts"] = parts
        return write_vcd(path, parts)
    mp = pytest.MonkeyPatch()
    mp.setattr(inproc, "write_vcd", keep)
    try:
        run_inprocess("light", "light", seed=1, until_s=1, out_dir=tmp_path / "run", vcd=True)
    finally:
        mp.undo()
    write_vcd(tmp_path / "ref.vcd", got["parts"], reference=True)
    assert (tmp_path / "run" / "wires.vcd").read_bytes() == (tmp_path / "ref.vcd").read_bytes()
