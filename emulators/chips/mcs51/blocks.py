"""Straight-line blocks: runs of instructions that only touch registers, internal RAM, ACC, B,
DPTR, SP and the carry, executed as one generated Python function.

Such an instruction reads nothing that changes with time and writes nothing anyone outside sees,
so a run of them gives the same state whether its instructions are dispatched one by one or all at
once: the run loop executes a block in one call when the block ends before the run's limit and
before the next interrupt check (else it steps the block's instructions as usual). A block stops
before any call or return, indirect or bit-testing jump (a plain jump, JC/JNC/JZ/JNZ, CJNE or
DJNZ on such operands ends it, and the block returns where it goes), any access to another SFR (ports, timers, SCON, SBUF, PSW as a
byte: the bank select), MOVX, and the undefined or an unprogrammed opcode. Its code calls the
instructions' own handlers with their constant PCs (semantics in one place, isa.py), but for the
commonest moves, which are written out (`_inline`, the same assignments as their handlers).
"""
from __future__ import annotations

from emulators.chips.mcs51.isa import CYCLES, LENGTH, MNEMONIC

MAX_BLOCK = 48
# SFRs a block may touch (no side effects, no time): ACC, B, DPL, DPH, SP
PLAIN = frozenset((0xE0, 0xF0, 0x82, 0x83, 0x81))
_STOP = ("AJMP", "ACALL", "LJMP", "LCALL", "SJMP", "RET", "RETI", "JMP", "JC", "JNC", "JZ", "JNZ",
         "JB", "JNB", "JBC", "CJNE", "DJNZ", "MOVX", "(undefined)")
# branches that may end a block: their condition reads only what a block may read
_BRANCHES = ("AJMP", "LJMP", "SJMP", "JC", "JNC", "JZ", "JNZ", "CJNE", "DJNZ")


def _operands(mnemonic: str) -> tuple[int, int]:
    """(direct addresses, bit addresses) the instruction's operand bytes hold."""
    ops = mnemonic.split(" ", 1)[1] if " " in mnemonic else ""
    return ops.count("direct"), ops.count("bit")


def _pure(code, pc: int, op: int, branch: bool = False) -> bool:
    m = MNEMONIC[op]
    if m.split()[0] in (_STOP if not branch else tuple(x for x in _STOP if x not in _BRANCHES)):
        return False
    directs, bits = _operands(m)
    if directs:
        # MOV direct,direct holds two; every other one its single direct at pc + 1
        addrs = [code[pc + 1], code[pc + 2]] if directs == 2 else [code[pc + 1]]
        if any(a >= 0x80 and a not in PLAIN for a in addrs):
            return False
    if bits:
        b = code[pc + 1]
        if b >= 0x80 and (b & 0xF8) not in (0xE0, 0xF0):
            return False
    return True


def _flag_table(subtract: bool) -> list[int]:
    """ADDC/SUBB results as r | flags << 8 (CY, AC, OV as in PSW), by (A << 9) | (operand << 1) | C:
    the arithmetic of isa.make_handlers' add/subb, tabulated (tests/test_at89c55_blocks.py)."""
    out = [0] * (1 << 17)
    for a in range(256):
        for b in range(256):
            for c in (0, 1):
                if subtract:
                    r = a - b - c
                    f = (0x80 if r < 0 else 0) | (0x40 if (a & 0xF) - (b & 0xF) - c < 0 else 0) \
                        | (0x04 if (a ^ b) & (a ^ r) & 0x80 else 0)
                else:
                    r = a + b + c
                    f = (0x80 if r > 0xFF else 0) | (0x40 if (a & 0xF) + (b & 0xF) + c > 0xF else 0) \
                        | (0x04 if ~(a ^ b) & (a ^ r) & 0x80 else 0)
                out[(a << 9) | (b << 1) | c] = (r & 0xFF) | (f << 8)
    return out


_TABLES: dict = {}
_COMPILED: dict = {}


def tables() -> dict:
    if not _TABLES:
        _TABLES.update(ADDT=_flag_table(False), SUBT=_flag_table(True))
    return _TABLES


def _operand(code, pc: int, op: int) -> str | None:
    """The source operand of a row instruction (low nibble 4..F) as Python."""
    low = op & 0x0F
    if low >= 8:
        return f"ram[rb + {low - 8}]"
    if low in (6, 7):
        return f"ram[ram[rb + {low - 6}]]"
    if low == 4:
        return str(code[pc + 1])
    if low == 5:
        a = code[pc + 1]
        return f"ram[{a}]" if a < 0x80 else f"sfr[{a}]"
    return None


