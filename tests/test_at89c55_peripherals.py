"""AT89C55 timers 0/1 (modes 0-3, GATE, counter), the serial port's mode-1 baud and frame timing,
interrupts, ports: from the MCS-51 user's manual's "Timer/Counters", "Serial Interface" and
"Interrupts" sections (spec/adc_uart_8051_polaroid.md §3.3-3.7)."""
from __future__ import annotations

from emulators.chips.mcs51 import NEVER
from tests.at89c55_util import a, core, r, steps

NOPS = bytes(48) + bytes([0x80, 0xFE])      # NOPs, then SJMP $
CRYSTAL_HZ = 11_059_200


def until(cpu, cycle: int, exact: bool = True) -> None:
    """Step (NOPs) until the core has done `cycle` machine cycles."""
    while cpu.cycles < cycle:
        assert cpu.step(), cpu.halted
    assert cpu.cycles == cycle or not exact


def timer(cpu, x: int) -> tuple[int, int]:
    cpu.sync()
    return cpu.timers.th[x], cpu.timers.tl[x]


def tf(cpu, x: int) -> int:
    cpu.sync()
    return (cpu.sfr[0x88] >> (5 if x == 0 else 7)) & 1


def test_mode1_counts_machine_cycles_from_the_end_of_setb_tr0():
    # MOV TMOD,#01H (2 cycles); SETB TR0 (ends at cycle 3); 10 NOPs; MOV A,TL0 (reads at 14)
    cpu = core(bytes([0x75, 0x89, 0x01, 0xD2, 0x8C]) + bytes(10) + bytes([0xE5, 0x8A]))
    steps(cpu, 13)
    assert cpu.cycles == 14 and a(cpu) == 11


def test_mode1_overflow_sets_tf0_and_wraps():
    # TMOD = 01H; TH0:TL0 = FFF0H; SETB TR0 at cycle 7: overflow 16 cycles later
    cpu = core(bytes([0x75, 0x89, 0x01, 0x75, 0x8C, 0xFF, 0x75, 0x8A, 0xF0, 0xD2, 0x8C]) + NOPS)
    until(cpu, 7)
    until(cpu, 7 + 15)
    assert tf(cpu, 0) == 0 and timer(cpu, 0) == (0xFF, 0xFF)
    until(cpu, 7 + 16)
    assert tf(cpu, 0) == 1 and timer(cpu, 0) == (0x00, 0x00)


def test_mode2_reloads_tl1_from_th1():
    # TMOD = 20H; TH1 = TL1 = F4H; SETB TR1 at cycle 7: overflow every 12 cycles, TL1 <- F4H
    cpu = core(bytes([0x75, 0x89, 0x20, 0x75, 0x8D, 0xF4, 0x75, 0x8B, 0xF4, 0xD2, 0x8E]) + NOPS)
    until(cpu, 7 + 11)
    assert tf(cpu, 1) == 0 and timer(cpu, 1) == (0xF4, 0xFF)
    until(cpu, 7 + 12)
    assert tf(cpu, 1) == 1 and timer(cpu, 1) == (0xF4, 0xF4)
    until(cpu, 7 + 12 * 3 + 5)
    assert timer(cpu, 1) == (0xF4, 0xF9) and cpu.timers.t1_overflows == 3


def test_mode0_is_13_bits():
    # TMOD = 00H; TH0 = FFH, TL0 = 1FH (count 1FFFH); SETB TR0 at cycle 5: overflow at the next count
    cpu = core(bytes([0x75, 0x8C, 0xFF, 0x75, 0x8A, 0x1F, 0xD2, 0x8C]) + NOPS)
    until(cpu, 5)
    assert tf(cpu, 0) == 0
    until(cpu, 6)
    assert tf(cpu, 0) == 1 and timer(cpu, 0) == (0x00, 0x00)
    until(cpu, 6 + 40)                   # TL0 counts 0..31 then carries into TH0
    assert timer(cpu, 0) == (0x01, 0x08)


