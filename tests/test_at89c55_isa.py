"""The AT89C55 instruction set, class by class, from the MCS-51 user's manual's descriptions
(its worked examples where it gives them): flags, addressing modes, machine cycles."""
from __future__ import annotations

import pytest

from emulators.chips.mcs51.isa import CYCLES, LENGTH, MNEMONIC
from tests.at89c55_util import a, b, core, flags, psw, r, steps

MOV_A = 0x74          # MOV A,#data
MOV_R0 = 0x78         # MOV R0,#data (R1..R7: 0x79..0x7F)
SETB_C, CLR_C = 0xD3, 0xC3


# ---- arithmetic ------------------------------------------------------------------------------
def test_add_sets_carry_and_overflow_as_the_manuals_example():
    # A = C3H, R0 = AAH; ADD A,R0 -> A = 6DH, AC = 0, CY = 1, OV = 1
    cpu = core(bytes([MOV_A, 0xC3, MOV_R0, 0xAA, 0x28]))
    steps(cpu, 3)
    assert a(cpu) == 0x6D and flags(cpu) == {"CY": 1, "AC": 0, "OV": 1}


def test_addc_adds_the_carry():
    # A = C3H, R0 = AAH, CY = 1; ADDC A,R0 -> A = 6EH, AC = 0, CY = 1, OV = 1
    cpu = core(bytes([MOV_A, 0xC3, MOV_R0, 0xAA, SETB_C, 0x38]))
    steps(cpu, 4)
    assert a(cpu) == 0x6E and flags(cpu) == {"CY": 1, "AC": 0, "OV": 1}


def test_add_auxiliary_carry_from_bit_3():
    cpu = core(bytes([MOV_A, 0x0F, 0x24, 0x01]))
    steps(cpu, 2)
    assert a(cpu) == 0x10 and flags(cpu) == {"CY": 0, "AC": 1, "OV": 0}


def test_subb_borrows_as_the_manuals_example():
    # A = C9H, R2 = 54H, CY = 1; SUBB A,R2 -> A = 74H, CY = 0, AC = 0, OV = 1
    cpu = core(bytes([MOV_A, 0xC9, 0x7A, 0x54, SETB_C, 0x9A]))
    steps(cpu, 4)
    assert a(cpu) == 0x74 and flags(cpu) == {"CY": 0, "AC": 0, "OV": 1}


def test_subb_borrows_from_bit_4_and_from_bit_8():
    cpu = core(bytes([MOV_A, 0x10, CLR_C, 0x94, 0x01]))        # 10H - 1: a borrow into bit 3 only
    steps(cpu, 3)
    assert a(cpu) == 0x0F and flags(cpu) == {"CY": 0, "AC": 1, "OV": 0}
    cpu = core(bytes([MOV_A, 0x00, CLR_C, 0x94, 0x01]))        # 0 - 1: borrow out of bit 7
    steps(cpu, 3)
    assert a(cpu) == 0xFF and flags(cpu) == {"CY": 1, "AC": 1, "OV": 0}


def test_da_a_after_addc_as_the_manuals_example():
    # A = 56H, R3 = 67H, CY = 1: ADDC A,R3 -> BEH; DA A -> 24H, CY = 1 (56 + 67 + 1 = 124 BCD)
    cpu = core(bytes([MOV_A, 0x56, 0x7B, 0x67, SETB_C, 0x3B, 0xD4]))
    steps(cpu, 4)
    assert a(cpu) == 0xBE
    steps(cpu, 1)
    assert a(cpu) == 0x24 and flags(cpu)["CY"] == 1


def test_da_a_decrements_by_adding_99():
    # A = 30H; ADD A,#99H; DA A -> 29H, CY = 1 (30 - 1 = 29 in BCD, the manual's example)
    cpu = core(bytes([MOV_A, 0x30, 0x24, 0x99, 0xD4]))
    steps(cpu, 3)
    assert a(cpu) == 0x29 and flags(cpu)["CY"] == 1


