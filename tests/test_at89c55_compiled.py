"""The compiled AT89C55 core (at89c55.c through compiled.py) against the Python core, exactly:
generated programs covering every opcode (with timers, the serial port, interrupts and pins
driven from outside), the App. 3 firmware on the sonar board, and a whole run's trace files."""
from __future__ import annotations

import os
import random
import shutil

import pytest

from emulators.chips.mcs51 import AT89C55, FLASH_BYTES, NEVER, load_hex
from emulators.chips.mcs51 import compiled
from emulators.chips.mcs51.isa import LENGTH
from emulators.chips.mcs51.sfr import PSW

if compiled.available() is not None:
    if os.environ.get("CI"):
        raise RuntimeError(f"the compiled AT89C55 core does not build: {compiled.available()}")
    pytest.skip(f"compiled core unavailable ({compiled.available()}): apt-get install gcc; "
                "pip install cffi", allow_module_level=True)


def cores(program, events=None):
    """(Python core stepping every instruction, compiled core), each recording its frames and
    protocol events as (what, detail)."""
    out = []
    for cls in (AT89C55, compiled.CompiledAT89C55):
        log: list = []
        kw = {"skip_polling": False, "blocks": False} if cls is AT89C55 else {}
        cpu = cls(program, protocol=lambda what, log=log, **d: log.append((what, d)), **kw)
        cpu.on_tx = lambda start, byte, bit, log=log: log.append(("tx", start, byte, bit))
        cpu.log = log
        out.append(cpu)
    return out


def state(cpu) -> dict:
    """Everything a program or the board can see, timers and the serial port made current."""
    cpu.sync()
    psw = cpu.rd(PSW)
    sfr = [cpu.sfr[i] for i in range(256)]
    sfr[PSW] = psw
    if isinstance(cpu, AT89C55):
        t, u = cpu.timers, cpu.uart
        timers = ([t.tl[0], t.tl[1]], [t.th[0], t.th[1]], t.t1_overflows, u.ti_at, u.busy_until, u.frames)
    else:
        ts = cpu.timer_state()
        timers = (ts["tl"], ts["th"], ts["t1_overflows"], ts["ti_at"], ts["busy_until"], ts["frames"])
    return {"pc": cpu.pc, "cycles": cpu.cycles, "ram": [cpu.ram[i] for i in range(256)], "sfr": sfr,
            "timers": timers, "halted": cpu.halted, "outputs": list(cpu.outputs), "log": list(cpu.log),
            "pins": [cpu.pin(p, b) for p in range(4) for b in range(8)]}


# a prefix that starts the peripherals: timer 0 mode 1 and timer 1 mode 2 running (the serial
# port's baud clock, SCON mode 1), sometimes interrupts enabled, sometimes INT0 edge-triggered
def prefix(rng: random.Random) -> bytes:
    tmod = rng.choice([0x21, 0x22, 0x20, 0x23, 0x25, 0x29, 0x00, 0x12])
    ie = rng.choice([0x00, 0x00, 0x8F, 0x82, 0x90, 0x81])
    return bytes([0x75, 0x89, tmod, 0x75, 0x8D, rng.choice([0xF4, 0xFD, 0xFF]), 0x75, 0x98, 0x50,
                  0x75, 0x8C, rng.randrange(256), 0x75, 0x88, rng.choice([0x50, 0x51, 0x55, 0x10, 0x40]),
                  0x75, 0xB8, rng.randrange(32), 0x75, 0xA8, ie])


def operand(rng: random.Random) -> int:
    """An operand byte: often a register, RAM, an SFR or a bit the peripherals use."""
    return rng.choice([rng.randrange(256), rng.randrange(0x08, 0x30), rng.randrange(0x30, 0x80),
                       rng.choice([0x80, 0x88, 0x89, 0x8A, 0x8B, 0x8C, 0x8D, 0x90, 0x98, 0x99, 0xA0,
                                   0xA8, 0xB0, 0xB8, 0xD0, 0xE0, 0xF0, 0x81, 0x87, 0xC8, 0xC0]),
                       rng.choice([0x8C, 0x8D, 0x8E, 0x8F, 0x98, 0x99, 0xB2, 0x90, 0xE7, 0xD7]),
                       rng.choice([0xFE, 0xFD, 0xFB, 0x02, 0x04])])


def instructions(rng: random.Random, n: int) -> bytearray:
    code = bytearray()
    for _ in range(n):
        op = rng.randrange(256)
        while op == 0xA5:                    # the undefined opcode: only as `first`
            op = rng.randrange(256)
        code += bytes([op] + [operand(rng) for _ in range(LENGTH[op] - 1)])
    return code