def test_mode3_splits_timer0_th0_runs_on_tr1_and_sets_tf1():
    # TMOD = 03H; TL0 = F0H, TH0 = FCH; SETB TR0, SETB TR1 (TR1 runs TH0 now)
    prog = bytes([0x75, 0x89, 0x03, 0x75, 0x8A, 0xF0, 0x75, 0x8C, 0xFC, 0xD2, 0x8C, 0xD2, 0x8E]) + NOPS
    cpu = core(prog)
    until(cpu, 8)                        # TR1 set at 8 (TR0 at 7)
    until(cpu, 8 + 4)
    assert tf(cpu, 1) == 1 and tf(cpu, 0) == 0 and timer(cpu, 0) == (0x00, 0xF5)
    until(cpu, 7 + 16)
    assert tf(cpu, 0) == 1 and timer(cpu, 0)[1] == 0x00


def test_gate_runs_timer0_only_while_int0_is_high():
    cpu = core(bytes([0x75, 0x89, 0x09, 0xD2, 0x8C]) + NOPS)  # GATE0 + mode 1; SETB TR0 at 3
    cpu.set_pin(3, 2, 0)
    until(cpu, 13)
    assert timer(cpu, 0) == (0, 0)
    cpu.set_pin(3, 2, 1)
    until(cpu, 23)
    assert timer(cpu, 0) == (0, 10)


def test_counter_mode_counts_falling_edges_of_t0():
    cpu = core(bytes([0x75, 0x89, 0x05, 0xD2, 0x8C]) + NOPS)  # C/T0 + mode 1
    until(cpu, 3)
    for _ in range(5):
        cpu.set_pin(3, 4, 0)
        cpu.step()
        cpu.set_pin(3, 4, 1)
        cpu.step()
    assert timer(cpu, 0) == (0, 5)


# ---- serial port ---------------------------------------------------------------------------
def serial_setup(th1: int, smod: bool) -> bytes:
    # SCON = 40H (mode 1); PCON = 80H if SMOD; TMOD = 20H; TH1; SETB TR1
    return bytes([0x75, 0x98, 0x40, 0x75, 0x87, 0x80 if smod else 0x00, 0x75, 0x89, 0x20,
                  0x75, 0x8D, th1, 0xD2, 0x8E])


def send(th1: int, smod: bool, byte: int = 0x55):
    """(TR1 cycle, [(start, byte, bit cycles)], core) after MOV SBUF,#byte."""
    frames = []
    cpu = core(serial_setup(th1, smod) + bytes([0x75, 0x99, byte]) + NOPS)
    cpu.on_tx = lambda start, b, bit: frames.append((start, b, bit))
    steps(cpu, 6)
    return 9, frames, cpu


def test_baud_from_timer1_and_smod():
    """baud = 2^SMOD * Fosc / (384 * (256 - TH1)): bit times in machine cycles."""
    for th1, smod, bit in ((0xF4, False, 384), (0xF4, True, 192), (0xFD, False, 96), (0xE8, False, 768)):
        _, frames, _ = send(th1, smod)
        assert frames[0][2] == bit, (th1, smod)
    _, frames, _ = send(0xF4, False)
    assert CRYSTAL_HZ / (12 * frames[0][2]) == 2400.0


def test_a_frame_starts_the_cycle_after_the_bit_counter_rolls_over():
    tr1, frames, cpu = send(0xF4, False)
    # TL1 counts from 0 at TR1: overflow 1 at +256, then every 12; the divide-by-32 rolls over
    # at overflow 32
    rollover = tr1 + 256 + 31 * 12
    assert frames == [(rollover + 1, 0x55, 384)]
    ti_at = rollover + 1 + 9 * 384                 # TI at the start of the stop bit
    until(cpu, ti_at - 1)
    assert not cpu.rd(0x98) & 0x02
    cpu.step()
    assert cpu.rd(0x98) & 0x02


def test_a_write_during_the_stop_bit_gives_back_to_back_frames():
    # the listing's putchar: JNB TI,$; CLR TI; MOV SBUF,A - twice, with TI pre-set (SCON = 52H)
    prog = bytes([0x75, 0x98, 0x52, 0x75, 0x89, 0x20, 0x75, 0x8D, 0xF4, 0xD2, 0x8E,
                  0x74, 0x41, 0x30, 0x99, 0xFD, 0xC2, 0x99, 0xF5, 0x99,
                  0x74, 0x42, 0x30, 0x99, 0xFD, 0xC2, 0x99, 0xF5, 0x99, 0x80, 0xFE])
    frames = []
    cpu = core(prog)
    cpu.on_tx = lambda start, b, bit: frames.append((start, b))
    until_pc = 0x1D
    while cpu.pc != until_pc:
        cpu.step()
    assert [b for _, b in frames] == [0x41, 0x42]
    assert frames[1][0] - frames[0][0] == 10 * 384