def test_da_a_with_auxiliary_carry_only():
    # 09 + 09 = 12H with AC = 1: DA A -> 18H, CY stays 0
    cpu = core(bytes([MOV_A, 0x09, 0x24, 0x09, 0xD4]))
    steps(cpu, 3)
    assert a(cpu) == 0x18 and flags(cpu)["CY"] == 0


def test_mul_ab_as_the_manuals_example():
    # A = 80 (50H), B = 160 (A0H): 12800 = 3200H -> A = 00H, B = 32H, OV = 1, CY = 0
    cpu = core(bytes([MOV_A, 0x50, 0x75, 0xF0, 0xA0, SETB_C, 0xA4]))
    assert steps(cpu, 4) == 1 + 2 + 1 + 4
    assert (a(cpu), b(cpu)) == (0x00, 0x32) and flags(cpu)["OV"] == 1 and flags(cpu)["CY"] == 0


def test_div_ab_as_the_manuals_example_and_by_zero():
    # A = 251 (FBH), B = 18 (12H): A = 13 (0DH), B = 17 (11H), OV = 0, CY = 0
    cpu = core(bytes([MOV_A, 0xFB, 0x75, 0xF0, 0x12, SETB_C, 0x84]))
    assert steps(cpu, 4) == 1 + 2 + 1 + 4
    assert (a(cpu), b(cpu)) == (13, 17) and flags(cpu) == {"CY": 0, "AC": 0, "OV": 0}
    cpu = core(bytes([MOV_A, 0x07, 0x75, 0xF0, 0x00, 0x84]))
    steps(cpu, 3)
    assert flags(cpu)["OV"] == 1 and flags(cpu)["CY"] == 0


def test_inc_dec_wrap_without_touching_flags():
    cpu = core(bytes([MOV_A, 0xFF, 0x04, 0x14, 0x14, MOV_R0, 0x00, 0x18, 0x05, 0x30]))
    steps(cpu, 2)
    assert a(cpu) == 0x00 and flags(cpu) == {"CY": 0, "AC": 0, "OV": 0}
    steps(cpu, 2)
    assert a(cpu) == 0xFE
    steps(cpu, 2)
    assert r(cpu, 0) == 0xFF
    steps(cpu, 1)
    assert cpu.ram[0x30] == 1


def test_inc_dptr_carries_into_dph():
    cpu = core(bytes([0x90, 0x12, 0xFF, 0xA3, 0x90, 0xFF, 0xFF, 0xA3]))
    steps(cpu, 1)
    assert steps(cpu, 1) == 2
    assert (cpu.sfr[0x83], cpu.sfr[0x82]) == (0x13, 0x00)
    steps(cpu, 2)
    assert (cpu.sfr[0x83], cpu.sfr[0x82]) == (0x00, 0x00)


@pytest.mark.parametrize("value,parity", [(0x00, 0), (0x01, 1), (0x03, 0), (0x80, 1), (0xFF, 0), (0xFE, 1)])
def test_psw_parity_follows_the_accumulator(value, parity):
    cpu = core(bytes([MOV_A, value]))
    steps(cpu, 1)
    assert psw(cpu) & 1 == parity


# ---- logic -----------------------------------------------------------------------------------
def test_anl_orl_xrl_as_the_manuals_examples():
    cpu = core(bytes([MOV_A, 0xC3, MOV_R0, 0x55, 0x58]))        # ANL A,R0
    steps(cpu, 3)
    assert a(cpu) == 0x41
    cpu = core(bytes([MOV_A, 0xC3, MOV_R0, 0x55, 0x48]))        # ORL A,R0
    steps(cpu, 3)
    assert a(cpu) == 0xD7
    cpu = core(bytes([MOV_A, 0xC3, MOV_R0, 0xAA, 0x68]))        # XRL A,R0
    steps(cpu, 3)
    assert a(cpu) == 0x69


