"""The MCS-51 instruction set: the opcode table (mnemonic, bytes, machine cycles) and one small
handler per opcode (MCS-51 family user's manual, "Instruction Set": Table 10 (instructions that
affect flags), the opcode map and each instruction's description; AT89C55 datasheet: the same core).

One machine cycle is 12 oscillator periods. Cycle counts are the manual's: 1 for most one- and
two-byte instructions, 2 for jumps, calls, returns, MOVC, MOVX, INC DPTR, the three-byte
instructions and the register/indirect <-> direct moves, 4 for MUL AB and DIV AB.

A handler is `h(pc) -> next pc`, `pc` being the address of its opcode. Handlers work on the core's
plain lists (`ram`, `sfr`, `code`) and go through the core's `rd`/`wr` (and bit) accessors for
SFRs, where the ports read pins, read-modify-write instructions read latches (`rdl`, `rbitl`), and
the timers and the serial port are brought up to date. PSW.P is computed from ACC when PSW is read.
0xA5 is the one undefined opcode; the core reports it.
"""
from __future__ import annotations

from emulators.chips.mcs51.sfr import ACC, AC, B, CY, DPH, DPL, OV, PSW, SP

# (mnemonic, bytes, cycles) for every opcode; Rn/@Ri variants are expanded below
_TABLE = {
    0x00: ("NOP", 1, 1), 0x02: ("LJMP addr16", 3, 2), 0x03: ("RR A", 1, 1), 0x04: ("INC A", 1, 1),
    0x05: ("INC direct", 2, 1), 0x10: ("JBC bit,rel", 3, 2), 0x12: ("LCALL addr16", 3, 2),
    0x13: ("RRC A", 1, 1), 0x14: ("DEC A", 1, 1), 0x15: ("DEC direct", 2, 1),
    0x20: ("JB bit,rel", 3, 2), 0x22: ("RET", 1, 2), 0x23: ("RL A", 1, 1),
    0x24: ("ADD A,#data", 2, 1), 0x25: ("ADD A,direct", 2, 1), 0x30: ("JNB bit,rel", 3, 2),
    0x32: ("RETI", 1, 2), 0x33: ("RLC A", 1, 1), 0x34: ("ADDC A,#data", 2, 1),
    0x35: ("ADDC A,direct", 2, 1), 0x40: ("JC rel", 2, 2), 0x42: ("ORL direct,A", 2, 1),
    0x43: ("ORL direct,#data", 3, 2), 0x44: ("ORL A,#data", 2, 1), 0x45: ("ORL A,direct", 2, 1),
    0x50: ("JNC rel", 2, 2), 0x52: ("ANL direct,A", 2, 1), 0x53: ("ANL direct,#data", 3, 2),
    0x54: ("ANL A,#data", 2, 1), 0x55: ("ANL A,direct", 2, 1), 0x60: ("JZ rel", 2, 2),
    0x62: ("XRL direct,A", 2, 1), 0x63: ("XRL direct,#data", 3, 2), 0x64: ("XRL A,#data", 2, 1),
    0x65: ("XRL A,direct", 2, 1), 0x70: ("JNZ rel", 2, 2), 0x72: ("ORL C,bit", 2, 2),
    0x73: ("JMP @A+DPTR", 1, 2), 0x74: ("MOV A,#data", 2, 1), 0x75: ("MOV direct,#data", 3, 2),
    0x80: ("SJMP rel", 2, 2), 0x82: ("ANL C,bit", 2, 2), 0x83: ("MOVC A,@A+PC", 1, 2),
    0x84: ("DIV AB", 1, 4), 0x85: ("MOV direct,direct", 3, 2), 0x90: ("MOV DPTR,#data16", 3, 2),
    0x92: ("MOV bit,C", 2, 2), 0x93: ("MOVC A,@A+DPTR", 1, 2), 0x94: ("SUBB A,#data", 2, 1),
    0x95: ("SUBB A,direct", 2, 1), 0xA0: ("ORL C,/bit", 2, 2), 0xA2: ("MOV C,bit", 2, 1),
    0xA3: ("INC DPTR", 1, 2), 0xA4: ("MUL AB", 1, 4), 0xA5: ("(undefined)", 1, 1),
    0xB0: ("ANL C,/bit", 2, 2), 0xB2: ("CPL bit", 2, 1), 0xB3: ("CPL C", 1, 1),
    0xB4: ("CJNE A,#data,rel", 3, 2), 0xB5: ("CJNE A,direct,rel", 3, 2), 0xC0: ("PUSH direct", 2, 2),
    0xC2: ("CLR bit", 2, 1), 0xC3: ("CLR C", 1, 1), 0xC4: ("SWAP A", 1, 1),
    0xC5: ("XCH A,direct", 2, 1), 0xD0: ("POP direct", 2, 2), 0xD2: ("SETB bit", 2, 1),
    0xD3: ("SETB C", 1, 1), 0xD4: ("DA A", 1, 1), 0xD5: ("DJNZ direct,rel", 3, 2),
    0xE0: ("MOVX A,@DPTR", 1, 2), 0xE4: ("CLR A", 1, 1), 0xE5: ("MOV A,direct", 2, 1),
    0xF0: ("MOVX @DPTR,A", 1, 2), 0xF4: ("CPL A", 1, 1), 0xF5: ("MOV direct,A", 2, 1),
}
# rows whose low nibble 6-7 is @R0/@R1 and 8-F is R0-R7: (row, mnemonic with X, @Ri bytes/cycles, Rn bytes/cycles)
_ROWS = [(0x00, "INC X", (1, 1), (1, 1)), (0x10, "DEC X", (1, 1), (1, 1)),
         (0x20, "ADD A,X", (1, 1), (1, 1)), (0x30, "ADDC A,X", (1, 1), (1, 1)),
         (0x40, "ORL A,X", (1, 1), (1, 1)), (0x50, "ANL A,X", (1, 1), (1, 1)),
         (0x60, "XRL A,X", (1, 1), (1, 1)), (0x70, "MOV X,#data", (2, 1), (2, 1)),
         (0x80, "MOV direct,X", (2, 2), (2, 2)), (0x90, "SUBB A,X", (1, 1), (1, 1)),
         (0xA0, "MOV X,direct", (2, 2), (2, 2)), (0xB0, "CJNE X,#data,rel", (3, 2), (3, 2)),
         (0xC0, "XCH A,X", (1, 1), (1, 1)), (0xD0, "XCHD A,X", (1, 1), None),
         (0xE0, "MOV A,X", (1, 1), (1, 1)), (0xF0, "MOV X,A", (1, 1), (1, 1))]