def test_sbuf_in_mode_0_is_reported_not_sent():
    seen, frames = [], []
    cpu = core(bytes([0x75, 0x99, 0x41]), protocol=lambda what, **d: seen.append(what))
    cpu.on_tx = lambda *f: frames.append(f)
    cpu.step()
    assert frames == [] and seen == ["serial-mode-not-modelled"]


# ---- interrupts ----------------------------------------------------------------------------
def isr_program(ie: int) -> dict:
    # 00H: LJMP 40H; 0BH: INC R7, RETI; 40H: TMOD = 02H, TH0 = TL0 = F0H, IE, SETB TR0, SJMP $
    prog = {0: 0x02, 1: 0x00, 2: 0x40, 0x0B: 0x0F, 0x0C: 0x32}
    body = [0x75, 0x89, 0x02, 0x75, 0x8C, 0xF0, 0x75, 0x8A, 0xF0, 0x75, 0xA8, ie, 0xD2, 0x8C, 0x80, 0xFE]
    prog.update({0x40 + i: v for i, v in enumerate(body)})
    return prog


def test_timer0_overflow_vectors_to_000b_and_reti_returns():
    cpu = core(isr_program(0x82))            # EA + ET0
    while cpu.pc != 0x4E:                    # the SJMP $ after SETB TR0 (ends at cycle 11)
        cpu.step()
    tr0 = cpu.cycles
    while cpu.pc != 0x0C:                    # a step serves the interrupt, then does INC R7
        cpu.step()
        assert cpu.cycles < 1000, "timer 0 interrupt never served"
    served = cpu.cycles - 1 - 2              # before INC R7 (1) and the LCALL (2)
    assert tr0 + 16 + 1 <= served <= tr0 + 16 + 2   # flag at +16, served at a boundary >= +17
    assert tf(cpu, 0) == 0                   # cleared by the vectoring
    assert cpu.ram[cpu.sfr[0x81] - 1: cpu.sfr[0x81] + 1] == [0x4E, 0x00]
    steps(cpu, 1)
    assert cpu.pc == 0x4E and r(cpu, 7) == 1
    until(cpu, tr0 + 16 * 10 + 8, exact=False)            # every overflow served: ISR is 5 cycles of 16
    assert r(cpu, 7) == 10


def test_no_interrupt_without_ea():
    cpu = core(isr_program(0x02))            # ET0 without EA
    until(cpu, 400, exact=False)
    assert r(cpu, 7) == 0 and tf(cpu, 0) == 1


def test_external_interrupt_edge_sets_ie0():
    # 03H: INC R6, RETI; 40H: SETB IT0, MOV IE,#81H, SJMP $
    prog = {0: 0x02, 1: 0x00, 2: 0x40, 0x03: 0x0E, 0x04: 0x32,
            0x40: 0xD2, 0x41: 0x88, 0x42: 0x75, 0x43: 0xA8, 0x44: 0x81, 0x45: 0x80, 0x46: 0xFE}
    cpu = core(prog)
    until(cpu, 20, exact=False)
    cpu.set_pin(3, 2, 0)                     # INT0 falling edge
    until(cpu, 40, exact=False)
    assert r(cpu, 6) == 1
    cpu.set_pin(3, 2, 1)
    until(cpu, 60, exact=False)
    assert r(cpu, 6) == 1


# ---- ports ---------------------------------------------------------------------------------
def test_a_pin_reads_latch_and_outside_drive():
    cpu = core(bytes([0x75, 0x90, 0x0F, 0xE5, 0x90]))            # MOV P1,#0FH; MOV A,P1
    cpu.set_pin(1, 0, 0)
    steps(cpu, 2)
    assert a(cpu) == 0x0E and cpu.pin(1, 0) == 0 and cpu.pin(1, 7) == 0 and cpu.pin(1, 3) == 1


def test_run_stops_after_an_output_and_before_the_limit():
    cpu = core(bytes([0x00, 0x00, 0xC2, 0x90, 0x00, 0x00, 0x80, 0xFE]))   # CLR P1.0 at cycle 3
    assert cpu.run(NEVER) == "output" and cpu.cycles == 3 and cpu.outputs == [(3, 1, 0xFE)]
    cpu.outputs.clear()
    assert cpu.run(6) == "limit" and cpu.cycles == 5
