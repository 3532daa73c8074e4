"""Register-level conformance of a locomotion board on a bus endpoint (INTERFACES §6).

Aimed at --bus / BUS (a SEQPACKET socket speaking the run's cycle records, README "Conformance"),
else at `python -m wire.serve locomotion`; skipped when only --sonar-port / SONAR_PORT is given.
Only facts the datasheets state firmly ([C] in spec/hctl1100_8255.md) are checked, through the
thesis listing's own port sequences (App. 4): the 8255's mode word and output latches, HCTL-1100
register writes and reads, the software reset, the actual-position preset and clear. Every
round trip uses 55H, AAH, 00H and FFH, so each data line is seen at 0 and at 1 (a line stuck at
either level fails), and a failure prints the register, what was written and what was read back,
in hex, with the bits that differ and what the datasheet says.
"""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
import listing_io as L            # noqa: E402

R_PROGRAM_COUNTER, R_STATUS, R_FILTER_ZERO_A = 0x05, 0x07, 0x20
R_ACT_MSB, R_ACT_MID, R_ACT_LSB = 0x12, 0x13, 0x14
R_PRESET_MSB, R_PRESET_MID, R_PRESET_LSB = 0x15, 0x16, 0x17
STATUS_INIT_IDLE = 0x20
EVERY_BIT_BOTH_WAYS = (0x55, 0xAA, 0x00, 0xFF)
PRESETS_EVERY_BIT_BOTH_WAYS = (0x965A3C, 0x69A5C3)    # distinct bytes; the second the complement
MOTORS = pytest.mark.parametrize("motor", [L.LEFT, L.RIGHT], ids=["left", "right"])
SIDE = {L.LEFT: "left", L.RIGHT: "right"}


def mismatch(where: str, wrote: int, got: int, says: str, width: int = 2) -> str | None:
    """None when got == wrote; else one line: where, expected and got in hex, the differing bits."""
    if got == wrote:
        return None
    bits = ", ".join(f"D{b} reads {got >> b & 1}" for b in range(width * 4) if (got ^ wrote) >> b & 1)
    return f"{where}: expected 0x{wrote:0{width}X}, got 0x{got:0{width}X} ({bits}); datasheet: {says}"


def check(*lines):
    """Fail with the mismatches alone, one a line (the traceback would only repeat them)."""
    bad = [line for line in lines if line]
    if bad:
        pytest.fail("\n".join(bad), pytrace=False)


def software_reset(bus, motor):
    L.Write_To_Register(bus, motor, R_PROGRAM_COUNTER, 0x00)      # R05H = 00H: reset -> Init/Idle
    bus.wait(1_000_000)


def actual_position(bus, motor):
    lsb = L.Read_Register(bus, motor, R_ACT_LSB)                  # reading R14H latches R12H-R13H
    return L.Read_Register(bus, motor, R_ACT_MSB) << 16 | L.Read_Register(bus, motor, R_ACT_MID) << 8 | lsb


def test_8255_mode_word_80h_gives_outputs_whose_latches_read_back(bus):
    bus.io_write(L.ppi_control, 0x80)
    bus.io_write(L.ppi_porta, 0xFF)                                # every HCTL strobe idle (high)
    says = "mode 0 output ports read back their output latch (8255A, mode 0)"
    lines = [mismatch("8255 port A (300H) after 80H", 0xFF, bus.io_read(L.ppi_porta), says)]
    for port, name in ((L.ppi_portb, "B (301H)"), (L.ppi_portc, "C (302H)")):
        for value in EVERY_BIT_BOTH_WAYS:
            bus.io_write(port, value)
            lines.append(mismatch(f"8255 port {name} after 80H", value, bus.io_read(port), says))
    check(*lines)


def test_a_mode_word_clears_the_output_latches(bus):
    bus.io_write(L.ppi_control, 0x80)
    bus.io_write(L.ppi_portb, 0x5A)
    bus.io_write(L.ppi_control, 0x80)
    check(mismatch("8255 port B (301H) after 5AH then mode word 80H", 0x00, bus.io_read(L.ppi_portb),
                   "every mode-set write clears all output latches (8255A, mode set)"))


@MOTORS
def test_an_hctl_register_reads_back_what_the_listing_wrote(bus, motor):
    lines = []
    for value in EVERY_BIT_BOTH_WAYS:
        L.Write_To_Register(bus, motor, R_FILTER_ZERO_A, value)
        lines.append(mismatch(f"{SIDE[motor]} HCTL-1100 R20H (filter zero A) after writing {value:02X}H",
                              value, L.Read_Register(bus, motor, R_FILTER_ZERO_A),
                              "R20H is read/write at any time"))
    check(*lines)


def test_each_hctl_answers_for_itself(bus):
    says = "each chip has its own CS (PA2 left, PA6 right) and AD bus (port C left, port B right)"
    lines = []
    for left, right in ((0x55, 0xAA), (0xAA, 0x55)):
        L.Write_To_Register(bus, L.LEFT, R_FILTER_ZERO_A, left)
        L.Write_To_Register(bus, L.RIGHT, R_FILTER_ZERO_A, right)
        where = f"R20H ({left:02X}H written left, then {right:02X}H right)"
        lines += [mismatch(f"left HCTL-1100 {where}", left, L.Read_Register(bus, L.LEFT, R_FILTER_ZERO_A), says),
                  mismatch(f"right HCTL-1100 {where}", right, L.Read_Register(bus, L.RIGHT, R_FILTER_ZERO_A), says)]
    check(*lines)


@MOTORS
def test_a_software_reset_ends_in_init_idle(bus, motor):
    software_reset(bus, motor)
    status = L.Read_Register(bus, motor, R_STATUS)
    if not status & STATUS_INIT_IDLE:
        check(f"{SIDE[motor]} HCTL-1100 R07H (status) after R05H = 00H: expected bit 5 set, got 0x{status:02X}; "
              "datasheet: a software reset ends in Init/Idle, F1 mirrored in R07H bit 5")


@MOTORS
def test_the_preset_loads_the_actual_position_and_r13h_clears_it(bus, motor):
    """Two presets, each of three different bytes (a swapped byte order shows) and the second the
    first's complement (every bit of the 24 loaded both ways: a stuck AD line shows)."""
    software_reset(bus, motor)
    where = f"{SIDE[motor]} HCTL-1100 actual position R12H-R14H (R14H read first)"
    lines = []
    for preset in PRESETS_EVERY_BIT_BOTH_WAYS:
        for reg, shift in ((R_PRESET_MSB, 16), (R_PRESET_MID, 8), (R_PRESET_LSB, 0)):
            L.Write_To_Register(bus, motor, reg, preset >> shift & 0xFF)   # R17H last: loads it
        bus.wait(1_000_000)
        text = ", ".join(f"{preset >> k & 0xFF:02X}H" for k in (16, 8, 0))
        lines.append(mismatch(f"{where} after preset {text} in R15H-R17H", preset, actual_position(bus, motor),
                              "writing R17H loads R15H-R17H into the counter in Init/Idle", width=6))
        L.Write_To_Register(bus, motor, R_ACT_MID, 0x00)           # any write to R13H clears it
        bus.wait(1_000_000)
        lines.append(mismatch(f"{where} after a write to R13H", 0, actual_position(bus, motor),
                              "any write to R13H clears the whole 24-bit actual position", width=6))
    check(*lines)