def flash(rng: random.Random) -> bytearray:
    """The whole 20 KB programmed with random instructions (so that jumps, calls and returns to
    random addresses mostly land in code), NOP, NOP, RETI at the interrupt vectors, LJMP 0100H at reset."""
    code = instructions(rng, FLASH_BYTES // 2)[:FLASH_BYTES]
    code[0:3] = bytes([0x02, 0x01, 0x00])
    for vector in (0x03, 0x0B, 0x13, 0x1B, 0x23):
        code[vector:vector + 3] = bytes([0x00, 0x00, 0x32])      # NOP, NOP, RETI
    return code


def program(rng: random.Random, base: bytearray, first: int) -> bytes:
    """`base` with the peripherals' prefix at 0100H, then opcode `first` and random instructions."""
    code = bytearray(base)
    body = prefix(rng) + bytes([first] + [operand(rng) for _ in range(LENGTH[first] - 1)]) + instructions(rng, 20)
    code[0x100:0x100 + len(body)] = body
    return bytes(code)


def drive(rng: random.Random, cpus, n: int, use_run: bool) -> None:
    """n rounds: change an input pin on both, then step (or run to a random limit) both, and
    compare everything after each round. Returns the rounds that ended inside an interrupt."""
    inside = 0
    for i in range(n):
        if rng.random() < 0.3:
            port, bit = rng.choice([(1, 0), (1, 3), (3, 2), (3, 3), (3, 4), (3, 5), (0, 1), (2, 7)])
            level = rng.randrange(2)
            for c in cpus:
                c.set_pin(port, bit, level)
        if use_run:
            limit = cpus[0].cycles + rng.choice([1, 2, 3, 5, 20, 100, 1000])
            verdicts = [c.run(limit) for c in cpus]
            assert verdicts[0] == verdicts[1], (i, verdicts)
        else:
            steps = [c.step() for c in cpus]
            assert steps[0] == steps[1], (i, steps)
        a, b = state(cpus[0]), state(cpus[1])
        assert a == b, (i, {k: (a[k], b[k]) for k in a if a[k] != b[k]})
        inside += bool(cpus[0]._levels)
        if rng.random() < 0.5:
            for c in cpus:
                c.outputs.clear()
        if cpus[0].halted:
            break
    return inside


@pytest.mark.parametrize("use_run", [False, True], ids=["step", "run"])
def test_generated_programs_with_every_opcode_run_alike(use_run):
    rng = random.Random(51 + use_run)
    base = flash(rng)
    seen, served = set(), 0
    for first in range(256):
        image = program(rng, base, first)
        cpus = cores(image)
        for c in cpus:                       # the same random RAM and registers in both
            for i in range(256):
                c.ram[i] = rng.randrange(256) if c is cpus[0] else cpus[0].ram[i]
        served += drive(rng, cpus, 60, use_run)
        seen |= {e[0] for e in cpus[1].log}
    # what the programs did: frames on TXD, the events, interrupts in progress at the end
    assert {"tx", "unimplemented-sfr-read", "unimplemented-sfr-write", "movx-without-external-ram"} <= seen
    assert served >= 10


def test_the_firmware_stepped_alike_for_half_a_second_of_cycles():
    image = load_hex(compiled.SOURCE.parents[2] / "firmware" / "sonar.ihx")
    cpus = cores(image)
    rng = random.Random(7)
    for _ in range(3000):                    # echoes on P1.0-P1.2 now and then
        limit = cpus[0].cycles + rng.choice([50, 150, 400])
        if rng.random() < 0.2:
            bit, level = rng.randrange(3), rng.randrange(2)
            for c in cpus:
                c.set_pin(1, bit, level)
        assert cpus[0].run(limit) == cpus[1].run(limit)
        a, b = state(cpus[0]), state(cpus[1])
        assert a == b, {k: (a[k], b[k]) for k in a if a[k] != b[k]}
        for c in cpus:
            c.outputs.clear()
    assert cpus[1].cycles > 400_000 and any(e[0] == "tx" for e in cpus[1].log)


def test_an_endless_pure_poll_is_idle_in_both_and_a_pin_ends_it():
    image = {0: 0x20, 1: 0x90, 2: 0xFD}                                  # JB P1.0,$ (the pin is high)
    for cpu in (AT89C55(image), compiled.CompiledAT89C55(image)):     # (Python: with its skipper)
        assert cpu.run(NEVER) == "idle" and cpu.pc == 0
        cpu.set_pin(1, 0, 0)
        assert cpu.run(NEVER) == "fault" and cpu.halted == ("unprogrammed-memory", 3)


@pytest.fixture(scope="module")
def boards():
    from tests.test_sonar_firmware_board import run
    from emulators.boards.sonar_firmware import SonarFirmwareBoard
    from wire.sched import S
    return {core: run(SonarFirmwareBoard, 3 * S, core=core) for core in ("python", "compiled")}


def test_the_sonar_board_is_the_same_on_both_cores(boards):
    """Bytes with their ns, every pin change with its ns, events and the core's final state."""
    (pb, pf, pp, pe), (cb, cf, cp, ce) = boards["python"], boards["compiled"]
    assert type(cb.core) is compiled.CompiledAT89C55 and type(pb.core) is AT89C55
    assert pf == cf and len(pf) >= 6 * 29
    assert pp == cp and len(pp) > 400
    assert pe == ce
    assert pb.snapshot() == cb.snapshot()
    assert cb.stats()["skipped_cycles"] > 0.2 * cb.core.cycles      # pure polls worked out in C


def test_a_stalled_and_a_faulting_board_are_the_same_on_both_cores(tmp_path):
    from tests.test_sonar_firmware_board import echoes, hex_image, run
    from emulators.boards.sonar_firmware import SonarFirmwareBoard
    from wire.sched import MS, S

    def ping(idx):
        return [[] if i == 3 else echoes(i) for i in idx]
    stalled = [run(SonarFirmwareBoard, 1 * S, ping=ping, core=c) for c in ("python", "compiled")]
    assert stalled[0][1:] == stalled[1][1:] and stalled[1][0].stalled
    assert [e["what"] for e in stalled[1][3]] == ["echo-wait-stalled"]
    image = hex_image(tmp_path, bytes([0xC2, 0xA0, 0x75, 0xC0, 0x01, 0xE5, 0xC0, 0xE0, 0x02, 0x10, 0x00]))
    faults = [run(SonarFirmwareBoard, 10 * MS, image=image, core=c) for c in ("python", "compiled")]
    assert faults[0][1:] == faults[1][1:]
    assert [e["what"] for e in faults[1][3]] == ["unimplemented-sfr-write", "unimplemented-sfr-read",
                                                 "movx-without-external-ram", "unprogrammed-memory"]
    assert faults[1][3][0]["pc"] == 2 and faults[1][0].core.halted == ("unprogrammed-memory", 0x1000)


def test_a_whole_run_gives_byte_identical_traces_on_both_cores(tmp_path, monkeypatch):
    from wire.inproc import run_inprocess
    files = {}
    for core in ("python", "compiled"):
        monkeypatch.setenv("MCS51_CORE", core)
        out = tmp_path / core
        run_inprocess("wander", "empty", seed=3, until_s=2.0, out_dir=out, sonar="firmware", vcd=True)
        files[core] = {p.name: p.read_bytes() for p in sorted(out.iterdir())
                       if p.is_file() and p.name not in ("summary.json", "trajectory.png")}
    assert set(files["python"]) >= {"serial.log", "sonar.csv", "events.jsonl", "wires.vcd"}
    assert files["python"] == files["compiled"]
    assert files["python"]["serial.log"].count(b" 53 S") >= 3


def test_without_a_compiler_the_python_core_runs_and_one_line_says_so(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(compiled, "BUILD", tmp_path / "build")
    monkeypatch.setattr(compiled, "SOURCE", tmp_path / "at89c55.c")
    shutil.copy(compiled.__file__.replace("compiled.py", "at89c55.c"), tmp_path / "at89c55.c")
    (tmp_path / "at89c55.c").write_text((tmp_path / "at89c55.c").read_text() + "\n/* a new version */\n")
    monkeypatch.setattr(compiled, "_loaded", None)
    monkeypatch.setattr(compiled, "_why_not", None)
    monkeypatch.setattr(compiled, "_warned", False)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.delenv("MCS51_CORE", raising=False)
    cpu = compiled.make_core({0: 0x80, 1: 0xFE})
    assert type(cpu) is AT89C55 and cpu.run(100) == "limit"
    compiled.make_core({0: 0x80, 1: 0xFE})
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no C compiler" in err[0] and "Python core" in err[0], err
    monkeypatch.setenv("MCS51_CORE", "compiled")
    with pytest.raises(compiled.CoreUnavailable, match="MCS51_CORE=compiled: no C compiler"):
        compiled.make_core({0: 0x00})
    monkeypatch.setenv("MCS51_CORE", "fast")
    with pytest.raises(ValueError, match="MCS51_CORE='fast': must be python or compiled"):
        compiled.make_core({0: 0x00})


def test_mcs51_core_is_checked_before_a_firmware_run(monkeypatch):
    from wire.config import ConfigError, from_variables
    monkeypatch.setenv("MCS51_CORE", "fast")
    with pytest.raises(ConfigError, match="MCS51_CORE='fast': must be python or compiled"):
        from_variables({"SONAR": "firmware"})
    assert from_variables({}).sonar == "model"                       # the model runs no core
    monkeypatch.setenv("MCS51_CORE", "compiled")
    assert from_variables({"SONAR": "firmware"}).sonar == "firmware"  # it builds here