def test_logic_to_direct_memory():
    # MOV 30H,#0F0H; ORL 30H,#0FH; ANL 30H,#3CH; MOV A,#0FFH; XRL 30H,A
    cpu = core(bytes([0x75, 0x30, 0xF0, 0x43, 0x30, 0x0F, 0x53, 0x30, 0x3C, MOV_A, 0xFF, 0x62, 0x30]))
    steps(cpu, 2)
    assert cpu.ram[0x30] == 0xFF
    steps(cpu, 1)
    assert cpu.ram[0x30] == 0x3C
    steps(cpu, 2)
    assert cpu.ram[0x30] == 0xC3


def test_rotates_as_the_manuals_examples():
    cases = [(0x23, 0x8B, None), (0x03, 0xE2, None), (0x33, 0x8A, 1), (0x13, 0x62, 1)]
    for opcode, want, carry in cases:                            # RL, RR, RLC, RRC of C5H, CY = 0
        cpu = core(bytes([MOV_A, 0xC5, CLR_C, opcode]))
        steps(cpu, 3)
        assert a(cpu) == want, MNEMONIC[opcode]
        if carry is not None:
            assert flags(cpu)["CY"] == carry


def test_swap_cpl_clr_a():
    cpu = core(bytes([MOV_A, 0xC5, 0xC4, 0xF4, 0xE4]))
    steps(cpu, 2)
    assert a(cpu) == 0x5C
    steps(cpu, 1)
    assert a(cpu) == 0xA3
    steps(cpu, 1)
    assert a(cpu) == 0


# ---- data transfer ---------------------------------------------------------------------------
def test_mov_direct_direct_takes_the_source_first():
    # MOV 30H,#55H; MOV 40H,30H (85 30 40)
    cpu = core(bytes([0x75, 0x30, 0x55, 0x85, 0x30, 0x40]))
    assert steps(cpu, 2) == 4
    assert cpu.ram[0x40] == 0x55


def test_indirect_reaches_the_upper_ram_direct_reaches_the_sfrs():
    # MOV R0,#90H; MOV @R0,#77H; MOV A,@R0 -> 77H, while direct 90H is P1 (still FFH)
    cpu = core(bytes([MOV_R0, 0x90, 0x76, 0x77, 0xE6, 0xE5, 0x90]))
    steps(cpu, 3)
    assert a(cpu) == 0x77 and cpu.ram[0x90] == 0x77
    steps(cpu, 1)
    assert a(cpu) == 0xFF and cpu.sfr[0x90] == 0xFF


def test_register_banks_follow_rs1_rs0():
    # MOV R0,#11H; SETB RS0 (PSW.3 = bit D3H); MOV R0,#22H -> bank 1 R0 is RAM 08H
    cpu = core(bytes([MOV_R0, 0x11, 0xD2, 0xD3, MOV_R0, 0x22, 0xD2, 0xD4, MOV_R0, 0x33]))
    steps(cpu, 3)
    assert cpu.ram[0x00] == 0x11 and cpu.ram[0x08] == 0x22
    steps(cpu, 2)                                               # RS1 too: bank 3 at 18H
    assert cpu.ram[0x18] == 0x33


def test_movc_through_dptr_and_pc():
    prog = {0: 0x90, 1: 0x01, 2: 0x00, 3: MOV_A, 4: 0x02, 5: 0x93,   # MOV DPTR,#0100H; MOV A,#2; MOVC A,@A+DPTR
            6: MOV_A, 7: 0x01, 8: 0x83, 9: 0x00, 10: 0xAB,           # MOV A,#1; MOVC A,@A+PC -> code[9 + 1]
            0x100: 0x10, 0x101: 0x20, 0x102: 0x30}
    cpu = core(prog)
    steps(cpu, 2)
    assert steps(cpu, 1) == 2 and a(cpu) == 0x30
    steps(cpu, 1)
    assert steps(cpu, 1) == 2 and a(cpu) == 0xAB