def _opcode_table() -> list[tuple[str, int, int]]:
    table: list = [None] * 256
    for op, entry in _TABLE.items():
        table[op] = entry
    for page in range(8):
        table[(page << 5) | 0x01] = ("AJMP addr11", 2, 2)
        table[(page << 5) | 0x11] = ("ACALL addr11", 2, 2)
    for row, text, ind, reg in _ROWS:
        for i in (0, 1):
            table[row | 6 | i] = (text.replace("X", f"@R{i}"), *ind)
        for n in range(8):
            if reg is not None:
                table[row | 8 | n] = (text.replace("X", f"R{n}"), *reg)
            else:
                table[row | 8 | n] = (f"DJNZ R{n},rel", 2, 2)
    table[0xE2], table[0xE3] = ("MOVX A,@R0", 1, 2), ("MOVX A,@R1", 1, 2)
    table[0xF2], table[0xF3] = ("MOVX @R0,A", 1, 2), ("MOVX @R1,A", 1, 2)
    assert all(e is not None for e in table)
    return table


OPCODES = _opcode_table()
MNEMONIC = tuple(e[0] for e in OPCODES)
LENGTH = tuple(e[1] for e in OPCODES)
CYCLES = tuple(e[2] for e in OPCODES)
UNDEFINED = 0xA5


def _rel(pc_next: int, offset: int) -> int:
    return (pc_next + (offset - 256 if offset > 127 else offset)) & 0xFFFF