def _inline(code, pc: int, op: int) -> str | None:
    """Python for the commonest pure instructions, with `rb` the block's register bank base (a
    block holds no PSW write, so the bank cannot change inside it); None: call the handler."""
    def loc(a):                                   # a direct address a block may touch
        return f"ram[{a}]" if a < 0x80 else f"sfr[{a}]"
    n, d1, d2 = op & 7, code[pc + 1], code[pc + 2]
    row, low = op & 0xF0, op & 0x0F
    if low >= 4 and row in (0x20, 0x30, 0x90, 0x40, 0x50, 0x60):
        x = _operand(code, pc, op)
        if row in (0x40, 0x50, 0x60):             # ORL / ANL / XRL A,operand
            return f"sfr[224] {'|&^'[(row >> 4) - 4]}= {x}"
        table = "SUBT" if row == 0x90 else "ADDT"
        carry = "" if row == 0x20 else " | (sfr[208] >> 7)"
        return (f"v = {table}[(sfr[224] << 9) | ({x} << 1){carry}]; sfr[224] = v & 255; "
                f"sfr[208] = (sfr[208] & 0x3B) | (v >> 8)")
    if 0x08 <= op <= 0x0F:
        return f"ram[rb + {n}] = (ram[rb + {n}] + 1) & 255"           # INC Rn
    if 0x18 <= op <= 0x1F:
        return f"ram[rb + {n}] = (ram[rb + {n}] - 1) & 255"           # DEC Rn
    if 0xC8 <= op <= 0xCF:                                              # XCH A,Rn
        return f"v = ram[rb + {n}]; ram[rb + {n}] = sfr[224]; sfr[224] = v"
    if op == 0x33:                                                      # RLC A
        return "a = sfr[224]; p = sfr[208]; sfr[224] = ((a << 1) & 255) | (p >> 7); sfr[208] = (p & 127) | (a & 128)"
    if op == 0x13:                                                      # RRC A
        return "a = sfr[224]; p = sfr[208]; sfr[224] = (a >> 1) | (p & 128); sfr[208] = (p & 127) | ((a & 1) << 7)"
    if 0xE8 <= op <= 0xEF:
        return f"sfr[224] = ram[rb + {n}]"        # MOV A,Rn
    if 0xF8 <= op <= 0xFF:
        return f"ram[rb + {n}] = sfr[224]"        # MOV Rn,A
    if 0x78 <= op <= 0x7F:
        return f"ram[rb + {n}] = {d1}"            # MOV Rn,#data
    if 0x88 <= op <= 0x8F:
        return f"{loc(d1)} = ram[rb + {n}]"       # MOV direct,Rn
    if 0xA8 <= op <= 0xAF:
        return f"ram[rb + {n}] = {loc(d1)}"       # MOV Rn,direct
    return {0x04: "sfr[224] = (sfr[224] + 1) & 255", 0x14: "sfr[224] = (sfr[224] - 1) & 255",
            0xE6: "sfr[224] = ram[ram[rb]]", 0xE7: "sfr[224] = ram[ram[rb + 1]]",
            0xF6: "ram[ram[rb]] = sfr[224]", 0xF7: "ram[ram[rb + 1]] = sfr[224]",
            0x74: f"sfr[224] = {d1}", 0xE5: f"sfr[224] = {loc(d1)}", 0xF5: f"{loc(d1)} = sfr[224]",
            0x75: f"{loc(d1)} = {d2}", 0x85: f"{loc(d2)} = {loc(d1)}", 0xE4: "sfr[224] = 0",
            0xC3: "sfr[208] &= 0x7F", 0xD3: "sfr[208] |= 0x80"}.get(op)


def compile_block(cpu, pc: int):
    """(function returning the next pc, cycles, the PC of the branch that ends it or -1) for the
    block starting at pc, or False if there is none worth one (fewer than two instructions)."""
    code, ops, H = cpu.code, cpu._ops, cpu._h
    names, lines, cycles, at = {}, [], 0, pc
    while len(lines) < MAX_BLOCK and at < 0x10000:
        op = ops[at]
        if op > 0xFF or not _pure(code, at, op):
            break
        inline = _inline(code, at, op)
        if inline is not None:
            lines.append(f"    {inline}")
        else:
            name = f"h{len(lines)}"
            names[name] = H[op]
            lines.append(f"    {name}({at})")
        cycles += CYCLES[op]
        at += LENGTH[op]
    branch = -1
    if at < 0x10000 and ops[at] <= 0xFF and MNEMONIC[ops[at]].split()[0] in _BRANCHES \
            and _pure(code, at, ops[at], branch=True):
        op = ops[at]                              # the branch that ends it: the block returns its PC
        names[f"h{len(lines)}"] = H[op]
        lines.append(f"    return h{len(lines)}({at})")
        cycles += CYCLES[op]
        branch = at
    else:
        lines.append(f"    return {at}")
    if len(lines) < 3 and branch < 0 or len(lines) < 2:
        return False
    args = ", ".join(f"{n}={n}" for n in ("cpu", "ram", "sfr", "ADDT", "SUBT", *names))
    source = f"def block({args}):\n    rb = cpu.rb\n" + "\n".join(lines) + "\n"
    scope = {"cpu": cpu, "ram": cpu.ram, "sfr": cpu.sfr, **tables(), **names}
    code_obj = _COMPILED.get(source)
    if code_obj is None:                          # the same block in another core: compiled once
        code_obj = _COMPILED[source] = compile(source, f"<8051 block {pc:04X}>", "exec")
    exec(code_obj, scope)
    return scope["block"], cycles, branch