def test_movx_reads_and_writes_external_ram_with_p2_as_the_page():
    # MOV DPTR,#1234H; MOV A,#5AH; MOVX @DPTR,A; CLR A; MOVX A,@DPTR
    # MOV P2,#12H; MOV R1,#34H; CLR A; MOVX A,@R1 -> the same cell
    prog = bytes([0x90, 0x12, 0x34, MOV_A, 0x5A, 0xF0, 0xE4, 0xE0,
                  0x75, 0xA0, 0x12, 0x79, 0x34, 0xE4, 0xE3])
    cpu = core(prog, xram=bytearray(0x10000))
    steps(cpu, 2)
    assert steps(cpu, 1) == 2 and cpu.xram[0x1234] == 0x5A
    steps(cpu, 2)
    assert a(cpu) == 0x5A
    steps(cpu, 3)
    assert steps(cpu, 1) == 2 and a(cpu) == 0x5A


def test_movx_without_external_ram_reads_the_floating_bus_and_says_so():
    seen = []
    cpu = core(bytes([0xE0]), protocol=lambda what, **d: seen.append(what))
    steps(cpu, 1)
    assert a(cpu) == 0xFF and seen == ["movx-without-external-ram"]


def test_push_pop_and_xch_xchd():
    # MOV A,#36H; PUSH ACC; POP 30H; MOV R0,#20H; MOV 20H,#75H; XCHD A,@R0; XCH A,30H
    prog = bytes([MOV_A, 0x36, 0xC0, 0xE0, 0xD0, 0x30, MOV_R0, 0x20, 0x75, 0x20, 0x75, 0xD6, 0xC5, 0x30])
    cpu = core(prog)
    steps(cpu, 2)
    assert cpu.sfr[0x81] == 0x08 and cpu.ram[0x08] == 0x36
    steps(cpu, 1)
    assert cpu.sfr[0x81] == 0x07 and cpu.ram[0x30] == 0x36
    steps(cpu, 3)                       # the manual's XCHD: A = 36H, (20H) = 75H -> 35H, 76H
    assert a(cpu) == 0x35 and cpu.ram[0x20] == 0x76
    steps(cpu, 1)
    assert a(cpu) == 0x36 and cpu.ram[0x30] == 0x35


def test_lcall_and_ret_use_the_stack_as_the_manual_says():
    # at 0123H: LCALL 1234H; at 1234H: RET. SP = 07H -> 08H = 26H, 09H = 01H, SP = 09H
    prog = {0: 0x02, 1: 0x01, 2: 0x23, 0x123: 0x12, 0x124: 0x12, 0x125: 0x34, 0x1234: 0x22}
    cpu = core(prog)
    steps(cpu, 1)
    assert steps(cpu, 1) == 2
    assert cpu.pc == 0x1234 and cpu.sfr[0x81] == 0x09 and cpu.ram[8:10] == [0x26, 0x01]
    assert steps(cpu, 1) == 2 and cpu.pc == 0x0126 and cpu.sfr[0x81] == 0x07


# ---- boolean ---------------------------------------------------------------------------------
def test_bit_operations_on_the_bit_addressable_ram():
    # SETB 00H; MOV C,00H; CPL 07H; ANL C,/07H; ORL C,07H; MOV 10H,C (bit 10H = RAM 22H.0)
    prog = bytes([0xD2, 0x00, 0xA2, 0x00, 0xB2, 0x07, 0xB0, 0x07, 0x72, 0x07, 0x92, 0x10])
    cpu = core(prog)
    steps(cpu, 2)
    assert cpu.ram[0x20] == 0x01 and flags(cpu)["CY"] == 1
    steps(cpu, 1)
    assert cpu.ram[0x20] == 0x81
    steps(cpu, 1)                       # C AND NOT 1 -> 0
    assert flags(cpu)["CY"] == 0
    steps(cpu, 1)                       # C OR 1 -> 1
    assert flags(cpu)["CY"] == 1
    assert steps(cpu, 1) == 2 and cpu.ram[0x22] == 0x01


def test_jbc_jumps_and_clears_the_bit():
    # SETB 00H; JBC 00H,+2; NOP; NOP; -> lands at 7, bit cleared
    cpu = core(bytes([0xD2, 0x00, 0x10, 0x00, 0x02, 0x00, 0x00, 0x00]))
    steps(cpu, 1)
    assert steps(cpu, 1) == 2 and cpu.pc == 7 and cpu.ram[0x20] == 0