def make_handlers(cpu) -> list:
    """The 256 handlers bound to one core's state."""
    ram, sfr, code = cpu.ram, cpu.sfr, cpu.code
    rd, wr, rdl = cpu.rd, cpu.wr, cpu.rdl
    rbit, rbitl, wbit = cpu.rbit, cpu.rbitl, cpu.wbit
    H: list = [None] * 256

    def op(*codes):
        def deco(fn):
            for c in codes:
                H[c] = fn
            return fn
        return deco

    # ---- flags -------------------------------------------------------------------------------
    def add(a, b, c):
        r = a + b + c
        psw = sfr[PSW] & 0x3B
        if r > 0xFF:
            psw |= CY
        if (a & 0xF) + (b & 0xF) + c > 0xF:
            psw |= AC
        if ~(a ^ b) & (a ^ r) & 0x80:
            psw |= OV
        sfr[PSW] = psw
        sfr[ACC] = r & 0xFF

    def subb(a, b):
        c = 1 if sfr[PSW] & CY else 0
        r = a - b - c
        psw = sfr[PSW] & 0x3B
        if r < 0:
            psw |= CY
        if (a & 0xF) - (b & 0xF) - c < 0:
            psw |= AC
        if (a ^ b) & (a ^ r) & 0x80:
            psw |= OV
        sfr[PSW] = psw
        sfr[ACC] = r & 0xFF

    # operand fetchers for the 16 row variants: (value getter, setter) by low nibble
    def reg_get(n):
        return lambda: ram[cpu.rb + n]

    def reg_set(n):
        def s(v):
            ram[cpu.rb + n] = v
        return s

    def ind_get(i):
        return lambda: ram[ram[cpu.rb + i]]

    def ind_set(i):
        def s(v):
            ram[ram[cpu.rb + i]] = v
        return s

    def rows(row):
        """[(opcode, get, set)] for @R0, @R1, R0..R7 of a row."""
        out = [(row | 6 | i, ind_get(i), ind_set(i)) for i in (0, 1)]
        return out + [(row | 8 | n, reg_get(n), reg_set(n)) for n in range(8)]

    def drd(a):
        return ram[a] if a < 0x80 else rd(a)

    def dwr(a, v):
        if a < 0x80:
            ram[a] = v
        else:
            wr(a, v)

    def drdl(a):
        return ram[a] if a < 0x80 else rdl(a)

    # ---- 0x00-0x0F -----------------------------------------------------------------------
    @op(0x00)
    def nop(pc):
        return pc + 1

    for page in range(8):
        base = page << 8

        def ajmp(pc, base=base):
            return ((pc + 2) & 0xF800) | base | code[pc + 1]

        def acall(pc, base=base):
            ret = pc + 2
            sp = sfr[SP]
            ram[(sp + 1) & 0xFF] = ret & 0xFF
            ram[(sp + 2) & 0xFF] = (ret >> 8) & 0xFF
            sfr[SP] = (sp + 2) & 0xFF
            return (ret & 0xF800) | base | code[pc + 1]
        H[(page << 5) | 0x01] = ajmp
        H[(page << 5) | 0x11] = acall

    @op(0x02)
    def ljmp(pc):
        return (code[pc + 1] << 8) | code[pc + 2]

    @op(0x12)
    def lcall(pc):
        ret = pc + 3
        sp = sfr[SP]
        ram[(sp + 1) & 0xFF] = ret & 0xFF
        ram[(sp + 2) & 0xFF] = (ret >> 8) & 0xFF
        sfr[SP] = (sp + 2) & 0xFF
        return (code[pc + 1] << 8) | code[pc + 2]

    @op(0x22)
    def ret(pc):
        sp = sfr[SP]
        sfr[SP] = (sp - 2) & 0xFF
        return (ram[sp] << 8) | ram[(sp - 1) & 0xFF]

    @op(0x32)
    def reti(pc):
        sp = sfr[SP]
        sfr[SP] = (sp - 2) & 0xFF
        cpu.reti()
        return (ram[sp] << 8) | ram[(sp - 1) & 0xFF]

    @op(0x03)
    def rr_a(pc):
        a = sfr[ACC]
        sfr[ACC] = (a >> 1) | ((a & 1) << 7)
        return pc + 1

    @op(0x23)
    def rl_a(pc):
        a = sfr[ACC]
        sfr[ACC] = ((a << 1) & 0xFF) | (a >> 7)
        return pc + 1

    @op(0x13)
    def rrc_a(pc):
        a, psw = sfr[ACC], sfr[PSW]
        sfr[ACC] = (a >> 1) | (psw & CY)
        sfr[PSW] = (psw & 0x7F) | ((a & 1) << 7)
        return pc + 1

    @op(0x33)
    def rlc_a(pc):
        a, psw = sfr[ACC], sfr[PSW]
        sfr[ACC] = ((a << 1) & 0xFF) | (psw >> 7)
        sfr[PSW] = (psw & 0x7F) | (a & 0x80)
        return pc + 1

    @op(0x04)
    def inc_a(pc):
        sfr[ACC] = (sfr[ACC] + 1) & 0xFF
        return pc + 1

    @op(0x14)
    def dec_a(pc):
        sfr[ACC] = (sfr[ACC] - 1) & 0xFF
        return pc + 1

    @op(0x05)
    def inc_dir(pc):
        a = code[pc + 1]
        dwr(a, (drdl(a) + 1) & 0xFF)
        return pc + 2

    @op(0x15)
    def dec_dir(pc):
        a = code[pc + 1]
        dwr(a, (drdl(a) - 1) & 0xFF)
        return pc + 2

    for opc, get, put in rows(0x00):
        H[opc] = lambda pc, g=get, s=put: (s((g() + 1) & 0xFF), pc + 1)[1]
    for opc, get, put in rows(0x10):
        H[opc] = lambda pc, g=get, s=put: (s((g() - 1) & 0xFF), pc + 1)[1]
    # registers directly (the hot ones): faster than the generic lambdas
    for n in range(8):
        def inc_r(pc, n=n):
            i = cpu.rb + n
            ram[i] = (ram[i] + 1) & 0xFF
            return pc + 1

        def dec_r(pc, n=n):
            i = cpu.rb + n
            ram[i] = (ram[i] - 1) & 0xFF
            return pc + 1
        H[0x08 | n], H[0x18 | n] = inc_r, dec_r

    # ---- arithmetic ----------------------------------------------------------------------
    @op(0x24)
    def add_imm(pc):
        add(sfr[ACC], code[pc + 1], 0)
        return pc + 2

    @op(0x25)
    def add_dir(pc):
        add(sfr[ACC], drd(code[pc + 1]), 0)
        return pc + 2

    @op(0x34)
    def addc_imm(pc):
        add(sfr[ACC], code[pc + 1], 1 if sfr[PSW] & CY else 0)
        return pc + 2

    @op(0x35)
    def addc_dir(pc):
        add(sfr[ACC], drd(code[pc + 1]), 1 if sfr[PSW] & CY else 0)
        return pc + 2

    @op(0x94)
    def subb_imm(pc):
        subb(sfr[ACC], code[pc + 1])
        return pc + 2

    @op(0x95)
    def subb_dir(pc):
        subb(sfr[ACC], drd(code[pc + 1]))
        return pc + 2

    for opc, get, _ in rows(0x20):
        H[opc] = lambda pc, g=get: (add(sfr[ACC], g(), 0), pc + 1)[1]
    for opc, get, _ in rows(0x30):
        H[opc] = lambda pc, g=get: (add(sfr[ACC], g(), 1 if sfr[PSW] & CY else 0), pc + 1)[1]
    for opc, get, _ in rows(0x90):
        H[opc] = lambda pc, g=get: (subb(sfr[ACC], g()), pc + 1)[1]

    @op(0xA4)
    def mul_ab(pc):
        r = sfr[ACC] * sfr[B]
        sfr[ACC], sfr[B] = r & 0xFF, r >> 8
        sfr[PSW] = (sfr[PSW] & 0x7B) | (OV if r > 0xFF else 0)
        return pc + 1

    @op(0x84)
    def div_ab(pc):
        a, b = sfr[ACC], sfr[B]
        if b == 0:                       # manual: A and B undefined, OV set; kept unchanged here
            sfr[PSW] = (sfr[PSW] & 0x7B) | OV
        else:
            sfr[ACC], sfr[B] = a // b, a % b
            sfr[PSW] &= 0x7B
        return pc + 1

    @op(0xD4)
    def da_a(pc):
        a, psw = sfr[ACC], sfr[PSW]
        if (a & 0x0F) > 9 or psw & AC:
            a += 6
            if a > 0xFF:
                psw |= CY                # set by a carry out, never cleared
            a &= 0xFF
        if (a >> 4) > 9 or psw & CY:
            a += 0x60
            if a > 0xFF:
                psw |= CY
            a &= 0xFF
        sfr[ACC], sfr[PSW] = a, psw
        return pc + 1

    # ---- logic ---------------------------------------------------------------------------
    for base, fn in ((0x40, int.__or__), (0x50, int.__and__), (0x60, int.__xor__)):
        def to_dir_a(pc, fn=fn):
            a = code[pc + 1]
            dwr(a, fn(drdl(a), sfr[ACC]))
            return pc + 2

        def to_dir_imm(pc, fn=fn):
            a = code[pc + 1]
            dwr(a, fn(drdl(a), code[pc + 2]))
            return pc + 3

        def a_imm(pc, fn=fn):
            sfr[ACC] = fn(sfr[ACC], code[pc + 1])
            return pc + 2

        def a_dir(pc, fn=fn):
            sfr[ACC] = fn(sfr[ACC], drd(code[pc + 1]))
            return pc + 2
        H[base | 2], H[base | 3], H[base | 4], H[base | 5] = to_dir_a, to_dir_imm, a_imm, a_dir
        for opc, get, _ in rows(base):
            H[opc] = lambda pc, g=get, fn=fn: (sfr.__setitem__(ACC, fn(sfr[ACC], g())), pc + 1)[1]

    @op(0xE4)
    def clr_a(pc):
        sfr[ACC] = 0
        return pc + 1

    @op(0xF4)
    def cpl_a(pc):
        sfr[ACC] ^= 0xFF
        return pc + 1

    @op(0xC4)
    def swap_a(pc):
        a = sfr[ACC]
        sfr[ACC] = ((a << 4) & 0xF0) | (a >> 4)
        return pc + 1

    # ---- data transfer -------------------------------------------------------------------
    @op(0x74)
    def mov_a_imm(pc):
        sfr[ACC] = code[pc + 1]
        return pc + 2

    @op(0xE5)
    def mov_a_dir(pc):
        sfr[ACC] = drd(code[pc + 1])
        return pc + 2

    @op(0xF5)
    def mov_dir_a(pc):
        dwr(code[pc + 1], sfr[ACC])
        return pc + 2

    @op(0x75)
    def mov_dir_imm(pc):
        dwr(code[pc + 1], code[pc + 2])
        return pc + 3

    @op(0x85)
    def mov_dir_dir(pc):                 # encoded source first, then destination
        dwr(code[pc + 2], drd(code[pc + 1]))
        return pc + 3

    for n in range(8):
        def mov_a_r(pc, n=n):
            sfr[ACC] = ram[cpu.rb + n]
            return pc + 1

        def mov_r_a(pc, n=n):
            ram[cpu.rb + n] = sfr[ACC]
            return pc + 1

        def mov_r_imm(pc, n=n):
            ram[cpu.rb + n] = code[pc + 1]
            return pc + 2

        def mov_dir_r(pc, n=n):
            dwr(code[pc + 1], ram[cpu.rb + n])
            return pc + 2

        def mov_r_dir(pc, n=n):
            ram[cpu.rb + n] = drd(code[pc + 1])
            return pc + 2
        H[0xE8 | n], H[0xF8 | n], H[0x78 | n], H[0x88 | n], H[0xA8 | n] = (
            mov_a_r, mov_r_a, mov_r_imm, mov_dir_r, mov_r_dir)
    for i in (0, 1):
        def mov_a_ind(pc, i=i):
            sfr[ACC] = ram[ram[cpu.rb + i]]
            return pc + 1

        def mov_ind_a(pc, i=i):
            ram[ram[cpu.rb + i]] = sfr[ACC]
            return pc + 1

        def mov_ind_imm(pc, i=i):
            ram[ram[cpu.rb + i]] = code[pc + 1]
            return pc + 2

        def mov_dir_ind(pc, i=i):
            dwr(code[pc + 1], ram[ram[cpu.rb + i]])
            return pc + 2

        def mov_ind_dir(pc, i=i):
            ram[ram[cpu.rb + i]] = drd(code[pc + 1])
            return pc + 2

        def movx_a_ind(pc, i=i):         # 8-bit address on P0; P2 keeps its latch (page)
            sfr[ACC] = cpu.movx_read((sfr[0xA0] << 8) | ram[cpu.rb + i])
            return pc + 1

        def movx_ind_a(pc, i=i):
            cpu.movx_write((sfr[0xA0] << 8) | ram[cpu.rb + i], sfr[ACC])
            return pc + 1

        def xchd(pc, i=i):
            p = ram[cpu.rb + i]
            a, m = sfr[ACC], ram[p]
            sfr[ACC], ram[p] = (a & 0xF0) | (m & 0x0F), (m & 0xF0) | (a & 0x0F)
            return pc + 1
        H[0xE6 | i], H[0xF6 | i], H[0x76 | i], H[0x86 | i], H[0xA6 | i] = (
            mov_a_ind, mov_ind_a, mov_ind_imm, mov_dir_ind, mov_ind_dir)
        H[0xE2 | i], H[0xF2 | i], H[0xD6 | i] = movx_a_ind, movx_ind_a, xchd

    @op(0x90)
    def mov_dptr(pc):
        sfr[DPH], sfr[DPL] = code[pc + 1], code[pc + 2]
        return pc + 3

    @op(0xA3)
    def inc_dptr(pc):
        d = ((sfr[DPH] << 8) | sfr[DPL]) + 1
        sfr[DPH], sfr[DPL] = (d >> 8) & 0xFF, d & 0xFF
        return pc + 1

    @op(0x93)
    def movc_dptr(pc):
        sfr[ACC] = cpu.movc((((sfr[DPH] << 8) | sfr[DPL]) + sfr[ACC]) & 0xFFFF)
        return pc + 1

    @op(0x83)
    def movc_pc(pc):
        sfr[ACC] = cpu.movc((pc + 1 + sfr[ACC]) & 0xFFFF)
        return pc + 1

    @op(0xE0)
    def movx_a_dptr(pc):
        sfr[ACC] = cpu.movx_read((sfr[DPH] << 8) | sfr[DPL])
        return pc + 1

    @op(0xF0)
    def movx_dptr_a(pc):
        cpu.movx_write((sfr[DPH] << 8) | sfr[DPL], sfr[ACC])
        return pc + 1

    @op(0xC0)
    def push(pc):
        sp = (sfr[SP] + 1) & 0xFF
        ram[sp] = drd(code[pc + 1])
        sfr[SP] = sp
        return pc + 2

    @op(0xD0)
    def pop(pc):
        sp = sfr[SP]
        v = ram[sp]
        sfr[SP] = (sp - 1) & 0xFF
        dwr(code[pc + 1], v)
        return pc + 2

    @op(0xC5)
    def xch_dir(pc):
        a = code[pc + 1]
        v = drd(a)
        dwr(a, sfr[ACC])
        sfr[ACC] = v
        return pc + 2

    for opc, get, put in rows(0xC0):
        def xch(pc, g=get, s=put):
            v = g()
            s(sfr[ACC])
            sfr[ACC] = v
            return pc + 1
        H[opc] = xch

    # ---- boolean -------------------------------------------------------------------------
    @op(0xC3)
    def clr_c(pc):
        sfr[PSW] &= 0x7F
        return pc + 1

    @op(0xD3)
    def setb_c(pc):
        sfr[PSW] |= CY
        return pc + 1

    @op(0xB3)
    def cpl_c(pc):
        sfr[PSW] ^= CY
        return pc + 1

    @op(0xC2)
    def clr_bit(pc):
        wbit(code[pc + 1], 0)
        return pc + 2

    @op(0xD2)
    def setb_bit(pc):
        wbit(code[pc + 1], 1)
        return pc + 2

    @op(0xB2)
    def cpl_bit(pc):
        b = code[pc + 1]
        wbit(b, rbitl(b) ^ 1)
        return pc + 2

    @op(0xA2)
    def mov_c_bit(pc):
        sfr[PSW] = (sfr[PSW] & 0x7F) | (rbit(code[pc + 1]) << 7)
        return pc + 2

    @op(0x92)
    def mov_bit_c(pc):
        wbit(code[pc + 1], sfr[PSW] >> 7)
        return pc + 2

    @op(0x82)
    def anl_c_bit(pc):
        if not rbit(code[pc + 1]):
            sfr[PSW] &= 0x7F
        return pc + 2

    @op(0xB0)
    def anl_c_nbit(pc):
        if rbit(code[pc + 1]):
            sfr[PSW] &= 0x7F
        return pc + 2

    @op(0x72)
    def orl_c_bit(pc):
        if rbit(code[pc + 1]):
            sfr[PSW] |= CY
        return pc + 2

    @op(0xA0)
    def orl_c_nbit(pc):
        if not rbit(code[pc + 1]):
            sfr[PSW] |= CY
        return pc + 2

    # ---- branches ------------------------------------------------------------------------
    @op(0x80)
    def sjmp(pc):
        return _rel(pc + 2, code[pc + 1])

    @op(0x73)
    def jmp_a_dptr(pc):
        return (((sfr[DPH] << 8) | sfr[DPL]) + sfr[ACC]) & 0xFFFF

    @op(0x40)
    def jc(pc):
        return _rel(pc + 2, code[pc + 1]) if sfr[PSW] & CY else pc + 2

    @op(0x50)
    def jnc(pc):
        return pc + 2 if sfr[PSW] & CY else _rel(pc + 2, code[pc + 1])

    @op(0x60)
    def jz(pc):
        return pc + 2 if sfr[ACC] else _rel(pc + 2, code[pc + 1])

    @op(0x70)
    def jnz(pc):
        return _rel(pc + 2, code[pc + 1]) if sfr[ACC] else pc + 2

    @op(0x20)
    def jb(pc):
        return _rel(pc + 3, code[pc + 2]) if rbit(code[pc + 1]) else pc + 3

    @op(0x30)
    def jnb(pc):
        return pc + 3 if rbit(code[pc + 1]) else _rel(pc + 3, code[pc + 2])

    @op(0x10)
    def jbc(pc):                         # read-modify-write: reads the latch, clears the bit
        b = code[pc + 1]
        if rbitl(b):
            wbit(b, 0)
            return _rel(pc + 3, code[pc + 2])
        return pc + 3

    def cjne(pc, x, y):
        psw = sfr[PSW]
        sfr[PSW] = (psw | CY) if x < y else (psw & 0x7F)
        return _rel(pc + 3, code[pc + 2]) if x != y else pc + 3

    @op(0xB4)
    def cjne_a_imm(pc):
        return cjne(pc, sfr[ACC], code[pc + 1])

    @op(0xB5)
    def cjne_a_dir(pc):
        return cjne(pc, sfr[ACC], drd(code[pc + 1]))

    for opc, get, _ in rows(0xB0):
        H[opc] = lambda pc, g=get: cjne(pc, g(), code[pc + 1])

    @op(0xD5)
    def djnz_dir(pc):
        a = code[pc + 1]
        v = (drdl(a) - 1) & 0xFF
        dwr(a, v)
        return _rel(pc + 3, code[pc + 2]) if v else pc + 3

    for n in range(8):
        def djnz_r(pc, n=n):
            i = cpu.rb + n
            v = (ram[i] - 1) & 0xFF
            ram[i] = v
            return _rel(pc + 2, code[pc + 1]) if v else pc + 2
        H[0xD8 | n] = djnz_r

    @op(UNDEFINED)
    def undefined(pc):
        cpu.fault("undefined-opcode", pc)
        return pc

    assert all(h is not None for h in H)
    return H