def test_port_read_modify_write_reads_the_latch():
    """P1.0 held low from outside: MOV A,P1 reads the pin (FEH); ORL P1,#0 reads the latch
    (FFH) and writes it back, so the latch stays 1; MOV P1,P1 reads the pin into the latch."""
    cpu = core(bytes([0xE5, 0x90, 0x43, 0x90, 0x00, 0xB2, 0x91, 0x85, 0x90, 0x90]))
    cpu.set_pin(1, 0, 0)
    steps(cpu, 1)
    assert a(cpu) == 0xFE
    steps(cpu, 1)
    assert cpu.sfr[0x90] == 0xFF
    steps(cpu, 1)                       # CPL P1.1 reads the latch bit (1): -> 0
    assert cpu.sfr[0x90] == 0xFD
    steps(cpu, 1)
    assert cpu.sfr[0x90] == 0xFC        # pins FCH (P1.0 held low, P1.1 driven low) into the latch


def test_port_writes_are_outputs_with_their_cycle():
    cpu = core(bytes([0x00, 0x75, 0x80, 0x0F, 0xC2, 0x80]))    # NOP; MOV P0,#0FH; CLR P0.0
    steps(cpu, 3)
    assert cpu.outputs == [(3, 0, 0x0F), (4, 0, 0x0E)]


# ---- branches --------------------------------------------------------------------------------
def test_sjmp_ajmp_ljmp_targets():
    cpu = core({0: 0x80, 1: 0x10, 0x12: 0x80, 0x13: 0xFE})      # SJMP +10H -> 12H; SJMP $ (-2)
    assert steps(cpu, 1) == 2 and cpu.pc == 0x12
    steps(cpu, 1)
    assert cpu.pc == 0x12
    cpu = core({0: 0x02, 1: 0x07, 2: 0xF0, 0x7F0: 0xE1, 0x7F1: 0x55})   # LJMP 07F0H; AJMP 755H (page 7)
    steps(cpu, 2)
    assert cpu.pc == 0x0755


def test_acall_pushes_the_next_address():
    cpu = core({0: 0x71, 1: 0x00})                               # ACALL 300H (page 3)
    assert steps(cpu, 1) == 2
    assert cpu.pc == 0x300 and cpu.ram[8:10] == [0x02, 0x00]


def test_conditional_jumps():
    # MOV A,#0; JZ +1; NOP; JNZ +1 (not taken); SETB C; JC +1; NOP; JNC -> not taken
    prog = bytes([MOV_A, 0x00, 0x60, 0x01, 0x00, 0x70, 0x01, SETB_C, 0x40, 0x01, 0x00, 0x50, 0x10])
    cpu = core(prog)
    steps(cpu, 2)
    assert cpu.pc == 5
    steps(cpu, 1)
    assert cpu.pc == 7
    steps(cpu, 2)
    assert cpu.pc == 11
    steps(cpu, 1)
    assert cpu.pc == 13


def test_jb_jnb_read_the_pin():
    cpu = core(bytes([0x20, 0x90, 0x03, 0x30, 0x90, 0x00]))      # JB P1.0,+3; JNB P1.0,+0
    cpu.set_pin(1, 0, 0)
    steps(cpu, 1)
    assert cpu.pc == 3
    assert steps(cpu, 1) == 2 and cpu.pc == 6


def test_cjne_jumps_when_unequal_and_sets_carry_when_less():
    # R7 = 56H: CJNE R7,#60H,+n -> jumps, CY = 1 (the manual's example)
    cpu = core(bytes([0x7F, 0x56, 0xBF, 0x60, 0x05]))
    steps(cpu, 1)
    assert steps(cpu, 1) == 2 and cpu.pc == 10 and flags(cpu)["CY"] == 1
    cpu = core(bytes([MOV_A, 0x60, 0xB4, 0x60, 0x05]))           # equal: falls through, CY = 0
    steps(cpu, 2)
    assert cpu.pc == 5 and flags(cpu)["CY"] == 0
    cpu = core(bytes([0x75, 0x30, 0x10, MOV_A, 0x20, 0xB5, 0x30, 0x02]))   # CJNE A,30H: 20H > 10H
    steps(cpu, 3)
    assert cpu.pc == 10 and flags(cpu)["CY"] == 0


def test_djnz_counts_down_registers_and_memory():
    # MOV R2,#3; DJNZ R2,$ -> 3 passes; MOV 40H,#1; DJNZ 40H,$ -> falls through at 0
    cpu = core(bytes([0x7A, 0x03, 0xDA, 0xFE, 0x75, 0x40, 0x01, 0xD5, 0x40, 0xFD]))
    steps(cpu, 1)
    assert steps(cpu, 3) == 6 and r(cpu, 2) == 0 and cpu.pc == 4
    steps(cpu, 2)
    assert cpu.ram[0x40] == 0 and cpu.pc == 10


def test_jmp_at_a_plus_dptr_is_a_jump_table():
    # MOV DPTR,#0010H; MOV A,#4; JMP @A+DPTR -> 14H
    cpu = core(bytes([0x90, 0x00, 0x10, MOV_A, 0x04, 0x73]))
    steps(cpu, 2)
    assert steps(cpu, 1) == 2 and cpu.pc == 0x14


def test_undefined_opcode_and_unprogrammed_memory_halt_with_the_pc():
    cpu = core(bytes([0x00, 0xA5]))
    assert cpu.run(1000) == "fault" and cpu.halted == ("undefined-opcode", 1)
    cpu = core(bytes([0x00, 0x00]))
    assert cpu.run(1000) == "fault" and cpu.halted == ("unprogrammed-memory", 2)


# ---- the table -------------------------------------------------------------------------------
def test_cycle_counts_by_class():
    """The manual's machine cycles: MUL/DIV 4; jumps, calls, returns, MOVC, MOVX, INC DPTR,
    register/indirect <-> direct moves and 3-byte instructions 2; the rest 1."""
    four = {0x84, 0xA4}
    two = set()
    for op in range(256):
        m = MNEMONIC[op]
        if (m.split()[0] in ("AJMP", "ACALL", "LJMP", "LCALL", "SJMP", "RET", "RETI", "JMP", "JC",
                             "JNC", "JZ", "JNZ", "JB", "JNB", "JBC", "CJNE", "DJNZ", "MOVC", "MOVX",
                             "PUSH", "POP")
                or m in ("INC DPTR", "MOV DPTR,#data16", "MOV bit,C", "ORL C,bit", "ANL C,bit",
                         "ORL C,/bit", "ANL C,/bit")
                or m.startswith(("MOV direct,R", "MOV direct,@", "MOV direct,direct"))
                or (m.startswith("MOV R") and m.endswith(",direct"))
                or (m.startswith("MOV @") and m.endswith(",direct"))
                or m in ("MOV direct,#data", "ORL direct,#data", "ANL direct,#data", "XRL direct,#data")):
            two.add(op)
    for op in range(256):
        want = 4 if op in four else 2 if op in two else 1
        assert CYCLES[op] == want, f"{op:02X} {MNEMONIC[op]}"


def test_instruction_lengths_sum_as_the_opcode_map():
    # 2-byte: AJMP/ACALL 16, INC/DEC direct 2, six A,#data and six A,direct, three direct,A,
    # five relative jumps, nine bit instructions, MOV A,#data, @Ri/Rn,#data 10, direct<->@Ri/Rn 20,
    # PUSH, POP, XCH A,direct, MOV A,direct, MOV direct,A, DJNZ Rn 8 = 91.
    # 3-byte: LJMP, LCALL, JBC, JB, JNB, three direct,#data, MOV direct,#data, MOV direct,direct,
    # MOV DPTR, CJNE 12, DJNZ direct = 24. The other 140 opcodes are 1 byte (+ A5H, undefined).
    counts = {n: sum(1 for op in range(256) if LENGTH[op] == n) for n in (1, 2, 3)}
    assert counts == {1: 141, 2: 91, 3: 24}
